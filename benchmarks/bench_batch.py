"""Benchmark: ``simulate_many`` (one compiled call for the batch) against ``simulate`` in a loop.

The cases are a gain sweep on Set 2 (m = 1, omega_p = 24, omega_q = 20, Trapezoid,
Initial(tip=0.1, p=1e-5, q=1e-5), t = 0..400, InternalResonanceController with (kdp, kdq) drawn
in [0.05, 0.5]), rtol 1e-8, atol 1e-11, samples every 0.05 (as ``bench_sweep.py``). Both ways
run in the same process, alternating, ``--repeat`` times; CPU (process) time, minimum over the
repeats. Also the per-run Python work around the integration (``prepare`` and ``finish``:
checks, schedule with cached tuning, kernel, diagnostics, result and hash), and whether the batch
equals the single runs.

    .venv/bin/python benchmarks/bench_batch.py [--runs 20] [--repeat 3] [--json]
    .venv/bin/python benchmarks/bench_batch.py --diagnose   # one lane, four ways (~40 s)

``--diagnose`` integrates one case four ways (CPU, minimum of 5): ``rk_run`` from Python on the
lane's own arrays; ``rk_run`` from Python on NumPy views into the packed buffer
(``pack_lanes``); ``rk_run_many`` (which copies each lane's arrays out of the buffer for the
call); and ``many_views`` below, ``rk_run_many`` as it was before that copy (rk_run on views
cut from the buffer in compiled code). It is compiled on first use (~30 s).
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time

import numpy as np
from numba import njit

import beamcart as bc
from beamcart.model.kernel import KernelData, Workspace
from beamcart.solvers.loop import pack_lanes, rk_run, rk_run_many
from beamcart.solvers.options import H_FLOOR_REL, RUN_PAUSED, Y_LIMIT, LoopOptions, LoopWork
from beamcart.solvers.simulate import finish, integrate_prepared, prepare
from beamcart.solvers.tableaux import TABLEAUX


def cases(n: int) -> list[dict]:
    system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    motion = bc.Trapezoid()
    ini = bc.Initial(tip=0.1, p=1e-5, q=1e-5)
    rng = np.random.default_rng(14)
    return [
        dict(system=system, motion=motion, initial=ini,
             controller=bc.InternalResonanceController(kdp=float(a), kdq=float(b)))
        for a, b in rng.uniform(0.05, 0.5, (n, 2))
    ]  # fmt: skip


OPTS = dict(rtol=1e-8, atol=1e-11, sample_dt=0.05)


def cpu(fun):
    gc.collect()
    gc.disable()
    try:
        c0 = time.process_time()
        out = fun()
        return out, time.process_time() - c0
    finally:
        gc.enable()


@njit(cache=True)
def _v1(buf, off, shp, lane, f):  # the views integrate.rk_run_many cuts (as in integrate.py)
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
def many_views(tab, opts, buf, off, shp, states, t_bounds, chunks, counters, codes):
    """``integrate.rk_run_many`` before it copied the lanes' arrays: rk_run on buffer views."""
    active = 0
    for lane in range(codes.size):
        if codes[lane] != RUN_PAUSED:
            continue
        data = KernelData(
            _v1(buf, off, shp, lane, 0), _v1(buf, off, shp, lane, 1), _v1(buf, off, shp, lane, 2),
            _v1(buf, off, shp, lane, 3), _v3(buf, off, shp, lane, 4), _v1(buf, off, shp, lane, 5),
            _v1(buf, off, shp, lane, 6), _v3(buf, off, shp, lane, 7), _v1(buf, off, shp, lane, 8),
            _v3(buf, off, shp, lane, 9),
        )  # fmt: skip
        work = Workspace(
            _v2(buf, off, shp, lane, 10), _v1(buf, off, shp, lane, 11),
            _v2(buf, off, shp, lane, 12), _v2(buf, off, shp, lane, 13),
            _v2(buf, off, shp, lane, 14),
        )  # fmt: skip
        lw = LoopWork(
            _v2(buf, off, shp, lane, 15), _v1(buf, off, shp, lane, 16),
            _v1(buf, off, shp, lane, 17), _v1(buf, off, shp, lane, 18),
            _v1(buf, off, shp, lane, 19), _v2(buf, off, shp, lane, 20),
            _v1(buf, off, shp, lane, 21),
        )  # fmt: skip
        o = opts[lane]
        lo = LoopOptions(o[0], o[1], o[2], o[3], o[4], int(o[5]))
        st = states[lane]
        t_pause = min(st[0] + chunks[lane], t_bounds[lane])
        code = rk_run(
            tab, lo, data, work, lw, st, _v1(buf, off, shp, lane, 22),
            _v1(buf, off, shp, lane, 23), t_bounds[lane], t_pause, _v1(buf, off, shp, lane, 24),
            _v2(buf, off, shp, lane, 25), counters[lane], None,
        )  # fmt: skip
        codes[lane] = code
        if code == RUN_PAUSED:
            active += 1
    return active


