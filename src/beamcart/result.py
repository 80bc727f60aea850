"""Simulation results: arrays, derived signals, statistics, xarray/NetCDF export."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .motion import Motion
from .params import System

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["Initial", "Result", "atomic_write"]


@dataclass(frozen=True)
class Initial:
    """Initial values (thesis eqs. 2.24-2.25): all velocities zero.

    Parameters
    ----------
    tip : float
        Initial tip deflection ``v_t0``; the beam starts in its first mode,
        ``alpha_1(0) = v_t0 / phi_1(1) = v_t0 / 2``.
    p, q : float
        Initial displacements ``p_0``, ``q_0`` of the mass relative to the cart.
    """

    tip: float = 0.1
    p: float = 1e-5
    q: float = 1e-5

    def __post_init__(self) -> None:
        from .params import _check_real

        for name in ("tip", "p", "q"):
            object.__setattr__(
                self, name, _check_real(f"initial.{name}", getattr(self, name), lo=-1.0, hi=1.0)
            )

    def state(self, system: System) -> np.ndarray:
        """The first-order initial state ``(p, q, alpha, p', q', alpha')``."""
        n = system.n_modes
        y0 = np.zeros(2 * (n + 2))
        y0[0] = self.p
        y0[1] = self.q
        y0[2] = self.tip / 2.0  # phi_1(1) = 2
        return y0

    def to_dict(self) -> dict[str, float]:
        return {"tip": self.tip, "p": self.p, "q": self.q}


def atomic_write(path: str | Path, write: Any) -> Path:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path`` atomically.

    The temporary file lives in the destination folder (same filesystem) and is removed if
    ``write`` fails, so ``path`` is either the complete new file or untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# column layout of Result.diag (see Kernel.diagnostics)
_D_EB, _D_EP, _D_EQ, _D_EC, _D_PD, _D_PC, _D_S, _D_SD, _D_TIP, _D_UNDER, _D_KP, _D_KQ = range(12)


@dataclass(frozen=True, eq=False)
class Result:
    """Time response of one simulation.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times (uniform, ``sample_dt`` apart, plus ``t_end``).
    y : numpy.ndarray
        States ``(len(t), 2 (n + 2))``: p, q, alpha_1..n, then their rates.
    system, motion, initial :
        The inputs.
    controller : dict
        The controller's config form.
    stats : dict
        ``steps``, ``rhs_evals``, ``rejected``, ``method``, ``backend``, ``rtol``, ``atol``,
        ``wall_time`` [s], ``complete`` (bool) and ``message``.
    """

    t: np.ndarray
    y: np.ndarray
    system: System
    motion: Motion
    initial: Initial
    controller: dict[str, Any]
    stats: dict[str, Any]
    diag: np.ndarray = field(repr=False)

    # -- named signals -------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        return self.system.n_modes

    @property
    def p(self) -> np.ndarray:
        """Mass displacement along the beam, relative to the cart."""
        return self.y[:, 0]

    @property
    def q(self) -> np.ndarray:
        """Mass displacement across the beam, relative to the cart."""
        return self.y[:, 1]

    @property
    def alpha(self) -> np.ndarray:
        """Modal coordinates ``(len(t), n)``."""
        return self.y[:, 2 : 2 + self.n_modes]

    @property
    def p_dot(self) -> np.ndarray:
        return self.y[:, self.n_modes + 2]

    @property
    def q_dot(self) -> np.ndarray:
        return self.y[:, self.n_modes + 3]

    @property
    def alpha_dot(self) -> np.ndarray:
        return self.y[:, self.n_modes + 4 :]

    @property
    def s(self) -> np.ndarray:
        """Cart position."""
        return self.diag[:, _D_S]

    @property
    def s_dot(self) -> np.ndarray:
        """Cart speed."""
        return self.diag[:, _D_SD]

    @property
    def tip(self) -> np.ndarray:
        """Beam tip deflection ``v(1, t)``."""
        return self.diag[:, _D_TIP]

    @property
    def under_cart(self) -> np.ndarray:
        """Beam deflection under the cart ``v(s(t), t)``."""
        return self.diag[:, _D_UNDER]

    @property
    def energy(self) -> np.ndarray:
        """Mechanical energy of beam and mass relative to the cart (``docs/model.md``)."""
        return self.diag[:, _D_EB : _D_EC + 1].sum(axis=1)

    @property
    def energy_parts(self) -> dict[str, np.ndarray]:
        """``beam``, ``p``, ``q`` and ``coupling`` parts of :attr:`energy`."""
        return {
            name: self.diag[:, c]
            for name, c in (("beam", _D_EB), ("p", _D_EP), ("q", _D_EQ), ("coupling", _D_EC))
        }

    @property
    def gains(self) -> dict[str, np.ndarray]:
        """Position gains ``K_p(t)``, ``K_q(t)`` applied by the controller."""
        return {"kp": self.diag[:, _D_KP], "kq": self.diag[:, _D_KQ]}

    @property
    def energy_parts_effective(self) -> dict[str, np.ndarray]:
        """As :attr:`energy_parts`, but the springs at their controlled stiffness.

        ``p`` part: ``m p'^2/2 + m (omega_p^2 - K_p(t)) (p - p_e)^2 / 2`` (likewise q). This is
        the vibration energy the controller leaves in the mass; with position feedback the
        passive-spring energy of :attr:`energy` mostly measures the spring the controller cancels.
        """
        s = self.system
        out = self.energy_parts
        dp = self.p - s.p_e
        dq = self.q - s.q_e
        out["p"] = out["p"] - 0.5 * s.m * self.diag[:, _D_KP] * dp**2
        out["q"] = out["q"] - 0.5 * s.m * self.diag[:, _D_KQ] * dq**2
        return out

    @property
    def energy_effective(self) -> np.ndarray:
        """Sum of :attr:`energy_parts_effective` (equals :attr:`energy` without gains)."""
        return np.sum(list(self.energy_parts_effective.values()), axis=0)

    @property
    def power_drive(self) -> np.ndarray:
        """Power the cart drive feeds into :attr:`energy`."""
        return self.diag[:, _D_PD]

    @property
    def power_control(self) -> np.ndarray:
        """Power the feedback (gains) feeds into :attr:`energy`."""
        return self.diag[:, _D_PC]

    @property
    def complete(self) -> bool:
        """False when the run stopped early (failure or interruption)."""
        return bool(self.stats.get("complete", False))

    # -- summaries & export --------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """Max and final amplitudes and the solver statistics (JSON-ready)."""

        def amp(x: np.ndarray) -> dict[str, float]:
            if x.size == 0:
                return {"max_abs": float("nan"), "final": float("nan")}
            return {"max_abs": float(np.max(np.abs(x))), "final": float(x[-1])}

        return {
            "t_final": float(self.t[-1]) if self.t.size else 0.0,
            "samples": int(self.t.size),
            "p": amp(self.p),
            "q": amp(self.q),
            "tip": amp(self.tip),
            "energy": amp(self.energy),
            "solver": dict(self.stats),
        }

    def attrs(self) -> dict[str, Any]:
        """Metadata recorded with every export: inputs as JSON, version, stats."""
        from . import __version__

        return {
            "beamcart_version": __version__,
            "system": json.dumps(self.system.to_dict()),
            "motion": json.dumps(self.motion.to_dict()),
            "initial": json.dumps(self.initial.to_dict()),
            "controller": json.dumps(self.controller),
            "solver": json.dumps(self.stats),
            "complete": int(self.complete),
            "inputs_sha256": self.inputs_digest(),
            **{f"system_{k}": v for k, v in self.system.to_dict().items()},
        }

    def inputs_digest(self) -> str:
        """SHA-256 of the inputs (system, motion, initial values, controller, solver settings)."""
        import hashlib

        keys = ("method", "backend", "rtol", "atol", "sample_dt", "t_end")
        blob = json.dumps(
            {
                "system": self.system.to_dict(),
                "motion": self.motion.to_dict(),
                "initial": self.initial.to_dict(),
                "controller": self.controller,
                "solver": {k: self.stats.get(k) for k in keys},
            },
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()

    def to_xarray(self) -> xr.Dataset:
        """All signals as an :class:`xarray.Dataset` on coordinate ``t`` (and ``mode``)."""
        import xarray as xr

        dims = ("t",)
        data = {
            "p": (dims, self.p, {"long_name": "mass displacement along the beam"}),
            "q": (dims, self.q, {"long_name": "mass displacement across the beam"}),
            "p_dot": (dims, self.p_dot),
            "q_dot": (dims, self.q_dot),
            "alpha": (("t", "mode"), self.alpha, {"long_name": "modal coordinates"}),
            "alpha_dot": (("t", "mode"), self.alpha_dot),
            "s": (dims, self.s, {"long_name": "cart position"}),
            "s_dot": (dims, self.s_dot, {"long_name": "cart speed"}),
            "tip": (dims, self.tip, {"long_name": "beam tip deflection v(1,t)"}),
            "under_cart": (dims, self.under_cart, {"long_name": "deflection under the cart"}),
            "energy": (dims, self.energy, {"long_name": "mechanical energy (cart frame)"}),
            "power_drive": (dims, self.power_drive),
            "power_control": (dims, self.power_control),
            "energy_effective": (
                dims,
                self.energy_effective,
                {"long_name": "mechanical energy, springs at controlled stiffness"},
            ),
            "kp": (dims, self.gains["kp"], {"long_name": "position gain K_p"}),
            "kq": (dims, self.gains["kq"], {"long_name": "position gain K_q"}),
        }
        for name, v in self.energy_parts.items():
            data[f"energy_{name}"] = (dims, v)
        return xr.Dataset(
            data,
            coords={"t": self.t, "mode": np.arange(1, self.n_modes + 1)},
            attrs=self.attrs(),
        )

    def to_netcdf(self, path: str | Path, extra_attrs: dict[str, Any] | None = None) -> Path:
        """Write :meth:`to_xarray` to NetCDF (h5netcdf engine), atomically.

        ``extra_attrs`` are added to the global attributes (e.g. the config hash).
        """
        ds = self.to_xarray()
        ds.attrs.update(extra_attrs or {})
        return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))

    def plot(self, **kwargs: Any) -> Figure:
        """Time response in the layout of the thesis's Fig. 4.2 (p, q, tip)."""
        from .plots import response_plot

        return response_plot(self, **kwargs)
