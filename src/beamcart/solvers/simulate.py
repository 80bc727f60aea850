"""``simulate()``: plant + motion + controller -> integrated :class:`~beamcart.Result`.

A run is checked and set up (:func:`prepare`: :mod:`beamcart.solvers.checks`, the compiled
model, the initial state), integrated with its backend (:func:`integrate_prepared`:
:mod:`beamcart.solvers.backends`) and turned into its :class:`~beamcart.Result`
(:func:`finish`: diagnostics, statistics, the run hash, ``on_separation``). Two backends share
the same compiled model (:mod:`beamcart.model`) and tableaux (:mod:`beamcart.solvers.tableaux`):

* ``"fast"`` (default): the whole adaptive loop compiled with numba
  (:func:`~beamcart.solvers.loop.rk_run`), sampling on the fly at ``sample_dt`` with each
  method's dense output;
* ``"scipy"``: SciPy's own ``OdeSolver`` classes stepped from Python, the reference.

Both use SciPy's step-size controller, so they take the same steps up to rounding. A run is a
sequence of *segments*: one for a scheduled controller, one per sample period for a sampled-data
controller (no step crosses a sample instant; the gains change between segments). A SIGINT is
recorded from the start of :func:`simulate` (:func:`sigint_seen`: compilation happens in
:func:`prepare` too) and stops the run at its next check, keeping its samples.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from ..control.controllers import ConstantGains, Controller, SampledController, is_sampled
from ..core.executors import forward_interrupt
from ..model.basis import ModeBasis
from ..model.kernel import GAIN_CHANNELS, Kernel, make_kernel
from ..model.motion import Motion
from ..model.params import Initial, Scales, System
from .backends import Control, Progress, Run, run_fast, run_fast_sampled, run_scipy
from .checks import (
    check_feasible,
    check_initial_state,
    initial_state,
    sample_times,
    validate_inputs,
)
from .options import SolverOptions
from .result import Result, SolverStats, run_digest

__all__ = [
    "Prepared",
    "finish",
    "integrate_prepared",
    "prepare",
    "sigint_seen",
    "simulate",
]


def _segments(t_end: float, ctl: Any) -> np.ndarray:
    """End times of the integration segments (sample instants of a sampled controller)."""
    if not is_sampled(ctl):
        return np.array([t_end])
    dt_c = float(ctl.dt_c)
    k = np.arange(1, math.floor(t_end / dt_c * (1 + 1e-12)) + 1) * dt_c
    k = k[k < t_end * (1 - 1e-12)]
    return np.append(k, t_end)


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


def _gain_history(run: Run, t_end: float) -> tuple[np.ndarray, np.ndarray]:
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
        """Whether :func:`beamcart.simulate_many` integrates it in the batched compiled call.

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
    t_out = sample_times(t_end_, opts.sample_dt)
    return Prepared(
        system=system,
        motion=motion,
        initial=initial,
        controller=ctl,
        options=opts,
        basis=basis,
        kernel=kernel,
        run=Run(kernel, y0, t_out),
        ends=_segments(t_end_, ctl),
        sampled=sampled,
        setup_time=time.perf_counter() - setup0,
    )


@contextmanager
def sigint_seen() -> Iterator[threading.Event]:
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
        Set when a SIGINT arrived (from :func:`sigint_seen` around a longer stretch, e.g.
        :func:`simulate` covers :func:`prepare` too); default: one installed for the call.

    Returns
    -------
    float
    """
    opts = prep.options
    assert opts.t_end is not None
    if interrupted is not None:
        return _integrate(prep, opts, Progress(progress, opts.t_end, interrupted))
    with sigint_seen() as seen:
        return _integrate(prep, opts, Progress(progress, opts.t_end, seen))


def _integrate(prep: Prepared, opts: SolverOptions, bar: Progress) -> float:
    wall0 = time.perf_counter()
    try:
        if not prep.sampled:
            run = run_fast if opts.backend == "fast" else run_scipy
            run(prep.run, opts, prep.ends, lambda: True, bar)
        else:
            control = Control(prep.run, prep.controller, prep.system)
            if opts.backend == "fast":
                run_fast_sampled(prep.run, opts, prep.ends, control, bar)
            else:
                run_scipy(prep.run, opts, prep.ends, control.before_segment, bar)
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
    with sigint_seen() as interrupted:  # from the start: compilation happens in prepare too
        prep = prepare(
            system, motion, initial, t_end, controller, solver=solver, basis=basis, **options
        )
        wall = integrate_prepared(prep, progress, interrupted)
    return finish(prep, wall, scales)


#: the keys a case of :func:`simulate_many` may have (the keyword arguments of :func:`simulate`)
