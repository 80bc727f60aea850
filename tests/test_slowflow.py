"""The slow flow (issue #13): the engine against the textbook, the coefficients against the kernel,
the slow flow against direct integration, the frozen-state 2:1 results against their closed forms.

Reference: Nayfeh and Mook, *Nonlinear Oscillations* (Wiley 1979), sec. 6.5 (two-degree-of-
freedom systems with quadratic nonlinearities, internal resonance omega_2 ~ 2 omega_1): the
modulation equations, the exchange of energy and the saturation of the directly excited mode.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import beamcart as bc
from beamcart.analysis import slowflow as sf
from beamcart.analysis.metrics import envelope
from beamcart.analysis.slowflow import coefficients as sf_coef
from beamcart.analysis.slowflow import table as sf_table
from beamcart.control.tuning import tune
from beamcart.io.config import load_config
from beamcart.model.kernel import make_kernel
from beamcart.model.linear import frequencies, linear_matrices

sp = pytest.importorskip("sympy")


# ----------------------------------------------------------------------- the engine
def _nm_symbols():
    u1, u2, v1, v2 = sp.symbols("u1 u2 v1 v2")
    w1, w2, mu1, mu2, d1, d2, sig = sp.symbols(
        "omega1 omega2 mu1 mu2 delta1 delta2 sigma", positive=True
    )
    return u1, u2, v1, v2, w1, w2, mu1, mu2, d1, d2, sig


def test_engine_reproduces_the_nayfeh_mook_modulation_equations():
    u1, u2, v1, v2, w1, w2, mu1, mu2, d1, d2, sig = _nm_symbols()
    # u1'' + w1^2 u1 = -eps (2 mu1 u1' + d1 u1 u2), u2'' + w2^2 u2 = -eps (2 mu2 u2' + d2 u1^2)
    m = sf.derive(
        [-2 * mu1 * v1 - d1 * u1 * u2, -2 * mu2 * v2 - d2 * u1**2],
        [u1, u2],
        [v1, v2],
        omega=[w1, w2],
        resonances=[(-2, 1)],
    )
    da, dp, (a1, a2), (g,) = m.polar([(-2, 1)], [sig])
    # N&M (6.5.x): gamma = beta2 - 2 beta1 + sigma T1
    expected_da = [
        -mu1 * a1 - d1 / (4 * w1) * a1 * a2 * sp.sin(g),
        -mu2 * a2 + d2 / (4 * w2) * a1**2 * sp.sin(g),
    ]
    expected_dp = [d1 / (4 * w1) * a1 * a2 * sp.cos(g), d2 / (4 * w2) * a1**2 * sp.cos(g)]
    for got, want in zip(da + dp, expected_da + expected_dp, strict=True):
        assert sp.simplify(got - want) == 0
    # the complex form: 2 i w1 (A1' + mu1 A1) = -d1 A2 conj(A1) e^{i sigma T1}
    A1, A2 = m.A
    th1, th2 = m.theta
    c = m.complex()
    want1 = -mu1 * A1 + sp.I * d1 / (2 * w1) * A2 * m.Abar[0] * sp.exp(sp.I * (th2 - 2 * th1))
    assert sp.simplify(c[0] - want1) == 0


def test_engine_duffing_backbone_and_adiabatic_factor():
    # u'' + w^2 u = -eps alpha u^3: beta' = 3 alpha a^2 / (8 w) (N&M eq. 4.1.x)
    u, v, w, al = sp.symbols("u v omega alpha", positive=True)
    m = sf.derive([-al * u**3], [u], [v], omega=[w], resonances=[])
    da, dp, (a,), _ = m.polar([], [])
    assert sp.simplify(da[0]) == 0
    assert sp.simplify(dp[0] - 3 * al * a**3 / (8 * w)) == 0
    # slowly varying frequency, nothing else: a' = -Omega' a / (2 Omega), so a^2 Omega (E/omega)
    # is invariant
    m = sf.derive([sp.Integer(0) * u], [u], [v], omega=[w], resonances=[], slow=True)
    da, dp, (a,), _ = m.polar([], [])
    assert sp.simplify(da[0] + m.domega[0] * a / (2 * w)) == 0
    assert sp.simplify(dp[0]) == 0


def test_stored_term_table_equals_a_fresh_derivation():
    fresh = sf.modal_table()
    stored = sf.load_table()
    assert json.loads(json.dumps(fresh)) == stored


# ------------------------------------------------------- coefficients against the kernel
@pytest.mark.parametrize("formulation", ["lagrangian", "thesis"])
def test_quadratic_forces_are_exactly_the_kernel_minus_its_linearisation(formulation):
    """M0 x'' + C x' + K x - f0 = N(x, x', x''_kernel) holds exactly at any state."""
    rng = np.random.default_rng(3)
    sysm = bc.System(m=0.7, omega_p=2.1, omega_q=1.3, n_modes=3, formulation=formulation)
    mo = bc.Trapezoid(t1=50.0, t2=60.0, t3=120.0)
    t = 20.0  # accelerating: s, s', s'' all nonzero
    s, sd, sdd = mo(t)
    ker = make_kernel(sysm, mo)
    M, C, K = linear_matrices(sysm, s, sd, sdd)
    for _ in range(5):
        y = rng.normal(scale=0.05, size=ker.n_state)
        nx = ker.n_modes + 2
        x, xd = y[:nx], y[nx:]
        xdd = ker.accelerations(t, y)
        f0 = np.zeros(nx)
        f0[0] = -sysm.m * sdd
        lhs = M @ xdd + C @ xd + K @ x - f0
        rhs = sf.quadratic_forces(sysm, s, sd, x, xd, xdd)
        np.testing.assert_allclose(lhs, rhs, rtol=1e-11, atol=1e-13)


def test_modes_are_mass_normalised_and_their_frequencies_are_the_linear_ones():
    sysm = bc.System(m=1.0, omega_p=1.6, omega_q=0.9, n_modes=4)
    co = sf.modal_coefficients(sysm, bc.Stationary(s=0.9), np.array([0.0, 1.0]))
    M, _, K = linear_matrices(sysm, 0.9)
    Phi = co.phi[0]
    np.testing.assert_allclose(Phi.T @ M @ Phi, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(Phi.T @ K @ Phi, np.diag(co.omega[0] ** 2), atol=1e-9)
    f = frequencies(sysm, 0.9)
    np.testing.assert_allclose(co.omega[0, :3], [f.omega1, f.omega2, f.omega3], rtol=1e-12)


# --------------------------------------------- the textbook checks by direct integration
def _two_mode_rhs(w1, w2, d1, d2, mu1=0.0, mu2=0.0, F=0.0, Om=0.0):
    def f(t, y):
        u1, u2, v1, v2 = y
        return [
            v1,
            v2,
            -(w1**2) * u1 - 2 * mu1 * v1 - d1 * u1 * u2,
            -(w2**2) * u2 - 2 * mu2 * v2 - d2 * u1**2 + F * math.cos(Om * t),
        ]

    return f


def _exchange_error(a0: float) -> float:
    """Max |a1_numerical - a0 sech(kappa t)| / a0 over t in [0, 3 / kappa]."""
    w1, w2, d1, d2 = 1.0, 2.0, 1.0, 1.0
    tr = sf.Triad(omega_low=w1, omega_high=w2, g_low=1j * d1 / (2 * w1), g_high=1j * d2 / (2 * w2))
    A0 = a0 / 2
    kappa = A0 * math.sqrt(tr.c[0] * tr.c[1])
    t = np.linspace(0.0, 3.0 / kappa, 3001)
    sol = solve_ivp(
        _two_mode_rhs(w1, w2, d1, d2),
        (0, t[-1]),
        [a0, 0, 0, 0],
        method="DOP853",
        t_eval=t,
        rtol=1e-10,
        atol=1e-12 * a0,
    )
    a1 = np.hypot(sol.y[0], sol.y[2] / w1)  # amplitude of the low mode
    return float(np.max(np.abs(a1 - 2 * tr.sech(A0, t))) / a0)


def test_exchange_is_a_sech_pulse_and_the_error_falls_linearly_with_amplitude():
    e1, e2 = _exchange_error(0.02), _exchange_error(0.002)
    assert e2 < 0.01  # within 1 % at small amplitude (measured 2.2e-3 at 0.002)
    assert e1 / e2 >= 10 * 0.8  # at least linear in the amplitude (measured ratio ~ 10)


def test_forced_damped_saturation_amplitude_matches_the_closed_form():
    # N&M sec. 6.5: above threshold the directly excited mode saturates at
    # a2 = 4 w1 sqrt(mu1^2 + nu^2) / delta1, nu = (sigma1 + sigma2) / 2, whatever F
    eps = 0.004
    w1, sig1, sig2, mu1, mu2, d1, d2 = 1.0, eps, 0.5 * eps, eps, eps, 1.0, 1.0
    w2 = 2 * w1 + sig1
    Om = w2 + sig2
    a2_sat = 4 * w1 * math.hypot(mu1, 0.5 * (sig1 + sig2)) / d1
    got = []
    for factor in (2.0, 4.0):  # F at 2x and 4x the saturation threshold
        F = factor * a2_sat * 2 * w2 * math.hypot(mu2, sig2)
        t_end = 25 / eps
        sol = solve_ivp(
            _two_mode_rhs(w1, w2, d1, d2, mu1, mu2, F, Om),
            (0, t_end),
            [1e-3, 0, 0, 0],
            method="DOP853",
            rtol=1e-9,
            atol=1e-12,
            t_eval=np.linspace(t_end - 4 / eps, t_end, 4001),
        )
        got.append(float(np.mean(np.hypot(sol.y[1], sol.y[3] / w2))))
    # measured 0.94 % and 2.1 % off (first order: the error is O(a1), a1 = 0.03 and 0.05)
    assert got[0] == pytest.approx(a2_sat, rel=0.015)
    assert got[1] == pytest.approx(a2_sat, rel=0.03)
    assert got[1] / got[0] < 1.02  # doubling F leaves a2 where it was (linear theory: x2)


# ------------------------------------------------------------------ the 2:1 triad
def _rest_system(formulation="lagrangian"):
    s0 = bc.System(m=1.0, n_modes=4, formulation=formulation)
    tu = tune(s0, 0.9)
    return dataclasses.replace(s0, omega_p=tu.omega_p, omega_q=tu.omega_q)


def test_lagrangian_coupling_obeys_manley_rowe_and_the_thesis_equations_do_not():
    tr = sf.triad_at_rest(_rest_system(), 0.9)
    assert abs(tr.g_low.real) < 1e-14 and abs(tr.g_high.real) < 1e-14  # conservative
    # J_L + 2 J_H invariant (J = 2 Omega |A|^2) <=> c_L / c_H = 2 Omega_H / Omega_L, up to the
    # detuning (Omega_H = 2 Omega_L + sigma): exact at first order in sigma
    cl, ch = tr.c
    assert cl / ch == pytest.approx(2 * tr.omega_high / tr.omega_low, rel=5 * abs(tr.sigma))
    th = sf.triad_at_rest(_rest_system("thesis"), 0.9)
    assert th.c[0] / th.c[1] == pytest.approx(0.5 * cl / ch, rel=1e-2)  # off by a factor 2


def test_exchange_period_matches_the_integrated_slow_flow():
    sysm = _rest_system()
    tr = sf.triad_at_rest(sysm, 0.9)
    r = sf.solve(sysm, bc.Stationary(s=0.9), bc.Initial(tip=1e-2, p=0.0, q=0.0), t_end=6000.0)
    T = tr.exchange_period(r.A[0, 2], r.A[0, 0])
    ap = np.abs(r.A[:, 0])
    first = r.t[np.argmax(ap[r.t < 0.75 * T])]  # the p mode peaks at half the period
    assert first == pytest.approx(T / 2, abs=2 * r.step)
    # the residual detuning of one-mode tuning sets it: with sigma = 0 it would be infinite
    assert math.isinf(dataclasses.replace(tr, sigma=0.0).exchange_period(r.A[0, 2], 0.0))


def test_fixed_points_and_the_parametric_threshold():
    tr = sf.triad_at_rest(_rest_system(), 0.9)
    thr = tr.parametric_threshold()
    for ah, stable in ((0.5 * thr, True), (2.0 * thr, False)):
        fp = tr.fixed_points(ah**2 / tr.c[1])
        semi = fp[0]
        assert semi["kind"] == "high mode only" and semi["stable"] is stable
        growth = math.sqrt(max(0.0, abs(tr.g_low) ** 2 * ah**2 - tr.sigma**2 / 4))
        assert semi["max_growth"] == pytest.approx(growth, rel=1e-5, abs=1e-12)
    # the phase-locked states keep the invariant and are stationary
    for f in tr.fixed_points((2 * thr) ** 2 / tr.c[1])[1:]:
        n = f["a_low"] ** 2 / tr.c[0] + f["a_high"] ** 2 / tr.c[1]
        assert n == pytest.approx((2 * thr) ** 2 / tr.c[1], rel=1e-9)


def test_damped_decay_is_algebraic_with_p_damping_only_and_exponential_with_q_damping():
    sysm = _rest_system()
    tr = sf.triad_at_rest(sysm, 0.9, kdp=0.3, kdq=0.0)
    assert tr.mu_low == pytest.approx(0.0, abs=1e-14) and tr.mu_high == pytest.approx(0.15)
    kap = tr.algebraic_rate()
    a0 = 0.5  # a model ODE: the amplitude only sets the time scale
    t = np.linspace(0.0, 50.0 / (kap * a0**2), 400)
    aL, _ = tr.integrate(a0, 0.0, t)
    # slaved high mode: |A_L|^2 = a0^2 / (1 + 2 kappa a0^2 t) -> 1 / (2 kappa t), algebraic
    late = slice(200, None)
    np.testing.assert_allclose(
        np.abs(aL[late]) ** 2 * (1 + 2 * kap * a0**2 * t[late]) / a0**2, 1.0, rtol=0.01
    )
    tr2 = sf.triad_at_rest(sysm, 0.9, kdp=0.3, kdq=0.3)
    aL, _ = tr2.integrate(1e-4, 0.0, np.array([0.0, 10.0, 20.0]))
    rate = -np.log(np.abs(aL[2] / aL[1])) / 10.0
    assert rate == pytest.approx(tr2.mu_low, rel=1e-3)  # small amplitude: exponential


# ------------------------------------------------------- the slow flow of beamcart
def test_slow_flow_at_rest_follows_the_full_model_at_small_amplitude():
    sysm = _rest_system()
    mo = bc.Stationary(s=0.9)
    ini = bc.Initial(tip=1e-2, p=0.0, q=0.0)
    r = sf.solve(sysm, mo, ini, t_end=1500.0)
    full = bc.simulate(sysm, mo, ini, 1500.0, sample_dt=0.05, rtol=1e-9, atol=1e-11)
    # measured 1.2 % (tip) and 2.3 % (q): first order leaves out the bounded O(a^2) response
    # to the non-resonant terms (the same reason as for p below)
    for name, tol in (("tip", 0.02), ("q", 0.03)):
        ef = envelope(full.t, getattr(full, name))
        es = np.interp(full.t, r.sample_t, r.envelope(name))
        assert np.max(np.abs(ef - es)) / np.max(ef) < tol, name
    # p: first order has no non-resonant (bounded, O(a^2)) response, only the resonant growth;
    # at t = 1500 the growth is ~15 x the bounded part (measured p peak error 1.6 %)
    ef = envelope(full.t, full.p)
    es = np.interp(full.t, r.sample_t, r.envelope("p"))
    assert es[-1] == pytest.approx(ef[-1], rel=0.05)
    assert np.max(np.abs(ef - es)) < 0.3 * np.max(ef)


def test_step_halving_changes_the_slow_flow_little():
    cfg = load_config("examples/set1.toml")
    ini = dataclasses.replace(cfg.initial, tip=1e-2)
    args = (cfg.plant_system, cfg.motion, ini, cfg.bound_controller, 400.0)
    a = sf.solve(*args)
    b = sf.solve(*args, step=a.step / 2)
    for name in sf.SIGNALS:
        ea, eb = a.envelope(name), b.envelope(name)
        assert np.max(np.abs(ea - eb)) / np.max(eb) < 2e-3, name


def test_lawson_integrates_a_mode_s_own_damping_exactly_whatever_the_step():
    # p alone (beam and q at rest, cart at rest): the quadratic rows need the pair's amplitudes,
    # which stay exactly zero, so p obeys A' = kappa A, kappa = -K_dp / 2 (+ i x a real shift):
    # Lawson's factor is exact at any step; classical RK4 at h |kappa| = 1 is not (its
    # amplification factor is 1 - 1 + 1/2 - 1/6 + 1/24 = 0.375 against e^-1 = 0.368)
    sysm = _rest_system()
    kdp, p0, h = 1.0, 1e-3, 2.0
    mu = kdp / 2
    ini = bc.Initial(tip=0.0, p=p0, q=0.0)
    ctl = bc.ConstantGains(kdp=kdp)
    rel = {}
    for integ in sf.INTEGRATORS:
        r = sf.solve(sysm, bc.Stationary(s=0.9), ini, ctl, 20.0, step=h, integrator=integ)
        assert np.all(r.A[:, 1:3] == 0.0)  # the pair is never excited
        decay = np.abs(r.A[:, 0]) / abs(r.A[0, 0])
        rel[integ] = float(np.max(np.abs(decay / np.exp(-mu * r.t) - 1.0)))
    assert rel["lawson"] < 1e-13
    assert rel["rk4"] > 0.1  # (0.375 / 0.368)^10 - 1 = 0.2 at t = 20


def test_lawson_and_rk4_converge_to_one_slow_flow_and_lawson_takes_fewer_steps_on_set2():
    cfg = load_config("examples/set2.toml")
    args = (cfg.plant_system, cfg.motion, cfg.initial, cfg.bound_controller, cfg.t_end)
    fine = [sf.solve(*args, step=0.02, integrator=i) for i in sf.INTEGRATORS]
    for name in sf.SIGNALS:  # measured 9e-13 of the envelope's peak
        a, b = (f.envelope(name) for f in fine)
        assert np.max(np.abs(a - b)) < 1e-9 * np.max(b), name
    # the default step: bounded by Set 2's damping (0.634 / tau) under rk4, not under lawson
    law, rk4 = (sf.solve(*args, integrator=i) for i in sf.INTEGRATORS)
    assert law.t.size < 0.65 * rk4.t.size  # measured 503 against 874 samples
    for r in (law, rk4):  # what bounded the step is recorded, and it is what bounded the step
        assert r.step == pytest.approx(min(1.0, 0.6 / sum(r.step_rates.values())), rel=1e-12)
    assert (law.integrator, rk4.integrator) == ("lawson", "rk4")
    assert rk4.step_rates["linear"] > 5 * law.step_rates["linear"]  # measured 0.634, 0.078
    assert sf.solve(*args, step=0.5).step_rates == {}
    for name in sf.SIGNALS:  # and both stay close to the fine one (measured 1.6e-3, 5e-4)
        ref = fine[0].envelope(name)
        assert np.max(np.abs(law.envelope(name) - ref)) < 3e-3 * np.max(ref), name
    with pytest.raises(ValueError, match="integrator"):
        sf.solve(*args, integrator="euler")


def test_memoised_path_gives_the_cold_result_in_a_velocity_gain_sweep():
    # solve memoises the schedule and the modes per tuning and path, not per velocity gains:
    # a K_dp, K_dq sweep must reuse them and still give, bit for bit, what a cold call gives
    cfg = load_config("examples/set2.toml")
    ctl = cfg.bound_controller
    args = (cfg.plant_system, cfg.motion, cfg.initial)
    sf.clear_cache()
    sf.solve(*args, ctl, cfg.t_end)
    paths = sf_coef._PATHS.snapshot()
    for kdp, kdq in [(0.0, 0.0), (0.5 * ctl.kdp, 2.0 * ctl.kdq + 0.01)]:
        c = dataclasses.replace(ctl, kdp=kdp, kdq=kdq)
        for damped_rates in (False, True):
            warm = sf.solve(*args, c, cfg.t_end, damped_rates=damped_rates)
            assert sf_coef._PATHS.snapshot().keys() == paths.keys()
            now = sf_coef._PATHS.snapshot()
            assert all(now[k][3] is v[3] for k, v in paths.items())  # reused, not rebuilt
            sf.clear_cache()
            cold = sf.solve(*args, c, cfg.t_end, damped_rates=damped_rates)
            paths = sf_coef._PATHS.snapshot()
            assert warm.step == cold.step
            assert np.array_equal(warm.A, cold.A) and np.array_equal(warm.theta, cold.theta)
            assert np.array_equal(warm.envelope("tip"), cold.envelope("tip"))
    # and the velocity gains do change the result (the memo does not freeze them)
    a = sf.solve(*args, dataclasses.replace(ctl, kdp=0.0, kdq=0.0), cfg.t_end)
    b = sf.solve(*args, ctl, cfg.t_end)
    assert not np.allclose(a.amplitudes[-1], b.amplitudes[-1], rtol=1e-3)


def test_quadratic_coefficients_from_the_tensors_equal_the_symbolic_table():
    # the damped_rates option computes the quadratic rows numerically from P, R, S, T; with
    # kappa = 0 that must be the SymPy-derived table, term for term (an independent check of both)
    cfg = load_config("examples/set2.toml")
    r = sf.solve(cfg.plant_system, cfg.motion, cfg.initial, cfg.bound_controller, cfg.t_end)
    tab = sf_table.compiled_table()
    rows = np.flatnonzero(tab.f2[:, 0] >= 0)
    a, b = sf_coef.gammas(r.coef, rows), sf_coef.quadratic_gammas(r.coef, rows)
    assert np.max(np.abs(a - b)) <= 1e-13 * np.max(np.abs(a))


def test_damped_rates_give_the_free_damped_oscillator_its_phase():
    # p alone (beam and q at rest, cart at rest) is a linear damped oscillator,
    # p'' + K_dp p' + omega_p^2 p = 0, p(0) = p0, p'(0) = 0:
    # p = p0 e^{-mu t} (cos w t + (mu / w) sin w t), mu = K_dp / 2, w = sqrt(omega_p^2 - mu^2).
    # Strict first order starts it as p0 e^{-mu t} cos(omega_p t): an error ~ mu / omega_p;
    # with the damped rate the O(mu / omega) term is there and what remains is the O(mu^2)
    # frequency shift, mu^2 t / (2 omega_p) (measured: 3.0e-2 and 4.4e-3 of p0 over t <= 10,
    # against mu / omega_p = 3.1e-2 and mu^2 t / (2 omega_p) = 7.7e-3 at t = 10)
    sysm = _rest_system()
    kdp, p0 = 0.1, 1e-3
    ini = bc.Initial(tip=0.0, p=p0, q=0.0)
    ctl = bc.ConstantGains(kdp=kdp)
    mu = kdp / 2
    w = math.sqrt(sysm.omega_p**2 - mu**2)
    errs = []
    for damped in (False, True):
        r = sf.solve(sysm, bc.Stationary(s=0.9), ini, ctl, 10.0, damped_rates=damped)
        t, sig = r.samples()
        exact = p0 * np.exp(-mu * t) * (np.cos(w * t) + mu / w * np.sin(w * t))
        errs.append(float(np.max(np.abs(sig["p"] - exact))) / p0)
    assert errs[0] > 0.5 * mu / sysm.omega_p  # the strict phase error is there
    assert errs[1] < 0.15 * errs[0]
    assert errs[1] < 1.5 * mu**2 * 10.0 / (2 * sysm.omega_p)


def test_rebuilt_signals_are_phi_times_the_modal_coordinates():
    # samples(): x = Phi(t) u + p_static e_p, u_k = 2 Re(A_k e^{i theta_k}) (A linear, theta
    # cubic Hermite between nodes, Phi and p_static linear on the coefficient grid), checked
    # against a direct evaluation at a few samples
    cfg = load_config("examples/set1.toml")
    r = sf.solve(cfg.plant_system, cfg.motion, cfg.initial, cfg.bound_controller, cfg.t_end)
    ts, sig = r.samples()
    co = r.coef
    for j in (0, 1234, 4000, 6001, ts.size - 1):
        tt = ts[j]
        i = min(max(int(np.searchsorted(r.t, tt, side="right")) - 1, 0), r.t.size - 2)
        if r.t[i + 1] <= r.t[i]:
            i += 1
        h = r.t[i + 1] - r.t[i]
        x = (tt - r.t[i]) / h
        A = (1 - x) * r.A[i] + x * r.A[i + 1]
        th = (
            (2 * x**3 - 3 * x**2 + 1) * r.theta[i]
            + (x**3 - 2 * x**2 + x) * h * r.omega[i]
            + (3 * x**2 - 2 * x**3) * r.theta[i + 1]
            + (x**3 - x**2) * h * r.omega[i + 1]
        )
        u = 2 * np.real(A * np.exp(1j * th))
        seg = r.segment[i]
        cs = np.flatnonzero(r.coef_segment == seg)
        c = min(max(int(np.searchsorted(co.t[cs], tt, side="right")) - 1, 0), cs.size - 2)
        c0, c1 = cs[c], cs[c + 1]
        wgt = min(max((tt - co.t[c0]) / (co.t[c1] - co.t[c0]), 0.0), 1.0)
        phi = (1 - wgt) * co.phi[c0] + wgt * co.phi[c1]
        X = phi @ u
        ps = (1 - wgt) * co.p_static[c0] + wgt * co.p_static[c1]
        scale = np.max(np.abs(sig["tip"]))
        assert sig["tip"][j] == pytest.approx(X[2:] @ co.tip, abs=1e-12 * scale)
        assert sig["q"][j] == pytest.approx(X[1], abs=1e-12 * scale)
        assert sig["p"][j] == pytest.approx(X[0] + ps, abs=1e-12 * scale)


def test_result_forms_and_bad_inputs(tmp_path):
    sysm = _rest_system()
    r = sf.solve(sysm, bc.Stationary(s=0.9), bc.Initial(tip=1e-3, p=0.0, q=0.0), t_end=50.0)
    ds = r.to_xarray()
    assert ds["amplitude"].attrs["units"] and ds["envelope_tip"].shape == r.sample_t.shape
    assert r.amplitudes.shape == (r.t.size, 3) and r.phases.shape == (r.t.size, 3)
    assert r.envelope("tip")[0] == pytest.approx(1e-3, rel=1e-6)
    fig = r.plot()
    assert len(fig.axes) == 3
    with pytest.raises(ValueError, match="name"):
        r.envelope("alpha")
    with pytest.raises(ValueError, match="band"):
        sf.solve(sysm, bc.Stationary(s=0.9), band=-1.0)
    with pytest.raises(ValueError, match="t_end"):
        sf.solve(sysm, bc.Stationary(s=0.9), t_end=0.0)


def test_fast_objective_tracks_the_full_beam_energy_at_small_amplitude():
    from beamcart.analysis.design import evaluate

    cfg = load_config("examples/set2.toml")
    ini = dataclasses.replace(cfg.initial, tip=1e-2)
    f = sf.fast_objective(cfg.plant_system, cfg.motion, ini, cfg.bound_controller, 400.0)
    for x in ({"kdp": 0.3, "kdq": 0.3}, {"kdp": 0.0, "kdq": 0.9}):
        ctl = dataclasses.replace(cfg.bound_controller, **x)
        full = bc.simulate(cfg.plant_system, cfg.motion, ini, None, ctl, sample_dt=0.05)
        assert f(x) == pytest.approx(evaluate(full)["beam_energy"], rel=0.03)


def test_cli_slowflow_writes_envelopes_figure_and_timings(tmp_path):
    import xarray as xr

    from beamcart.apps.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[system]\nm = 1.0\nomega_p = 1.6157761520387126\nomega_q = 0.8845472994973476\n"
        "[motion]\nkind = 'stationary'\ns = 0.9\n[initial]\ntip = 0.001\np = 0.0\nq = 0.0\n"
        "[solver]\nt_end = 60.0\nsample_dt = 0.05\n"
    )
    out = tmp_path / "out"
    assert main(["slowflow", str(cfg), "--out", str(out), "--quiet"]) == 0
    rec = json.loads((out / "slowflow.json").read_text())
    assert rec["timings"]["full_s"] > 0 and rec["timings"]["slowflow_s"] > 0
    assert rec["envelopes"]["tip"]["max_error_over_peak"] < 0.01
    ds = xr.open_dataset(out / "slowflow.nc", engine="h5netcdf")
    # CF units: nondimensional is "1" ("l" would be the litre to a UDUNITS reader)
    for v in [*ds.data_vars, "t", "t_sample"]:
        unit = "rad" if v == "phase" else "1"
        assert ds[v].attrs["units"] == unit and ds[v].attrs["long_name"], v
    assert "envelope_q" in ds and "time" not in ds.coords  # no SI time without [physical]
    ds.close()
    assert (out / "slowflow.png").is_file()
    # bad input: one line, exit 2, nothing written
    assert main(["slowflow", str(cfg), "--out", str(tmp_path / "bad"), "--band", "-1"]) == 2
    assert not (tmp_path / "bad").exists()
    # the folder is beamcart's: --force may replace it
    assert main(["slowflow", str(cfg), "--out", str(out), "--force", "--no-full", "--quiet"]) == 0


def test_the_timing_line_says_faster_or_slower_and_first_call_only_once(tmp_path, capsys):
    """Issue #23 item 5: "0.0091 x less than the full model's 0.16 s" meant 110 times slower,
    and "(a first call ...)" was printed on every call."""
    from beamcart.apps.cli import main
    from beamcart.io import jobs

    first = "(first call, includes compilation and modes along the path)"
    assert jobs.slowflow_timing(17.6, 0.16, first_call=True) == (
        f"slow flow 17600.0 ms {first} vs full model 0.16 s: 110 x slower"
    )
    assert jobs.slowflow_timing(0.005, 0.5, first_call=False) == (
        "slow flow 5.0 ms vs full model 0.50 s: 100 x faster"
    )
    assert jobs.slowflow_timing(0.02, 0.03, first_call=False).endswith(": 1.5 x faster")
    assert jobs.slowflow_timing(0.005, None, first_call=True) == f"slow flow 5.0 ms {first}"
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[system]\nm = 1.0\nomega_p = 1.6157761520387126\nomega_q = 0.8845472994973476\n"
        "[motion]\nkind = 'stationary'\ns = 0.9\n[initial]\ntip = 0.001\np = 0.0\nq = 0.0\n"
        "[solver]\nt_end = 60.0\nsample_dt = 0.05\n"
    )
    jobs.slowflow(cfg, tmp_path / "warm", full=False, plot=False)  # this process has called it
    capsys.readouterr()
    assert main(["slowflow", str(cfg), "--out", str(tmp_path / "o"), "--no-plot"]) == 0
    line = capsys.readouterr().err.strip().splitlines()[-1]
    rec = json.loads((tmp_path / "o" / "slowflow.json").read_text())["timings"]
    ratio = rec["full_s"] / rec["slowflow_s"]
    word = "faster" if ratio >= 1 else "slower"
    assert line.startswith("slow flow ") and f" x {word}; wrote " in line, line
    assert "first call" not in line and "less than" not in line, line


def test_cli_slowflow_si_config_reports_si_and_refuses_a_used_out_before_any_work(tmp_path):
    import time

    import xarray as xr

    from beamcart.apps.cli import main
    from beamcart.io.config import load_config

    src = Path("examples/physical_steel_strip.toml")
    sc = load_config(src).scales
    out = tmp_path / "out"
    assert main(["slowflow", str(src), "--out", str(out), "--no-full", "--quiet"]) == 0
    rec = json.loads((out / "slowflow.json").read_text())
    assert rec["physical_units"]["scales"]["time_s"] == pytest.approx(sc.time)
    env, si = rec["envelopes"]["q"], rec["si"]["envelopes"]["q"]
    assert si["peak_m"] == pytest.approx(env["peak"] * sc.length, rel=1e-12)
    assert si["t_peak_s"] == pytest.approx(env["t_peak"] * sc.time, rel=1e-12)
    ds = xr.open_dataset(out / "slowflow.nc", engine="h5netcdf")
    assert ds["time_sample"].attrs["units"] == "s"
    assert np.allclose(ds["time_sample"].values, ds["t_sample"].values * sc.time, rtol=1e-12)
    assert ds.attrs["scale_length_m"] == pytest.approx(sc.length)
    ds.close()
    # a folder of the user's: refused at once (not after the simulation), left as it was
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    t0 = time.perf_counter()
    assert main(["slowflow", str(src), "--out", str(mine)]) == 2
    assert time.perf_counter() - t0 < 1.0  # no full simulation (0.07 s warm, 35 s cold)
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]


def test_cli_slowflow_refuses_a_diverging_slow_flow_and_writes_nothing(tmp_path, capsys):
    from beamcart.apps.cli import main

    cfg = tmp_path / "c.toml"  # negative damping: the slow flow grows without bound
    cfg.write_text(Path("examples/set1.toml").read_text().replace("kdp = 0.0", "kdp = -0.3"))
    out = tmp_path / "out"
    assert main(["slowflow", str(cfg), "--out", str(out), "--no-full"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("beamcart: error: the slow flow diverged at t = ")
    assert not any("warning" in ln for ln in err)  # said once, as the error
    assert not out.exists()
    # the library: the nodes end where it left the range, marked, with a warning
    c = load_config(cfg)
    with pytest.warns(RuntimeWarning, match="diverged"):
        r = sf.solve(c.plant_system, c.motion, c.initial, c.bound_controller, c.t_end)
    assert not r.complete and r.t[-1] < c.t_end and np.all(np.isfinite(r.envelope("tip")))


def test_solve_refuses_what_its_equations_leave_out_instead_of_ignoring_it():
    cfg = load_config("examples/set1.toml")
    S, M, ini, C = cfg.plant_system, cfg.motion, cfg.initial, cfg.bound_controller
    for kw, what in (
        ({"gravity": 0.1}, "gravity"),
        ({"p_e": 0.01}, "p_e"),
        ({"q_e": 0.01}, "q_e"),
        ({"load": "rigid_mass"}, "load"),
    ):
        with pytest.raises(ValueError, match=what):
            sf.solve(dataclasses.replace(S, **kw), M, ini, None, 50.0)
    with pytest.raises(ValueError, match=r"initial\.at"):
        sf.solve(S, M, dataclasses.replace(ini, at=0.5), C, 50.0)
    for bad in ((("set2", M, ini, C), "system"), ((S, 1.0, ini, C), "motion"),
                ((S, M, {"tip": 1}, C), "initial"), ((S, M, ini, "x"), "controller")):  # fmt: skip
        with pytest.raises(ValueError, match=bad[1]):
            sf.solve(*bad[0], 50.0)
    with pytest.raises(ValueError, match="damped_rates"):
        sf.solve(S, M, ini, C, 50.0, damped_rates="yes")
    # inputs that cannot finish (memory, time) are refused up front with the reason
    with pytest.raises(ValueError, match="steps"):
        sf.solve(S, M, ini, C, 400.0, step=1e-6)
    with pytest.raises(ValueError, match="samples"):
        sf.solve(S, bc.Stationary(0.9), ini, C, 1e6, coef_dt=100.0)
    with pytest.raises(ValueError, match="coefficient grid"):
        sf.solve(S, bc.Stationary(0.9), ini, C, 5e5, sample_dt=1.0)


@pytest.mark.system
def test_cli_slowflow_ctrl_c_in_the_full_simulation_stops_and_writes_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    cfg = tmp_path / "c.toml"  # a long full simulation (~7 s) after a short slow flow
    text = Path("examples/set1.toml").read_text().replace("t_end = 400.0", "t_end = 20000.0")
    cfg.write_text(text)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "beamcart", "slowflow", str(cfg), "--out", str(out)],
        env={**os.environ}, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()
    assert line.startswith("full simulation of"), line
    time.sleep(1.0)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    rest = proc.stderr.read()
    proc.wait(timeout=30)
    assert time.perf_counter() - t0 < 3.0
    assert proc.returncode == 1, rest
    assert rest.strip().splitlines()[-1] == "beamcart: interrupted (nothing was written)"
    assert "Traceback" not in rest
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_cli_slowflow_warns_where_first_order_misses_the_full_model(tmp_path, capsys):
    # examples/nonresonant.toml is far from Omega_1 ~ 2 Omega_3: p's response there is the
    # non-resonant forced part, which first order omits (measured 83 % of p's peak)
    from beamcart.apps.cli import main

    out = tmp_path / "out"
    assert main(["slowflow", "examples/nonresonant.toml", "--out", str(out), "--no-plot"]) == 0
    err = capsys.readouterr().err
    assert "beamcart: warning: the slow flow's p envelope differs from the full model's" in err
    rec = json.loads((out / "slowflow.json").read_text())
    assert rec["envelopes"]["p"]["max_error_over_peak"] > 0.2
