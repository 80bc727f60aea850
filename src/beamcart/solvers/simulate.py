"""``simulate()``: plant + motion + controller -> integrated :class:`~beamcart.Result`.

Two backends share the same compiled model (:mod:`beamcart.model`) and tableaux
(:mod:`beamcart.integrate`):

* ``"fast"`` (default): the whole adaptive loop compiled with numba (:func:`rk_run`), sampling
  on the fly at ``sample_dt`` with each method's dense output;
* ``"scipy"``: SciPy's own ``OdeSolver`` classes stepped from Python, the reference.

Both use SciPy's step-size controller, so they take the same steps up to rounding. A run is a
sequence of *segments*: one for a scheduled controller, one per sample period for a sampled-data
controller (no step crosses a sample instant; the gains change between segments).
"""

from __future__ import annotations

import dataclasses
import math
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import ExitStack, contextmanager
from typing import Any

import numpy as np

from ..control.controllers import (
    ConstantGains,
    Controller,
    Gains,
    Measurement,
    SampledController,
    check_effective_stiffness,
    is_sampled,
)
from ..core.executors import INTERRUPTED_MESSAGE, forward_interrupt
from ..model.basis import ModeBasis, basis_for
from ..model.kernel import (
    GAIN_CHANNELS,
    MEASURE_FIELDS,
    Kernel,
    make_kernel,
    measure_into,
    static_state,
)
from ..model.motion import Motion
from ..model.params import Initial, Scales, System, check_real
from .integrate import (
    C_BUDGET,
    LANE_FIELDS,
    RUN_DIVERGED,
    RUN_DONE,
    RUN_MAX_STEPS,
    RUN_NONFINITE,
    RUN_PAUSED,
    RUN_SINGULAR,
    RUN_STEP_TOO_SMALL,
    TABLEAUX,
    LoopOptions,
    LoopWork,
    SolverOptions,
    pack_lanes,
    rk_run,
    rk_run_many,
    rk_sampled,
    scipy_solver_class,
)
from .result import Result, SolverStats, run_digest

__all__ = [
    "ForceResponse",
    "HarmonicForce",
    "Prepared",
    "finish",
    "initial_state",
    "integrate_prepared",
    "prepare",
    "simulate",
    "simulate_force",
    "simulate_many",
    "validate_inputs",
]

MAX_SAMPLES = 20_000_000
#: a state component beyond this (1000 beam lengths, or rates to match) means divergence
Y_LIMIT = 1e3
#: smallest step allowed, relative to t_end (SciPy's own floor is 10 ulp of t)
H_FLOOR_REL = 1e-13
#: most sample periods a sampled-data controller may have in one run
MAX_CONTROL_SAMPLES = 10_000_000
#: target wall time of one compiled call of the loop (progress and Ctrl-C are served between)
CHUNK_SECONDS = 0.1
#: accuracy, not stability, limits the step on a resolved oscillation: measured h * omega =
#: ACCURACY_STEP * rtol^(1/(q+1)) (DOP853 at rtol 1e-8 on an excited q spring: 0.25); runs
#: whose estimate exceeds the budget by REFUSE_FACTOR are refused (they cannot finish). The
#: estimate treats the stiffest mode as excited: it is 3.5x too high for the 20000-unit run of
#: tests/test_robustness.py (8.8e6 steps, estimated 3.1e7) and 1.5x for an excited RK45 case, so
#: a smaller factor would refuse runs that finish (docs/robustness.md)
ACCURACY_STEP = 2.5
REFUSE_FACTOR = 10.0


def _sample_times(t_end: float, sample_dt: float) -> np.ndarray:
    n = math.floor(t_end / sample_dt + 1e-9)
    t = np.arange(n + 1) * sample_dt
    if t[-1] > t_end:  # n sample_dt rounded past t_end (0.7 / 0.1): the last sample is t_end
        t[-1] = t_end
    elif t_end - t[-1] > 1e-9 * sample_dt:
        t = np.append(t, t_end)
    return t


def default_t_end(motion: Motion) -> float:
    """Return the final time used when none is given: the end of the profile.

    Parameters
    ----------
    motion : Motion
        Cart motion.

    Returns
    -------
    float
        ``motion.t_end`` (units of tau), or 100 if it is not positive (a cart at rest,
        :class:`~beamcart.motion.Stationary`).
    """
    return motion.t_end if motion.t_end > 0 else 100.0


def validate_inputs(
    system: Any, motion: Any, initial: Any, options: SolverOptions, controller: Any = None
) -> float:
    """Check everything :func:`simulate` checks before it runs; returns the final time.

    Parameters
    ----------
    system, motion, initial : object
        Must be a :class:`System`, a :class:`~beamcart.motion.Motion` and an :class:`Initial`.
    options : SolverOptions
        Solver settings.
    controller : object, optional
        A scheduled or sampled-data controller.

    Returns
    -------
    float
        ``t_end``.

    Raises
    ------
    ValueError
        With a one-line message naming the offending input.
    """
    if not isinstance(system, System):
        raise ValueError(f"system must be a beamcart.System, got {type(system).__name__}")
    if not isinstance(motion, Motion):
        raise ValueError(f"motion must be a beamcart motion profile, got {type(motion).__name__}")
    if not isinstance(initial, Initial):
        raise ValueError(f"initial must be a beamcart.Initial, got {type(initial).__name__}")
    if not isinstance(options, SolverOptions):
        raise ValueError(f"solver must be a beamcart.SolverOptions, got {type(options).__name__}")
    if controller is not None and not (
        is_sampled(controller) or isinstance(controller, Controller)
    ):
        raise ValueError(
            f"controller must be a beamcart controller (ConstantGains, "
            f"InternalResonanceController or a sampled-data controller), got {controller!r}"
        )
    t_end = options.t_end if options.t_end is not None else default_t_end(motion)
    if options.sample_dt > t_end:
        raise ValueError(
            f"sample_dt = {options.sample_dt:g} is larger than t_end = {t_end:g}; it must be <="
        )
    if t_end / options.sample_dt > MAX_SAMPLES:
        raise ValueError(
            f"sample_dt = {options.sample_dt:g} gives {t_end / options.sample_dt:.3g} samples "
            f"over t_end = {t_end:g}; at most {MAX_SAMPLES:.0e} are allowed (raise sample_dt)"
        )
    if t_end > motion.t_end and not motion.ends_at_rest():
        raise ValueError(
            f"t_end = {t_end:g} runs past the end of the motion profile ({motion.t_end:g}), "
            "which does not end at rest; extend the profile or shorten t_end"
        )
    if options.on_separation != "ignore" and system.gravity == 0.0:
        raise ValueError(
            f"solver.on_separation = {options.on_separation!r} needs gravity > 0: without weight "
            "the contact force has no sign to keep (it only follows the vibration); set gravity "
            "or leave on_separation = 'ignore'"
        )
    if getattr(controller, "reads_sensors", False) and system.boundary != "clamped-free":
        raise ValueError(
            f"boundary = {system.boundary!r}: the sensing controllers read the tip signal v(1, t) "
            "and are designed for the cantilever (boundary = 'clamped-free') only"
        )
    if controller is not None:
        for name in ("to_dict", "update" if is_sampled(controller) else "schedule"):
            if not callable(getattr(controller, name, None)):
                raise ValueError(f"controller.{name} must be a method, got {controller!r}")
        try:
            d = controller.to_dict()
            from ..core.fileio import canonical_json

            canonical_json(d)
        except Exception as exc:
            raise ValueError(
                f"controller.to_dict() must return a JSON-able dict ({type(exc).__name__}: {exc})"
            ) from None
        if not isinstance(d, dict):
            raise ValueError(f"controller.to_dict() must return a dict, got {d!r}")
    if controller is not None and is_sampled(controller):
        dt_c = check_real("controller.dt_c", controller.dt_c, lo=0.0, lo_open=True)
        if t_end / dt_c > MAX_CONTROL_SAMPLES:
            raise ValueError(
                f"controller.dt_c = {dt_c:g} gives {t_end / dt_c:.3g} control samples; at most "
                f"{MAX_CONTROL_SAMPLES:.0e} are allowed"
            )
    return t_end


