"""Design the suppressor: objectives, constraints, a global + local optimiser, optimal gains.

The thesis picks the damping gains ``K_dp``, ``K_dq`` by trial (0.3/0.3, 0.3/0.9). This module
finds the gains that suppress fastest within the hardware's limits and maps how good every other
choice is (``docs/design.md``).

**Objectives** (computed from a :class:`~beamcart.Result` by :func:`evaluate`; smaller is
better):

* ``"beam_energy"`` (default): the time integral of the beam's mechanical energy (kinetic +
  strain, the ``beam`` part of :attr:`Result.energy_parts_effective`) over the run,
  ``J = int_0^T E_beam dt`` (trapezoid rule on the samples; units of ``E I / l`` times tau). It is
  smooth in the gains and counts both how much vibration there is and how long it lasts;
* ``"settling"``: the 5 % settling time of the tip envelope (:func:`beamcart.metrics.settling_time`,
  window 10), capped at the end of the run when the envelope never settles (piecewise constant in
  the gains: a local search on it stalls on plateaus; use it on a grid);
* ``"tip_envelope"``: the tip envelope (:func:`beamcart.metrics.envelope`) at ``objective_time``
  (default 200).

**Constraints** (hardware limits; each an upper bound on a peak over the run):

* ``"stroke_p"``, ``"stroke_q"``: ``max |p - p_e|``, ``max |q - q_e|``, the mass's travel on its
  springs relative to the cart (units of l);
* ``"force_p"``, ``"force_q"``: the peak actuator force ``m |K_q (q - q_e) - K_dq q'|`` (and the p
  analogue), per unit ``E I / l^2``. This is the part of the spring force the feedback adds: the
  equations (3.7)-(3.8) carry ``(omega_q^2 - K_q)(q - q_e) + K_dq q'``, so the actuator supplies
  ``K_q (q - q_e) - K_dq q'``. (Issue #11 writes ``K_q (q - q_e) + K_dq q'``; the sign of the
  damping term follows from the equations, and only the magnitude is constrained.)

**Optimiser** (:func:`minimize`): a global stage on a grid (or a scrambled Sobol sample) of the
box, evaluated in parallel through :func:`beamcart.executors.run_items`, then a bounded
Nelder-Mead refinement from the best feasible point in variables scaled to [0, 1]. Constraints
enter the local stage as an exact L1 penalty on the normalised margins ``value / limit - 1``,
weighted by ``penalty`` times the objective's scale, so the constrained optimum is a minimum of the
penalised function (for a weight above the Lagrange multiplier) rather than an approximation of
it. Nelder-Mead needs no gradients, copes with the kinks of an H-infinity norm or an envelope, and
in two or four variables costs a few dozen runs.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.integrate import trapezoid

from ..control.controllers import InternalResonanceController, config_dict
from ..core.executors import (
    INTERRUPTED_MESSAGE,
    check_workers,
    interruptible,
    run_items,
    stop_requested,
)
from ..model.motion import Motion
from ..model.params import Initial, System, check_real
from ..solvers.options import SolverOptions
from ..solvers.result import Result
from .metrics import envelope, settling_time

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr

__all__ = [
    "CONSTRAINTS",
    "DESIGN_VARIABLES",
    "OBJECTIVES",
    "THESIS_GAINS",
    "GainDesign",
    "Minimum",
    "evaluate",
    "minimize",
    "optimize_gains",
]

#: Objectives :func:`evaluate` computes (the first is the default).
OBJECTIVES = ("beam_energy", "settling", "tip_envelope")
#: Quantities that can be bounded, with their units (nondimensional).
CONSTRAINTS = {
    "stroke_p": "l",
    "stroke_q": "l",
    "force_p": "E I / l^2",
    "force_q": "E I / l^2",
}
#: Design variables of :func:`optimize_gains`: the damping gains and the relative detunings of
#: the internal-resonance controller (its fields), with the range each may take.
DESIGN_VARIABLES = {
    "kdp": (0.0, 1e3),
    "kdq": (0.0, 1e3),
    "detune_p": (-0.5, 0.5),
    "detune_q": (-0.5, 0.5),
}
#: A constraint ``g(x) >= 0`` counts as met when ``g(x) >= -FEASIBILITY_TOL`` (the local
#: methods approach an active constraint to about this; margins are normalised to the limit).
FEASIBILITY_TOL = 1e-8
#: Restarts of the Nelder-Mead stage (each from the last result, with a simplex 10x smaller).
NM_RESTARTS = 4
#: Local stages of :func:`minimize`.
LOCAL_METHODS = ("nelder-mead", "cobyqa", None)
#: The thesis's damping gains (Table 4.1): set 2 and set 4.
THESIS_GAINS = {"set2": {"kdp": 0.3, "kdq": 0.3}, "set4": {"kdp": 0.3, "kdq": 0.9}}
#: Default bounds of the gains (issue #11).
DEFAULT_BOUNDS = {"kdp": (0.0, 3.0), "kdq": (0.0, 3.0)}


# ------------------------------------------------------------------------- objectives
def evaluate(
    result: Result,
    objective_time: float = 200.0,
    *,
    window: float = 10.0,
    fraction: float = 0.05,
) -> dict[str, Any]:
    """Every objective and constrained quantity of one run.

    Parameters
    ----------
    result : Result
        A simulation.
    objective_time : float
        Time of the ``tip_envelope`` objective.
    window : float
        Envelope window (units of tau), as :mod:`beamcart.metrics`.
    fraction : float
        Settling threshold (fraction of the initial tip envelope).

    Returns
    -------
    dict
        ``beam_energy``, ``settling`` (capped at the end of the run, with ``settled`` telling
        whether it was reached), ``tip_envelope`` (NaN past the record), ``stroke_p``,
        ``stroke_q``, ``force_p``, ``force_q`` (see the module docstring), ``complete``.
    """
    t = result.t
    sysm = result.system
    g = result.gains
    e_beam = result.energy_parts_effective["beam"]
    dp, dq = result.p - sysm.p_e, result.q - sysm.q_e
    st = settling_time(t, result.tip, fraction, window)
    if t.size and t[0] <= objective_time <= t[-1] + 1e-9:
        env = envelope(t, result.tip, window)
        tip_env = float(env[int(np.argmin(np.abs(t - objective_time)))])
    else:
        tip_env = math.nan
    return {
        "beam_energy": float(trapezoid(e_beam, t)) if t.size > 1 else math.nan,
        "settling": float(t[-1]) if st is None else st,
        "settled": st is not None,
        "tip_envelope": tip_env,
        "stroke_p": float(np.max(np.abs(dp))),
        "stroke_q": float(np.max(np.abs(dq))),
        "force_p": float(np.max(np.abs(sysm.m * (g["kp"] * dp - g["kdp"] * result.pdot)))),
        "force_q": float(np.max(np.abs(sysm.m * (g["kq"] * dq - g["kdq"] * result.qdot)))),
        "complete": bool(result.complete),
    }


# -------------------------------------------------------------------------- optimiser
@dataclass(frozen=True)
class Minimum:
    """What :func:`minimize` found.

    Attributes
    ----------
    x : dict of str to float
        The minimiser.
    fun : float
        The objective there (unpenalised).
    nfev : int
        Evaluations of the objective (global + local).
    points : list of (dict, float)
        Every evaluated point and its objective, global stage first.
    success : bool
        Whether the local stage converged (or the global stage alone was asked for).
    message : str
        The local stage's message.
    feasible : bool
        Whether the constraints hold at ``x`` (True without constraints).
    global_best : dict of str to float
        The best point of the global stage (where the local stage started).
    timings : dict of str to float
        Wall seconds of the ``global`` and ``local`` stages.
    """

    x: dict[str, float]
    fun: float
    nfev: int
    points: list[tuple[dict[str, float], float]]
    success: bool
    message: str
    feasible: bool = True
    global_best: dict[str, float] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)


def _check_bounds(bounds: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    if not isinstance(bounds, Mapping) or not bounds:
        raise ValueError(f"bounds must be a non-empty mapping name -> (lo, hi), got {bounds!r}")
    out = {}
    for name, b in bounds.items():
        try:
            lo, hi = b
        except (TypeError, ValueError):
            raise ValueError(f"bounds[{name!r}] = {b!r} must be a pair (lo, hi)") from None
        lo = check_real(f"bounds[{name!r}] lower", lo)
        hi = check_real(f"bounds[{name!r}] upper", hi)
        if not lo < hi:
            raise ValueError(f"bounds[{name!r}] = ({lo:g}, {hi:g}): the lower must be < the upper")
        out[str(name)] = (lo, hi)
    return out


def _grid_points(
    bounds: dict[str, tuple[float, float]], grid: int | None, samples: int | None, seed: int
) -> list[dict[str, float]]:
    names = list(bounds)
    if samples is not None:
        import warnings

        from scipy.stats import qmc

        with warnings.catch_warnings():  # a non-power of 2 is allowed (documented), not warned
            warnings.simplefilter("ignore", UserWarning)
            u = qmc.Sobol(d=len(names), scramble=True, seed=seed).random(samples)
    else:
        g = int(grid or 0)
        axes = [np.linspace(0.0, 1.0, g)] * len(names)
        u = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(names))
    lo = np.array([bounds[n][0] for n in names])
    width = np.array([bounds[n][1] - bounds[n][0] for n in names])
    return [dict(zip(names, map(float, lo + row * width), strict=True)) for row in u]


def minimize(
    fun: Callable[[dict[str, float]], float],
    bounds: Mapping[str, tuple[float, float]],
    *,
    grid: int | None = 11,
    samples: int | None = None,
    local: str | None = "nelder-mead",
    constraints: Mapping[str, Callable[[dict[str, float]], float]] | None = None,
    penalty: float = 1e3,
    xatol: float = 1e-6,
    fatol: float = 1e-12,
    maxiter: int | None = None,
    evaluate_many: Callable[[list[dict[str, float]]], list[float]] | None = None,
    seed: int = 0,
) -> Minimum:
    """Minimise ``fun`` over a box: a global grid or Sobol stage, then a bounded local search.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> float`` with ``x`` a dict of the variables; NaN counts as worst.
    bounds : mapping
        ``{name: (lo, hi)}``, ``lo < hi``, finite.
    grid : int, optional
        Points per variable of the global grid (>= 2), ``grid ** d`` in all; ignored when
        ``samples`` is given.
    samples : int, optional
        Size of a scrambled Sobol sample instead of the grid (a power of 2 keeps its balance).
    local : {"nelder-mead", "cobyqa", None}
        Local stage, in variables scaled to [0, 1], from the best feasible global point:
        ``"nelder-mead"`` (bounded, initial simplex of one grid spacing, restarted from its
        result with a simplex ten times smaller while that improves, up to
        :data:`NM_RESTARTS` times; constraints by the penalty below, then a COBYQA polish from
        its result, because a simplex stalls on an active constraint's kink; for non-smooth
        objectives such as a peak or an envelope), ``"cobyqa"``
        (SciPy's derivative-free trust-region method with the constraints handled as such,
        initial radius one grid spacing, final radius ``xatol``; for smooth objectives, where it
        needs several times fewer evaluations), or None (keep the global best).
    constraints : mapping, optional
        ``{name: g}``, feasible where ``g(x) >= 0`` (to :data:`FEASIBILITY_TOL`). Infeasible
        global points are ranked after the feasible ones (by violation); Nelder-Mead adds the
        exact L1 penalty ``penalty * scale * sum(max(0, -g))``, ``scale`` = ``|fun|`` at the
        global best; COBYQA takes them as constraints.
    penalty : float
        Weight of that penalty (> 0).
    xatol, fatol : float
        Local stopping tolerances: simplex size in scaled variables, and spread of the simplex's
        values relative to the objective at the global best.
    maxiter : int, optional
        Largest number of local iterations and evaluations per local run (default ``400 d``).
    evaluate_many : callable, optional
        ``evaluate_many(points) -> values`` for the global stage (e.g. parallel); default serial
        calls of ``fun``.
    seed : int
        Seed of the Sobol scrambling.

    Returns
    -------
    Minimum

    Raises
    ------
    ValueError
        For bad bounds, grid, samples, local method or tolerances.
    """
    b = _check_bounds(bounds)
    names = list(b)
    d = len(names)
    if samples is None:
        if isinstance(grid, bool) or not isinstance(grid, int) or not 2 <= grid <= 1001:
            raise ValueError(f"grid = {grid!r} must be an integer in [2, 1001]")
        if grid**d > 1_000_000:
            raise ValueError(f"grid = {grid} gives {grid**d} points in {d} variables (max 1e6)")
    elif isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= 1_000_000:
        raise ValueError(f"samples = {samples!r} must be an integer in [1, 1e6]")
    if local not in LOCAL_METHODS:
        raise ValueError(f"local = {local!r} is not one of {', '.join(map(repr, LOCAL_METHODS))}")
    if maxiter is not None and (
        isinstance(maxiter, bool) or not isinstance(maxiter, int) or maxiter < 1
    ):
        raise ValueError(f"maxiter = {maxiter!r} must be an integer >= 1")
    penalty = check_real("penalty", penalty, lo=0.0, lo_open=True)
    xatol = check_real("xatol", xatol, lo=0.0, lo_open=True, hi=1.0)
    fatol = check_real("fatol", fatol, lo=0.0, lo_open=True)
    cons = dict(constraints or {})
    points: list[tuple[dict[str, float], float]] = []

    def margin(x: dict[str, float]) -> float:
        """Total violation beyond :data:`FEASIBILITY_TOL` (0 when feasible)."""
        viol = 0.0
        for g in cons.values():
            v = float(g(x))
            viol += math.inf if math.isnan(v) else max(0.0, -v)  # NaN: cannot be shown met
        return viol if viol > FEASIBILITY_TOL else 0.0

    t0 = time.perf_counter()
    pts = _grid_points(b, grid, samples, seed)
    vals = list(evaluate_many(pts)) if evaluate_many is not None else [float(fun(p)) for p in pts]
    if len(vals) != len(pts):
        raise ValueError(f"evaluate_many returned {len(vals)} values for {len(pts)} points")
    for p, v in zip(pts, vals, strict=True):
        points.append((p, float(v)))

    def rank(item: tuple[dict[str, float], float]) -> tuple[float, float]:
        x, v = item
        viol = margin(x) if cons else 0.0
        return (viol, v if math.isfinite(v) else math.inf)

    best_x, best_v = min(points, key=rank)
    t_global = time.perf_counter() - t0
    if local is None or not math.isfinite(best_v):
        return Minimum(
            x=dict(best_x),
            fun=best_v,
            nfev=len(points),
            points=points,
            success=math.isfinite(best_v),
            message="global stage only" if local is None else "no finite value on the grid",
            feasible=margin(best_x) == 0.0,
            global_best=dict(best_x),
            timings={"global": t_global, "local": 0.0},
        )
    scale = abs(best_v) if best_v != 0 else 1.0
    lo = np.array([b[n][0] for n in names])
    width = np.array([b[n][1] - b[n][0] for n in names])

    def to_x(u: np.ndarray) -> dict[str, float]:
        uc = np.clip(u, 0.0, 1.0)
        return {n: float(v) for n, v in zip(names, lo + uc * width, strict=True)}

    def phi(u: np.ndarray) -> float:
        x = to_x(u)
        v = float(fun(x))
        points.append((x, v))
        if not math.isfinite(v):
            return math.inf
        return v / scale + (penalty * margin(x) if cons else 0.0)

    u0 = (np.array([best_x[n] for n in names]) - lo) / width
    h = 1.0 / (int(grid or 2) - 1) if samples is None else 1.0 / max(2.0, samples ** (1.0 / d))
    t1 = time.perf_counter()
    # a tiny limit makes the normalised margins huge: their overflow is handled, not a warning
    with np.errstate(over="ignore", invalid="ignore"):
        res = _local(
            local, u0, h, d, fun, cons, points, to_x, phi, margin, scale, xatol, fatol, maxiter
        )
    return _finish(res, points, fun, to_x, margin, best_x, best_v, t_global, t1)


def _local(
    local: str,
    u0: np.ndarray,
    h: float,
    d: int,
    fun: Callable[[dict[str, float]], float],
    cons: dict[str, Callable[[dict[str, float]], float]],
    points: list[tuple[dict[str, float], float]],
    to_x: Callable[[np.ndarray], dict[str, float]],
    phi: Callable[[np.ndarray], float],
    margin: Callable[[dict[str, float]], float],
    scale: float,
    xatol: float,
    fatol: float,
    maxiter: int | None,
) -> Any:
    from scipy.optimize import NonlinearConstraint
    from scipy.optimize import minimize as sp_minimize

    def obj(u: np.ndarray) -> float:
        x = to_x(u)
        v = float(fun(x))
        points.append((x, v))
        return v / scale if math.isfinite(v) else 1e300

    def cobyqa(start: np.ndarray, radius: float) -> Any:
        nl = (
            [NonlinearConstraint(lambda u: [float(g(to_x(u))) for g in cons.values()], 0.0, np.inf)]
            if cons
            else []
        )
        return sp_minimize(
            obj,
            start,
            method="COBYQA",
            bounds=[(0.0, 1.0)] * d,
            constraints=nl,
            options={
                "initial_tr_radius": radius,
                "final_tr_radius": xatol,
                "maxfev": maxiter or 400 * d,
                "maxiter": maxiter or 400 * d,
            },
        )

    if local == "cobyqa":
        res = cobyqa(u0, h)
    else:
        # Nelder-Mead, restarted from its own result with a fresh simplex of a tenth the size
        # until a restart no longer improves: a simplex collapsed on a kink (an active
        # constraint's penalty, the crossing of two peaks) regains the directions it lost
        # (Kelley 1999, "Detection and remediation of stagnation in the Nelder-Mead algorithm")
        start, size = u0, h
        res = None
        for _restart in range(NM_RESTARTS + 1):
            simplex = [start]
            for i in range(d):
                e = np.zeros(d)
                e[i] = size if start[i] + size <= 1.0 else -size
                simplex.append(start + e)
            r = sp_minimize(
                phi,
                start,
                method="Nelder-Mead",
                bounds=[(0.0, 1.0)] * d,
                options={
                    "xatol": xatol,
                    "fatol": fatol,
                    "maxiter": maxiter or 400 * d,
                    "maxfev": maxiter or 400 * d,
                    "initial_simplex": np.array(simplex),
                    "adaptive": d > 2,
                },
            )
            improved = res is None or r.fun < res.fun - fatol
            if res is None or r.fun < res.fun:
                res = r
            if not improved or size <= 10 * xatol:
                break
            start, size = res.x, max(size / 10.0, 10 * xatol)
        if cons:
            # Nelder-Mead stalls where the penalty's kink meets the objective's descent (an
            # active constraint); COBYQA, started there, follows the constraint to its end
            polish = cobyqa(np.clip(res.x, 0.0, 1.0), max(10 * xatol, h / 10.0))
            if margin(to_x(polish.x)) <= margin(to_x(res.x)) and polish.fun <= res.fun:
                res.x = polish.x
    return res


def _finish(
    res: Any,
    points: list[tuple[dict[str, float], float]],
    fun: Callable[[dict[str, float]], float],
    to_x: Callable[[np.ndarray], dict[str, float]],
    margin: Callable[[dict[str, float]], float],
    best_x: dict[str, float],
    best_v: float,
    t_global: float,
    t1: float,
) -> Minimum:
    x_opt = to_x(res.x)
    # the value at the optimum: the evaluation already made there (no extra run)
    v_opt = next((v for x, v in reversed(points) if x == x_opt), None)
    if v_opt is None:
        v_opt = float(fun(x_opt))
        points.append((x_opt, v_opt))
    if not (math.isfinite(v_opt) and margin(x_opt) <= margin(best_x)) or (
        margin(x_opt) == margin(best_x) and v_opt > best_v
    ):
        x_opt, v_opt = dict(best_x), best_v  # the local stage made it no better
    return Minimum(
        x=x_opt,
        fun=v_opt,
        nfev=len(points),
        points=points,
        success=bool(res.success),
        message=str(res.message),
        feasible=margin(x_opt) == 0.0,
        global_best=dict(best_x),
        timings={"global": t_global, "local": time.perf_counter() - t1},
    )


# ---------------------------------------------------------------------- gain design
#: Default time of the ``tip_envelope`` objective (issue #11), clipped to the run's end.
DEFAULT_OBJECTIVE_TIME = 200.0


def _finite(obj: Any) -> Any:
    """Replace non-finite floats by None (strict JSON has no NaN), recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def check_design_bounds(
    bounds: Mapping[str, Any] | None, controller: Any = None
) -> dict[str, tuple[float, float]]:
    """Validate the bounds of :func:`optimize_gains` (names, order and allowed ranges).

    Parameters
    ----------
    bounds : mapping, optional
        ``{variable: (lo, hi)}`` over :data:`DESIGN_VARIABLES`; default :data:`DEFAULT_BOUNDS`.
    controller : object, optional
        The controller whose fields are designed; the variables must be its fields (the
        detunings need an :class:`~beamcart.InternalResonanceController`).

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        For an unknown variable, an inverted or empty interval, or a bound outside the
        variable's range (negative damping, a detuning of -100 % or more).
    """
    b = _check_bounds(DEFAULT_BOUNDS if bounds is None else bounds)
    for name, (lo, hi) in b.items():
        if name not in DESIGN_VARIABLES:
            raise ValueError(
                f"unknown design variable {name!r}; one of {', '.join(DESIGN_VARIABLES)}"
            )
        vlo, vhi = DESIGN_VARIABLES[name]
        if lo < vlo or hi > vhi:
            raise ValueError(
                f"bounds[{name!r}] = ({lo:g}, {hi:g}) must lie within [{vlo:g}, {vhi:g}]"
            )
        if controller is not None and name not in {f.name for f in dataclasses.fields(controller)}:
            raise ValueError(
                f"design variable {name!r} is not a field of the controller "
                f"{type(controller).__name__} (the detunings need kind = internal_resonance)"
            )
    return b


