"""``simulate()``: system + motion + controller -> integrated :class:`~beamcart.Result`.

Two backends share the same compiled model (:mod:`beamcart.model`):

* ``"fast"`` (default): the whole adaptive loop compiled with numba (:func:`_rk_run`), sampling
  on the fly at ``sample_dt`` with each method's dense output;
* ``"scipy"``: SciPy's own ``OdeSolver`` classes stepped from Python, the reference.

Both use SciPy's step-size controller, so they take the same steps up to rounding.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .control import ConstantGains, Controller
from .integrate import (
    METHOD_IDS,
    METHODS,
    RUN_DIVERGED,
    RUN_DONE,
    RUN_MAX_STEPS,
    RUN_NONFINITE,
    RUN_PAUSED,
    RUN_SINGULAR,
    RUN_STEP_TOO_SMALL,
    _rk_run,
    scipy_method,
    tableau_arrays,
)
from .model import Kernel, make_kernel
from .motion import Motion
from .params import System, _check_real
from .result import Initial, Result

__all__ = ["BACKENDS", "simulate"]

BACKENDS = ("fast", "scipy")
MAX_SAMPLES = 20_000_000
#: a state component beyond this (1000 beam lengths, or rates to match) means divergence
Y_LIMIT = 1e3
#: smallest step allowed, relative to t_end (SciPy's own floor is 10 ulp of t)
H_FLOOR_REL = 1e-13
#: default step budget of one run
MAX_STEPS = 10_000_000


def _sample_times(t_end: float, sample_dt: float) -> np.ndarray:
    n = math.floor(t_end / sample_dt + 1e-9)
    t = np.arange(n + 1) * sample_dt
    if t_end - t[-1] > 1e-9 * sample_dt:
        t = np.append(t, t_end)
    return t


def _validate(
    system: Any,
    motion: Any,
    initial: Any,
    t_end: Any,
    method: Any,
    rtol: Any,
    atol: Any,
    sample_dt: Any,
    backend: Any,
    max_step: Any,
) -> tuple[float, ...]:
    if not isinstance(system, System):
        raise ValueError(f"system must be a beamcart.System, got {type(system).__name__}")
    if not isinstance(motion, Motion):
        raise ValueError(f"motion must be a beamcart motion profile, got {type(motion).__name__}")
    if not isinstance(initial, Initial):
        raise ValueError(f"initial must be a beamcart.Initial, got {type(initial).__name__}")
    t_end = _check_real("t_end", t_end, lo=0.0, lo_open=True, hi=1e7)
    rtol = _check_real("rtol", rtol, lo=1e-14, hi=0.1)
    atol = _check_real("atol", atol, lo=1e-300, hi=1.0)
    sample_dt = _check_real("sample_dt", sample_dt, lo=0.0, lo_open=True, hi=t_end)
    max_step = (
        _check_real("max_step", max_step, lo=0.0, lo_open=True)
        if math.isfinite(float(max_step))
        else math.inf
    )
    if t_end / sample_dt > MAX_SAMPLES:
        raise ValueError(
            f"sample_dt = {sample_dt:g} gives {t_end / sample_dt:.3g} samples over t_end = "
            f"{t_end:g}; at most {MAX_SAMPLES:.0e} are allowed (raise sample_dt)"
        )
    if method not in METHODS:
        raise ValueError(f"method = {method!r} is not one of {', '.join(METHODS)}")
    if backend not in BACKENDS:
        raise ValueError(f"backend = {backend!r} is not one of {', '.join(BACKENDS)}")
    if backend == "fast" and method not in METHOD_IDS:
        raise ValueError(f"method = {method!r} needs backend='scipy' (fast: DOP853, RKF45)")
    if t_end > motion.t_end and not motion.ends_at_rest():
        raise ValueError(
            f"t_end = {t_end:g} runs past the end of the motion profile ({motion.t_end:g}), "
            "which does not end at rest; extend the profile or shorten t_end"
        )
    return t_end, rtol, atol, sample_dt, max_step


class _Progress:
    """A tqdm bar over simulated time (no-op when disabled)."""

    def __init__(self, enabled: bool, t_end: float) -> None:
        self.bar = None
        self.last = 0.0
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


def _collapsed(t: float, h: float) -> str:
    return f"step size collapsed to {h:.3g} at t = {t:.6g} (the solution is not smooth there)"


def _too_many(t: float, n: int) -> str:
    return f"stopped after {n} steps at t = {t:.6g} (max_steps; raise it or loosen rtol)"


def _run_scipy(
    kernel: Kernel,
    y0: np.ndarray,
    t_out: np.ndarray,
    method: str,
    rtol: float,
    atol: float,
    max_step: float,
    progress: _Progress,
    max_steps: int = MAX_STEPS,
) -> tuple[int, dict[str, Any], str]:
    """Step SciPy's solver; returns (samples filled, counters, failure message or '')."""
    cls = scipy_method(method)
    if isinstance(cls, str):
        from scipy.integrate import DOP853 as _D
        from scipy.integrate import RK45 as _R

        cls = {"DOP853": _D, "RK45": _R}[cls]
    y_out = np.empty((t_out.size, y0.size))
    y_out[0] = y0
    filled = 1
    t_end = float(t_out[-1])
    solver = cls(kernel.rhs, 0.0, y0.copy(), t_end, rtol=rtol, atol=atol, max_step=max_step)
    steps = 0
    message = ""
    while solver.status == "running":
        try:
            solver.step()
        except FloatingPointError as exc:
            message = str(exc)
            break
        except KeyboardInterrupt:
            message = f"interrupted by the user at t = {solver.t:.6g}"
            break
        if solver.status == "failed":
            message = (
                f"step size collapsed at t = {solver.t:.6g} ({solver._messages})"
                if hasattr(solver, "_messages")
                else f"step size collapsed at t = {solver.t:.6g}"
            )
            break
        steps += 1
        if not np.all(np.isfinite(solver.y)):
            message = f"non-finite state at t = {solver.t:.6g}"
            break
        if np.max(np.abs(solver.y)) > Y_LIMIT:
            message = _diverged(solver.t)
            break
        if solver.step_size is not None and solver.step_size < H_FLOOR_REL * t_end:
            message = _collapsed(solver.t, solver.step_size)
            break
        if steps >= max_steps:
            message = _too_many(solver.t, max_steps)
            break
        j = filled
        while j < t_out.size and t_out[j] <= solver.t:
            j += 1
        if j > filled:
            sol = solver.dense_output()
            y_out[filled:j] = sol(t_out[filled:j]).T
            filled = j
        progress.update(solver.t)
    counters = {"steps": steps, "rhs_evals": int(solver.nfev), "rejected": None}
    return filled, {"y": y_out, **counters}, message