def stiffest_rate(kernel: Kernel, t_end: float, sampled: bool = False) -> tuple[float, str]:
    """Find the fastest rate of the linear dynamics an explicit method must resolve.

    Parameters
    ----------
    kernel : Kernel
        The model, with its gain schedule.
    t_end : float
        End of the run.
    sampled : bool
        True for a sampled-data controller (its gains are not known in advance; only the beam
        and the passive springs count then).

    Returns
    -------
    rate : float
        ``max(sqrt(K_n), sqrt(omega_p^2 - K_p), sqrt(omega_q^2 - K_q), |K_dp|, |K_dq|)`` over the
        schedule (rad per unit time, or 1 per unit time for the damping rates).
    what : str
        Which term it is (for messages).
    """
    from ..model.kernel import P_WP2, P_WQ2
    from ..model.piecewise import pp_table

    d = kernel.data
    cands = [(float(np.sqrt(np.max(d.stiff))), f"beam mode {d.stiff.size}")]
    if sampled:
        return cands[0]
    b = d.gb[(d.gb >= 0.0) & (d.gb <= t_end)]
    t = np.unique(np.concatenate([b, 0.5 * (b[1:] + b[:-1]), [0.0, t_end]]))
    g = pp_table(d.gb, d.gc, t)[0]  # (len(t), 4): kp, kq, kdp, kdq
    cands += [
        (float(np.sqrt(max(np.max(d.par[P_WP2] - g[:, 0]), 0.0))), "the p spring (omega_p, K_p)"),
        (float(np.sqrt(max(np.max(d.par[P_WQ2] - g[:, 1]), 0.0))), "the q spring (omega_q, K_q)"),
        (float(np.max(np.abs(g[:, 2]))), "the damping gain kdp"),
        (float(np.max(np.abs(g[:, 3]))), "the damping gain kdq"),
    ]
    return max(cands)


def check_feasible(kernel: Kernel, t_end: float, options: SolverOptions, sampled: bool) -> None:
    """Refuse, before it starts, a run that cannot finish within ``options.max_steps``.

    Parameters
    ----------
    kernel : Kernel
        The model with its schedule.
    t_end : float
        End of the run.
    options : SolverOptions
        Step budget and largest step.
    sampled : bool
        Whether the controller is sampled-data (:func:`stiffest_rate`).

    Raises
    ------
    ValueError
        If ``t_end / max_step`` or the stability bound ``t_end * rate / STABILITY_RANGE`` of an
        explicit method exceeds the budget; the message says which and how to fix it.
    """
    if math.isfinite(options.max_step) and t_end / options.max_step > options.max_steps:
        raise ValueError(
            f"max_step = {options.max_step:g} needs at least {t_end / options.max_step:.3g} "
            f"steps over t_end = {t_end:g}, more than max_steps = {options.max_steps}; raise "
            "max_step or max_steps, or shorten t_end"
        )
    need_stab, need_acc, rate, what = step_estimate(kernel, t_end, options, sampled)
    if need_stab > options.max_steps or need_acc > REFUSE_FACTOR * options.max_steps:
        raise ValueError(
            f"the system is too stiff for an explicit method within max_steps = "
            f"{options.max_steps}: {what} has rate {rate:.3g} per unit time, so {options.method} "
            f"needs at least {need_stab:.3g} steps for stability and about {need_acc:.3g} for "
            f"rtol = {options.rtol:g} over t_end = {t_end:g}; lower that stiffness (e.g. a "
            "smaller omega_q or damping gain), shorten t_end, or raise max_steps"
        )


def step_estimate(
    kernel: Kernel, t_end: float, options: SolverOptions, sampled: bool
) -> tuple[float, float, float, str]:
    """Estimate the steps a run needs: a stability lower bound and an accuracy estimate.

    Parameters
    ----------
    kernel : Kernel
        The model with its schedule.
    t_end : float
        End of the run.
    options : SolverOptions
        Method and tolerance.
    sampled : bool
        Whether the controller is sampled-data.

    Returns
    -------
    stability, accuracy : float
        ``t_end * rate / limit`` with the method's stability limit
        (:meth:`beamcart.integrate.Tableau.stability_limits`; imaginary axis for oscillations,
        real axis for damping rates), and ``t_end * rate / (ACCURACY_STEP rtol^(1/(q+1)))``.
    rate : float
        The fastest rate (:func:`stiffest_rate`).
    what : str
        Its source.
    """
    tab = TABLEAUX[options.method]
    rate, what = stiffest_rate(kernel, t_end, sampled)
    imag, real = tab.stability_limits()
    limit = real if what.startswith("the damping") else imag
    need_stab = t_end * rate / limit
    h_acc = ACCURACY_STEP * options.rtol ** (1.0 / (tab.error_order + 1))
    return need_stab, t_end * rate / h_acc, rate, what


