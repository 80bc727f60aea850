"""Equations of motion, assembled online at x = s(t) (thesis eqs. 2.30-2.32, 3.7-3.9).

State ``y = (p, q, alpha_1..alpha_n, p', q', alpha_1'..alpha_n')``; the equations are written
``M(x, t) x'' = f(x, x', t)`` with ``x = (p, q, alpha)`` and the p, q rows multiplied by ``m``
so that ``M`` is symmetric:

    M = [[ m,        0,      m th phi^T      ],
         [ 0,        m,      m phi^T         ],
         [ m th phi, m phi,  I + m phi phi^T ]]

with ``phi = phi(s)``, ``th = phi'(s).alpha`` (slope under the cart), ``vt = phi(s).alpha'``,
``a1 = phi'(s).alpha'``, ``c2 = phi''(s).alpha``. With effective stiffnesses
``wp2 = omega_p^2 - K_p(t)``, ``wq2 = omega_q^2 - K_q(t)``:

    f_p = -m [ s'' + s' a1 th + vt (s' c2 + a1) + wp2 (p - p_e) + K_dp p' ]            (3.7)
    f_q = -m [ s' a1 + wq2 (q - q_e) + K_dq q' ]                                        (3.8)
    f_i = -k_i^4 alpha_i - m phi_i [ s'' th + s'(s' + p') c2 + (2 s' + p') a1 ]         (3.9)
          - L m phi_i'(s) [ s'(s' + p') th - p' vt + s' q' ]

``L = 1`` for the ``"lagrangian"`` formulation (the Lagrange equations of (2.11) after Galerkin
substitution; checked against SymPy in ``tests/test_model.py``) and ``L = 0`` for ``"thesis"``
(the printed equations, which drop the variation of the mass kinetic energy with respect to the
slope v'). ``M`` is the same for both. Its Schur complement ``I - m th^2 phi phi^T`` shows that it
stays positive definite only while ``m th^2 |phi|^2 < 1``: a limit of the small-slope kinetic
energy (2.11), reported as an error if a state ever reaches it.

The mechanical energy (beam + mass, relative to the cart, passive springs only) is

    E = 1/2 |alpha'|^2 + 1/2 sum k_i^4 alpha_i^2
        + 1/2 m (p'^2 + q'^2 + vt^2 + 2 th vt p' + 2 vt q')
        + 1/2 m omega_p^2 (p - p_e)^2 + 1/2 m omega_q^2 (q - q_e)^2,

i.e. T + V of (2.11) with the terms carried by the prescribed cart speed (1/2 m s'^2, m s' p',
m s' vt th) left out. It is conserved by the Lagrangian formulation when the cart rests and no
gains act; otherwise ``dE/dt = P_drive + P_control`` (:func:`_power`), where the drive keeping the
cart on its profile supplies ``P_drive = -s' dT_m/ds - m s'' (p' + vt th)`` and the feedback
supplies ``P_control = m (K_p (p - p_e) - K_dp p') p' + m (K_q (q - q_e) - K_dq q') q'``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .basis import _mode_at, _mode_consts, _mode_eval, cantilever
from .motion import Motion, _pp_eval
from .params import System

__all__ = ["Kernel", "make_kernel"]

# layout of the float parameter vector handed to the compiled kernels: 8 scalars, then the
# constants (e^{-k}, sigma, a, den) of each mode (basis._mode_consts), 4 per mode
P_M, P_WP2, P_WQ2, P_PE, P_QE, P_LAGR, P_KDP, P_KDQ = range(8)
N_PAR = 8

STATUS_OK = 0
STATUS_SINGULAR = 1  # mass matrix lost positive definiteness


@njit(cache=True)
def _cholesky_solve(a: np.ndarray, b: np.ndarray) -> int:
    """Solve ``a x = b`` in place (``b`` <- x) for symmetric positive definite ``a``.

    ``a`` is overwritten by its Cholesky factor. Returns 1 if ``a`` is not positive definite.
    """
    n = b.size
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        if not d > 0.0:
            return STATUS_SINGULAR
        d = np.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / d
    for i in range(n):  # forward: L z = b
        s = b[i]
        for k in range(i):
            s -= a[i, k] * b[k]
        b[i] = s / a[i, i]
    for i in range(n - 1, -1, -1):  # backward: L^T x = z
        s = b[i]
        for k in range(i + 1, n):
            s -= a[k, i] * b[k]
        b[i] = s / a[i, i]
    return STATUS_OK


@njit(cache=True)
def _frame(t, y, par, k, mb, mc, gb, gc, ph, ev, gv):
    """Fill mode values at s(t) (``ph``), motion (``ev``) and gains (``gv``) at time ``t``.

    Returns the scalars ``(s', s'', K_p, K_q, th, vt, a1, c2)``.
    """
    n = k.size
    _pp_eval(mb, mc, t, ev)
    _pp_eval(gb, gc, t, gv)
    s = ev[0, 0]
    for i in range(n):
        c = N_PAR + 4 * i
        f0, f1, f2 = _mode_eval(k[i], par[c], par[c + 1], par[c + 2], par[c + 3], s)
        ph[0, i] = f0
        ph[1, i] = f1
        ph[2, i] = f2
    th = 0.0
    vt = 0.0
    a1 = 0.0
    c2 = 0.0
    for i in range(n):
        al = y[2 + i]
        ald = y[n + 4 + i]
        th += ph[1, i] * al
        vt += ph[0, i] * ald
        a1 += ph[1, i] * ald
        c2 += ph[2, i] * al
    return ev[1, 0], ev[2, 0], gv[0, 0], gv[0, 1], th, vt, a1, c2


@njit(cache=True)
def _accel(t, y, par, k, mb, mc, gb, gc, M, f, ph, ev, gv) -> int:
    """Accelerations ``x''`` into ``f``; returns a status code (0 = ok)."""
    n = k.size
    m = par[P_M]
    sd, sdd, kp, kq, th, vt, a1, c2 = _frame(t, y, par, k, mb, mc, gb, gc, ph, ev, gv)
    p = y[0]
    q = y[1]
    pd = y[n + 2]
    qd = y[n + 3]
    wp2 = par[P_WP2] - kp
    wq2 = par[P_WQ2] - kq
    lagr = par[P_LAGR]
    # mass matrix (symmetric; lower triangle is what the Cholesky reads)
    M[0, 0] = m
    M[1, 0] = 0.0
    M[1, 1] = m
    for i in range(n):
        mphi = m * ph[0, i]
        M[2 + i, 0] = th * mphi
        M[2 + i, 1] = mphi
        for j in range(i + 1):
            M[2 + i, 2 + j] = mphi * ph[0, j]
        M[2 + i, 2 + i] += 1.0
    f[0] = -m * (sdd + sd * a1 * th + vt * (sd * c2 + a1) + wp2 * (p - par[P_PE]) + par[P_KDP] * pd)
    f[1] = -m * (sd * a1 + wq2 * (q - par[P_QE]) + par[P_KDQ] * qd)
    g0 = sdd * th + sd * (sd + pd) * c2 + (2.0 * sd + pd) * a1
    g1 = lagr * (sd * (sd + pd) * th - pd * vt + sd * qd)
    for i in range(n):
        ki2 = k[i] * k[i]
        f[2 + i] = -ki2 * ki2 * y[2 + i] - m * (ph[0, i] * g0 + ph[1, i] * g1)
    return _cholesky_solve(M, f)


@njit(cache=True)
def _rhs_into(t, y, dy, par, k, mb, mc, gb, gc, M, f, ph, ev, gv) -> int:
    """First-order right-hand side ``dy = (x', x'')``; returns the status of the solve."""
    nx = k.size + 2
    status = _accel(t, y, par, k, mb, mc, gb, gc, M, f, ph, ev, gv)
    for i in range(nx):
        dy[i] = y[nx + i]
        dy[nx + i] = f[i]
    return status


@njit(cache=True)
def _energy_parts(t, y, par, k, mb, mc, gb, gc, ph, ev, gv, out) -> None:
    """Energy split ``out = (beam, p, q, coupling)``; their sum is E (module docstring)."""
    n = k.size
    m = par[P_M]
    _sd, _sdd, _kp, _kq, th, vt, _a1, _c2 = _frame(t, y, par, k, mb, mc, gb, gc, ph, ev, gv)
    eb = 0.0
    for i in range(n):
        ki2 = k[i] * k[i]
        ald = y[n + 4 + i]
        eb += 0.5 * ald * ald + 0.5 * ki2 * ki2 * y[2 + i] * y[2 + i]
    pd = y[n + 2]
    qd = y[n + 3]
    dp = y[0] - par[P_PE]
    dq = y[1] - par[P_QE]
    out[0] = eb
    out[1] = 0.5 * m * (pd * pd + par[P_WP2] * dp * dp)
    out[2] = 0.5 * m * (qd * qd + par[P_WQ2] * dq * dq)
    out[3] = 0.5 * m * (vt * vt + 2.0 * th * vt * pd + 2.0 * vt * qd)


@njit(cache=True)
def _power(t, y, par, k, mb, mc, gb, gc, ph, ev, gv, out) -> None:
    """Power into E: ``out = (P_drive, P_control)`` (module docstring)."""
    n = k.size
    m = par[P_M]
    sd, sdd, kp, kq, th, vt, a1, c2 = _frame(t, y, par, k, mb, mc, gb, gc, ph, ev, gv)
    pd = y[n + 2]
    qd = y[n + 3]
    dtm_ds = m * ((sd + pd) * (a1 * th + vt * c2) + a1 * qd + vt * a1)
    out[0] = -sd * dtm_ds - m * sdd * (pd + vt * th)
    out[1] = (
        m * (kp * (y[0] - par[P_PE]) - par[P_KDP] * pd) * pd
        + m * (kq * (y[1] - par[P_QE]) - par[P_KDQ] * qd) * qd
    )


@njit(cache=True)
def _diagnostics(ts, ys, par, k, mb, mc, gb, gc):
    """Per sample: energy parts (4), powers (2), s, s', v(1), v(s), K_p, K_q."""
    n = k.size
    out = np.empty((ts.size, 12))
    ph = np.empty((3, n))
    ev = np.empty((3, 1))
    gv = np.empty((3, 2))
    tmp = np.empty(4)
    tip = np.empty(n)
    for i in range(n):
        tip[i] = _mode_at(k[i], 1.0)[0]
    for a in range(ts.size):
        y = ys[a]
        _energy_parts(ts[a], y, par, k, mb, mc, gb, gc, ph, ev, gv, tmp)
        out[a, 0:4] = tmp
        _power(ts[a], y, par, k, mb, mc, gb, gc, ph, ev, gv, tmp)
        out[a, 4:6] = tmp[:2]
        out[a, 6] = ev[0, 0]
        out[a, 7] = ev[1, 0]
        vtip = 0.0
        vcart = 0.0
        for i in range(n):
            vtip += tip[i] * y[2 + i]
            vcart += ph[0, i] * y[2 + i]
        out[a, 8] = vtip
        out[a, 9] = vcart
        out[a, 10] = gv[0, 0]
        out[a, 11] = gv[0, 1]
    return out


#: no gains: one constant piece with Kp = Kq = 0
_ZERO_BREAKS = np.array([0.0, 1.0])
_ZERO_COEFFS = np.zeros((1, 1, 2))


@dataclass(frozen=True, eq=False)
class Kernel:
    """The compiled model for one system, motion and gain schedule.

    Holds the flat arrays the compiled routines take, plus preallocated work space, so that a
    right-hand-side call allocates nothing but its result. Build it with :func:`make_kernel`.
    """

    par: np.ndarray
    k: np.ndarray
    mb: np.ndarray
    mc: np.ndarray
    gb: np.ndarray
    gc: np.ndarray
    work_M: np.ndarray
    work_f: np.ndarray
    work_ph: np.ndarray
    work_ev: np.ndarray
    work_gv: np.ndarray

    @property
    def n_modes(self) -> int:
        return int(self.k.size)

    @property
    def n_state(self) -> int:
        return 2 * (self.k.size + 2)

    def args(self) -> tuple[np.ndarray, ...]:
        """Positional arguments shared by every compiled routine after ``(t, y, ...)``."""
        return (self.par, self.k, self.mb, self.mc, self.gb, self.gc)

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """``dy/dt`` as a new array (the form ``scipy.integrate.solve_ivp`` calls).

        Raises
        ------
        FloatingPointError
            If the mass matrix is not positive definite at this state.
        """
        dy = np.empty_like(y)
        st = _rhs_into(  # type: ignore[call-arg]
            float(t),
            y,
            dy,
            *self.args(),
            self.work_M,
            self.work_f,
            self.work_ph,
            self.work_ev,
            self.work_gv,
        )
        if st != STATUS_OK:
            raise FloatingPointError(
                f"mass matrix not positive definite at t = {t:.6g} (slope under the cart too "
                "large for the small-slope model, m th^2 |phi|^2 >= 1)"
            )
        return dy

    def accelerations(self, t: float, y: np.ndarray) -> np.ndarray:
        """``x'' = (p'', q'', alpha'')`` at one state."""
        return self.rhs(t, y)[self.k.size + 2 :]

    def mass_matrix(self, t: float, y: np.ndarray) -> np.ndarray:
        """The full symmetric ``M(x, t)`` (for checks and the linear analysis)."""
        n = self.k.size
        _, _, _, _, th, _, _, _ = _frame(
            float(t),
            y,
            self.par,
            self.k,
            self.mb,
            self.mc,
            self.gb,
            self.gc,
            self.work_ph,
            self.work_ev,
            self.work_gv,
        )
        phi = self.work_ph[0].copy()
        m = self.par[P_M]
        M = np.zeros((n + 2, n + 2))
        M[0, 0] = M[1, 1] = m
        M[2:, 0] = M[0, 2:] = m * th * phi
        M[2:, 1] = M[1, 2:] = m * phi
        M[2:, 2:] = np.eye(n) + m * np.outer(phi, phi)
        return M

    def diagnostics(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Columns: E_beam, E_p, E_q, E_coupling, P_drive, P_control, s, s', v(1), v(s), Kp, Kq."""
        return _diagnostics(
            np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(y, dtype=float), *self.args()
        )


def make_kernel(
    system: System,
    motion: Motion,
    gains: tuple[np.ndarray, np.ndarray] | None = None,
    kdp: float = 0.0,
    kdq: float = 0.0,
) -> Kernel:
    """Pack ``system``, ``motion`` and an optional gain schedule into a :class:`Kernel`.

    ``gains`` is ``(breaks, coeffs)`` of a two-channel piecewise polynomial ``(K_p, K_q)(t)``
    in the layout of :mod:`beamcart.motion`; ``kdp``, ``kdq`` are the velocity gains.
    """
    basis = cantilever(system.n_modes)
    par = np.zeros(N_PAR + 4 * basis.n)
    for i, ki in enumerate(basis.k):
        par[N_PAR + 4 * i : N_PAR + 4 * i + 4] = _mode_consts(float(ki))
    par[P_M] = system.m
    par[P_WP2] = system.omega_p**2
    par[P_WQ2] = system.omega_q**2
    par[P_PE] = system.p_e
    par[P_QE] = system.q_e
    par[P_LAGR] = 1.0 if system.formulation == "lagrangian" else 0.0
    par[P_KDP] = kdp
    par[P_KDQ] = kdq
    gb, gc = (_ZERO_BREAKS, _ZERO_COEFFS) if gains is None else gains
    n = basis.n
    return Kernel(
        par=par,
        k=basis.k.copy(),
        mb=motion.breaks,
        mc=motion.coeffs,
        gb=np.ascontiguousarray(gb, dtype=float),
        gc=np.ascontiguousarray(gc, dtype=float),
        work_M=np.zeros((n + 2, n + 2)),
        work_f=np.zeros(n + 2),
        work_ph=np.zeros((3, n)),
        work_ev=np.zeros((3, 1)),
        work_gv=np.zeros((3, 2)),
    )
