"""Benchmark: sampled-data control at dt_c = 0.05 against a continuous gain schedule (#12).

One case, one process: Set 2 (``examples/set2.toml``: tuned + damped traverse, t = 0..400,
DOP853, rtol 1e-8, atol 1e-11, samples every 0.01), three ways:

    (a) continuous: InternalResonanceController, its gain schedule evaluated inside the kernel
    (b) sampled, same gains: a sampled-data controller that returns (a)'s schedule at each
        sample instant, held for dt_c (the cost of the sampled path itself: the controller's
        own work is a table lookup)
    (c) sampled, response-tuned: ResponseTunedController (sensing, estimation, correction)

Each is run ``--repeat`` times (after one warm-up); the medians of the wall times are compared.
Then (b) is profiled (cProfile) to show where the sampled path's time goes.

    .venv/bin/python benchmarks/bench_sampled.py [--repeat 3] [--dt-c 0.05] [--json] [--write]
    .venv/bin/python benchmarks/bench_sampled.py --calls   # transitions; (b) compiled vs Python

``--write`` puts the table into ``docs/response_tuning.md`` (block ``bench_sampled``; wall-clock
times on a shared machine, not checked by tests).
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import json
import pstats
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import beamcart as bc
from beamcart.control.response import DEFAULT_SENSORS, ResponseTunedController
from beamcart.io.config import load_config
from beamcart.model.piecewise import pp_table

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass
class ScheduleSampler:
    """Sampled-data controller returning a precomputed schedule's gains at each sample."""

    breaks: np.ndarray
    coeffs: np.ndarray
    kdp: float
    kdq: float
    dt_c: float

    def __post_init__(self) -> None:
        # the schedule at every sample instant, looked up by index (the controller's work
        # is then negligible: (b) measures the sampled path itself)
        t = np.arange(0.0, 1e4, self.dt_c)
        t = t[t <= self.breaks[-1]]
        k = pp_table(self.breaks, self.coeffs, t)[0]
        self.table = [bc.Gains(kp=float(a), kq=float(b), kdp=self.kdp, kdq=self.kdq) for a, b in k]

    def update(self, m: bc.Measurement) -> bc.Gains:
        return self.table[round(m.t / self.dt_c)]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "schedule_sampler", "dt_c": self.dt_c}


def _run(cfg: Any, ctl: Any) -> bc.Result:
    return bc.simulate(cfg.system, cfg.motion, cfg.initial, None, ctl, solver=cfg.solver)


def _time(cfg: Any, make: Any, repeat: int) -> dict[str, Any]:
    _run(cfg, make())  # warm-up: compilation, caches (targets, tuning table)
    walls, cpus, res = [], [], None
    for _ in range(repeat):
        ctl = make()  # a fresh controller (it keeps state), built before the clock starts
        c0, p0 = time.perf_counter(), time.process_time()
        res = _run(cfg, ctl)
        cpus.append(time.process_time() - p0)
        walls.append(time.perf_counter() - c0)
    assert res is not None and res.complete, res.stats.message if res else ""
    st = res.stats
    return {
        "wall_s": statistics.median(walls),
        "walls": walls,
        "cpu_s": min(cpus),
        "cpus": cpus,
        "steps": st.steps,
        "rhs_evals": st.rhs_evals,
        "integrate_s": st.wall_time,
        "control_s": st.control_time,
        "updates": st.controller_updates,
        "tip_env_200": float(np.max(np.abs(res.tip[(res.t > 195) & (res.t < 205)]))),
    }


def call_costs(cfg: Any, n: int = 20000) -> dict[str, float]:
    """Microseconds of one Python -> compiled transition of the sampled loop, with no step.

    ``rk_run_dispatch``: a call of :func:`beamcart.integrate.rk_run` through numba's
    dispatcher that returns at once (the segment is empty): what each sample paid before
    ``rk_sampled``. ``rk_sampled_resume``: one resumption of the compiled generator on an
    empty segment (it still sets the gains, restarts the derivative and measures).
    """
    from beamcart.solvers.loop import rk_run, rk_sampled
    from beamcart.solvers.options import LoopOptions, LoopWork
    from beamcart.solvers.simulate import prepare
    from beamcart.solvers.tableaux import TABLEAUX

    ctl = ScheduleSampler(*cfg.controller.schedule(cfg.system, cfg.motion, cfg.t_end), 0.3, 0.3,
                          0.05)  # fmt: skip
    p = prepare(cfg.system, cfg.motion, cfg.initial, None, ctl, solver=cfg.solver)
    d, w, run = p.kernel.data, p.kernel.work, p.run
    tab = TABLEAUX["DOP853"].loop_arrays()
    opts = LoopOptions(1e-8, 1e-11, np.inf, 1e-11, 1e3, 10**7)
    lw = LoopWork.for_tableau(tab, run.y.size)
    state, f = np.array([0.0, 0.01, 1.0]), p.kernel.rhs(0.0, run.y)
    counters = np.array([1, 0, 0, 0, 10**9, 10**9])
    args = (
        tab,
        opts,
        d,
        w,
        lw,
        state[:2],
        run.y,
        f,
        0.0,
        0.0,
        run.t_out,
        run.y_out,
        counters,
        p.kernel.exact,
    )
    rk_run(*args)
    gen = rk_sampled(tab, opts, d, w, lw, state, run.y, f, np.zeros(n + 1), run.t_out,
                     run.y_out, counters, np.zeros(4), np.empty(11), p.kernel.exact)  # fmt: skip
    resume = gen.__next__
    resume()
    block = n // 20
    best = {"rk_run_dispatch": np.inf, "rk_sampled_resume": np.inf}
    for _ in range(20):  # alternating blocks, the fastest of each (the machine is shared)
        c0 = time.perf_counter()
        for _ in range(block):
            rk_run(*args)
        c1 = time.perf_counter()
        for _ in range(block):
            resume()
        c2 = time.perf_counter()
        best["rk_run_dispatch"] = min(best["rk_run_dispatch"], (c1 - c0) / block * 1e6)
        best["rk_sampled_resume"] = min(best["rk_sampled_resume"], (c2 - c1) / block * 1e6)
    return best


