"""The classical tuned-mass-damper closed forms of beamcart.references, checked independently.

Nothing here uses beamcart.linear: the receptance is the textbook 2-DOF formula, its peaks are
found by a dense grid and bounded Brent refinement, the coalescence optimum is derived with SymPy.
"""

import math

import numpy as np
import pytest
import sympy as sp
from numpy.testing import assert_allclose
from scipy.optimize import minimize_scalar

from beamcart.analysis.references import (
    den_hartog_fixed_points,
    den_hartog_tuning,
    hinf_optimum,
    max_damping_tuning,
    tmd_receptance,
)

MUS = [0.01, 0.05, 0.1, 0.2, 0.5, 1.0]


def _peaks(f, z, mu):
    """Local maxima of |H(g)| on g in (0, 3): grid, then bounded Brent to ~1e-14 in g."""
    g = np.linspace(1e-3, 3.0, 60001)
    h = np.abs(tmd_receptance(g, f, z, mu))
    out = []
    for i in np.flatnonzero((h[1:-1] > h[:-2]) & (h[1:-1] >= h[2:])) + 1:
        r = minimize_scalar(
            lambda x: -abs(complex(tmd_receptance(x, f, z, mu))),
            bounds=(g[i - 1], g[i + 1]),
            method="bounded",
            options={"xatol": 1e-14},
        )
        out.append(-r.fun)
    return out


def test_receptance_is_the_two_dof_solution():
    # direct solve of the 2-DOF equations (M1 = K1 = 1): the formula is their exact solution
    rng = np.random.default_rng(3)
    for _ in range(20):
        mu, f, z = rng.uniform(0.01, 1), rng.uniform(0.5, 1.5), rng.uniform(0, 0.5)
        g = rng.uniform(0, 3)
        ka, ca = mu * f**2, 2 * z * mu * f
        Z = np.array([[1 + ka - g**2 + 1j * g * ca, -ka - 1j * g * ca], [-ka - 1j * g * ca, 0]])
        Z[1, 1] = ka - mu * g**2 + 1j * g * ca
        x = np.linalg.solve(Z, [1.0, 0.0])
        assert_allclose(tmd_receptance(g, f, z, mu), x[0], rtol=1e-13)


@pytest.mark.parametrize("mu", MUS)
def test_hinf_optimum_has_equal_peaks_of_the_stated_height(mu):
    f, z, peak = hinf_optimum(mu)
    p = _peaks(f, z, mu)
    assert len(p) == 2
    # Brent's location error ~1e-8 makes the value error ~1e-16 (the peak is stationary)
    assert_allclose(p, [peak, peak], rtol=1e-12)


@pytest.mark.parametrize("mu", MUS)
def test_hinf_optimum_is_a_local_minimax(mu):
    f, z, peak = hinf_optimum(mu)
    for ang in np.linspace(0, 2 * np.pi, 12, endpoint=False):
        fd, zd = f * (1 + 1e-5 * np.cos(ang)), z * (1 + 1e-5 * np.sin(ang))
        # a corner: every direction increases the larger peak at first order (>> rounding)
        assert max(_peaks(fd, zd, mu)) > peak * (1 + 1e-8), ang


@pytest.mark.parametrize("mu", MUS)
def test_den_hartog_fixed_points_are_independent_of_damping(mu):
    f = 0.97 / (1 + mu)  # any tuning: the fixed points exist for every f
    gp, gq = den_hartog_fixed_points(mu, f)
    assert gp < gq
    for g in (gp, gq):
        h = np.abs(tmd_receptance(np.full(5, g), f, 0.0, mu))
        hz = [abs(complex(tmd_receptance(g, f, z, mu))) for z in (0.01, 0.1, 0.3, 1.0, 10.0)]
        assert_allclose(hz, h, rtol=1e-12)
        assert_allclose(h[0], 1 / abs(1 - (1 + mu) * g**2), rtol=1e-12)


@pytest.mark.parametrize("mu", MUS)
def test_den_hartog_tuning_equal_heights_and_bounds(mu):
    f, z = den_hartog_tuning(mu)
    gp, gq = den_hartog_fixed_points(mu, f)
    hp, hq = (abs(complex(tmd_receptance(g, f, z, mu))) for g in (gp, gq))
    assert_allclose([hp, hq], [math.sqrt(1 + 2 / mu)] * 2, rtol=1e-12)
    # every curve passes through the fixed points, so sqrt(1 + 2/mu) bounds the H-infinity
    # optimum from below, and the Den Hartog design's own maximum bounds it from above
    h_opt = hinf_optimum(mu)[2]
    assert math.sqrt(1 + 2 / mu) < h_opt < max(_peaks(f, z, mu))


def test_coalescence_optimum_derived_with_sympy():
    # characteristic polynomial of the TMD (time in 1/omega_1) against a double pair
    lam, f, z, mu, w, xi = sp.symbols("lambda f zeta mu w xi", positive=True)
    Mm = sp.Matrix([[1, 0], [0, mu]])
    Cm = 2 * z * f * mu * sp.Matrix([[1, -1], [-1, 1]])
    Km = sp.Matrix([[1, 0], [0, 0]]) + mu * f**2 * sp.Matrix([[1, -1], [-1, 1]])
    char = sp.Poly(sp.expand((Mm * lam**2 + Cm * lam + Km).det() / mu), lam)
    target = sp.Poly(sp.expand((lam**2 + 2 * xi * w * lam + w**2) ** 2), lam)
    eqs = [a - b for a, b in zip(char.all_coeffs(), target.all_coeffs(), strict=True)][1:]
    sols = sp.solve(eqs, [f, z, w, xi], dict=True)
    assert len(sols) == 1
    sol = sols[0]
    for m in (sp.Rational(1, 20), sp.Rational(1, 10), sp.Rational(1, 5)):
        fo, zo, xo = max_damping_tuning(float(m))
        assert_allclose(float(sol[f].subs(mu, m)), fo, rtol=1e-14)
        assert_allclose(float(sol[z].subs(mu, m)), zo, rtol=1e-14)
        assert_allclose(float(sol[xi].subs(mu, m)), xo, rtol=1e-14)


def _min_modal_damping(f, z, mu):
    coeffs = [1, 2 * z * f * (1 + mu), 1 + (1 + mu) * f**2, 2 * z * f, f**2]
    r = np.roots(coeffs)
    return float(np.min(-r.real / np.abs(r)))


@pytest.mark.parametrize("mu", [0.05, 0.1, 0.2])
def test_coalescence_is_the_max_of_the_min_damping_on_a_grid(mu):
    fo, zo, xo = max_damping_tuning(mu)
    # at the optimum the quartic is the square of l^2 + 2 xi w l + w^2 (w^2 = f): both pairs
    # damped by sqrt(mu)/2 (compared as coefficients: its double root is only computed to
    # ~sqrt(eps))
    w = math.sqrt(fo)
    square = np.polymul([1, 2 * xo * w, w * w], [1, 2 * xo * w, w * w])
    quartic = [1, 2 * zo * fo * (1 + mu), 1 + (1 + mu) * fo**2, 2 * zo * fo, fo**2]
    assert_allclose(quartic, square, rtol=1e-14)
    best = max(
        _min_modal_damping(f, z, mu)
        for f in np.linspace(0.6 * fo, 1.4 * fo, 81)
        for z in np.linspace(0.01, 2.5 * zo, 81)
    )
    assert best < xo


def test_bad_mass_ratio():
    with pytest.raises(ValueError, match="mu"):
        hinf_optimum(0.0)
    with pytest.raises(ValueError, match="mu"):
        den_hartog_tuning(-1)
