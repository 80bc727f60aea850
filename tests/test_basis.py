"""Clamped-free basis (thesis eqs. 2.33-2.36)."""

import mpmath
import numpy as np
import pytest
from numpy.testing import assert_allclose

from beamcart.model.basis import cantilever, cantilever_roots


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
    from beamcart.model.basis import tabulate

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


# ------------------------------------------------------------------------ other supports
# Blevins, "Formulas for Natural Frequency and Mode Shape" (1979), Table 8-1, lambda_i to the
# printed 9 significant digits
BLEVINS = {
    "clamped-clamped": [4.73004074, 7.85320462, 10.9956078, 14.1371655, 17.2787597],
    "clamped-pinned": [3.92660231, 7.06858275, 10.2101761, 13.3517688, 16.4933614],
    "pinned-pinned": [np.pi, 2 * np.pi, 3 * np.pi, 4 * np.pi, 5 * np.pi],
}
# the frequency equations in the mpmath form used for the high-precision references
FREQ_EQ = {
    "clamped-clamped": lambda z: mpmath.cos(z) * mpmath.cosh(z) - 1,
    "clamped-pinned": lambda z: mpmath.tan(z) - mpmath.tanh(z),
}


@pytest.mark.parametrize("kind", sorted(BLEVINS))
def test_other_roots_match_published_values(kind):
    from beamcart.model.basis import roots

    assert_allclose(roots(kind, 5), BLEVINS[kind], rtol=1e-8)


def test_other_roots_solve_their_equations_to_machine_precision():
    from beamcart.model.basis import roots

    k = roots("clamped-clamped", 16)
    assert np.max(np.abs(np.cos(k) - 1 / np.cosh(k))) < 1e-14
    assert abs(k[-1] - 33 * np.pi / 2) < 1e-12  # asymptote (2i + 1) pi / 2
    k = roots("clamped-pinned", 16)
    assert np.max(np.abs(np.sin(k) - np.cos(k) * np.tanh(k))) < 1e-14
    assert abs(k[-1] - 65 * np.pi / 4) < 1e-12  # asymptote (4i + 1) pi / 4


def _gram(b, nodes):
    x, w = np.polynomial.legendre.leggauss(nodes)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    phi, dd = b.values(x), b.curvatures(x)
    return phi.T @ (w[:, None] * phi), dd.T @ (w[:, None] * dd)


@pytest.mark.parametrize(
    ("kind", "n", "nodes"),
    [
        ("clamped-clamped", 16, 400),
        ("clamped-pinned", 16, 400),
        ("pinned-pinned", 16, 400),
        ("pinned-pinned", 128, 1000),
    ],
)
def test_other_bases_orthonormal_by_quadrature(kind, n, nodes):
    from beamcart.model.basis import make_basis

    b = make_basis(kind, n)
    M, K = _gram(b, nodes)
    assert_allclose(M, np.eye(n), atol=1e-9, rtol=0)
    k4 = b.k**4
    assert_allclose(np.diag(K), k4, rtol=1e-9)
    assert_allclose(b.stiffness(), k4, rtol=0)
    off = K - np.diag(np.diag(K))
    assert np.max(np.abs(off) / np.sqrt(np.outer(k4, k4))) < 1e-9


@pytest.mark.parametrize("kind", ["clamped-clamped", "clamped-pinned", "pinned-pinned"])
def test_other_bases_satisfy_their_boundary_conditions(kind):
    from beamcart.model.basis import make_basis
    from beamcart.model.params import supports

    b = make_basis(kind, 16)
    k = b.k
    left, right = supports(kind)  # the ends the registry states (tests/test_supports.py: all)
    # x = 0: clamped (phi = phi' = 0) or pinned (phi = phi'' = 0); x = 1 likewise
    assert_allclose(b.values(0.0), 0.0, atol=1e-14)
    assert_allclose(b.values(1.0), 0.0, atol=1e-12)
    d0 = b.slopes(0.0) / k if left == "clamped" else b.curvatures(0.0) / k**2
    d1 = b.slopes(1.0) / k if right == "clamped" else b.curvatures(1.0) / k**2
    assert_allclose(d0, 0.0, atol=1e-12)
    assert_allclose(d1, 0.0, atol=1e-12)


