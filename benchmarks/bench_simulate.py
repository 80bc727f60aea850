"""Benchmark: one Table 4.1 case (Set 2, tuned + damped, full traverse) three ways.

    (a) scipy solve_ivp RK45 + a plain NumPy right-hand side (benchmarks/numpy_model.py)
    (b) scipy solve_ivp DOP853 + beamcart's compiled right-hand side
    (c) beamcart's fast backend (compiled DOP853 loop)

all at rtol = 1e-8, in one process; prints steps, RHS evaluations, CPU seconds, microseconds per
RHS evaluation, ratios to (a), first-call compile time and the deviation of (c) from (a).

    .venv/bin/python benchmarks/bench_simulate.py [--json] [--t-end 400]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from numpy_model import NumpyModel

import beamcart as bc
from beamcart.model.kernel import make_kernel
from beamcart.model.piecewise import pp_table


def _cpu(fun):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fun()
    return out, time.process_time() - c0, time.perf_counter() - w0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--t-end", type=float, default=400.0)
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--atol", type=float, default=1e-11)
    ap.add_argument("--dt-c", type=float, default=0.1, help="sampled controller period")
    args = ap.parse_args(argv)

    system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    motion = bc.Trapezoid()
    ctl = bc.InternalResonanceController(kdp=0.3, kdq=0.3)
    initial = bc.Initial(tip=0.1, p=1e-5, q=1e-5)
    t_end, rtol, atol = args.t_end, args.rtol, args.atol
    gains = ctl.schedule(system, motion, t_end)
    kern = make_kernel(system, motion, gains, ctl.kdp, ctl.kdq)
    y0 = initial.state(system)
    t_eval = np.arange(0.0, t_end + 1e-9, 0.01)

    # compile time: first call of the fast path in this process (cache may make it short)
    _, _, compile_wall = _cpu(
        lambda: bc.simulate(system, bc.Stationary(0.5), initial, t_end=0.1, controller=ctl)
    )

    def gains_py(t):
        g = pp_table(gains[0], gains[1], np.array([t]))[0, 0]
        return float(g[0]), float(g[1])

    npm = NumpyModel(
        system.m,
        system.omega_p,
        system.omega_q,
        bc.cantilever(4).k,
        lambda t: motion(float(t)),
        gains_py,
        ctl.kdp,
        ctl.kdq,
    )
    rows = {}

    def run_scipy(fun, method):
        sol, cpu, wall = _cpu(
            lambda: solve_ivp(
                fun,
                (0, t_end),
                y0,
                method=method,
                dense_output=True,
                rtol=rtol,
                atol=atol,
                t_eval=t_eval,
            )
        )
        return sol, dict(steps=len(sol.sol.ts) - 1, nfev=sol.nfev, cpu=cpu, wall=wall)

    sol_a, rows["a_scipy_rk45_numpy"] = run_scipy(npm, "RK45")
    _, rows["b_scipy_dop853_compiled_rhs"] = run_scipy(kern.rhs, "DOP853")
    from beamcart import control

    def run_fast():
        res, cpu, wall = _cpu(
            lambda: bc.simulate(
                system, motion, initial, t_end, ctl, rtol=rtol, atol=atol, sample_dt=0.01
            )
        )
        st = res.stats
        row = dict(
            steps=st.steps,
            nfev=st.rhs_evals,
            cpu=cpu,
            wall=wall,
            setup_s=st.setup_time,
            integrate_s=st.wall_time,
            diagnostics_s=st.diagnostics_time,
        )
        return res, row

    control.clear_target_cache()  # (c) pays for its own gain schedule, as a single run would
    res_c, rows["c_fast"] = run_fast()
    # the same again: the gain schedule's tuning targets now come from the cache
    _, rows["c_fast_cached_schedule"] = run_fast()
    # compiled RHS alone, no integrator: cost per call in a tight compiled loop
    from beamcart.model.kernel import rhs_arrays

    y = y0.copy()
    dy = np.empty_like(y)
    reps = 200_000
    import numba

    from beamcart.solvers.loop import rk_run

    @numba.njit(cache=False, _nrt=rk_run.targetoptions.get("_nrt", True))  # as rk_run compiles it
    def loop(reps, y, dy, data, work):
        # as the compiled integrator calls it: the bundles unpacked once, arrays passed
        par, stiff, k, bb, bc, _tip, mb, mc, gb, gc = data
        M, fw, ph, ev, gv = work
        acc = 0.0
        for i in range(reps):
            t = 0.37 + 1e-6 * i
            rhs_arrays(t, y, dy, par, stiff, k, bb, bc, mb, mc, gb, gc, M, fw, ph, ev, gv, None)
            acc += dy[5]
        return acc

    loop(10, y, dy, kern.data, kern.work)
    _, cpu_rhs, _ = _cpu(lambda: loop(reps, y, dy, kern.data, kern.work))
    rhs_us = cpu_rhs / reps * 1e6

    # zero-order hold: the same constant gains as a schedule and as a sampled-data controller
    # called every dt_c; the difference per sample is the cost of the sampled path
    const = bc.ConstantGains(kdp=0.3, kdq=0.3)

    class Hold:
        dt_c = args.dt_c

        def update(self, m):
            return bc.Gains(kdp=0.3, kdq=0.3)

        def to_dict(self):
            return {"kind": "hold"}

    def run_zoh(c):
        res, cpu, wall = _cpu(
            lambda: bc.simulate(system, motion, initial, t_end, c, rtol=rtol, atol=atol)
        )
        st = res.stats
        return dict(steps=st.steps, nfev=st.rhs_evals, cpu=cpu, wall=wall,
                    integrate_s=st.wall_time, samples=st.controller_updates)  # fmt: skip

    rows["d_constant_scheduled"] = run_zoh(const)
    rows["d_constant_sampled"] = run_zoh(Hold())
    zs = rows["d_constant_sampled"]
    zoh_us = (zs["integrate_s"] - rows["d_constant_scheduled"]["integrate_s"]) / zs["samples"] * 1e6

    base = rows["a_scipy_rk45_numpy"]["cpu"]
    for r in rows.values():
        r["us_per_rhs"] = r["cpu"] / r["nfev"] * 1e6
        r["speedup_vs_a"] = base / r["cpu"]
    dev = float(np.max(np.abs(res_c.tip - (sol_a.y[2:6].T @ bc.cantilever(4).values(1.0)))))
    out = {
        "case": "Table 4.1 set 2, internal-resonance controller (one-mode), kdp = kdq = 0.3",
        "t_end": t_end,
        "rtol": rtol,
        "atol": atol,
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
        "runs": rows,
        "compiled_rhs_alone_us": rhs_us,
        "fast_integrator_overhead": rows["c_fast"]["integrate_s"]
        / rows["c_fast"]["nfev"]
        * 1e6
        / rhs_us,
        "fast_integration_speedup_vs_a": base / rows["c_fast"]["integrate_s"],
        "first_call_wall_s": compile_wall,
        "zoh_dt_c": args.dt_c,
        "zoh_samples": zs["samples"],
        "zoh_cost_per_sample_us": zoh_us,
        "max_tip_deviation_c_vs_a": dev,
        "max_tip": float(np.max(np.abs(res_c.tip))),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{out['case']}; t_end = {t_end:g}, rtol = {rtol:g}, atol = {atol:g}")
    print(f"{'run':32s} {'steps':>7s} {'nfev':>9s} {'CPU s':>9s} {'us/RHS':>8s} {'x vs (a)':>9s}")
    for name, r in rows.items():
        print(
            f"{name:32s} {r.get('steps', 0):7d} {r['nfev']:9d} {r['cpu']:9.3f} "
            f"{r['us_per_rhs']:8.2f} "
            f"{r['speedup_vs_a']:9.1f}"
        )
    c = rows["c_fast"]
    print(
        f"(c) breakdown: setup (gain schedule) {c['setup_s']:.3f} s, integration "
        f"{c['integrate_s']:.3f} s, diagnostics {c['diagnostics_s']:.3f} s; cached schedule: "
        f"setup {rows['c_fast_cached_schedule']['setup_s']:.3f} s"
    )
    print(f"integration alone: {out['fast_integration_speedup_vs_a']:.0f}x faster than (a)")
    print(
        f"compiled RHS alone: {rhs_us:.3f} us/call; fast loop costs "
        f"{out['fast_integrator_overhead']:.2f}x that per RHS evaluation"
    )
    print(
        f"zero-order hold, dt_c = {args.dt_c:g}: {zs['samples']} samples, "
        f"{zoh_us:.1f} us per sample over the scheduled run ({zs['steps']} vs "
        f"{rows['d_constant_scheduled']['steps']} steps)"
    )
    print(f"first call (compile or cache load): {compile_wall:.2f} s wall")
    print(f"max |tip(c) - tip(a)| = {dev:.3e} (max |tip| = {out['max_tip']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
