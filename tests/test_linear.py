"""Linearised frequencies (thesis sec. 3.1-3.2) against exact references."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.linear import frequencies, linear_matrices
from beamcart.model import make_kernel
from beamcart.motion import Tabulated
from beamcart.references import (
    exact_point_mass_frequencies,
    exact_tip_spring_mass_frequencies,
    galerkin_point_mass_frequencies,
)


@pytest.mark.parametrize("formulation", ["thesis", "lagrangian"])
def test_quartic_matches_n_mode_at_n1(formulation):
    rng = np.random.default_rng(11)
    for _ in range(25):
        sysm = bc.System(
            m=rng.uniform(0.05, 2),
            omega_p=5.0,
            omega_q=rng.uniform(0.5, 5),
            n_modes=1,
            formulation=formulation,
        )
        s, sd, sdd = rng.uniform(0, 1), rng.uniform(-0.05, 0.05), rng.uniform(-0.01, 0.01)
        a = frequencies(sysm, s, sd, sdd, model="one_mode")
        b = frequencies(sysm, s, sd, sdd, model="n_mode")
        assert_allclose([a.omega2, a.omega3], [b.omega2, b.omega3], atol=1e-10, rtol=1e-10)
        assert_allclose(np.sort(a.decay), np.sort(b.decay), atol=1e-10)


@pytest.mark.parametrize("formulation", ["thesis", "lagrangian"])
def test_linear_matrices_are_the_jacobian_of_the_kernel(formulation):
    # central differences of the compiled right-hand side about equilibrium, at a frozen state
    sysm = bc.System(m=0.8, omega_p=4.0, omega_q=2.5, n_modes=3, formulation=formulation)
    t = np.linspace(0, 10, 101)
    motion = Tabulated(t=tuple(t), s=tuple(0.2 + 0.05 * t + 0.002 * t**2), bc="not-a-knot")
    kern = make_kernel(sysm, motion, kdp=0.2, kdq=0.3)
    t0 = 5.0
    s, sd, sdd = motion(t0)
    M, C, K = linear_matrices(sysm, s, sd, sdd, kdp=0.2, kdq=0.3)
    nx = 5
    y0 = np.zeros(2 * nx)
    y0[0] = -sdd / sysm.omega_p**2  # the p equilibrium shifted by the constant s'' forcing
    h = 1e-6
    J = np.zeros((nx, 2 * nx))
    for j in range(2 * nx):
        e = np.zeros(2 * nx)
        e[j] = h
        J[:, j] = (kern.rhs(t0, y0 + e)[nx:] - kern.rhs(t0, y0 - e)[nx:]) / (2 * h)
    # x'' = -M^-1 (C x' + K x)
    assert_allclose(J[:, :nx], -np.linalg.solve(M, K), atol=1e-6)
    assert_allclose(J[:, nx:], -np.linalg.solve(M, C), atol=1e-8)


def test_bare_beam_and_tip_mass_exact():
    # m = 0: the cantilever's own frequencies k_i^2
    assert_allclose(exact_point_mass_frequencies(0.0, 0.5, 4), bc.cantilever(4).k ** 2, rtol=1e-12)
    # tip mass ratio 1: lambda_1 = 1.2479 (Blevins, Formulas for Natural Frequency, Table 8-8)
    assert_allclose(np.sqrt(exact_point_mass_frequencies(1.0, 1.0, 1)), 1.2479, atol=1e-4)
    # the general determinant at s = 1 agrees with the classic tip-mass equation
    b = np.sqrt(exact_point_mass_frequencies(0.5, 1.0, 3))
    classic = (
        1 + np.cos(b) * np.cosh(b) + 0.5 * b * (np.cos(b) * np.sinh(b) - np.sin(b) * np.cosh(b))
    )
    assert np.max(np.abs(classic / np.cosh(b))) < 1e-12


@pytest.mark.parametrize("m", [0.1, 0.5, 1.0, 2.0])
@pytest.mark.parametrize("s", [0.5, 1.0])
def test_galerkin_converges_from_above_to_exact_point_mass(m, s):
    exact = exact_point_mass_frequencies(m, s, 3)
    prev = None
    for n in (1, 2, 4, 8, 12):
        g = galerkin_point_mass_frequencies(m, s, n)[: min(3, n)]
        err = g - exact[: g.size]
        assert np.all(err > -1e-10), (n, err)  # Rayleigh-Ritz: upper bounds
        if prev is not None:
            assert np.all(err[: prev.size] <= prev + 1e-12)  # monotone in n
        prev = err
    assert prev[0] / exact[0] < 1e-4  # n = 12: first frequency within 1e-4 relative


def test_spring_mass_at_tip_exact_vs_n_mode():
    # the q-spring mass at s = 1 with the cart at rest is a beam + 2-DOF attachment
    exact = exact_tip_spring_mass_frequencies(1.0, 2.0, 3)
    errs = []
    for n in (2, 4, 8, 12):
        sysm = bc.System(m=1.0, omega_q=2.0, omega_p=80.0, n_modes=n)
        f = frequencies(sysm, 1.0)
        w = np.sort(f.omega[np.abs(f.omega - 80.0) > 1e-9])[:3]
        assert np.all(w - exact[: w.size] > -1e-10)
        errs.append(w[0] - exact[0])
    assert errs == sorted(errs, reverse=True) and errs[-1] < 1e-4


def test_p_mode_decouples_and_pair_identified_across_crossing():
    # sweeping omega_q through beam mode 1: Omega_2 >= Omega_3 always, Omega_1 = omega_p
    for wq in np.linspace(0.5, 6.0, 23):
        f = frequencies(bc.System(m=0.1, omega_p=4.4, omega_q=wq), 0.9, 1 / 300)
        assert f.omega2 >= f.omega3
        assert_allclose(f.omega1, 4.4, rtol=1e-12)
        assert f.omega.size == 6


def test_bad_model_name():
    with pytest.raises(ValueError, match="model"):
        frequencies(bc.System(), 0.5, model="two_mode")
