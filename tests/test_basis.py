"""Clamped-free basis (thesis eqs. 2.33-2.36)."""

import mpmath
import numpy as np
import pytest
from numpy.testing import assert_allclose

from beamcart.basis import cantilever, cantilever_roots


def test_roots_match_published_values():
    # Blevins, "Formulas for Natural Frequency and Mode Shape", Table 8-1 (clamped-free),
    # lambda_i = 1.87510407, 4.69409113, 7.85475744, 10.99554073, 14.1371684; the thesis's
    # k_4 = 10.995547073 (eq. 2.34) is a typo (SYSTEM.md sec. 2).
    ref = [1.87510407, 4.69409113, 7.85475744, 10.99554073, 14.1371684]
    assert_allclose(cantilever_roots(5), ref, atol=5e-9)


def test_roots_solve_frequency_equation_to_machine_precision():
    k = cantilever_roots(16)
    # cos k cosh k + 1 = 0, scaled to stay O(1): cos k + 1/cosh k
    assert np.max(np.abs(np.cos(k) + 1 / np.cosh(k))) < 1e-14
    # asymptote (2i - 1) pi / 2 for large i
    assert abs(k[-1] - 31 * np.pi / 2) < 1e-12


def test_stiffness_diagonal_matches_brief():
    # SYSTEM.md sec. 2: k_i^4 = 12.36236337, 485.5188185, 3806.546266, 14617.27331
    k4 = cantilever(4).stiffness_matrix().diagonal()
    assert_allclose(k4, [12.36236337, 485.5188185, 3806.546266, 14617.27331], rtol=1e-9)


@pytest.mark.parametrize("n", [4, 12])
def test_mass_and_stiffness_by_quadrature(n):
    # Gauss-Legendre with 400 nodes integrates products of modes up to k ~ 40 to ~1e-13
    b = cantilever(n)
    x, w = np.polynomial.legendre.leggauss(400)
    x = 0.5 * (x + 1.0)
    w = 0.5 * w
    phi = b.values(x)
    ddphi = b.curvatures(x)
    M = phi.T @ (w[:, None] * phi)
    K = ddphi.T @ (w[:, None] * ddphi)
    assert_allclose(M, b.mass_matrix(), atol=1e-9, rtol=0)
    # relative to k_i^4 k_j^4 scale: off-diagonals vanish, diagonal equals k_i^4 to 1e-9
    k4 = b.k**4
    assert_allclose(np.diag(K), k4, rtol=1e-9)
    off = K - np.diag(np.diag(K))
    assert np.max(np.abs(off) / np.sqrt(np.outer(k4, k4))) < 1e-9


def test_tip_values_and_clamped_end():
    b = cantilever(16)
    assert_allclose(b.values(1.0), 2.0 * (-1.0) ** np.arange(16), atol=1e-12)
    assert_allclose(b.values(0.0), 0.0, atol=1e-15)
    assert_allclose(b.slopes(0.0) / b.k, 0.0, atol=1e-14)
    # free end: no moment, phi''(1) = 0 (relative to the k^2 scale)
    assert_allclose(b.curvatures(1.0) / b.k**2, 0.0, atol=1e-12)


def _printed_form_mp(k, x, d):
    """The printed eq. (2.33) (with cos k_i, not cos k_1) evaluated in 60-digit arithmetic."""
    with mpmath.workdps(60):
        k = mpmath.mpf(k)
        x = mpmath.mpf(x)
        sigma = (mpmath.cos(k) + mpmath.cosh(k)) / (mpmath.sin(k) + mpmath.sinh(k))
        f = [
            lambda z: mpmath.cosh(z) - mpmath.cos(z) - sigma * (mpmath.sinh(z) - mpmath.sin(z)),
            lambda z: mpmath.sinh(z) + mpmath.sin(z) - sigma * (mpmath.cosh(z) - mpmath.cos(z)),
            lambda z: mpmath.cosh(z) + mpmath.cos(z) - sigma * (mpmath.sinh(z) + mpmath.sin(z)),
        ][d]
        return float(k**d * f(k * x))


def test_stable_form_matches_high_precision_printed_form():
    # roots from 60-digit findroot so that the reference does not inherit double-precision k
    b = cantilever(16)
    xs = np.linspace(0.0, 1.0, 23)
    worst = 0.0
    for i, k in enumerate(b.k):
        with mpmath.workdps(60):
            kk = mpmath.findroot(lambda z: mpmath.cos(z) * mpmath.cosh(z) + 1, k)
        for d in range(3):
            ours = b.eval(xs, d)[:, i]
            ref = np.array([_printed_form_mp(kk, x, d) for x in xs])
            worst = max(worst, float(np.max(np.abs(ours - ref))) / float(kk) ** d)
    assert worst < 1e-10, worst


