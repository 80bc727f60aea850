"""Simulation results: arrays, derived signals, statistics, xarray/NetCDF export.

:func:`run_record` is the one definition of a run's canonical inputs and :func:`run_digest` its
hash: ``Result.config_sha256``, ``RunConfig.digest()`` (``beamcart run``) and every sweep record
use it, so the same run carries the same hash wherever it appears.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import provenance
from ..core.fileio import digest, write_netcdf
from ..model.basis import ModeBasis, basis_for, beam_field
from ..model.kernel import (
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
from ..model.motion import Motion
from ..model.params import Initial, Scales, System, check_real, supports
from .options import SolverOptions

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = [
    "POINT_QUANTITIES",
    "VARIABLES",
    "Outputs",
    "Result",
    "SolverStats",
    "load",
    "point_scale",
    "run_digest",
    "run_record",
]

#: Beam signals at points (``[outputs] quantities``): the order of the x-derivative of
#: ``v = phi.alpha``, the long name and the SI unit (nondimensional units: ``l`` for v, 1 for
#: the slope, ``E I / l`` for the moment, ``E I / l^2`` for the shear; :func:`point_scale`).
POINT_QUANTITIES: dict[str, tuple[int, str, str]] = {
    "deflection": (0, "beam deflection v(x, t)", "m"),
    "slope": (1, "beam slope dv/dx (x, t)", "rad"),
    "moment": (2, "bending moment E I d2v/dx2 (x, t)", "N m"),
    "shear": (3, "shear force E I d3v/dx3 (x, t)", "N"),
}
#: Most points one run writes (each is a column of every quantity).
MAX_POINTS = 100


def point_scale(quantity: str, scales: Scales) -> float:
    """Factor from the nondimensional unit of a point quantity to its SI unit.

    Parameters
    ----------
    quantity : str
        A key of :data:`POINT_QUANTITIES`.
    scales : Scales
        The scales of eq. (2.1).

    Returns
    -------
    float
        ``l`` [m] for the deflection, 1 for the slope, ``E I / l = rho A l^3 / tau^2`` [N m]
        for the moment, ``E I / l^2 = rho A l^2 / tau^2`` [N] for the shear.
    """
    return {
        "deflection": scales.length,
        "slope": 1.0,
        "moment": scales.energy,
        "shear": scales.force,
    }[quantity]


@dataclass(frozen=True)
class Outputs:
    """Beam signals at chosen points, written with a run (config section ``[outputs]``).

    They are derived from the modal coordinates after the run (:meth:`Result.at_points`): they
    change neither the simulation nor its hash.

    Parameters
    ----------
    x : tuple of float
        Positions along the beam, in [0, 1] (units of l; metres in an SI config), distinct, at
        most 100; e.g. ``[0.5]`` for the midspan of a bridge. Default none.
    quantities : tuple of str
        The signals at each point, any of ``"deflection"`` (v, units of l), ``"slope"`` (rad),
        ``"moment"`` (E I d2v/dx2, units of E I / l) and ``"shear"`` (E I d3v/dx3, units of
        E I / l^2; its modal series converges slowly, and not at the load). Default
        ``("deflection",)``.
    """

    x: tuple[float, ...] = ()
    quantities: tuple[str, ...] = ("deflection",)

    def __post_init__(self) -> None:
        xs = self.x
        if isinstance(xs, str) or not isinstance(xs, list | tuple | np.ndarray):
            raise ValueError(f"outputs.x = {xs!r} must be a list of positions")
        vals = tuple(check_real("outputs.x", v, lo=0.0, hi=1.0) for v in xs)
        if len(vals) > MAX_POINTS:
            raise ValueError(f"outputs.x has {len(vals)} points; at most {MAX_POINTS}")
        if len(set(vals)) != len(vals):
            raise ValueError(f"outputs.x = {list(vals)!r} lists a point twice")
        object.__setattr__(self, "x", vals)
        qs = self.quantities
        if isinstance(qs, str) or not isinstance(qs, list | tuple):
            raise ValueError(f"outputs.quantities = {qs!r} must be a list of names")
        for q in qs:
            if q not in POINT_QUANTITIES:
                raise ValueError(
                    f"outputs.quantities: {q!r} is not one of {', '.join(POINT_QUANTITIES)}"
                )
        if not qs or len(set(qs)) != len(qs):
            raise ValueError(
                f"outputs.quantities = {list(qs)!r} must name at least one quantity, each once"
            )
        object.__setattr__(self, "quantities", tuple(qs))

    def to_dict(self) -> dict[str, Any]:
        """Config form (``[outputs]``).

        Returns
        -------
        dict
            ``{"x": [...], "quantities": [...]}``.
        """
        return {"x": list(self.x), "quantities": list(self.quantities)}


def run_record(
    system: System,
    motion: Motion,
    initial: Initial,
    controller: dict[str, Any],
    solver: SolverOptions,
    basis: dict[str, Any] | None = None,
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
    basis : dict, optional
        What identifies a user-supplied basis (its type and the hash of its table); absent for
        the default clamped-free modes.

    Returns
    -------
    dict
        ``{"system", "motion", "initial", "controller", "solver"}``, each in config form, and
        ``"basis"`` for a user basis.
    """
    out = {
        "system": system.to_dict(),
        "motion": motion.to_dict(),
        "initial": initial.to_dict(),
        "controller": controller,
        "solver": solver.to_dict(),
    }
    if basis is not None:
        out["basis"] = basis
    return out