def diagnose(repeat: int = 5) -> dict[str, float]:
    """CPU seconds of one lane's integration four ways (module docstring); same steps."""
    case = cases(1)[0]

    def setup():
        p = prepare(**case, **OPTS)
        tab = TABLEAUX[p.options.method].loop_arrays()
        o, run, kern = p.options, p.run, p.kernel
        t_end = float(p.ends[-1])
        opts = np.array([[o.rtol, o.atol, o.max_step, H_FLOOR_REL * t_end, Y_LIMIT, o.max_steps]])
        lw = LoopWork.for_tableau(tab, run.y.size)
        lane = [*kern.data, *kern.work, *lw, run.y, kern.rhs(0.0, run.y), run.t_out, run.y_out]
        return tab, opts, t_end, lane

    def single(views: bool) -> tuple[float, int]:
        tab, opts, t_end, lane = setup()
        if views:
            buf, off, _ = pack_lanes([lane])
            lane = [buf[off[0, i] : off[0, i] + a.size].reshape(a.shape)
                    for i, a in enumerate(lane)]  # fmt: skip
        o = opts[0]
        lo = LoopOptions(o[0], o[1], o[2], o[3], o[4], int(o[5]))
        data, work, lw = KernelData(*lane[:10]), Workspace(*lane[10:15]), LoopWork(*lane[15:22])
        y, f, t_out, y_out = lane[22:26]
        st, counters = np.zeros(2), np.array([1, 0, 1, 0, 10**12])
        c0 = time.process_time()
        code = RUN_PAUSED
        while code == RUN_PAUSED:
            code = rk_run(tab, lo, data, work, lw, st, y, f, t_end, st[0] + t_end / 200, t_out,
                          y_out, counters, None)  # fmt: skip
        return time.process_time() - c0, int(counters[1])

    def many(fn) -> tuple[float, int]:
        tab, opts, t_end, lane = setup()
        buf, off, shp = pack_lanes([lane])
        states, counters = np.zeros((1, 2)), np.array([[1, 0, 1, 0, 10**12]])
        codes, tb = np.zeros(1, dtype=np.int64), np.array([t_end])
        c0 = time.process_time()
        while fn(tab, opts, buf, off, shp, states, tb, tb / 200, counters, codes):
            pass
        return time.process_time() - c0, int(counters[0, 1])

    ways = {
        "rk_run, own arrays": lambda: single(False),
        "rk_run, views of the buffer": lambda: single(True),
        "rk_run_many (copies)": lambda: many(rk_run_many),
        "many_views (before)": lambda: many(many_views),
    }
    best = {k: np.inf for k in ways}
    steps = set()
    for _ in range(repeat):  # alternating
        for k, fn in ways.items():
            sec, n = fn()
            best[k] = min(best[k], sec)
            steps.add(n)
    assert len(steps) == 1, steps  # the same steps every way
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--diagnose", action="store_true", help="one lane, four ways")
    args = ap.parse_args(argv)
    if args.diagnose:
        d = diagnose()
        ref = d["rk_run, own arrays"]
        for k, sec in d.items():
            print(f"  {k:30s} {sec:.4f} s CPU  {sec / ref:5.2f}x")
        return 0
    cs = cases(args.runs)
    bc.simulate_many(cs[:2], **OPTS)  # compile / load caches, tune once
    bc.simulate(**cs[0], **OPTS)
    t_batch, t_loop, t_prep, t_int, t_fin = [], [], [], [], []
    for _ in range(args.repeat):
        rb, c = cpu(lambda: bc.simulate_many(cs, **OPTS))
        t_batch.append(c)
        rs, c = cpu(lambda: [bc.simulate(**k, **OPTS) for k in cs])
        t_loop.append(c)
        # the single path split into its parts
        tp = ti = tf = 0.0
        for k in cs:
            p, c = cpu(lambda k=k: prepare(**k, **OPTS))
            tp += c
            w, c = cpu(lambda p=p: integrate_prepared(p))
            ti += c
            _, c = cpu(lambda p=p, w=w: finish(p, w))
            tf += c
        t_prep.append(tp)
        t_int.append(ti)
        t_fin.append(tf)
    equal = all(np.array_equal(a.y, b.y) for a, b in zip(rb, rs, strict=True))
    n = args.runs
    out = dict(
        runs=n,
        repeat=args.repeat,
        batch_cpu_per_run=min(t_batch) / n,
        loop_cpu_per_run=min(t_loop) / n,
        prepare_cpu_per_run=min(t_prep) / n,
        integrate_cpu_per_run=min(t_int) / n,
        finish_cpu_per_run=min(t_fin) / n,
        batch_equals_single=equal,
        steps_per_run=float(np.mean([r.stats.steps for r in rs])),
    )
    out["batch_runs_per_s"] = 1.0 / out["batch_cpu_per_run"]
    out["loop_runs_per_s"] = 1.0 / out["loop_cpu_per_run"]
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{n} Set-2 traverses (gain sweep), rtol 1e-8, samples every 0.05; CPU per run, "
          f"min of {args.repeat}")  # fmt: skip
    print(f"  simulate_many: {out['batch_cpu_per_run'] * 1e3:7.1f} ms "
          f"({out['batch_runs_per_s']:.1f} runs/s on one core)")  # fmt: skip
    print(f"  simulate loop: {out['loop_cpu_per_run'] * 1e3:7.1f} ms "
          f"({out['loop_runs_per_s']:.1f} runs/s)")  # fmt: skip
    print(f"    of which prepare {out['prepare_cpu_per_run'] * 1e3:.1f} ms, integrate "
          f"{out['integrate_cpu_per_run'] * 1e3:.1f} ms, finish "
          f"{out['finish_cpu_per_run'] * 1e3:.1f} ms")  # fmt: skip
    print(f"  batch results equal the single runs: {equal}; "
          f"{out['steps_per_run']:.0f} steps per run")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
