"""Benchmark: the compiled right-hand side alone, numba against its C port (Set 2, 4 modes).

Both evaluate the same RHS (``beamcart.model.rhs_arrays`` and ``rhs`` of
``benchmarks/c_reference/beamcart_ref.c``) in a tight loop at the initial state of Set 2, at
``t = 0.37 + 1e-6 i`` (the C program's own RHS loop, 10^6 calls; numba's the same loop compiled
around the inlined ``rhs_arrays``). numba's loop is compiled in three variants: numba's
defaults (as ``rk_run`` was compiled before), ``_nrt=False`` (no reference counting, as
``integrate.rk_run`` is compiled now) and ``_nrt=False`` with ``error_model="numpy"``. The
variants and the C program alternate ``--rounds`` times in this process (the C program is a
subprocess); CPU time per call, the minimum of all rounds, so load from other processes
affects all alike; the results of the variants are checked to be identical. For each variant
the reference-count calls left in the LLVM IR of the loop are counted (``NRT_incref``,
``NRT_decref``: each an atomic ``lock inc``/``lock dec`` of the array's meminfo); ``--asm``
also lists the calls in the machine code of the default loop and of the C port; ``--loop``
also times the whole Set-2 integration (beamcart's compiled loop alone against the C port).

    .venv/bin/python benchmarks/bench_rhs_vs_c.py [--rounds 5] [--asm] [--loop]
"""

from __future__ import annotations

import argparse
import collections
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_work_precision import Solvers, make_case, make_rhs_loop  # noqa: E402

C_FLAGS = ["-O3", "-march=native", "-ffp-contract=off"]


VARIANTS = {
    "numba defaults": {},
    "_nrt=False (rk_run now)": {"_nrt": False},
    '_nrt=False, error_model="numpy"': {"_nrt": False, "error_model": "numpy"},
}


def numba_us(loop, kern, y, dy, reps: int) -> float:
    c0 = time.process_time()
    loop(reps, y, dy, kern.data, kern.work)
    return (time.process_time() - c0) / reps * 1e6


def refcount_calls(loop) -> tuple[int, int]:
    """``NRT_incref`` and ``NRT_decref`` calls in the LLVM IR of the loop's own function."""
    ir = loop.inspect_llvm(loop.signatures[0])
    body = re.search(r"\ndefine [^\n]*rhs_loop.*?\n}\n", ir, re.S)
    text = body.group(0) if body else ""
    return text.count("@NRT_incref("), text.count("@NRT_decref(")