def _clamped_printed_mp(k, x, d):
    """cosh - cos - sigma (sinh - sin), sigma = (cosh k - cos k)/(sinh k - sin k), 60 digits."""
    with mpmath.workdps(60):
        k, x = mpmath.mpf(k), mpmath.mpf(x)
        sigma = (mpmath.cosh(k) - mpmath.cos(k)) / (mpmath.sinh(k) - mpmath.sin(k))
        f = [
            lambda z: mpmath.cosh(z) - mpmath.cos(z) - sigma * (mpmath.sinh(z) - mpmath.sin(z)),
            lambda z: mpmath.sinh(z) + mpmath.sin(z) - sigma * (mpmath.cosh(z) - mpmath.cos(z)),
            lambda z: mpmath.cosh(z) + mpmath.cos(z) - sigma * (mpmath.sinh(z) + mpmath.sin(z)),
        ][d]
        return float(k**d * f(k * x))


@pytest.mark.parametrize("kind", ["clamped-clamped", "clamped-pinned"])
def test_clamped_bases_match_high_precision_printed_form(kind):
    from beamcart.model.basis import make_basis

    b = make_basis(kind, 16)
    xs = np.linspace(0.0, 1.0, 23)
    worst = 0.0
    for i, k in enumerate(b.k):
        with mpmath.workdps(60):
            kk = mpmath.findroot(FREQ_EQ[kind], k)
        assert abs(float(kk) - k) < 1e-13 * k
        for d in range(3):
            ours = b.eval(xs, d)[:, i]
            ref = np.array([_clamped_printed_mp(kk, x, d) for x in xs])
            worst = max(worst, float(np.max(np.abs(ours - ref))) / float(kk) ** d)
    assert worst < 1e-10, worst
    # and the printed form in float64 does fail at mode 16 (why the stable form exists)
    k = b.k[-1]
    sigma = (np.cosh(k) - np.cos(k)) / (np.sinh(k) - np.sin(k))
    naive = np.cosh(0.9 * k) - np.cos(0.9 * k) - sigma * (np.sinh(0.9 * k) - np.sin(0.9 * k))
    assert abs(naive - _clamped_printed_mp(kk, 0.9, 0)) > 1e-6


def test_sines_match_high_precision_to_mode_200():
    from beamcart.model.basis import pinned_pinned

    b = pinned_pinned(200)
    xs = np.linspace(0.0, 1.0, 17)
    worst = 0.0
    with mpmath.workdps(40):
        for d in range(3):
            ours = b.eval(xs, d)
            for i in (0, 9, 99, 199):
                kk = (i + 1) * mpmath.pi
                f = [mpmath.sin, mpmath.cos, lambda z: -mpmath.sin(z)][d]
                ref = np.array([float(mpmath.sqrt(2) * kk**d * f(kk * mpmath.mpf(x))) for x in xs])
                worst = max(worst, float(np.max(np.abs(ours[:, i] - ref))) / float(kk) ** d)
    # error ~ eps * k x (rounding of the argument): 200 pi * 1.1e-16 ~ 7e-14
    assert worst < 2e-13, worst


@pytest.mark.parametrize(
    ("kind", "n", "bad"), [("clamped-pinned", 17, 17), ("pinned-pinned", 1025, 1025)]
)
def test_other_bases_refuse_too_many_modes(kind, n, bad):
    from beamcart.model.basis import make_basis

    with pytest.raises(ValueError, match=f"n_modes = {bad}"):
        make_basis(kind, n)
    with pytest.raises(ValueError, match="boundary = 'free-free'"):
        make_basis("free-free", 4)


class _Opaque:
    """A basis the kernel does not recognise (forces the tabulated path)."""

    def __init__(self, b):
        self.b = b

    @property
    def n(self):
        return self.b.n

    def eval(self, x, derivative=0):
        return self.b.eval(x, derivative)

    def stiffness(self):
        return self.b.stiffness()


@pytest.mark.parametrize("kind", ["clamped-clamped", "clamped-pinned"])
def test_closed_form_kernel_path_equals_tabulated_path(kind):
    import beamcart as bc
    from beamcart.model.basis import basis_for

    system = bc.System(m=0.5, n_modes=4, boundary=kind)
    motion = bc.Trapezoid(t1=2, t2=4, t3=6)
    ini = bc.Initial(tip=0.01, at=0.5)
    kw = dict(t_end=6.0, initial=ini, rtol=1e-10, atol=1e-13)
    ref = bc.simulate(system, motion, **kw)  # closed form in the kernel
    r = bc.simulate(system, motion, basis=_Opaque(basis_for(system)), **kw)
    amp = np.max(np.abs(ref.alpha))
    assert np.max(np.abs(r.alpha - ref.alpha)) < 1e-7 * amp
    assert np.max(np.abs(r.q - ref.q)) < 1e-7 * np.max(np.abs(ref.q))
    # the initial deflection is measured at midspan: v(0.5, 0) = 0.01
    assert abs(ref.alpha[0] @ basis_for(system).values(0.5) - 0.01) < 1e-14


