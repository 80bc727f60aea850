"""Benchmark: a two-variable gain design over the full Set-2 traverse (issue #11's speed goal).

    .venv/bin/python benchmarks/bench_design.py [--workers 2] [--grid 9] [--json]

Runs `optimize_gains` on Set 2 (examples/set2.toml, samples every 0.05, rtol 1e-8) over
K_dp, K_dq in [0, 3]: a grid x grid global stage on `--workers` processes, the two thesis
references, then the COBYQA refinement in the main process. Prints the wall time against the
goal (120 s on 2 cores), the number of runs, and, measured in the same process, one run alone,
so the ratio ``design wall / (runs x single run)`` shows what the parallel stage and the
per-run overhead cost.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import beamcart as bc
from beamcart.analysis.design import optimize_gains
from beamcart.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 120.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--grid", type=int, default=9)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    cfg = load_config(ROOT / "examples" / "set2.toml")
    solver = dataclasses.replace(cfg.solver, t_end=cfg.t_end, sample_dt=0.05)
    # one run alone (warm: compiled code and tuning targets cached)
    args_run = (cfg.plant_system, cfg.motion, cfg.initial, None, cfg.bound_controller)
    bc.simulate(*args_run, solver=solver)
    t0 = time.perf_counter()
    bc.simulate(*args_run, solver=solver)
    single = time.perf_counter() - t0
    t0 = time.perf_counter()
    d = optimize_gains(
        cfg.plant_system,
        cfg.motion,
        cfg.initial,
        controller=cfg.bound_controller,
        solver=solver,
        grid=args.grid,
        workers=args.workers,
    )
    wall = time.perf_counter() - t0
    n = len(d.points)
    n_local = sum(p["stage"] == "local" for p in d.points)
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}",
        "workers": args.workers,
        "grid": args.grid,
        "runs": n,
        "local_runs": n_local,
        "wall_s": wall,
        "global_s": d.timings["global"],
        "local_s": d.timings["local"],
        "single_run_s": single,
        "serial_estimate_s": n * single,
        "speedup_vs_serial_estimate": n * single / wall,
        "goal_s": GOAL_S,
        "meets_goal": wall < GOAL_S,
        "optimum": d.optimum,
        "beam_energy": d.value,
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"{out['machine']}; {args.workers} workers, grid {args.grid}")
        print(f"  one run alone: {single:.3f} s")
        print(
            f"  design: {n} runs ({n_local} local) in {wall:.1f} s (global "
            f"{d.timings['global']:.1f} s, local {d.timings['local']:.1f} s); "
            f"goal < {GOAL_S:.0f} s: {'met' if wall < GOAL_S else 'NOT met'}"
        )
        print(f"  runs x single run / wall = {n * single / wall:.2f}")
        print(f"  optimum {d.optimum}, beam_energy {d.value:.5g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
