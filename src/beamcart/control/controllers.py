"""Controllers: feedback on the mass (thesis sec. 3.3, Fig. 3.7), one home for all of them.

A controller supplies position gains ``K_p``, ``K_q`` (effective stiffnesses
``omega_p^2 - K_p`` and ``omega_q^2 - K_q`` acting on ``p - p_e`` and ``q - q_e``) and velocity
gains ``K_dp``, ``K_dq`` (damping terms ``K_dp p'`` and ``K_dq q'`` in eqs. 3.7-3.8). Two kinds
plug into :func:`beamcart.simulate`:

* **scheduled** (:class:`Controller`): the gains are known in advance as functions of time,
  handed to the compiled right-hand side as a piecewise polynomial (:mod:`beamcart.piecewise`),
  so any smooth schedule costs the same to evaluate. :class:`ConstantGains` and
  :class:`InternalResonanceController` are of this kind.
* **sampled-data** (:class:`SampledController`): called every ``dt_c`` with the measured signals
  (:class:`Measurement`), it returns :class:`Gains` held constant until the next sample
  (zero-order hold). Both backends stop exactly at the sample instants, so no step straddles a
  change of gains. This is the seam for response-based tuning and observers.

A controller designs from *its own* model of the system; the simulation runs a plant that may
differ (``InternalResonanceController(..., model=nominal)``).

:data:`CONTROLLERS` is the registry the config reads (``[controller] kind = ...``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from scipy.interpolate import CubicSpline

from ..core.memo import Memo
from ..model.linear import MODELS
from ..model.motion import Motion
from ..model.params import GAIN_LIMIT, System, check_real
from .tuning import TuningCurve, tune, tuning_curve

__all__ = [
    "ConstantGains",
    "Controller",
    "Gains",
    "InternalResonanceController",
    "Measurement",
    "SampledController",
    "config_dict",
    "is_sampled",
]


def config_dict(ctl: Any) -> dict[str, Any]:
    """Config form of a controller dataclass: ``kind`` and every field (``model`` if set).

    Fields marked ``metadata={"omit_default": True}`` appear only when they differ from their
    default, so adding such a field leaves the hash of every existing config unchanged.

    Parameters
    ----------
    ctl : dataclass instance
        A controller with a ``kind`` class attribute.

    Returns
    -------
    dict
    """
    out: dict[str, Any] = {"kind": ctl.kind}
    for f in dataclasses.fields(ctl):
        v = getattr(ctl, f.name)
        if f.metadata.get("omit_default") and v == f.default:
            continue  # a field added later: configs that leave it at its default keep their hash
        if isinstance(v, System):
            out[f.name] = v.to_dict()
        elif v is not None:
            out[f.name] = v
    return out


def _check_gains(obj: Any, prefix: str, names: tuple[str, ...]) -> None:
    """Validate and store the gain fields ``names`` of a frozen dataclass (as plain floats)."""
    for name in names:
        value = check_real(f"{prefix}.{name}", getattr(obj, name), lo=-GAIN_LIMIT, hi=GAIN_LIMIT)
        object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class Gains:
    """Gains held by a sampled-data controller until its next sample.

    Parameters
    ----------
    kp, kq : float
        Position gains (effective stiffness ``omega^2 - K`` must stay > 0).
    kdp, kdq : float
        Velocity gains.
    """

    kp: float = 0.0
    kq: float = 0.0
    kdp: float = 0.0
    kdq: float = 0.0

    def __post_init__(self) -> None:
        kp, kq, kdp, kdq = self.kp, self.kq, self.kdp, self.kdq
        lim = GAIN_LIMIT
        if (  # plain floats in range (so finite): what check_real would return, 4x faster
            type(kp) is float
            and type(kq) is float
            and type(kdp) is float
            and type(kdq) is float
            and -lim <= kp <= lim
            and -lim <= kq <= lim
            and -lim <= kdp <= lim
            and -lim <= kdq <= lim
        ):
            if kp == 0.0 or kq == 0.0 or kdp == 0.0 or kdq == 0.0:  # -0.0 becomes 0.0
                for name in ("kp", "kq", "kdp", "kdq"):
                    object.__setattr__(self, name, getattr(self, name) + 0.0)
            return
        _check_gains(self, "gains", ("kp", "kq", "kdp", "kdq"))

    def as_array(self) -> np.ndarray:
        """``[kp, kq, kdp, kdq]`` (the kernel's gain channels).

        Returns
        -------
        numpy.ndarray
        """
        return np.array([self.kp, self.kq, self.kdp, self.kdq])


@dataclass(frozen=True)
class Measurement:
    """Signals a sampled-data controller sees at a sample instant (nondimensional).

    Attributes
    ----------
    t : float
        Time.
    s, sdot, sddot : float
        Cart position, speed and acceleration.
    p, q, pdot, qdot : float
        Mass displacements relative to the cart and their rates.
    tip, tip_rate : float
        Beam tip deflection ``v(1, t)`` and its rate.
    under_cart : float
        Deflection under the cart ``v(s, t)``.
    state : numpy.ndarray
        The full state ``(p, q, alpha, p', q', alpha')`` (for observers and tests).
    """

    t: float
    s: float
    sdot: float
    sddot: float
    p: float
    q: float
    pdot: float
    qdot: float
    tip: float
    tip_rate: float
    under_cart: float
    state: np.ndarray


@runtime_checkable
class Controller(Protocol):
    """A scheduled controller: what :func:`beamcart.simulate` needs of it."""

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
        """Return the gain schedule ``(breaks, coeffs)`` of ``(K_p, K_q)(t)`` on ``[0, t_end]``.

        Parameters
        ----------
        system : System
            The simulated plant.
        motion : Motion
            Cart motion.
        t_end : float
            End of the schedule (units of tau).

        Returns
        -------
        breaks, coeffs : numpy.ndarray
            Two-channel piecewise polynomial (:mod:`beamcart.piecewise`).
        """
        ...

    def to_dict(self) -> dict[str, Any]:
        """Config form, with a ``kind`` key."""
        ...


@runtime_checkable
class SampledController(Protocol):
    """A sampled-data controller: gains from measurements, held for ``dt_c`` (zero-order hold)."""

    @property
    def dt_c(self) -> float:
        """Sampling period (nondimensional time)."""
        ...

    def update(self, measurement: Measurement) -> Gains:
        """Gains to hold from ``measurement.t`` until the next sample."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """Config form, with a ``kind`` key."""
        ...


def is_sampled(controller: Any) -> bool:
    """Tell whether ``controller`` is a sampled-data one (:class:`SampledController`).

    Parameters
    ----------
    controller : object
        Any controller; only the presence of ``update`` and ``dt_c`` attributes is tested.

    Returns
    -------
    bool
        True if it has both, False for a scheduled controller.
    """
    return hasattr(controller, "update") and hasattr(controller, "dt_c")


def check_effective_stiffness(system: System, kp: float, kq: float, when: str = "") -> None:
    """Raise if ``omega_p^2 - kp`` or ``omega_q^2 - kq`` is not positive.

    Parameters
    ----------
    system : System
        The plant.
    kp, kq : float
        Position gains.
    when : str
        Appended to the message (e.g. ``" at t = 50"``).

    Raises
    ------
    ValueError
        A negative effective stiffness makes the mass statically unstable.
    """
    for name, w2, kk in (("kp", system.omega_p**2, kp), ("kq", system.omega_q**2, kq)):
        if w2 - kk <= 0.0:
            raise ValueError(
                f"controller.{name} = {kk:g}{when} makes the effective stiffness "
                f"omega^2 - {name} = {w2 - kk:g} non-positive; it must be < omega_{name[1]}^2 = "
                f"{w2:g}"
            )


@dataclass(frozen=True)
class ConstantGains:
    """Fixed gains: ``K_p``, ``K_q`` (position) and ``K_dp``, ``K_dq`` (velocity).

    ``omega_p^2 - kp`` and ``omega_q^2 - kq`` must stay positive (a negative effective
    stiffness makes the mass statically unstable); this is checked by :func:`beamcart.simulate`.

    Parameters
    ----------
    kp, kq : float
        Position gains: they lower the effective spring stiffnesses to ``omega^2 - K``.
    kdp, kdq : float
        Velocity gains (damping of p and q), >= 0 for damping.
    """

    kind: ClassVar[str] = "constant"
    kp: float = 0.0
    kq: float = 0.0
    kdp: float = 0.0
    kdq: float = 0.0

    def __post_init__(self) -> None:
        _check_gains(self, "controller", ("kp", "kq", "kdp", "kdq"))

    def schedule(
        self, system: System, motion: Motion, t_end: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """One constant piece ``(K_p, K_q)`` on ``[0, t_end]``.

        Parameters
        ----------
        system : System
            The plant (for the stiffness check).
        motion : Motion
            Unused.
        t_end : float
            End of the schedule.

        Returns
        -------
        breaks, coeffs : numpy.ndarray
        """
        check_effective_stiffness(system, self.kp, self.kq)
        return np.array([0.0, max(t_end, 1.0)]), np.array([[[self.kp, self.kq]]])

    def to_dict(self) -> dict[str, Any]:
        """Config form.

        Returns
        -------
        dict
        """
        return config_dict(self)


def tuning_grid(motion: Motion, t_end: float, dt: float) -> list[np.ndarray]:
    """Per-piece time grids (pieces of the motion where s'' is smooth), spacing <= dt."""
    edges = [b for b in motion.breaks if 0.0 <= b < t_end] + [min(t_end, motion.t_end)]
    edges = sorted(set(edges))
    grids = []
    for a, b in itertools.pairwise(edges):
        if b - a <= 0:
            continue
        n = max(4, math.ceil((b - a) / dt) + 1)
        grids.append(np.linspace(a, b, n))
    return grids


@dataclass(frozen=True)
class InternalResonanceController:
    """Position gains that keep the mass tuned along the path, plus velocity damping (Fig. 3.7).

    On a grid along the motion, ``omega_q*(t)`` and ``omega_p*(t) = 2 Omega_3(t)`` are computed
    (:func:`tune`) and the gains ``K_q = omega_q^2 - omega_q*^2``, ``K_p = omega_p^2 - omega_p*^2``
    are interpolated by C2 cubic splines, one per piece of the motion profile: the schedule is
    smooth except where the prescribed acceleration itself jumps (e.g. at t1, t2 of a trapezoid),
    so it adds no kinks for the adaptive integrator. After the motion ends, the gains hold.

    Parameters
    ----------
    kdp, kdq : float
        Velocity feedback gains (damping) on p and q, >= 0 for damping.
    tuning : {"one_mode", "n_mode"}
        Model used for the tuning (the thesis: one mode).
    grid_dt : float
        Largest spacing of the tuning grid (time units).
    model : System, optional
        The controller's own model of the system, from which it designs the schedule; default
        (None): the simulated plant itself (a perfect model). A plant that differs from its model
        (``System.stiffness_scale``, ``m``) is simulated by passing the plant to
        :func:`beamcart.simulate` and the nominal system here.
    detune_p, detune_q : float
        Fixed relative detuning of the targets: the schedule aims at
        ``(1 + detune_p) omega_p*`` and ``(1 + detune_q) omega_q*`` instead of the exact internal
        resonance (0, the default, is exact tuning). In (-1, 1); used by
        :func:`beamcart.design.optimize_gains` to test whether exact tuning is optimal.
    """

    kind: ClassVar[str] = "internal_resonance"
    kdp: float = 0.0
    kdq: float = 0.0
    tuning: str = "one_mode"
    grid_dt: float = 2.0
    model: System | None = None
    detune_p: float = field(default=0.0, metadata={"omit_default": True})
    detune_q: float = field(default=0.0, metadata={"omit_default": True})

    def __post_init__(self) -> None:
        _check_gains(self, "controller", ("kdp", "kdq"))
        for name in ("detune_p", "detune_q"):
            v = check_real(f"controller.{name}", getattr(self, name), lo=-1.0, hi=1.0)
            if abs(v) == 1.0:
                raise ValueError(f"controller.{name} = {v:g} must lie in (-1, 1)")
            object.__setattr__(self, name, v)
        if self.tuning not in MODELS:
            raise ValueError(
                f"controller.tuning = {self.tuning!r} is not one of {', '.join(MODELS)}"
            )
        object.__setattr__(
            self, "grid_dt", check_real("controller.grid_dt", self.grid_dt, lo=1e-3, hi=1e4)
        )
        if self.model is not None and not isinstance(self.model, System):
            raise ValueError(f"controller.model must be a beamcart.System, got {self.model!r}")

    def design_model(self, plant: System) -> System:
        """Return the system the targets are computed for: :attr:`model`, or the plant if None.

        Parameters
        ----------
        plant : System
            The simulated system.

        Returns
        -------
        System
        """
        return plant if self.model is None else self.model

    def targets(self, system: System, motion: Motion, t: np.ndarray) -> TuningCurve:
        """Compute the tuning curve (target omega_q*, omega_p*) of the design model at ``t``.

        Parameters
        ----------
        system : System
            The plant (used only if :attr:`model` is None).
        motion : Motion
            Cart motion.
        t : numpy.ndarray
            Times.

        Returns
        -------
        TuningCurve
        """
        return tuning_curve(self.design_model(system), motion, t, self.tuning)

    def schedule(
        self, system: System, motion: Motion, t_end: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gain schedule ``(breaks, coeffs)`` of ``(K_p, K_q)(t)``; the targets are cached.

        Parameters
        ----------
        system : System
            The plant. The targets come from :attr:`model` (default: the plant itself); the
            gains ``K = omega^2 - omega*^2`` use the design model's passive springs, which the
            controller believes the plant has.
        motion : Motion
            Cart motion.
        t_end : float
            End of the schedule.

        Returns
        -------
        breaks, coeffs : numpy.ndarray
            Two-channel piecewise polynomial (:mod:`beamcart.piecewise`).

        Notes
        -----
        The targets omega_q*(t), omega_p*(t) depend on m, n_modes, formulation, stiffness scale,
        the tuning model, the motion and the grid, not on the passive springs or the velocity
        gains, so a sweep over gains computes them once per process.
        """
        system = self.design_model(system)
        from .tuning import check_tuning_points

        check_tuning_points(
            int(min(t_end, max(motion.t_end, 0.0)) / self.grid_dt) + 2,
            self.tuning,
            f"controller.grid_dt = {self.grid_dt:g} over the motion",
        )
        key = (
            system.m,
            system.n_modes,
            system.formulation,
            system.stiffness_scale,
            self.tuning,
            self.grid_dt,
            float(t_end),
            motion.breaks.tobytes(),
            motion.coeffs.tobytes(),
        )
        targets = cached_targets(key, system, motion, float(t_end), self.tuning, self.grid_dt)
        if self.detune_p or self.detune_q:
            fp, fq = 1.0 + self.detune_p, 1.0 + self.detune_q
            pieces, rest = targets
            targets = (
                [(g, fp * wp, fq * wq) for g, wp, wq in pieces],
                None if rest is None else (fp * rest[0], fq * rest[1]),
            )
        return schedule_from_targets(system, targets, float(t_end))

    def to_dict(self) -> dict[str, Any]:
        """Config form, with ``kind``; ``model`` (a dict) only when one is set.

        Returns
        -------
        dict
        """
        return config_dict(self)


#: Tuning targets per controller tuning and path (:func:`cached_targets`).
_TARGETS = Memo("control.targets", 64)


def clear_target_cache() -> None:
    """Forget the cached tuning targets (benchmarks time a cold gain schedule with it)."""
    _TARGETS.clear()


def cached_targets(
    key: tuple[Any, ...], system: System, motion: Motion, t_end: float, tuning: str, grid_dt: float
) -> Any:
    """Tuning targets per motion piece ``[(grid, omega_p*, omega_q*)]`` and the rest value."""
    return _TARGETS.get_or_compute(key, lambda: _targets(system, motion, t_end, tuning, grid_dt))


def _targets(system: System, motion: Motion, t_end: float, tuning: str, grid_dt: float) -> Any:
    grids = tuning_grid(motion, t_end, grid_dt)
    pieces = []
    for g in grids:
        cur = tuning_curve(system, motion, g, tuning)
        pieces.append((g, cur.omega_p, cur.omega_q))
    rest = None
    if not grids or t_end > motion.t_end:
        fin = tune(system, motion.position(motion.t_end if grids else 0.0), 0.0, 0.0, tuning)
        rest = (fin.omega_p, fin.omega_q)
    return (pieces, rest)


def schedule_from_targets(
    system: System, targets: Any, t_end: float
) -> tuple[np.ndarray, np.ndarray]:
    """Splines of K_p = omega_p^2 - omega_p*^2, K_q = omega_q^2 - omega_q*^2 per motion piece."""
    pieces, rest = targets
    wp2, wq2 = system.omega_p**2, system.omega_q**2
    if not pieces:  # the cart never moves (e.g. Stationary): one constant tuning
        const = [wp2 - rest[0] ** 2, wq2 - rest[1] ** 2]
        return np.array([0.0, max(t_end, 1.0)]), np.array([[const]])
    breaks: list[float] = []
    coeffs: list[np.ndarray] = []
    for g, wp_t, wq_t in pieces:
        spl = CubicSpline(g, np.column_stack([wp2 - wp_t**2, wq2 - wq_t**2]), bc_type="not-a-knot")
        # scipy: c[power (descending), piece, channel] -> ours: [piece, power ascending, channel]
        coeffs.append(np.transpose(spl.c[::-1], (1, 0, 2)))
        breaks.extend(g[:-1].tolist())
    last = float(pieces[-1][0][-1])
    breaks.append(last)
    c = np.concatenate(coeffs, axis=0)
    if rest is not None:  # cart at rest after the motion: hold the final values
        tail = np.zeros((1, c.shape[1], 2))
        tail[0, 0] = [wp2 - rest[0] ** 2, wq2 - rest[1] ** 2]
        c = np.concatenate([c, tail], axis=0)
        breaks.append(max(t_end, last + 1.0))
    return np.asarray(breaks), np.ascontiguousarray(c)
