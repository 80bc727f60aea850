"""Beamcart's slow flow: the modal coefficients of its equations along a traverse.

At every cart state the linearisation at rest (eq. 3.1 with ``s' = s'' = 0``, symmetric) gives
mass-normalised modes ``x = Phi(s) u``: the p mode (``Omega_1``), the two lowest modes of the
(q, beam) block (``Omega_2 > Omega_3``; their mixture of q and beam mode 1 depends on s) and the
other beam-like modes (spectators: linear, adiabatic). Everything else is the right-hand side
``eps f``: the quadratic terms of the model's equations (:func:`quadratic_forces`, the kernel's
(3.7)-(3.9), both formulations), the speed terms (gyroscopic, O(s')), the damping gains, and the
motion of the modes themselves (``Phi'`` by Nelson's formula). :func:`modal_coefficients` gives
them on a time grid; :func:`gammas` evaluates the term table's coefficients from them.

The modes and coefficients on the coefficient grid are compiled (numba); the gain schedule and
the modes on that grid are memoised per controller tuning and path (:func:`path_memo`,
:func:`clear_cache`), the velocity gains entering afterwards (:func:`coefficients_on`,
:func:`gammas_on`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from ...control.controllers import ConstantGains, is_sampled
from ...core.memo import Memo, memoize
from ...model.basis import cantilever, mode_table
from ...model.kernel import G_KP, G_KQ, gain_pieces
from ...model.motion import Motion
from ...model.params import System
from ...model.piecewise import pp_table
from ...model.supports import require
from .table import N_RES, TENSORS, compiled_table

__all__ = [
    "ModalCoefficients",
    "cantilever_basis",
    "clear_cache",
    "coefficients_on",
    "gammas",
    "gammas_on",
    "modal_coefficients",
    "path_memo",
    "quadratic_forces",
    "quadratic_gammas",
]


# =================================================== 2. beamcart's modal coefficients
def _check_cantilever(system: System) -> None:
    """Refuse supports other than the cantilever: the slow flow is derived for it alone."""
    require(system.boundary, "slowflow", "the slow flow is derived and validated for")
    if system.formulation == "large_amplitude":
        raise ValueError(
            "formulation = 'large_amplitude': the slow flow is derived from the quadratic terms "
            "of the small-slope formulations ('lagrangian', 'thesis') only"
        )
    # what the slow flow's equations leave out: refused rather than silently ignored
    if system.load != "spring_mass":
        raise ValueError(
            f"load = {system.load!r}: the slow flow is derived for the spring-mass load only"
        )
    for name in ("gravity", "p_e", "q_e"):
        if getattr(system, name) != 0.0:
            raise ValueError(
                f"{name} = {getattr(system, name)!r}: the slow flow is derived about the "
                f"unloaded equilibrium ({name} = 0); use the full model (beamcart.simulate)"
            )


def quadratic_forces(
    system: System,
    s: float,
    sdot: float,
    x: np.ndarray,
    xd: np.ndarray,
    xdd: np.ndarray,
) -> np.ndarray:
    """Compute the quadratic part ``N`` of the equations of motion, rows ``(p, q, alpha)``.

    With ``M(x) = M_0 + M_1(x)`` and ``f = f_0 + f_1 + f_2`` (constant, linear, quadratic parts
    of the kernel's forces, :mod:`beamcart.model.kernel`), ``M_0 x'' + C x' + K x = f_0 + N``
    with ``N = f_2 - M_1(x) x''`` exactly (``C``, ``K`` of
    :func:`beamcart.model.linear.linear_matrices`):

        N_p = -m [ th (phi . alpha'') + s' a1 th + vt (s' c2 + a1) ]
        N_q = 0
        N_i = -m phi_i [ th p'' + p' (s' c2 + a1) ] - L m phi_i' p' (s' th - vt)

    (``th = phi'.alpha``, ``vt = phi.alpha'``, ``a1 = phi'.alpha'``, ``c2 = phi''.alpha`` at
    ``x = s``; ``L = 1`` Lagrangian, 0 thesis). The gains and ``s''`` enter only linearly.

    Parameters
    ----------
    system : System
        ``m``, ``n_modes``, ``formulation``.
    s, sdot : float
        Cart position and speed.
    x, xd, xdd : numpy.ndarray
        Displacements, velocities and accelerations ``(p, q, alpha)``, shape ``(n + 2,)``.

    Returns
    -------
    numpy.ndarray
        ``N``, shape ``(n + 2,)`` (units of the kernel's rows: the p, q rows carry a factor m).
    """
    _check_cantilever(system)
    b = cantilever(system.n_modes)
    phi, dphi, ddphi = (b.eval(float(s), d) for d in range(3))
    m = system.m
    lagr = 1.0 if system.formulation == "lagrangian" else 0.0
    al, ald, aldd = x[2:], xd[2:], xdd[2:]
    th, vt, a1, c2 = dphi @ al, phi @ ald, dphi @ ald, ddphi @ al
    pd, pdd = xd[0], xdd[0]
    out = np.zeros_like(np.asarray(x, dtype=float))
    out[0] = -m * (th * (phi @ aldd) + sdot * a1 * th + vt * (sdot * c2 + a1))
    out[2:] = -m * phi * (th * pdd + pd * (sdot * c2 + a1)) - lagr * m * dphi * pd * (
        sdot * th - vt
    )
    return out


@dataclass(frozen=True)
class ModalCoefficients:
    """The slow flow's coefficients along a time grid (all arrays have ``len(t)`` first).

    Attributes
    ----------
    t : numpy.ndarray
        Times (units of tau).
    s, sdot, sddot : numpy.ndarray
        Cart state.
    omega : numpy.ndarray
        ``(t, n + 2)`` frequencies: ``Omega_1`` (p), ``Omega_2``, ``Omega_3``, then the spectators.
    domega : numpy.ndarray
        Their time derivatives.
    phi : numpy.ndarray
        ``(t, n + 2, n + 2)`` mass-normalised modes ``x = Phi u`` (columns in the order of
        ``omega``), signs continuous along the grid.
    tensors : dict of str to numpy.ndarray
        ``P, R, S, T`` ``(t, 3, 3, 3)`` of the resonant modes, ``D, G`` ``(t, n + 2, n + 2)``.
    p_static : numpy.ndarray
        Quasi-static p offset ``-s'' / (omega_p^2 - K_p)``.
    tip : numpy.ndarray
        ``phi_i(1)``.
    """

    t: np.ndarray
    s: np.ndarray
    sdot: np.ndarray
    sddot: np.ndarray
    omega: np.ndarray
    domega: np.ndarray
    phi: np.ndarray
    tensors: dict[str, np.ndarray]
    p_static: np.ndarray
    tip: np.ndarray

    def columns(self) -> np.ndarray:
        """Assemble the coefficient matrix of the term table, ``(t, columns)``.

        Returns
        -------
        numpy.ndarray
            Columns in the order of the table's symbols (``P_k_i_j``, ..., ``D_k_j``, ``G_k_j``,
            ``dOm_k``) for the three resonant modes.
        """
        nt = self.t.size
        r = N_RES
        parts = [self.tensors[name].reshape(nt, -1) for name in TENSORS]
        parts += [self.tensors[name][:, :r, :r].reshape(nt, -1) for name in ("D", "G")]
        parts.append(self.domega[:, :r])
        return np.concatenate(parts, axis=1)


#: Gain schedules per controller tuning and path (:func:`_schedule`).
_SCHEDULES = Memo("slowflow.schedules", 64)
#: Motion pieces, coefficient grid and modes along the path (:func:`_gain_table`).
_PATHS = Memo("slowflow.paths", 16)


def clear_cache() -> None:
    """Forget the memoised gain schedules and modes (benchmarks time their cost with it)."""
    _SCHEDULES.clear()
    _PATHS.clear()


def _tuning_key(system: System, motion: Motion, ctl: Any, t_end: float) -> tuple[Any, ...] | None:
    """Return what the schedule of ``(K_p, K_q)`` depends on (None: unhashable controller)."""
    known = isinstance(ctl, ConstantGains) or type(ctl).__name__ == "InternalResonanceController"
    # the fields but the velocity gains (not dataclasses.replace: no validation per call)
    tmpl = (
        tuple(
            (f.name, getattr(ctl, f.name))
            for f in dataclasses.fields(ctl)
            if f.name not in ("kdp", "kdq")
        )
        if known
        else ctl
    )
    key = (
        type(ctl).__module__,
        type(ctl).__qualname__,
        tmpl,
        system,
        type(motion).__qualname__,
        np.asarray(motion.breaks).tobytes(),
        np.asarray(motion.coeffs).tobytes(),
        float(t_end),
    )
    try:
        hash(key)
    except TypeError:
        return None
    return key


def _schedule(
    system: System, motion: Motion, ctl: Any, t_end: float
) -> tuple[np.ndarray, np.ndarray]:
    """``ctl.schedule(system, motion, t_end)``, memoised per controller tuning and path.

    The schedule of ``(K_p, K_q)`` depends on the controller's fields but not on its velocity
    gains (:func:`beamcart.model.gain_pieces` adds those), so a sweep over ``kdp``, ``kdq``
    builds it once; unhashable controllers are not memoised.
    """
    key = _tuning_key(system, motion, ctl, t_end)
    if key is None:  # an unhashable controller
        return ctl.schedule(system, motion, t_end)
    return _SCHEDULES.get_or_compute(key, lambda: ctl.schedule(system, motion, t_end))


def _gain_table(
    system: System, motion: Motion, controller: Any, t: np.ndarray, t_end: float
) -> np.ndarray:
    """``(3, len(t), 4)``: gains K_p, K_q, K_dp, K_dq and their derivatives at ``t``."""
    ctl = controller if controller is not None else ConstantGains()
    if is_sampled(ctl):
        raise ValueError(
            "controller: the slow flow takes a scheduled controller (ConstantGains or "
            f"InternalResonanceController), not a sampled-data one ({type(ctl).__name__})"
        )
    gb, gc = gain_pieces(_schedule(system, motion, ctl, t_end), float(ctl.kdp), float(ctl.kdq))
    return pp_table(gb, gc, np.ascontiguousarray(t, dtype=float))


@memoize("slowflow.basis", 16)
def cantilever_basis(n: int) -> Any:
    """Return the cantilever basis (its roots found once per process)."""
    return cantilever(n)


@njit(cache=True)
def _modes(wp2, wq2, tab3, stiff, m):
    """Mass-normalised modes ``Phi`` and ``Omega^2`` at every point (the velocity gains aside)."""
    nt = wp2.size
    n = stiff.size
    nb = n + 1
    nx = n + 2
    Phi = np.zeros((nt, nx, nx))
    om2 = np.zeros((nt, nx))
    unres = np.zeros(nt, dtype=np.bool_)
    Mb = np.zeros((nb, nb))
    Lc = np.zeros((nb, nb))
    Li = np.zeros((nb, nb))
    for a in range(nt):
        # (q, alpha) block at rest: M = [[m, m phi^T], [m phi, I + m phi phi^T]],
        # K = diag(m wq2, k^4); mass-normalised modes by Cholesky and a symmetric eigenproblem
        f0 = tab3[0, a]
        Mb[0, 0] = m
        for i in range(n):
            Mb[0, 1 + i] = m * f0[i]
            Mb[1 + i, 0] = m * f0[i]
            for j in range(n):
                Mb[1 + i, 1 + j] = m * f0[i] * f0[j] + (1.0 if i == j else 0.0)
        # Cholesky M = L L^T and L^{-1} (small: by hand, no LAPACK call per point)
        Lc[:, :] = 0.0
        for i in range(nb):
            for j in range(i + 1):
                acc = Mb[i, j]
                for q in range(j):
                    acc -= Lc[i, q] * Lc[j, q]
                Lc[i, j] = math.sqrt(acc) if i == j else acc / Lc[j, j]
        Li[:, :] = 0.0
        for j in range(nb):
            Li[j, j] = 1.0 / Lc[j, j]
            for i in range(j + 1, nb):
                acc = 0.0
                for q in range(j, i):
                    acc -= Lc[i, q] * Li[q, j]
                Li[i, j] = acc / Lc[i, i]
        Ks = np.zeros((nb, nb))
        for i in range(nb):
            for k in range(i + 1):
                acc = Li[i, 0] * (m * wq2[a]) * Li[k, 0]
                for j in range(1, nb):
                    acc += Li[i, j] * stiff[j - 1] * Li[k, j]
                Ks[i, k] = acc
                Ks[k, i] = acc
        lam, V = np.linalg.eigh(Ks)
        Vb = Li.T @ V  # ascending frequencies
        Phi[a, 0, 0] = 1.0 / math.sqrt(m)
        om2[a, 0] = wp2[a]
        for c in range(nb):  # columns (p, upper, lower, spectators...)
            src_c = 1 if c == 0 else (0 if c == 1 else c)
            om2[a, 1 + c] = lam[src_c]
            for i in range(nb):
                Phi[a, 1 + i, 1 + c] = Vb[i, src_c]
        unres[a] = (lam[1] - lam[0]) < 1e-9 * lam[1]
    # where the pair is degenerate to rounding (the cart at the clamp, no coupling) any basis of
    # it is a basis of modes: take the one of the nearest resolved point (the next one, else the
    # last), so that the modes stay continuous
    ok = np.flatnonzero(~unres)
    if ok.size > 0 and ok.size < nt:
        for a in range(nt):
            if unres[a]:
                pos = min(int(np.searchsorted(ok, a)), ok.size - 1)
                Phi[a, 1:, 1:3] = Phi[ok[pos], 1:, 1:3]
    # continuous signs (eigh's are arbitrary): the first point by its beam-mode-1 (or q)
    # component, then flip wherever consecutive raw modes point apart (cumulatively)
    for c in range(1, nx):
        ref = Phi[0, 2, c] if abs(Phi[0, 2, c]) > 1e-8 else Phi[0, 1, c]
        if ref < 0:
            Phi[0, :, c] *= -1.0
    prev = Phi[0].copy()
    flip = np.ones(nx)
    for a in range(1, nt):
        for c in range(nx):
            dot = 0.0
            for i in range(nx):
                dot += prev[i, c] * Phi[a, i, c]
            if dot < 0:
                flip[c] = -flip[c]
        prev[:, :] = Phi[a]
        for c in range(nx):
            Phi[a, :, c] *= flip[c]
    return Phi, om2


@njit(cache=True)
def _coefficients(Phi, om2, sd, sdd, kdp, kdq, dkp, dkq, tab3, m, L):
    """``dOmega, D, G, R, S, T`` from the modes (:func:`_modes`) and the cart state and gains."""
    nt = sd.size
    n = tab3.shape[2]
    nx = n + 2
    r = 3
    domega = np.zeros((nt, nx))
    D = np.zeros((nt, nx, nx))
    G = np.zeros((nt, nx, nx))
    R = np.zeros((nt, r, r, r))
    S = np.zeros((nt, r, r, r))
    T = np.zeros((nt, r, r, r))
    w0 = np.zeros(nx)
    w1 = np.zeros(nx)
    w2 = np.zeros(nx)
    dM = np.zeros((nx, nx))
    for a in range(nt):
        Pp = Phi[a, 0]
        Pq = Phi[a, 1]
        for c in range(nx):  # beam deflection, slope, curvature under the cart
            x0 = 0.0
            x1 = 0.0
            x2 = 0.0
            for i in range(n):
                x0 += tab3[0, a, i] * Phi[a, 2 + i, c]
                x1 += tab3[1, a, i] * Phi[a, 2 + i, c]
                x2 += tab3[2, a, i] * Phi[a, 2 + i, c]
            w0[c] = x0
            w1[c] = x1
            w2[c] = x2
        s1 = sd[a]
        big = 0.0
        for c in range(nx):
            big = max(big, om2[a, c])
        for k in range(nx):
            for j in range(nx):
                dM[k, j] = m * s1 * (Pq[k] * w1[j] + w1[k] * Pq[j] + w1[k] * w0[j] + w0[k] * w1[j])
        for k in range(nx):
            for j in range(nx):
                dK = -m * (dkp[a] * Pp[k] * Pp[j] + dkq[a] * Pq[k] * Pq[j])
                X = dK - om2[a, j] * dM[k, j]  # Phi_k^T (K' - Omega_j^2 M') Phi_j
                if k == j:
                    Y = -0.5 * dM[k, k]
                    domega[a, k] = X / (2.0 * math.sqrt(om2[a, k]))
                else:
                    gap = om2[a, j] - om2[a, k]
                    Y = X / gap if abs(gap) > 1e-9 * big else 0.0
                C = (
                    m * kdp[a] * Pp[k] * Pp[j]
                    + m * kdq[a] * Pq[k] * Pq[j]
                    + m * s1 * Pq[k] * w1[j]
                    + L * m * s1 * w1[k] * Pq[j]
                    + 2.0 * m * s1 * w0[k] * w1[j]
                )
                D[a, k, j] = C + 2.0 * Y
                G[a, k, j] = m * sdd[a] * w0[k] * w1[j] + m * s1 * s1 * (
                    w0[k] * w2[j] + L * w1[k] * w1[j]
                )
        for i in range(r):
            for j in range(r):
                for k in range(r):
                    T[a, i, j, k] = -m * (Pp[i] * w1[j] * w0[k] + w0[i] * w1[j] * Pp[k])
                    R[a, i, j, k] = (
                        -m
                        * s1
                        * (
                            Pp[i] * w1[j] * w1[k]
                            + Pp[i] * w2[j] * w0[k]
                            + w0[i] * w2[j] * Pp[k]
                            + L * w1[i] * w1[j] * Pp[k]
                        )
                    )
                    S[a, i, j, k] = -m * (
                        Pp[i] * w0[j] * w1[k] + w0[i] * Pp[j] * w1[k] - L * w1[i] * Pp[j] * w0[k]
                    )
    return domega, D, G, R, S, T


@dataclass(frozen=True, eq=False)
class _Path:
    """What the slow flow's coefficients on a grid ``t`` take from the path and the tuning.

    Everything but the velocity gains ``K_dp``, ``K_dq`` (constant: they enter only ``D``): the
    cart state, the scheduled springs and the modes, so a sweep over the velocity gains computes
    them once (:func:`path_memo`). ``extra`` holds what :func:`solve` derives from them alone.
    """

    t: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    wp2: np.ndarray
    wq2: np.ndarray
    dkp: np.ndarray
    dkq: np.ndarray
    tab3: np.ndarray
    phi: np.ndarray
    om2: np.ndarray
    omega: np.ndarray
    tip: np.ndarray
    extra: dict[Any, Any] = field(default_factory=dict, repr=False)


def _path(system: System, motion: Motion, ctl: Any, t: np.ndarray, t_end: float) -> _Path:
    """Build the :class:`_Path` of ``t`` (checks the gains and the motion)."""
    _check_cantilever(system)
    n = system.n_modes
    s, sd, sdd = motion(t)
    g = _gain_table(system, motion, ctl, t, t_end)
    kp, kq = g[0, :, G_KP], g[0, :, G_KQ]
    dkp, dkq = g[1, :, G_KP], g[1, :, G_KQ]
    wp2 = system.omega_p**2 - kp
    wq2 = system.omega_q**2 - kq
    if np.any(wp2 <= 0) or np.any(wq2 <= 0):
        raise ValueError("controller: the effective spring stiffness omega^2 - K must stay > 0")
    if not (np.all(np.isfinite(s)) and s.min() >= 0.0 and s.max() <= 1.0):
        raise ValueError("motion: the cart position s(t) must stay in [0, 1] (units of l)")
    b = cantilever_basis(n)
    tab3 = mode_table(b.k, np.ascontiguousarray(s, dtype=float))  # (3, t, n): phi, phi', phi''
    stiff = system.stiffness_scale * b.stiffness()
    wp2 = np.ascontiguousarray(wp2)
    wq2 = np.ascontiguousarray(wq2)
    Phi, om2 = _modes(
        wp2,
        np.ascontiguousarray(wq2),
        tab3,
        np.ascontiguousarray(stiff, dtype=float),
        float(system.m),
    )
    return _Path(
        t=t,
        s=s,
        sd=np.ascontiguousarray(sd, dtype=float),
        sdd=np.ascontiguousarray(sdd, dtype=float),
        wp2=wp2,
        wq2=wq2,
        dkp=np.ascontiguousarray(dkp),
        dkq=np.ascontiguousarray(dkq),
        tab3=tab3,
        phi=Phi,
        om2=om2,
        omega=np.sqrt(om2),
        tip=np.asarray(b.eval(1.0, 0), dtype=float),
    )


def path_memo(
    system: System, motion: Motion, ctl: Any, t_end: float, coef_dt: float
) -> tuple[list[tuple[float, float]], np.ndarray, np.ndarray, _Path]:
    """Return the pieces of the motion, the coefficient grid and its :class:`_Path` (memo).

    Memoised per controller tuning, path and ``coef_dt`` (as :func:`_schedule`): the velocity
    gains are not part of the key, they enter afterwards (:func:`coefficients_on`).
    """
    key = _tuning_key(system, motion, ctl, t_end)

    def compute() -> tuple[list[tuple[float, float]], np.ndarray, np.ndarray, _Path]:
        segs = _segments(motion, t_end)
        tc, seg_c, _, _ = _grid(segs, coef_dt, 1, 3)
        return (segs, tc, seg_c, _path(system, motion, ctl, tc, t_end))

    if key is None:
        return compute()
    return _PATHS.get_or_compute((*key, float(coef_dt)), compute)


def _gain_free(
    path: _Path, system: System
) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray]:
    """Return the coefficients at ``K_dp = K_dq = 0`` and the damping per unit gain (memo).

    ``D`` is affine in the velocity gains, ``D = D_0 + K_dp m Phi_p Phi_p^T + K_dq m Phi_q
    Phi_q^T`` (the damper terms of ``C`` in :func:`_coefficients`); nothing else depends on them.
    """
    key = ("gain_free", system.formulation)
    if key not in path.extra:
        nt = path.t.size
        zero = np.zeros(nt)
        base = _coefficients(
            path.phi,
            path.om2,
            path.sd,
            path.sdd,
            zero,
            zero,
            path.dkp,
            path.dkq,
            path.tab3,
            float(system.m),
            1.0 if system.formulation == "lagrangian" else 0.0,
        )
        pp, pq = path.phi[:, 0, :], path.phi[:, 1, :]
        unit_p = system.m * pp[:, :, None] * pp[:, None, :]
        unit_q = system.m * pq[:, :, None] * pq[:, None, :]
        path.extra[key] = (base, unit_p, unit_q)
    return path.extra[key]


def coefficients_on(path: _Path, system: System, ctl: Any) -> ModalCoefficients:
    """Return the :class:`ModalCoefficients` of a :class:`_Path`, velocity gains of ``ctl``."""
    (domega, D0, G, R, S, T), unit_p, unit_q = _gain_free(path, system)
    D = D0 + float(ctl.kdp) * unit_p + float(ctl.kdq) * unit_q
    return _with_damping(path, (domega, D, G, R, S, T))


def _with_damping(path: _Path, parts: tuple[np.ndarray, ...]) -> ModalCoefficients:
    domega, D, G, R, S, T = parts
    if "P" not in path.extra:
        path.extra["P"] = np.zeros_like(T)  # every quadratic term carries a rate
        path.extra["p_static"] = -path.sdd / path.wp2
    tensors = {"P": path.extra["P"], "R": R, "S": S, "T": T, "D": D, "G": G}
    return ModalCoefficients(
        t=path.t,
        s=path.s,
        sdot=path.sd,
        sddot=path.sdd,
        omega=path.omega,
        domega=domega,
        phi=path.phi,
        tensors=tensors,
        p_static=path.extra["p_static"],
        tip=path.tip,
    )


def gammas_on(
    path: _Path, system: System, ctl: Any, rows: np.ndarray, weight: np.ndarray, key: Any
) -> np.ndarray:
    """``weight`` times :func:`gammas` of ``rows`` at the gains of ``ctl``, from memoised parts.

    The coefficients are linear in the table's columns and the columns affine in the gains
    (:func:`_gain_free`), so ``gamma = gamma_0 + K_dp gamma_p + K_dq gamma_q``; ``key`` names
    ``rows`` and ``weight`` in the memo.
    """
    memo = ("gammas", system.formulation, key)
    if memo not in path.extra:
        (domega, D0, G, R, S, T), unit_p, unit_q = _gain_free(path, system)
        z3, zn = np.zeros_like(T), np.zeros_like(G)
        zo = np.zeros_like(domega)
        path.extra[memo] = tuple(
            gammas(_with_damping(path, parts), rows) * weight
            for parts in (
                (domega, D0, G, R, S, T),
                (zo, unit_p, zn, z3, z3, z3),
                (zo, unit_q, zn, z3, z3, z3),
            )
        )
    g0, gp, gq = path.extra[memo]
    return g0 + float(ctl.kdp) * gp + float(ctl.kdq) * gq


def modal_coefficients(
    system: System,
    motion: Motion,
    t: np.ndarray,
    controller: Any = None,
    t_end: float | None = None,
) -> ModalCoefficients:
    """Modes, frequencies and slow-flow coefficients at the times ``t`` (vectorised).

    At each time the modes are those of the linearisation at rest at ``s(t)`` with the effective
    springs ``omega^2 - K(t)`` (symmetric: ``K_0 Phi = M_0 Phi Omega^2``, ``Phi^T M_0 Phi = I``);

    p mode is ``e_p / sqrt(m)``. In modal coordinates the equations are ``u'' + Omega^2 u =
    -D u' - G u + Phi^T N`` with ``D = Phi^T C Phi + 2 Phi^T M_0 Phi'`` (gyroscopic speed terms,
    damping gains, moving modes: Nelson's formula ``(Phi^T M_0 Phi')_kj = Phi_k^T (K_0' - Omega_j^2
    M_0') Phi_j / (Omega_j^2 - Omega_k^2)``, diagonal ``-(Phi^T M_0' Phi)_kk / 2``) and ``G = Phi^T
    K_eps Phi`` (the ``s''`` and ``s'^2`` stiffness terms of (3.1)). ``N``
    (:func:`quadratic_forces`) is bilinear in the modal displacements, velocities and
    accelerations: the tensors ``R, S, T`` (``P = 0``: every quadratic term carries a rate).

    Parameters
    ----------
    system : System
        The plant.
    motion : Motion
        Cart motion.
    t : numpy.ndarray
        Times (units of tau).
    controller : ConstantGains or InternalResonanceController, optional
        Gains (default none).
    t_end : float, optional
        End of the gain schedule (default ``max(t)``).

    Returns
    -------
    ModalCoefficients
    """
    t = np.ascontiguousarray(t, dtype=float)
    ctl = controller if controller is not None else ConstantGains()
    path = _path(system, motion, ctl, t, float(t_end if t_end is not None else t[-1]))
    return coefficients_on(path, system, ctl)


def _segments(motion: Motion, t_end: float) -> list[tuple[float, float]]:
    cuts = sorted({0.0, t_end, *[float(b) for b in motion.breaks if 0.0 < b < t_end]})
    return [(a, b) for a, b in itertools.pairwise(cuts) if b - a > 1e-9 * max(1.0, t_end)]


def _grid(
    segs: list[tuple[float, float]], dt: float, refine: int, least: int
) -> tuple[np.ndarray, ...]:
    """Split each piece of the motion into ``n`` intervals of at most ``dt`` (at least ``least``).

    Returns the times (``refine`` per interval, the ends nudged inward for the one-sided s''),
    the piece of each time, ``n`` and the spacing per piece.
    """
    times, seg, ns, hs = [], [], [], []
    for j, (a, b) in enumerate(segs):
        n = max(least, math.ceil((b - a) / dt - 1e-9))
        hh = (b - a) / n
        tt = a + (hh / refine) * np.arange(refine * n + 1)
        eps = 1e-9 * (b - a)
        tt[0] += eps
        tt[-1] -= eps
        times.append(tt)
        seg.append(np.full(tt.size, j))
        ns.append(n)
        hs.append(hh)
    return np.concatenate(times), np.concatenate(seg), np.array(ns, dtype=np.int64), np.array(hs)


def gammas(co: ModalCoefficients, rows: np.ndarray) -> np.ndarray:
    """Complex coefficient of every kept table row at every time of ``co``, ``(t, rows)``."""
    tab = compiled_table()
    where = np.full(tab.eq.size, -1, dtype=np.int64)
    where[rows] = np.arange(rows.size)
    return _gammas_kernel(
        co.columns(),
        np.ascontiguousarray(co.omega[:, :N_RES]),
        where,
        rows.size,
        tab.term_row,
        tab.term_col,
        tab.term_c,
        tab.term_om,
    )


@njit(cache=True)
def _gammas_kernel(cols, om, where, nrows, term_row, term_col, term_c, term_om):
    nt = cols.shape[0]
    nm = om.shape[1]
    # integer powers Omega_k^p, -4 <= p <= 4 (the table has -1..2)
    pw = np.ones((nt, nm, 9))
    for a in range(nt):
        for k in range(nm):
            for e in range(1, 5):
                pw[a, k, 4 + e] = pw[a, k, 3 + e] * om[a, k]
                pw[a, k, 4 - e] = 1.0 / pw[a, k, 4 + e]
    ip = np.empty(term_om.shape, dtype=np.int64)
    for q in range(term_row.size):
        for k in range(nm):
            e = round(term_om[q, k])
            if abs(e - term_om[q, k]) > 0 or abs(e) > 4:
                raise ValueError("the term table has a power of Omega outside -4..4")
            ip[q, k] = 4 + e
    out = np.zeros((nt, nrows), dtype=np.complex128)
    for q in range(term_row.size):
        w = where[term_row[q]]
        if w < 0:
            continue
        c = term_col[q]
        for a in range(nt):
            f = cols[a, c]
            for k in range(nm):
                f *= pw[a, k, ip[q, k]]
            out[a, w] += f * term_c[q]
    return out


def quadratic_gammas(
    co: ModalCoefficients, rows: np.ndarray, kappa: np.ndarray | None = None
) -> np.ndarray:
    """Coefficients of quadratic table rows computed directly from the tensors, ``(t, rows)``.

    Row ``A_i^(c_i) A_j^(c_j)`` of equation k: ``sum X_kab / (2 i Omega_k)`` over the orderings
    of the two factors, ``X_kab = P_kab + R_kab l_b + S_kab l_a l_b + T_kab w_b`` with ``l =
    i Omega + kappa``, ``w = -Omega^2 + 2 i Omega kappa`` (conjugated for a conjugated factor):
    the rates of ``u = A e^{i theta} + cc`` when ``A' = kappa A``. With ``kappa = 0`` these are
    the stored table's coefficients (a test compares); with ``kappa`` the linear diagonal rate of
    each mode (its damping and frequency shift) they are first order in the damping too.
    """
    tab = compiled_table()
    om = np.ascontiguousarray(co.omega[:, :N_RES])
    kap = np.zeros(om.shape, dtype=complex) if kappa is None else np.ascontiguousarray(kappa)
    te = co.tensors
    return _quad_kernel(
        te["P"], te["R"], te["S"], te["T"], om, kap, tab.eq[rows], tab.f1[rows], tab.f2[rows]
    )


@njit(cache=True)
def _quad_kernel(P, R, S, T, om, kap, eq, f1, f2):
    nt = om.shape[0]
    nr = eq.size
    out = np.zeros((nt, nr), dtype=np.complex128)
    for a in range(nt):
        for r in range(nr):
            k = eq[r]
            acc = 0.0j
            for o in range(2):
                if o == 1 and f1[r, 0] == f2[r, 0] and f1[r, 1] == f2[r, 1]:
                    break  # A_i^2: one ordering
                i, ci = (f1[r, 0], f1[r, 1]) if o == 0 else (f2[r, 0], f2[r, 1])
                j, cj = (f2[r, 0], f2[r, 1]) if o == 0 else (f1[r, 0], f1[r, 1])
                li = 1j * om[a, i] + kap[a, i]
                lj = 1j * om[a, j] + kap[a, j]
                wj = -(om[a, j] ** 2) + 2j * om[a, j] * kap[a, j]
                if ci:
                    li = np.conj(li)
                if cj:
                    lj = np.conj(lj)
                    wj = np.conj(wj)
                acc += P[a, k, i, j] + R[a, k, i, j] * lj + S[a, k, i, j] * li * lj
                acc += T[a, k, i, j] * wj
            out[a, r] = acc / (2j * om[a, k])
    return out
