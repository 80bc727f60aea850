"""Feedback on the mass (thesis sec. 3.3, Fig. 3.7).

A controller supplies position gains ``K_p(t)``, ``K_q(t)`` (effective stiffnesses
``omega_p^2 - K_p`` and ``omega_q^2 - K_q`` acting on ``p - p_e`` and ``q - q_e``) and constant
velocity gains ``K_dp``, ``K_dq`` (damping terms ``K_dp p'`` and ``K_dq q'`` in eqs. 3.7-3.8).
The schedule is handed to the compiled right-hand side as a two-channel piecewise polynomial
(layout of :mod:`beamcart.motion`), so any smooth schedule costs the same to evaluate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .motion import Motion
from .params import System, _check_real

__all__ = ["ConstantGains", "Controller"]


class Controller(Protocol):
    """What :func:`beamcart.simulate` needs from a controller."""

    @property
    def kdp(self) -> float:
        """Velocity gain on p (K_dp)."""
        ...

    @property
    def kdq(self) -> float:
        """Velocity gain on q (K_dq)."""
        ...

    def schedule(
        self, system: System, motion: Motion, t_end: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(breaks, coeffs)`` of ``(K_p, K_q)(t)`` on ``[0, t_end]``."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """Config form, with a ``kind`` key."""
        ...


@dataclass(frozen=True)
class ConstantGains:
    """Fixed gains: ``K_p``, ``K_q`` (position) and ``K_dp``, ``K_dq`` (velocity).

    ``omega_p^2 - kp`` and ``omega_q^2 - kq`` must stay positive (a negative effective
    stiffness makes the mass statically unstable); this is checked by :func:`beamcart.simulate`.
    """

    kp: float = 0.0
    kq: float = 0.0
    kdp: float = 0.0
    kdq: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "kq", "kdp", "kdq"):
            object.__setattr__(
                self, name, _check_real(f"controller.{name}", getattr(self, name), lo=-1e8, hi=1e8)
            )

    def schedule(
        self, system: System, motion: Motion, t_end: float
    ) -> tuple[np.ndarray, np.ndarray]:
        for name, w2, kk in (
            ("kp", system.omega_p**2, self.kp),
            ("kq", system.omega_q**2, self.kq),
        ):
            if w2 - kk <= 0.0:
                raise ValueError(
                    f"controller.{name} = {kk:g} makes the effective stiffness "
                    f"omega^2 - {name} = {w2 - kk:g} non-positive; it must be < {w2:g}"
                )
        return np.array([0.0, max(t_end, 1.0)]), np.array([[[self.kp, self.kq]]])

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "constant", "kp": self.kp, "kq": self.kq, "kdp": self.kdp, "kdq": self.kdq}