def initial_state(
    system: System,
    initial: Initial,
    basis: ModeBasis | None = None,
    motion: Motion | None = None,
) -> np.ndarray:
    """Return the initial state of a run: the first mode with ``v(initial.at) = tip``.

    Parameters
    ----------
    system : System
        The plant (its supports choose the default basis).
    initial : Initial
        Initial values.
    basis : ModeBasis, optional
        A user basis (default :func:`beamcart.basis.basis_for` of ``system``).
    motion : Motion, optional
        The cart motion; needed with ``initial.static`` (the load sits at ``s(0)``).

    Returns
    -------
    numpy.ndarray
        ``(p, q, alpha, p', q', alpha')``; p = q = 0 for a rigid mass or a moving force.

    Raises
    ------
    ValueError
        If the first mode vanishes at ``initial.at`` and ``initial.tip`` is not 0.
    """
    if basis is None and system.boundary == "clamped-free" and initial.at == 1.0:
        y0 = initial.state(system)  # phi_1(1) = 2 exactly (the thesis's tip deflection)
    elif initial.tip == 0.0:
        y0 = initial.state(system)  # alpha_1(0) = 0 whatever phi_1
    else:
        b = basis_for(system) if basis is None else basis
        phi1 = float(np.asarray(b.eval(initial.at))[0])
        if abs(phi1) < 1e-9:
            raise ValueError(
                f"the first mode vanishes at x = {initial.at:g} (phi_1 = {phi1:.3g}), so "
                f"initial.tip = {initial.tip:g} cannot set its amplitude there; give initial.at "
                "inside the span (e.g. 0.5) or initial.tip = 0"
            )
        y0 = initial.state(system, tip_value=phi1)
    if system.load != "spring_mass":
        y0[:2] = 0.0  # no suspension: p = q = 0 by construction (initial.p, q do not apply)
    if initial.static:
        if motion is None:
            raise ValueError("initial.static needs the motion (the load sits at s(0))")
        y0 += static_state(system, float(motion.position(0.0)), basis)
    return y0


def check_initial_state(kernel: Kernel, y0: np.ndarray) -> None:
    """Refuse an initial state at which the mass matrix is not positive definite.

    Parameters
    ----------
    kernel : Kernel
        The model.
    y0 : numpy.ndarray
        Initial state.

    Raises
    ------
    ValueError
        With the value of ``m th^2 |phi(s)|^2`` (it must stay below 1, ``docs/model.md``).
    """
    try:
        kernel.rhs(0.0, y0)
    except FloatingPointError:
        from ..model.kernel import P_M, frame

        n = kernel.n_modes
        _, _, th, _, _, _ = frame(0.0, y0, kernel.data, kernel.work)
        phi2 = float(np.sum(kernel.work.ph[0] ** 2))
        m = float(kernel.data.par[P_M])
        raise ValueError(
            f"the initial state is outside the small-slope model: m th^2 |phi(s)|^2 = "
            f"{m * th * th * phi2:.3g} >= 1 at t = 0 (slope under the cart th = {th:.3g} with "
            f"{n} modes); start with a smaller initial deflection or fewer modes"
        ) from None


class _Progress:
    """A tqdm bar over simulated time (no-op when disabled), and the run's interrupt check.

    Every backend calls :meth:`update` between compiled calls (about every 0.1 s). It raises
    ``KeyboardInterrupt`` when a SIGINT arrived since the run started (:func:`_sigint_seen`),
    even if the ``KeyboardInterrupt`` that Python raised for it was lost: a signal that lands while
    numba compiles (30 s with an empty cache) can be raised inside library code that swallows it.
    """

    def __init__(self, enabled: bool, t_end: float, interrupted: Any = None) -> None:
        self.bar = None
        self.last = 0.0
        self.interrupted = interrupted
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=t_end,
                unit="t",
                desc="simulating",
                leave=False,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} [{elapsed}<{remaining}]",
            )

    def update(self, t: float) -> None:
        if self.interrupted is not None and self.interrupted.is_set():
            raise KeyboardInterrupt
        if self.bar is not None and t > self.last:
            self.bar.update(t - self.last)
            self.last = t

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _diverged(t: float) -> str:
    return (
        f"state diverged at t = {t:.6g} (a coordinate exceeded {Y_LIMIT:g}; unstable gains "
        "or a negative effective damping?)"
    )


def _collapsed(t: float, h: float, why: str = "") -> str:
    detail = f": {why}" if why else " (the solution is not smooth there)"
    return f"step size collapsed to {h:.3g} at t = {t:.6g}{detail}"


def _too_many(t: float, n: int) -> str:
    return f"stopped after {n} steps at t = {t:.6g} (max_steps; raise it or loosen rtol)"


_SINGULAR = (
    "mass matrix not positive definite at t = {t:.6g} (slope under the cart too large for the "
    "small-slope model, m th^2 |phi|^2 >= 1)"
)


def failure_message(code: int, t: float, h: float, max_steps: int) -> str:
    """Message for a compiled-loop result code ('' when the segment completed).

    Parameters
    ----------
    code : int
        Result code of :func:`beamcart.integrate.rk_run`.
    t, h : float
        Time and step size where it stopped.
    max_steps : int
        The step budget.

    Returns
    -------
    str
    """
    if code == RUN_STEP_TOO_SMALL:
        return _collapsed(t, h)
    if code == RUN_DIVERGED:
        return _diverged(t)
    if code == RUN_MAX_STEPS:
        return _too_many(t, max_steps)
    if code == RUN_NONFINITE:
        return f"non-finite state (NaN/Inf) at t = {t:.6g}"
    if code == RUN_SINGULAR:
        return _SINGULAR.format(t=t)
    if code not in (RUN_DONE, RUN_PAUSED):  # pragma: no cover
        return f"integrator returned code {code}"
    return ""


class _Run:
    """The state of one integration: samples, counters, the controller's gain history."""

    def __init__(self, kernel: Kernel, y0: np.ndarray, t_out: np.ndarray) -> None:
        self.kernel = kernel
        self.t_out = t_out
        self.y_out = np.empty((t_out.size, y0.size))
        self.y_out[0] = y0
        self.filled = 1
        self.y = y0.copy()
        self.t = 0.0
        self.h = 0.0  # step to continue with (0: choose one)
        self.steps = 0
        self.nfev = 0
        self.rejected: int | None = 0
        self.message = ""
        self.updates: list[tuple[float, tuple[float, float, float, float]]] = []
        self.control_time = 0.0


def _measurement(meas: np.ndarray, y: np.ndarray) -> Measurement:
    """Build the :class:`Measurement` of a vector laid out as ``model.MEASURE_FIELDS``."""
    t, s, sdot, sddot, p, q, pdot, qdot, tip, tip_rate, under_cart = meas.tolist()
    return Measurement(t, s, sdot, sddot, p, q, pdot, qdot, tip, tip_rate, under_cart, y.copy())


