"""Embedded Runge-Kutta pairs as data, and the compiled adaptive loop (thesis sec. 1.4.2).

Two pairs are offered:

* ``RKF45`` -- the textbook Runge-Kutta-Fehlberg 4(5) pair (Fehlberg 1969; e.g. Burden & Faires,
  *Numerical Analysis*, sec. 5.5): the 4th-order solution is propagated and the 5th-order one only
  estimates the error (no local extrapolation). Dense output: cubic Hermite.
* ``DOP853`` -- Dormand-Prince 8(5,3) (Hairer, Norsett & Wanner, *Solving ODEs I*, II.10), with
  its 7th-order dense output. The coefficients are SciPy's (``scipy.integrate._ivp``).

Step-size control is SciPy's ``RungeKutta`` controller, reproduced exactly in the compiled loop
(:func:`_rk_run`): RMS error norm with scale ``atol + rtol max(|y_n|, |y_n+1|)``, factor
``0.9 err^(-1/(q+1))`` clipped to ``[0.2, 10]``, no growth right after a rejection, SciPy's
initial-step heuristic and ``min_step = 10 ulp(t)``. Both backends therefore take the same step
sequence up to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction as Fr
from functools import cache

import numpy as np
from numba import njit
from scipy.integrate._ivp import dop853_coefficients as _dop
from scipy.integrate._ivp.rk import RungeKutta

from .model import STATUS_OK, _rhs_into

__all__ = ["DOP853", "METHODS", "RKF45", "Tableau"]


@dataclass(frozen=True, eq=False)
class Tableau:
    """An explicit embedded Runge-Kutta pair.

    Attributes
    ----------
    name : str
    c, A, b : numpy.ndarray
        Butcher coefficients of the propagated solution (``A`` strictly lower triangular).
    b_err : numpy.ndarray
        Weights of the embedded solution used only for the error estimate.
    order : int
        Order of the propagated solution.
    error_order : int
        ``q`` in the step-size exponent ``-1/(q+1)`` (order of the error estimate).
    """

    name: str
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    b_err: np.ndarray
    order: int
    error_order: int

    def __post_init__(self) -> None:
        s = self.b.size
        if self.A.shape != (s, s) or self.c.size != s or self.b_err.size != s:
            raise ValueError(f"{self.name}: inconsistent tableau shapes")
        if np.any(np.triu(self.A) != 0):
            raise ValueError(f"{self.name}: A must be strictly lower triangular (explicit method)")
        if not np.allclose(self.A.sum(axis=1), self.c, atol=1e-14):
            raise ValueError(f"{self.name}: row sums of A must equal c")

    @property
    def stages(self) -> int:
        return int(self.b.size)

    def order_residuals(self, weights: np.ndarray, max_order: int) -> dict[int, float]:
        """Largest ``|b . Phi(t) - 1/gamma(t)|`` over rooted trees ``t`` of each order."""
        return {
            p: max(
                abs(float(weights @ phi) - 1.0 / gam)
                for phi, gam in (_elementary(tree, self.A) for tree in _trees(p))
            )
            for p in range(1, max_order + 1)
        }


@cache
def _trees(order: int) -> tuple[tuple, ...]:
    """All rooted trees with ``order`` nodes, as sorted tuples of child subtrees."""
    if order == 1:
        return ((),)
    out: set[tuple] = set()

    def forests(n: int, max_tree: tuple | None) -> list[tuple]:
        # multisets of trees with n nodes in total, children sorted descending by repr
        if n == 0:
            return [()]
        res = []
        for size in range(1, n + 1):
            for t in _trees(size):
                key = (size, t)
                if max_tree is not None and key > max_tree:
                    continue
                for rest in forests(n - size, key):
                    res.append((t, *rest))
        return res

    for f in forests(order - 1, None):
        out.add(tuple(sorted(f, key=repr)))
    return tuple(sorted(out, key=repr))


def _elementary(tree: tuple, A: np.ndarray) -> tuple[np.ndarray, float]:
    """Elementary weight vector Phi (before the final b-product) and density gamma."""
    phi = np.ones(A.shape[0])
    size = 1
    gamma = 1.0
    for child in tree:
        cphi, cgam = _elementary(child, A)
        phi = phi * (A @ cphi)
        csize = _size(child)
        size += csize
        gamma *= cgam
    return phi, gamma * size


def _size(tree: tuple) -> int:
    return 1 + sum(_size(c) for c in tree)


def _fehlberg() -> Tableau:
    c: list[Fr | int] = [0, Fr(1, 4), Fr(3, 8), Fr(12, 13), 1, Fr(1, 2)]
    A: list[list[Fr | int]] = [
        [],
        [Fr(1, 4)],
        [Fr(3, 32), Fr(9, 32)],
        [Fr(1932, 2197), Fr(-7200, 2197), Fr(7296, 2197)],
        [Fr(439, 216), -8, Fr(3680, 513), Fr(-845, 4104)],
        [Fr(-8, 27), 2, Fr(-3544, 2565), Fr(1859, 4104), Fr(-11, 40)],
    ]
    b4 = [Fr(25, 216), 0, Fr(1408, 2565), Fr(2197, 4104), Fr(-1, 5), 0]
    b5 = [Fr(16, 135), 0, Fr(6656, 12825), Fr(28561, 56430), Fr(-9, 50), Fr(2, 55)]
    Am = np.zeros((6, 6))
    for i, row in enumerate(A):
        Am[i, : len(row)] = [float(x) for x in row]
    return Tableau(
        "RKF45",
        np.array([float(x) for x in c]),
        Am,
        np.array([float(x) for x in b4]),
        np.array([float(x) for x in b5]),
        order=4,
        error_order=4,
    )


def _dormand_prince_853() -> Tableau:
    s = _dop.N_STAGES
    # the 5th-order embedded weights: b - E5 (SciPy stores the difference)
    return Tableau(
        "DOP853",
        _dop.C[:s].copy(),
        _dop.A[:s, :s].copy(),
        _dop.B.copy(),
        _dop.B - _dop.E5[:s],
        order=8,
        error_order=7,
    )


RKF45 = _fehlberg()
DOP853 = _dormand_prince_853()
#: Methods by name; ``"RK45"`` (Dormand-Prince 5(4)) is accepted by the SciPy backend only.
METHODS = ("DOP853", "RKF45", "RK45")


class SciPyRKF45(RungeKutta):
    """The Fehlberg 4(5) pair as a ``scipy.integrate.solve_ivp`` method (cubic Hermite dense)."""

    order = 4
    error_estimator_order = 4
    n_stages = 6
    C = RKF45.c
    A = RKF45.A
    B = RKF45.b
    E = np.append(RKF45.b - RKF45.b_err, 0.0)
    # cubic Hermite through y_old, f_old, y_new, f_new; columns multiply x, x^2, x^3
    P = np.zeros((7, 3))
    P[:6, 1] = 3.0 * RKF45.b
    P[:6, 2] = -2.0 * RKF45.b
    P[0] += [1.0, -2.0, 1.0]
    P[6] += [0.0, -1.0, 1.0]


def scipy_method(name: str) -> str | type:
    """The ``method`` argument of ``solve_ivp`` for a beamcart method name."""
    if name == "RKF45":
        return SciPyRKF45
    if name in ("DOP853", "RK45"):
        return name
    raise ValueError(f"method = {name!r} is not one of {', '.join(METHODS)}")


# ----------------------------------------------------------------------------- compiled loop

# result codes of _rk_run
RUN_PAUSED = 0  # passed t_pause; call again to continue
RUN_DONE = 1
RUN_STEP_TOO_SMALL = -1
RUN_NONFINITE = -2
RUN_SINGULAR = -3
RUN_DIVERGED = -4
RUN_MAX_STEPS = -5

METHOD_IDS = {"DOP853": 0, "RKF45": 1}

_D853 = np.ascontiguousarray(_dop.D, dtype=float)  # (4, 16) dense-output coefficients
_A_EXT = np.ascontiguousarray(_dop.A, dtype=float)  # (16, 16) incl. the 3 extra stages
_C_EXT = np.ascontiguousarray(_dop.C, dtype=float)
_E3 = np.ascontiguousarray(_dop.E3, dtype=float)
_E5 = np.ascontiguousarray(_dop.E5, dtype=float)
_E_RKF = np.ascontiguousarray(np.append(RKF45.b - RKF45.b_err, 0.0))


def tableau_arrays(method: str) -> tuple[np.ndarray, ...]:
    """Arrays the compiled loop takes for ``method``: A, B, C (extended), E, E3, E5, D."""
    if method == "DOP853":
        return (_A_EXT, DOP853.b, _C_EXT, _E5, _E3, _E5, _D853)
    if method == "RKF45":
        A = np.zeros((7, 7))
        A[:6, :6] = RKF45.A
        C = np.append(RKF45.c, 1.0)
        return (A, RKF45.b.copy(), C, _E_RKF, _E_RKF, _E_RKF, np.zeros((1, 1)))
    raise ValueError(f"method = {method!r} is not available in the fast backend (DOP853, RKF45)")


@njit(cache=True)
def _initial_step(t0, y0, f0, t_bound, max_step, q, rtol, atol, y1, f1, args, work) -> float:
    """SciPy's ``select_initial_step`` (Hairer's heuristic), same arithmetic."""
    par, k, mb, mc, gb, gc = args
    wM, wf, wph, wev, wgv = work
    n = y0.size
    interval = abs(t_bound - t0)
    if interval == 0.0:
        return 0.0
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d0 += (y0[i] / sc) ** 2
        d1 += (f0[i] / sc) ** 2
    d0 = math.sqrt(d0 / n)
    d1 = math.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    for i in range(n):
        y1[i] = y0[i] + h0 * f0[i]
    _rhs_into(t0 + h0, y1, f1, par, k, mb, mc, gb, gc, wM, wf, wph, wev, wgv)
    d2 = 0.0
    for i in range(n):
        sc = atol + abs(y0[i]) * rtol
        d2 += ((f1[i] - f0[i]) / sc) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (q + 1))
    return min(100.0 * h0, h1, interval, max_step)


@njit(cache=True)
def _rk_run(
    method_id,
    A,
    B,
    C,
    E,
    E3,
    E5,
    D,
    state,
    y,
    f,
    t_bound,
    t_pause,
    rtol,
    atol,
    max_step,
    t_out,
    y_out,
    counters,
    args,
    work,
    K,
    ytmp,
    ynew,
    fnew,
    scale,
    Fw,
    h_floor,
    y_limit,
    max_steps,
):
    """Advance the solution from ``state[0]`` with step ``state[1]`` (0 = choose one).

    Stops after the first accepted step that passes ``t_pause`` (returns ``RUN_PAUSED``), at
    ``t_bound`` (``RUN_DONE``) or on failure (negative codes). Samples at the times ``t_out``
    are written into ``y_out`` as they are passed; ``counters = [next sample, steps, rhs
    evaluations, rejected steps]``. ``y``, ``f`` and ``state`` hold the solution to resume from.

    Guards beyond SciPy's: the step may not fall below ``h_floor`` (besides 10 ulp of t), a state
    component above ``y_limit`` stops the run as diverged, and so do ``max_steps`` steps.
    """
    par, k, mb, mc, gb, gc = args
    wM, wf, wph, wev, wgv = work
    n = y.size
    n_stages = B.size
    q = 7 if method_id == 0 else 4
    err_exp = -1.0 / (q + 1)
    t = state[0]
    h_abs = state[1]
    if h_abs <= 0.0:
        h_abs = _initial_step(t, y, f, t_bound, max_step, q, rtol, atol, ytmp, fnew, args, work)
        counters[2] += 1
    while True:
        if t >= t_bound:
            state[0] = t
            state[1] = h_abs
            return RUN_DONE
        min_step = max(10.0 * abs(np.nextafter(t, np.inf) - t), h_floor)
        if counters[1] >= max_steps:
            state[0] = t
            state[1] = h_abs
            return RUN_MAX_STEPS
        h_abs = min(h_abs, max_step)
        h_abs = max(h_abs, min_step)
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        while not accepted:
            if h_abs < min_step:
                state[0] = t
                state[1] = h_abs
                return RUN_STEP_TOO_SMALL
            t_new = t + h_abs
            if t_new > t_bound:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            # stages
            for i in range(n):
                K[0, i] = f[i]
            for s in range(1, n_stages):
                for i in range(n):
                    acc = 0.0
                    for j in range(s):
                        acc += A[s, j] * K[j, i]
                    ytmp[i] = y[i] + h * acc
                st = _rhs_into(
                    t + C[s] * h, ytmp, K[s], par, k, mb, mc, gb, gc, wM, wf, wph, wev, wgv
                )
                if st != STATUS_OK:
                    state[0] = t
                    state[1] = h_abs
                    return RUN_SINGULAR
            for i in range(n):
                acc = 0.0
                for j in range(n_stages):
                    acc += B[j] * K[j, i]
                ynew[i] = y[i] + h * acc
            st = _rhs_into(t_new, ynew, fnew, par, k, mb, mc, gb, gc, wM, wf, wph, wev, wgv)
            counters[2] += n_stages
            if st != STATUS_OK:
                state[0] = t
                state[1] = h_abs
                return RUN_SINGULAR
            for i in range(n):
                K[n_stages, i] = fnew[i]
            finite = True
            for i in range(n):
                if not (math.isfinite(ynew[i]) and math.isfinite(fnew[i])):
                    finite = False
                scale[i] = atol + max(abs(y[i]), abs(ynew[i])) * rtol
            if not finite:
                err = np.inf
            elif method_id == 0:  # DOP853's combined 5th/3rd-order estimate
                e5 = 0.0
                e3 = 0.0
                for i in range(n):
                    a5 = 0.0
                    a3 = 0.0
                    for j in range(n_stages + 1):
                        a5 += E5[j] * K[j, i]
                        a3 += E3[j] * K[j, i]
                    e5 += (a5 / scale[i]) ** 2
                    e3 += (a3 / scale[i]) ** 2
                if e5 == 0.0 and e3 == 0.0:
                    err = 0.0
                else:
                    err = h_abs * e5 / math.sqrt((e5 + 0.01 * e3) * n)
            else:
                e = 0.0
                for i in range(n):
                    a = 0.0
                    for j in range(n_stages + 1):
                        a += E[j] * K[j, i]
                    e += (h * a / scale[i]) ** 2
                err = math.sqrt(e / n)
            if err < 1.0:
                factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err**err_exp)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                if not math.isfinite(err):
                    if h_abs <= min_step * 1.0000001:
                        state[0] = t
                        state[1] = h_abs
                        return RUN_NONFINITE
                    h_abs *= 0.2
                else:
                    h_abs *= max(0.2, 0.9 * err**err_exp)
                rejected = True
                counters[3] += 1
        # dense output for the samples inside (t, t_new]
        i_out = counters[0]
        if i_out < t_out.size and t_out[i_out] <= t_new:
            if method_id == 0:
                for s in range(n_stages + 1, 16):
                    for i in range(n):
                        acc = 0.0
                        for j in range(s):
                            acc += A[s, j] * K[j, i]
                        ytmp[i] = y[i] + h * acc
                    _rhs_into(
                        t + C[s] * h, ytmp, K[s], par, k, mb, mc, gb, gc, wM, wf, wph, wev, wgv
                    )
                counters[2] += 3
                for i in range(n):  # interpolant coefficients, once per step
                    dy = ynew[i] - y[i]
                    Fw[0, i] = dy
                    Fw[1, i] = h * K[0, i] - dy
                    Fw[2, i] = 2.0 * dy - h * (fnew[i] + K[0, i])
                    for r in range(4):
                        acc = 0.0
                        for j in range(16):
                            acc += D[r, j] * K[j, i]
                        Fw[3 + r, i] = h * acc
            while i_out < t_out.size and t_out[i_out] <= t_new:
                x = (t_out[i_out] - t) / h
                for i in range(n):
                    if method_id == 0:
                        # SciPy's nested evaluation over reversed F, alternating x and 1 - x
                        v = 0.0
                        for r in range(6, -1, -1):
                            v += Fw[r, i]
                            if (6 - r) % 2 == 0:
                                v *= x
                            else:
                                v *= 1.0 - x
                        y_out[i_out, i] = y[i] + v
                    else:  # cubic Hermite
                        h00 = (1.0 + 2.0 * x) * (1.0 - x) ** 2
                        h10 = x * (1.0 - x) ** 2
                        h01 = x * x * (3.0 - 2.0 * x)
                        h11 = x * x * (x - 1.0)
                        y_out[i_out, i] = (
                            h00 * y[i] + h10 * h * K[0, i] + h01 * ynew[i] + h11 * h * fnew[i]
                        )
                i_out += 1
            counters[0] = i_out
        t = t_new
        big = False
        for i in range(n):
            y[i] = ynew[i]
            f[i] = fnew[i]
            if abs(ynew[i]) > y_limit:
                big = True
        counters[1] += 1
        if big:
            state[0] = t
            state[1] = h_abs
            return RUN_DIVERGED
        if t >= t_pause and t < t_bound:
            state[0] = t
            state[1] = h_abs
            return RUN_PAUSED
