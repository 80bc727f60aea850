"""``simulate_many()``: a batch of runs, the scheduled fast-backend ones in one compiled call.

Every case is checked and set up by :func:`~beamcart.solvers.simulate.prepare` and finished by
:func:`~beamcart.solvers.simulate.finish`, as one :func:`beamcart.simulate` run is; in between,
the runs with a scheduled controller on the fast backend are packed into one buffer
(:func:`~beamcart.solvers.loop.pack_lanes`) and advanced together by
:func:`~beamcart.solvers.loop.rk_run_many`, each lane with its own adaptive steps, so that each
result equals that of :func:`beamcart.simulate` bit for bit. The others go through
:func:`~beamcart.solvers.simulate.integrate_prepared` one by one.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from contextlib import ExitStack
from typing import Any

import numpy as np

from ..core.executors import INTERRUPTED_MESSAGE
from ..model.kernel import EXACT_ARG
from .backends import Progress, failure_message, steer_budget
from .loop import LANE_FIELDS, pack_lanes, rk_run_many
from .options import RUN_DONE, RUN_PAUSED, LoopOptions, LoopWork, SolverOptions, loop_options
from .result import Result
from .simulate import Prepared, finish, integrate_prepared, prepare, sigint_seen
from .tableaux import TABLEAUX

__all__ = ["CASE_KEYS", "simulate_many"]

#: the keys a case of :func:`simulate_many` may have (the arguments of :func:`beamcart.simulate`)
CASE_KEYS = ("system", "motion", "initial", "t_end", "controller", "basis")


def simulate_many(
    cases: Iterable[Mapping[str, Any]],
    *,
    solver: SolverOptions | None = None,
    progress: bool = False,
    **options: Any,
) -> list[Result]:
    """Integrate a batch of runs, the scheduled fast-backend ones in one compiled call.

    Each case is a mapping of :func:`beamcart.simulate`'s arguments (``system``, ``motion``
    required; ``initial``, ``t_end``, ``controller``, ``basis`` optional); the solver settings
    are shared. Runs with a scheduled controller on the fast backend are integrated together by
    :func:`beamcart.solvers.loop.rk_run_many`: one compiled call advances every lane, each with
    its own adaptive steps (no lockstep: a lane that needs more steps does not slow the
    others), so each result equals that of :func:`beamcart.simulate` for the same case bit for
    bit (the same steps, the same arithmetic; ``tests/test_batch.py``). Lanes may differ in
    n_modes, formulation, basis, gains, motion and t_end. Sampled-data controllers and the
    SciPy backend are run one by one through :func:`beamcart.simulate`'s own path.

    Parameters
    ----------
    cases : iterable of mapping
        The runs.
    solver : SolverOptions, optional
        Shared solver settings.
    progress : bool
        Show a progress bar over the summed simulated time of the batch.
    **options
        Fields of :class:`SolverOptions` overriding ``solver`` (as :func:`beamcart.simulate`).

    Returns
    -------
    list of Result
        In the order of ``cases``. Ctrl-C stops every unfinished lane with the same message as
        :func:`beamcart.simulate` (their samples so far are kept).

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
        opts[lane] = loop_options(o, t_end)
        lw = LoopWork.for_tableau(tab, run.y.size)
        lanes.append([*kern.data, *kern.work, *lw, run.y, kern.rhs(0.0, run.y), run.t_out,
                      run.y_out])  # fmt: skip
        t_bounds[lane] = t_end
    buf, off, shp = pack_lanes(lanes)
    # one compiled call for every lane: the large-amplitude code is compiled only if a lane needs it
    exact = EXACT_ARG if any(p.kernel.exact is not None for p in preps) else None
    chunks = t_bounds / 200.0
    stack = ExitStack()
    bar = Progress(progress, float(np.sum(t_bounds)), stack.enter_context(sigint_seen()))
    budget = 2000
    wall0 = time.perf_counter()
    try:
        active = L
        while active:
            counters[:, 4] = counters[:, 1] + max(budget // active, 10)
            c0 = time.perf_counter()
            active = rk_run_many(tab, opts, buf, off, shp, states, t_bounds, chunks, counters,
                                 codes, exact)  # fmt: skip
            budget = steer_budget(budget, time.perf_counter() - c0)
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
