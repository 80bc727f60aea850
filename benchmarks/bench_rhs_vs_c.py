"""Benchmark: the compiled right-hand side alone, numba against its C port (Set 2, 4 modes).

Both evaluate the same RHS (``beamcart.model.rhs_arrays`` and ``rhs`` of
``benchmarks/c_reference/beamcart_ref.c``) in a tight loop at the initial state of Set 2, at
``t = 0.37 + 1e-6 i`` (the C program's own RHS loop, 10^6 calls; numba's the same loop compiled
around the inlined ``rhs_arrays``). The two alternate ``--rounds`` times in this process (the C
program is a subprocess); CPU seconds, the minimum of all rounds is reported, so load from
other processes affects both alike. ``--asm`` also lists the calls left in the machine code of
numba's loop and of the C port's ``rhs`` (compiled with ``-S``), and their sizes.

    .venv/bin/python benchmarks/bench_rhs_vs_c.py [--rounds 5] [--asm]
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

import numba
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_work_precision import Solvers, make_case  # noqa: E402

from beamcart.model import rhs_arrays  # noqa: E402

C_FLAGS = ["-O3", "-march=native", "-ffp-contract=off"]


@numba.njit
def rhs_loop(reps, y, dy, data, work):
    """The RHS ``reps`` times, as the C program's loop calls it."""
    par, stiff, k, bb, bc_, _tip, mb, mc, gb, gc_ = data
    M, fw, ph, ev, gv = work
    acc = 0.0
    for i in range(reps):
        rhs_arrays(0.37 + 1e-6 * i, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc_, M, fw, ph,
                   ev, gv)  # fmt: skip
        acc += dy[5]
    return acc


def numba_us(kern, y, reps: int) -> float:
    dy = np.empty_like(y)
    c0 = time.process_time()
    rhs_loop(reps, y, dy, kern.data, kern.work)
    return (time.process_time() - c0) / reps * 1e6


def calls(asm: str) -> collections.Counter:
    """Targets of ``call`` instructions in x86 assembly."""
    return collections.Counter(m.group(1) for m in re.finditer(r"\bcall[lq]?\s+\*?(\S+)", asm))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--reps", type=int, default=1_000_000)
    ap.add_argument("--asm", action="store_true", help="list the calls in both machine codes")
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
        rhs_loop(10, y0.copy(), np.empty_like(y0), kern.data, kern.work)  # compile
        nb, c = [], []
        for _ in range(args.rounds):
            nb.append(numba_us(kern, y0.copy(), args.reps))
            solve(1e-6)  # a short run; the program then times its RHS loop (10^6 calls)
            c.append(S.c_rhs_us)
        print(f"RHS alone, Set 2 (4 modes), min of {args.rounds} alternating rounds, CPU:")
        print(f"  numba {min(nb):.3f} us   C {min(c):.3f} us   numba / C {min(nb) / min(c):.2f}x")
        print(f"  (all rounds: numba {' '.join(f'{x:.3f}' for x in nb)}; "
              f"C {' '.join(f'{x:.3f}' for x in c)})")  # fmt: skip
        if args.asm:
            sig = rhs_loop.signatures[0]
            nasm = rhs_loop.inspect_asm(sig)
            subprocess.run([cc, *C_FLAGS, "-S", "-o", str(tmp / "ref.s"), str(src)], check=True)
            casm = (tmp / "ref.s").read_text()
            print(f"numba loop: {len(nasm.splitlines())} lines of asm; calls:")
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