def test_naive_double_precision_form_really_fails():
    # documents why the stable form exists: the printed form in float64 loses everything
    k = cantilever(16).k[-1]
    x = 0.9
    sigma = (np.cos(k) + np.cosh(k)) / (np.sin(k) + np.sinh(k))
    naive = np.cosh(k * x) - np.cos(k * x) - sigma * (np.sinh(k * x) - np.sin(k * x))
    ref = _printed_form_mp(k, x, 0)
    assert abs(naive - ref) > 1e-6
    assert abs(cantilever(16).values(x)[-1] - ref) < 1e-12


@pytest.mark.parametrize("bad", [0, 17, 2.5, True, "4"])
def test_bad_mode_count(bad):
    with pytest.raises(ValueError, match="n_modes"):
        cantilever(bad)


def test_points_outside_beam_rejected():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        cantilever(2).values(1.5)


# ------------------------------------------------------------------------ the basis seam
class FlippedCantilever:
    """The clamped-free modes with every other sign flipped, as a plain Python object.

    A trivially different basis: the physics is the same (the tip response must not change),
    but the kernel cannot recognise it and must go through the generic (tabulated) path.
    """

    def __init__(self, n):
        self.inner = cantilever(n)
        self.sign = np.array([(-1.0) ** i for i in range(n)])

    @property
    def n(self):
        return self.inner.n

    def eval(self, x, derivative=0):
        return self.inner.eval(x, derivative) * self.sign

    def stiffness(self):
        return self.inner.k**4


def test_tabulated_basis_reproduces_values_and_two_derivatives():
    from beamcart.basis import tabulate

    b = cantilever(16)
    tab = tabulate(FlippedCantilever(16))  # default: 1024 pieces
    x = np.random.default_rng(1).uniform(0, 1, 2000)
    # measured (docs/validation.md section 10): 1.9e-13, 1.6e-11, 2.1e-9 relative to the largest
    # value; the curvature is limited by rounding (it does not fall with more pieces), the
    # values and slopes by the h^6 and h^5 interpolation error
    for d, bound in ((0, 1e-12), (1, 1e-10), (2, 1e-8)):
        ref = b.eval(x, d) * FlippedCantilever(16).sign
        scale = np.max(np.abs(ref), axis=0)
        assert np.max(np.abs(tab.eval(x, d) - ref) / scale) < bound
    nodes = np.linspace(0, 1, 1025)  # exact at the nodes (up to the rounding of the source)
    for d in (0, 1):
        ref = b.eval(nodes, d) * FlippedCantilever(16).sign
        assert_allclose(tab.eval(nodes, d), ref, rtol=1e-13, atol=1e-13 * np.max(np.abs(ref)))


def test_a_second_basis_plugs_in_without_touching_the_kernel():
    import beamcart as bc

    system = bc.System(m=1.0, n_modes=4)
    motion = bc.Trapezoid(t1=10, t2=20, t3=30)
    ctl = bc.ConstantGains(kdp=0.3, kdq=0.3)
    kw = dict(t_end=30.0, controller=ctl, rtol=1e-10, atol=1e-13)
    ref = bc.simulate(system, motion, **kw)
    r = bc.simulate(system, motion, basis=FlippedCantilever(4), **kw)
    assert r.complete
    amp = np.max(np.abs(ref.tip))
    assert np.max(np.abs(r.tip - ref.tip)) < 1e-7 * amp  # same physics
    assert np.max(np.abs(r.q - ref.q)) < 1e-7 * np.max(np.abs(ref.q))
    assert_allclose(r.alpha[:, 1], -ref.alpha[:, 1], atol=1e-7 * amp)  # flipped coordinate
    assert_allclose(r.energy, ref.energy, rtol=1e-7)


def test_basis_with_wrong_interface_or_size_is_refused():
    import beamcart as bc

    with pytest.raises(ValueError, match="basis must supply"):
        bc.simulate(bc.System(), bc.Stationary(0.5), t_end=1.0, basis=object())
    with pytest.raises(ValueError, match=r"3 modes but system\.n_modes = 4"):
        bc.simulate(bc.System(), bc.Stationary(0.5), t_end=1.0, basis=FlippedCantilever(3))


def test_user_basis_enters_the_hash_and_must_be_orthonormal():
    import beamcart as bc

    class Scaled(FlippedCantilever):
        def eval(self, x, derivative=0):
            return 2.0 * super().eval(x, derivative)

    kw = dict(t_end=1.0)
    a = bc.simulate(bc.System(), bc.Stationary(0.5), **kw)
    b = bc.simulate(bc.System(), bc.Stationary(0.5), basis=FlippedCantilever(4), **kw)
    assert a.config_sha256 != b.config_sha256
    with pytest.raises(ValueError, match="not orthonormal"):
        bc.simulate(bc.System(), bc.Stationary(0.5), basis=Scaled(4), **kw)
