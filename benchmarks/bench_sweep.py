"""Benchmark: a sweep of full Table 4.1 set-2 traverses on each executor.

    .venv/bin/python benchmarks/bench_sweep.py [--runs 200] [--workers 2] [--executors ...]

Each run is a full 400-unit traverse (internal-resonance controller, rtol 1e-8) with its own
(K_dp, K_dq); prints wall time, runs per second and the speed-up over serial.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from beamcart.io.sweep import Sweep, run_sweep

BASE = {
    "system": {"m": 1.0, "omega_p": 24.0, "omega_q": 20.0},
    "motion": {"kind": "trapezoid", "t1": 100.0, "t2": 300.0, "t3": 400.0},
    "initial": {"tip": 0.1, "p": 1e-5, "q": 1e-5},
    "controller": {"kind": "internal_resonance", "kdp": 0.3, "kdq": 0.3},
    "solver": {"t_end": 400.0, "sample_dt": 0.05},
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--executors", nargs="+", default=["serial", "process", "dask"])
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    side = math.ceil(math.sqrt(args.runs))
    runs = tuple(
        {"controller.kdp": 0.05 * (i % side), "controller.kdq": 0.05 * (i // side)}
        for i in range(args.runs)
    )
    sweep = Sweep(base=BASE, runs=runs, batch_size=args.batch_size)
    out = {"runs": args.runs, "workers": args.workers, "cpu_count": os.cpu_count(), "results": {}}
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        for ex in args.executors:
            t0 = time.perf_counter()
            info = run_sweep(sweep, tmp / ex, executor=ex, workers=args.workers)
            wall = time.perf_counter() - t0
            out["results"][ex] = {
                "wall_s": wall,
                "runs_per_s": args.runs / wall,
                "failed": info["failed"],
            }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    base = out["results"].get("serial", {}).get("wall_s")
    for r in out["results"].values():
        r["speedup_vs_serial"] = base / r["wall_s"] if base else None
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{args.runs} full set-2 traverses, {args.workers} workers, {os.cpu_count()} CPUs")
    print(f"{'executor':10s} {'wall s':>8s} {'runs/s':>8s} {'speed-up':>9s}")
    for ex, r in out["results"].items():
        sp = f"{r['speedup_vs_serial']:.2f}" if r["speedup_vs_serial"] else "-"
        print(f"{ex:10s} {r['wall_s']:8.1f} {r['runs_per_s']:8.2f} {sp:>9s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
