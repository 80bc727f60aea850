"""Work-precision: error of tip(t) against CPU time, beamcart and its peers on beamcart's own RHS.

The problem is Set 2 (m = 1, omega_p = 24, omega_q = 20, InternalResonanceController
kdp = kdq = 0.3, Trapezoid, Initial(tip=0.1, p=1e-5, q=1e-5), t = 0..400), or with
``--case issue`` the case of issue #14 (omega_p = omega_q = 10, constant K_dp = K_dq = 0.3).
Every solver integrates the same compiled right-hand side (``beamcart.model.rhs_arrays``),
plugged in the way each one takes a function:

* beamcart's fast backend (``simulate``, DOP853, RKF45): the whole call, diagnostics included;
* SciPy ``solve_ivp`` DOP853, LSODA, Radau: ``Kernel.rhs`` (a Python call of the compiled RHS);
* CyRK (if importable): its numba loop ``nbsolve_ivp`` (DOP853; an njit function returning a
  new array, as that API requires), its C++ loop through ``nbsolve2_ivp`` (a numba ``cfunc``
  compiled around the same RHS; DOP853 and, for the Verner question, Vern7/Vern8; the model's
  arrays passed at run time in ``args``, and once more frozen into the callback as compile-time
  constants, "constants"; both once more calling ``model.rhs_call``, compiled without
  reference counting as beamcart's own loop is, "_nrt=False") and through ``pysolve_ivp`` (the
  C++ loop calling a Python function);
* a C port of beamcart's loop and RHS (``benchmarks/c_reference/beamcart_ref.c``), compiled if
  ``cc`` exists (skipped otherwise): the C limit of the same algorithm.

rtol = 1e-5 ... 1e-11, atol = rtol / 1000. The error is ``max |tip(t) - tip_ref(t)| / max
|tip_ref|`` over the samples (every ``--sample-dt``), tip_ref from SciPy's DOP853 at rtol 1e-13
(its dense output), cross-checked against beamcart's DOP853 at 1e-13. CyRK's numba loop
interpolates ``t_eval`` linearly, so it is compared at its own step points instead. CPU time:
process time of the solve call, the minimum over ``--repeat`` runs (one run when a run takes
more than 2 s).

    .venv/bin/python benchmarks/bench_work_precision.py [--png docs/work_precision.png] [--json]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import beamcart as bc
from beamcart.model.kernel import make_kernel, rhs_arrays
from beamcart.solvers.options import H_FLOOR_REL, Y_LIMIT
from beamcart.solvers.tableaux import TABLEAUX

HERE = Path(__file__).resolve().parent
RTOLS = (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11)


def make_case(name: str) -> dict:
    if name == "set2":
        system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
        ctl: object = bc.InternalResonanceController(kdp=0.3, kdq=0.3)
    else:
        system = bc.System(m=1.0, omega_p=10.0, omega_q=10.0)
        ctl = bc.ConstantGains(kdp=0.3, kdq=0.3)
    motion = bc.Trapezoid()
    initial = bc.Initial(tip=0.1, p=1e-5, q=1e-5)
    t_end = 400.0
    gains = ctl.schedule(system, motion, t_end)  # type: ignore[attr-defined]
    kern = make_kernel(system, motion, gains, ctl.kdp, ctl.kdq)  # type: ignore[attr-defined]
    return dict(system=system, motion=motion, initial=initial, controller=ctl, t_end=t_end,
                kernel=kern, y0=initial.state(system))  # fmt: skip


def timed(fun: Callable[[], object], repeat: int) -> tuple[object, float]:
    """Minimum process time of ``fun()`` over ``repeat`` calls (one if a call takes > 2 s)."""
    best, out = math.inf, None
    for _ in range(repeat):
        gc.collect()
        gc.disable()
        try:
            c0 = time.process_time()
            out = fun()
            best = min(best, time.process_time() - c0)
        finally:
            gc.enable()
        if best > 2.0:
            break
    return out, best


class Solvers:
    """Each solver: ``(rtol) -> (t, tip(t), steps or None, rhs evaluations or None)``."""

    def __init__(self, case: dict, t_eval: np.ndarray):
        self.case = case
        self.t_eval = t_eval
        kern = case["kernel"]
        self.kern = kern
        self.tipv = kern.data.tip.copy()
        self.n = kern.n_modes
        self.y0 = case["y0"]
        self.t_end = case["t_end"]
        self.dt = float(t_eval[1] - t_eval[0])

    def tip(self, y: np.ndarray) -> np.ndarray:
        """``y`` as (samples, state)."""
        return y[:, 2 : 2 + self.n] @ self.tipv

    # --- beamcart
    def beamcart(self, method: str) -> Callable:
        c = self.case

        def solve(rtol: float):
            r = bc.simulate(
                c["system"], c["motion"], c["initial"], c["t_end"], c["controller"],
                method=method, rtol=rtol, atol=rtol / 1000, sample_dt=self.dt,
            )  # fmt: skip
            return r.t, r.tip, r.stats.steps, r.stats.rhs_evals

        return solve

    def beamcart_loop(self, method: str) -> Callable:
        """The compiled loop alone: CPU time of the integration, without setup and diagnostics."""
        from beamcart.solvers.simulate import finish, integrate_prepared, prepare

        c = self.case

        def solve(rtol: float):
            p = prepare(
                c["system"], c["motion"], c["initial"], c["t_end"], c["controller"],
                method=method, rtol=rtol, atol=rtol / 1000, sample_dt=self.dt,
            )  # fmt: skip
            c0 = time.process_time()
            wall = integrate_prepared(p)
            self.loop_cpu = time.process_time() - c0
            r = finish(p, wall)
            return r.t, r.tip, r.stats.steps, r.stats.rhs_evals

        return solve

    # --- SciPy
    def scipy(self, method: str) -> Callable:
        def solve(rtol: float):
            s = solve_ivp(self.kern.rhs, (0.0, self.t_end), self.y0, method=method, rtol=rtol,
                          atol=rtol / 1000, t_eval=self.t_eval)  # fmt: skip
            return s.t, self.tip(s.y.T), None, s.nfev

        return solve

    # --- CyRK
    def cyrk_numba(self) -> Callable:
        import numba
        from CyRK import nbsolve_ivp

        d, w = self.kern.data, self.kern.work
        par, stiff, k, bb, bc_, mb, mc, gb, gc_ = (
            d.par, d.stiff, d.k, d.bb, d.bc, d.mb, d.mc, d.gb, d.gc
        )  # fmt: skip

        @numba.njit
        def diffeq(t, y, M, fw, ph, ev, gv):
            dy = np.empty_like(y)
            rhs_arrays(t, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc_, M, fw, ph, ev, gv, None)
            return dy

        args = (w.M, w.f, w.ph, w.ev, w.gv)

        def solve(rtol: float):
            r = nbsolve_ivp(diffeq, (0.0, self.t_end), self.y0, args=args, rtol=rtol,
                            atol=rtol / 1000, rk_method=2, warnings=False)  # fmt: skip
            return r.t, self.tip(np.asarray(r.y).T), int(r.size) - 1, None

        return solve

    def cyrk_cfunc_address(self, constants: bool, nrt: bool = True) -> tuple[int, np.ndarray]:
        """A C callback ``(dy, t, y, args)`` around the RHS, and the ``args`` it needs.

        ``constants``: the model's arrays are closure variables of the callback, which numba
        freezes into the compiled code as constants (what a CyRK user would write; the compiler
        then knows n, m, the breaks... and specialises on them). Otherwise they travel in
        ``args`` with the workspace, as beamcart's own loop receives them (views are cut from
        ``args`` at every call). The workspace always travels in ``args`` (it is written).
        ``nrt=False``: the callback calls ``model.rhs_call`` (compiled without reference
        counting, as beamcart's ``rk_run``; a cfunc itself cannot be, numba's ``carray`` needs
        it) instead of inlining ``rhs_arrays``. The arrays cut from ``args`` (or frozen) carry
        no meminfo, so their reference counts are calls that test a null pointer either way.
        """
        from CyRK import nb_diffeq_addr
        from numba import carray

        from beamcart.model.kernel import rhs_call

        rhs = rhs_arrays if nrt else rhs_call

        d = self.kern.data
        n = self.n
        ny = 2 * (n + 2)
        nM, nf, nph = (n + 2) * (n + 2), n + 2, 3 * n
        nws = nM + nf + nph + 3 + 12
        if constants:
            par, stiff, k, bb, bc_, mb, mc, gb, gc_ = (
                d.par, d.stiff, d.k, d.bb, d.bc, d.mb, d.mc, d.gb, d.gc
            )  # fmt: skip

            def diffeq(dy_p, t, y_p, a_p):
                dy = carray(dy_p, (ny,))
                y = carray(y_p, (ny,))
                ws = carray(a_p, (nws,))
                M = ws[:nM].reshape((n + 2, n + 2))
                fw = ws[nM : nM + nf]
                ph = ws[nM + nf : nM + nf + nph].reshape((3, n))
                ev = ws[nM + nf + nph : nM + nf + nph + 3].reshape((3, 1))
                gv = ws[nM + nf + nph + 3 : nws].reshape((3, 4))
                rhs(t, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc_, M, fw, ph, ev, gv)

            return nb_diffeq_addr(diffeq), np.zeros(nws)
        parts = [d.par, d.stiff, d.k, d.mb, d.mc, d.gb, d.gc]
        offs = np.cumsum([nws] + [a.size for a in parts])
        o = tuple(int(x) for x in offs)
        mcs, gcs = d.mc.shape, d.gc.shape
        npar, nmb, ngb = d.par.size, d.mb.size, d.gb.size
        total = o[-1]
        bb, bc_ = d.bb, d.bc  # unused by the closed-form basis (an empty table)

        def diffeq(dy_p, t, y_p, a_p):
            dy = carray(dy_p, (ny,))
            y = carray(y_p, (ny,))
            ws = carray(a_p, (total,))
            M = ws[:nM].reshape((n + 2, n + 2))
            fw = ws[nM : nM + nf]
            ph = ws[nM + nf : nM + nf + nph].reshape((3, n))
            ev = ws[nM + nf + nph : nM + nf + nph + 3].reshape((3, 1))
            gv = ws[nM + nf + nph + 3 : nws].reshape((3, 4))
            par = ws[o[0] : o[0] + npar]
            stiff = ws[o[1] : o[1] + n]
            k = ws[o[2] : o[2] + n]
            mb = ws[o[3] : o[3] + nmb]
            mc = ws[o[4] : o[5]].reshape(mcs)
            gb = ws[o[5] : o[5] + ngb]
            gc_ = ws[o[6] : o[7]].reshape(gcs)
            rhs(t, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc_, M, fw, ph, ev, gv)

        args = np.concatenate([np.zeros(nws)] + [np.ravel(a) for a in parts])
        return nb_diffeq_addr(diffeq), args

    def cyrk_cpp(self, method: str, addr_args: tuple[int, np.ndarray]) -> Callable:
        from CyRK import nbsolve2_ivp

        addr, cargs = addr_args

        def solve(rtol: float):
            r = nbsolve2_ivp(addr, (0.0, self.t_end), self.y0, method=method,
                             t_eval=self.t_eval, args=cargs, rtol=rtol,
                             atol=rtol / 1000, max_num_steps=10_000_000)  # fmt: skip
            try:
                if not r.success:
                    raise RuntimeError(r.message)
                t, y = np.array(r.t), np.array(r.y).T
                steps = int(r.steps_taken)
            finally:
                r.free()
            return t, self.tip(y), steps, None

        return solve

    def cyrk_py(self, method: str) -> Callable:
        from CyRK import pysolve_ivp

        kern = self.kern

        def solve(rtol: float):
            r = pysolve_ivp(kern.rhs, (0.0, self.t_end), self.y0, method=method,
                            t_eval=self.t_eval, rtol=rtol, atol=rtol / 1000)  # fmt: skip
            if not r.success:
                raise RuntimeError(r.message)
            return np.asarray(r.t), self.tip(np.asarray(r.y).T), int(r.steps_taken), None

        return solve

    # --- C reference
    def c_reference(self, exe: Path, method: str, tmp: Path, repeat: int) -> Callable:
        d = self.kern.data
        lt = TABLEAUX[method].loop_arrays()

        def solve(rtol: float):
            prob, out = tmp / "problem.bin", tmp / "samples.bin"
            ints = [self.n, *d.mc.shape, *d.gc.shape, lt.A.shape[0], lt.n_stages,
                    lt.P.shape[1], lt.error_kind, self.t_eval.size]  # fmt: skip
            scal = [lt.error_exponent, rtol, rtol / 1000, math.inf, H_FLOOR_REL * self.t_end,
                    Y_LIMIT, self.t_end]  # fmt: skip
            with open(prob, "wb") as fp:
                fp.write(np.asarray(ints, dtype=np.int64).tobytes())
                for a in (d.par, d.stiff, d.k, d.mb, d.mc, d.gb, d.gc, lt.A, lt.b, lt.c, lt.e1,
                          lt.e2, lt.P, np.asarray(scal), self.y0, self.t_eval):  # fmt: skip
                    fp.write(np.ascontiguousarray(a, dtype=np.float64).tobytes())
            res = subprocess.run([str(exe), str(prob), str(out), str(repeat)], check=True,
                                 capture_output=True, text=True)  # fmt: skip
            code, steps, nfev, _rej, cpu, per_rhs, _ = res.stdout.split()
            if int(code) != 1:
                raise RuntimeError(f"C reference stopped with code {code}")
            y = np.fromfile(out, dtype=np.float64).reshape(self.t_eval.size, -1)
            self.c_cpu = float(cpu)
            self.c_rhs_us = float(per_rhs) * 1e6
            return self.t_eval, self.tip(y), int(steps), int(nfev)

        return solve


def build_c(tmp: Path) -> Path | None:
    cc = shutil.which("cc")
    if cc is None:
        return None
    exe = tmp / "beamcart_ref"
    subprocess.run([cc, "-O3", "-march=native", "-ffp-contract=off", "-o", str(exe),
                    str(HERE / "c_reference" / "beamcart_ref.c"), "-lm"], check=True)  # fmt: skip
    return exe


def make_rhs_loop(options: dict):
    """A compiled loop calling the RHS ``reps`` times, as the C program's loop calls it, with
    the njit ``options`` (``bench_rhs_vs_c.py`` compiles it several ways)."""
    import numba

    @numba.njit(**options)
    def rhs_loop(reps, y, dy, data, work):
        par, stiff, k, bb, bc_, _tip, mb, mc, gb, gc_ = data
        M, fw, ph, ev, gv = work
        acc = 0.0
        for i in range(reps):
            rhs_arrays(0.37 + 1e-6 * i, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc_, M, fw,
                       ph, ev, gv)  # fmt: skip
            acc += dy[5]
        return acc

    return rhs_loop


def rhs_alone_us(kern, reps: int = 200_000) -> float:
    """The compiled RHS in a tight compiled loop, as the integrator calls it (us per call)."""
    from beamcart.solvers.loop import rk_run

    loop = make_rhs_loop({"_nrt": rk_run.targetoptions.get("_nrt", True)})  # as rk_run compiles it
    y = np.ascontiguousarray(kern.rhs(0.0, np.zeros(kern.n_state)) * 0.0)
    y[2] = 0.05
    dy = np.empty_like(y)
    loop(10, y, dy, kern.data, kern.work)
    c0 = time.process_time()
    loop(reps, y, dy, kern.data, kern.work)
    return (time.process_time() - c0) / reps * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--case", choices=("set2", "issue"), default="set2")
    ap.add_argument("--sample-dt", type=float, default=0.01)
    ap.add_argument("--rtols", type=float, nargs="*", default=list(RTOLS))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip", nargs="*", default=[], help="solver labels to leave out")
    ap.add_argument("--png", type=Path, default=None, help="write the diagram here")
    ap.add_argument("--json", type=Path, default=None, help="write all rows here")
    ap.add_argument("--replot", type=Path, default=None, help="only redraw --png from this JSON")
    args = ap.parse_args(argv)
    if args.replot:
        summary = json.loads(args.replot.read_text())
        print_tables(summary)
        if args.png:
            plot(summary, args.png)
        return 0

    case = make_case(args.case)
    t_end = case["t_end"]
    n_s = round(t_end / args.sample_dt)
    t_eval = np.linspace(0.0, t_end, n_s + 1)
    S = Solvers(case, t_eval)

    # reference: SciPy DOP853 at rtol 1e-13 (dense output, any t), checked against beamcart's
    ref = solve_ivp(case["kernel"].rhs, (0.0, t_end), case["y0"], method="DOP853", rtol=1e-13,
                    atol=1e-16, dense_output=True)  # fmt: skip
    ref_tip = lambda t: S.tip(ref.sol(t).T)  # noqa: E731
    tip_ref = ref_tip(t_eval)
    amp = float(np.max(np.abs(tip_ref)))
    r13 = S.beamcart("DOP853")(1e-13)
    ref_check = float(np.max(np.abs(r13[1] - ref_tip(r13[0])))) / amp
    print(f"reference: SciPy DOP853 rtol 1e-13 ({len(ref.t) - 1} steps); beamcart DOP853 at 1e-13 "
          f"differs by {ref_check:.1e} (relative to max |tip| = {amp:.3f})")  # fmt: skip

    tmp = Path(tempfile.mkdtemp(prefix="bc-wp-"))
    solvers: dict[str, Callable] = {
        "beamcart DOP853": S.beamcart("DOP853"),
        "beamcart DOP853, loop only": S.beamcart_loop("DOP853"),
        "beamcart RKF45": S.beamcart("RKF45"),
        "SciPy DOP853": S.scipy("DOP853"),
        "SciPy LSODA": S.scipy("LSODA"),
        "SciPy Radau": S.scipy("Radau"),
    }
    skipped: dict[str, str] = {}
    try:
        import CyRK

        cyrk_version = CyRK.__version__
        solvers["CyRK numba DOP853"] = S.cyrk_numba()
        runtime = S.cyrk_cfunc_address(constants=False)
        frozen = S.cyrk_cfunc_address(constants=True)
        for meth in ("DOP853", "Vern7", "Vern8"):
            solvers[f"CyRK C++ {meth} (nbsolve2_ivp)"] = S.cyrk_cpp(meth, runtime)
        solvers["CyRK C++ DOP853 (nbsolve2_ivp, constants)"] = S.cyrk_cpp("DOP853", frozen)
        solvers["CyRK C++ DOP853 (nbsolve2_ivp, _nrt=False)"] = S.cyrk_cpp(
            "DOP853", S.cyrk_cfunc_address(constants=False, nrt=False)
        )
        solvers["CyRK C++ DOP853 (nbsolve2_ivp, constants, _nrt=False)"] = S.cyrk_cpp(
            "DOP853", S.cyrk_cfunc_address(constants=True, nrt=False)
        )
        solvers["CyRK C++ DOP853 (pysolve_ivp)"] = S.cyrk_py("DOP853")
    except ImportError as exc:
        cyrk_version = None
        skipped["CyRK"] = f"not importable ({exc})"
    exe = build_c(tmp)
    if exe is not None:
        solvers["C reference DOP853"] = S.c_reference(exe, "DOP853", tmp, args.repeat)
        solvers["C reference RKF45"] = S.c_reference(exe, "RKF45", tmp, args.repeat)
    else:
        skipped["C reference"] = "no C compiler (cc) found"
    for name in args.skip:
        solvers.pop(name, None)

    # warm-up: compile / load every compiled path once
    for name, fun in solvers.items():
        try:
            fun(1e-4)
        except Exception as exc:  # a peer that fails is reported, not fatal
            skipped[name] = f"{type(exc).__name__}: {exc}"
    for name in skipped:
        solvers.pop(name, None)

    rows = []
    for rtol in args.rtols:
        for name, fun in solvers.items():
            if name.startswith("C reference"):
                out = fun(rtol)
                cpu = S.c_cpu
            elif name.endswith("loop only"):
                cpu = math.inf
                for _ in range(args.repeat):
                    out = fun(rtol)
                    cpu = min(cpu, S.loop_cpu)
            else:
                out, cpu = timed(lambda fun=fun, rtol=rtol: fun(rtol), args.repeat)
            t, tip, steps, nfev = out  # type: ignore[misc]
            err = float(np.max(np.abs(tip - ref_tip(np.asarray(t))))) / amp
            rows.append(dict(solver=name, rtol=rtol, cpu_s=cpu, error=err, steps=steps, nfev=nfev))
            print(f"{name:34s} rtol {rtol:.0e}: error {err:8.2e}  CPU {cpu:8.4f} s  steps {steps}"
                  f"  nfev {nfev}", flush=True)  # fmt: skip
    c_rhs = getattr(S, "c_rhs_us", None)
    summary = dict(
        case=args.case,
        sample_dt=args.sample_dt,
        reference_check=ref_check,
        cyrk=cyrk_version,
        skipped=skipped,
        rhs_alone_us=rhs_alone_us(case["kernel"]),
        c_rhs_alone_us=c_rhs,
        machine=dict(cpu_count=os.cpu_count(), platform=sys.platform),
        rows=rows,
    )
    print_tables(summary)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))
    if args.png:
        plot(summary, args.png)
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


def print_tables(summary: dict) -> None:
    rows = summary["rows"]
    names = list(dict.fromkeys(r["solver"] for r in rows))
    rtols = sorted({r["rtol"] for r in rows}, reverse=True)
    get = {(r["solver"], r["rtol"]): r for r in rows}
    print("\nCPU s (error) per rtol; markdown:")
    print("| solver | " + " | ".join(f"rtol {x:.0e}" for x in rtols) + " |")
    print("|---|" + "---|" * len(rtols))
    for nm in names:
        cells = []
        for x in rtols:
            r = get.get((nm, x))
            cells.append("" if r is None else f"{r['cpu_s']:.3g} ({r['error']:.1e})")
        print(f"| {nm} | " + " | ".join(cells) + " |")
    base = "beamcart DOP853"
    print(f"\nCPU time of each solver / {base}'s, same rtol; markdown:")
    print("| solver | " + " | ".join(f"rtol {x:.0e}" for x in rtols) + " |")
    print("|---|" + "---|" * len(rtols))
    for nm in names:
        cells = []
        for x in rtols:
            r, b = get.get((nm, x)), get.get((base, x))
            cells.append("" if r is None or b is None else f"{r['cpu_s'] / b['cpu_s']:.2f}")
        print(f"| {nm} | " + " | ".join(cells) + " |")
    print(f"\ncompiled RHS alone: {summary['rhs_alone_us']:.3f} us per call; C: "
          f"{summary['c_rhs_alone_us']} us")  # fmt: skip
    if summary["skipped"]:
        print("skipped:", summary["skipped"])


def plot(summary: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    names = list(dict.fromkeys(r["solver"] for r in summary["rows"]))
    colors = plt.get_cmap("tab20").colors
    for i, nm in enumerate(names):
        rs = sorted((r for r in summary["rows"] if r["solver"] == nm), key=lambda r: r["rtol"])
        style = "-o" if nm.startswith("beamcart") else ("--s" if nm.startswith("C ") else ":^")
        ax.loglog([r["cpu_s"] for r in rs], [r["error"] for r in rs], style, label=nm, ms=4,
                  color=colors[(2 * i) % 20 + (2 * i) // 20 % 2])  # fmt: skip
    ax.set_xlabel("CPU time of one run (s)")
    ax.set_ylabel("max |tip - tip_ref| / max |tip_ref|")
    ax.set_title(f"Work-precision, case {summary['case']}, rtol 1e-5 .. 1e-11, atol = rtol/1000")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