class _Control:
    """A sampled-data controller's side of a run: a measurement in, the gains to hold out.

    ``row`` holds ``(K_p, K_q, K_dp, K_dq)`` of the last accepted :class:`Gains` (what the
    kernel holds during a segment); ``run.updates`` records them with their time. The fast
    backend's loop (:func:`_run_fast_sampled`) does the same steps as :meth:`apply` inline.
    """

    def __init__(self, run: _Run, ctl: Any, system: System) -> None:
        self.run = run
        self.update = ctl.update
        self.system = system
        self.w2p = system.omega_p**2
        self.w2q = system.omega_q**2
        self.held: Gains | None = None
        self.row = (0.0, 0.0, 0.0, 0.0)
        self.meas = np.empty(len(MEASURE_FIELDS))

    def raised(self, exc: Exception, t: float) -> None:
        """Record that ``update()`` raised at ``t`` (the run stops; its samples are kept)."""
        self.run.message = (
            f"the controller's update() raised {type(exc).__name__} at t = {t:.6g}: {exc}"
        )

    def usable(self, g: Any) -> bool:
        """Tell whether ``g`` is a :class:`Gains` the plant can hold (fast check, no message).

        A ``Gains`` checked its own fields when it was built; what is left is the plant's
        bound on the effective stiffnesses.
        """
        return isinstance(g, Gains) and self.w2p - g.kp > 0.0 and self.w2q - g.kq > 0.0

    def reject(self, g: Any, t: float) -> None:
        """Record why ``g`` returned at ``t`` cannot be used (after :meth:`usable` said no)."""
        if not isinstance(g, Gains):
            self.run.message = (
                f"the controller's update() returned {g!r} at t = {t:.6g}; it must return "
                "beamcart.Gains"
            )
            return
        try:
            check_effective_stiffness(self.system, g.kp, g.kq, f" (returned at t = {t:.6g})")
        except ValueError as exc:
            self.run.message = str(exc)

    def apply(self, meas: np.ndarray, y: np.ndarray) -> bool:
        """Ask the controller for gains at ``meas`` (``model.MEASURE_FIELDS``) and state ``y``.

        Returns False, with ``run.message`` set, if ``update()`` raised or returned gains that
        cannot be used; otherwise ``row`` holds the gains and ``run.updates`` records them.
        """
        run = self.run
        c0 = time.perf_counter()
        m = _measurement(meas, y)
        try:
            g = self.update(m)
        except (KeyboardInterrupt, MemoryError):
            raise
        except Exception as exc:
            self.raised(exc, m.t)
            return False
        finally:
            run.control_time += time.perf_counter() - c0
        if g is not self.held:
            if not self.usable(g):
                self.reject(g, m.t)
                return False
            self.held = g
            self.row = (g.kp, g.kq, g.kdp, g.kdq)
        run.updates.append((m.t, self.row))
        return True

    def before_segment(self) -> bool:
        """Measure at ``run.t`` and set the gains in the kernel (the SciPy backend's segments)."""
        run = self.run
        measure_into(run.t, run.y, run.kernel.data, run.kernel.work, self.meas)
        if not self.apply(self.meas, run.y):
            return False
        run.kernel.data.gc[:, 0, :] = self.row
        return True


def _segments(t_end: float, ctl: Any) -> np.ndarray:
    """End times of the integration segments (sample instants of a sampled controller)."""
    if not is_sampled(ctl):
        return np.array([t_end])
    dt_c = float(ctl.dt_c)
    k = np.arange(1, math.floor(t_end / dt_c * (1 + 1e-12)) + 1) * dt_c
    k = k[k < t_end * (1 - 1e-12)]
    return np.append(k, t_end)


def _loop_options(options: SolverOptions, t_end: float) -> LoopOptions:
    """Return the compiled loop's settings for a run to ``t_end``."""
    return LoopOptions(
        rtol=options.rtol,
        atol=options.atol,
        max_step=options.max_step,
        h_floor=H_FLOOR_REL * t_end,
        y_limit=Y_LIMIT,
        max_steps=options.max_steps,
    )


def _steer(budget: int, spent: float) -> int:
    """Return the next step budget, so that one compiled call lasts about ``CHUNK_SECONDS``."""
    if spent <= 0.0:
        return budget
    scale = min(4.0, max(0.25, CHUNK_SECONDS / spent))
    return int(min(max(budget * scale, 10), 10_000_000))


def _run_fast(
    run: _Run,
    options: SolverOptions,
    ends: np.ndarray,
    before_segment: Callable[[], bool],
    progress: _Progress,
) -> None:
    kernel = run.kernel
    tab = TABLEAUX[options.method].loop_arrays()
    t_end = float(ends[-1])
    opts = _loop_options(options, t_end)
    n = run.y.size
    lw = LoopWork.for_tableau(tab, n)
    # next sample, steps, rhs evals, rejected, pause at step
    counters = np.array([1, 0, 0, 0, 0], dtype=np.int64)
    state = np.array([0.0, 0.0])
    f = np.empty(n)
    # pause points for progress and Ctrl-C (they do not alter the steps): every 1/200 of the
    # run, and after a step budget sized so that one compiled call lasts about CHUNK_SECONDS
    chunk = t_end / 200.0
    budget = 2000
    y = run.y
    # on_separation = "stop": the integration itself ends at the first pause after a sample
    # with a negative contact force (within 1/200 of the run or one step budget); the result
    # is then cut at the crossing (_on_separation), exactly as a run integrated to the end
    watch = options.on_separation == "stop"
    checked = 0
    try:
        for tb in ends:
            if not before_segment():
                break
            if watch and _lifted_off(run, kernel, checked, int(counters[0])):
                break
            checked = int(counters[0])
            f[:] = kernel.rhs(state[0], y)
            counters[2] += 1
            code = RUN_PAUSED
            while code == RUN_PAUSED:
                t_pause = min(state[0] + chunk, tb)
                counters[4] = counters[1] + budget
                c0 = time.perf_counter()
                code = rk_run(
                    tab,
                    opts,
                    kernel.data,
                    kernel.work,
                    lw,
                    state,
                    y,
                    f,
                    float(tb),
                    t_pause,
                    run.t_out,
                    run.y_out,
                    counters,
                )
                budget = _steer(budget, time.perf_counter() - c0)
                run.t = float(state[0])
                progress.update(run.t)
                if watch and code == RUN_PAUSED:
                    if _lifted_off(run, kernel, checked, int(counters[0])):
                        break
                    checked = int(counters[0])
            else:
                run.message = failure_message(code, state[0], state[1], options.max_steps)
                if run.message:
                    break
                continue
            break  # lifted off: stopped at this pause
    except FloatingPointError as exc:  # the state at a segment start is already singular
        run.message = str(exc)
    except KeyboardInterrupt:
        run.message = f"{INTERRUPTED_MESSAGE} at t = {state[0]:.6g}"
    run.t = float(state[0])
    run.filled = int(counters[0])
    run.steps, run.nfev, run.rejected = int(counters[1]), int(counters[2]), int(counters[3])