def _failure_message(code: int, state: np.ndarray, max_steps: int) -> str:
    """Message for a compiled-loop result code ('' when the run completed)."""
    message = ""
    if code == RUN_STEP_TOO_SMALL:
        message = _collapsed(state[0], state[1])
    elif code == RUN_DIVERGED:
        message = _diverged(state[0])
    elif code == RUN_MAX_STEPS:
        message = _too_many(state[0], max_steps)
    elif code == RUN_NONFINITE:
        message = f"non-finite state (NaN/Inf) at t = {state[0]:.6g}"
    elif code == RUN_SINGULAR:
        message = (
            f"mass matrix not positive definite at t = {state[0]:.6g} (slope under the "
            "cart too large for the small-slope model)"
        )
    elif code != RUN_DONE:  # pragma: no cover
        message = f"integrator returned code {code}"
    return message


def _run_fast(
    kernel: Kernel,
    y0: np.ndarray,
    t_out: np.ndarray,
    method: str,
    rtol: float,
    atol: float,
    max_step: float,
    progress: _Progress,
    max_steps: int = MAX_STEPS,
) -> tuple[int, dict[str, Any], str]:
    A, B, C, E, E3, E5, D = tableau_arrays(method)
    n = y0.size
    y = y0.copy()
    f = kernel.rhs(0.0, y)
    y_out = np.empty((t_out.size, n))
    y_out[0] = y0
    counters = np.array([1, 0, 1, 0], dtype=np.int64)  # next sample, steps, rhs evals, rejected
    state = np.array([0.0, 0.0])
    work = (kernel.work_M, kernel.work_f, kernel.work_ph, kernel.work_ev, kernel.work_gv)
    stages = max(B.size + 1, 16)
    K = np.zeros((stages, n))
    ytmp, ynew, fnew, scale = (np.zeros(n) for _ in range(4))
    Fw = np.zeros((7, n))
    t_end = float(t_out[-1])
    chunk = t_end / 200.0  # pause points for progress and Ctrl-C; they do not alter the steps
    code = RUN_PAUSED
    message = ""
    try:
        while code == RUN_PAUSED:
            t_pause = min(state[0] + chunk, t_end)
            code = _rk_run(
                METHOD_IDS[method],
                A,
                B,
                C,
                E,
                E3,
                E5,
                D,
                state,
                y,
                f,
                t_end,
                t_pause,
                rtol,
                atol,
                max_step,
                t_out,
                y_out,
                counters,
                kernel.args(),
                work,
                K,
                ytmp,
                ynew,
                fnew,
                scale,
                Fw,
                H_FLOOR_REL * t_end,
                Y_LIMIT,
                max_steps,
            )
            progress.update(state[0])
    except KeyboardInterrupt:
        message = f"interrupted by the user at t = {state[0]:.6g}"
    if not message:
        message = _failure_message(code, state, max_steps)
    return (
        int(counters[0]),
        {
            "y": y_out,
            "steps": int(counters[1]),
            "rhs_evals": int(counters[2]),
            "rejected": int(counters[3]),
        },
        message,
    )


