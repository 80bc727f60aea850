"""Simulation results: arrays, derived signals, statistics, xarray/NetCDF export.

:func:`run_record` is the one definition of a run's canonical inputs and :func:`run_digest` its
hash: ``Result.config_sha256``, ``RunConfig.digest()`` (``beamcart run``) and every sweep record
use it, so the same run carries the same hash wherever it appears.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .fileio import atomic_write, digest
from .integrate import SolverOptions
from .model import (
    D_EB,
    D_EC,
    D_EP,
    D_EQ,
    D_KDP,
    D_KDQ,
    D_KP,
    D_KQ,
    D_PC,
    D_PD,
    D_S,
    D_SD,
    D_TIP,
    D_UNDER,
)
from .motion import Motion
from .params import Initial, System
from .version import __version__

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["Result", "SolverStats", "run_digest", "run_record"]


def run_record(
    system: System,
    motion: Motion,
    initial: Initial,
    controller: dict[str, Any],
    solver: SolverOptions,
) -> dict[str, Any]:
    """Return the canonical inputs of one run (what its hash covers).

    Parameters
    ----------
    system : System
        The simulated plant.
    motion : Motion
        Cart motion.
    initial : Initial
        Initial values.
    controller : dict
        The controller's config form (with its design model only if it differs from the plant).
    solver : SolverOptions
        With ``t_end`` resolved.

    Returns
    -------
    dict
        ``{"system", "motion", "initial", "controller", "solver"}``, each in config form.
    """
    return {
        "system": system.to_dict(),
        "motion": motion.to_dict(),
        "initial": initial.to_dict(),
        "controller": controller,
        "solver": solver.to_dict(),
    }


def run_digest(
    system: System,
    motion: Motion,
    initial: Initial,
    controller: dict[str, Any],
    solver: SolverOptions,
) -> str:
    """SHA-256 of :func:`run_record` (:func:`beamcart.fileio.digest`).

    Parameters
    ----------
    system, motion, initial, controller, solver
        As :func:`run_record`.

    Returns
    -------
    str
    """
    return digest(run_record(system, motion, initial, controller, solver))


@dataclass(frozen=True)
class SolverStats:
    """What the integration did.

    Attributes
    ----------
    method, backend : str
        Embedded pair and backend used.
    rtol, atol, sample_dt, t_end : float
        Settings of the run.
    steps, rhs_evals : int
        Accepted steps and right-hand-side evaluations.
    rejected : int or None
        Rejected steps (None for the SciPy backend, which does not count them).
    wall_time, setup_time, diagnostics_time : float
        Seconds spent integrating, building the kernel and schedule, and computing diagnostics.
    complete : bool
        False if the run stopped early.
    message : str
        ``"ok"`` or why the run stopped.
    controller_updates : int
        Samples taken by a sampled-data controller (0 for a scheduled one).
    control_time : float
        Seconds spent in a sampled controller's ``update`` (and measuring for it).
    """

    method: str
    backend: str
    rtol: float
    atol: float
    sample_dt: float
    t_end: float
    steps: int
    rhs_evals: int
    rejected: int | None
    wall_time: float
    setup_time: float
    diagnostics_time: float
    complete: bool
    message: str
    controller_updates: int = 0
    control_time: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (JSON-ready).

        Returns
        -------
        dict
        """
        return dataclasses.asdict(self)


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
    stats : SolverStats
        What the integration did.
    diag : numpy.ndarray
        Per-sample diagnostics, columns :data:`beamcart.model.DIAG_COLUMNS`.
    options : SolverOptions
        The solver settings (``t_end`` resolved).
    config_sha256 : str
        Hash of the run's inputs (:func:`run_digest`), equal to ``RunConfig.digest()`` of the
        config that describes the same run.
    """

    t: np.ndarray
    y: np.ndarray
    system: System
    motion: Motion
    initial: Initial
    controller: dict[str, Any]
    stats: SolverStats
    diag: np.ndarray = field(repr=False)
    options: SolverOptions = field(default_factory=SolverOptions)
    config_sha256: str = ""

    # -- named signals -------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        """Number of Galerkin modes of the simulated system."""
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
    def pdot(self) -> np.ndarray:
        """Rate of p."""
        return self.y[:, self.n_modes + 2]

    @property
    def qdot(self) -> np.ndarray:
        """Rate of q."""
        return self.y[:, self.n_modes + 3]

    @property
    def alphadot(self) -> np.ndarray:
        """Modal rates ``(len(t), n)``."""
        return self.y[:, self.n_modes + 4 :]

    @property
    def s(self) -> np.ndarray:
        """Cart position."""
        return self.diag[:, D_S]

    @property
    def sdot(self) -> np.ndarray:
        """Cart speed s'(t)."""
        return self.diag[:, D_SD]

    @property
    def tip(self) -> np.ndarray:
        """Beam tip deflection ``v(1, t)``."""
        return self.diag[:, D_TIP]

    @property
    def under_cart(self) -> np.ndarray:
        """Beam deflection under the cart ``v(s(t), t)``."""
        return self.diag[:, D_UNDER]

    @property
    def energy(self) -> np.ndarray:
        """Mechanical energy of beam and mass relative to the cart (``docs/model.md``)."""
        return self.diag[:, D_EB : D_EC + 1].sum(axis=1)

    @property
    def energy_parts(self) -> dict[str, np.ndarray]:
        """``beam``, ``p``, ``q`` and ``coupling`` parts of :attr:`energy`."""
        return {
            name: self.diag[:, c]
            for name, c in (("beam", D_EB), ("p", D_EP), ("q", D_EQ), ("coupling", D_EC))
        }

    @property
    def gains(self) -> dict[str, np.ndarray]:
        """Gains applied by the controller: ``kp``, ``kq`` (position), ``kdp``, ``kdq``."""
        return {
            "kp": self.diag[:, D_KP],
            "kq": self.diag[:, D_KQ],
            "kdp": self.diag[:, D_KDP],
            "kdq": self.diag[:, D_KDQ],
        }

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
        out["p"] = out["p"] - 0.5 * s.m * self.diag[:, D_KP] * dp**2
        out["q"] = out["q"] - 0.5 * s.m * self.diag[:, D_KQ] * dq**2
        return out

    @property
    def energy_effective(self) -> np.ndarray:
        """Sum of :attr:`energy_parts_effective` (equals :attr:`energy` without gains)."""
        return np.sum(list(self.energy_parts_effective.values()), axis=0)

    @property
    def power_drive(self) -> np.ndarray:
        """Power the cart drive feeds into :attr:`energy`."""
        return self.diag[:, D_PD]

    @property
    def power_control(self) -> np.ndarray:
        """Power the feedback (gains) feeds into :attr:`energy`."""
        return self.diag[:, D_PC]

    @property
    def complete(self) -> bool:
        """False when the run stopped early (failure or interruption)."""
        return bool(self.stats.complete)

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
            "solver": self.stats.to_dict(),
        }

    def attrs(self) -> dict[str, Any]:
        """Metadata recorded with every export: inputs as JSON, version, stats, hash.

        Returns
        -------
        dict
        """
        return {
            "beamcart_version": __version__,
            "config_sha256": self.config_sha256,
            "system": json.dumps(self.system.to_dict()),
            "motion": json.dumps(self.motion.to_dict()),
            "initial": json.dumps(self.initial.to_dict()),
            "controller": json.dumps(self.controller),
            "solver_options": json.dumps(self.options.to_dict()),
            "solver": json.dumps(self.stats.to_dict()),
            "complete": int(self.complete),
            **{f"system_{k}": v for k, v in self.system.to_dict().items()},
        }

    def to_xarray(self) -> xr.Dataset:
        """All signals as an :class:`xarray.Dataset` on coordinate ``t`` (and ``mode``)."""
        import xarray as xr

        dims = ("t",)
        data = {
            "p": (dims, self.p, {"long_name": "mass displacement along the beam"}),
            "q": (dims, self.q, {"long_name": "mass displacement across the beam"}),
            "pdot": (dims, self.pdot),
            "qdot": (dims, self.qdot),
            "alpha": (("t", "mode"), self.alpha, {"long_name": "modal coordinates"}),
            "alphadot": (("t", "mode"), self.alphadot),
            "s": (dims, self.s, {"long_name": "cart position"}),
            "sdot": (dims, self.sdot, {"long_name": "cart speed"}),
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
            "kdp": (dims, self.gains["kdp"], {"long_name": "velocity gain K_dp"}),
            "kdq": (dims, self.gains["kdq"], {"long_name": "velocity gain K_dq"}),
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