def split_costs(cfg: Any, repeat: int = 5) -> dict[str, float]:
    """CPU seconds of (a)'s and (b)'s integration, and of (b)'s compiled work alone.

    ``b_compiled``: the generator resumed in a bare loop with the gains precomputed (no
    ``Measurement``, no controller call): the steps, restarts and measurements. The difference
    to ``b_integrate`` is the per-sample Python of ``simulate``'s loop and the controller.
    """
    from beamcart.solvers.loop import rk_sampled
    from beamcart.solvers.options import H_FLOOR_REL, Y_LIMIT, LoopOptions, LoopWork
    from beamcart.solvers.simulate import integrate_prepared, prepare
    from beamcart.solvers.tableaux import TABLEAUX

    irc = cfg.controller
    sampler = ScheduleSampler(*irc.schedule(cfg.system, cfg.motion, cfg.t_end), irc.kdp, irc.kdq,
                              0.05)  # fmt: skip
    rows = [(g.kp, g.kq, g.kdp, g.kdq) for g in sampler.table]

    def prep(ctl: Any) -> Any:
        return prepare(cfg.system, cfg.motion, cfg.initial, None, ctl, solver=cfg.solver)

    def cpu(fn: Any) -> float:
        best = np.inf
        for _ in range(repeat):
            p = prep(sampler)
            args = fn(p) if fn is bare_args else None
            c0 = time.process_time()
            if args is None:
                integrate_prepared(p)
            else:
                bare(*args)
            best = min(best, time.process_time() - c0)
        return best

    def bare_args(p: Any) -> tuple:
        o = p.options
        tab = TABLEAUX[o.method].loop_arrays()
        opts = LoopOptions(o.rtol, o.atol, o.max_step, H_FLOOR_REL * o.t_end, Y_LIMIT, o.max_steps)
        n = p.run.y.size
        gen = rk_sampled(tab, opts, p.kernel.data, p.kernel.work, LoopWork.for_tableau(tab, n),
                         np.array([0.0, 0.0, o.t_end / 200]), p.run.y, np.empty(n), p.ends,
                         p.run.t_out, p.run.y_out, np.array([1, 0, 0, 0, 0, 10**9]),
                         gains := np.zeros(4), np.empty(11), p.kernel.exact)  # fmt: skip
        return gen.__next__, gains

    def bare(resume: Any, gains: np.ndarray) -> None:
        resume()
        for row in rows[: len(rows) - 1]:
            gains[:] = row
            code = resume()
            while code == 0:  # RUN_PAUSED
                code = resume()

    out = {"b_compiled": cpu(bare_args), "b_integrate": cpu(None)}
    a = np.inf
    for _ in range(repeat):
        p = prep(irc)
        c0 = time.process_time()
        integrate_prepared(p)
        a = min(a, time.process_time() - c0)
    out["a_integrate"] = a
    out["samples"] = len(rows) - 1
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--dt-c", type=float, default=0.05)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--write", action="store_true", help="rewrite the docs block")
    ap.add_argument("--calls", action="store_true", help="only the cost of one call (us)")
    args = ap.parse_args(argv)
    if args.calls:
        cfg = load_config(ROOT / "examples" / "set2.toml")
        for name, us in call_costs(cfg).items():
            print(f"{name:20s} {us:6.2f} us per call")
        sp = split_costs(cfg)
        for name in ("b_compiled", "b_integrate", "a_integrate"):
            print(f"{name:20s} {sp[name]:6.3f} s CPU")
        per = (sp["b_integrate"] - sp["b_compiled"]) / sp["samples"] * 1e6
        ratio = sp["b_compiled"] / sp["a_integrate"]
        print(f"b_compiled / a_integrate = {ratio:.2f}; Python per sample {per:.1f} us")
        return 0

    cfg = load_config(ROOT / "examples" / "set2.toml")
    irc = cfg.controller
    breaks, coeffs = irc.schedule(cfg.system, cfg.motion, cfg.t_end)
    sensors = dataclasses.replace(DEFAULT_SENSORS, dt_c=args.dt_c)

    rows = {
        "a_continuous": _time(cfg, lambda: irc, args.repeat),
        "b_sampled_same_gains": _time(
            cfg,
            lambda: ScheduleSampler(breaks, coeffs, irc.kdp, irc.kdq, args.dt_c),
            args.repeat,
        ),
        "c_sampled_response_tuned": _time(
            cfg,
            lambda: ResponseTunedController(irc.kdp, irc.kdq, model=cfg.system, sensors=sensors),
            args.repeat,
        ),
    }
    a, a_cpu = rows["a_continuous"]["wall_s"], rows["a_continuous"]["cpu_s"]
    for r in rows.values():
        r["ratio_to_continuous"] = r["wall_s"] / a
        r["cpu_ratio_to_continuous"] = r["cpu_s"] / a_cpu

    # where (b)'s time goes
    prof = cProfile.Profile()
    sampler = ScheduleSampler(breaks, coeffs, irc.kdp, irc.kdq, args.dt_c)
    prof.enable()
    _run(cfg, sampler)
    prof.disable()
    st = pstats.Stats(prof)
    top = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:12]  # tottime
    total = sum(v[2] for v in st.stats.values())
    profile = [
        {
            "function": f"{Path(k[0]).name}:{k[1]}({k[2]})",
            "calls": v[1],
            "tottime_s": v[2],
            "share": v[2] / total,
        }
        for k, v in top
    ]
    out = {"dt_c": args.dt_c, "repeat": args.repeat, "rows": rows, "profile_b": profile,
           "profile_total_s": total}  # fmt: skip
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    if args.write:
        _write(out)
    print(f"Set 2, t = 0..400, DOP853 rtol 1e-8; sampled at dt_c = {args.dt_c} "
          f"(median of {args.repeat})")  # fmt: skip
    print(f"{'run':28s} {'wall s':>8s} {'ratio':>6s} {'CPU s':>7s} {'ratio':>6s} {'steps':>7s} "
          f"{'rhs':>8s} {'control s':>9s} {'env(200)':>9s}")  # fmt: skip
    for name, r in rows.items():
        print(f"{name:28s} {r['wall_s']:8.3f} {r['ratio_to_continuous']:6.2f} {r['cpu_s']:7.3f} "
              f"{r['cpu_ratio_to_continuous']:6.2f} {r['steps']:7d} {r['rhs_evals']:8d} "
              f"{r['control_s']:9.3f} {r['tip_env_200']:9.2e}")  # fmt: skip
    print(f"\nprofile of (b), {total:.3f} s under cProfile; top functions by own time:")
    buf = io.StringIO()
    for p in profile:
        buf.write(f"  {p['function']:60s} {p['calls']:7d} calls {p['tottime_s']:7.3f} s "
                  f"{100 * p['share']:5.1f} %\n")  # fmt: skip
    print(buf.getvalue(), end="")
    return 0


