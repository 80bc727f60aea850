"""``formulation = "large_amplitude"``: exact kinematics (issue #15, ``docs/model.md``).

Sources: the fourth-order energies of the inextensible cantilever are those of Crespo da Silva
and Glynn (J. Struct. Mech. 6, 1978); the backbone coefficients are checked against the
quadrature of the same modes and the closed-form frequency-amplitude relation of the Duffing
oscillator with inertia nonlinearity (Nayfeh and Mook, Nonlinear Oscillations, 1979, sec. 4.1).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import sympy as sp
from _modelcheck import integrate_with_work, moving_profile
from numpy.testing import assert_allclose

from beamcart import ConstantGains, Stationary, System
from beamcart.model.basis import cantilever
from beamcart.model.kernel import make_kernel

LA = "large_amplitude"


def _cheb_gram(n: int, deg: int = 160):
    """``A_ij(x) = int_0^x phi_i' phi_j'`` as Chebyshev series, and ``T_iajb = int A_ia A_jb``.

    Independent of the kernel's closed form and its Gauss-Legendre panels: Chebyshev
    interpolation of the products on [0, 1] (degree ``deg``, converged to rounding for n <= 3),
    integrated term by term.
    """
    C = np.polynomial.chebyshev.Chebyshev
    b = cantilever(n)
    xs = 0.5 * (1.0 - np.cos(np.pi * (np.arange(deg + 1) + 0.5) / (deg + 1)))
    d1 = b.eval(xs, 1)
    A = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            fit = C.fit(xs, d1[:, i] * d1[:, j], deg, domain=[0, 1])
            A[i][j] = fit.integ(lbnd=0.0)
    T = np.zeros((n, n, n, n))
    for i in range(n):
        for a in range(n):
            for j in range(n):
                for c in range(n):
                    prod = (A[i][a] * A[j][c]).integ(lbnd=0.0)
                    T[i, a, j, c] = prod(1.0)
    g, w = np.polynomial.legendre.leggauss(200)
    g = 0.5 * (g + 1.0)
    w = 0.5 * w
    f1, f2 = b.eval(g, 1), b.eval(g, 2)
    C4 = np.einsum("g,ga,gb,gc,gd->abcd", w, f2, f2, f1, f1)
    return A, T, C4


@cache
def _lagrange_exact(n: int):
    """Lagrange equations of the large-amplitude Lagrangian, derived by SymPy.

    ``T = |alpha'|^2/2 + T_u + m |r_m'|^2 / 2``, ``V = c (alpha^T K alpha / 2 + V_4) + springs +
    weights``, ``r_m = (s + u(s), v(s)) + p t + q n`` with ``t = (cos th, sin th)``,
    ``th = a + a^3/6``, ``a = v'(s)``, ``u(s) = -alpha^T A(s) alpha / 2`` (``docs/model.md``).
    The modes at ``x = s(t)`` are the printed closed form in ``x`` (SymPy differentiates
    through s(t)); ``A_ij(s)`` enters as an undefined function whose derivatives SymPy replaces
    by ``phi_i' phi_j'`` and its x-derivative, and whose value is an input (from the Chebyshev
    series of :func:`_cheb_gram`). Returns a lambdified function -> (M, f) with M x'' = f.
    """
    _, T, C4 = _cheb_gram(n)
    t = sp.symbols("t")
    m, wp2, wq2, pe, qe, Kp, Kq, Kdp, Kdq, g, cs = sp.symbols("m wp2 wq2 pe qe Kp Kq Kdp Kdq g cs")
    s = sp.Function("s")(t)
    p = sp.Function("p")(t)
    q = sp.Function("q")(t)
    a = [sp.Function(f"a{i}")(t) for i in range(n)]
    x = sp.symbols("x")
    ks = [sp.Float(k, 30) for k in cantilever(n).k]
    F = []
    for k in ks:
        sig = (sp.cos(k) + sp.cosh(k)) / (sp.sin(k) + sp.sinh(k))
        F.append(sp.cosh(k * x) - sp.cos(k * x) - sig * (sp.sinh(k * x) - sp.sin(k * x)))
    Afun = [[sp.Function(f"A{i}{j}") for j in range(n)] for i in range(n)]
    v_s = sum(a[i] * F[i].subs(x, s) for i in range(n))
    slope = sum(a[i] * sp.diff(F[i], x).subs(x, s) for i in range(n))
    u_s = -sum(a[i] * a[j] * Afun[min(i, j)][max(i, j)](s) for i in range(n) for j in range(n)) / 2
    th = slope + slope**3 / 6
    rx = s + u_s + p * sp.cos(th) - q * sp.sin(th)
    ry = v_s + p * sp.sin(th) + q * sp.cos(th)
    Tm = m * (rx.diff(t) ** 2 + ry.diff(t) ** 2) / 2
    ad = [ai.diff(t) for ai in a]
    Tb = sum(v**2 for v in ad) / 2
    Tu = (
        sum(
            T[i, aa, j, bb] * a[aa] * a[bb] * ad[i] * ad[j]
            for i in range(n)
            for aa in range(n)
            for j in range(n)
            for bb in range(n)
        )
        / 2
    )
    U = cs * sum(ks[i] ** 4 * a[i] ** 2 for i in range(n)) / 2
    V4 = (
        cs
        * sum(
            C4[i, j, k, l] * a[i] * a[j] * a[k] * a[l]
            for i in range(n)
            for j in range(n)
            for k in range(n)
            for l in range(n)
        )
        / 2
    )
    Gi = sp.symbols(f"G0:{n}")
    Vg = m * g * ry + sum(Gi[i] * a[i] for i in range(n))
    Vm = m * wp2 * (p - pe) ** 2 / 2 + m * wq2 * (q - qe) ** 2 / 2
    L = Tb + Tu + Tm - U - V4 - Vm - Vg
    coords = [p, q, *a]
    Q = [m * (Kp * (p - pe) - Kdp * p.diff(t)), m * (Kq * (q - qe) - Kdq * q.diff(t))] + [0] * n
    eqs = [sp.diff(sp.diff(L, c.diff(t)), t) - sp.diff(L, c) - Q[j] for j, c in enumerate(coords)]

    X = sp.symbols(f"X0:{n + 2}")
    V = sp.symbols(f"V0:{n + 2}")
    Acc = sp.symbols(f"Acc0:{n + 2}")
    S, Sd, Sdd = sp.symbols("S Sd Sdd")
    Aval = sp.symbols(f"Av0:{n * n}")
    subs2 = {}
    for i in range(n):
        for j in range(i, n):
            prod = sp.diff(F[i], x) * sp.diff(F[j], x)
            subs2[sp.Derivative(Afun[i][j](s), (s, 2))] = sp.diff(prod, x).subs(x, s)
    subs1 = {}
    for i in range(n):
        for j in range(i, n):
            prod = sp.diff(F[i], x) * sp.diff(F[j], x)
            subs1[sp.Derivative(Afun[i][j](s), s)] = prod.subs(x, s)
    subs = [(c.diff(t, 2), Acc[j]) for j, c in enumerate(coords)]
    subs += [(s.diff(t, 2), Sdd)]
    subs += [(c.diff(t), V[j]) for j, c in enumerate(coords)]
    subs += [(s.diff(t), Sd)]
    subs += [(c, X[j]) for j, c in enumerate(coords)]
    subs += [(Afun[i][j](s), Aval[i * n + j]) for i in range(n) for j in range(i, n)]
    subs += [(s, S)]
    out = []
    for e in eqs:
        e = e.doit()
        e = e.subs(subs2).subs(subs1)
        out.append(e.subs(subs))
    args = [m, wp2, wq2, pe, qe, Kp, Kq, Kdp, Kdq, g, cs, *Gi, S, Sd, Sdd, *Aval, *X, *V]
    leftover = set().union(*(e.free_symbols for e in out)) - set(args) - set(Acc)
    assert not leftover, leftover
    Mmat = sp.Matrix([[sp.diff(e, A) for A in Acc] for e in out])
    rhs = sp.Matrix([-e.subs(dict.fromkeys(Acc, 0)) for e in out])
    return sp.lambdify(args, (Mmat, rhs), "numpy")


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, pytest.param(3, marks=pytest.mark.heavy)])
def test_kernel_matches_sympy_derivation(n):
    fun = _lagrange_exact(n)
    A_cheb, _, _ = _cheb_gram(n)
    rng = np.random.default_rng(20261222 + n)
    motion = moving_profile()
    b = cantilever(n)
    for _ in range(5):
        sysm = System(
            m=rng.uniform(0.05, 2.0),
            omega_p=rng.uniform(0.5, 8),
            omega_q=rng.uniform(0.5, 8),
            p_e=rng.uniform(-0.1, 0.1),
            q_e=rng.uniform(-0.1, 0.1),
            n_modes=n,
            formulation=LA,
            gravity=rng.uniform(0.0, 2.0),
            stiffness_scale=rng.uniform(0.8, 1.2),
        )
        gains = ConstantGains(
            kp=rng.uniform(-0.2, 0.2),
            kq=rng.uniform(-0.2, 0.2),
            kdp=rng.uniform(0, 1),
            kdq=rng.uniform(0, 1),
        )
        kern = make_kernel(sysm, motion, gains.schedule(sysm, motion, 20.0), gains.kdp, gains.kdq)
        t = rng.uniform(1.0, 19.0)
        # large amplitudes: slopes up to ~1 (where the small-slope mass matrix can break)
        y = rng.normal(scale=0.15, size=2 * (n + 2))
        s, sd, sdd = motion(t)
        assert abs(sd) > 1e-3 and abs(sdd) > 1e-4
        Av = [A_cheb[i][j](s) for i in range(n) for j in range(n)]
        xg, wg = _gl()
        G = sysm.gravity * (wg @ b.eval(xg))
        Msym, fsym = fun(
            sysm.m, sysm.omega_p**2, sysm.omega_q**2, sysm.p_e, sysm.q_e,
            gains.kp, gains.kq, gains.kdp, gains.kdq, sysm.gravity, sysm.stiffness_scale,
            *G, s, sd, sdd, *Av, *y,
        )  # fmt: skip
        Msym = np.array(Msym, dtype=float)
        acc_sym = np.linalg.solve(Msym, np.array(fsym, dtype=float).ravel())
        assert_allclose(kern.mass_matrix(t, y), Msym, rtol=1e-11, atol=1e-11)
        acc = kern.accelerations(t, y)
        assert_allclose(acc, acc_sym, rtol=1e-10, atol=1e-10 * np.max(np.abs(acc_sym)))


def _gl(nodes: int = 64):
    g, w = np.polynomial.legendre.leggauss(nodes)
    return 0.5 * (g + 1.0), 0.5 * w


def _central(kern, t, y0, h):
    """Central differences; the modal displacements step by ``h / k_i^2`` (equal curvature)."""
    N = y0.size
    n = N // 2 - 2
    k = cantilever(n).k
    steps = np.full(N, h)
    steps[2 : n + 2] = h / k**2
    J = np.empty((N, N))
    for j in range(N):
        e = np.zeros(N)
        e[j] = steps[j]
        J[:, j] = (kern.rhs(t, y0 + e) - kern.rhs(t, y0 - e)) / (2.0 * steps[j])
    return J


def _jacobian(kern, t, y0, h):
    """Jacobian of the first-order right-hand side at ``y0``: central differences at h, h/2,
    h/4, Richardson-extrapolated twice (the h^2 and h^4 terms removed; error O(h^6))."""
    d = [_central(kern, t, y0, h / 2**i) for i in range(3)]
    r1 = [(4.0 * d[i + 1] - d[i]) / 3.0 for i in range(2)]
    return (16.0 * r1[1] - r1[0]) / 15.0


def _linear_first_order(system, s, sd=0.0, sdd=0.0):
    """``A`` of ``y' = A y`` from :func:`beamcart.linear.linear_matrices`."""
    from beamcart.model.linear import linear_matrices

    M, C, K = linear_matrices(system, s, sd, sdd)
    nx = M.shape[0]
    A = np.zeros((2 * nx, 2 * nx))
    A[:nx, nx:] = np.eye(nx)
    A[nx:, :nx] = -np.linalg.solve(M, K)
    A[nx:, nx:] = -np.linalg.solve(M, C)
    return A


