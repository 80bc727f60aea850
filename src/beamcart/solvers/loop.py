"""The compiled adaptive loop: one run (:func:`rk_run`), sampled-data runs, lockstep lanes.

Step-size control is SciPy's ``RungeKutta`` controller, reproduced exactly: RMS error norm with
scale ``atol + rtol max(|y_n|, |y_n+1|)``, factor ``0.9 err^(-1/(q+1))`` clipped to ``[0.2, 10]``,
no growth right after a rejection, SciPy's initial-step heuristic and ``min_step = 10 ulp(t)``.
Both backends therefore take the same step sequence up to rounding.

Everything method-specific is read from a :class:`~beamcart.solvers.tableaux.LoopTableau`, the
settings from :class:`~beamcart.solvers.options.LoopOptions`, the model from the arrays of
:mod:`beamcart.model.kernel` (its right-hand side is inlined). :func:`rk_run`, the compiled
generator :func:`rk_sampled` (a sampled-data controller's segments) and :func:`rk_run_many`
(many independent runs in one call, packed by :func:`pack_lanes`) live here together with the
helpers they inline, so that the compiled code of the loop is in one module.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model.kernel import (
    NO_REFCOUNT,
    STATUS_OK,
    KernelData,
    Workspace,
    measure_into,
    rhs_arrays,
    rhs_call,
)
from .options import (
    RUN_DIVERGED,
    RUN_DONE,
    RUN_MAX_STEPS,
    RUN_NONFINITE,
    RUN_PAUSED,
    RUN_SINGULAR,
    RUN_STEP_TOO_SMALL,
    LoopOptions,
    LoopWork,
)
from .tableaux import ERROR_DOP853

__all__ = ["C_BUDGET", "LANE_FIELDS", "pack_lanes", "rk_run", "rk_run_many", "rk_sampled"]


@njit(cache=True)
def _initial_step(t0, y0, f0, t_bound, q, opts, y1, f1, data, work, exact) -> float:
    """SciPy's ``select_initial_step`` (Hairer's heuristic), same arithmetic."""
    rtol = opts.rtol
    atol = opts.atol
    n = y0.size
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d0 += (y0[i] / sc) ** 2
        d1 += (f0[i] / sc) ** 2
    d0 = math.sqrt(d0 / n)
    d1 = math.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    for i in range(n):
        y1[i] = y0[i] + h0 * f0[i]
    par, stiff, k, bb, bc, _tip, mb, mc, gb, gc = data
    M, fw, ph, ev, gv = work
    rhs_call(t0 + h0, y1, f1, par, stiff, k, bb, bc, mb, mc, gb, gc, M, fw, ph, ev, gv, exact)
    d2 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (q + 1))
    return min(100.0 * h0, h1, interval, opts.max_step)


# no reference counting in the loop (model.NO_REFCOUNT): it allocates nothing and its caller
# owns the arrays; with it, every array bound to an argument of the inlined RHS's helpers is
# incremented and decremented atomically (108 call sites in the IR of a loop around the RHS),
# which numba's refcount pruning cannot remove across the helpers' branches
# (docs/performance.md, "Why numba's RHS was slower than C")
@njit(cache=True, **NO_REFCOUNT)
def rk_run(tab, opts, data, work, lw, state, y, f, t_bound, t_pause, t_out, y_out, counters, exact):
    """Advance the solution from ``state[0]`` with step ``state[1]`` (0 = choose one).

    Parameters
    ----------
    tab : LoopTableau
        The method (everything method-specific is read from it).
    opts : LoopOptions
        Tolerances and guards.
    data, work : KernelData, Workspace
        The model (:mod:`beamcart.model`).
    lw : LoopWork
        Scratch space.
    state : numpy.ndarray
        ``[t, h]``, updated.
    y, f : numpy.ndarray
        State at ``t`` and its derivative, updated.
    t_bound : float
        No step crosses it; the run returns ``RUN_DONE`` there.
    t_pause : float
        The run returns ``RUN_PAUSED`` after the first accepted step past it. Pauses never
        change the step sequence.
    t_out, y_out : numpy.ndarray
        Sample times and the samples, written as they are passed.
    counters : numpy.ndarray
        ``[next sample, steps, rhs evaluations, rejected steps, pause at step]``, updated; the
        run also pauses once the step count reaches the last entry (a bound on the work of one
        call, so that progress and Ctrl-C are served however stiff the problem).

    exact : bool or None
        :attr:`beamcart.model.kernel.Kernel.exact`: None for a small-slope kernel, whose
        large-amplitude code is then not compiled (:data:`beamcart.model.kernel.EXACT_ARG`).

    Returns
    -------
    int
        ``RUN_DONE``, ``RUN_PAUSED`` or a negative failure code.

    Notes
    -----
    A stage whose mass matrix is not positive definite rejects the step (it shrinks, as for a
    non-finite error); the run stops with ``RUN_SINGULAR`` only when the step reaches its floor.
    """
    A = tab.A
    C = tab.c
    P = tab.P
    K = lw.K
    ytmp = lw.ytmp
    ynew = lw.ynew
    fnew = lw.fnew
    scale = lw.scale
    Q = lw.Q
    acc = lw.acc
    rtol = opts.rtol
    atol = opts.atol
    # the model's arrays, unpacked once (a field read per call would cost a reference count)
    par, stiff, k, bb, bc, _tip, mb, mc, gb, gc = data
    M, fw, ph, ev, gv = work
    n = y.size
    n_stages = tab.n_stages
    n_total = A.shape[0]
    degree = P.shape[1]
    err_exp = tab.error_exponent
    t = state[0]
    h_abs = state[1]
    if h_abs <= 0.0:
        q = -1.0 / err_exp - 1.0
        h_abs = _initial_step(t, y, f, t_bound, q, opts, ytmp, fnew, data, work, exact)
        counters[2] += 1
    while True:
        if t >= t_bound:
            state[0] = t
            state[1] = h_abs
            return RUN_DONE
        min_step = max(10.0 * abs(np.nextafter(t, np.inf) - t), opts.h_floor)
        if counters[1] >= opts.max_steps:
            state[0] = t
            state[1] = h_abs
            return RUN_MAX_STEPS
        h_abs = min(h_abs, opts.max_step)
        h_abs = max(h_abs, min_step)
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        singular = False
        while not accepted:
            if h_abs < min_step:
                state[0] = t
                state[1] = h_abs
                return RUN_SINGULAR if singular else RUN_STEP_TOO_SMALL
            t_new = t + h_abs
            if t_new > t_bound:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            # stages
            # stages 1..s; stage s (row b of A) is y_new itself and K[s] = f(t_new, y_new):
            # one call site of the inlined right-hand side for all of them
            st = STATUS_OK
            for i in range(n):
                K[0, i] = f[i]
            for s in range(1, n_stages + 1):
                _stage_input(A, s, K, y, h, acc, ytmp)
                ts = t_new if s == n_stages else t + C[s] * h
                st = rhs_arrays(
                    ts, ytmp, K[s], par, stiff, k, bb, bc, mb, mc, gb, gc, M, fw, ph, ev, gv, exact
                )
                if st != STATUS_OK:
                    break
            counters[2] += n_stages
            err = np.inf
            if st != STATUS_OK:
                singular = True
            else:
                singular = False
                finite = True
                for i in range(n):
                    ynew[i] = ytmp[i]
                    if not (math.isfinite(ynew[i]) and math.isfinite(K[n_stages, i])):
                        finite = False
                    scale[i] = atol + max(abs(y[i]), abs(ynew[i])) * rtol
                if finite:
                    err = _error_norm(tab, K, scale, h, n, acc, ytmp)
            if err < 1.0:
                factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err**err_exp)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                if not math.isfinite(err):
                    if h_abs <= min_step * 1.0000001:
                        state[0] = t
                        state[1] = h_abs
                        return RUN_SINGULAR if singular else RUN_NONFINITE
                    h_abs = max(h_abs * 0.2, min_step)
                else:
                    h_abs *= max(0.2, 0.9 * err**err_exp)
                rejected = True
                counters[3] += 1
        # dense output for the samples inside (t, t_new]
        i_out = counters[0]
        if i_out < t_out.size and t_out[i_out] <= t_new:
            for s in range(n_stages + 1, n_total):  # extra stages of the interpolant
                _stage_input(A, s, K, y, h, acc, ytmp)
                rhs_arrays(
                    t + C[s] * h, ytmp, K[s], par, stiff, k, bb, bc, mb, mc, gb, gc,
                    M, fw, ph, ev, gv, exact,
                )  # fmt: skip
            counters[2] += n_total - n_stages - 1
            for r in range(degree):  # interpolant coefficients, once per step
                for i in range(n):
                    Q[r, i] = 0.0
                for j in range(n_total):  # summed in the order of j for every i (vectorised)
                    pj = P[j, r]
                    for i in range(n):
                        Q[r, i] += pj * K[j, i]
            while i_out < t_out.size and t_out[i_out] <= t_new:
                x = (t_out[i_out] - t) / h
                for i in range(n):
                    v = Q[degree - 1, i]
                    for r in range(degree - 2, -1, -1):
                        v = v * x + Q[r, i]
                    y_out[i_out, i] = y[i] + h * v * x
                i_out += 1
            counters[0] = i_out
        t = t_new
        big = False
        for i in range(n):
            y[i] = ynew[i]
            f[i] = K[n_stages, i]
            if abs(ynew[i]) > opts.y_limit:
                big = True
        counters[1] += 1
        if big:
            state[0] = t
            state[1] = h_abs
            return RUN_DIVERGED
        if (t >= t_pause or counters[1] >= counters[4]) and t < t_bound:
            state[0] = t
            state[1] = h_abs
            return RUN_PAUSED


#: index of the step budget of one resumption in the counters of :func:`rk_sampled`
C_BUDGET = 5


@njit(cache=True)
def rk_sampled(
    tab, opts, data, work, lw, state, y, f, ends, t_out, y_out, counters, gains, meas, exact
):
    """Integrate a sampled-data run segment by segment: a compiled generator (zero-order hold).

    The loop state stays in compiled code between samples: Python resumes the generator
    (``next``, ~0.1 us) instead of calling :func:`rk_run` with its arrays once per sample
    (~2 us of argument unboxing, ``docs/performance.md``). It yields

    1. ``RUN_DONE`` once first, with the measurement at ``state[0]`` in ``meas``;
    2. then for each segment ``(t, ends[j]]``: it holds ``gains`` (``[K_p, K_q, K_dp,
       K_dq]``, read when the segment starts, written into every piece of ``data.gc``),
       recomputes the derivative at the segment start with them (one RHS evaluation, counted)
       and advances with :func:`rk_run` to ``ends[j]``, yielding each time that returns:
       ``RUN_PAUSED`` after ``state[2]`` of simulated time or ``counters[C_BUDGET]`` steps
       (progress and Ctrl-C; the steps do not change), ``RUN_DONE`` at ``ends[j]`` with the
       measurement there in ``meas`` (the controller's ``update`` runs before the next
       resumption), or a failure code, after which it stops. ``RUN_SINGULAR`` also if the
       state at a segment start is singular.

    The steps and the arithmetic are those of one :func:`rk_run` call per segment.

    Parameters
    ----------
    tab, opts, data, work, lw, y, f, t_out, y_out, exact
        As :func:`rk_run`.
    state : numpy.ndarray
        ``[t, h, pause interval]``; ``t`` and ``h`` updated.
    ends : numpy.ndarray
        End times of the segments (the sample instants, then the end of the run).
    counters : numpy.ndarray
        :func:`rk_run`'s five counters (the fifth is set here), then the step budget of one
        resumption (int64, 6 entries).
    gains : numpy.ndarray
        The gains to hold from the next segment's start, ``(4,)``.
    meas : numpy.ndarray
        ``(len(MEASURE_FIELDS),)``, the measurement after each ``RUN_DONE``.

    Yields
    ------
    int
        Result codes of :func:`rk_run`.
    """
    par, stiff, k, bb, bc, _tip, mb, mc, gb, gc = data
    M, fw, ph, ev, gv = work
    measure_into(state[0], y, data, work, meas)
    yield RUN_DONE
    for j in range(ends.size):
        t_bound = ends[j]
        for r in range(gc.shape[0]):
            for c in range(gc.shape[2]):
                gc[r, 0, c] = gains[c]
        st = rhs_call(
            state[0], y, f, par, stiff, k, bb, bc, mb, mc, gb, gc, M, fw, ph, ev, gv, exact
        )
        counters[2] += 1
        if st != STATUS_OK:
            yield RUN_SINGULAR
            return
        code = RUN_PAUSED
        while code == RUN_PAUSED:
            t_pause = min(state[0] + state[2], t_bound)
            counters[4] = counters[1] + counters[C_BUDGET]
            code = rk_run(
                tab, opts, data, work, lw, state, y, f, t_bound, t_pause, t_out, y_out, counters,
                exact,
            )  # fmt: skip
            if code == RUN_DONE:
                measure_into(state[0], y, data, work, meas)
            yield code
        if code != RUN_DONE:
            return


@njit(cache=True, inline="always")
def _stage_input(A, s, K, y, h, acc, out) -> None:
    """``out = y + h sum_{j<s} A[s, j] K[j]``, summed in the order of j for every component.

    The loop over components is innermost so that it vectorises; each component's sum is
    formed in the same order as a loop over j would (the same rounding).
    """
    n = y.size
    for i in range(n):
        acc[i] = 0.0
    for j in range(s):
        a = A[s, j]
        for i in range(n):
            acc[i] += a * K[j, i]
    for i in range(n):
        out[i] = y[i] + h * acc[i]


@njit(cache=True)
def _error_norm(tab, K, scale, h, n, a5, a3) -> float:
    """Compute the scaled error norm of one step (SciPy's, for either error kind).

    Numba-compiled. ``ERROR_RMS``: RMS of ``h (e1 . K) / scale``; ``ERROR_DOP853``: SciPy's
    combined 5th/3rd-order estimate of the DOP853 pair.

    Parameters
    ----------
    tab : LoopTableau
        The method (error weights ``e1``, ``e2`` and kind).
    K : numpy.ndarray
        Stage derivatives, ``(S, n)``; the first ``n_stages + 1`` rows are read.
    scale : numpy.ndarray
        ``atol + rtol max(|y_n|, |y_n+1|)``, ``(n,)``.
    h : float
        Step size (units of tau).
    n : int
        Length of the state.
    a5, a3 : numpy.ndarray
        Scratch, ``(n,)`` each (overwritten).

    Returns
    -------
    float
        The error norm; the step is accepted when it is below 1.
    """
    n1 = tab.n_stages + 1
    h_abs = abs(h)
    e1 = tab.e1
    e2 = tab.e2
    for i in range(n):
        a5[i] = 0.0
        a3[i] = 0.0
    if tab.error_kind == ERROR_DOP853:
        for j in range(n1):  # summed in the order of j for every i (vectorised)
            w5 = e1[j]
            w3 = e2[j]
            for i in range(n):
                a5[i] += w5 * K[j, i]
                a3[i] += w3 * K[j, i]
        e5 = 0.0
        e3 = 0.0
        for i in range(n):
            e5 += (a5[i] / scale[i]) ** 2
            e3 += (a3[i] / scale[i]) ** 2
        if e5 == 0.0 and e3 == 0.0:
            return 0.0
        return h_abs * e5 / math.sqrt((e5 + 0.01 * e3) * n)
    for j in range(n1):
        w = e1[j]
        for i in range(n):
            a5[i] += w * K[j, i]
    e = 0.0
    for i in range(n):
        e += (h * a5[i] / scale[i]) ** 2
    return math.sqrt(e / n)


#: the per-lane arrays of a batch, in the order :func:`pack_lanes` stores them:
#: the model (:class:`~beamcart.model.KernelData`, :class:`~beamcart.model.Workspace`), the
#: loop's scratch (:class:`LoopWork`), then state, derivative, sample times and samples
LANE_FIELDS = (
    ("par", 1), ("stiff", 1), ("k", 1), ("bb", 1), ("bc", 3), ("tip", 1), ("mb", 1),
    ("mc", 3), ("gb", 1), ("gc", 3),
    ("M", 2), ("f", 1), ("ph", 2), ("ev", 2), ("gv", 2),
    ("K", 2), ("ytmp", 1), ("ynew", 1), ("fnew", 1), ("scale", 1), ("Q", 2), ("acc", 1),
    ("y", 1), ("fy", 1), ("t_out", 1), ("y_out", 2),
)  # fmt: skip


def pack_lanes(lanes: list[list[np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Copy the arrays of every lane (in the order :data:`LANE_FIELDS`) into one buffer.

    One flat float64 buffer with offsets and shapes instead of lists of arrays: the compiled
    batch cuts its views from it, and nothing is compiled per batch size or per list type.

    Parameters
    ----------
    lanes : list of list of numpy.ndarray
        Per lane, the arrays of :data:`LANE_FIELDS`.

    Returns
    -------
    buf : numpy.ndarray
        All arrays, flattened, one after the other.
    off : numpy.ndarray
        ``(lanes, fields + 1)`` int64 offsets into ``buf``.
    shp : numpy.ndarray
        ``(lanes, fields, 3)`` int64 shapes (padded with 1).
    """
    nf = len(LANE_FIELDS)
    off = np.zeros((len(lanes), nf + 1), dtype=np.int64)
    shp = np.ones((len(lanes), nf, 3), dtype=np.int64)
    pos = 0
    for li, arrs in enumerate(lanes):
        for fi, ((name, nd), a) in enumerate(zip(LANE_FIELDS, arrs, strict=True)):
            if a.ndim != nd:
                raise ValueError(f"lane {li}: {name} has {a.ndim} dimensions, expected {nd}")
            off[li, fi] = pos
            shp[li, fi, :nd] = a.shape
            pos += -(-a.size // 8) * 8  # every array on a 64-byte boundary (vector loads)
        off[li, nf] = pos
    buf = _aligned_empty(pos)
    for li, arrs in enumerate(lanes):
        for fi, a in enumerate(arrs):
            buf[off[li, fi] : off[li, fi] + a.size] = a.ravel()
    return buf, off, shp


def _aligned_empty(n: int) -> np.ndarray:
    """Return an uninitialised float64 array of ``n`` elements on a 64-byte boundary."""
    raw = np.empty(n + 8)
    start = (-raw.ctypes.data % 64) // 8
    return raw[start : start + n]


@njit(cache=True)
def _v1(buf, off, shp, lane, f):
    a = off[lane, f]
    return buf[a : a + shp[lane, f, 0]]


@njit(cache=True)
def _v2(buf, off, shp, lane, f):
    a = off[lane, f]
    n0, n1 = shp[lane, f, 0], shp[lane, f, 1]
    return buf[a : a + n0 * n1].reshape((n0, n1))


@njit(cache=True)
def _v3(buf, off, shp, lane, f):
    a = off[lane, f]
    n0, n1, n2 = shp[lane, f, 0], shp[lane, f, 1], shp[lane, f, 2]
    return buf[a : a + n0 * n1 * n2].reshape((n0, n1, n2))


@njit(cache=True)
def rk_run_many(tab, opts, buf, off, shp, states, t_bounds, chunks, counters, codes, exact):
    """Advance every lane of a batch by one :func:`rk_run` call each, in one compiled call.

    Lane ``l`` is an independent run (its own model arrays, state, adaptive steps and samples);
    lanes whose ``codes[l]`` is ``RUN_PAUSED`` are advanced until their next pause
    (``states[l, 0] + chunks[l]`` or the step budget ``counters[l, 4]``), the others are left
    alone. Each lane takes exactly the steps :func:`rk_run` takes for it alone (pauses never
    change the step sequence).

    Parameters
    ----------
    tab : LoopTableau
        The method, shared by all lanes.
    opts : numpy.ndarray
        ``(lanes, 6)``: the fields of :class:`LoopOptions` of each lane.
    buf, off, shp : numpy.ndarray
        The lanes' arrays (:func:`pack_lanes`); state, samples and scratch are updated there.
    states : numpy.ndarray
        ``(lanes, 2)``: ``[t, h]`` of each lane, updated.
    t_bounds, chunks : numpy.ndarray
        Per lane: final time, and the simulated time between pauses.
    counters : numpy.ndarray
        ``(lanes, 5)``, each row as the counters of :func:`rk_run`.
    codes : numpy.ndarray
        ``(lanes,)`` int64: ``RUN_PAUSED`` for lanes still to run; overwritten with each lane's
        result code.

    Returns
    -------
    int
        The number of lanes still paused (0: the batch is done).
    """
    # Each lane's model, scratch and state are copied out of the buffer for the call (and the
    # state copied back): rk_run is inlined here, and on views of the one buffer it ran 1.28x
    # slower than on separate arrays with the same steps and arithmetic (docs/performance.md,
    # "Batches"). The copies are ~40 kB per lane per call; the samples are written in place.
    active = 0
    for lane in range(codes.size):
        if codes[lane] != RUN_PAUSED:
            continue
        v1 = _v1
        data = KernelData(
            v1(buf, off, shp, lane, 0).copy(),
            v1(buf, off, shp, lane, 1).copy(),
            v1(buf, off, shp, lane, 2).copy(),
            v1(buf, off, shp, lane, 3).copy(),
            _v3(buf, off, shp, lane, 4).copy(),
            v1(buf, off, shp, lane, 5).copy(),
            v1(buf, off, shp, lane, 6).copy(),
            _v3(buf, off, shp, lane, 7).copy(),
            v1(buf, off, shp, lane, 8).copy(),
            _v3(buf, off, shp, lane, 9).copy(),
        )
        work = Workspace(
            _v2(buf, off, shp, lane, 10).copy(),
            v1(buf, off, shp, lane, 11).copy(),
            _v2(buf, off, shp, lane, 12).copy(),
            _v2(buf, off, shp, lane, 13).copy(),
            _v2(buf, off, shp, lane, 14).copy(),
        )
        lw = LoopWork(
            _v2(buf, off, shp, lane, 15).copy(),
            v1(buf, off, shp, lane, 16).copy(),
            v1(buf, off, shp, lane, 17).copy(),
            v1(buf, off, shp, lane, 18).copy(),
            v1(buf, off, shp, lane, 19).copy(),
            _v2(buf, off, shp, lane, 20).copy(),
            v1(buf, off, shp, lane, 21).copy(),
        )
        o = opts[lane]
        lo = LoopOptions(o[0], o[1], o[2], o[3], o[4], int(o[5]))
        st = states[lane]
        t_pause = min(st[0] + chunks[lane], t_bounds[lane])
        y_buf = v1(buf, off, shp, lane, 22)
        fy_buf = v1(buf, off, shp, lane, 23)
        y = y_buf.copy()
        fy = fy_buf.copy()
        t_out = v1(buf, off, shp, lane, 24)
        y_out = _v2(buf, off, shp, lane, 25)
        code = rk_run(
            tab, lo, data, work, lw, st, y, fy, t_bounds[lane], t_pause, t_out, y_out,
            counters[lane], exact,
        )  # fmt: skip
        y_buf[:] = y
        fy_buf[:] = fy
        codes[lane] = code
        if code == RUN_PAUSED:
            active += 1
    return active