def run_digest(
    system: System,
    motion: Motion,
    initial: Initial,
    controller: dict[str, Any],
    solver: SolverOptions,
    basis: dict[str, Any] | None = None,
) -> str:
    """SHA-256 of :func:`run_record` (:func:`beamcart.fileio.digest`).

    Parameters
    ----------
    system, motion, initial, controller, solver, basis
        As :func:`run_record`.

    Returns
    -------
    str
    """
    return digest(run_record(system, motion, initial, controller, solver, basis))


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


#: The signals of a :class:`Result` by name: long name and how to get it (``Result.signal``).
#: The CF ``title`` of ``response.nc`` (:meth:`Result.to_xarray`).
RESPONSE_TITLE = (
    "beamcart run: time response of a flexible cantilever beam carrying a traversing "
    "spring-mass cart"
)
#: One table for ``to_xarray``, ``from_netcdf`` and the NetCDF variables.
VARIABLES: dict[str, tuple[str, Any]] = {
    "p": ("mass displacement along the beam, relative to the cart", lambda r: r.p),
    "q": ("mass displacement across the beam, relative to the cart", lambda r: r.q),
    "alpha": ("modal coordinates", lambda r: r.alpha),
    "pdot": ("rate of p", lambda r: r.pdot),
    "qdot": ("rate of q", lambda r: r.qdot),
    "alphadot": ("modal rates", lambda r: r.alphadot),
    "s": ("cart position", lambda r: r.s),
    "sdot": ("cart speed", lambda r: r.sdot),
    "tip": ("beam tip deflection v(1, t)", lambda r: r.tip),
    "under_cart": ("beam deflection under the cart v(s(t), t)", lambda r: r.under_cart),
    "energy": ("mechanical energy, cart frame, passive springs", lambda r: r.energy),
    "energy_effective": (
        "mechanical energy, springs at their controlled stiffness",
        lambda r: r.energy_effective,
    ),
    "energy_beam": ("energy of the beam", lambda r: r.energy_parts["beam"]),
    "energy_p": ("energy of the p motion (passive spring)", lambda r: r.energy_parts["p"]),
    "energy_q": ("energy of the q motion (passive spring)", lambda r: r.energy_parts["q"]),
    "energy_coupling": (
        "kinetic coupling energy of mass and beam",
        lambda r: r.energy_parts["coupling"],
    ),
    "power_drive": ("power the cart drive feeds into the energy", lambda r: r.power_drive),
    "power_control": ("power the feedback feeds into the energy", lambda r: r.power_control),
    "kp": ("position gain K_p", lambda r: r.gains["kp"]),
    "kq": ("position gain K_q", lambda r: r.gains["kq"]),
    "kdp": ("velocity gain K_dp", lambda r: r.gains["kdp"]),
    "kdq": ("velocity gain K_dq", lambda r: r.gains["kdq"]),
}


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
    scales : Scales or None
        For a run described in SI units: the scales of eq. (2.1); summaries and figures then
        also report seconds and metres, and the NetCDF file carries them.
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
    scales: Scales | None = None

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

    # -- the beam at a point -------------------------------------------------------------
    def _field(self, x: float, derivative: int, basis: ModeBasis | None) -> np.ndarray:
        b = basis_for(self.system) if basis is None else basis
        if int(b.n) != self.n_modes:
            raise ValueError(f"basis has {b.n} modes but the run has {self.n_modes}")
        return beam_field(b, self.alpha, x, derivative)

    def deflection(self, x: float, basis: ModeBasis | None = None) -> np.ndarray:
        """Beam deflection ``v(x, t) = phi(x).alpha(t)`` at the samples (units of l).

        Parameters
        ----------
        x : float
            Position along the beam, in [0, 1] (units of l).
        basis : ModeBasis, optional
            The basis the run used, if it was a user basis (``simulate(..., basis=b)``); by
            default the modes of ``system.boundary`` (:func:`beamcart.basis.basis_for`).

        Returns
        -------
        numpy.ndarray
            Shape ``(len(t),)``; relative to the supports (the clamp for the cantilever).
        """
        return self._field(x, 0, basis)

    def slope(self, x: float, basis: ModeBasis | None = None) -> np.ndarray:
        """Beam slope ``dv/dx (x, t)`` at the samples (rad); parameters as :meth:`deflection`."""
        return self._field(x, 1, basis)

    def moment(self, x: float, basis: ModeBasis | None = None) -> np.ndarray:
        """Bending moment ``M(x, t) = E I d2v/dx2`` at the samples (units of E I / l).

        Sign: ``M`` has the sign of the curvature (positive when the beam bends concave towards
        positive v). The modal series of the moment converges more slowly than the deflection's
        (as ``k_n^-2`` under a point load); check it against the number of modes. Parameters as
        :meth:`deflection`.

        Returns
        -------
        numpy.ndarray
            Shape ``(len(t),)``.
        """
        return self._field(x, 2, basis)

    def shear(self, x: float, basis: ModeBasis | None = None) -> np.ndarray:
        """Shear force ``V(x, t) = dM/dx = E I d3v/dx3`` at the samples (units of E I / l^2).

        The sign follows ``V = dM/dx`` (:meth:`moment`). The modal series of the shear converges
        slowly (as ``k_n^-1`` under a point load, and not at all at the load itself, where the
        exact shear jumps); use it away from the cart and check it against the number of modes.
        Needs the third derivative of the modes: a user :class:`~beamcart.basis.ModeBasis`
        cannot give it. Parameters as :meth:`deflection`.

        Returns
        -------
        numpy.ndarray
            Shape ``(len(t),)``.
        """
        return self._field(x, 3, basis)

    def at_points(self, outputs: Outputs, basis: ModeBasis | None = None) -> dict[str, np.ndarray]:
        """Return the quantities of ``outputs`` at its points (:meth:`deflection`, ...).

        Parameters
        ----------
        outputs : Outputs
            Points and quantities.
        basis : ModeBasis, optional
            As :meth:`deflection`.

        Returns
        -------
        dict
            ``quantity -> array (len(t), len(outputs.x))``, nondimensional (eq. 2.1).
        """
        out: dict[str, np.ndarray] = {}
        for q in outputs.quantities:
            d = POINT_QUANTITIES[q][0]
            cols = [self._field(float(x), d, basis) for x in outputs.x]
            out[q] = np.column_stack(cols) if cols else np.zeros((self.t.size, 0))
        return out

    def static_deflection_max(self, x: float, basis: ModeBasis | None = None) -> float:
        """Return the largest static ``|v(x)|`` with the load at rest at any ``s(t)`` of the run.

        The reference of a dynamic amplification factor (:meth:`point_summary`): the static
        state of :func:`beamcart.model.static_state` (the same modes; the beam's own weight
        included when ``system.self_weight``) with the load at each sampled cart position. For
        a load crossing a simply supported beam at ``x = 0.5`` it is ``P L^3 / (48 E I)``.

        Parameters
        ----------
        x : float
            Position along the beam, in [0, 1].
        basis : ModeBasis, optional
            As :meth:`deflection`.

        Returns
        -------
        float
            Units of l; 0 without gravity.
        """
        from ..model.kernel import static_state

        b = basis_for(self.system) if basis is None else basis
        sy = self.system
        if sy.gravity == 0.0 or self.t.size == 0:
            return 0.0
        phi_x = np.asarray(b.eval(float(x), 0), dtype=float)
        n = self.n_modes
        s = np.unique(self.s)
        # static_state is linear in phi(s): alpha(s) = alpha(s_0) - gravity m (phi(s) - phi(s_0))
        # / K, so one call gives the beam's own part and the load's part is vectorised
        alpha0 = static_state(sy, float(s[0]), b)[2 : n + 2]
        stiff = sy.stiffness_scale * np.asarray(b.stiffness(), dtype=float)
        phis = np.asarray(b.eval(s, 0), dtype=float).reshape(s.size, n)
        alpha = alpha0 - sy.gravity * sy.m * (phis - phis[0]) / stiff
        return float(np.max(np.abs(alpha @ phi_x)))

    def point_summary(self, outputs: Outputs, basis: ModeBasis | None = None) -> dict[str, Any]:
        """Return the maxima of the point signals and the dynamic amplification (JSON-ready).

        Parameters
        ----------
        outputs : Outputs
            Points and quantities.
        basis : ModeBasis, optional
            As :meth:`deflection`.

        Returns
        -------
        dict
            ``{"x": [...], <quantity>: {"max_abs", "t_max", "final"}}``, one list entry per
            point, nondimensional. With gravity, ``"deflection"`` also has ``"static_max_abs"``
            (:meth:`static_deflection_max`) and ``"daf"``, the ratio ``max_t |v(x, t)| /
            static_max_abs`` (the dynamic amplification factor of the bridge literature when
            ``self_weight`` is False and the beam starts undeflected); None where the static
            deflection is 0 (at a support).
        """
        values = self.at_points(outputs, basis)
        out: dict[str, Any] = {"x": list(outputs.x)}
        for q, v in values.items():
            if v.shape[0] == 0:
                nan = [float("nan")] * len(outputs.x)
                out[q] = {"max_abs": nan, "t_max": nan, "final": nan}
                continue
            i = np.argmax(np.abs(v), axis=0)
            out[q] = {
                "max_abs": [float(abs(v[k, j])) for j, k in enumerate(i)],
                "t_max": [float(self.t[k]) for k in i],
                "final": [float(x) for x in v[-1]],
            }
        if "deflection" in out and self.system.gravity > 0.0:
            st = [self.static_deflection_max(x, basis) for x in outputs.x]
            d = out["deflection"]
            d["static_max_abs"] = st
            d["daf"] = [
                mx / s if s > 1e-14 * max(max(st), 1e-300) else None
                for mx, s in zip(d["max_abs"], st, strict=True)
            ]
        return out

    # -- contact between the load and the beam -------------------------------------------
    def contact_force(self, basis: ModeBasis | None = None) -> np.ndarray:
        """Force the load presses on the beam with, at the samples (units of E I / l^2).

        Towards negative v (the weight's direction), so a negative value means the beam would
        have to pull the load down: it would lift off (U. Lee, "Separation between the flexible
        structure and the moving mass sliding on it", J. Sound Vib. 209(5), 1998). By load
        model (:func:`beamcart.model.contact_force_at_frame`): rigid mass ``m (gravity +
        d^2 v(s(t), t) / dt^2)``; moving force ``m gravity``; spring-mass the force of the q
        suspension on the cart, ``-m ((omega_q^2 - K_q)(q - q_e) + K_dq q')``.

        Parameters
        ----------
        basis : ModeBasis, optional
            The basis the run used, if a user basis (default :func:`beamcart.basis.basis_for`).

        Returns
        -------
        numpy.ndarray
            Shape ``(len(t),)``.
        """
        if self.system.load == "spring_mass":  # the gains of the run are stored per sample
            sy = self.system
            wq2 = sy.omega_q**2 - self.gains["kq"]
            return -sy.m * (wq2 * (self.q - sy.q_e) + self.gains["kdq"] * self.qdot)
        from ..model.kernel import make_kernel

        kern = make_kernel(self.system, self.motion, None, basis=basis)
        return np.array([kern.contact_force(t, y) for t, y in zip(self.t, self.y, strict=True)])

    def separations(self, basis: ModeBasis | None = None) -> list[tuple[float, float]]:
        """Time intervals in which the contact force is negative (the load would lift off).

        The ends are the zero crossings of :meth:`contact_force`, linearly interpolated between
        samples; an interval open at the start or the end of the run begins at ``t[0]`` or
        ends at ``t[-1]``.

        Parameters
        ----------
        basis : ModeBasis, optional
            As :meth:`contact_force`.

        Returns
        -------
        list of (float, float)
            Empty when the load stays in contact throughout.
        """
        f = self.contact_force(basis)
        t = self.t
        neg = f < 0.0
        out: list[tuple[float, float]] = []
        start: float | None = float(t[0]) if neg[0] else None
        for i in range(1, t.size):
            if neg[i] != neg[i - 1]:
                tc = float(t[i - 1] + (t[i] - t[i - 1]) * f[i - 1] / (f[i - 1] - f[i]))
                if neg[i]:
                    start = tc
                else:
                    assert start is not None
                    out.append((start, tc))
                    start = None
        if start is not None:
            out.append((start, float(t[-1])))
        return out

    def when(self, t: float) -> str:
        """Name a moment of the run for a message: its time and the cart's position.

        Parameters
        ----------
        t : float
            Nondimensional time.

        Returns
        -------
        str
            ``"t = 12.5 (s = 0.42)"``; for a run with :attr:`scales` also in SI,
            ``"t = 12.5 = 6.7 s (s = 0.42 = 5.04 m)"``.
        """
        s = float(self.motion.position(t))
        sc = self.scales
        if sc is None:
            return f"t = {t:.6g} (s = {s:.4g})"
        return f"t = {t:.6g} = {sc.time_to_si(t):.4g} s (s = {s:.4g} = {s * sc.length:.4g} m)"

    def check_contact(self, on_separation: str = "warn", basis: ModeBasis | None = None) -> None:
        """Warn about, or refuse, a run in which the load would lift off the beam.

        The model keeps the load on the beam whatever the contact force (the rigid mass and the
        force are bilateral constraints); this checks the run afterwards.

        Parameters
        ----------
        on_separation : {"warn", "raise", "ignore"}
            What to do when :meth:`separations` is not empty.
        basis : ModeBasis, optional
            As :meth:`contact_force`.

        Raises
        ------
        ValueError
            If ``on_separation`` is ``"raise"`` and the load would lift off, or is not one of
            the three names.
        """
        if on_separation not in ("warn", "raise", "ignore"):
            raise ValueError(
                f"on_separation = {on_separation!r} is not one of 'warn', 'raise', 'ignore'"
            )
        if on_separation == "ignore":
            return
        sep = self.separations(basis)
        if not sep:
            return
        t0, t1 = sep[0]
        msg = (
            f"the contact force is negative (the load would lift off) on {len(sep)} interval(s), "
            f"first from {self.when(t0)} to t = {t1:.6g}"
            + ("" if self.scales is None else f" = {self.scales.time_to_si(t1):.4g} s")
            + "; the model keeps it on the beam, so the response past there is not physical"
        )
        if on_separation == "raise":
            raise ValueError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=2)

    # -- summaries & export --------------------------------------------------------------
    def summary(
        self, outputs: Outputs | None = None, basis: ModeBasis | None = None
    ) -> dict[str, Any]:
        """Max and final amplitudes and the solver statistics (JSON-ready).

        ``p``, ``q``, ``tip`` and ``energy``; where the right end is supported (the tip does
        not move) also ``midspan``, the deflection at x = 1/2 (the response plot's panel).

        Parameters
        ----------
        outputs : Outputs, optional
            Points along the beam: adds ``"points"`` (:meth:`point_summary`), also in SI under
            ``"si"`` for a run with scales.
        basis : ModeBasis, optional
            As :meth:`deflection`.

        Returns
        -------
        dict
        """

        def amp(x: np.ndarray) -> dict[str, float]:
            if x.size == 0:
                return {"max_abs": float("nan"), "final": float("nan")}
            return {"max_abs": float(np.max(np.abs(x))), "final": float(x[-1])}

        out: dict[str, Any] = {
            "t_final": float(self.t[-1]) if self.t.size else 0.0,
            "samples": int(self.t.size),
            "p": amp(self.p),
            "q": amp(self.q),
            "tip": amp(self.tip),
            "energy": amp(self.energy),
            "solver": self.stats.to_dict(),
        }
        beam = ["tip"]
        if supports(self.system.boundary)[1] != "free":  # the tip does not move: the midspan
            out["midspan"] = amp(self.deflection(0.5, basis))
            beam.append("midspan")
        if self.options.on_separation != "ignore":  # asked for: the lift-off intervals
            out["separations"] = [list(iv) for iv in self.separations(basis)]
        sc = self.scales
        if sc is not None:  # the same in SI units
            e_j = sc.energy  # rho A l^3 / tau^2
            out["si"] = {
                "t_final_s": out["t_final"] * sc.time,
                **{
                    f"{k}_m": {kk: v * sc.length for kk, v in out[k].items()}
                    for k in ("p", "q", *beam)
                },
                "energy_J": {kk: v * e_j for kk, v in out["energy"].items()},
                "scales": {"length_m": sc.length, "time_s": sc.time, "mass_kg": sc.mass},
            }
        if outputs is not None and outputs.x:
            pts = self.point_summary(outputs, basis)
            out["points"] = pts
            if sc is not None:
                out["si"]["points"] = _points_in_si(pts, sc)
        return out

    def attrs(self) -> dict[str, Any]:
        """Metadata recorded with every export: the run's inputs once, its statistics, its hash.

        Returns
        -------
        dict
            ``beamcart_version``; ``config_sha256``; ``config``, the JSON of the canonical
            inputs that hash covers (:func:`run_record`: the sections ``system``, ``motion``,
            ``initial``, ``controller``, ``solver`` as a config file has them, so
            ``beamcart.fileio.digest`` of it is ``config_sha256``, except for a run on a user
            basis, whose table is not stored); ``solver``, the statistics (JSON);
            ``complete`` (0/1); for an SI run the scales ``scale_length_m``,
            ``scale_time_s``, ``scale_mass_kg``.
        """
        record = run_record(self.system, self.motion, self.initial, self.controller, self.options)
        return provenance.record(
            {
                "config_sha256": self.config_sha256,
                "config": json.dumps(record),
                "solver": json.dumps(self.stats.to_dict()),
                "complete": int(self.complete),
                **(
                    {}
                    if self.scales is None
                    else {
                        "scale_length_m": self.scales.length,
                        "scale_time_s": self.scales.time,
                        "scale_mass_kg": self.scales.mass,
                    }
                ),
            }
        )

    def to_xarray(
        self, outputs: Outputs | None = None, basis: ModeBasis | None = None
    ) -> xr.Dataset:
        """All signals as an :class:`xarray.Dataset` on coordinate ``t`` (and ``mode``).

        Every variable has ``long_name`` and ``units`` (``"1"``: nondimensional, eq. 2.1; the
        global attributes carry the scales of an SI config, ``scale_time_s`` and
        ``scale_length_m``, to convert back) and the file follows the CF conventions. A run with
        scales (an SI config) also has the auxiliary coordinate ``time`` (s) along ``t``.

        Parameters
        ----------
        outputs : Outputs, optional
            Points along the beam: adds the coordinate ``x`` and one variable ``(t, x)`` per
            quantity (``deflection``, ``slope``, ``moment``, ``shear``). For a run with scales
            (an SI config) these and ``x`` are in SI units (m, rad, N m, N), as the config
            gave the points; otherwise nondimensional.
        basis : ModeBasis, optional
            As :meth:`deflection`.

        Returns
        -------
        xarray.Dataset
        """
        import xarray as xr

        data: dict[str, Any] = {}
        for name, (long_name, _) in VARIABLES.items():
            dims = ("t", "mode") if name in ("alpha", "alphadot") else ("t",)
            data[name] = (dims, self.signal(name), {"long_name": long_name, "units": "1"})
        coords = {
            "t": ("t", self.t, {"long_name": "nondimensional time t / tau", "units": "1"}),
            "mode": (
                "mode",
                np.arange(1, self.n_modes + 1),
                {"long_name": "Galerkin mode number", "units": "1"},
            ),
        }
        if self.scales is not None:  # an SI run: the time in seconds alongside, on the same axis
            coords["time"] = (
                "t",
                self.scales.time_to_si(self.t),
                {"long_name": "time", "units": "s", "standard_name": "time"},
            )
        if outputs is not None and outputs.x:
            sc = self.scales
            xs = np.asarray(outputs.x, dtype=float)
            coords["x"] = (
                "x",
                xs if sc is None else xs * sc.length,
                {"long_name": "position along the beam", "units": "1" if sc is None else "m"},
            )
            for q, v in self.at_points(outputs, basis).items():
                _, long_name, unit = POINT_QUANTITIES[q]
                f = 1.0 if sc is None else point_scale(q, sc)
                units = "1" if sc is None else unit
                data[q] = (("t", "x"), v * f, {"long_name": long_name, "units": units})
        attrs = provenance.netcdf_attrs(self.attrs(), title=RESPONSE_TITLE)
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def signal(self, name: str) -> np.ndarray:
        """One of the signals of :data:`VARIABLES` by name.

        Parameters
        ----------
        name : str
            A key of :data:`VARIABLES` (e.g. ``"tip"``, ``"energy_q"``, ``"kdp"``).

        Returns
        -------
        numpy.ndarray
        """
        if name not in VARIABLES:
            raise ValueError(f"unknown signal {name!r} (one of {', '.join(VARIABLES)})")
        return np.asarray(VARIABLES[name][1](self))

    @classmethod
    def from_netcdf(cls, path: str | Path) -> Result:
        """Read a :class:`Result` written by :meth:`to_netcdf` (``beamcart run``'s response.nc).

        Parameters
        ----------
        path : str or Path
            A NetCDF file written by beamcart.

        Returns
        -------
        Result
            With the same samples, inputs, statistics and hash: :mod:`beamcart.metrics`,
            :mod:`beamcart.spectral` and :meth:`plot` accept it.

        Raises
        ------
        ValueError
            If the file cannot be read or was not written by beamcart.
        """
        import xarray as xr

        from ..model.kernel import DIAG_COLUMNS
        from ..model.motion import motion_from_dict

        try:
            with xr.open_dataset(path, engine="h5netcdf") as ds:
                ds.load()
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: cannot read as NetCDF ({exc})") from None
        a = ds.attrs
        if "beamcart_version" not in a or not ("config" in a or "system" in a):
            raise ValueError(f"{path}: not a beamcart response file (no beamcart attributes)")
        if "solver_options" in a:  # written before issue #23: one attribute per section
            inputs = {k: json.loads(a[k]) for k in ("system", "motion", "initial", "controller")}
            inputs["solver"] = json.loads(a["solver_options"])
        else:
            inputs = json.loads(a["config"])
        y = np.column_stack([ds[v].values for v in ("p", "q", "alpha", "pdot", "qdot", "alphadot")])
        diag = np.column_stack([ds[c].values for c in DIAG_COLUMNS])
        return cls(
            t=ds["t"].values,
            y=y,
            system=System(**inputs["system"]),
            motion=motion_from_dict(inputs["motion"]),
            initial=Initial(**inputs["initial"]),
            controller=inputs["controller"],
            stats=SolverStats(**json.loads(a["solver"])),
            diag=diag,
            options=SolverOptions(**inputs["solver"]),
            config_sha256=str(a.get("config_sha256", "")),
            scales=(
                Scales(
                    length=float(a["scale_length_m"]),
                    time=float(a["scale_time_s"]),
                    mass=float(a["scale_mass_kg"]),
                )
                if "scale_time_s" in a
                else None
            ),
        )

    def to_netcdf(
        self,
        path: str | Path,
        extra_attrs: dict[str, Any] | None = None,
        outputs: Outputs | None = None,
    ) -> Path:
        """Write :meth:`to_xarray` to NetCDF (h5netcdf engine), atomically.

        ``extra_attrs`` are added to the global attributes (e.g. the config hash); ``outputs``
        adds the signals at points (:meth:`to_xarray`). Through
        :func:`beamcart.core.fileio.write_netcdf`: a full disk raises
        :class:`~beamcart.core.fileio.DiskFullError` and leaves ``path`` as it was.
        """
        ds = self.to_xarray(outputs)
        ds.attrs.update(extra_attrs or {})
        enc = {v: {"zlib": True, "complevel": 4} for v in ds.data_vars}
        return write_netcdf(path, ds, enc)

    def plot(self, **kwargs: Any) -> Figure:
        """Time response in the layout of the thesis's Fig. 4.2 (p, q, tip)."""
        from ..viz.plots import response_plot

        return response_plot(self, **kwargs)

    def animate(self, out: str | Path, **kwargs: Any) -> Any:
        """Render this run as an MP4 or GIF movie: :func:`beamcart.animate.animate`.

        Parameters
        ----------
        out : str or Path
            ``*.mp4`` or ``*.gif``.
        **kwargs
            ``fps``, ``speed``, ``frames``, ``exaggerate``, ``start``, ``stop``, ``basis``, ...
            (:func:`beamcart.animate.animate`).

        Returns
        -------
        beamcart.animate.Movie
        """
        from ..viz.animate import animate

        return animate(self, out, **kwargs)


def _points_in_si(pts: dict[str, Any], sc: Scales) -> dict[str, Any]:
    """:meth:`Result.point_summary` in SI units (``x_m``, ``<quantity>_<unit>``, ``t_max_s``)."""
    out: dict[str, Any] = {"x_m": [x * sc.length for x in pts["x"]]}
    for q, d in pts.items():
        if q == "x":
            continue
        f = point_scale(q, sc)
        unit = POINT_QUANTITIES[q][2].replace(" ", "")
        conv: dict[str, Any] = {
            "max_abs": [v * f for v in d["max_abs"]],
            "t_max_s": [v * sc.time for v in d["t_max"]],
            "final": [v * f for v in d["final"]],
        }
        if "static_max_abs" in d:
            conv["static_max_abs"] = [v * f for v in d["static_max_abs"]]
            conv["daf"] = d["daf"]
        out[f"{q}_{unit}"] = conv
    return out


def load(path: str | Path) -> Result:
    """Read a saved run (``response.nc``): :meth:`Result.from_netcdf`.

    Parameters
    ----------
    path : str or Path
        A NetCDF file written by beamcart.

    Returns
    -------
    Result
    """
    return Result.from_netcdf(path)