def _lifted_off(run: _Run, kernel: Kernel, start: int, stop: int) -> bool:
    """Whether a sample in ``[start, stop)`` of the run has a negative contact force."""
    return any(
        kernel.contact_force(float(run.t_out[i]), run.y_out[i]) < 0.0 for i in range(start, stop)
    )


def _run_fast_sampled(
    run: _Run,
    options: SolverOptions,
    ends: np.ndarray,
    control: _Control,
    progress: _Progress,
) -> None:
    """Run the fast backend's loop for a sampled-data controller: one compiled call per sample.

    :func:`beamcart.integrate.rk_sampled` (a compiled generator, resumed once per sample)
    sets the held gains, restarts the derivative, integrates to the next sample instant and
    measures there; Python calls the controller in between. The same steps and arithmetic as
    one :func:`rk_run` segment per sample.
    """
    kernel = run.kernel
    data, work = kernel.data, kernel.work
    tab = TABLEAUX[options.method].loop_arrays()
    t_end = float(ends[-1])
    opts = _loop_options(options, t_end)
    n = run.y.size
    lw = LoopWork.for_tableau(tab, n)
    # next sample, steps, rhs evals, rejected, pause at step, step budget of one resumption;
    # pauses every 1/200 of the run for progress and Ctrl-C (they do not alter the steps)
    counters = np.array([1, 0, 0, 0, 0, 2000], dtype=np.int64)
    state = np.array([0.0, 0.0, t_end / 200.0])
    f = np.empty(n)
    meas = np.empty(len(MEASURE_FIELDS))
    gains = np.zeros(len(GAIN_CHANNELS))
    t_out, y_out, y = run.t_out, run.y_out, run.y
    resume = rk_sampled(tab, opts, data, work, lw, state, y, f, ends, t_out, y_out, counters,
                        gains, meas).__next__  # fmt: skip
    bar = progress.bar is not None
    perf = time.perf_counter
    # _Control.apply, inline (a few microseconds a sample matter here: bench_sampled.py)
    update, updates, w2p, w2q = control.update, run.updates, control.w2p, control.w2q
    held: Any = None
    row = control.row
    control_time = 0.0
    try:
        resume()  # the measurement at t = 0
        for tb in ends.tolist():
            c0 = perf()
            m = _measurement(meas, y)
            try:
                g = update(m)
            except (KeyboardInterrupt, MemoryError):
                raise
            except Exception as exc:
                control.raised(exc, m.t)
                break
            finally:
                c1 = perf()
                control_time += c1 - c0
            if g is not held:
                if not (isinstance(g, Gains) and w2p - g.kp > 0.0 and w2q - g.kq > 0.0):
                    control.reject(g, m.t)
                    break
                held = g
                row = (g.kp, g.kq, g.kdp, g.kdq)
                gains[0], gains[1], gains[2], gains[3] = row
            updates.append((m.t, row))
            code = resume()
            while code == RUN_PAUSED:  # steer the step budget to CHUNK_SECONDS a resumption
                counters[C_BUDGET] = _steer(int(counters[C_BUDGET]), perf() - c1)
                progress.update(float(state[0]))
                c1 = perf()
                code = resume()
            if code != RUN_DONE:
                run.message = failure_message(code, state[0], state[1], options.max_steps)
                break
            if bar:
                progress.update(tb)
    except KeyboardInterrupt:
        run.message = f"{INTERRUPTED_MESSAGE} at t = {state[0]:.6g}"
    run.control_time += control_time
    run.t = float(state[0])
    run.filled = int(counters[0])
    run.steps, run.nfev, run.rejected = int(counters[1]), int(counters[2]), int(counters[3])


def _run_scipy(
    run: _Run,
    options: SolverOptions,
    ends: np.ndarray,
    before_segment: Callable[[], bool],
    progress: _Progress,
) -> None:
    """Step SciPy's solver, one solver object per segment."""
    cls = scipy_solver_class(options.method)
    t_end = float(ends[-1])
    t_out = run.t_out
    run.rejected = None  # SciPy does not report rejections
    first: float | None = None
    singular_at: list[float] = []

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        # a trial stage with an indefinite mass matrix is a failed stage: SciPy shrinks the
        # step (NaN error); only if it cannot go on is the run stopped (with this reason)
        try:
            return run.kernel.rhs(t, y)
        except FloatingPointError:
            singular_at.append(t)
            return np.full(y.shape, np.nan)

    try:
        for tb in ends:
            if not before_segment():
                return
            solver = cls(
                rhs,
                run.t,
                run.y.copy(),
                float(tb),
                rtol=options.rtol,
                atol=options.atol,
                max_step=options.max_step,
                first_step=first,
            )
            try:
                while solver.status == "running":
                    singular_at.clear()
                    why = solver.step()
                    if solver.status == "failed":
                        run.message = (
                            _SINGULAR.format(t=solver.t)
                            if singular_at
                            else _collapsed(solver.t, solver.step_size or 0.0, why or "")
                        )
                        break
                    run.steps += 1
                    if not np.all(np.isfinite(solver.y)):
                        run.message = f"non-finite state (NaN/Inf) at t = {solver.t:.6g}"
                        break
                    if np.max(np.abs(solver.y)) > Y_LIMIT:
                        run.message = _diverged(solver.t)
                        break
                    # a last step that is only the rounding remainder up to t_bound is fine
                    if (
                        solver.status == "running"
                        and solver.step_size is not None
                        and solver.step_size < H_FLOOR_REL * t_end
                    ):
                        run.message = _collapsed(solver.t, solver.step_size)
                        break
                    if run.steps >= options.max_steps:
                        run.message = _too_many(solver.t, options.max_steps)
                        break
                    j = run.filled
                    while j < t_out.size and t_out[j] <= solver.t:
                        j += 1
                    if j > run.filled:
                        sol = solver.dense_output()
                        run.y_out[run.filled : j] = sol(t_out[run.filled : j]).T
                        run.filled = j
                    progress.update(solver.t)
            finally:
                run.nfev += int(solver.nfev)
                run.t = float(solver.t)
                run.y = np.asarray(solver.y, dtype=float).copy()
            if run.message:
                return
            first = solver.step_size if solver.step_size and solver.step_size > 0 else None
    except FloatingPointError as exc:
        run.message = str(exc)
    except KeyboardInterrupt:
        run.message = f"{INTERRUPTED_MESSAGE} at t = {run.t:.6g}"