@pytest.mark.parametrize("n", [1, 4, 16])
def test_linearisation_at_rest_equals_lagrangian(n):
    """Cart at rest, p_e = q_e = 0, no gravity: the Jacobians at equilibrium agree to 1e-12.

    Richardson-extrapolated central differences from h = 1e-3 (:func:`_jacobian`): the
    right-hand side vanishes at the equilibrium, so the rounding error is relative to ``J h``,
    and the truncation error is O(h^6) of the cubic and quintic terms.
    """
    y0 = np.zeros(2 * (n + 2))
    for s in (0.3, 0.8, 1.0):
        jac = {}
        for form in ("lagrangian", LA):
            sysm = System(m=0.7, omega_p=3.0, omega_q=1.7, n_modes=n, formulation=form)
            kern = make_kernel(sysm, Stationary(s=s))
            jac[form] = _jacobian(kern, 0.0, y0, 1e-3)
            assert_allclose(kern.mass_matrix(0.0, y0), make_kernel(
                System(m=0.7, omega_p=3.0, omega_q=1.7, n_modes=n), Stationary(s=s)
            ).mass_matrix(0.0, y0), rtol=1e-14, atol=1e-14)  # fmt: skip
        scale = np.max(np.abs(jac["lagrangian"]))
        assert_allclose(jac[LA], jac["lagrangian"], rtol=0, atol=1e-12 * scale)
        lin = _linear_first_order(
            System(m=0.7, omega_p=3.0, omega_q=1.7, n_modes=n, formulation=LA), s
        )
        assert_allclose(lin, jac[LA], rtol=0, atol=1e-12 * scale)


