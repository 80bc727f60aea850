"""The three integration paths of a run and what they share.

* :func:`run_fast` -- the compiled loop (:func:`~beamcart.solvers.loop.rk_run`), called per
  segment and resumed every 1/200 of the run or every step budget (progress and Ctrl-C);
* :func:`run_fast_sampled` -- the compiled loop for a sampled-data controller: the compiled
  generator :func:`~beamcart.solvers.loop.rk_sampled`, resumed once per sample, with the
  controller's ``update`` called from Python in between (zero-order hold);
* :func:`run_scipy` -- SciPy's own ``OdeSolver`` classes stepped from Python, the reference
  (one solver object per segment).

All three advance a :class:`Run` (samples, counters, message), report to a :class:`Progress`
(which also raises ``KeyboardInterrupt`` once a SIGINT was seen) and stop with the same messages
(:func:`failure_message`). A sampled-data controller's side of a run is a :class:`Control`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..control.controllers import Gains, Measurement, check_effective_stiffness
from ..core.executors import INTERRUPTED_MESSAGE
from ..model.kernel import GAIN_CHANNELS, MEASURE_FIELDS, Kernel, measure_into
from ..model.params import System
from .loop import C_BUDGET, rk_run, rk_sampled
from .options import (
    H_FLOOR_REL,
    RUN_DIVERGED,
    RUN_DONE,
    RUN_MAX_STEPS,
    RUN_NONFINITE,
    RUN_PAUSED,
    RUN_SINGULAR,
    RUN_STEP_TOO_SMALL,
    Y_LIMIT,
    LoopWork,
    SolverOptions,
    loop_options,
)
from .tableaux import TABLEAUX, scipy_solver_class

__all__ = [
    "CHUNK_SECONDS",
    "Control",
    "Progress",
    "Run",
    "failure_message",
    "run_fast",
    "run_fast_sampled",
    "run_scipy",
    "steer_budget",
]

#: target wall time of one compiled call of the loop (progress and Ctrl-C are served between)
CHUNK_SECONDS = 0.1


class Progress:
    """A tqdm bar over simulated time (no-op when disabled), and the run's interrupt check.

    Every backend calls :meth:`update` between compiled calls (about every 0.1 s). It raises
    ``KeyboardInterrupt`` when a SIGINT arrived since the run started (``interrupted``, from
    :func:`beamcart.solvers.simulate.sigint_seen`), even if the ``KeyboardInterrupt`` that Python
    raised for it was lost: a signal that lands while numba compiles (30 s with an empty cache)
    can be raised inside library code that swallows it.

    Parameters
    ----------
    enabled : bool
        Show the bar.
    t_end : float
        Simulated time of the whole bar.
    interrupted : threading.Event, optional
        Set when a SIGINT arrived.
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
        """Advance the bar to simulated time ``t``; raise ``KeyboardInterrupt`` if interrupted."""
        if self.interrupted is not None and self.interrupted.is_set():
            raise KeyboardInterrupt
        if self.bar is not None and t > self.last:
            self.bar.update(t - self.last)
            self.last = t

    def close(self) -> None:
        """Close the bar."""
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
        Result code of :func:`beamcart.solvers.loop.rk_run`.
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


class Run:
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


class Control:
    """A sampled-data controller's side of a run: a measurement in, the gains to hold out.

    ``row`` holds ``(K_p, K_q, K_dp, K_dq)`` of the last accepted :class:`Gains` (what the
    kernel holds during a segment); ``run.updates`` records them with their time. The fast
    backend's loop (:func:`run_fast_sampled`) does the same steps as :meth:`apply` inline.
    """

    def __init__(self, run: Run, ctl: Any, system: System) -> None:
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


def steer_budget(budget: int, spent: float) -> int:
    """Return the next step budget, so that one compiled call lasts about ``CHUNK_SECONDS``."""
    if spent <= 0.0:
        return budget
    scale = min(4.0, max(0.25, CHUNK_SECONDS / spent))
    return int(min(max(budget * scale, 10), 10_000_000))


def run_fast(
    run: Run,
    options: SolverOptions,
    ends: np.ndarray,
    before_segment: Callable[[], bool],
    progress: Progress,
) -> None:
    """Run the fast backend's loop: one :func:`~beamcart.solvers.loop.rk_run` call per pause.

    Each segment ``(t, ends[j]]`` starts with ``before_segment()`` (False stops the run) and a
    fresh derivative; the loop pauses every 1/200 of the run and after a step budget steered to
    ``CHUNK_SECONDS`` of wall time (progress and Ctrl-C; pauses do not alter the steps). Fills
    ``run`` (samples, counters, message).
    """
    kernel = run.kernel
    tab = TABLEAUX[options.method].loop_arrays()
    t_end = float(ends[-1])
    opts = loop_options(options, t_end)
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
    # is then cut at the crossing (simulate.finish), exactly as a run integrated to the end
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
                    kernel.exact,
                )
                budget = steer_budget(budget, time.perf_counter() - c0)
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


def _lifted_off(run: Run, kernel: Kernel, start: int, stop: int) -> bool:
    """Whether a sample in ``[start, stop)`` of the run has a negative contact force."""
    return any(
        kernel.contact_force(float(run.t_out[i]), run.y_out[i]) < 0.0 for i in range(start, stop)
    )


def run_fast_sampled(
    run: Run,
    options: SolverOptions,
    ends: np.ndarray,
    control: Control,
    progress: Progress,
) -> None:
    """Run the fast backend's loop for a sampled-data controller: one compiled call per sample.

    :func:`beamcart.solvers.loop.rk_sampled` (a compiled generator, resumed once per sample)
    sets the held gains, restarts the derivative, integrates to the next sample instant and
    measures there; Python calls the controller in between. The same steps and arithmetic as
    one :func:`rk_run` segment per sample.
    """
    kernel = run.kernel
    data, work = kernel.data, kernel.work
    tab = TABLEAUX[options.method].loop_arrays()
    t_end = float(ends[-1])
    opts = loop_options(options, t_end)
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
                        gains, meas, kernel.exact).__next__  # fmt: skip
    bar = progress.bar is not None
    perf = time.perf_counter
    # Control.apply, inline (a few microseconds a sample matter here: bench_sampled.py)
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
                counters[C_BUDGET] = steer_budget(int(counters[C_BUDGET]), perf() - c1)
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


def run_scipy(
    run: Run,
    options: SolverOptions,
    ends: np.ndarray,
    before_segment: Callable[[], bool],
    progress: Progress,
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
