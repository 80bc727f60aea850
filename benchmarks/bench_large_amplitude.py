"""Benchmark: cost of one compiled right-hand side, large_amplitude / lagrangian (issue #15).

Both kernels on the same system (m = 1, cart at rest at s = 0.8, a random state of tip
amplitude ~0.1), in a tight compiled loop over ``model.rhs_call`` at n = 4 and 16 modes, in the
same run. Microseconds per call, minimum of 5 repetitions (CPU time). Then the large-amplitude
call broken down into its parts, each timed alone in the same kind of loop: the frame (modes at
s(t), motion, gains: shared with the Lagrangian kernel), the beam terms (``exact.beam_terms``:
``M_u``, ``h``, ``c grad V_4``), the mass's kinematics (``exact.kinematics``, with the closed
form ``A(s)`` of ``exact.slope_gram``) and the Cholesky factorisation of ``I + M_u`` alone;
what the whole call costs beyond their sum is the assembly, the allocation of the scratch
arrays (one, carved into views) and the calls.

    .venv/bin/python benchmarks/bench_large_amplitude.py
"""

from __future__ import annotations

import time

import numba
import numpy as np

import beamcart as bc
from beamcart.model.exact import beam_terms, kinematics, scratch_size
from beamcart.model.kernel import N_PAR, _cholesky_solve, frame_arrays, make_kernel, rhs_call


@numba.njit
def _loop(reps, y, dy, data, work):
    par, stiff, k, bb, bc_, _tip, mb, mc, gb, gc = data
    M, fw, ph, ev, gv = work
    acc = 0.0
    for r in range(reps):
        y[0] = 1e-3 * (r % 7)  # defeat hoisting
        rhs_call(0.01 * r, y, dy, par, stiff, k, bb, bc_, mb, mc, gb, gc, M, fw, ph, ev, gv, True)
        acc += dy[-1]
    return acc


@numba.njit
def _loop_frame(reps, y, dy, data, work):
    par, _stiff, k, bb, bc_, _tip, mb, mc, gb, gc = data
    _M, _fw, ph, ev, gv = work
    acc = 0.0
    for r in range(reps):
        y[2] = 1e-3 * (r % 7)
        out = frame_arrays(0.01 * r, y, par, k, bb, bc_, mb, mc, gb, gc, ph, ev, gv)
        acc += out[2] + ph[0, 0]
    return acc


@numba.njit
def _loop_beam(reps, y, dy, data, work):
    par, stiff, _k, _bb, _bc, _tip, _mb, _mc, _gb, _gc = data
    n = stiff.size
    o = N_PAR + 5 * n
    Mb = np.empty((n, n))
    hb = np.empty(n)
    gb = np.empty(n)
    buf = np.empty(scratch_size(par, o, n))
    acc = 0.0
    for r in range(reps):
        y[2] = 1e-3 * (r % 7)
        tu, _v4 = beam_terms(y, par, o, n, Mb, hb, gb, buf)
        acc += tu + hb[0] + gb[0]
    return acc


@numba.njit
def _loop_kinematics(reps, y, dy, data, work):
    par, stiff, k, _bb, _bc, _tip, _mb, _mc, _gb, _gc = data
    _M, _fw, ph, _ev, _gv = work
    n = stiff.size
    o = N_PAR + 5 * n
    J = np.empty((2, n + 2))
    A = np.empty((n, n))
    f3 = np.empty(n)
    acc = 0.0
    for r in range(reps):
        y[0] = 1e-3 * (r % 7)
        kin = kinematics(y, par, k, ph, o, N_PAR, 0.8, 0.0, 0.0, 0.01, 0.01, 0.01, 0.01, J, A, f3)
        acc += kin[2] + J[0, 3]
    return acc


@numba.njit
def _loop_cholesky(reps, y, dy, data, work):
    n = data[1].size
    a0 = np.eye(n) + 0.1  # I + a positive semidefinite rank-one part, as I + M_u
    M = np.empty((n, n))
    f = np.empty(n)
    acc = 0.0
    for r in range(reps):
        for i in range(n):
            f[i] = 1.0 + r % 3
            for j in range(i + 1):
                M[i, j] = a0[i, j]
        _cholesky_solve(M, f)
        acc += f[0]
    return acc


def per_call(formulation: str, n: int, reps: int, loop=_loop) -> float:
    """Microseconds per call of ``loop`` (minimum of 5 CPU-time repetitions)."""
    system = bc.System(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=n, formulation=formulation)
    kern = make_kernel(system, bc.Stationary(s=0.8))
    rng = np.random.default_rng(1)
    y = rng.normal(scale=0.01, size=kern.n_state)
    dy = np.empty_like(y)
    loop(2, y, dy, kern.data, kern.work)  # compile
    best = np.inf
    for _ in range(5):
        t0 = time.process_time()
        loop(reps, y, dy, kern.data, kern.work)
        best = min(best, time.process_time() - t0)
    return 1e6 * best / reps


def main() -> None:
    """Print the per-call costs, their ratio and the breakdown at n = 4 and 16."""
    print("n  lagrangian_us  large_amplitude_us  ratio")
    cases = ((4, 200_000), (16, 20_000))
    for n, reps in cases:
        lag = per_call("lagrangian", n, reps)
        la = per_call("large_amplitude", n, reps)
        print(f"{n:<2} {lag:13.3f} {la:19.3f} {la / lag:6.1f}")
    parts = {
        "frame": _loop_frame,
        "beam_terms": _loop_beam,
        "kinematics": _loop_kinematics,
        "cholesky": _loop_cholesky,
    }
    print("large_amplitude breakdown, us per call:")
    print("n  " + "  ".join(f"{p:>10}" for p in parts) + "  rest_of_call")
    for n, reps in cases:
        t = {p: per_call("large_amplitude", n, reps, loop) for p, loop in parts.items()}
        whole = per_call("large_amplitude", n, reps)
        rest = whole - sum(t.values())
        print(f"{n:<2} " + "  ".join(f"{v:10.3f}" for v in t.values()) + f"  {rest:12.3f}")


if __name__ == "__main__":
    main()
