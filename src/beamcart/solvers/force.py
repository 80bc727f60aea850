"""``simulate_force()``: the beam under a moving force of time-varying magnitude.

A second, simpler simulator: the compiled kernel's right-hand side for ``load = "force"`` plus
the time-varying part of the force (:class:`HarmonicForce` or any ``A(t)``), integrated by
SciPy's DOP853 from Python. It gives only the beam's response (:class:`ForceResponse`); it
shares the defaults and checks of :class:`~beamcart.solvers.options.SolverOptions` and the sample
grid of :func:`~beamcart.solvers.checks.sample_times` with :func:`beamcart.simulate`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from ..model.basis import basis_for
from ..model.kernel import make_kernel
from ..model.motion import Motion
from ..model.params import System, check_real
from .checks import default_t_end, sample_times
from .options import SolverOptions

__all__ = ["ForceResponse", "HarmonicForce", "simulate_force"]


@dataclasses.dataclass(frozen=True)
class HarmonicForce:
    """Amplitude factor ``A(t) = 1 + a sin(omega t + phase)`` of a moving force.

    The force is ``m gravity A(t)`` (``System(load="force")``): e.g. a pulsating load, or the
    vertical component of an unbalanced rotor, ``a = m_u e omega^2 / (m g)``.

    Parameters
    ----------
    a : float
        Relative amplitude of the harmonic part (may exceed 1: the force then changes sign).
    omega : float
        Its angular frequency (rad per unit time tau), >= 0.
    phase : float
        Phase at t = 0 (rad).
    """

    a: float
    omega: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", check_real("force.a", self.a, lo=-1e6, hi=1e6))
        object.__setattr__(self, "omega", check_real("force.omega", self.omega, lo=0.0, hi=1e6))
        object.__setattr__(self, "phase", check_real("force.phase", self.phase))

    def __call__(self, t: Any) -> Any:
        """``A(t)``."""
        return 1.0 + self.a * np.sin(self.omega * np.asarray(t, dtype=float) + self.phase)


@dataclasses.dataclass(frozen=True, eq=False)
class ForceResponse:
    """Response of the beam to a time-varying moving force (:func:`simulate_force`).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times.
    alpha, alphadot : numpy.ndarray
        Modal coordinates and rates, ``(len(t), n)``.
    s : numpy.ndarray
        Position of the force.
    force : numpy.ndarray
        The force ``m gravity A(t)`` (towards negative v, units of E I / l^2).
    system : System
        The system (``load = "force"``).
    """

    t: np.ndarray
    alpha: np.ndarray
    alphadot: np.ndarray
    s: np.ndarray
    force: np.ndarray
    system: System

    def field(self, x: float, derivative: int = 0) -> np.ndarray:
        """``d^j v / dx^j (x, t)`` at the samples: deflection (0), slope (1), moment (2), shear (3).

        Parameters
        ----------
        x : float
            Position along the beam, in [0, 1].
        derivative : {0, 1, 2, 3}
            As :meth:`beamcart.Result.deflection` ... :meth:`~beamcart.Result.shear`.

        Returns
        -------
        numpy.ndarray
        """
        from ..model.basis import beam_field

        return beam_field(basis_for(self.system), self.alpha, x, derivative)


def simulate_force(
    system: System,
    motion: Motion,
    amplitude: Callable[[Any], Any],
    t_end: float | None = None,
    *,
    sample_dt: float = 0.01,
    rtol: float = 1e-10,
    atol: float = 1e-13,
) -> ForceResponse:
    """Integrate the beam under a moving force of time-varying magnitude ``m gravity A(t)``.

    ``alpha'' = -K alpha - G - m gravity A(t) phi(s(t))``: the compiled kernel's right-hand
    side for ``load = "force"`` (the constant force ``m gravity``; :func:`beamcart.model.
    make_kernel`) plus ``m gravity (1 - A(t)) phi(s(t))``, integrated by SciPy's DOP853. This
    is done at the Python level, not in the compiled loop, so it is slower than
    :func:`beamcart.simulate` and gives only the beam's response (no energy, no controller, no
    config key); the force has no inertia, so nothing else moves.

    Parameters
    ----------
    system : System
        With ``load = "force"`` and ``gravity > 0`` (the force's mean ``m gravity``).
    motion : Motion
        Path of the force.
    amplitude : callable
        ``A(t)``, e.g. :class:`HarmonicForce`; vectorised or scalar.
    t_end : float, optional
        Final time (default: the end of the motion, as :func:`beamcart.simulate`).
    sample_dt, rtol, atol : float
        Sample spacing and tolerances.

    Returns
    -------
    ForceResponse

    Raises
    ------
    ValueError
        If the system is not a moving force with gravity, or ``A(t)`` is not finite.
    """
    from scipy.integrate import solve_ivp

    if system.load != "force" or system.gravity <= 0.0:
        raise ValueError(
            "simulate_force needs System(load='force', gravity > 0): the force is "
            f"m gravity A(t); got load = {system.load!r}, gravity = {system.gravity!r}"
        )
    opts = SolverOptions(rtol=rtol, atol=atol, sample_dt=sample_dt, t_end=t_end)
    t_end_ = opts.t_end if opts.t_end is not None else default_t_end(motion)
    kernel = make_kernel(system, motion)
    basis = basis_for(system)
    n = system.n_modes
    weight = system.m * system.gravity
    y0 = np.zeros(2 * (n + 2))

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        dy = kernel.rhs(t, y)
        phi = np.asarray(basis.eval(float(motion.position(t)), 0), dtype=float)
        dy[n + 4 :] += weight * (1.0 - float(amplitude(t))) * phi
        return dy

    t_out = sample_times(t_end_, opts.sample_dt)
    sol = solve_ivp(
        rhs, (0.0, t_end_), y0, method="DOP853", t_eval=t_out, rtol=opts.rtol, atol=opts.atol
    )
    if not sol.success:
        raise ValueError(f"simulate_force: the integration failed ({sol.message})")
    y = sol.y.T
    a = np.asarray([float(amplitude(t)) for t in sol.t])
    if not np.all(np.isfinite(a)):
        raise ValueError("simulate_force: the amplitude A(t) is not finite on the run")
    return ForceResponse(
        t=sol.t,
        alpha=y[:, 2 : n + 2],
        alphadot=y[:, n + 4 :],
        s=np.asarray(motion.position(sol.t), dtype=float),
        force=weight * a,
        system=system,
    )
