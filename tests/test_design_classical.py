"""Classical absorber limits of the beam model (issue #11, "What must be shown").

One beam mode, the cart at rest at the tip, a force at the tip and the tip as output: the q-mass
is a classical tuned-mass damper on the first mode, with

    mu = m phi_1(1)^2 = 4 m,  omega_1 = k_1^2,  f = omega_q / k_1^2,  zeta = K_dq / (2 omega_q),

and the tip receptance is ``phi_1(1)^2 / k_1^4`` times the textbook one. These tests show the
map exactly, then let ``beamcart.design.minimize`` rediscover the exact H-infinity optimum
(Nishihara & Asami 2002), and the pole-coalescence (maximum smallest damping) optimum, and check
Den Hartog's fixed points on the beam model. The closed forms themselves are checked
independently in tests/test_references.py.
"""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.analysis.design import minimize
from beamcart.analysis.references import (
    den_hartog_fixed_points,
    den_hartog_tuning,
    hinf_optimum,
    max_damping_tuning,
    tmd_receptance,
)
from beamcart.model.linear import frequency_response, state_space

K1 = float(bc.cantilever(1).k[0])
W1 = K1**2  # first beam frequency
PHI1 = float(bc.cantilever(1).values(1.0)[0])  # phi_1(1) = 2
STATIC = PHI1**2 / K1**4  # tip deflection per unit tip force of the one-mode beam
OMEGA_P = 40.0  # irrelevant here: p decouples with the cart at rest


def _plant(mu, omega_q):
    return bc.System(m=mu / PHI1**2, omega_p=OMEGA_P, omega_q=omega_q, n_modes=1)


def _tip(mu, omega_q, kdq, omega, kq=0.0):
    return frequency_response(_plant(mu, omega_q), omega, s=1.0, kq=kq, kdq=kdq)


def test_phi1_at_the_tip_is_two():
    assert_allclose(PHI1**2, 4.0, rtol=1e-14)


@pytest.mark.parametrize("formulation", ["lagrangian", "thesis"])
def test_tip_receptance_is_the_textbook_tmd(formulation):
    rng = np.random.default_rng(7)
    for _ in range(10):
        mu = rng.uniform(0.01, 0.5)
        wq, kdq, kq = rng.uniform(0.6, 1.3) * W1, rng.uniform(0, 2), rng.uniform(-1, 1)
        sysm = bc.System(m=mu / 4, omega_p=OMEGA_P, omega_q=wq, n_modes=1, formulation=formulation)
        omega = np.sort(rng.uniform(0, 2.5 * W1, 40))
        fr = frequency_response(sysm, omega, s=1.0, kq=kq, kdq=kdq)
        weff = math.sqrt(wq**2 - kq)  # K_q lowers the spring: omega_q,eff^2 = omega_q^2 - K_q
        ref = STATIC * tmd_receptance(omega / W1, weff / W1, kdq / (2 * weff), mu)
        assert_allclose(fr.response, ref, rtol=1e-12)


@pytest.mark.parametrize("mu", [0.05, 0.1, 0.2])
def test_den_hartog_fixed_points_on_the_beam(mu):
    f, zeta_dh = den_hartog_tuning(mu)
    wq = f * W1
    gp, gq = den_hartog_fixed_points(mu, f)
    height = math.sqrt(1 + 2 / mu)
    for zeta in (0.02, 0.1, zeta_dh, 0.3, 1.0):
        h = np.abs(_tip(mu, wq, 2 * zeta * wq, [gp * W1, gq * W1]).response) / STATIC
        # equal heights at P and Q, independent of the damping
        assert_allclose(h, [height, height], rtol=1e-12)
    # off the Den Hartog tuning the two fixed points are not equally high (the test can fail)
    f2 = 1.05 * f
    gp2, gq2 = den_hartog_fixed_points(mu, f2)
    h2 = np.abs(_tip(mu, f2 * W1, 2 * zeta_dh * f2 * W1, [gp2 * W1, gq2 * W1]).response)
    assert abs(h2[0] / h2[1] - 1) > 0.05


GRID = np.linspace(0.5 * W1, 1.6 * W1, 81)  # both resonances lie inside (peak() refines)


def _hinf(mu):
    def fun(x):
        return _tip(mu, x["omega_q"], x["kdq"], GRID).peak()[1] / STATIC

    return fun


@pytest.mark.parametrize("mu", [0.05, 0.1, 0.2])
def test_hinf_optimum_reproduces_nishihara_asami(mu):
    f, zeta, peak = hinf_optimum(mu)
    res = minimize(
        _hinf(mu),
        bounds={"omega_q": (0.7 * W1, 1.1 * W1), "kdq": (0.05, 2.5)},
        grid=11,
        local="nelder-mead",
        xatol=1e-10,
        fatol=1e-14,
    )
    wq, kdq = res.x["omega_q"], res.x["kdq"]
    assert res.success, res.message
    assert_allclose(wq / W1, f, rtol=1e-4)
    assert_allclose(kdq / (2 * wq), zeta, rtol=1e-4)
    assert_allclose(res.fun, peak, rtol=1e-4)
    # at the optimum the two resonance peaks are equal (the H-infinity corner)
    peaks = [h for _, h in _tip(mu, wq, kdq, GRID).peaks()]
    assert len(peaks) == 2
    assert_allclose(peaks[0], peaks[1], rtol=1e-4)


def _min_damping(mu):
    def fun(x):
        ss = state_space(_plant(mu, x["omega_q"]), 1.0, kdq=x["kdq"])
        # with the cart at rest p is decoupled: drop its row and column (state 0 and n_x)
        A = np.delete(np.delete(np.asarray(ss.A), [0, 3], axis=0), [0, 3], axis=1)
        lam = np.linalg.eigvals(A)
        return -float(np.min(-lam.real / np.abs(lam)))

    return fun


def test_p_is_decoupled_at_rest():
    A = state_space(_plant(0.1, W1), 1.0, kdq=0.3).A
    mask = np.ones(6, bool)
    mask[[0, 3]] = False
    assert np.all(A[np.ix_([0, 3], mask)] == 0) and np.all(A[np.ix_(mask, [0, 3])] == 0)


@pytest.mark.parametrize("mu", [0.05, 0.1, 0.2])
def test_max_min_damping_is_the_pole_coalescence(mu):
    f, zeta, xi = max_damping_tuning(mu)
    # the optimum is a kink where two poles meet: there the state matrix is nearly defective
    # and its eigenvalues carry rounding errors far above eps, so a simplex asked for
    # fatol = 1e-14 may never settle (mu = 0.2 ran out of evaluations on one platform's
    # rounding, at the right point); 1e-10 is above that floor, and still 1e-6 below the
    # rtol = 1e-4 checked here (measured errors 3e-11 .. 4e-10 for the three mu)
    res = minimize(
        _min_damping(mu),
        bounds={"omega_q": (0.7 * W1, 1.1 * W1), "kdq": (0.05, 4.0)},
        grid=11,
        local="nelder-mead",
        xatol=1e-8,
        fatol=1e-10,
    )
    wq, kdq = res.x["omega_q"], res.x["kdq"]
    assert res.success, res.message
    assert_allclose(wq / W1, f, rtol=1e-4)
    assert_allclose(kdq / (2 * wq), zeta, rtol=1e-4)
    assert_allclose(-res.fun, xi, rtol=1e-4)