def check_constraints(constraints: Mapping[str, Any] | None) -> dict[str, float]:
    """Validate constraint limits ``{name: limit}`` (names from :data:`CONSTRAINTS`, limit > 0).

    Parameters
    ----------
    constraints : mapping, optional
        Upper limits on peak stroke or force.

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        For an unknown name or a limit that is not a finite number > 0.
    """
    out = {}
    for name, lim in (constraints or {}).items():
        if name not in CONSTRAINTS:
            raise ValueError(f"unknown constraint {name!r}; one of {', '.join(CONSTRAINTS)}")
        out[name] = check_real(f"constraints[{name!r}]", lim, lo=0.0, lo_open=True)
    return out


def _design_point(item: tuple[int, dict[str, float], str], spec: dict[str, Any]) -> dict[str, Any]:
    """Simulate one design point (worker side) and evaluate it; Ctrl-C raises, unrecorded."""
    from ..solvers.simulate import simulate

    index, x, stage = item
    t0 = time.perf_counter()
    ctl = dataclasses.replace(spec["controller"], **x)
    try:
        r = simulate(
            spec["system"], spec["motion"], spec["initial"], None, ctl, solver=spec["solver"]
        )
        rec = evaluate(r, spec["objective_time"])
        rec["message"] = r.stats.message
    except Exception as exc:  # a failing point is recorded as such, not fatal for the design
        rec = {"complete": False, "message": f"{type(exc).__name__}: {exc}"}
    if stop_requested() or (
        not rec["complete"] and str(rec["message"]).startswith(INTERRUPTED_MESSAGE)
    ):
        raise KeyboardInterrupt
    return {"index": index, "stage": stage, **x, **rec, "wall_time_s": time.perf_counter() - t0}


