"""Benchmark: this beamcart against an older checkout, alternating processes.

Both versions run the same Set-2 traverse (m = 1, omega_p = 24, omega_q = 20,
InternalResonanceController kdp = kdq = 0.3, Trapezoid, Initial(tip=0.1, p=1e-5, q=1e-5),
t_end = 400, rtol = 1e-8, atol = 1e-11, samples every 0.01) and their compiled right-hand
side alone in a tight compiled loop (compiled with the reference-count option of that version's
``rk_run``, i.e. as its loop evaluates the RHS). Each version runs in its own worker process
(``PYTHONPATH`` = its ``src``, its own numba cache), the two alternating ``--rounds`` times
(old, new, old, new, ...), each worker timing ``--repeat`` runs after a warm-up run; the minimum
CPU (process) time over all of a version's runs is reported, so load from other processes
affects both alike. Each worker also times the diagnostics alone (``Kernel.diagnostics`` on the
run's samples) and the two versions' diagnostic columns are compared with ``np.array_equal``.

Why not both in one process: with two copies of the package imported side by side (the older
one renamed), whichever is compiled or loaded second runs 1.6-2.8x slower (measured both ways
round), which would bias the comparison.

    git worktree add /tmp/bc-before cf5b85c
    .venv/bin/python benchmarks/bench_before_after.py --old-src /tmp/bc-before/src [--compile]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()


def worker(repeat: int, tip_file: str | None) -> dict:
    """Run in a worker process: time ``repeat`` Set-2 runs and the RHS alone (CPU seconds)."""
    import numba

    import beamcart as bc
    from beamcart.model.kernel import make_kernel, rhs_arrays

    system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    motion = bc.Trapezoid()
    initial = bc.Initial(tip=0.1, p=1e-5, q=1e-5)
    ctl = bc.InternalResonanceController(kdp=0.3, kdq=0.3)

    def run():
        gc.collect()
        gc.disable()  # a collection inside the timed call would be charged to it
        try:
            c0 = time.process_time()
            r = bc.simulate(
                system, motion, initial, 400.0, ctl, rtol=1e-8, atol=1e-11, sample_dt=0.01
            )
            return time.process_time() - c0, r
        finally:
            gc.enable()

    cold, r = run()  # compile or cache load, and the gain schedule's tuning
    cpus = [run()[0] for _ in range(repeat)]

    from beamcart.solvers.loop import rk_run

    # the RHS compiled as that version's rk_run compiles it (with or without reference counts)
    nrt = rk_run.targetoptions.get("_nrt", True)

    @numba.njit(_nrt=nrt)
    def loop(reps, y, dy, data, work):
        par, stiff, k, bb, bc_, _tip, mb, mc, gb, gc_ = data
        M, fw, ph, ev, gv = work
        acc = 0.0
        for i in range(reps):
            t = 0.37 + 1e-6 * i
            rhs_arrays(t, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc_, M, fw, ph, ev, gv, None)
            acc += dy[5]
        return acc

    kern = make_kernel(system, motion, ctl.schedule(system, motion, 400.0), 0.3, 0.3)
    y = initial.state(system)
    dy = np.empty_like(y)
    loop(10, y, dy, kern.data, kern.work)
    reps = 200_000
    rhs = []
    for _ in range(3):
        c0 = time.process_time()
        loop(reps, y, dy, kern.data, kern.work)
        rhs.append((time.process_time() - c0) / reps * 1e6)
    # the diagnostics alone (energy, powers, tip, gains at the run's 40,001 samples)
    diag = []
    for _ in range(5):
        c0 = time.process_time()
        kern.diagnostics(r.t, r.y)
        diag.append(time.process_time() - c0)
    if tip_file:
        np.save(tip_file, r.tip)
        np.save(tip_file.replace(".npy", "_diag.npy"), r.diag)
    return dict(
        steps=r.stats.steps,
        rhs_evals=r.stats.rhs_evals,
        first_run_cpu_s=cold,
        run_cpu_s=cpus,
        rhs_us=min(rhs),
        diag_cpu_s=min(diag),
    )


def compile_time(src: Path) -> float:
    """Wall seconds of the first ``simulate`` call in a fresh process with an empty cache."""
    code = (
        "import time, beamcart as bc; t0 = time.perf_counter(); "
        "bc.simulate(bc.System(m=1.0, omega_p=24.0, omega_q=20.0), bc.Stationary(0.5), "
        "bc.Initial(), t_end=0.1); print(time.perf_counter() - t0)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)  # fmt: skip
    return float(out.stdout.split()[-1])


def spawn(src: Path, repeat: int, tip_file: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(src)
    env["NUMBA_CACHE_DIR"] = str(src.parent / ".cache" / "numba")
    out = subprocess.run(
        [sys.executable, str(HERE), "--worker", "--repeat", str(repeat), "--tip", str(tip_file)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--old-src", type=Path, help="src folder of the older checkout")
    ap.add_argument("--new-src", type=Path, default=HERE.parents[1] / "src")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--compile", action="store_true", help="also time a cold compilation")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--tip", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.repeat, args.tip)))
        return 0
    if args.old_src is None:
        ap.error("--old-src is required")
    srcs = {"old": args.old_src.resolve(), "new": args.new_src.resolve()}
    tmp = Path(os.environ.get("TMPDIR", "/tmp"))
    tips = {k: tmp / f"bench_before_after_{k}_{os.getpid()}.npy" for k in srcs}
    res: dict[str, list[dict]] = {k: [] for k in srcs}
    for i in range(args.rounds):
        for k, src in srcs.items():
            res[k].append(spawn(src, args.repeat, tips[k]))
            print(f"  round {i + 1}: {k} run {min(res[k][-1]['run_cpu_s']):.4f} s CPU, "
                  f"RHS {res[k][-1]['rhs_us']:.3f} us", file=sys.stderr)  # fmt: skip
    out: dict = {
        "case": "Set 2, t_end 400, rtol 1e-8, atol 1e-11 (schedule's tuning cached)",
        "rounds": args.rounds,
        "repeat": args.repeat,
        "old_src": str(srcs["old"]),
    }
    for k in srcs:
        rs = res[k]
        out[k] = dict(
            steps=rs[0]["steps"],
            rhs_evals=rs[0]["rhs_evals"],
            run_cpu_s=min(min(r["run_cpu_s"]) for r in rs),
            run_cpu_s_median=float(np.median([c for r in rs for c in r["run_cpu_s"]])),
            first_run_cpu_s=min(r["first_run_cpu_s"] for r in rs),
            rhs_us=min(r["rhs_us"] for r in rs),
            diag_cpu_s=min(r["diag_cpu_s"] for r in rs),
        )
        out[k]["run_us_per_rhs"] = out[k]["run_cpu_s"] / out[k]["rhs_evals"] * 1e6
    o, n = out["old"], out["new"]
    out["ratio_run_cpu"] = o["run_cpu_s"] / n["run_cpu_s"]
    out["ratio_run_cpu_median"] = o["run_cpu_s_median"] / n["run_cpu_s_median"]
    out["ratio_rhs"] = o["rhs_us"] / n["rhs_us"]
    tip_o, tip_n = np.load(tips["old"]), np.load(tips["new"])
    diags = [np.load(str(tips[k]).replace(".npy", "_diag.npy")) for k in ("old", "new")]
    same_shape = diags[0].shape == diags[1].shape
    out["diag_columns_identical"] = same_shape and all(
        np.array_equal(diags[0][:, j], diags[1][:, j]) for j in range(diags[0].shape[1])
    )
    for f in tips.values():
        f.unlink(missing_ok=True)
        Path(str(f).replace(".npy", "_diag.npy")).unlink(missing_ok=True)
    if args.compile:
        for k, src in srcs.items():
            out[k]["cold_first_call_wall_s"] = compile_time(src)
    out["max_tip_difference"] = float(np.max(np.abs(tip_o - tip_n)))
    out["max_tip"] = float(np.max(np.abs(tip_o)))
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{out['case']}; min over {args.rounds} alternating processes x {args.repeat} runs")
    print(f"{'':5s} {'steps':>7s} {'RHS evals':>10s} {'run CPU s':>10s} {'median':>8s} "
          f"{'us/RHS in run':>14s} {'RHS alone us':>13s}")  # fmt: skip
    for k in ("old", "new"):
        r = out[k]
        print(f"{k:5s} {r['steps']:7d} {r['rhs_evals']:10d} {r['run_cpu_s']:10.4f} "
              f"{r['run_cpu_s_median']:8.4f} {r['run_us_per_rhs']:14.3f} "
              f"{r['rhs_us']:13.3f}")  # fmt: skip
    print(f"diagnostics alone (CPU s, min): old {out['old']['diag_cpu_s']:.4f}, new "
          f"{out['new']['diag_cpu_s']:.4f}; every column identical (np.array_equal): "
          f"{out['diag_columns_identical']}")  # fmt: skip
    print(f"old / new: run {out['ratio_run_cpu']:.2f}x (medians {out['ratio_run_cpu_median']:.2f}x)"
          f", RHS alone {out['ratio_rhs']:.2f}x")  # fmt: skip
    if args.compile:
        print(f"first call with an empty numba cache (compilation): old "
              f"{out['old']['cold_first_call_wall_s']:.1f} s, new "
              f"{out['new']['cold_first_call_wall_s']:.1f} s (wall)")  # fmt: skip
    print(
        f"max |tip(old) - tip(new)| = {out['max_tip_difference']:.2e} (different step "
        f"sequences: a tolerance-level difference; max |tip| = {out['max_tip']:.3f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