def _force_jacobian(kern, t, h):
    """``-(K, C)`` of the kernel in the left-hand-side form: the Jacobian of ``f = M x''``.

    At the undeflected state on a moving cart ``x''`` is not zero (the p row is forced by
    ``-m s''``), so the Jacobian of ``x''`` itself also carries ``-M^-1 (dM/dx) x''_0``; that of
    ``f`` does not, and is what (3.1) linearises.
    """

    class _F:
        def rhs(self, t, y):
            nx = y.size // 2
            out = np.zeros_like(y)
            out[nx:] = kern.mass_matrix(t, y) @ kern.rhs(t, y)[nx:]
            return out

    nx = kern.n_modes + 2
    J = _jacobian(_F(), t, np.zeros(2 * nx), h)
    return -J[nx:, :nx], -J[nx:, nx:]


@pytest.mark.parametrize("n", [1, 3])
def test_linearisation_on_a_moving_cart_has_the_frame_terms(n):
    """With s', s'' != 0 the kernel's K and C equal linear_matrices with frame_terms.

    Richardson-extrapolated central differences from h = 1e-4 (:func:`_jacobian`); f does not
    vanish on a moving cart, so rounding limits the check to 1e-10 relative.
    """
    from beamcart.model.linear import linear_matrices

    motion = moving_profile()
    for t in (3.0, 7.5):
        s, sd, sdd = motion(t)
        sysm = System(m=0.7, omega_p=3.0, omega_q=1.7, n_modes=n, formulation=LA)
        kern = make_kernel(sysm, motion)
        K, C = _force_jacobian(kern, t, 1e-4)
        M0, C0, K0 = linear_matrices(sysm, s, sd, sdd)
        assert_allclose(kern.mass_matrix(t, np.zeros(2 * (n + 2))), M0, rtol=0, atol=1e-13)
        scale = np.max(np.abs(K0))
        assert_allclose(K, K0, rtol=0, atol=1e-10 * scale)
        assert_allclose(C, C0, rtol=0, atol=1e-10 * np.max(np.abs(C0)))
        # without the frame terms they differ at the order of m s'
        _, Cl, _Kl = linear_matrices(System(m=0.7, omega_p=3.0, omega_q=1.7, n_modes=n), s, sd, sdd)
        assert np.max(np.abs(Cl - C)) > 0.05 * sysm.m * abs(sd)