@dataclass(frozen=True)
class GainDesign:
    """The result of :func:`optimize_gains`.

    Attributes
    ----------
    variables : tuple of str
        The design variables, in order.
    bounds : dict
        Their bounds.
    objective : str
        One of :data:`OBJECTIVES`.
    objective_time : float
        Time of the ``tip_envelope`` objective.
    constraints : dict of str to float
        The limits (``{name: upper limit}``).
    optimum : dict of str to float
        The best feasible design found.
    value : float
        The objective there.
    at_optimum : dict
        Every quantity of :func:`evaluate` at the optimum.
    feasible : bool
        Whether the optimum meets every limit.
    points : list of dict
        Every evaluated point: the variables, :func:`evaluate`'s quantities, ``stage``
        (``"global"``, ``"local"`` or ``"reference"``) and ``wall_time_s``.
    references : dict
        The thesis's gain pairs (:data:`THESIS_GAINS`) evaluated on the same run, by name.
    grid : int or None
        Points per variable of the global grid (None for a Sobol sample).
    success : bool
        Whether the local stage converged.
    message : str
        Its message.
    timings : dict of str to float
        Wall seconds: ``global``, ``local``, ``total``.
    base : dict
        The fixed inputs (config form of system, motion, initial, controller and solver).
    settings : dict
        How the search ran (grid or samples, local method, tolerance, budget, executor), so
        that it can be repeated.
    """

    variables: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    objective: str
    objective_time: float
    constraints: dict[str, float]
    optimum: dict[str, float]
    value: float
    at_optimum: dict[str, Any]
    feasible: bool
    points: list[dict[str, Any]]
    references: dict[str, dict[str, Any]]
    grid: int | None
    success: bool
    message: str
    timings: dict[str, float]
    base: dict[str, Any]
    settings: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no point list): what ``design.json`` holds.

        Returns
        -------
        dict
        """
        return _finite(
            {
                "objective": self.objective,
                "objective_time": self.objective_time,
                "variables": list(self.variables),
                "bounds": {k: list(v) for k, v in self.bounds.items()},
                "constraints": dict(self.constraints),
                "optimum": dict(self.optimum),
                "value": self.value,
                "feasible": self.feasible,
                "at_optimum": dict(self.at_optimum),
                "references": {k: dict(v) for k, v in self.references.items()},
                "evaluations": {
                    st: sum(p["stage"] == st for p in self.points)
                    for st in ("global", "local", "reference")
                },
                "grid": self.grid,
                "local_success": self.success,
                "local_message": self.message,
                "timings_s": dict(self.timings),
                "settings": dict(self.settings),
                "base": self.base,
            }
        )

    def _column(self, name: str, stage: str | None = None) -> np.ndarray:
        pts = [p for p in self.points if stage is None or p["stage"] == stage]
        return np.array([float(p.get(name, math.nan)) for p in pts], dtype=float)

    def landscape(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Return the objective over the global grid of the first two variables.

        With more than two variables, each cell holds the best value over the others.

        Returns
        -------
        (x, y, z) or None
            Grid axes of the first two variables and ``z[i, j]`` at ``(x[i], y[j])``; None for
            one variable or a Sobol sample.
        """
        if self.grid is None or len(self.variables) < 2:
            return None
        a, b = self.variables[:2]
        xa = np.linspace(*self.bounds[a], self.grid)
        xb = np.linspace(*self.bounds[b], self.grid)
        z = np.full((xa.size, xb.size), np.nan)
        for p in self.points:
            if p["stage"] != "global":
                continue
            i = int(np.argmin(np.abs(xa - p[a])))
            j = int(np.argmin(np.abs(xb - p[b])))
            v = float(p.get(self.objective, math.nan))
            if math.isfinite(v) and not (z[i, j] <= v):
                z[i, j] = v
        return xa, xb, z

    def _grid_of(self, name: str) -> np.ndarray | None:
        if self.grid is None or len(self.variables) != 2:
            return None
        a, b = self.variables
        xa = np.linspace(*self.bounds[a], self.grid)
        xb = np.linspace(*self.bounds[b], self.grid)
        z = np.full((xa.size, xb.size), np.nan)
        for p in self.points:
            if p["stage"] == "global":
                i = int(np.argmin(np.abs(xa - p[a])))
                j = int(np.argmin(np.abs(xb - p[b])))
                z[i, j] = float(p.get(name, math.nan))
        return z

    def to_xarray(self) -> xr.Dataset:
        """Every evaluated point (dimension ``point``) and, for a 2-D grid, the landscape.

        Returns
        -------
        xarray.Dataset
            CF-style: ``long_name`` and ``units`` on every variable, the summary as JSON in the
            ``design`` attribute.
        """
        import json

        import xarray as xr

        # nondimensional (eq. 2.1): CF units "1", the scale in the long name ("l" would be the
        # litre to a UDUNITS reader, and "tau" or "E I" are no units at all)
        units = {
            "beam_energy": (
                "time integral of the beam's mechanical energy (units of E I / l * tau)",
                "1",
            ),
            "settling": (
                "5 % settling time of the tip envelope, capped at t_end (units of tau)",
                "1",
            ),
            "tip_envelope": (f"tip envelope at t = {self.objective_time:g} (units of l)", "1"),
            "stroke_p": ("peak |p - p_e| (units of l)", "1"),
            "stroke_q": ("peak |q - q_e| (units of l)", "1"),
            "force_p": ("peak actuator force on p (units of E I / l^2)", "1"),
            "force_q": ("peak actuator force on q (units of E I / l^2)", "1"),
            "kdp": ("velocity gain K_dp (units of 1 / tau)", "1"),
            "kdq": ("velocity gain K_dq (units of 1 / tau)", "1"),
            "detune_p": ("relative detuning of omega_p from 2 Omega_3", "1"),
            "detune_q": ("relative detuning of omega_q from omega_q*", "1"),
            "wall_time_s": ("wall time of the evaluation", "s"),
        }
        data: dict[str, Any] = {}
        for name, (ln, un) in units.items():
            if name in self.variables or name not in DESIGN_VARIABLES:
                data[name] = ("point", self._column(name), {"long_name": ln, "units": un})
        data["stage"] = (
            "point",
            np.array([p["stage"] for p in self.points], dtype=str),
            {"long_name": "stage of the search (global, local, reference)"},
        )
        data["complete"] = (
            "point",
            np.array([bool(p.get("complete")) for p in self.points]),
            {"long_name": "the run reached its end (1) or stopped early (0)", "units": "1"},
        )
        coords: dict[str, Any] = {}
        land = self.landscape()
        if land is not None and len(self.variables) == 2:
            a, b = self.variables
            for v, axis in ((a, land[0]), (b, land[1])):
                coords[f"grid_{v}"] = (
                    f"grid_{v}",
                    axis,
                    {"long_name": f"{units[v][0]}, global grid", "units": units[v][1]},
                )
            for name in (*OBJECTIVES, *CONSTRAINTS):
                z = self._grid_of(name)
                ln, un = units[name]
                data[f"landscape_{name}"] = (
                    (f"grid_{a}", f"grid_{b}"),
                    z,
                    {"long_name": f"{ln} on the global grid", "units": un},
                )
        from ..core.provenance import netcdf_attrs

        attrs = netcdf_attrs(
            title="beamcart gain design: objective and constraints at each evaluated point and "
            "on the global grid",
            design=json.dumps(self.to_dict()),
        )
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def plot(self, ax: Any = None, log: bool = True) -> Any:
        """Draw the objective landscape with the optimum, sets 2 and 4 and the limits.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw (default: a new figure).
        log : bool
            Colour by ``log10`` of the objective. The colour levels sit at quantiles of the
            grid's values (so the colour bar is not linear).

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(6.4, 5.0), layout="constrained")
        else:
            fig = ax.figure
        a = self.variables[0]
        b = self.variables[1] if len(self.variables) > 1 else None
        land = self.landscape()
        label = f"log10 {self.objective}" if log else self.objective
        if land is not None and b is not None:
            xa, xb, z = land
            zz = np.log10(z) if log else z
            # levels at quantiles of the values: the region near the optimum, where the values
            # crowd, gets as many colours as the steep flanks
            finite = zz[np.isfinite(zz)]
            levels = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, 25)))
            if levels.size < 2:
                levels = np.array([finite.min() - 1.0, finite.max() + 1.0])
            cs = ax.contourf(xa, xb, zz.T, levels=levels, cmap="viridis")
            fig.colorbar(cs, ax=ax, label=label)
            if len(self.variables) == 2:
                colours = iter(["w", "tab:red", "tab:orange", "tab:pink"])
                for name, lim in self.constraints.items():
                    zc = self._grid_of(name)
                    if zc is not None and np.nanmin(zc) < lim < np.nanmax(zc):
                        col = next(colours)
                        ax.contour(xa, xb, zc.T, levels=[lim], colors=col, linewidths=1.5)
                        ax.plot([], [], color=col, label=f"{name} = {lim:g}")
        elif b is not None:
            glob = [p for p in self.points if p["stage"] == "global"]
            v = np.array([float(p.get(self.objective, math.nan)) for p in glob])
            sc = ax.scatter(
                [p[a] for p in glob],
                [p[b] for p in glob],
                c=np.log10(v) if log else v,
                cmap="viridis",
                s=12,
            )
            fig.colorbar(sc, ax=ax, label=label)
        else:
            glob = sorted((p for p in self.points if p["stage"] == "global"), key=lambda p: p[a])
            ax.plot([p[a] for p in glob], [p.get(self.objective) for p in glob], "o-", ms=3)
            ax.set_yscale("log" if log else "linear")
        loc = [p for p in self.points if p["stage"] == "local"]
        if b is not None:
            ax.plot([p[a] for p in loc], [p[b] for p in loc], ".", color="0.85", ms=3)
            for name, ref in self.references.items():
                ax.plot(ref[a], ref[b], "s", mfc="none", mec="w", ms=8)
                ax.annotate(
                    name, (ref[a], ref[b]), color="w", xytext=(5, 5), textcoords="offset points"
                )
            ax.plot(
                self.optimum[a],
                self.optimum[b],
                "*",
                color="tab:red",
                ms=14,
                label=f"optimum {self.objective} = {self.value:.4g}",
            )
            ax.set_ylabel(b)
        ax.set_xlabel(a)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
        ax.set_title(
            f"gain design: {self.objective}"
            + (f" (t = {self.objective_time:g})" if self.objective == "tip_envelope" else "")
        )
        return fig

    def pareto_front(self, x: str = "stroke_q") -> list[int]:
        """List the non-dominated designs (objective against ``x``) by index in :attr:`points`.

        Parameters
        ----------
        x : str
            A constrained quantity (:data:`CONSTRAINTS`).

        Returns
        -------
        list of int
            Sorted by ``x``: each point has a smaller objective than every point with a smaller
            ``x``.
        """
        if x not in CONSTRAINTS:
            raise ValueError(f"x = {x!r} is not one of {', '.join(CONSTRAINTS)}")
        idx = [
            i
            for i, p in enumerate(self.points)
            if p.get("complete") and math.isfinite(float(p.get(self.objective, math.nan)))
        ]
        idx.sort(key=lambda i: (self.points[i][x], self.points[i][self.objective]))
        front, best = [], math.inf
        for i in idx:
            v = self.points[i][self.objective]
            if v < best:
                front.append(i)
                best = v
        return front

    def pareto(self, x: str = "stroke_q", ax: Any = None) -> Any:
        """Plot suppression (the objective) against a peak stroke or force, with the front.

        Parameters
        ----------
        x : str
            A constrained quantity (:data:`CONSTRAINTS`), default the q stroke.
        ax : matplotlib.axes.Axes, optional
            Where to draw.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt

        front = self.pareto_front(x)
        if ax is None:
            fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
        else:
            fig = ax.figure
        ok = [p for p in self.points if p.get("complete")]
        ax.plot(
            [p[x] for p in ok],
            [p[self.objective] for p in ok],
            ".",
            color="0.6",
            ms=4,
            label="evaluated designs",
        )
        ax.plot(
            [self.points[i][x] for i in front],
            [self.points[i][self.objective] for i in front],
            "-o",
            color="tab:blue",
            ms=3,
            label="Pareto front",
        )
        for name, ref in self.references.items():
            ax.plot(ref[x], ref[self.objective], "s", mfc="none", mec="k", ms=8)
            ax.annotate(
                name, (ref[x], ref[self.objective]), xytext=(5, 5), textcoords="offset points"
            )
        ax.plot(self.at_optimum[x], self.value, "*", color="tab:red", ms=14, label="optimum")
        if x in self.constraints:
            ax.axvline(self.constraints[x], color="tab:red", ls="--", label=f"limit {x}")
        ax.set_yscale("log")
        ax.set_xlabel(f"{x} ({CONSTRAINTS[x]})")
        ax.set_ylabel(self.objective)
        ax.legend(fontsize=8)
        ax.set_title(f"suppression against {x}")
        return fig


