"""The compiled integration of the slow flow: Lawson RK4 (or classical RK4) steps.

:func:`sf_run` integrates the kept rows of the term table along the pieces of a traverse, the
coefficients interpolated from their grid inside; :func:`kernel_rows` is the kernel's view of
those rows (memoised). ``docs/slowflow.md``, "Cost", has what the kernel does and what it costs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...core.memo import Memo
from ...model.kernel import NO_REFCOUNT
from .table import N_RES, compiled_table

__all__ = ["kernel_rows", "sf_run"]


# The RK4 of the slow flow is compiled without reference counting (``model.NO_REFCOUNT``, as
# ``integrate.rk_run``): it allocates nothing, and its wrapper owns every array it touches. With
# reference counting every row view ``gam[gi]`` passed to the right-hand side cost an atomic
# increment and decrement (``docs/slowflow.md``, "Cost").
@njit(cache=True, inline="always", **NO_REFCOUNT)
def _sf_rhs(A, th, gam, gi, eq, i1, i2, ip, pv, dA, Z, E, P, new_theta):
    """``dA = sum_r gam[gi, r] A_f1 A_f2 e^{i d_r . theta}`` (conjugates as flagged).

    Branch-free gathers (:func:`kernel_rows`): ``Z = [A, conj(A), 1]`` and ``P = [e^{i pv_v .
    theta}, their conjugates, 1]``; row ``r`` multiplies ``Z[i1[r]] Z[i2[r]] P[ip[r]]`` (a
    linear row's ``i2`` and a phase-free row's ``ip`` point at the 1). ``P`` is recomputed
    from the powers ``E`` of each ``e^{i theta_j}`` when ``new_theta``.
    """
    nx = A.size
    nv = pv.shape[0]
    for k in range(nx):
        dA[k] = 0.0
        Z[k] = A[k]
        Z[nx + k] = np.conj(A[k])
    Z[2 * nx] = 1.0
    if new_theta:  # E[j, d + 3] = e^{i d theta_j}, |d| <= 3: one sine and cosine per mode
        for j in range(pv.shape[1]):
            e1 = math.cos(th[j]) + 1j * math.sin(th[j])
            E[j, 3] = 1.0
            for d in range(1, 4):
                E[j, 3 + d] = E[j, 2 + d] * e1
                E[j, 3 - d] = np.conj(E[j, 3 + d])
        for v in range(nv):
            x = E[0, pv[v, 0] + 3]
            for j in range(1, pv.shape[1]):
                x = x * E[j, pv[v, j] + 3]
            P[v] = x
            P[nv + v] = np.conj(x)
        P[2 * nv] = 1.0
    for r in range(eq.size):
        dA[eq[r]] += gam[gi, r] * (Z[i1[r]] * Z[i2[r]] * P[ip[r]])


@njit(cache=True, inline="always", **NO_REFCOUNT)
def _sf_coefs(t, tc, lo, top, i, gc, lc, omc, p, W, LW, OW):
    """Interpolate the coefficient grid at ``t`` into row ``p`` of ``W``, ``LW``, ``OW``.

    ``i`` is the interval found for the previous (earlier) time; returns the one of ``t``:
    the last ``tc[i] <= t`` in ``[lo, top]`` (the piece of the motion ``t`` lies in).
    """
    while i < top and tc[i + 1] <= t:
        i += 1
    d = tc[i + 1] - tc[i]
    w = (t - tc[i]) / (d if d > 1e-300 else 1e-300)
    w = min(max(w, 0.0), 1.0)
    for c in range(gc.shape[1]):
        W[p, c] = (1.0 - w) * gc[i, c] + w * gc[i + 1, c]
    for c in range(lc.shape[1]):
        LW[p, c] = (1.0 - w) * lc[i, c] + w * lc[i + 1, c]
    for c in range(omc.shape[1]):
        OW[p, c] = (1.0 - w) * omc[i, c] + w * omc[i + 1, c]
    return i


@njit(cache=True, **NO_REFCOUNT)
def _sf_steps(
    A,
    gc,
    lc,
    omc,
    tc,
    c_lo,
    c_top,
    eq,
    i1,
    i2,
    ip,
    pv,
    seg_steps,
    seg_h,
    seg_t0,
    seg_t1,
    kick,
    tout,
    Aout,
    thout,
    omout,
    segout,
    th,
    k1,
    k2,
    k3,
    k4,
    At,
    tt,
    Z,
    E,
    P,
    X,
    W,
    LW,
    OW,
):
    """Lawson RK4 over the segments into ``tout``, ``Aout``, ``thout``, ``omout`` (no allocation).

    The coefficients are interpolated linearly from the grid ``tc`` (within each piece of the
    motion) at the node, midpoint and end of every step; at a piece's ends the times move
    inward by ``1e-9`` of its length (``s''`` is one-sided there). The resonant modes' own
    linear rates (``lc``: the diagonal rows, ``A_k' = lam_k A_k + ...``) are integrated exactly
    through the factors ``X[k] = exp(int lam_k)`` over the half and the whole step (Simpson's
    rule on the node, midpoint and end values); classical RK4 acts on the rest. With ``lam = 0``
    every factor is 1 and the step is classical RK4, bit for bit.
    """
    nx = A.size
    npm = lc.shape[1]
    nseg = seg_steps.size
    o = 0
    for j in range(nseg):
        h = seg_h[j]
        a = seg_t0[j]
        ns = seg_steps[j]
        eps = 1e-9 * (seg_t1[j] - a)
        lo = c_lo[j]
        top = c_top[j]
        if j > 0 and kick[j] != 0.0:  # jump of the quasi-static p offset: p is continuous
            A[0] += kick[j] * (math.cos(th[0]) - 1j * math.sin(th[0]))
        ci = _sf_coefs(a + eps, tc, lo, top, lo, gc, lc, omc, 2, W, LW, OW)
        for n in range(ns + 1):
            tout[o] = a + n * h
            segout[o] = j
            for i in range(nx):
                Aout[o, i] = A[i]
                thout[o, i] = th[i]
                omout[o, i] = OW[2, i]  # the end of the last step is this node
            o += 1
            if n == ns:
                break
            for c in range(W.shape[1]):  # the node: the previous step's end
                W[0, c] = W[2, c]
            for c in range(npm):
                LW[0, c] = LW[2, c]
            for c in range(nx):
                OW[0, c] = OW[2, c]
            ci = _sf_coefs(a + (h / 2.0) * (2 * n + 1), tc, lo, top, ci, gc, lc, omc, 1, W, LW, OW)
            t1 = a + (h / 2.0) * (2 * n + 2)
            if n + 1 == ns:
                t1 -= eps
            ci = _sf_coefs(t1, tc, lo, top, ci, gc, lc, omc, 2, W, LW, OW)
            # X[0]: exp over [t, t + h/2], X[2]: over [t + h/2, t + h], X[1]: over the step
            for k in range(npm):
                l0 = LW[0, k]
                lm = LW[1, k]
                l1 = LW[2, k]
                if l0 == 0.0 and lm == 0.0 and l1 == 0.0:
                    X[0, k] = 1.0
                    X[1, k] = 1.0
                    X[2, k] = 1.0
                else:
                    half = h / 24.0 * (5.0 * l0 + 8.0 * lm - l1)
                    rest = h / 24.0 * (-l0 + 8.0 * lm + 5.0 * l1)  # the two add up to Simpson's
                    X[0, k] = np.exp(half)
                    X[2, k] = np.exp(rest)
                    X[1, k] = X[0, k] * X[2, k]
            _sf_rhs(A, th, W, 0, eq, i1, i2, ip, pv, k1, Z, E, P, True)
            for i in range(nx):
                At[i] = X[0, i] * (A[i] + 0.5 * h * k1[i])
                tt[i] = th[i] + 0.5 * h * OW[0, i]
            _sf_rhs(At, tt, W, 1, eq, i1, i2, ip, pv, k2, Z, E, P, True)
            for i in range(nx):
                At[i] = X[0, i] * A[i] + 0.5 * h * k2[i]
            _sf_rhs(At, tt, W, 1, eq, i1, i2, ip, pv, k3, Z, E, P, False)
            for i in range(nx):
                At[i] = X[1, i] * A[i] + h * (X[2, i] * k3[i])
                tt[i] = th[i] + h * OW[2, i]
            _sf_rhs(At, tt, W, 2, eq, i1, i2, ip, pv, k4, Z, E, P, True)
            for i in range(nx):
                A[i] = X[1, i] * A[i] + h / 6.0 * (
                    X[1, i] * k1[i] + 2.0 * (X[2, i] * k2[i]) + 2.0 * (X[2, i] * k3[i]) + k4[i]
                )
                th[i] += h / 6.0 * (OW[0, i] + 4.0 * OW[1, i] + OW[2, i])


@njit(cache=True)
def sf_run(
    A0, gc, lc, omc, tc, c_lo, c_top, eq, i1, i2, ip, pv, seg_steps, seg_h, seg_t0, seg_t1, kick
):
    """Lawson RK4 over the segments (:func:`_sf_steps`); returns t, A, theta, Omega, piece.

    Allocates the outputs and the work arrays; :func:`_sf_steps` (no reference counting) steps.
    """
    nx = A0.size
    nn = 0
    for j in range(seg_steps.size):
        nn += seg_steps[j] + 1
    tout = np.empty(nn)
    Aout = np.empty((nn, nx), dtype=np.complex128)
    thout = np.empty((nn, nx))
    omout = np.empty((nn, nx))
    segout = np.empty(nn, dtype=np.int64)
    A = A0.copy()
    th = np.zeros(nx)
    k1 = np.empty(nx, dtype=np.complex128)
    k2 = np.empty(nx, dtype=np.complex128)
    k3 = np.empty(nx, dtype=np.complex128)
    k4 = np.empty(nx, dtype=np.complex128)
    At = np.empty(nx, dtype=np.complex128)
    tt = np.empty(nx)
    Z = np.empty(2 * nx + 1, dtype=np.complex128)
    E = np.empty((pv.shape[1], 7), dtype=np.complex128)
    P = np.empty(2 * pv.shape[0] + 1, dtype=np.complex128)
    X = np.ones((3, nx), dtype=np.complex128)  # the spectators' stay 1
    W = np.empty((3, gc.shape[1]), dtype=np.complex128)
    LW = np.empty((3, lc.shape[1]), dtype=np.complex128)
    OW = np.empty((3, nx))
    _sf_steps(
        A, gc, lc, omc, tc, c_lo, c_top, eq, i1, i2, ip, pv, seg_steps, seg_h, seg_t0, seg_t1,
        kick, tout, Aout, thout, omout, segout, th, k1, k2, k3, k4, At, tt, Z, E, P, X, W, LW, OW,
    )  # fmt: skip
    return tout, Aout, thout, omout, segout


_KERNEL_ROWS = Memo("slowflow.kernel_rows", 256)


def kernel_rows(rows: np.ndarray, nx: int, integrator: str) -> tuple[np.ndarray, ...]:
    """``own, quad, lin, eq, i1, i2, ip, pv``: the kernel's view of the table's ``rows`` (memo).

    ``own`` flags each resonant mode's own linear rate (its phase-free diagonal row), exact
    under ``"lawson"`` and left out of the RK4 stages; ``quad`` the quadratic rows, ``lin`` the
    other linear ones (with ``quad``, they bound the default step). The kernel's rows are those
    not ``own``, then the spectators' diagonal rows. ``i1``, ``i2`` index ``[A, conj(A), 1]``
    and ``ip`` indexes ``[e^{i pv . theta}, conjugates, 1]``, ``pv`` the distinct phase vectors
    up to sign (first nonzero entry positive), products of powers of each ``e^{i theta_j}``
    (:func:`_sf_rhs`).
    """
    key = (rows.tobytes(), nx, integrator)
    hit = _KERNEL_ROWS.get(key)
    if hit is None:
        tab = compiled_table()
        own = (
            (tab.f2[rows, 0] < 0)
            & (tab.f1[rows, 0] == tab.eq[rows])
            & (tab.f1[rows, 1] == 0)
            & ~np.any(tab.phase[rows] != 0, axis=1)
        )
        if integrator == "rk4":
            own[:] = False
        krows = rows[~own]
        if np.any(np.abs(tab.phase[krows]) > 3):
            raise RuntimeError("the term table has a phase with |d_j| > 3")
        spect = np.arange(N_RES, nx)
        eq = np.concatenate([tab.eq[krows], spect]).astype(np.int64)
        one = 2 * nx  # Z[2 nx] = 1
        i1 = np.concatenate([tab.f1[krows, 0] + nx * tab.f1[krows, 1], spect])
        f2 = tab.f2[krows]
        i2 = np.concatenate(
            [np.where(f2[:, 0] >= 0, f2[:, 0] + nx * f2[:, 1], one), 0 * spect + one]
        )
        vecs: list[tuple[int, ...]] = []
        sign = np.zeros(eq.size, dtype=np.int64)
        vi = np.zeros(eq.size, dtype=np.int64)
        for r, d in enumerate(tab.phase[krows]):  # phases only over the resonant modes
            nz = np.flatnonzero(d)
            if nz.size:
                sign[r] = 1 if d[nz[0]] > 0 else -1
                v = tuple(int(x) for x in sign[r] * d)
                if v not in vecs:
                    vecs.append(v)
                vi[r] = vecs.index(v)
        nv = len(vecs)
        ip = np.where(sign > 0, vi, np.where(sign < 0, nv + vi, 2 * nv))
        pv = np.array(vecs, dtype=np.int64).reshape(nv, N_RES)
        quad = tab.f2[rows, 0] >= 0
        lin = ~quad & ~own  # the own rates are exact: they do not bound the step
        hit = _KERNEL_ROWS.put(
            key, (own, quad, lin, eq, i1.astype(np.int64), i2.astype(np.int64), ip, pv)
        )
    return hit