def _write(out: dict[str, Any]) -> None:
    import re

    lines = [
        f"`benchmarks/bench_sampled.py --repeat {out['repeat']}` (one process; dt_c = "
        f"{out['dt_c']}; a shared 2-core machine; wall: median, CPU: minimum over the repeats; "
        "the controllers are built before the clock starts):",
        "",
        "| run | wall s | ratio to (a) | CPU s | CPU ratio to (a) | steps | RHS evaluations "
        "| update() s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in out["rows"].items():
        lines.append(
            f"| {name} | {r['wall_s']:.3f} | {r['ratio_to_continuous']:.2f} | {r['cpu_s']:.3f} | "
            f"{r['cpu_ratio_to_continuous']:.2f} | {r['steps']} | {r['rhs_evals']} | "
            f"{r['control_s']:.3f} |"
        )
    lines += ["", f"Profile of (b) ({out['profile_total_s']:.2f} s under cProfile), own time:", "",
              "| function | calls | s | share |", "|---|---|---|---|"]  # fmt: skip
    for p in out["profile_b"][:8]:
        lines.append(
            f"| `{p['function']}` | {p['calls']} | {p['tottime_s']:.3f} | "
            f"{100 * p['share']:.0f} % |"
        )
    doc = ROOT / "docs" / "response_tuning.md"
    text = doc.read_text(encoding="utf-8")
    name = "bench_sampled"
    pat = re.compile(
        rf"(<!-- generated:{name} -->\n)(.*?)(\n<!-- /generated:{name} -->)", re.DOTALL
    )
    new, n = pat.subn(lambda m: m.group(1) + "\n".join(lines) + m.group(3), text)
    if n != 1:
        raise KeyError("docs/response_tuning.md has no block bench_sampled")
    doc.write_text(new, encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())
