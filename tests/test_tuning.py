"""Internal-resonance tuning and the controller (thesis sec. 3.2-3.3)."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.control import InternalResonanceController
from beamcart.control.tuning import (
    sweep_acceleration,
    sweep_mass,
    sweep_omega_q,
    tune,
)
from beamcart.model.linear import frequencies
from beamcart.model.piecewise import pp_table


def _closed_form(m, s):
    phi = float(bc.cantilever(1).values(s)[0])
    w1 = math.sqrt(bc.cantilever(1).k[0] ** 4 / (1 + m * phi**2))
    eps = m * phi**2 / (1 + m * phi**2)
    return w1 * math.sqrt(1 - eps), w1 * math.sqrt(eps / (1 - eps))


@pytest.mark.parametrize("m", [0.1, 1.0])
@pytest.mark.parametrize("s", [0.2, 0.5, 0.9, 1.0])
def test_one_mode_optimum_at_rest_is_the_closed_form(m, s):
    # derived in beamcart.tuning's docstring: omega_q* = w1 sqrt(1 - eps), sigma_min > 0
    wq, smin = _closed_form(m, s)
    t = tune(bc.System(m=m), s)
    assert abs(t.omega_q - wq) < 1e-8  # located to 1e-8 in omega_q (measured ~1e-15)
    assert_allclose(t.sigma, smin, rtol=1e-10)
    assert t.sigma > 0  # veering: no exact 1:1 resonance once m phi_1(s)^2 > 0
    # independent check: the tuned springs in the one-mode state-space model (an eigenvalue
    # problem, not the quartic the tuning solved) give Omega_1 = 2 Omega_3 and the same sigma
    tuned = bc.System(m=m, omega_p=t.omega_p, omega_q=t.omega_q, n_modes=1)
    f = frequencies(tuned, s, model="n_mode")
    assert_allclose(f.omega1, 2 * f.omega3, rtol=1e-10)
    assert_allclose(f.sigma, t.sigma, rtol=1e-9)


def test_sigma_is_minimal_and_positive_while_moving():
    sysm = bc.System(m=0.1)
    t = tune(sysm, 0.9, 1 / 300, 0.0)
    for d in (-1e-3, 1e-3, -0.05, 0.05):
        f = frequencies(
            dataclasses.replace(sysm, omega_q=t.omega_q + d), 0.9, 1 / 300, model="one_mode"
        )
        assert f.sigma > t.sigma
    sw = sweep_omega_q(sysm, np.linspace(0.5, 6, 400), 0.9, 1 / 300)
    assert np.all(sw.sigma > 0) and sw.sigma.min() >= t.sigma - 1e-12


def test_n_mode_tuning_close_to_one_mode():
    one = tune(bc.System(m=0.1, n_modes=4), 0.9, model="one_mode")
    four = tune(bc.System(m=0.1, n_modes=4), 0.9, model="n_mode")
    # measured: omega_q* differs by 2.4e-3 (0.09 %), Omega_3 by 4e-5 (docs/validation.md)
    assert abs(one.omega_q - four.omega_q) / four.omega_q < 5e-3
    assert four.sigma > 0


def test_acceleration_has_little_influence_fig_3_6():
    # thesis sec. 3.2: over T = 7..407 (s'' = -0.0408..-1.2e-5) the tuning barely changes
    c = sweep_acceleration(bc.System(m=0.1), np.array([7.0, 20.0, 100.0, 407.0]), s=0.9)
    assert np.ptp(c.omega_q) / c.omega_q.mean() < 0.01
    assert np.ptp(c.omega3) / c.omega3.mean() < 0.01


def test_mass_increases_minimum_gap_fig_3_4():
    c = sweep_mass(bc.System(), np.linspace(0.02, 2.0, 30), s=0.9)
    assert np.all(np.diff(c.sigma) > 0)
    assert np.all(np.diff(c.omega_q) < 0)


@pytest.mark.parametrize("tuning", ["one_mode", "n_mode"])
def test_controller_keeps_omega1_equal_2_omega3_along_path(tuning):
    sysm = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    motion = bc.Trapezoid()
    ctl = InternalResonanceController(kdp=0.3, kdq=0.3, tuning=tuning, grid_dt=2.0)
    breaks, coeffs = ctl.schedule(sysm, motion, 420.0)
    rng = np.random.default_rng(5)
    ts = np.sort(rng.uniform(0, 420, 25))
    g = pp_table(breaks, coeffs, ts)[0]
    worst = 0.0
    for t, (kp, kq) in zip(ts, g, strict=True):
        s, sd, sdd = motion(t)
        eff = dataclasses.replace(
            sysm, omega_p=math.sqrt(12.0**2 - kp), omega_q=math.sqrt(8.0**2 - kq)
        )
        f = frequencies(eff, s, sd, sdd, model=tuning)
        worst = max(worst, abs(f.omega1 - 2 * f.omega3) / f.omega1)
    assert worst < 1e-6, worst


def test_controlled_simulation_runs_and_damps():
    sysm = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    ctl = InternalResonanceController(kdp=0.3, kdq=0.3)
    r = bc.simulate(
        sysm,
        bc.Trapezoid(t1=20, t2=60, t3=80),
        bc.Initial(),
        t_end=80,
        controller=ctl,
        sample_dt=0.05,
    )
    assert r.complete
    assert r.controller["kind"] == "internal_resonance"
    assert np.max(np.abs(r.tip[-200:])) < np.max(np.abs(r.tip[:200]))


def test_controller_validation():
    with pytest.raises(ValueError, match=r"controller\.tuning"):
        InternalResonanceController(tuning="three_mode")
    with pytest.raises(ValueError, match=r"controller\.grid_dt"):
        InternalResonanceController(grid_dt=0.0)


def test_controller_with_stationary_cart_is_constant_tuning():
    sysm = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    ctl = InternalResonanceController()
    _, coeffs = ctl.schedule(sysm, bc.Stationary(0.7), 50.0)
    t = tune(sysm, 0.7)
    assert_allclose(coeffs[0, 0], [144 - t.omega_p**2, 64 - t.omega_q**2])