def _backbone_coefficients(mode: int, n: int = 3):
    """``(alpha_1, alpha_2, kappa)`` of one mode: ``u'' + w^2 u + alpha_1 u^3 + alpha_2 (u^2 u''
    + u u'^2) = 0`` with ``alpha_1 = 2 int phi''^2 phi'^2`` (curvature) and ``alpha_2 = int
    (int_0^x phi'^2)^2`` (inertia), and the frequency-amplitude coefficient ``kappa = 3
    alpha_1 / (8 w^2) - alpha_2 / 4`` of ``Omega = w (1 + kappa A^2)`` (harmonic balance; Nayfeh
    and Mook 1979, sec. 4.1; Crespo da Silva and Glynn 1978), from the Chebyshev quadrature of
    :func:`_cheb_gram`.
    """
    _A, T, C4 = _cheb_gram(n)
    i = mode - 1
    a1 = 2.0 * C4[i, i, i, i]
    a2 = T[i, i, i, i]
    w = cantilever(n).k[i] ** 2
    return a1, a2, 3.0 * a1 / (8.0 * w**2) - a2 / 4.0


def _free_frequency(n: int, mode: int, amplitude: float, periods: int = 40) -> float:
    """Frequency of free vibration of the bare cantilever started in one mode at rest.

    ``load = "force"`` with no gravity: the beam alone. Upward zero crossings of that mode's
    coordinate, located on the dense output (DOP853, rtol 1e-12), averaged over ``periods``.
    """
    from scipy.integrate import solve_ivp

    sysm = System(m=1.0, n_modes=n, formulation=LA, load="force")
    kern = make_kernel(sysm, Stationary(s=0.5))
    y0 = np.zeros(2 * (n + 2))
    y0[1 + mode] = amplitude
    w = cantilever(n).k[mode - 1] ** 2
    t_end = 2.0 * np.pi / w * (periods + 1.5)

    def cross(t, y):
        return y[1 + mode]

    cross.direction = 1.0
    sol = solve_ivp(
        kern.rhs, (0.0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-14, events=cross
    )
    tc = sol.t_events[0]
    return 2.0 * np.pi * (len(tc) - 1) / (tc[-1] - tc[0])


def test_backbone_coefficients_are_the_published_ones():
    """Quadrature of the modes gives the published first-mode coefficients.

    Malatkar (2003, Virginia Tech PhD thesis) and Nayfeh and Pai (Linear and Nonlinear
    Structural Mechanics, 2004) quote ``alpha_1 = 40.44`` and ``alpha_2 = 4.597`` for the first
    mode of the cantilever normalised to ``int phi^2 = 1`` (to the four digits printed).
    """
    a1, a2, kappa = _backbone_coefficients(1)
    assert abs(a1 - 40.44) < 0.005
    assert abs(a2 - 4.597) < 0.0005
    assert 0.0 < kappa < 0.1  # hardening, weakly: curvature wins over inertia


@pytest.mark.slow
def test_backbone_first_mode_hardens_as_published():
    """Simulated free-vibration frequency vs amplitude, tip 0.05 - 0.3, one mode.

    ``Omega / w - 1 = kappa A^2 + c A^4 + d A^6`` fitted over modal amplitudes A = tip / 2
    (|phi_1(1)| = 2); the fitted kappa agrees with :func:`_backbone_coefficients` to 1 %
    (measured: 0.077544 against 0.077534).
    """
    _, _, kappa = _backbone_coefficients(1)
    w = cantilever(1).k[0] ** 2
    amps = np.array([0.05, 0.1, 0.15, 0.2, 0.25, 0.3]) / 2.0
    rel = np.array([_free_frequency(1, 1, a) / w - 1.0 for a in amps])
    assert np.all(np.diff(rel) > 0)  # the frequency rises with amplitude
    # Omega(0) = w exactly (the linearisation is the Lagrangian one): no constant term
    basis = np.column_stack([amps**2, amps**4, amps**6])
    fit = np.linalg.lstsq(basis, rel, rcond=None)[0]
    assert abs(fit[0] / kappa - 1.0) < 0.01, (fit, kappa)


@pytest.mark.slow
def test_backbone_second_mode_softens():
    """The second mode (two-mode basis) softens with ``kappa_2 ~ -25.8`` (quadrature), to 1 %.

    Modal amplitudes 0.002 - 0.008 keep the frequency shift below 0.2 % so that the A^2 term
    dominates.
    """
    _, _, kappa = _backbone_coefficients(2)
    assert kappa < -20.0
    w = cantilever(2).k[1] ** 2
    amps = np.array([0.002, 0.004, 0.006, 0.008])
    rel = np.array([_free_frequency(2, 2, a, periods=60) / w - 1.0 for a in amps])
    assert np.all(np.diff(rel) < 0)
    fit = np.linalg.lstsq(np.column_stack([amps**2, amps**4]), rel, rcond=None)[0]
    assert abs(fit[0] / kappa - 1.0) < 0.01, (fit, kappa)


def test_energy_change_equals_work_at_large_amplitude():
    """dE/dt = P_drive + P_control on a fast traverse, with gains, gravity and p_e, q_e != 0.

    Tip 0.3 and a three-mode beam: the work integrated alongside the state (DOP853, rtol
    1e-12) equals the change of E to 1e-9 of E (as ``tests/test_model.py`` for the others).
    """
    from beamcart import Initial, Trapezoid

    sysm = System(
        m=0.5, omega_p=3.0, omega_q=1.7, p_e=0.03, q_e=-0.02, n_modes=3, formulation=LA,
        gravity=0.5,
    )  # fmt: skip
    motion = Trapezoid(t1=5, t2=10, t3=20)
    g = ConstantGains(0.5, 0.4, kdp=0.3, kdq=0.3)
    kern = make_kernel(sysm, motion, g.schedule(sysm, motion, 25), g.kdp, g.kdq)
    y0 = Initial(tip=0.3, p=0.02, q=0.05).state(sysm)
    E, W = integrate_with_work(kern, y0, 25.0)
    assert np.max(np.abs(E - E[0])) > 1e-3
    assert_allclose(E - E[0], W, atol=1e-9 * abs(E[0]))


def test_small_slope_models_refuse_what_large_amplitude_runs():
    """16 modes, tip 0.5, m = 1 at s = 0.8: the small-slope mass matrix is singular at t = 0
    (``m th^2 |phi|^2 = 7.5``); the large-amplitude one is positive definite and runs."""
    from beamcart import Initial, simulate

    kw = dict(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=16)
    init = Initial(tip=0.5, p=0.02, q=0.05)
    for form in ("lagrangian", "thesis"):
        with pytest.raises(ValueError, match="outside the small-slope model"):
            simulate(System(**kw, formulation=form), Stationary(s=0.8), init, t_end=1.0)
    r = simulate(System(**kw, formulation=LA), Stationary(s=0.8), init, t_end=1.0)
    assert r.complete
    kern = make_kernel(System(**kw, formulation=LA), Stationary(s=0.8))
    for y in r.y[:: max(1, len(r.t) // 10)]:
        assert np.linalg.eigvalsh(kern.mass_matrix(0.0, y))[0] > 0.0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("n", "t_end"), [(4, 100.0), pytest.param(16, 100.0, marks=pytest.mark.heavy)]
)
def test_energy_conserved_at_rest_up_to_tip_half(n, t_end):
    """Cart at rest, no gains: E drifts by less than 1e-8 relative over 100 time units at tip
    0.5 (rtol 1e-11; measured 2e-13 at n = 4 and 1.5e-12 at n = 16 on the SciPy backend)."""
    from beamcart import Initial, simulate

    sysm = System(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=n, formulation=LA)
    r = simulate(
        sysm, Stationary(s=0.8), Initial(tip=0.5, p=0.02, q=0.05), t_end=t_end,
        rtol=1e-11, atol=1e-13,
    )  # fmt: skip
    assert r.complete
    assert np.max(np.abs(r.tip)) > 0.45
    assert np.max(np.abs(r.energy - r.energy[0])) / r.energy[0] < 1e-8


def test_one_mode_quartic_has_the_frame_terms():
    """The one-mode quartic with c6, c7 (``linear.quartic_terms``) gives the frequencies of
    ``linear_matrices`` with :func:`beamcart.linear.frame_terms` at n = 1, to 1e-12, and the
    tuning moves with cart speed differently from the Lagrangian formulation's."""
    from beamcart.control.tuning import tune
    from beamcart.model.linear import frequencies

    for sd, sdd in ((0.0, 0.0), (0.01, -0.001), (1 / 30, 0.002), (-0.05, 0.01)):
        sysm = System(m=1.0, n_modes=1, omega_q=2.0, omega_p=5.0, formulation=LA)
        a = frequencies(sysm, 0.7, sd, sdd, model="one_mode")
        b = frequencies(sysm, 0.7, sd, sdd, model="n_mode")
        assert_allclose([a.omega2, a.omega3], [b.omega2, b.omega3], rtol=1e-12)
    rest = tune(System(m=1.0, formulation=LA), 0.9)
    assert rest.omega_q == tune(System(m=1.0), 0.9).omega_q  # identical at rest
    la = tune(System(m=1.0, formulation=LA), 0.9, 1 / 30)
    lag = tune(System(m=1.0), 0.9, 1 / 30)
    assert la.omega_q < rest.omega_q < lag.omega_q  # the frame term reverses the speed shift


def _moving_cart_runs(tip: float):
    """Tip and q on a constant-speed cart (s' = 0.01, m = 0.2, omega_q = 3, two modes): the
    large-amplitude kernel, the Lagrangian one, and the Lagrangian one plus only the linear frame
    terms of :func:`beamcart.linear.frame_terms` (the variant the difference is blamed on)."""
    from scipy.integrate import solve_ivp

    from beamcart import ConstantSpeed, Initial

    n, sd, t_end, m = 2, 0.01, 20.0, 0.2
    motion = ConstantSpeed(s0=0.5, s1=0.5 + sd * t_end, T=t_end)
    kw = dict(m=m, omega_p=20.0, omega_q=3.0, n_modes=n)
    la = make_kernel(System(**kw, formulation=LA), motion)
    lg = make_kernel(System(**kw), motion)
    b = cantilever(n)
    nx = n + 2

    def variant(t, y):
        # dC x' + dK x of frame_terms with s'' = 0, moved to the right-hand side
        dy = lg.rhs(t, y)
        s = motion(t)[0]
        f1, f2 = b.eval(s, 1), b.eval(s, 2)
        al, ald = y[2:nx], y[nx + 2 :]
        f = np.zeros(nx)
        f[1] = m * sd * (f1 @ ald) + m * sd**2 * (f2 @ al)
        f[2:] = -m * sd * f1 * y[nx + 1] - m * sd**2 * f1 * (f1 @ al)
        dy[nx:] -= np.linalg.solve(lg.mass_matrix(t, y), f)
        return dy

    y0 = Initial(tip=tip, p=tip / 100, q=tip / 100).state(System(**kw))
    te = np.linspace(0.5, t_end - 0.5, 400)
    out = {}
    for name, fun in (("la", la.rhs), ("lag", lg.rhs), ("var", variant)):
        sol = solve_ivp(
            fun, (0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-14 * tip, t_eval=te
        )
        out[name] = np.vstack([la.data.tip @ sol.y[2:nx], sol.y[1]])
    return out


@pytest.mark.slow
def test_moving_cart_difference_is_the_linear_frame_terms():
    """The small-amplitude difference between the two formulations on a moving cart is the
    effect of the linear frame terms alone.

    Lagrangian vs large-amplitude: 1.9e-3 (tip) and 9.9e-3 (q) relative, independent of the
    amplitude. With the frame terms added to the Lagrangian kernel, what is left is 1.6e-5 at tip
    1e-4 and falls in proportion to the amplitude (quadratic terms): below 1e-6 relative at tip
    1e-6.
    """
    res = {}
    for tip in (1e-5, 1e-6):
        out = _moving_cart_runs(tip)
        scale = np.max(np.abs(out["la"]), axis=1)
        lag = np.max(np.abs(out["la"] - out["lag"]), axis=1) / scale
        var = np.max(np.abs(out["la"] - out["var"]), axis=1) / scale
        assert np.all(lag > 1e-3), lag
        res[tip] = var
    assert np.all(res[1e-6] < 1e-6), res
    assert_allclose(res[1e-5] / res[1e-6], 10.0, rtol=0.1)  # linear in the amplitude


@pytest.mark.parametrize("load", ["spring_mass", "force"])
def test_schur_solve_equals_the_assembled_cholesky(load):
    """The kernel's solve on ``I + M_u`` equals the assembled ``M`` factored whole, to 1e-12.

    ``Kernel.rhs(reference=True)`` assembles ``blockdiag(0, 0, I + M_u) + m J^T J`` and its
    ``f`` and factors all of it (the kernel as it was before the Schur form of
    ``model._accel_exact``). Random systems, gains, times and states on a moving cart, n = 1, 2,
    4, 8 and 16; modal coordinates and rates of equal curvature (``alpha_i ~ 1 / k_i^2``) with a
    tip up to ~0.5, where ``M_u`` is no longer small. Largest difference measured 7.6e-14 (spring
    mass; with p, q frozen the two are the same operations).
    """
    rng = np.random.default_rng(1512)
    motion = moving_profile()
    worst = 0.0
    for n in (1, 2, 4, 8, 16):
        k = cantilever(n).k
        for _ in range(4):
            sysm = System(
                m=rng.uniform(0.05, 2.0), omega_p=rng.uniform(0.5, 30),
                omega_q=rng.uniform(0.5, 30), p_e=rng.uniform(-0.1, 0.1),
                q_e=rng.uniform(-0.1, 0.1), n_modes=n,
                formulation=LA, gravity=rng.uniform(0.0, 2.0), load=load,
            )  # fmt: skip
            g = ConstantGains(kp=0.1, kq=-0.2, kdp=0.3, kdq=0.7)
            kern = make_kernel(sysm, motion, g.schedule(sysm, motion, 20.0), g.kdp, g.kdq)
            scale = np.concatenate([[0.1, 0.1], 0.25 / k**2])
            y = rng.normal(size=2 * (n + 2)) * np.concatenate([scale, scale])
            t = rng.uniform(0.0, 20.0)
            ref = kern.rhs(t, y, reference=True)
            new = kern.rhs(t, y)
            big = np.max(np.abs(ref[n + 2 :]))
            worst = max(worst, float(np.max(np.abs(new - ref))) / big)
            assert_allclose(new, ref, rtol=1e-12, atol=1e-12 * big)
    if load == "spring_mass":  # different arithmetic, not one code path (with p, q frozen
        assert worst > 0.0  # the identity rows change nothing: the same operations)


def test_beam_terms_equal_their_einsum():
    """``exact.beam_terms`` (vectorisable loops) equals the NumPy contraction of its tables.

    ``M_u = sum_r (B_r alpha)(B_r alpha)^T``, ``h = sum_r (B_r alpha)(alpha'^T B_r alpha')`` and
    ``c grad V_4`` by the stored Gauss-Legendre rule, from the factors and node tables in the
    kernel's ``par`` (rows ``(Ng, n)``; the loops read the transposed copy): 1e-12 relative at n
    = 1, 4, 16 and tip ~0.5.
    """
    from beamcart.model.exact import beam_terms, scratch_size
    from beamcart.model.kernel import N_PAR

    rng = np.random.default_rng(77)
    for n in (1, 4, 16):
        sysm = System(m=1.0, n_modes=n, formulation=LA, stiffness_scale=1.1)
        kern = make_kernel(sysm, Stationary(0.5))
        par = kern.data.par
        o = N_PAR + 5 * n
        ng, nr = int(par[o + 1]), int(par[o + 2])
        t0 = o + 3 + 2 * n
        B = par[t0 : t0 + nr * n * n].reshape(nr, n, n)
        w = par[t0 + nr * n * n : t0 + nr * n * n + ng]
        d1 = par[t0 + nr * n * n + ng :][: ng * n].reshape(ng, n)
        d2 = par[t0 + nr * n * n + ng + ng * n :][: ng * n].reshape(ng, n)
        k = cantilever(n).k
        for _ in range(3):
            y = np.zeros(2 * (n + 2))
            y[2 : n + 2] = rng.normal(size=n) * 0.25 / k**2
            y[n + 4 :] = rng.normal(size=n) * 0.25
            Mb, hb, gb = np.empty((n, n)), np.empty(n), np.empty(n)
            tu, v4 = beam_terms(y, par, o, n, Mb, hb, gb, np.empty(scratch_size(par, o, n)))
            al, ad = y[2 : n + 2], y[n + 4 :]
            U = B @ al
            Mref = U.T @ U
            href = U.T @ np.einsum("a,rab,b->r", ad, B, ad)
            v1, v2 = d1 @ al, d2 @ al
            wc = 1.1 * w
            gref = d2.T @ (wc * v2 * v1**2) + d1.T @ (wc * v1 * v2**2)
            assert_allclose(Mb, Mref, rtol=0, atol=1e-12 * np.max(np.abs(Mref)))
            assert_allclose(hb, href, rtol=0, atol=1e-12 * np.max(np.abs(href)))
            assert_allclose(gb, gref, rtol=0, atol=1e-12 * np.max(np.abs(gref)))
            assert_allclose(v4, 0.5 * np.sum(wc * v1**2 * v2**2), rtol=1e-12)
            assert_allclose(tu, 0.5 * ad @ Mref @ ad, rtol=1e-12)


def _load_example(name: str):
    import importlib.util
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "examples"))
    spec = importlib.util.spec_from_file_location(name, root / "examples" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_validation_table_matches_the_stored_study():
    """docs/validation.md's ``large-amplitude`` block is the table of the stored study data
    (``examples/large_amplitude_study.py --write`` reruns it: 36 runs, minutes, not for CI),
    and the claims of the prose around it hold for the data."""
    import json

    mod = _load_example("large_amplitude_study")  # puts examples/ on the path
    from docblocks import read_block

    data = json.loads(mod.DATA.read_text(encoding="utf-8"))
    assert read_block(mod.DOC, "large-amplitude") == mod.table(data)
    lag1, lag2 = data["set1"]["lagrangian"], data["set2"]["lagrangian"]
    # the smallest amplitude: the formulations agree closely; the error grows with amplitude
    for name in mod.SETS:
        small = data[name]["lagrangian"][str(mod.TIPS[0])]
        assert isinstance(small, float) and small < 0.05
    # Set 2: the small-amplitude error is of linear order (it does not shrink below tip 0.01)
    assert lag2["0.001"] > 0.5 * lag2["0.01"]
    # Set 1: it does (at most a tenth of tip 0.01's error is of linear order)
    assert lag1["0.001"] < 0.1 * lag1["0.01"]
    # the thesis formulation: tens of percent on Set 1 at every amplitude it runs
    assert all(v > 0.1 for v in data["set1"]["thesis"].values() if isinstance(v, float))


def test_frame_speed_table_matches_the_stored_study():
    """docs/validation.md's ``frame-speed`` block is the table of the stored study data
    (``examples/frame_speed_study.py --write`` reruns it: 12 runs)."""
    import json

    mod = _load_example("frame_speed_study")  # puts examples/ on the path
    from docblocks import read_block

    data = json.loads(mod.DATA.read_text(encoding="utf-8"))
    assert read_block(mod.DOC, "frame-speed") == mod.table(data)
    for _inv, label in mod.SPEEDS:
        for form in mod.FORMULATIONS:
            d = data[label]["0.1"][form]
            assert_allclose(d["cruise_speed"], 1.0 / _inv, rtol=1e-9)