def _basis_record(kernel: Kernel, basis: Any) -> dict[str, Any] | None:
    """Describe a user basis for the run hash (None for the default clamped-free modes)."""
    if basis is None:
        return None
    from ..core.fileio import digest

    d = kernel.data
    return {
        "type": f"{type(basis).__module__}.{type(basis).__qualname__}",
        "table_sha256": digest([d.bb.tolist(), d.bc.ravel().tolist(), d.stiff.tolist()]),
    }


def _gain_history(run: _Run, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the held gains of a sampled run as a piecewise-constant schedule (four channels)."""
    times = [u[0] for u in run.updates]
    values = np.array([u[1] for u in run.updates]).reshape(-1, len(GAIN_CHANNELS))
    breaks = np.array([*times, max(t_end, times[-1] + 1.0)])
    return breaks, np.ascontiguousarray(values[:, None, :])


@dataclasses.dataclass
class Prepared:
    """A run checked and set up, ready to integrate (:func:`prepare`).

    Attributes
    ----------
    system, motion, initial : System, Motion, Initial
        The inputs.
    controller : object
        The controller (a perfect ``model`` replaced by None).
    options : SolverOptions
        With ``t_end`` resolved.
    basis : ModeBasis or None
        The user basis, if any.
    kernel : Kernel
        The compiled model with its gain schedule.
    run : object
        The integration state (samples, counters, messages).
    ends : numpy.ndarray
        End times of the integration segments.
    sampled : bool
        Whether the controller is sampled-data.
    setup_time : float
        Wall seconds spent preparing.
    """

    system: System
    motion: Motion
    initial: Initial
    controller: Any
    options: SolverOptions
    basis: ModeBasis | None
    kernel: Kernel
    run: Any
    ends: np.ndarray
    sampled: bool
    setup_time: float

    @property
    def batchable(self) -> bool:
        """Whether :func:`simulate_many` integrates it in the batched compiled call.

        Fast backend and a scheduled controller (sampled-data controllers need Python between
        their segments, the SciPy backend is Python).
        """
        return self.options.backend == "fast" and not self.sampled


def prepare(
    system: System,
    motion: Motion,
    initial: Initial | None = None,
    t_end: float | None = None,
    controller: Controller | SampledController | None = None,
    *,
    solver: SolverOptions | None = None,
    basis: ModeBasis | None = None,
    **options: Any,
) -> Prepared:
    """Check the inputs and build everything a run needs, up to the integration.

    Parameters
    ----------
    system, motion, initial, t_end, controller, solver, basis, **options
        As :func:`simulate`.

    Returns
    -------
    Prepared

    Raises
    ------
    ValueError
        For invalid inputs (the message names the field).
    """
    names = {f.name for f in dataclasses.fields(SolverOptions)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise ValueError(
            f"simulate() got an unknown option {unknown[0]!r} (solver options: "
            f"{', '.join(sorted(names))})"
        )
    opts = solver if solver is not None else SolverOptions()
    if not isinstance(opts, SolverOptions):
        raise ValueError(f"solver must be a beamcart.SolverOptions, got {type(opts).__name__}")
    if t_end is not None:
        options["t_end"] = t_end
    if options:
        opts = dataclasses.replace(opts, **options)
    initial = Initial() if initial is None else initial
    ctl: Any = ConstantGains() if controller is None else controller
    t_end_ = validate_inputs(system, motion, initial, opts, ctl)
    opts = dataclasses.replace(opts, t_end=t_end_)  # the record holds the resolved time
    if getattr(ctl, "model", None) is not None and ctl.model == system:
        ctl = dataclasses.replace(ctl, model=None)  # a perfect model is the default
    setup0 = time.perf_counter()
    sampled = is_sampled(ctl)
    if sampled:
        kernel = make_kernel(system, motion, None, basis=basis)
    else:
        gains = ctl.schedule(system, motion, t_end_)
        kernel = make_kernel(system, motion, gains, kdp=ctl.kdp, kdq=ctl.kdq, basis=basis)
    y0 = initial_state(system, initial, basis, motion)
    check_feasible(kernel, t_end_, opts, sampled)
    check_initial_state(kernel, y0)
    t_out = _sample_times(t_end_, opts.sample_dt)
    return Prepared(
        system=system,
        motion=motion,
        initial=initial,
        controller=ctl,
        options=opts,
        basis=basis,
        kernel=kernel,
        run=_Run(kernel, y0, t_out),
        ends=_segments(t_end_, ctl),
        sampled=sampled,
        setup_time=time.perf_counter() - setup0,
    )


@contextmanager
def _sigint_seen() -> Iterator[threading.Event]:
    """Record every SIGINT in an event, then hand it to the handler that was installed.

    The previous handler still acts (Python's default raises ``KeyboardInterrupt``; the sweep's
    and the design's set their stop flags); a SIGINT that is ignored (``SIG_IGN``, as in a
    worker while it starts) is not recorded. Outside the main thread no signal can arrive and
    nothing is installed.
    """
    seen = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return
    prev = signal.getsignal(signal.SIGINT)
    if prev == signal.SIG_IGN or prev is None:
        yield seen
        return

    def handler(signum: int, frame: Any) -> None:
        seen.set()
        forward_interrupt(prev, frame)  # Python's default raises, except in llvmlite's callbacks

    signal.signal(signal.SIGINT, handler)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, prev)


def integrate_prepared(
    prep: Prepared, progress: bool = False, interrupted: threading.Event | None = None
) -> float:
    """Integrate one prepared run with its backend; returns the wall seconds spent.

    Parameters
    ----------
    prep : Prepared
        From :func:`prepare`; its ``run`` is advanced.
    progress : bool
        Show a progress bar over simulated time.
    interrupted : threading.Event, optional
        Set when a SIGINT arrived (from :func:`_sigint_seen` around a longer stretch, e.g.
        :func:`simulate` covers :func:`prepare` too); default: one installed for the call.

    Returns
    -------
    float
    """
    opts = prep.options
    assert opts.t_end is not None
    if interrupted is not None:
        return _integrate(prep, opts, _Progress(progress, opts.t_end, interrupted))
    with _sigint_seen() as seen:
        return _integrate(prep, opts, _Progress(progress, opts.t_end, seen))


def _integrate(prep: Prepared, opts: SolverOptions, bar: _Progress) -> float:
    wall0 = time.perf_counter()
    try:
        if not prep.sampled:
            run = _run_fast if opts.backend == "fast" else _run_scipy
            run(prep.run, opts, prep.ends, lambda: True, bar)
        else:
            control = _Control(prep.run, prep.controller, prep.system)
            if opts.backend == "fast":
                _run_fast_sampled(prep.run, opts, prep.ends, control, bar)
            else:
                _run_scipy(prep.run, opts, prep.ends, control.before_segment, bar)
    finally:
        bar.close()
    return time.perf_counter() - wall0


def finish(prep: Prepared, wall: float, scales: Scales | None = None) -> Result:
    """Turn an integrated run into its :class:`Result` (diagnostics, statistics, hash).

    Parameters
    ----------
    prep : Prepared
        An integrated run.
    wall : float
        Wall seconds of its integration (``stats.wall_time``).
    scales : Scales, optional
        For a case described in SI units (:attr:`Result.scales`).

    Returns
    -------
    Result
    """
    run, opts, kernel = prep.run, prep.options, prep.kernel
    t_end_ = opts.t_end
    assert t_end_ is not None
    t = run.t_out[: run.filled]
    y = run.y_out[: run.filled]
    diag0 = time.perf_counter()
    if prep.sampled and run.updates:
        gb, gc = _gain_history(run, t_end_)
        kernel = Kernel(data=kernel.data._replace(gb=gb, gc=gc), work=kernel.work)
    diag = kernel.diagnostics(t, y)
    ctl_dict = prep.controller.to_dict()
    stats = SolverStats(
        method=opts.method,
        backend=opts.backend,
        rtol=opts.rtol,
        atol=opts.atol,
        sample_dt=opts.sample_dt,
        t_end=t_end_,
        steps=run.steps,
        rhs_evals=run.nfev,
        rejected=run.rejected,
        wall_time=wall,
        setup_time=prep.setup_time,
        diagnostics_time=time.perf_counter() - diag0,
        complete=run.message == "",
        message=run.message or "ok",
        controller_updates=len(run.updates),
        control_time=run.control_time,
    )
    result = Result(
        t=t,
        y=y,
        system=prep.system,
        motion=prep.motion,
        initial=prep.initial,
        controller=ctl_dict,
        stats=stats,
        diag=diag,
        options=opts,
        config_sha256=run_digest(
            prep.system,
            prep.motion,
            prep.initial,
            ctl_dict,
            opts,
            basis=_basis_record(kernel, prep.basis),
        ),
        scales=scales,
    )
    return _on_separation(result, opts.on_separation, prep.basis)


def _on_separation(result: Result, action: str, basis: ModeBasis | None) -> Result:
    """Apply ``solver.on_separation``: warn about a lift-off, or end the result there.

    The compiled loop has no event functions: a ``"stop"`` run of the fast backend stops
    integrating at its first pause (every 1/200 of the run) after a sample with a negative
    contact force, other paths integrate to the end; either way the result is then cut at the
    first sample past the first crossing (:meth:`Result.separations`, linearly interpolated
    between samples). What comes before a crossing does not depend on what comes after it, so
    the kept samples are those a run stopped at the crossing would have.
    """
    if action == "ignore" or result.t.size == 0:
        return result
    if action == "warn":
        result.check_contact("warn", basis)
        return result
    sep = result.separations(basis)
    if not sep:
        return result
    t0 = sep[0][0]
    keep = int(np.searchsorted(result.t, t0, side="right"))  # samples t <= t0 ...
    keep = min(keep + 1, result.t.size)  # ... and the first one past it (force < 0)
    if t0 == result.t[0]:
        keep = 1
    msg = (
        f"the load would lift off the beam at {result.when(t0)}: the contact force changes "
        "sign; stopped there (solver.on_separation = 'stop')"
    )
    if t0 == result.t[0]:  # not a lift-off along the way: the start does not press on the beam
        msg += (
            "; the initial state does not rest on the beam (its contact force is negative at "
            "the start): start from the static equilibrium, Initial(static=True) or [initial] "
            "static = true"
        )
    stats = dataclasses.replace(result.stats, complete=False, message=msg)
    return dataclasses.replace(
        result,
        t=result.t[:keep],
        y=result.y[:keep],
        diag=result.diag[:keep],
        stats=stats,
    )


def simulate(
    system: System,
    motion: Motion,
    initial: Initial | None = None,
    t_end: float | None = None,
    controller: Controller | SampledController | None = None,
    *,
    solver: SolverOptions | None = None,
    basis: ModeBasis | None = None,
    progress: bool = False,
    scales: Scales | None = None,
    **options: Any,
) -> Result:
    """Integrate the equations of motion (eqs. 3.7-3.9) for a prescribed cart motion.

    Parameters
    ----------
    system : System
        The simulated system: the *plant*. It may differ from the model a controller designs
        from (``InternalResonanceController(..., model=nominal)``).
    motion : Motion
        Prescribed cart motion s(t) (e.g. :class:`~beamcart.Trapezoid`).
    initial : Initial, optional
        Initial values (eqs. 2.24-2.25); default ``Initial()`` (Set 1 of Table 4.1).
    t_end : float, optional
        Final time; overrides ``solver.t_end``. Default: the end of the motion profile (or 100
        for a stationary cart).
    controller : Controller or SampledController, optional
        Gains; default no feedback (``ConstantGains()``).
    solver : SolverOptions, optional
        Solver settings (defaults: :class:`SolverOptions`).
    basis : ModeBasis, optional
        Galerkin basis (default: the clamped-free modes of :func:`beamcart.cantilever`).
    progress : bool
        Show a progress bar over simulated time.
    scales : Scales, optional
        For a case described in SI units (``RunConfig.scales``): kept as
        :attr:`Result.scales`, so that summaries, figures and lift-off messages also give
        seconds and metres. The integration itself is nondimensional either way.
    **options
        Any field of :class:`SolverOptions` (``method``, ``backend``, ``rtol``, ``atol``,
        ``sample_dt``, ``max_step``, ``max_steps``), overriding ``solver``.

    Returns
    -------
    Result
        With ``stats.complete`` False (and a message) if the run stopped early; the samples up
        to that time are kept. Ctrl-C stops the run the same way. Runs also stop when a state
        component exceeds 1e3 (divergence) or the step falls below 1e-13 t_end.

    Raises
    ------
    ValueError
        For invalid inputs (the message names the field).
    """
    with _sigint_seen() as interrupted:  # from the start: compilation happens in prepare too
        prep = prepare(
            system, motion, initial, t_end, controller, solver=solver, basis=basis, **options
        )
        wall = integrate_prepared(prep, progress, interrupted)
    return finish(prep, wall, scales)


#: the keys a case of :func:`simulate_many` may have (the keyword arguments of :func:`simulate`)
CASE_KEYS = ("system", "motion", "initial", "t_end", "controller", "basis")


def simulate_many(
    cases: Iterable[Mapping[str, Any]],
    *,
    solver: SolverOptions | None = None,
    progress: bool = False,
    **options: Any,
) -> list[Result]:
    """Integrate a batch of runs, the scheduled fast-backend ones in one compiled call.

    Each case is a mapping of :func:`simulate`'s arguments (``system``, ``motion`` required;
    ``initial``, ``t_end``, ``controller``, ``basis`` optional); the solver settings are shared.
    Runs with a scheduled controller on the fast backend are integrated together by
    :func:`beamcart.integrate.rk_run_many`: one compiled call advances every lane, each with
    its own adaptive steps (no lockstep: a lane that needs more steps does not slow the
    others), so each result equals that of :func:`simulate` for the same case bit for bit
    (the same steps, the same arithmetic; ``tests/test_batch.py``). Lanes may differ in
    n_modes, formulation, basis, gains, motion and t_end. Sampled-data controllers and the
    SciPy backend are run one by one through :func:`simulate`'s own path.

    Parameters
    ----------
    cases : iterable of mapping
        The runs.
    solver : SolverOptions, optional
        Shared solver settings.
    progress : bool
        Show a progress bar over the summed simulated time of the batch.
    **options
        Fields of :class:`SolverOptions` overriding ``solver`` (as :func:`simulate`).

    Returns
    -------
    list of Result
        In the order of ``cases``. Ctrl-C stops every unfinished lane with the same message as
        :func:`simulate` (their samples so far are kept).

    Raises
    ------
    ValueError
        If a case is not a mapping, lacks ``system`` or ``motion``, has another key, or any
        input is invalid (the message names the case by its index).
    """
    preps: list[Prepared] = []
    for i, case in enumerate(cases):
        if not isinstance(case, Mapping):
            raise ValueError(f"case {i} must be a mapping of simulate()'s arguments, got {case!r}")
        extra = sorted(set(case) - set(CASE_KEYS))
        if extra:
            raise ValueError(
                f"case {i} has an unknown key {extra[0]!r} (allowed: {', '.join(CASE_KEYS)})"
            )
        missing = [k for k in ("system", "motion") if k not in case]
        if missing:
            raise ValueError(f"case {i} lacks {missing[0]!r}")
        try:
            preps.append(prepare(**case, solver=solver, **options))
        except ValueError as exc:
            raise ValueError(f"case {i}: {exc}") from None
    walls = [0.0] * len(preps)
    lanes = [i for i, p in enumerate(preps) if p.batchable]
    for i, p in enumerate(preps):
        if not p.batchable:
            walls[i] = integrate_prepared(p, progress)
    if lanes:
        wall = _run_batch([preps[i] for i in lanes], progress)
        for i in lanes:  # the batch's wall time, shared out by the steps each lane took
            steps = sum(preps[j].run.steps for j in lanes) or 1
            walls[i] = wall * preps[i].run.steps / steps
    return [finish(p, w) for p, w in zip(preps, walls, strict=True)]


def _run_batch(preps: list[Prepared], progress: bool) -> float:
    """Integrate scheduled fast-backend runs together (:func:`rk_run_many`); wall seconds."""
    method = {p.options.method for p in preps}
    assert len(method) == 1  # the solver options are shared
    tab = TABLEAUX[method.pop()].loop_arrays()
    L = len(preps)
    opts = np.empty((L, len(LoopOptions._fields)))
    t_bounds = np.empty(L)
    states = np.zeros((L, 2))
    counters = np.zeros((L, 5), dtype=np.int64)
    counters[:, 0] = 1
    counters[:, 2] = 1  # the derivative at t = 0, below
    codes = np.full(L, RUN_PAUSED, dtype=np.int64)
    lanes = []
    for lane, p in enumerate(preps):
        o, run, kern = p.options, p.run, p.kernel
        t_end = float(p.ends[-1])
        opts[lane] = _loop_options(o, t_end)
        lw = LoopWork.for_tableau(tab, run.y.size)
        lanes.append([*kern.data, *kern.work, *lw, run.y, kern.rhs(0.0, run.y), run.t_out,
                      run.y_out])  # fmt: skip
        t_bounds[lane] = t_end
    buf, off, shp = pack_lanes(lanes)
    chunks = t_bounds / 200.0
    stack = ExitStack()
    bar = _Progress(progress, float(np.sum(t_bounds)), stack.enter_context(_sigint_seen()))
    budget = 2000
    wall0 = time.perf_counter()
    try:
        active = L
        while active:
            counters[:, 4] = counters[:, 1] + max(budget // active, 10)
            c0 = time.perf_counter()
            active = rk_run_many(tab, opts, buf, off, shp, states, t_bounds, chunks, counters,
                                 codes)  # fmt: skip
            budget = _steer(budget, time.perf_counter() - c0)
            bar.update(float(np.sum(states[:, 0])))
    except KeyboardInterrupt:
        for lane, p in enumerate(preps):
            if codes[lane] == RUN_PAUSED:
                p.run.message = f"{INTERRUPTED_MESSAGE} at t = {states[lane, 0]:.6g}"
                codes[lane] = RUN_DONE
    finally:
        bar.close()
        stack.close()
    wall = time.perf_counter() - wall0
    iy, iyo = len(LANE_FIELDS) - 4, len(LANE_FIELDS) - 1
    for lane, p in enumerate(preps):
        run = p.run
        run.y[:] = buf[off[lane, iy] : off[lane, iy] + run.y.size]
        run.y_out[:] = buf[off[lane, iyo] : off[lane, iyo] + run.y_out.size].reshape(
            run.y_out.shape
        )
        if not run.message:
            run.message = failure_message(
                int(codes[lane]), states[lane, 0], states[lane, 1], p.options.max_steps
            )
        run.t = float(states[lane, 0])
        run.filled = int(counters[lane, 0])
        run.steps, run.nfev = int(counters[lane, 1]), int(counters[lane, 2])
        run.rejected = int(counters[lane, 3])
    return wall


# ------------------------------------------------------------------ time-varying moving force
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
    :func:`simulate` and gives only the beam's response (no energy, no controller, no config
    key); the force has no inertia, so nothing else moves.

    Parameters
    ----------
    system : System
        With ``load = "force"`` and ``gravity > 0`` (the force's mean ``m gravity``).
    motion : Motion
        Path of the force.
    amplitude : callable
        ``A(t)``, e.g. :class:`HarmonicForce`; vectorised or scalar.
    t_end : float, optional
        Final time (default: the end of the motion, as :func:`simulate`).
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

    t_out = _sample_times(t_end_, opts.sample_dt)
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