def optimize_gains(
    system: System,
    motion: Motion,
    initial: Initial | None = None,
    *,
    controller: Any = None,
    objective: str = "beam_energy",
    objective_time: float | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    constraints: Mapping[str, float] | None = None,
    grid: int | None = 9,
    samples: int | None = None,
    local: str | None = "auto",
    xatol: float = 1e-3,
    max_local: int | None = None,
    workers: int = 1,
    executor: str | None = None,
    scheduler: str | None = None,
    solver: SolverOptions | None = None,
    references: Mapping[str, Mapping[str, float]] | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    **solver_options: Any,
) -> GainDesign:
    """Find the damping gains (and optionally detunings) that suppress best within the limits.

    Parameters
    ----------
    system : System
        The simulated plant.
    motion : Motion
        Cart motion.
    initial : Initial, optional
        Initial values (default ``Initial()``).
    controller : object, optional
        The controller whose fields are designed (default
        ``InternalResonanceController()``); its other fields (tuning model, design ``model``)
        stay as given.
    objective : {"beam_energy", "settling", "tip_envelope"}
        What to minimise (module docstring).
    objective_time : float, optional
        Time of ``tip_envelope`` (also reported for the others); default 200 or the end of the
        run if that is earlier. A time past the end of the run is refused.
    bounds : mapping, optional
        ``{variable: (lo, hi)}`` over :data:`DESIGN_VARIABLES`; default ``kdp``, ``kdq`` in
        [0, 3].
    constraints : mapping, optional
        ``{name: upper limit}`` over :data:`CONSTRAINTS`.
    grid : int, optional
        Points per variable of the global stage (``grid ** d`` runs).
    samples : int, optional
        A Sobol sample of this size instead of the grid.
    local : {"auto", "nelder-mead", "cobyqa", None}
        Local stage (:func:`minimize`); ``"auto"``: COBYQA for ``beam_energy`` (smooth),
        Nelder-Mead for the envelope and settling objectives (not smooth).
    xatol : float
        Local stopping tolerance, as a fraction of each variable's range.
    max_local : int, optional
        Most runs of the local stage (default ``60 d``): limits that no design meets would
        otherwise keep the search going for thousands of runs.
    workers : int
        Processes for the global stage.
    executor : {"serial", "process", "dask"}, optional
        Default ``"process"`` when ``workers > 1``, else ``"serial"``. The local stage runs in
        this process.
    scheduler : str, optional
        Address of a running Dask scheduler.
    solver : SolverOptions, optional
        Solver settings; ``**solver_options`` override fields.
    references : mapping, optional
        Named designs to evaluate alongside (default :data:`THESIS_GAINS` when the variables
        are the gains).
    progress : bool
        Show a progress bar over evaluations.
    log : callable, optional
        Receives one-line progress messages.
    **solver_options
        Fields of :class:`~beamcart.SolverOptions`.

    Returns
    -------
    GainDesign

    Raises
    ------
    ValueError
        For bad bounds, constraints, objective or settings, before any run.
    KeyboardInterrupt
        On Ctrl-C: the evaluations in flight stop; nothing is returned.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective = {objective!r} is not one of {', '.join(OBJECTIVES)}")
    ctl = controller if controller is not None else InternalResonanceController()
    if not dataclasses.is_dataclass(ctl) or isinstance(ctl, type):
        raise ValueError(f"controller must be a controller dataclass instance, got {ctl!r}")
    b = check_design_bounds(bounds, ctl)
    lims = check_constraints(constraints)
    from ..solvers.checks import default_t_end

    if local == "auto":
        local = "cobyqa" if objective == "beam_energy" else "nelder-mead"
    if local not in LOCAL_METHODS:
        raise ValueError(f"local = {local!r} is not one of 'auto', 'nelder-mead', 'cobyqa', None")
    executor = executor or ("process" if workers > 1 else "serial")
    check_workers(executor, workers)
    solver = dataclasses.replace(solver or SolverOptions(), **solver_options)
    t_end = solver.t_end if solver.t_end is not None else default_t_end(motion)
    if objective_time is None:
        objective_time = min(DEFAULT_OBJECTIVE_TIME, t_end)
    objective_time = check_real("objective_time", objective_time, lo=0.0)
    if objective_time > t_end:
        raise ValueError(
            f"objective_time = {objective_time:g} is past the end of the run (t_end = {t_end:g})"
        )
    initial = initial or Initial()
    names = list(b)
    refs_in = (
        THESIS_GAINS
        if references is None and set(names) <= {"kdp", "kdq", "detune_p", "detune_q"}
        else (references or {})
    )
    for k, v in refs_in.items():
        unknown = set(v) - set(DESIGN_VARIABLES)
        if unknown:
            raise ValueError(f"references[{k!r}] names unknown variables {sorted(unknown)}")
    refs = {k: {n: float(v.get(n, getattr(ctl, n))) for n in names} for k, v in refs_in.items()}
    spec = {
        "system": system,
        "motion": motion,
        "initial": initial,
        "controller": ctl,
        "solver": solver,
        "objective_time": objective_time,
    }
    say = log or (lambda _m: None)
    cache: dict[tuple[float, ...], dict[str, Any]] = {}
    counter = [0]
    bar = None
    if progress:
        from tqdm import tqdm

        n0 = (grid or 0) ** len(names) if samples is None else samples
        bar = tqdm(total=n0 + len(refs), unit="run", desc="design")

    def key(x: Mapping[str, float]) -> tuple[float, ...]:
        return tuple(float(x[n]) for n in names)

    def store(rec: dict[str, Any]) -> None:
        cache[key(rec)] = rec
        if bar is not None:
            bar.update(1)

    def many(stage: str, pts: list[dict[str, float]]) -> list[dict[str, Any]]:
        items = []
        for p in pts:
            items.append((counter[0], p, stage))
            counter[0] += 1
        run_items(
            _design_point,
            items,
            executor=executor,
            workers=workers,
            batch_size=1,
            scheduler=scheduler,
            on_done=store,
            kwargs={"spec": spec},
        )
        return [cache[key(p)] for p in pts]

    def value(rec: Mapping[str, Any]) -> float:
        v = float(rec.get(objective, math.nan))
        return v if rec.get("complete") and math.isfinite(v) else math.nan

    def one(x: dict[str, float]) -> dict[str, Any]:
        k = key(x)
        if k not in cache:
            if bar is not None:
                bar.total += 1
            store(_design_point((counter[0], x, "local"), spec))
            counter[0] += 1
        return cache[k]

    cons = {
        name: (lambda x, name=name, lim=lim: 1.0 - float(one(x).get(name, math.inf)) / lim)
        for name, lim in lims.items()
    }
    n_global = (grid or 0) ** len(names) if samples is None else samples
    say(
        f"design: {objective}, variables {', '.join(names)}; {n_global} global runs "
        f"({executor}, {workers if executor != 'serial' else 1} worker(s)), then {local or 'no'}"
        " local refinement"
    )
    t0 = time.perf_counter()
    try:
        with interruptible():
            ref_recs = many("reference", list(refs.values())) if refs else []
            res = minimize(
                lambda x: value(one(x)),
                b,
                grid=grid,
                samples=samples,
                local=local,
                constraints=cons,
                xatol=check_real("xatol", xatol, lo=0.0, lo_open=True, hi=1.0),
                fatol=1e-6,
                maxiter=max_local or 60 * len(names),
                evaluate_many=lambda pts: [value(r) for r in many("global", pts)],
            )
    finally:
        if bar is not None:
            bar.close()
    total = time.perf_counter() - t0
    points = sorted(cache.values(), key=lambda r: r["index"])
    at_opt = dict(cache[key(res.x)])
    if not at_opt.get("complete") or not math.isfinite(res.fun):
        failed = next((p for p in points if not p.get("complete")), at_opt)
        raise RuntimeError(
            f"no run of the design finished ({sum(not p.get('complete') for p in points)} of "
            f"{len(points)} stopped early; e.g. {failed.get('message', '?')})"
        )
    say(
        f"design: optimum {', '.join(f'{n} = {res.x[n]:.4g}' for n in names)}, {objective} = "
        f"{res.fun:.4g} ({len(points)} runs, {total:.1f} s)"
    )
    return GainDesign(
        variables=tuple(names),
        bounds=b,
        objective=objective,
        objective_time=objective_time,
        constraints=lims,
        optimum=dict(res.x),
        value=float(res.fun),
        at_optimum=at_opt,
        feasible=bool(res.feasible),
        points=points,
        references={k: dict(r) for k, r in zip(refs, ref_recs, strict=True)},
        grid=grid if samples is None else None,
        success=bool(res.success),
        message=res.message,
        timings={**res.timings, "total": total},
        settings={
            "grid": grid if samples is None else None,
            "samples": samples,
            "local": local,
            "xatol": xatol,
            "max_local": max_local or 60 * len(names),
            "executor": executor,
            "workers": workers,
        },
        base={
            "system": system.to_dict(),
            "motion": motion.to_dict(),
            "initial": initial.to_dict(),
            "controller": config_dict(ctl),
            "solver": solver.to_dict(),
        },
    )
