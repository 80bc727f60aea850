"""Benchmark: one traverse by the slow flow against the full model (issue #13's 100x goal).

    .venv/bin/python benchmarks/bench_slowflow.py [--repeat 21] [--json]

What is timed, for Set 1 and Set 2 as configured (``examples/set1.toml``, ``set2.toml``: rtol
1e-8, samples every 0.01), same inputs, same process, both warm (compiled code loaded, the
controller's tuning targets cached -- ``beamcart.control`` caches them for both), best of
``--repeat`` consecutive calls of each (as ``timeit``):

* ``full``: ``beamcart.simulate`` (it builds the gain schedule from the cached targets on
  every call);
* ``slow``: ``beamcart.analysis.slowflow.solve`` -- modes and coefficients along the path, the
  modulation equations integrated over the whole traverse (amplitudes and phases); it memoises
  the gain schedule and the modes on the coefficient grid per controller tuning and path,
  since the velocity gains enter only afterwards (a sweep over K_dp, K_dq reuses them; the
  coefficients, the step and the RK4 are computed on every call);
* ``slow_cold_schedule``: the same with that memo cleared before each call (the schedule
  rebuilt from the cached targets, as the full model does, and the modes recomputed);
* ``slow_env``: ``solve`` plus rebuilding tip, p and q and their three envelopes.

``--breakdown`` also prints what bounds the default step (``SlowFlowResult.step_rates``: the
largest kept phase rate, the largest linear rate left to the RK4 stages -- under the default
Lawson integrator not the modes' own damping, which is integrated exactly -- and the coupling at
the initial amplitude), the number of steps and the best-of-``--repeat`` time of the compiled
kernel (``slowflow.kernel.sf_run``: Lawson RK4 with the coefficients interpolated inside)
alone, with the arguments ``solve`` gave it (caught through ``slowflow.traverse.sf_run``, the
name ``solve`` calls), and the full model's accepted steps.

Exit status 0 when ``full / slow >= 100`` for every case.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import beamcart as bc
from beamcart.analysis import slowflow as sf
from beamcart.analysis.slowflow import traverse
from beamcart.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
GOAL = 100.0


def measure(name: str, repeat: int) -> dict[str, float]:
    """Best-of-``repeat`` wall times (s) of one traverse of ``examples/<name>.toml``."""
    cfg = load_config(ROOT / "examples" / f"{name}.toml")
    a = (cfg.plant_system, cfg.motion, cfg.initial)
    ctl, t_end = cfg.bound_controller, cfg.t_end

    def full() -> None:
        bc.simulate(*a, None, ctl, solver=cfg.solver)

    def slow() -> None:
        sf.solve(*a, ctl, t_end)

    def slow_cold() -> None:
        sf.clear_cache()
        sf.solve(*a, ctl, t_end)

    def slow_env() -> None:
        r = sf.solve(*a, ctl, t_end)
        for n in sf.SIGNALS:
            r.envelope(n)

    runs = {"full": full, "slow": slow, "slow_cold_schedule": slow_cold, "slow_env": slow_env}
    for f in runs.values():  # compile, cache the targets
        f()
    best = dict.fromkeys(runs, float("inf"))
    for k, f in runs.items():
        for _ in range(repeat):
            t0 = time.perf_counter()
            f()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def breakdown(name: str, repeat: int, integrator: str = "lawson") -> dict[str, Any]:
    """The default step's rate terms, the steps and the kernel's best time (s)."""
    import numpy as np

    cfg = load_config(ROOT / "examples" / f"{name}.toml")
    a = (cfg.plant_system, cfg.motion, cfg.initial, cfg.bound_controller, cfg.t_end)
    calls: list[tuple] = []
    run = traverse.sf_run

    def spy(*args):  # the kernel's arguments, as solve passes them
        calls.append(args)
        return run(*args)

    traverse.sf_run = spy
    try:
        r = sf.solve(*a, integrator=integrator)
    finally:
        traverse.sf_run = run
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        run(*calls[0])
        best = min(best, time.perf_counter() - t0)
    full = bc.simulate(cfg.plant_system, cfg.motion, cfg.initial, None, a[3], solver=cfg.solver)
    return {
        "full_steps": float(full.stats.steps),
        "step": r.step,
        "integrator": r.integrator,
        "steps": float(r.t.size - np.unique(r.segment).size),
        **{f"{k}_rate": v for k, v in r.step_rates.items()},
        "kernel_s": best,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeat", type=int, default=21)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--breakdown", action="store_true")
    args = ap.parse_args(argv)
    out: dict = {"machine": platform.processor() or platform.machine(), "cases": {}}
    out["load_start"] = os.getloadavg()[0]
    for name in ("set1", "set2"):
        b = measure(name, args.repeat)
        out["cases"][name] = {
            **{f"{k}_s": v for k, v in b.items()},
            "ratio": b["full"] / b["slow"],
            "ratio_cold_schedule": b["full"] / b["slow_cold_schedule"],
            "ratio_with_envelopes": b["full"] / b["slow_env"],
        }
        if args.breakdown:
            out["cases"][name]["breakdown"] = breakdown(name, args.repeat)
    out["load_end"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for name, c in out["cases"].items():
            print(
                f"{name}: full {c['full_s']:.3f} s, slow flow {1e3 * c['slow_s']:.2f} ms "
                f"({c['ratio']:.0f} x; schedule rebuilt {1e3 * c['slow_cold_schedule_s']:.2f} ms, "
                f"{c['ratio_cold_schedule']:.0f} x; with the three envelopes "
                f"{1e3 * c['slow_env_s']:.2f} ms, {c['ratio_with_envelopes']:.0f} x), "
                f"goal {GOAL:.0f} x"
            )
            if "breakdown" in c:
                d = c["breakdown"]
                print(
                    f"  step {d['step']:.3f} = 0.6 / ({d['phase_rate']:.3f} phase + "
                    f"{d['linear_rate']:.3f} linear + {d['coupling_rate']:.3f} coupling), "
                    f"{d['steps']:.0f} steps ({d['integrator']}), "
                    f"kernel {1e3 * d['kernel_s']:.2f} ms"
                )
        print(
            f"load average (1 min) {out['load_start']:.2f} at start, {out['load_end']:.2f} at end"
        )
    return 0 if all(c["ratio"] >= GOAL for c in out["cases"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