def calls(asm: str) -> collections.Counter:
    """Targets of ``call`` instructions in x86 assembly (numba calls through a register loaded
    by ``movabsq $symbol``: the last symbol loaded into it is named)."""
    reg: dict[str, str] = {}
    out: collections.Counter = collections.Counter()
    for line in asm.splitlines():
        m = re.match(r"\s*movabsq\s+\$([A-Za-z_][\w.@]*),\s*(%\w+)", line)
        if m:
            reg[m.group(2)] = m.group(1)
            continue
        m = re.match(r"\s*call[lq]?\s+(\*?)(\S+)", line)
        if m:
            target = m.group(2)
            out[reg.get(target, target) if m.group(1) else target] += 1
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--reps", type=int, default=1_000_000)
    ap.add_argument("--asm", action="store_true", help="list the calls in both machine codes")
    ap.add_argument("--loop", action="store_true",
                    help="also the whole integration (rtol 1e-8, samples every 0.01): beamcart's "
                    "loop alone (integrate_prepared) against the C port, alternating")  # fmt: skip
    args = ap.parse_args(argv)
    cc = shutil.which("cc")
    if cc is None:
        print("no C compiler (cc): nothing to compare")
        return 1
    case = make_case("set2")
    kern = case["kernel"]
    S = Solvers(case, np.linspace(0.0, 1.0, 11))
    y0 = np.ascontiguousarray(case["y0"], dtype=np.float64)
    tmp = Path(tempfile.mkdtemp(prefix="bc-rhs-c-"))
    try:
        exe = tmp / "beamcart_ref"
        src = HERE / "c_reference" / "beamcart_ref.c"
        subprocess.run([cc, *C_FLAGS, "-o", str(exe), str(src), "-lm"], check=True)
        solve = S.c_reference(exe, "DOP853", tmp, 1)
        loops = {name: make_rhs_loop(opt) for name, opt in VARIANTS.items()}
        dys = {}
        for name, loop in loops.items():  # compile (uncached: the IR can be inspected)
            dys[name] = np.empty_like(y0)
            loop(10, y0.copy(), dys[name], kern.data, kern.work)
        nb: dict[str, list[float]] = {name: [] for name in loops}
        c = []
        for _ in range(args.rounds):
            for name, loop in loops.items():
                nb[name].append(numba_us(loop, kern, y0.copy(), dys[name], args.reps))
            solve(1e-6)  # a short run; the program then times its RHS loop (10^6 calls)
            c.append(S.c_rhs_us)
        first = next(iter(dys.values()))
        same = all(np.array_equal(d, first) for d in dys.values())
        cmin = min(c)
        print(f"RHS alone, Set 2 (4 modes), min of {args.rounds} alternating rounds, CPU:")
        print(f"  {'C port (cc ' + ' '.join(C_FLAGS) + ')':44s} {cmin:.3f} us   1.00x")
        for name, loop in loops.items():
            ninc, ndec = refcount_calls(loop)
            print(f"  numba, {name:37s} {min(nb[name]):.3f} us   {min(nb[name]) / cmin:.2f}x"
                  f"   NRT_incref {ninc:3d}, NRT_decref {ndec:3d} in the loop's IR")  # fmt: skip
        print(f"  results of the variants identical: {same}")
        for name, xs in nb.items():
            print(f"  (all rounds, {name}: {' '.join(f'{x:.3f}' for x in xs)})")
        print(f"  (all rounds, C: {' '.join(f'{x:.3f}' for x in c)})")
        if args.loop:
            S2 = Solvers(case, np.linspace(0.0, case["t_end"], 40001))
            run_c = S2.c_reference(exe, "DOP853", tmp, 3)
            run_nb = S2.beamcart_loop("DOP853")
            run_nb(1e-4)  # compile or load
            lo, cl = [], []
            for _ in range(args.rounds):
                for _ in range(3):
                    out = run_nb(1e-8)
                    lo.append(S2.loop_cpu)
                outc = run_c(1e-8)
                cl.append(S2.c_cpu)
            print(f"Set 2 integration, rtol 1e-8, min of {args.rounds} alternating rounds "
                  f"(3 runs each), CPU: beamcart loop {min(lo):.4f} s, C port {min(cl):.4f} s, "
                  f"ratio {min(lo) / min(cl):.2f}x; steps {out[2]} / {outc[2]}, RHS evaluations "
                  f"{out[3]} / {outc[3]}; max tip difference "
                  f"{float(np.max(np.abs(out[1] - outc[1]))):.1e}")  # fmt: skip
        if args.asm:
            rhs_loop = loops["numba defaults"]
            sig = rhs_loop.signatures[0]
            nasm = rhs_loop.inspect_asm(sig)
            subprocess.run([cc, *C_FLAGS, "-S", "-o", str(tmp / "ref.s"), str(src)], check=True)
            casm = (tmp / "ref.s").read_text()
            print(f"numba loop (defaults): {len(nasm.splitlines())} lines of asm; calls:")
            for name, cnt in calls(nasm).most_common():
                print(f"  {cnt:4d} {name}")
            print(f"C port (whole file): {len(casm.splitlines())} lines of asm; calls:")
            for name, cnt in calls(casm).most_common():
                print(f"  {cnt:4d} {name}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