def simulate(
    system: System,
    motion: Motion,
    initial: Initial | None = None,
    t_end: float | None = None,
    controller: Controller | None = None,
    *,
    method: str = "DOP853",
    rtol: float = 1e-8,
    atol: float = 1e-11,
    sample_dt: float = 0.01,
    backend: str = "fast",
    max_step: float = math.inf,
    progress: bool = False,
    max_steps: int = MAX_STEPS,
) -> Result:
    """Integrate the equations of motion (eqs. 3.7-3.9) for a prescribed cart motion.

    Parameters
    ----------
    system : System
        Nondimensional parameters and formulation.
    motion : Motion
        Prescribed cart motion s(t) (e.g. :class:`~beamcart.Trapezoid`).
    initial : Initial, optional
        Initial values (eqs. 2.24-2.25); default ``Initial()`` (Set 1 of Table 4.1).
    t_end : float, optional
        Final time; default: the end of the motion profile (or 100 for a stationary cart).
    controller : Controller, optional
        Gains; default no feedback (``ConstantGains()``).
    method : {"DOP853", "RKF45", "RK45"}
        Embedded Runge-Kutta pair (``RK45`` only with ``backend="scipy"``).
    rtol, atol : float
        Relative and absolute local error tolerances (SciPy's meaning).
    sample_dt : float
        Spacing of the output samples (dense output; the steps are chosen adaptively).
    backend : {"fast", "scipy"}
        Compiled loop or SciPy's stepper (reference).
    max_step : float
        Largest step allowed.
    progress : bool
        Show a progress bar over simulated time.
    max_steps : int
        Step budget; the run stops (incomplete, with a message) when it is spent. Runs also stop
        when a state component exceeds 1e3 (divergence) or the step falls below 1e-13 t_end.

    Returns
    -------
    Result
        With ``stats["complete"]`` False (and a message) if the run stopped early; the samples
        up to that time are kept. Ctrl-C stops the run the same way.
    """
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r} must be a positive integer")
    initial = Initial() if initial is None else initial
    ctl: Controller = ConstantGains() if controller is None else controller
    if t_end is None:
        t_end = motion.t_end if isinstance(motion, Motion) and motion.t_end > 0 else 100.0
    t_end, rtol, atol, sample_dt, max_step = _validate(
        system, motion, initial, t_end, method, rtol, atol, sample_dt, backend, max_step
    )
    setup0 = time.perf_counter()
    gains = ctl.schedule(system, motion, t_end)
    kernel = make_kernel(system, motion, gains, kdp=ctl.kdp, kdq=ctl.kdq)
    y0 = initial.state(system)
    t_out = _sample_times(t_end, sample_dt)
    bar = _Progress(progress, t_end)
    wall0 = time.perf_counter()
    setup = wall0 - setup0
    run = _run_fast if backend == "fast" else _run_scipy
    try:
        filled, out, message = run(kernel, y0, t_out, method, rtol, atol, max_step, bar, max_steps)
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    t = t_out[:filled]
    y = out.pop("y")[:filled]
    stats = {
        **out,
        "method": method,
        "backend": backend,
        "rtol": rtol,
        "atol": atol,
        "sample_dt": sample_dt,
        "t_end": t_end,
        "wall_time": wall,
        "setup_time": setup,
        "complete": message == "",
        "message": message or "ok",
    }
    diag0 = time.perf_counter()
    diag = kernel.diagnostics(t, y) if t.size else np.zeros((0, 12))
    stats["diagnostics_time"] = time.perf_counter() - diag0
    return Result(
        t=t,
        y=y,
        system=system,
        motion=motion,
        initial=initial,
        controller=ctl.to_dict(),
        stats=stats,
        diag=diag,
    )
