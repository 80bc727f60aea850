"""Benchmark: where the compiled right-hand side spends its time (Set 2, 4 modes).

Each part of ``model.rhs_arrays`` in a tight compiled loop of its own, at times spread over the
run (so the gain schedule's piece changes): the motion s(t) (``piecewise.pp_eval``, 3 pieces),
the gain schedule (``pp_eval``, 201 breaks, 4 channels), the four modes at s
(``basis.mode_eval``), the four dot products of ``frame``, and the whole right-hand side.
Nanoseconds per call, minimum of 5 (CPU time).

    .venv/bin/python benchmarks/bench_rhs_parts.py
"""

from __future__ import annotations

import sys
import time

import numba
import numpy as np

import beamcart as bc
from beamcart.model.basis import mode_eval
from beamcart.model.kernel import N_PAR, make_kernel, rhs_arrays
from beamcart.model.piecewise import pp_eval


def make(part: int):
    @numba.njit
    def loop(reps, y, dy, data, work):
        par, stiff, k, bb, bc_, _tip, mb, mc, gb, gc = data
        M, fw, ph, ev, gv = work
        n = stiff.size
        acc = 0.0
        for r in range(reps):
            t = ((r * 0.6180339887) % 1.0) * 400.0
            s = 0.01 + 0.98 * ((r * 0.618) % 1.0)
            if part == 0:
                pp_eval(mb, mc, t, ev)
            elif part == 1:
                pp_eval(gb, gc, t, gv)
            elif part == 2:
                for i in range(n):
                    c = N_PAR + 4 * i
                    f0, f1, f2 = mode_eval(k[i], par[c], par[c + 1], par[c + 2], par[c + 3], s)
                    ph[0, i] = f0
                    ph[1, i] = f1
                    ph[2, i] = f2
            elif part == 3:
                th = vt = a1 = c2 = 0.0
                for i in range(n):
                    al = y[2 + i]
                    ald = y[n + 4 + i]
                    th += ph[1, i] * al
                    vt += ph[0, i] * ald
                    a1 += ph[1, i] * ald
                    c2 += ph[2, i] * al
                acc += th + vt + a1 + c2
            else:
                rhs_arrays(
                    t, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc, M, fw, ph, ev, gv, None
                )
            acc += ev[0, 0] + gv[0, 0] + ph[0, 1] + dy[5]
        return acc

    return loop


def main() -> int:
    system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    motion = bc.Trapezoid()
    ctl = bc.InternalResonanceController(kdp=0.3, kdq=0.3)
    kern = make_kernel(system, motion, ctl.schedule(system, motion, 400.0), 0.3, 0.3)
    y = bc.Initial(tip=0.1, p=1e-5, q=1e-5).state(system)
    dy = np.zeros_like(y)
    reps = 300_000
    names = ("motion s(t)", "gain schedule", "modes at s (4)", "dot products", "whole RHS")
    for part, name in enumerate(names):
        fn = make(part)
        fn(10, y, dy, kern.data, kern.work)
        best = np.inf
        for _ in range(5):
            c0 = time.process_time()
            fn(reps, y, dy, kern.data, kern.work)
            best = min(best, time.process_time() - c0)
        print(f"{name:16s} {best / reps * 1e9:7.1f} ns")
    return 0


if __name__ == "__main__":
    sys.exit(main())
