"""Exact kinematics (``formulation = "large_amplitude"``): tables and compiled assembly.

The beam is an inextensible Euler-Bernoulli cantilever with the arc length ``x`` as material
coordinate; ``v = phi.alpha`` is the transverse displacement and the axial one follows from
inextensibility, ``u(x) = -1/2 int_0^x v'^2`` (second order, enough for the fourth-order energies).
To fourth order in the beam coordinates (Crespo da Silva and Glynn, 1978; ``docs/model.md``,
"Exact kinematics")

    T_b = 1/2 int (v_t^2 + u_t^2) dx,        u_t(x) = -int_0^x v' v_t' = -sum_a A_ia(x) ...
    V_b = 1/2 c int v''^2 (1 + v'^2) dx       (c = stiffness_scale)

so that the beam's mass matrix is ``I + M_u(alpha)`` with ``M_u[i, j] = sum_ab T_iajb alpha_a
alpha_b`` and its convective force ``h_i = sum_ajb T_iajb alpha_a alpha_j' alpha_b'``
(``T_iajb = sum_r (B_r)_ia (B_r)_jb``, :func:`gram_factors`: O(R n^2) per call), where

    A_ij(x) = int_0^x phi_i' phi_j' dxi,      T_iajb = int_0^1 A_ia(x) A_jb(x) dx

(``T`` is tabulated once, :func:`tables`). The cart rides the deformed beam at arc length s(t):
``r_c = (s + u(s), v(s))``; the mass sits at ``r_m = r_c + p t + q n`` with ``t = (cos theta,
sin theta)``, ``n = (-sin theta, cos theta)`` and ``theta = a + a^3/6``, ``a = v'(s)`` (the
series of ``asin v'`` to the order of the energies; the frame is an exact rotation, so ``t`` and
``n`` stay orthonormal at any slope). Lagrange's equations of the particle are ``m J^T (J x'' +
a_0)``, ``J = d r_m / d x``; the whole system reads

    [blockdiag(0, 0, I + M_u) + m J^T J] x'' = f,
    f = -(0, 0, K alpha + c grad V_4 + G + h) - m J^T (a_0 + g e_y) + (F_p, F_q, 0),

which is positive definite for every state (``I + M_u >= I`` on the beam block, ``t`` and ``n``
independent on the mass block). ``A(s)`` is evaluated in closed form from the modes' ODE
``phi'''' = k^4 phi`` (:func:`slope_gram`); the velocity-independent and -dependent parts of
``a_0`` are built from the 2-vectors of :func:`kinematics`.

Only the clamped-free basis is supported: an inextensible beam held axially at both ends cannot
deflect (the other supports need the stretching nonlinearity instead).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .basis import Basis, ModeBasis
from .supports import allowing

__all__ = ["EXACT_HEADER", "check_supported", "quadrature_nodes", "tables"]

#: Scalars at the start of the large-amplitude section of the kernel's ``par``:
#: ``stiffness_scale``, the number of quadrature nodes ``Ng`` for the curvature term and the
#: number ``R`` of factors of ``T`` (:func:`gram_factors`); then ``phi''(0)``, ``phi'''(0)``
#: (n each), the factors ``B_r`` (R x n x n), the Gauss-Legendre weights (Ng) and the tables
#: ``phi'``, ``phi''`` at the nodes (Ng x n each), and the same two transposed (n x Ng each).
EXACT_HEADER = ("stiffness_scale", "nodes", "factors")


def check_supported(basis: ModeBasis, load: str) -> None:
    """Refuse what the large-amplitude formulation does not model.

    Parameters
    ----------
    basis : ModeBasis
        The Galerkin basis: a :class:`~beamcart.model.basis.Basis` of a support whose registry
        entry allows the formulation (:data:`beamcart.model.supports.SUPPORTS`: the
        clamped-free one).
    load : str
        :attr:`beamcart.params.System.load` (``"spring_mass"`` or ``"force"``).

    Raises
    ------
    ValueError
        For another basis or the ``"rigid_mass"`` load.
    """
    ok = allowing(lambda s: s.allows(formulation="large_amplitude"))
    if not (isinstance(basis, Basis) and basis.kind in ok):
        raise ValueError(
            "formulation = 'large_amplitude' models an inextensible cantilever (the closed-form "
            f"modes of boundary = {' or '.join(map(repr, ok))}); a beam held axially at both "
            "ends must stretch to deflect, which this formulation does not model"
        )
    if load not in ("spring_mass", "force"):
        raise ValueError(
            "formulation = 'large_amplitude' supports load = 'spring_mass' or 'force', "
            f"not {load!r}"
        )


def quadrature_nodes(k_max: float) -> int:
    """Gauss-Legendre nodes for the curvature term ``int v''^2 v'^2``: ``16 + 2 k_max``.

    The integrand is a product of four modes, oscillating with wavenumbers up to ``4 k_max``;
    ``Ng >= 2 k_max + 16`` makes the rule exact to rounding (``tests/test_large_amplitude.py``).
    """
    return 16 + 2 * math.ceil(k_max)


@njit(cache=True, inline="always")
def scratch_size(par, o, n):
    """Floats of scratch one large-amplitude call needs (:func:`beam_terms`, :func:`kinematics`).

    ``M_u`` (n^2), ``h``, ``grad V_4`` (n each), ``J`` (2 (n + 2)), ``A(s)`` (n^2), the third
    derivatives at ``s`` (n) and the beam terms' ``2 n + 2 Ng``; ``Ng`` is read from
    ``par[o + 1]``.
    """
    return 2 * n * n + 7 * n + 4 + 2 * int(par[o + 1])


def _cumulative_slopes(basis: Basis, panels: int = 64, order: int = 16) -> tuple[np.ndarray, ...]:
    """``A_ij(x)`` at composite Gauss-Legendre nodes, with the nodes and weights.

    Each panel integrates phi_i' phi_j' cumulatively with the exact integration matrix of its
    Lagrange interpolant (degree ``order - 1``), so ``A`` is accurate to rounding.
    """
    g, wg = np.polynomial.legendre.leggauss(order)
    # S[k, l] = int_{-1}^{g_k} L_l(xi) dxi (Lagrange basis on the nodes g)
    V = np.polynomial.legendre.legvander(g, order - 1)
    coef = np.linalg.inv(V)  # columns: Legendre coefficients of L_l
    S = np.zeros((order, order))
    for l in range(order):
        integ = np.polynomial.legendre.legint(coef[:, l], lbnd=-1.0)
        S[:, l] = np.polynomial.legendre.legval(g, integ)
    h = 1.0 / panels
    x = (np.arange(panels)[:, None] + 0.5 * (g[None, :] + 1.0)) * h
    w = np.broadcast_to(0.5 * h * wg, x.shape)
    f1 = basis.eval(x.ravel(), 1).reshape(panels, order, -1)
    prod = f1[:, :, :, None] * f1[:, :, None, :]  # (panels, order, n, n)
    local = 0.5 * h * np.einsum("kl,plij->pkij", S, prod)
    full = 0.5 * h * np.einsum("l,plij->pij", wg, prod)
    start = np.concatenate([np.zeros((1, *full.shape[1:])), np.cumsum(full, axis=0)[:-1]])
    A = local + start[:, None]
    n = f1.shape[2]
    return x.ravel(), w.ravel(), A.reshape(-1, n, n)


def gram_factors(w: np.ndarray, A: np.ndarray, rtol: float = 1e-15) -> np.ndarray:
    """Factors ``B_r`` (symmetric n x n) with ``T_iajb = sum_r (B_r)_ia (B_r)_jb``.

    ``T`` is a Gram matrix over the index pairs ``(i, a)``, ``T = int A(x) A(x)^T dx``; its
    eigenvalues fall fast (38 of the 256 exceed ``1e-16`` of the largest at n = 16, 10 of 16 at
    n = 4), so the kernel keeps those above ``rtol`` and costs ``O(R n^2)`` instead of
    ``O(n^4)`` per call.

    Parameters
    ----------
    w : numpy.ndarray
        Quadrature weights, ``(Ng,)``.
    A : numpy.ndarray
        ``A_ij(x_g)``, ``(Ng, n, n)``.
    rtol : float
        Eigenvalues below ``rtol`` times the largest are dropped.

    Returns
    -------
    numpy.ndarray
        ``(R, n, n)``: ``sqrt(lambda_r)`` times the eigenvectors, largest first.
    """
    n = A.shape[1]
    flat = A.reshape(-1, n * n)
    T = np.einsum("g,gp,gq->pq", w, flat, flat)
    lam, vec = np.linalg.eigh(0.5 * (T + T.T))
    keep = lam > rtol * lam[-1]
    B = (vec[:, keep] * np.sqrt(lam[keep])).T.reshape(-1, n, n)
    return np.ascontiguousarray(0.5 * (B + B.transpose(0, 2, 1))[::-1])


def tables(basis: Basis, stiffness_scale: float) -> np.ndarray:
    """Build the large-amplitude section of the kernel's parameters (:data:`EXACT_HEADER`).

    Parameters
    ----------
    basis : Basis
        Clamped-free modes (:func:`check_supported`).
    stiffness_scale : float
        Factor on EI (:attr:`beamcart.params.System.stiffness_scale`); scales ``V_4``.

    Returns
    -------
    numpy.ndarray
        ``3 + 2 n + R n^2 + Ng (1 + 4 n)`` floats.
    """
    _, wA, A = _cumulative_slopes(basis)
    B = gram_factors(wA, A)
    ng = quadrature_nodes(float(basis.k[-1]))
    xg, wg = np.polynomial.legendre.leggauss(ng)
    xg = 0.5 * (xg + 1.0)
    wg = 0.5 * wg
    d1 = basis.eval(xg, 1)
    d2 = basis.eval(xg, 2)
    out = [
        np.array([stiffness_scale, float(ng), float(B.shape[0])]),
        basis.eval(0.0, 2),
        basis.eval(0.0, 3),
        B.ravel(),
        wg,
        d1.ravel(),
        d2.ravel(),
        d1.T.ravel(),
        d2.T.ravel(),
    ]
    return np.ascontiguousarray(np.concatenate(out))


@njit(cache=True, inline="always")
def _third(k, ek, sigma, a, den, x):
    """Phi''' of a clamped mode from its :func:`beamcart.basis.mode_eval` constants."""
    y = k * x
    ey = math.exp(-y)
    rc = (ek / ey + ey * ek) / den
    return k * k * k * (-ey + a * rc - math.sin(y) - sigma * math.cos(y))


@njit(cache=True)
def slope_gram(s, k, par, mc0, o, ph, A, f3):
    """``A_ij(s) = int_0^s phi_i' phi_j' dx`` in closed form, into ``A`` (n x n).

    From ``phi'''' = lam phi`` (``lam = k^4``) and integration by parts, for ``i != j``

        (lam_j - lam_i) A_ij = [phi_i''' phi_j'' - phi_i'' phi_j''' + lam_j phi_i' phi_j
                                - lam_i phi_i phi_j']_0^s,

    and, differentiating that identity along the family of the mode's closed form in ``k``,

        4 k^3 A_ii = [(-phi'' phi''' + x (phi'''^2 - 2 lam phi phi'' + lam phi'^2)) / k
                      + 3 k^3 phi phi']_0^s.

    Numba-compiled. ``ph`` holds phi, phi', phi'' at ``s``; ``par[mc0 + 4 i ...]`` the mode
    constants, ``par[o + 3 ...]`` phi''(0) and phi'''(0). Writes phi''' at ``s`` into ``f3``
    (n) and returns it.
    """
    n = k.size
    for i in range(n):
        c = mc0 + 4 * i
        f3[i] = _third(k[i], par[c], par[c + 1], par[c + 2], par[c + 3], s)
    z2 = o + 3
    z3 = o + 3 + n
    for i in range(n):
        li = k[i] ** 4
        for j in range(i):
            lj = k[j] ** 4
            num = (
                f3[i] * ph[2, j]
                - ph[2, i] * f3[j]
                - (par[z3 + i] * par[z2 + j] - par[z2 + i] * par[z3 + j])
                + lj * ph[1, i] * ph[0, j]
                - li * ph[0, i] * ph[1, j]
            )
            v = num / (lj - li)
            A[i, j] = v
            A[j, i] = v
        ki = k[i]
        f0, f1, f2 = ph[0, i], ph[1, i], ph[2, i]
        A[i, i] = (
            (-f2 * f3[i] + s * (f3[i] * f3[i] - 2.0 * li * f0 * f2 + li * f1 * f1)) / ki
            + 3.0 * ki**3 * f0 * f1
            + par[z2 + i] * par[z3 + i] / ki
        ) / (4.0 * ki**3)
    return f3


@njit(cache=True)
def beam_terms(y, par, o, n, Mb, hb, gb, buf):
    """Beam parts: ``Mb = M_u`` (n x n), ``hb = h`` and ``gb = c grad V_4`` (n each).

    Also returns ``(1/2 alpha'^T M_u alpha', V_4)`` for the energy. ``buf`` is scratch of at
    least ``2 n + 2 Ng`` floats (:func:`scratch_size`). Numba-compiled.

    Every inner loop runs over contiguous memory and updates independent entries, so that it
    vectorises without reordering a sum: ``u_r = B_r alpha`` is accumulated column by column
    (the factors are symmetric, so the column ``a`` of ``B_r`` is its contiguous row ``a``),
    and ``v'``, ``v''`` at all the nodes node-wise from the transposed tables. Each entry is the
    same sum, in the same order, as the dot products it replaces.
    """
    scale = par[o]
    ng = int(par[o + 1])
    nr = int(par[o + 2])
    t0 = o + 3 + 2 * n
    w0 = t0 + nr * n * n
    d10 = w0 + ng
    # views indexed by loop counters only (no negative-index fix-up in the inner loops)
    fac = par[t0:w0].reshape((nr, n, n))
    wts = par[w0:d10]
    d1 = par[d10 : d10 + ng * n].reshape((ng, n))
    d2 = par[d10 + ng * n : d10 + 2 * ng * n].reshape((ng, n))
    e1 = par[d10 + 2 * ng * n : d10 + 3 * ng * n].reshape((n, ng))  # transposed tables
    e2 = par[d10 + 3 * ng * n : d10 + 4 * ng * n].reshape((n, ng))
    al = y[2 : 2 + n]
    ad = y[n + 4 :]
    for i in range(n):
        hb[i] = 0.0
        gb[i] = 0.0
        for j in range(n):
            Mb[i, j] = 0.0
    u = buf[:n]
    z = buf[n : 2 * n]
    v1 = buf[2 * n : 2 * n + ng]
    v2 = buf[2 * n + ng : 2 * n + 2 * ng]
    for r in range(nr):
        for i in range(n):
            u[i] = 0.0
            z[i] = 0.0
        for a in range(n):
            xa = al[a]
            ya = ad[a]
            for i in range(n):
                bv = fac[r, a, i]
                u[i] += bv * xa
                z[i] += bv * ya
        qd = 0.0
        for i in range(n):
            qd += z[i] * ad[i]
        for i in range(n):
            ui = u[i]
            hb[i] += ui * qd
            for j in range(i + 1):
                Mb[i, j] += ui * u[j]
    for i in range(n):
        for j in range(i):
            Mb[j, i] = Mb[i, j]
    for g in range(ng):
        v1[g] = 0.0
        v2[g] = 0.0
    for i in range(n):
        ai = al[i]
        for g in range(ng):
            v1[g] += e1[i, g] * ai
            v2[g] += e2[i, g] * ai
    v4 = 0.0
    for g in range(ng):
        x1 = v1[g]
        x2 = v2[g]
        wg = wts[g] * scale
        v4 += 0.5 * wg * x1 * x1 * x2 * x2
        c1 = wg * x1 * x2 * x2
        c2 = wg * x2 * x1 * x1
        for i in range(n):
            gb[i] += c2 * d2[g, i] + c1 * d1[g, i]
    tu = 0.0
    for i in range(n):
        for j in range(n):
            tu += 0.5 * ad[i] * Mb[i, j] * ad[j]
    return tu, v4


@njit(cache=True)
def kinematics(y, par, k, ph, o, mc0, s, sd, sdd, th, vt, a1, c2, J, A, f3):
    """Compute the mass's kinematics at one state: fill ``J`` (2 x (n + 2)), return 2-vectors.

    Returns ``(vrel_x, vrel_y, a0_x, a0_y, rs_x, rs_y, dr_x, dr_y)``: the velocity relative to
    the cart motion ``J x'``, the velocity-product acceleration ``a_0`` (``r_m'' = J x'' +
    a_0``), ``r_s = d r_m / d s`` and ``s' (d/ds)(J x') + s'^2 r_ss + s'' r_s`` (what the drive's
    power needs). ``A`` (n x n) and ``f3`` (n) are scratch for :func:`slope_gram`.
    Numba-compiled; ``docs/model.md``, "Exact kinematics".
    """
    n = k.size
    slope_gram(s, k, par, mc0, o, ph, A, f3)
    p = y[0]
    q = y[1]
    pd = y[n + 2]
    qd = y[n + 3]
    a = th
    ad = a1
    b = c2
    b3 = 0.0
    c2d = 0.0
    w = 0.0
    q2 = 0.0
    for i in range(n):
        al = y[2 + i]
        ald = y[n + 4 + i]
        b3 += f3[i] * al
        c2d += ph[2, i] * ald
        aa = 0.0
        aad = 0.0
        for j in range(n):
            aa += A[i, j] * y[2 + j]
            aad += A[i, j] * y[n + 4 + j]
        w += aa * ald
        q2 += aad * ald
        J[0, 2 + i] = -aa  # completed below
    theta = a + a * a * a / 6.0
    tha = 1.0 + 0.5 * a * a
    thaa = a
    c = math.cos(theta)
    sn = math.sin(theta)
    tx, ty = c, sn
    nx, ny = -sn, c
    ex = p * nx - q * tx
    ey = p * ny - q * ty
    px = p * tx + q * nx  # offset p t + q n
    py = p * ty + q * ny
    J[0, 0] = tx
    J[1, 0] = ty
    J[0, 1] = nx
    J[1, 1] = ny
    for i in range(n):
        g = tha * ph[1, i]
        J[0, 2 + i] += g * ex
        J[1, 2 + i] = ph[0, i] + g * ey
    om = tha * ad
    vx = pd * tx + qd * nx + om * ex - w
    vy = pd * ty + qd * ny + om * ey + vt
    ux = pd * nx - qd * tx  # p' n - q' t
    uy = pd * ny - qd * ty
    convx = 2.0 * om * ux - om * om * px + thaa * ad * ad * ex - q2
    convy = 2.0 * om * uy - om * om * py + thaa * ad * ad * ey
    rsx = 1.0 - 0.5 * a * a + tha * b * ex
    rsy = a + tha * b * ey
    ce = thaa * b * ad + tha * c2d
    cp = tha * tha * ad * b
    jsx = tha * b * ux + ce * ex - cp * px - a * ad
    jsy = tha * b * uy + ce * ey - cp * py + ad
    ce2 = thaa * b * b + tha * b3
    cp2 = tha * tha * b * b
    rssx = -a * b + ce2 * ex - cp2 * px
    rssy = b + ce2 * ey - cp2 * py
    drx = sd * jsx + sd * sd * rssx + sdd * rsx
    dry = sd * jsy + sd * sd * rssy + sdd * rsy
    a0x = convx + sd * jsx + drx
    a0y = convy + sd * jsy + dry
    return vx, vy, a0x, a0y, rsx, rsy, drx, dry