def test_supports_reach_the_linear_analysis_and_the_tuning():
    import beamcart as bc
    from beamcart.model.basis import make_basis
    from beamcart.model.linear import frequencies

    # a cart over a support does not couple: the beam frequencies are k_i^2 of its supports
    for kind in ("pinned-pinned", "clamped-clamped", "clamped-pinned"):
        system = bc.System(m=1.0, n_modes=4, boundary=kind)
        f = frequencies(system, s=0.0)
        beam = np.sort(make_basis(kind, 4).k ** 2)
        got = np.sort(np.asarray(f.omega))
        for w in beam:
            assert np.min(np.abs(got - w)) < 1e-9 * w
        # one-mode tuning at rest, closed form (tuning.py docstring): omega_q* = w_1 sqrt(1 - eps)
        # = k_1^2 / (1 + m phi_1^2), with k_1 and phi_1 of this beam's first mode
        t = bc.tune(system, s=0.5)
        phi1 = make_basis(kind, 1).values(0.5)[0]
        assert_allclose(t.omega_q, make_basis(kind, 1).k[0] ** 2 / (1 + phi1**2), rtol=1e-10)


def test_boundary_keeps_default_hashes_and_enters_non_default_ones():
    import beamcart as bc
    from beamcart.io.config import load_config

    # digests of the shipped examples computed with the code before System.boundary existed
    # (main at a316795): adding the field must not change any of them
    before = {
        "examples/set1.toml": "776e14535eecf3af",
        "examples/set2.toml": "2eedc432da073b73",
        "examples/physical_steel_strip.toml": "9f57c00550f33483",
        "examples/stationary.toml": "542aea46e8c13bc4",
    }
    for path, d in before.items():
        assert load_config(path).digest()[:16] == d, path
    assert "boundary" not in bc.System().to_dict()
    assert "at" not in bc.Initial().to_dict()
    d = bc.System(boundary="pinned-pinned").to_dict()
    assert d["boundary"] == "pinned-pinned"
    assert bc.System(**d) == bc.System(boundary="pinned-pinned")
    a = bc.simulate(bc.System(), bc.Stationary(0.5), t_end=1.0)
    b = bc.simulate(
        bc.System(boundary="clamped-pinned"),
        bc.Stationary(0.5),
        t_end=1.0,
        initial=bc.Initial(at=0.5),
    )
    assert a.config_sha256 != b.config_sha256
    with pytest.raises(ValueError, match="boundary = 'free'"):
        bc.System(boundary="free")


def test_initial_deflection_at_a_support_is_refused():
    import beamcart as bc

    with pytest.raises(ValueError, match="first mode vanishes at x = 1"):
        bc.simulate(bc.System(boundary="pinned-pinned"), bc.Stationary(0.5), t_end=1.0)
    r = bc.simulate(
        bc.System(boundary="pinned-pinned"),
        bc.Stationary(0.5),
        t_end=1.0,
        initial=bc.Initial(tip=0.0),
    )
    assert r.complete
    assert np.max(np.abs(r.tip)) < 1e-12  # v(1, t) = 0 on a pinned end


def test_cantilever_only_analyses_say_so():
    import beamcart as bc
    from beamcart.analysis.slowflow import modal_coefficients
    from beamcart.control.response import ResponseTunedController

    pp = bc.System(boundary="pinned-pinned")
    with pytest.raises(ValueError, match="slow flow is derived and validated for the cantilever"):
        modal_coefficients(pp, bc.Stationary(0.5), np.array([0.0]))
    ctl = ResponseTunedController(0.3, 0.2)
    assert ctl.reads_sensors
    with pytest.raises(ValueError, match="sensing controllers read the tip"):
        bc.simulate(pp, bc.Stationary(0.5), t_end=1.0, controller=ctl, initial=bc.Initial(0.0))
