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
    f_i = -K_i alpha_i - m phi_i [ s'' th + s'(s' + p') c2 + (2 s' + p') a1 ]           (3.9)
          - L m phi_i'(s) [ s'(s' + p') th - p' vt + s' q' ]

``K_i = stiffness_scale * k_i^4`` is the modal stiffness of the basis
(:class:`beamcart.basis.ModeBasis`) and the velocity gains ``K_dp(t)``, ``K_dq(t)`` come with the
position gains from the controller. ``L = 1`` for the ``"lagrangian"`` formulation (the Lagrange
equations of (2.11) after Galerkin substitution; checked against SymPy in ``tests/test_model.py``)
and ``L = 0`` for ``"thesis"`` (the printed equations, which drop the variation of the mass
kinetic energy with respect to the slope v'). ``M`` is the same for both. Its Schur complement
``I - m th^2 phi phi^T`` shows that it stays positive definite only while ``m th^2 |phi|^2 < 1``: a
limit of the small-slope kinetic energy (2.11), reported as an error if a state ever reaches it.

The mechanical energy (beam + mass, relative to the cart, passive springs only) is

    E = 1/2 |alpha'|^2 + 1/2 sum K_i alpha_i^2
        + 1/2 m (p'^2 + q'^2 + vt^2 + 2 th vt p' + 2 vt q')
        + 1/2 m omega_p^2 (p - p_e)^2 + 1/2 m omega_q^2 (q - q_e)^2,

i.e. T + V of (2.11) with the terms carried by the prescribed cart speed (1/2 m s'^2, m s' p', m
s' vt th) left out. It is conserved by the Lagrangian formulation when the cart rests and no gains
act; otherwise ``dE/dt = P_drive + P_control`` (:func:`power_parts`), where the drive keeping the
cart on its profile supplies ``P_drive = -s' dT_m/ds - m s'' (p' + vt th)`` and the feedback
supplies ``P_control = m (K_p (p - p_e) - K_dp p') p' + m (K_q (q - q_e) - K_dq q') q'``.

**Load models** (``System.load``, ``System.gravity = g``; the weight acts towards negative v and
q). The state layout is the same for all three; for the last two p = q = 0 by construction.

* ``"spring_mass"``: the equations above, plus the potential ``m g (v(s) + q) + g int v dx``:
  ``f_q`` gains ``-m g``, the beam rows ``-g int phi_i dx - m g phi_i(s)`` (p feels no gravity:
  the mass sits at x = s for the beam, as in (2.11)).
* ``"rigid_mass"``: a point mass riding the beam at the prescribed ``x = s(t)``, with the exact
  kinetic energy ``m/2 (s'^2 + (d/dt v(s(t), t))^2)`` (no small-slope truncation, no spring):
  ``(I + m phi phi^T) alpha'' = -K alpha - G - m phi (s'' th + s'^2 c2 + 2 s' a1 + g)``, the
  classical moving-mass equation, solved by Sherman-Morrison (always positive definite).
* ``"force"``: a massless weight ``m g``: ``alpha'' = -K alpha - G - m g phi(s)``.

``G_i = g int phi_i dx`` is the beam's own weight. The energy adds the weight potentials
(``energy_beam`` gets ``G.alpha``; ``energy_q`` gets ``m g (v(s) + q)``); for the rigid mass
``energy_q = m/2 (d/dt v(s))^2 + m g v(s)``, for the force ``energy_q = m g v(s)``, their
``energy_p`` and ``energy_coupling`` are 0. The drive that keeps the load on its path supplies,
besides the spring-mass terms above, ``m g s' th`` (spring-mass) or ``F_c s' th`` (rigid mass,
force), ``F_c`` the contact force (:func:`contact_force_at_frame`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from .basis import Basis, ModeBasis, basis_for, mode_eval, mode_integrals, tabulate
from .exact import beam_terms, check_supported, kinematics, scratch_size, tables
from .motion import Motion
from .params import System
from .piecewise import pp_eval

__all__ = [
    "DIAG_COLUMNS",
    "EXACT_ARG",
    "GAIN_CHANNELS",
    "PAR_FIELDS",
    "Kernel",
    "KernelData",
    "Workspace",
    "make_kernel",
    "static_state",
]

#: Layout of the float parameter vector ``KernelData.par``: these scalars, then, for the
#: closed-form bases (clamped at x = 0: :data:`beamcart.basis.CLOSED_FORM`), the constants
#: ``(e^{-k}, sigma, a, den)`` of each mode (:meth:`beamcart.basis.Basis.constants`), 4 per mode.
#: After those, ``n`` more: the modal loads of the beam's own weight, ``gravity * int phi_i dx``;
#: for ``formulation = "large_amplitude"`` (``exact = 1``) then the tables of
#: :func:`beamcart.exact.tables` (layout :data:`beamcart.exact.EXACT_HEADER`).
PAR_FIELDS = (
    "m",
    "omega_p2",
    "omega_q2",
    "p_e",
    "q_e",
    "lagrangian",
    "analytic_basis",
    "load",
    "gravity",
    "exact",
)
P_M, P_WP2, P_WQ2, P_PE, P_QE, P_LAGR, P_ANALYTIC, P_LOAD, P_G, P_EXACT = range(len(PAR_FIELDS))
N_PAR = len(PAR_FIELDS)
#: Codes of :data:`beamcart.params.LOADS` in ``par[P_LOAD]``.
LOAD_CODES = {"spring_mass": 0.0, "rigid_mass": 1.0, "force": 2.0}
LOAD_SPRING, LOAD_RIGID, LOAD_FORCE = 0.0, 1.0, 2.0

#: Channels of the gain schedule the kernel evaluates at every call: position gains K_p, K_q
#: and velocity gains K_dp, K_dq (eqs. 3.7-3.8).
GAIN_CHANNELS = ("kp", "kq", "kdp", "kdq")
G_KP, G_KQ, G_KDP, G_KDQ = range(len(GAIN_CHANNELS))

#: Columns of :meth:`Kernel.diagnostics` (and ``Result.diag``), in order.
DIAG_COLUMNS = (
    "energy_beam",
    "energy_p",
    "energy_q",
    "energy_coupling",
    "power_drive",
    "power_control",
    "s",
    "sdot",
    "tip",
    "under_cart",
    "kp",
    "kq",
    "kdp",
    "kdq",
)
D_EB, D_EP, D_EQ, D_EC, D_PD, D_PC, D_S, D_SD, D_TIP, D_UNDER, D_KP, D_KQ, D_KDP, D_KDQ = range(
    len(DIAG_COLUMNS)
)
N_DIAG = len(DIAG_COLUMNS)

STATUS_OK = 0
STATUS_SINGULAR = 1  # mass matrix lost positive definiteness

#: numba options of the compiled routines that evaluate the right-hand side in a hot loop
#: (:func:`rhs_call`, :func:`beamcart.integrate.rk_run`): no reference counting (numba's
#: ``_nrt=False``). They allocate nothing (numba refuses to compile an allocation without it)
#: and their caller owns the arrays; with it, each array bound to an argument of an inlined
#: helper costs an atomic increment and decrement per call, which made the RHS 2.3-2.5x slower
#: (``docs/performance.md``, "Why numba's RHS was slower than C").
NO_REFCOUNT: dict[str, Any] = {"_nrt": False}

#: The last argument, ``exact``, of every compiled routine that can reach the large-amplitude
#: terms: ``None`` for a small-slope kernel, this value for a large-amplitude one
#: (:attr:`Kernel.exact`). numba prunes ``if exact is not None:`` at compile time when the
#: argument is None, so a small-slope run never compiles the large-amplitude code (issue #22:
#: ~5 s of a cold run's compile); the run-time test of ``par[P_EXACT]`` stays inside. Results
#: are the same bit for bit: only code that a small-slope run never executed is left out.
EXACT_ARG = True
#: Flags of the large-amplitude routines that allocate (:func:`_exact_parts` and its callers):
#: compiled with reference counts whoever calls them first. numba compiles a callee with its
#: caller's flags unless the callee states its own, so without this the first large-amplitude
#: compile from a :data:`NO_REFCOUNT` routine (the loop, ``rhs_call``, the diagnostics) fails
#: to type their allocation; it used to pass only because a small-slope run had compiled them
#: first, from a routine with reference counts.
WITH_REFCOUNT: dict[str, Any] = {"_nrt": True}


class KernelData(NamedTuple):
    """The read-only arrays every compiled routine takes (one system, motion, schedule, basis).

    Attributes
    ----------
    par : numpy.ndarray
        Scalars in the layout :data:`PAR_FIELDS`, then the closed-form mode constants.
    stiff : numpy.ndarray
        Modal stiffnesses ``K_i`` (``stiffness_scale * k_i^4`` for the clamped-free beam).
    k : numpy.ndarray
        Wavenumbers of the closed-form basis (unused by a tabulated basis).
    bb, bc : numpy.ndarray
        Breaks and coefficients of a tabulated basis (:class:`beamcart.basis.TabulatedBasis`).
    tip : numpy.ndarray
        ``phi_i(1)``.
    mb, mc : numpy.ndarray
        The motion s(t) as a piecewise polynomial (:mod:`beamcart.piecewise`).
    gb, gc : numpy.ndarray
        The gain schedule, channels :data:`GAIN_CHANNELS`.
    """

    par: np.ndarray
    stiff: np.ndarray
    k: np.ndarray
    bb: np.ndarray
    bc: np.ndarray
    tip: np.ndarray
    mb: np.ndarray
    mc: np.ndarray
    gb: np.ndarray
    gc: np.ndarray


class Workspace(NamedTuple):
    """Scratch arrays of the compiled right-hand side (no allocation per call).

    Attributes
    ----------
    M : numpy.ndarray
        Mass matrix / its Cholesky factor, ``(n + 2, n + 2)``; used only by the reference
        solve (:func:`accel_cholesky_arrays`).
    f : numpy.ndarray
        Right-hand side / accelerations, ``(n + 2,)``.
    ph : numpy.ndarray
        Modes, slopes and curvatures at s(t), ``(3, n)``.
    ev : numpy.ndarray
        s, s', s'' at t, ``(3, 1)``.
    gv : numpy.ndarray
        Gains and their derivatives at t, ``(3, 4)``.
    """

    M: np.ndarray
    f: np.ndarray
    ph: np.ndarray
    ev: np.ndarray
    gv: np.ndarray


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
def frame(t, y, data, work):
    """Fill modes at s(t) (``work.ph``), motion (``work.ev``) and gains (``work.gv``) at ``t``.

    Numba-compiled; the common first step of :func:`accel`, :func:`energy_parts_into` and
    :func:`power_parts`. The modes come from the closed form (:func:`beamcart.basis.mode_eval`)
    when ``par[P_ANALYTIC]`` is set, from the tabulated basis otherwise.

    Parameters
    ----------
    t : float
        Time (units of tau).
    y : numpy.ndarray
        State ``(p, q, alpha_1..alpha_n, p', q', alpha_1'..alpha_n')``, shape ``(2 (n + 2),)``.
    data : KernelData
        Arrays of the compiled model.
    work : Workspace
        Scratch arrays; ``ph`` (phi, phi', phi'' at s(t)), ``ev`` (s, s', s'') and ``gv``
        (gains and their derivatives) are overwritten.

    Returns
    -------
    sd, sdd, th, vt, a1, c2 : float
        Cart speed s' and acceleration s'' (units of l / tau and l / tau^2), slope under the
        cart ``th = phi'(s).alpha``, ``vt = phi(s).alpha'``, ``a1 = phi'(s).alpha'`` and
        ``c2 = phi''(s).alpha`` (module docstring).
    """
    return frame_arrays(
        t, y, data.par, data.k, data.bb, data.bc, data.mb, data.mc, data.gb, data.gc,
        work.ph, work.ev, work.gv,
    )  # fmt: skip


#: Layout of the measurement vector of :func:`measure_into` (the fields of
#: :class:`beamcart.control.Measurement` but the state, in order).
MEASURE_FIELDS = (
    "t", "s", "sdot", "sddot", "p", "q", "pdot", "qdot", "tip", "tip_rate", "under_cart",
)  # fmt: skip


@njit(cache=True)
def measure_into(t, y, data, work, out) -> None:
    """Write the signals a sampled-data controller sees at ``(t, y)`` into ``out``.

    Numba-compiled; the layout is :data:`MEASURE_FIELDS`: t, cart s, s', s'' (from the motion),
    p, q, p', q' (from the state), tip deflection ``phi(1).alpha`` and rate
    ``phi(1).alpha'``, deflection under the cart ``phi(s).alpha`` (nondimensional).

    Parameters
    ----------
    t : float
        Time (units of tau).
    y : numpy.ndarray
        State ``(p, q, alpha, p', q', alpha')``.
    data : KernelData
        Arrays of the compiled model.
    work : Workspace
        Scratch (``ph``, ``ev``, ``gv`` are overwritten by :func:`frame`).
    out : numpy.ndarray
        ``(len(MEASURE_FIELDS),)``, overwritten.
    """
    n = data.stiff.size
    frame(t, y, data, work)
    ev = work.ev
    alpha = y[2 : 2 + n]
    alphadot = y[n + 4 :]
    out[0] = t
    out[1] = ev[0, 0]
    out[2] = ev[1, 0]
    out[3] = ev[2, 0]
    out[4] = y[0]
    out[5] = y[1]
    out[6] = y[n + 2]
    out[7] = y[n + 3]
    out[8] = np.dot(data.tip, alpha)
    out[9] = np.dot(data.tip, alphadot)
    out[10] = np.dot(work.ph[0], alpha)


@njit(cache=True)
def _pp_eval_call(breaks, coeffs, x, out) -> None:
    """:func:`beamcart.piecewise.pp_eval` as a call (the tabulated basis: not inlined)."""
    pp_eval(breaks, coeffs, x, out)


@njit(cache=True, inline="always")
def frame_arrays(t, y, par, k, bb, bc, mb, mc, gb, gc, ph, ev, gv):
    """:func:`frame` on the unpacked arrays of :class:`KernelData` and :class:`Workspace`.

    The compiled loop calls the ``*_arrays`` forms with arrays it unpacked once: reading fields
    of the bundles inside the right-hand side costs a reference count per array and call.
    """
    n = ph.shape[1]
    pp_eval(mb, mc, t, ev)
    pp_eval(gb, gc, t, gv)
    s = ev[0, 0]
    if par[P_ANALYTIC] != 0.0:
        for i in range(n):
            c = N_PAR + 4 * i
            f0, f1, f2 = mode_eval(k[i], par[c], par[c + 1], par[c + 2], par[c + 3], s)
            ph[0, i] = f0
            ph[1, i] = f1
            ph[2, i] = f2
    else:
        _pp_eval_call(bb, bc, s, ph)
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
    return ev[1, 0], ev[2, 0], th, vt, a1, c2


@njit(cache=True)
def accel(t, y, data, work, exact) -> int:
    """Compute the accelerations ``x'' = (p'', q'', alpha'')`` into ``work.f`` (eqs. 3.7-3.9).

    Numba-compiled. Forms the forces ``f`` (module docstring) and solves ``M x'' = f`` in closed
    form (:func:`accel_arrays`; ``docs/model.md``); ``M`` is never assembled.

    Parameters
    ----------
    t : float
        Time (units of tau).
    y : numpy.ndarray
        State ``(p, q, alpha, p', q', alpha')``, shape ``(2 (n + 2),)``.
    data : KernelData
        Arrays of the compiled model.
    work : Workspace
        Scratch arrays; ``work.f`` receives ``x''``.
    exact : bool or None
        :attr:`Kernel.exact` (:data:`EXACT_ARG`): None leaves the large-amplitude code out.

    Returns
    -------
    int
        Status: 0 (``STATUS_OK``), or 1 (``STATUS_SINGULAR``) if ``M`` is not positive definite
        at this state, in which case ``work.f`` is not a valid result.
    """
    return accel_arrays(
        t, y, data.par, data.stiff, data.k, data.bb, data.bc, data.mb, data.mc, data.gb,
        data.gc, work.M, work.f, work.ph, work.ev, work.gv, exact,
    )  # fmt: skip


@njit(cache=True, inline="always")
def accel_arrays(t, y, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact) -> int:
    """:func:`accel` on the unpacked arrays (see :func:`frame_arrays`).

    Solves ``M x'' = f`` in closed form (``docs/model.md``, "Solving M x'' = f"): the p and q
    rows give ``p'' = f_p / m - th w`` and ``q'' = f_q / m - w`` with ``w = phi.alpha''``;
    eliminating them leaves ``(I - m th^2 phi phi^T) alpha'' = r``, ``r = f_a - phi (th f_p +
    f_q)``, solved by Sherman-Morrison: ``w = phi.r / d``, ``alpha'' = r + m th^2 w phi`` with
    ``d = 1 - m th^2 |phi|^2``. ``M`` is positive definite exactly when ``d > 0`` (its Schur
    complement on the beam block has eigenvalues 1 and ``d``). ``M`` is not touched.
    """
    n = stiff.size
    m = par[P_M]
    sd, sdd, th, vt, a1, c2 = frame_arrays(t, y, par, k, bb, bc, mb, mc, gb, gc, ph, ev, gv)
    if exact is not None:  # None: the large-amplitude code is not even compiled (EXACT_ARG)
        if par[P_EXACT] != 0.0:
            return _accel_exact(y, par, stiff, k, M, f, ph, ev, gv, sd, sdd, th, vt, a1, c2)
    if par[P_LOAD] != LOAD_SPRING:
        return _accel_point_load(y, par, stiff, f, ph, sd, sdd, th, a1, c2)
    grav = par[P_G]
    gw = N_PAR + 4 * n  # the beam's own weight, modal loads
    p = y[0]
    q = y[1]
    pd = y[n + 2]
    qd = y[n + 3]
    wp2 = par[P_WP2] - gv[0, G_KP]
    wq2 = par[P_WQ2] - gv[0, G_KQ]
    lagr = par[P_LAGR]
    fp = -m * (sdd + sd * a1 * th + vt * (sd * c2 + a1) + wp2 * (p - par[P_PE]) + gv[0, G_KDP] * pd)
    fq = -m * (sd * a1 + wq2 * (q - par[P_QE]) + gv[0, G_KDQ] * qd + grav)
    g0 = sdd * th + sd * (sd + pd) * c2 + (2.0 * sd + pd) * a1 + grav
    g1 = lagr * (sd * (sd + pd) * th - pd * vt + sd * qd)
    u = th * fp + fq
    phr = 0.0
    phi2 = 0.0
    for i in range(n):
        f0 = ph[0, i]
        r = -stiff[i] * y[2 + i] - par[gw + i] - m * (f0 * g0 + ph[1, i] * g1) - f0 * u
        f[2 + i] = r
        phr += f0 * r
        phi2 += f0 * f0
    mth2 = m * th * th
    d = 1.0 - mth2 * phi2
    if not d > 0.0:
        return STATUS_SINGULAR
    w = phr / d
    c = mth2 * w
    for i in range(n):
        f[2 + i] += c * ph[0, i]
    f[0] = fp / m - th * w
    f[1] = fq / m - w
    return STATUS_OK


@njit(cache=True, inline="always")
def _accel_point_load(y, par, stiff, f, ph, sd, sdd, th, a1, c2) -> int:
    """Accelerations for ``load = "rigid_mass"`` or ``"force"`` (p'' = q'' = 0).

    Rigid mass: ``(I + m phi phi^T) alpha'' = -K alpha - G - m phi h`` with ``h = s'' th +
    s'^2 c2 + 2 s' a1 + gravity``, solved by Sherman-Morrison (always positive definite).
    Moving force: ``alpha'' = -K alpha - G - m gravity phi``. ``G`` = the beam's own weight.
    """
    n = stiff.size
    m = par[P_M]
    grav = par[P_G]
    gw = N_PAR + 4 * n
    f[0] = 0.0
    f[1] = 0.0
    if par[P_LOAD] == LOAD_FORCE:
        for i in range(n):
            f[2 + i] = -stiff[i] * y[2 + i] - par[gw + i] - m * grav * ph[0, i]
        return STATUS_OK
    h = sdd * th + sd * sd * c2 + 2.0 * sd * a1 + grav
    phr = 0.0
    phi2 = 0.0
    for i in range(n):
        f0 = ph[0, i]
        r = -stiff[i] * y[2 + i] - par[gw + i] - m * f0 * h
        f[2 + i] = r
        phr += f0 * r
        phi2 += f0 * f0
    w = m * phr / (1.0 + m * phi2)
    for i in range(n):
        f[2 + i] -= w * ph[0, i]
    return STATUS_OK


@njit(cache=True, inline="always")
def _freeze_mass_rows(M, f, n) -> None:
    """Freeze p and q for the point loads: identity rows of ``M``, zero forces, no coupling.

    Writes the lower triangle the Cholesky solve reads: ``M[0:2, 0:2] = I``, ``M[2 + i, 0] =
    M[2 + i, 1] = 0`` and ``f[0] = f[1] = 0``, so that ``p'' = q'' = 0``.
    """
    M[0, 0] = 1.0
    M[1, 0] = 0.0
    M[1, 1] = 1.0
    f[0] = 0.0
    f[1] = 0.0
    for i in range(n):
        M[2 + i, 0] = 0.0
        M[2 + i, 1] = 0.0


@njit(cache=True, **WITH_REFCOUNT)
def _exact_parts(y, par, stiff, k, ph, s, sd, sdd, th, vt, a1, c2):
    """Beam terms and mass kinematics of the large-amplitude formulation (:mod:`.exact`)."""
    n = stiff.size
    o = N_PAR + 5 * n
    buf = np.empty(scratch_size(par, o, n))  # one allocation, carved into the arrays below
    nn = n * n
    Mb = buf[:nn].reshape((n, n))
    hb = buf[nn : nn + n]
    gb = buf[nn + n : nn + 2 * n]
    j0 = nn + 2 * n
    J = buf[j0 : j0 + 2 * (n + 2)].reshape((2, n + 2))
    a0 = j0 + 2 * (n + 2)
    A = buf[a0 : a0 + nn].reshape((n, n))
    f3 = buf[a0 + nn : a0 + nn + n]
    tu, v4 = beam_terms(y, par, o, n, Mb, hb, gb, buf[a0 + nn + n :])
    kin = kinematics(y, par, k, ph, o, N_PAR, s, sd, sdd, th, vt, a1, c2, J, A, f3)
    return Mb, hb, gb, J, tu, v4, kin


@njit(cache=True, **WITH_REFCOUNT)
def _accel_exact(y, par, stiff, k, M, f, ph, ev, gv, sd, sdd, th, vt, a1, c2) -> int:
    """Accelerations of ``formulation = "large_amplitude"`` (:mod:`beamcart.exact`).

    ``M = blockdiag(0, 0, I + M_u) + m J^T J`` is never assembled. The mass's columns of ``J``
    are the frame's unit vectors, ``Q = (t, n)``, orthonormal, so the p, q block of ``M`` is
    ``m I`` and the Schur complement on the beam block is ``I + M_u`` itself:

        (I + M_u) alpha'' = f_b - J_a^T (t F_p + n F_q),
        (p'', q'') = -Q^T a_0 + (F_p, F_q) / m - Q^T J_a alpha'',

    with ``f_b = -(K alpha + c grad V_4 + G + h)`` the beam's own forces, ``F_p``, ``F_q`` the
    spring and feedback forces on the mass and ``a_0`` its velocity-product acceleration with
    gravity (the ``-m J^T a_0`` parts of the assembled ``f`` cancel). ``I + M_u`` is factored
    by Cholesky on the beam block of ``M`` (:func:`_cholesky_solve`; it is positive definite,
    ``>= I``). ``"force"``: p, q frozen and the beam carries the weight ``m g`` at arc length
    s. The assembled form is :func:`_accel_exact_dense` (the reference, ``tests``).
    """
    n = stiff.size
    m = par[P_M]
    grav = par[P_G]
    gw = N_PAR + 4 * n
    Mb, hb, gb, J, _tu, _v4, kin = _exact_parts(
        y, par, stiff, k, ph, ev[0, 0], sd, sdd, th, vt, a1, c2
    )
    for i in range(n):
        for j in range(i + 1):
            M[2 + i, 2 + j] = Mb[i, j]
        M[2 + i, 2 + i] += 1.0
        f[2 + i] = -stiff[i] * y[2 + i] - par[gw + i] - gb[i] - hb[i]
    if par[P_LOAD] != LOAD_SPRING:  # a massless weight at arc length s
        f[0] = 0.0
        f[1] = 0.0
        for i in range(n):
            f[2 + i] -= m * grav * ph[0, i]
        return _cholesky_solve(M[2:, 2:], f[2:])
    wp2 = par[P_WP2] - gv[0, G_KP]
    wq2 = par[P_WQ2] - gv[0, G_KQ]
    fp = -m * (wp2 * (y[0] - par[P_PE]) + gv[0, G_KDP] * y[n + 2])
    fq = -m * (wq2 * (y[1] - par[P_QE]) + gv[0, G_KDQ] * y[n + 3])
    tx, ty, nx, ny = J[0, 0], J[1, 0], J[0, 1], J[1, 1]
    gx = tx * fp + nx * fq
    gy = ty * fp + ny * fq
    for i in range(n):
        f[2 + i] -= J[0, 2 + i] * gx + J[1, 2 + i] * gy
    status = _cholesky_solve(M[2:, 2:], f[2:])
    wx = 0.0
    wy = 0.0
    for i in range(n):
        wx += J[0, 2 + i] * f[2 + i]
        wy += J[1, 2 + i] * f[2 + i]
    a0x = kin[2] + wx
    a0y = kin[3] + grav + wy
    f[0] = fp / m - (tx * a0x + ty * a0y)
    f[1] = fq / m - (nx * a0x + ny * a0y)
    return status


@njit(cache=True, **WITH_REFCOUNT)
def _accel_exact_dense(y, par, stiff, k, M, f, ph, ev, gv, sd, sdd, th, vt, a1, c2) -> int:
    """:func:`_accel_exact` the assembled way: the reference it is tested against.

    Assembles ``M = blockdiag(0, 0, I + M_u) + m J^T J`` (positive definite at every state) and
    ``f`` and solves by Cholesky (:func:`_cholesky_solve`). ``"force"``: p, q rows frozen and
    the beam carries the weight ``m g`` at arc length s.
    """
    n = stiff.size
    m = par[P_M]
    grav = par[P_G]
    gw = N_PAR + 4 * n
    Mb, hb, gb, J, _tu, _v4, kin = _exact_parts(
        y, par, stiff, k, ph, ev[0, 0], sd, sdd, th, vt, a1, c2
    )
    a0x = kin[2]
    a0y = kin[3] + grav
    for i in range(n):
        for j in range(i + 1):
            M[2 + i, 2 + j] = Mb[i, j]
        M[2 + i, 2 + i] += 1.0
        f[2 + i] = -stiff[i] * y[2 + i] - par[gw + i] - gb[i] - hb[i]
    if par[P_LOAD] != LOAD_SPRING:  # a massless weight at arc length s
        _freeze_mass_rows(M, f, n)
        for i in range(n):
            f[2 + i] -= m * grav * ph[0, i]
        return _cholesky_solve(M, f)
    for i in range(n + 2):
        for j in range(i + 1):
            v = m * (J[0, i] * J[0, j] + J[1, i] * J[1, j])
            if i >= 2 and j >= 2:
                M[i, j] += v
            else:
                M[i, j] = v
        f_i = -m * (J[0, i] * a0x + J[1, i] * a0y)
        if i >= 2:
            f[i] += f_i
        else:
            f[i] = f_i
    wp2 = par[P_WP2] - gv[0, G_KP]
    wq2 = par[P_WQ2] - gv[0, G_KQ]
    f[0] -= m * (wp2 * (y[0] - par[P_PE]) + gv[0, G_KDP] * y[n + 2])
    f[1] -= m * (wq2 * (y[1] - par[P_QE]) + gv[0, G_KDQ] * y[n + 3])
    return _cholesky_solve(M, f)


@njit(cache=True)
def accel_cholesky_arrays(
    t, y, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact
) -> int:
    """Solve ``M x'' = f`` the reference way: assemble ``M`` and factor it by Cholesky.

    The kernel before the closed form of :func:`accel_arrays` (same assembly of ``f``, the
    general symmetric solve :func:`_cholesky_solve`); kept as the reference it is tested
    against (``tests/test_model.py``). Arguments as :func:`accel_arrays`.
    """
    n = stiff.size
    m = par[P_M]
    sd, sdd, th, vt, a1, c2 = frame_arrays(t, y, par, k, bb, bc, mb, mc, gb, gc, ph, ev, gv)
    if exact is not None:
        if par[P_EXACT] != 0.0:
            return _accel_exact_dense(y, par, stiff, k, M, f, ph, ev, gv, sd, sdd, th, vt, a1, c2)
    grav = par[P_G]
    gw = N_PAR + 4 * n
    if par[P_LOAD] != LOAD_SPRING:
        # p, q frozen (identity rows); the beam block carries the mass (rigid) or not (force)
        mb_ = m if par[P_LOAD] == LOAD_RIGID else 0.0
        h = sdd * th + sd * sd * c2 + 2.0 * sd * a1 + grav
        _freeze_mass_rows(M, f, n)
        for i in range(n):
            for j in range(i + 1):
                M[2 + i, 2 + j] = mb_ * ph[0, i] * ph[0, j]
            M[2 + i, 2 + i] += 1.0
            load = mb_ * h if par[P_LOAD] == LOAD_RIGID else m * grav
            f[2 + i] = -stiff[i] * y[2 + i] - par[gw + i] - ph[0, i] * load
        return _cholesky_solve(M, f)
    p = y[0]
    q = y[1]
    pd = y[n + 2]
    qd = y[n + 3]
    wp2 = par[P_WP2] - gv[0, G_KP]
    wq2 = par[P_WQ2] - gv[0, G_KQ]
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
    f[0] = -m * (
        sdd + sd * a1 * th + vt * (sd * c2 + a1) + wp2 * (p - par[P_PE]) + gv[0, G_KDP] * pd
    )
    f[1] = -m * (sd * a1 + wq2 * (q - par[P_QE]) + gv[0, G_KDQ] * qd + grav)
    g0 = sdd * th + sd * (sd + pd) * c2 + (2.0 * sd + pd) * a1 + grav
    g1 = lagr * (sd * (sd + pd) * th - pd * vt + sd * qd)
    for i in range(n):
        f[2 + i] = -stiff[i] * y[2 + i] - par[gw + i] - m * (ph[0, i] * g0 + ph[1, i] * g1)
    return _cholesky_solve(M, f)


@njit(cache=True)
def rhs_into(t, y, dy, data, work, exact) -> int:
    """Evaluate the first-order right-hand side ``dy = (x', x'')`` in place.

    Numba-compiled; ``x'`` is copied from ``y`` and ``x''`` comes from :func:`accel`.

    Parameters
    ----------
    t : float
        Time (units of tau).
    y : numpy.ndarray
        State ``(p, q, alpha, p', q', alpha')``, shape ``(2 (n + 2),)``.
    dy : numpy.ndarray
        Output, same shape as ``y``: ``dy/dt``.
    data : KernelData
        Arrays of the compiled model.
    work : Workspace
        Scratch arrays.
    exact : bool or None
        :attr:`Kernel.exact` (:data:`EXACT_ARG`): None leaves the large-amplitude code out.

    Returns
    -------
    int
        Status of the mass-matrix solve: 0 ok, 1 if ``M`` is not positive definite.
    """
    return rhs_arrays(
        t, y, dy, data.par, data.stiff, data.k, data.bb, data.bc, data.mb, data.mc, data.gb,
        data.gc, work.M, work.f, work.ph, work.ev, work.gv, exact,
    )  # fmt: skip


@njit(cache=True, inline="always")
def rhs_arrays(t, y, dy, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact) -> int:
    """:func:`rhs_into` on the unpacked arrays (see :func:`frame_arrays`)."""
    nx = stiff.size + 2
    status = accel_arrays(t, y, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact)
    for i in range(nx):
        dy[i] = y[nx + i]
        dy[nx + i] = f[i]
    return status


@njit(cache=True, **NO_REFCOUNT)
def rhs_call(t, y, dy, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact) -> int:
    """:func:`rhs_arrays` as a call, for the cold call sites (not inlined: less code to compile).

    Compiled without reference counting (:data:`NO_REFCOUNT`), as
    :func:`beamcart.integrate.rk_run`.
    """
    return rhs_arrays(t, y, dy, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact)


@njit(cache=True)
def rhs_reference_arrays(
    t, y, dy, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact
) -> int:
    """:func:`rhs_arrays` with the reference Cholesky solve (:func:`accel_cholesky_arrays`)."""
    nx = stiff.size + 2
    status = accel_cholesky_arrays(
        t, y, par, stiff, k, bb, bc, mb, mc, gb, gc, M, f, ph, ev, gv, exact
    )
    for i in range(nx):
        dy[i] = y[nx + i]
        dy[nx + i] = f[i]
    return status


@njit(cache=True)
def energy_parts_into(t, y, data, work, out, exact) -> None:
    """Split the mechanical energy into ``out = (beam, p, q, coupling)``; their sum is E.

    Numba-compiled. The terms are those of E in the module docstring (passive springs
    ``omega_p``, ``omega_q`` only; the gains are not included), in units of ``E I / l``.

    Parameters
    ----------
    t : float
        Time (units of tau).
    y : numpy.ndarray
        State ``(p, q, alpha, p', q', alpha')``, shape ``(2 (n + 2),)``.
    data : KernelData
        Arrays of the compiled model.
    work : Workspace
        Scratch arrays (overwritten by :func:`frame`).
    out : numpy.ndarray
        Output, shape ``(4,)`` at least: beam (kinetic + strain), p-mass, q-mass and coupling
        energies.
    exact : bool or None
        :attr:`Kernel.exact` (:data:`EXACT_ARG`): None leaves the large-amplitude code out.
    """
    sd, sdd, th, vt, a1, c2 = frame(t, y, data, work)
    if exact is not None and data.par[P_EXACT] != 0.0:
        s = work.ev[0, 0]
        _energy_power_exact(
            y, data.par, data.stiff, data.k, work.ph, work.gv, s, sd, sdd, th, vt, a1, c2, out, 0
        )
        return
    _energy_at_frame(y, data.par, data.stiff, work.ph, sd, th, vt, out)


@njit(cache=True, inline="always")
def _energy_at_frame(y, par, stiff, ph, sd, th, vt, out) -> None:
    """:func:`energy_parts_into` once :func:`frame` has run (its ``ph``, ``s'``, ``th``, ``vt``)."""
    n = stiff.size
    m = par[P_M]
    grav = par[P_G]
    gw = N_PAR + 4 * n
    eb = 0.0
    vs = 0.0
    for i in range(n):
        al = y[2 + i]
        ald = y[n + 4 + i]
        eb += 0.5 * ald * ald + 0.5 * stiff[i] * al * al + par[gw + i] * al
        vs += ph[0, i] * al
    out[0] = eb
    if par[P_LOAD] == LOAD_FORCE:
        out[1] = 0.0
        out[2] = m * grav * vs  # potential of the moving weight
        out[3] = 0.0
        return
    if par[P_LOAD] == LOAD_RIGID:
        u = vt + sd * th  # transverse velocity of the mass, d/dt v(s(t), t)
        out[1] = 0.0
        out[2] = 0.5 * m * u * u + m * grav * vs
        out[3] = 0.0
        return
    pd = y[n + 2]
    qd = y[n + 3]
    dp = y[0] - par[P_PE]
    dq = y[1] - par[P_QE]
    out[1] = 0.5 * m * (pd * pd + par[P_WP2] * dp * dp)
    out[2] = 0.5 * m * (qd * qd + par[P_WQ2] * dq * dq) + m * grav * (vs + y[1])
    out[3] = 0.5 * m * (vt * vt + 2.0 * th * vt * pd + 2.0 * vt * qd)


@njit(cache=True)
def power_parts(t, y, data, work, out, exact) -> None:
    """Compute the power into E, ``out = (P_drive, P_control)`` (module docstring).

    Numba-compiled. ``P_drive`` is supplied by the drive that keeps the cart on its profile,
    ``P_control`` by the feedback gains; ``dE/dt = P_drive + P_control``.

    Parameters
    ----------
    t : float
        Time (units of tau).
    y : numpy.ndarray
        State ``(p, q, alpha, p', q', alpha')``, shape ``(2 (n + 2),)``.
    data : KernelData
        Arrays of the compiled model.
    work : Workspace
        Scratch arrays (overwritten by :func:`frame`).
    out : numpy.ndarray
        Output, shape ``(2,)`` at least.
    exact : bool or None
        :attr:`Kernel.exact` (:data:`EXACT_ARG`): None leaves the large-amplitude code out.
    """
    sd, sdd, th, vt, a1, c2 = frame(t, y, data, work)
    if exact is not None and data.par[P_EXACT] != 0.0:
        s = work.ev[0, 0]
        _energy_power_exact(
            y, data.par, data.stiff, data.k, work.ph, work.gv, s, sd, sdd, th, vt, a1, c2, out, 1
        )
        return
    _power_at_frame(y, data.par, data.stiff, work.ph, work.gv, sd, sdd, th, vt, a1, c2, out)


@njit(cache=True, inline="always")
def contact_force_at_frame(y, par, stiff, ph, gv, sd, sdd, th, a1, c2) -> float:
    """Force the load presses on the beam with, towards negative v (units of E I / l^2).

    Numba-compiled; call after :func:`frame`. By load model (``docs/model.md``):

    * ``"rigid_mass"``: ``m (gravity + d^2/dt^2 v(s(t), t))``, weight plus inertia, with
      ``d^2 v / dt^2 = phi(s).alpha'' + s'' th + s'^2 c2 + 2 s' a1``;
    * ``"force"``: ``m gravity``;
    * ``"spring_mass"``: what the q suspension (spring, gain and damper) transmits to the cart,
      ``-m ((omega_q^2 - K_q)(q - q_e) + K_dq q')`` (``m gravity`` at rest under gravity).

    A negative value means the beam would have to pull the load down: it would lift off.
    """
    n = stiff.size
    m = par[P_M]
    grav = par[P_G]
    load = par[P_LOAD]
    if load == LOAD_FORCE:
        return m * grav
    if load == LOAD_SPRING:
        wq2 = par[P_WQ2] - gv[0, G_KQ]
        return -m * (wq2 * (y[1] - par[P_QE]) + gv[0, G_KDQ] * y[n + 3])
    gw = N_PAR + 4 * n
    h = sdd * th + sd * sd * c2 + 2.0 * sd * a1 + grav
    phr = 0.0
    phi2 = 0.0
    for i in range(n):
        f0 = ph[0, i]
        phr += f0 * (-stiff[i] * y[2 + i] - par[gw + i] - m * f0 * h)
        phi2 += f0 * f0
    w = phr / (1.0 + m * phi2)  # phi(s).alpha''
    return m * (w + h)


@njit(cache=True, inline="always")
def _power_at_frame(y, par, stiff, ph, gv, sd, sdd, th, vt, a1, c2, out) -> None:
    """:func:`power_parts` once :func:`frame` has run (its scalars, modes ``ph``, gains ``gv``)."""
    n = (y.size - 4) // 2
    m = par[P_M]
    grav = par[P_G]
    if par[P_LOAD] != LOAD_SPRING:
        # the drive keeps the load on its path against the slope: P = F_c s' th
        out[0] = contact_force_at_frame(y, par, stiff, ph, gv, sd, sdd, th, a1, c2) * sd * th
        out[1] = 0.0
        return
    pd = y[n + 2]
    qd = y[n + 3]
    dtm_ds = m * ((sd + pd) * (a1 * th + vt * c2) + a1 * qd + vt * a1)
    out[0] = -sd * dtm_ds - m * sdd * (pd + vt * th) + m * grav * sd * th
    out[1] = (
        m * (gv[0, G_KP] * (y[0] - par[P_PE]) - gv[0, G_KDP] * pd) * pd
        + m * (gv[0, G_KQ] * (y[1] - par[P_QE]) - gv[0, G_KDQ] * qd) * qd
    )


@njit(cache=True, **WITH_REFCOUNT)
def _energy_power_exact(y, par, stiff, k, ph, gv, s, sd, sdd, th, vt, a1, c2, out, which) -> None:
    """Energy parts (``which = 0``) or powers (``which = 1``) of the large-amplitude formulation.

    ``E = T_2 + V`` (``docs/model.md``, "Exact kinematics"): beam ``|alpha'|^2/2 + alpha'^T M_u
    alpha' / 2 + alpha^T K alpha / 2 + V_4 + G.alpha``; p and q as for the other formulations,
    q with the weight ``m g y_m``; coupling ``m |J x'|^2 / 2 - m (p'^2 + q'^2) / 2``. The drive
    supplies ``P_drive = -m (J x').(s' d(J x')/ds + s'^2 r_ss + s'' r_s) + m g s' (r_s)_y``.
    """
    n = stiff.size
    m = par[P_M]
    grav = par[P_G]
    gw = N_PAR + 4 * n
    _Mb, _hb, _gb, _J, tu, v4, kin = _exact_parts(y, par, stiff, k, ph, s, sd, sdd, th, vt, a1, c2)
    vx, vy, _a0x, _a0y, _rsx, rsy, drx, dry = kin
    pd = y[n + 2]
    qd = y[n + 3]
    force = par[P_LOAD] != LOAD_SPRING
    if which == 1:
        if force:
            out[0] = m * grav * sd * th
            out[1] = 0.0
            return
        out[0] = -m * (vx * drx + vy * dry) + m * grav * sd * rsy
        out[1] = (
            m * (gv[0, G_KP] * (y[0] - par[P_PE]) - gv[0, G_KDP] * pd) * pd
            + m * (gv[0, G_KQ] * (y[1] - par[P_QE]) - gv[0, G_KDQ] * qd) * qd
        )
        return
    eb = tu + v4
    vs = 0.0
    for i in range(n):
        al = y[2 + i]
        ald = y[n + 4 + i]
        eb += 0.5 * ald * ald + 0.5 * stiff[i] * al * al + par[gw + i] * al
        vs += ph[0, i] * al
    out[0] = eb
    if force:
        out[1] = 0.0
        out[2] = m * grav * vs
        out[3] = 0.0
        return
    theta = th + th * th * th / 6.0
    ym = vs + y[0] * math.sin(theta) + y[1] * math.cos(theta)
    dp = y[0] - par[P_PE]
    dq = y[1] - par[P_QE]
    out[1] = 0.5 * m * (pd * pd + par[P_WP2] * dp * dp)
    out[2] = 0.5 * m * (qd * qd + par[P_WQ2] * dq * dq) + m * grav * ym
    out[3] = 0.5 * m * (vx * vx + vy * vy - pd * pd - qd * qd)


@njit(cache=True)
def _diagnostics(ts, ys, data, work, exact):
    """Per sample, the columns :data:`DIAG_COLUMNS` (allocates them; :func:`_diagnostics_into`)."""
    out = np.empty((ts.size, N_DIAG))
    tmp = np.empty(4)
    _diagnostics_into(
        ts, ys, out, tmp, data.par, data.stiff, data.k, data.bb, data.bc, data.tip, data.mb,
        data.mc, data.gb, data.gc, work.ph, work.ev, work.gv, exact,
    )  # fmt: skip
    return out


@njit(cache=True, **NO_REFCOUNT)
def _diagnostics_into(
    ts, ys, out, tmp, par, stiff, k, bb, bc, tip, mb, mc, gb, gc, ph, ev, gv, exact
):
    """:func:`_diagnostics` on unpacked arrays, into ``out`` (scratch ``tmp``, ``(4,)``).

    Compiled without reference counting (:data:`NO_REFCOUNT`), as the integration loop: it
    allocates nothing (the caller owns every array), and the helpers it inlines would otherwise
    count a reference per array argument and sample. The large-amplitude energy and power stay
    a call (:func:`_energy_power_exact`, with reference counts: it allocates).
    """
    n = stiff.size
    big = exact is not None and par[P_EXACT] != 0.0
    for a in range(ts.size):
        y = ys[a]
        sd, sdd, th, vt, a1, c2 = frame_arrays(
            ts[a], y, par, k, bb, bc, mb, mc, gb, gc, ph, ev, gv
        )  # once for energy and power
        if big:
            _energy_power_exact(
                y, par, stiff, k, ph, gv, ev[0, 0], sd, sdd, th, vt, a1, c2, tmp, 0
            )  # fmt: skip
        else:
            _energy_at_frame(y, par, stiff, ph, sd, th, vt, tmp)
        out[a, D_EB] = tmp[0]
        out[a, D_EP] = tmp[1]
        out[a, D_EQ] = tmp[2]
        out[a, D_EC] = tmp[3]
        if big:
            _energy_power_exact(
                y, par, stiff, k, ph, gv, ev[0, 0], sd, sdd, th, vt, a1, c2, tmp, 1
            )  # fmt: skip
        else:
            _power_at_frame(y, par, stiff, ph, gv, sd, sdd, th, vt, a1, c2, tmp)
        out[a, D_PD] = tmp[0]
        out[a, D_PC] = tmp[1]
        out[a, D_S] = ev[0, 0]
        out[a, D_SD] = ev[1, 0]
        vtip = 0.0
        vcart = 0.0
        for i in range(n):
            vtip += tip[i] * y[2 + i]
            vcart += ph[0, i] * y[2 + i]
        out[a, D_TIP] = vtip
        out[a, D_UNDER] = vcart
        out[a, D_KP] = gv[0, G_KP]
        out[a, D_KQ] = gv[0, G_KQ]
        out[a, D_KDP] = gv[0, G_KDP]
        out[a, D_KDQ] = gv[0, G_KDQ]


def gain_pieces(
    schedule: tuple[np.ndarray, np.ndarray] | None, kdp: float, kdq: float
) -> tuple[np.ndarray, np.ndarray]:
    """Build the kernel's four-channel gain schedule from a two-channel one and constant damping.

    Parameters
    ----------
    schedule : (breaks, coeffs) or None
        ``(K_p, K_q)(t)`` as a piecewise polynomial (:mod:`beamcart.piecewise`); None: zero.
    kdp, kdq : float
        Constant velocity gains.

    Returns
    -------
    breaks, coeffs : numpy.ndarray
        Channels :data:`GAIN_CHANNELS`; the velocity gains enter as constant terms on every
        piece.

    Raises
    ------
    ValueError
        If ``coeffs`` is not of shape ``(pieces, order, 2)`` with ``len(breaks) = pieces + 1``.
    """
    if schedule is None:
        gb, gc2 = np.array([0.0, 1.0]), np.zeros((1, 1, 2))
    else:
        gb = np.ascontiguousarray(schedule[0], dtype=float)
        gc2 = np.asarray(schedule[1], dtype=float)
    if gc2.ndim != 3 or gc2.shape[2] != 2 or gb.shape != (gc2.shape[0] + 1,):
        raise ValueError(
            "a gain schedule is (breaks, coeffs) with coeffs of shape (pieces, order, 2) and "
            f"len(breaks) = pieces + 1; got {gb.shape} and {gc2.shape}"
        )
    gc = np.zeros((gc2.shape[0], gc2.shape[1], len(GAIN_CHANNELS)))
    gc[:, :, :2] = gc2
    gc[:, 0, G_KDP] = kdp
    gc[:, 0, G_KDQ] = kdq
    return gb, gc


@dataclass(frozen=True, eq=False)
class Kernel:
    """The compiled model for one system, motion, gain schedule and basis.

    Holds :class:`KernelData` and a :class:`Workspace`, so that a right-hand-side call allocates
    nothing but its result. Build it with :func:`make_kernel`.

    Attributes
    ----------
    data : KernelData
        Arrays read by the compiled routines (``data.gc`` may be rewritten in place between
        integration segments: that is how sampled-data controllers set their gains).
    work : Workspace
        Scratch space.
    """

    data: KernelData
    work: Workspace

    @property
    def exact(self) -> bool | None:
        """The ``exact`` argument of the compiled routines for this kernel (:data:`EXACT_ARG`)."""
        return EXACT_ARG if self.data.par[P_EXACT] != 0.0 else None

    @property
    def n_modes(self) -> int:
        """Number of Galerkin modes."""
        return int(self.data.stiff.size)

    @property
    def n_state(self) -> int:
        """Length of the first-order state ``2 (n + 2)``."""
        return 2 * (self.n_modes + 2)

    def rhs(self, t: float, y: np.ndarray, reference: bool = False) -> np.ndarray:
        """``dy/dt`` as a new array (the form ``scipy.integrate.solve_ivp`` calls).

        Parameters
        ----------
        t : float
            Time.
        y : numpy.ndarray
            State ``(p, q, alpha, p', q', alpha')``.
        reference : bool
            Solve ``M x'' = f`` by the reference Cholesky factorisation instead of the closed
            form (:func:`rhs_reference_arrays`; for checks).

        Returns
        -------
        numpy.ndarray

        Raises
        ------
        FloatingPointError
            If the mass matrix is not positive definite at this state.
        """
        dy = np.empty_like(y)
        d, w = self.data, self.work
        # rhs_call: the compiled call the integration loop uses too (one RHS less to compile)
        st = (rhs_reference_arrays if reference else rhs_call)(
            float(t), y, dy, d.par, d.stiff, d.k, d.bb, d.bc, d.mb, d.mc, d.gb, d.gc,
            w.M, w.f, w.ph, w.ev, w.gv, self.exact,
        )  # fmt: skip
        if st != STATUS_OK:
            raise FloatingPointError(
                f"mass matrix not positive definite at t = {t:.6g} (slope under the cart too "
                "large for the small-slope model, m th^2 |phi|^2 >= 1)"
            )
        return dy

    def accelerations(self, t: float, y: np.ndarray) -> np.ndarray:
        """``x'' = (p'', q'', alpha'')`` at one state.

        Parameters
        ----------
        t : float
            Time.
        y : numpy.ndarray
            State.

        Returns
        -------
        numpy.ndarray
        """
        return self.rhs(t, y)[self.n_modes + 2 :]

    def mass_matrix(self, t: float, y: np.ndarray) -> np.ndarray:
        """Return the full symmetric ``M(x, t)`` (for checks and the linear analysis).

        Parameters
        ----------
        t : float
            Time.
        y : numpy.ndarray
            State.

        Returns
        -------
        numpy.ndarray
            ``(n + 2, n + 2)``.
        """
        n = self.n_modes
        if self.data.par[P_EXACT] != 0.0:
            d, w = self.data, self.work
            sd, sdd, th, vt, a1, c2 = frame(float(t), y, d, w)
            Mb, _h, _g, J, _tu, _v4, _kin = _exact_parts(
                y, d.par, d.stiff, d.k, w.ph, w.ev[0, 0], sd, sdd, th, vt, a1, c2
            )
            M = np.zeros((n + 2, n + 2))
            M[2:, 2:] = np.eye(n) + Mb
            if d.par[P_LOAD] != LOAD_SPRING:
                M[0, 0] = M[1, 1] = 1.0
                return M
            return M + d.par[P_M] * (J.T @ J)
        _, _, th, _, _, _ = frame(float(t), y, self.data, self.work)
        phi = self.work.ph[0].copy()
        m = self.data.par[P_M]
        M = np.zeros((n + 2, n + 2))
        load = self.data.par[P_LOAD]
        if load != LOAD_SPRING:  # p, q frozen: identity rows
            M[0, 0] = M[1, 1] = 1.0
            M[2:, 2:] = np.eye(n) + (m if load == LOAD_RIGID else 0.0) * np.outer(phi, phi)
            return M
        M[0, 0] = M[1, 1] = m
        M[2:, 0] = M[0, 2:] = m * th * phi
        M[2:, 1] = M[1, 2:] = m * phi
        M[2:, 2:] = np.eye(n) + m * np.outer(phi, phi)
        return M

    def contact_force(self, t: float, y: np.ndarray) -> float:
        """Force the load presses on the beam with at one state (:func:`contact_force_at_frame`).

        Parameters
        ----------
        t : float
            Time.
        y : numpy.ndarray
            State.

        Returns
        -------
        float
            Towards negative v, units of ``E I / l^2``; negative means lift-off.
        """
        d, w = self.data, self.work
        sd, sdd, th, _vt, a1, c2 = frame(float(t), y, d, w)
        return float(contact_force_at_frame(y, d.par, d.stiff, w.ph, w.gv, sd, sdd, th, a1, c2))

    def diagnostics(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Energy, power, cart, deflections and gains at samples: columns :data:`DIAG_COLUMNS`.

        Parameters
        ----------
        t : numpy.ndarray
            Sample times.
        y : numpy.ndarray
            States ``(len(t), 2 (n + 2))``.

        Returns
        -------
        numpy.ndarray
            ``(len(t), len(DIAG_COLUMNS))``.
        """
        t = np.ascontiguousarray(t, dtype=float)
        if t.size == 0:
            return np.zeros((0, N_DIAG))
        return _diagnostics(
            t, np.ascontiguousarray(y, dtype=float), self.data, self.work, self.exact
        )


_EMPTY_PP = (np.array([0.0, 1.0]), np.zeros((1, 1, 1)))


def static_state(system: System, s: float, basis: ModeBasis | None = None) -> np.ndarray:
    """Return the static equilibrium under gravity with the load at rest at ``x = s``.

    ``K_i alpha_i = -gravity (int phi_i dx + m phi_i(s))`` (the beam's weight, unless
    ``system.self_weight`` is False, and the load's),
    ``q = q_e - gravity / omega_q^2`` and ``p = p_e`` for the spring-mass (its spring carries
    the weight), ``p = q = 0`` otherwise; all rates zero. It is exact for the model: with the
    cart at rest the right-hand side vanishes there (``tests/test_loads.py``).

    Parameters
    ----------
    system : System
        The plant (load, gravity, stiffness_scale, boundary).
    s : float
        Cart position, in [0, 1] (units of l).
    basis : ModeBasis, optional
        A user basis (default :func:`beamcart.basis.basis_for`).

    Returns
    -------
    numpy.ndarray
        State ``(p, q, alpha, p', q', alpha')``, shape ``(2 (n + 2),)``.

    Raises
    ------
    ValueError
        For ``formulation = "large_amplitude"`` under gravity (its equilibrium is nonlinear).
    """
    if system.formulation == "large_amplitude" and system.gravity != 0.0:
        raise ValueError(
            "static_state solves the linear equilibrium of the small-slope formulations; under "
            "gravity the large-amplitude equilibrium is nonlinear (curvature terms, the tilted "
            "spring frame) and is not implemented: start from the undeflected beam"
        )
    b = basis_for(system) if basis is None else basis
    n = system.n_modes
    stiff = system.stiffness_scale * np.asarray(b.stiffness(), dtype=float)
    y = np.zeros(2 * (n + 2))
    g = system.gravity
    if g != 0.0:
        phi = np.asarray(b.eval(float(s)), dtype=float)
        own = mode_integrals(b) if system.self_weight else 0.0
        y[2 : n + 2] = -g * (own + system.m * phi) / stiff
    if system.load == "spring_mass":
        y[0] = system.p_e
        y[1] = system.q_e - g / system.omega_q**2
    return y


def make_kernel(
    system: System,
    motion: Motion,
    gains: tuple[np.ndarray, np.ndarray] | None = None,
    kdp: float = 0.0,
    kdq: float = 0.0,
    basis: ModeBasis | None = None,
) -> Kernel:
    """Pack ``system``, ``motion``, a gain schedule and a basis into a :class:`Kernel`.

    Parameters
    ----------
    system : System
        The simulated system (the plant).
    motion : Motion
        Prescribed cart motion.
    gains : (breaks, coeffs), optional
        Two-channel piecewise polynomial ``(K_p, K_q)(t)`` (:mod:`beamcart.piecewise`).
    kdp, kdq : float
        Velocity gains.
    basis : ModeBasis, optional
        Galerkin basis with ``system.n_modes`` modes; default the modes of ``system.boundary``
        (:func:`beamcart.basis.basis_for`). Those clamped at x = 0 are evaluated in closed
        form; any other basis (the sines too) is tabulated (:func:`beamcart.basis.tabulate`).

    Returns
    -------
    Kernel

    Raises
    ------
    ValueError
        If ``formulation = "large_amplitude"`` meets a basis or load it does not model
        (:func:`beamcart.exact.check_supported`), the basis does not have ``system.n_modes``
        modes, a tabulated basis fails
        :func:`beamcart.basis.tabulate`, or the gain schedule has the wrong shape.
    """
    if basis is None:
        basis = basis_for(system)
    if not isinstance(basis, ModeBasis):
        raise ValueError(
            f"basis must supply n, eval(x, derivative) and stiffness(); got {type(basis).__name__}"
        )
    if int(basis.n) != system.n_modes:
        raise ValueError(f"the basis has {basis.n} modes but system.n_modes = {system.n_modes}")
    n = system.n_modes
    analytic = isinstance(basis, Basis) and basis.closed_form
    exact = system.formulation == "large_amplitude"
    if exact:
        check_supported(basis, system.load)
    extra = tables(basis, system.stiffness_scale) if exact else np.zeros(0)  # type: ignore[arg-type]
    par = np.zeros(N_PAR + 5 * n + extra.size)
    par[N_PAR + 5 * n :] = extra
    if analytic:
        assert isinstance(basis, Basis)
        k = basis.k.copy()
        par[N_PAR : N_PAR + 4 * n] = basis.constants().ravel()
        bb, bc = _EMPTY_PP
        tip = np.ascontiguousarray(basis.values(1.0), dtype=float)
    else:
        tab = tabulate(basis)
        k = np.zeros(n)
        bb, bc = tab.breaks, tab.coeffs
        tip = np.ascontiguousarray(basis.eval(1.0), dtype=float)
    par[P_M] = system.m
    par[P_WP2] = system.omega_p**2
    par[P_WQ2] = system.omega_q**2
    par[P_PE] = system.p_e
    par[P_QE] = system.q_e
    par[P_LAGR] = 0.0 if system.formulation == "thesis" else 1.0
    par[P_EXACT] = 1.0 if exact else 0.0
    par[P_ANALYTIC] = 1.0 if analytic else 0.0
    par[P_LOAD] = LOAD_CODES[system.load]
    par[P_G] = system.gravity
    if system.gravity != 0.0 and system.self_weight:
        par[N_PAR + 4 * n : N_PAR + 5 * n] = system.gravity * mode_integrals(basis)
    gb, gc = gain_pieces(gains, kdp, kdq)
    data = KernelData(
        par=par,
        stiff=np.ascontiguousarray(system.stiffness_scale * np.asarray(basis.stiffness(), float)),
        k=k,
        bb=bb,
        bc=bc,
        tip=tip,
        mb=motion.breaks,
        mc=motion.coeffs,
        gb=gb,
        gc=gc,
    )
    work = Workspace(
        M=np.zeros((n + 2, n + 2)),
        f=np.zeros(n + 2),
        ph=np.zeros((3, n)),
        ev=np.zeros((3, 1)),
        gv=np.zeros((3, len(GAIN_CHANNELS))),
    )
    return Kernel(data=data, work=work)
