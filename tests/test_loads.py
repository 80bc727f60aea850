"""Load models (System.load, System.gravity): SymPy derivations, energy balance, contact force."""

from functools import cache

import numpy as np
import pytest
import sympy as sp
from _modelcheck import integrate_with_work, moving_profile
from numpy.testing import assert_allclose

from beamcart import ConstantGains, ConstantSpeed, Initial, Stationary, System, Trapezoid, simulate
from beamcart.model.basis import cantilever
from beamcart.model.kernel import make_kernel


@cache
def _equations(n: int, load: str):
    """Lagrange equations of each load model, derived by SymPy from its Lagrangian.

    Printed clamped-free modes (2.33) in ``x`` evaluated at ``x = s(t)`` (SymPy differentiates
    through s(t)); the weight of the beam enters through ``int_0^1 phi_i dx`` in closed form,
    ``(sinh k - sin k - sigma (cosh k + cos k - 2)) / k``, not the kernel's quadrature.

    * spring_mass: (2.11)-(2.13) plus the potential ``m g (v(s) + q) + g int v dx``;
    * rigid_mass: ``T = 1/2 |alpha'|^2 + m/2 (s'^2 + (d/dt v(s(t), t))^2)``, ``V = U + m g v(s) +
      g int v dx`` (a point mass riding the beam at the prescribed x = s(t));
    * force: ``L = 1/2 |alpha'|^2 - U - m g v(s) - g int v dx``.
    """
    t = sp.symbols("t")
    m, wp2, wq2, pe, qe, g = sp.symbols("m wp2 wq2 pe qe g")
    s = sp.Function("s")(t)
    p = sp.Function("p")(t)
    q = sp.Function("q")(t)
    a = [sp.Function(f"a{i}")(t) for i in range(n)]
    x = sp.symbols("x")
    ks = [sp.Float(k, 30) for k in cantilever(n).k]
    F, integral = [], []
    for k in ks:
        sig = (sp.cos(k) + sp.cosh(k)) / (sp.sin(k) + sp.sinh(k))
        F.append(sp.cosh(k * x) - sp.cos(k * x) - sig * (sp.sinh(k * x) - sp.sin(k * x)))
        integral.append((sp.sinh(k) - sp.sin(k) - sig * (sp.cosh(k) + sp.cos(k) - 2)) / k)
    phi = [Fi.subs(x, s) for Fi in F]
    dphi = [sp.diff(Fi, x).subs(x, s) for Fi in F]
    v_s = sum(a[i] * phi[i] for i in range(n))  # v(s(t), t)
    vt = sum(a[i].diff(t) * phi[i] for i in range(n))
    th = sum(a[i] * dphi[i] for i in range(n))
    sd, pd, qd = s.diff(t), p.diff(t), q.diff(t)
    Tb = sum(ai.diff(t) ** 2 for ai in a) / 2
    U = sum(ks[i] ** 4 * a[i] ** 2 for i in range(n)) / 2
    Vg = g * sum(integral[i] * a[i] for i in range(n))
    if load == "spring_mass":
        Tm = (
            m * ((pd + vt * th) * sd + vt * th * pd + vt * qd + vt**2 / 2)
            + m * (sd**2 + pd**2 + qd**2) / 2
        )
        V = m * wp2 * (p - pe) ** 2 / 2 + m * wq2 * (q - qe) ** 2 / 2 + m * g * (v_s + q)
        coords = [p, q, *a]
    elif load == "rigid_mass":
        Tm = m * (sd**2 + sp.diff(v_s, t) ** 2) / 2
        V = m * g * v_s
        coords = list(a)
    else:
        Tm = 0
        V = m * g * v_s
        coords = list(a)
    L = Tb + Tm - U - Vg - V
    eqs = [sp.diff(sp.diff(L, c.diff(t)), t) - sp.diff(L, c) for c in coords]
    nc = len(coords)
    X = sp.symbols(f"X0:{nc}")
    Vel = sp.symbols(f"V0:{nc}")
    Acc = sp.symbols(f"A0:{nc}")
    S, Sd, Sdd = sp.symbols("S Sd Sdd")
    subs = [(c.diff(t, 2), Acc[j]) for j, c in enumerate(coords)]
    subs += [(s.diff(t, 2), Sdd)]
    subs += [(c.diff(t), Vel[j]) for j, c in enumerate(coords)]
    subs += [(s.diff(t), Sd)]
    subs += [(c, X[j]) for j, c in enumerate(coords)]
    subs += [(s, S)]
    out = [e.doit().subs(subs) for e in eqs]
    args = [m, wp2, wq2, pe, qe, g, S, Sd, Sdd, *X, *Vel]
    leftover = set().union(*(e.free_symbols for e in out)) - set(args) - set(Acc)
    assert not leftover, leftover
    Mmat = sp.Matrix([[sp.diff(e, A) for A in Acc] for e in out])
    rhs = sp.Matrix([-e.subs(dict.fromkeys(Acc, 0)) for e in out])
    return sp.lambdify(args, (Mmat, rhs), "numpy")


@pytest.mark.parametrize("load", ["spring_mass", "rigid_mass", "force"])
@pytest.mark.parametrize("n", [1, 3])
def test_load_models_match_sympy_derivation(load, n):
    fun = _equations(n, load)
    rng = np.random.default_rng(17 + n + len(load))
    motion = moving_profile()
    for _ in range(5):
        sysm = System(
            m=rng.uniform(0.05, 2.0),
            omega_p=rng.uniform(0.5, 8),
            omega_q=rng.uniform(0.5, 8),
            p_e=rng.uniform(-0.1, 0.1),
            q_e=rng.uniform(-0.1, 0.1),
            n_modes=n,
            load=load,
            gravity=rng.uniform(0.1, 5.0),
        )
        kern = make_kernel(sysm, motion)
        t = rng.uniform(1.0, 19.0)
        y = rng.normal(scale=0.02, size=2 * (n + 2))
        if load != "spring_mass":
            y[[0, 1, n + 2, n + 3]] = 0.0
        s, sd, sdd = motion(t)
        assert abs(sd) > 1e-3 and abs(sdd) > 1e-4
        idx = slice(None) if load == "spring_mass" else slice(2, n + 2)
        xs = y[: n + 2][idx]
        vs = y[n + 2 :][idx]
        Msym, fsym = fun(
            sysm.m, sysm.omega_p**2, sysm.omega_q**2, sysm.p_e, sysm.q_e, sysm.gravity,
            s, sd, sdd, *xs, *vs,
        )  # fmt: skip
        Msym = np.array(Msym, dtype=float)
        acc_sym = np.linalg.solve(Msym, np.array(fsym, dtype=float).ravel())
        acc = kern.accelerations(t, y)
        assert_allclose(acc[idx], acc_sym, rtol=1e-10, atol=1e-10 * np.max(np.abs(acc_sym)))
        if load != "spring_mass":
            assert acc[0] == acc[1] == 0.0  # p, q held at zero by construction
            assert_allclose(kern.mass_matrix(t, y)[2:, 2:], Msym, rtol=1e-12, atol=1e-12)
        # the closed-form solve equals the reference Cholesky solve
        assert_allclose(
            kern.rhs(t, y), kern.rhs(t, y, reference=True), rtol=1e-12, atol=1e-13 * np.max(acc)
        )


@pytest.mark.parametrize("load", ["spring_mass", "rigid_mass", "force"])
def test_energy_change_equals_work_of_the_drive_under_gravity(load):
    # gravity small enough that the static sags (q: g / omega_q^2, beam: ~g / 8) stay ~0.03
    sysm = System(m=0.5, omega_p=3.0, omega_q=4.0, n_modes=4, load=load, gravity=0.5)
    motion = Trapezoid(t1=2, t2=4, t3=8)  # fast: the drive does visible work against the slope
    g = ConstantGains(0.3, 0.2, kdp=0.1, kdq=0.2) if load == "spring_mass" else ConstantGains()
    kern = make_kernel(sysm, motion, g.schedule(sysm, motion, 10.0), g.kdp, g.kdq)
    from beamcart.solvers.checks import initial_state

    y0 = initial_state(sysm, Initial(tip=0.05, p=0.02, q=0.05))
    E, W = integrate_with_work(kern, y0, 10.0)
    assert np.max(np.abs(E - E[0])) > 1e-3  # the energy really changes
    assert_allclose(E - E[0], W, atol=1e-9 * np.max(np.abs(E)))


def test_gravity_energy_conserved_with_load_at_rest():
    # cart at rest, no gains: the system is autonomous and E (with the weight potentials) is
    # an integral of motion for every load model
    for load in ("spring_mass", "rigid_mass", "force"):
        # gravity 0.1: static tip sag ~0.03, well inside the small-slope model (0.5 sags the
        # beam to v(1) ~ -0.3 and the mass matrix degenerates, m th^2 |phi|^2 -> 1)
        sysm = System(m=1.0, omega_p=3.0, omega_q=4.0, n_modes=4, load=load, gravity=0.1)
        r = simulate(
            sysm, Stationary(0.7), Initial(tip=0.05, p=0.02, q=0.05), t_end=30,
            rtol=1e-12, atol=1e-15,
        )  # fmt: skip
        assert r.complete
        assert np.max(np.abs(r.energy - r.energy[0])) < 1e-10 * np.max(np.abs(r.energy))


@pytest.mark.parametrize("load", ["spring_mass", "rigid_mass", "force"])
def test_static_sag_under_gravity_matches_beam_theory(load):
    # cantilever under its own weight, v(1) = g L^4 / (8 EI) (Roark, Formulas for Stress and
    # Strain, 7th ed., Table 8.1 case 2a), plus the weight m g at the tip, m g L^3 / (3 EI)
    # (case 1a); the modal series of the deflection converges as k_n^-4: 16 modes -> ~1e-6
    from beamcart.model.kernel import static_state

    m, g = 0.2, 0.05
    sysm = System(m=m, n_modes=16, load=load, gravity=g, omega_q=30.0)
    y = static_state(sysm, 1.0)
    tip = y[2:18] @ cantilever(16).values(1.0)
    assert abs(tip + g * (1.0 / 8.0 + m / 3.0)) < 1e-5 * g
    # and it is an equilibrium of the model: started there, the run stays there. The steps are
    # capped at 0.02 (omega_4 h ~ 2.4, inside DOP853's stability region): left free, the step
    # controller grows h to the stability limit (omega_4 h ~ 4), where it lets rounding grow to
    # its tolerance, and the deviation (measured 2e-13 .. 6e-12 over the three loads on one
    # platform, rounding-dependent) then says nothing about the equilibrium. Capped, the
    # deviation is rounding (measured 2e-17 .. 1e-16), while a load error of relative size e
    # moves the run by ~e |y0|.
    sysm = System(m=m, n_modes=4, load=load, gravity=g, omega_q=30.0)
    r = simulate(
        sysm, Stationary(1.0), Initial(tip=0.0, p=0.0, q=0.0, static=True), t_end=20.0,
        rtol=1e-12, atol=1e-15, max_step=0.02,
    )  # fmt: skip
    y0 = static_state(sysm, 1.0)
    assert_allclose(r.y[0], y0, rtol=0, atol=0)
    assert np.max(np.abs(r.y - y0)) < 1e-14
    assert_allclose(r.tip, r.tip[0], atol=1e-15)


def test_contact_force_of_rigid_mass_is_weight_plus_inertia():
    # F = m (g + d^2/dt^2 v(s(t), t)): compare with second differences of the response
    sysm = System(m=0.3, n_modes=6, load="rigid_mass", gravity=1.0)
    motion = ConstantSpeed(T=3.0)
    r = simulate(sysm, motion, Initial(tip=0.0), sample_dt=2e-4, rtol=1e-12, atol=1e-14)
    kern = make_kernel(sysm, motion)
    F = np.array([kern.contact_force(t, y) for t, y in zip(r.t, r.y, strict=True)])
    w = r.under_cart  # v(s(t), t)
    dt = r.t[1] - r.t[0]
    # 5-point second difference: error (omega dt)^4 / 90 ~ 1e-7 of the top mode's share
    # (omega_6 = k_6^2 ~ 300); the 3-point one would be off by (omega dt)^2 / 12 ~ 3e-4
    acc = (-w[4:] + 16 * w[3:-1] - 30 * w[2:-2] + 16 * w[1:-3] - w[:-4]) / (12 * dt**2)
    fd = sysm.m * (sysm.gravity + acc)
    assert_allclose(F[2:-2], fd, rtol=0, atol=1e-6 * np.max(np.abs(F)))
    assert np.ptp(F) > 0.1 * sysm.m * sysm.gravity  # the inertia term is really there


def test_point_loads_refuse_linear_analysis():
    from beamcart.model.linear import frequencies

    with pytest.raises(ValueError, match="spring-mass"):
        frequencies(System(load="rigid_mass"), 0.5)
    with pytest.raises(ValueError, match="gravity = 1"):
        frequencies(System(gravity=1.0), 0.5)
    with pytest.raises(ValueError, match="load = 'mass'"):
        System(load="mass")
    with pytest.raises(ValueError, match="gravity = -1"):
        System(gravity=-1.0)


def test_separation_detector_fires_where_the_hand_calculation_says():
    # a light rigid mass crossing a cantilever that hangs under its own weight at speed c: the
    # beam stays on its static sag v'' = -g (1 - x)^2 / 2 (Roark Table 8.1 case 2a), so the
    # contact force is m (g + c^2 v''(s)) = m g (1 - c^2 (1 - s)^2 / 2): with c = 2 the mass
    # would lift off while s < 1 - 1/sqrt(2), i.e. for t < (1 - 1/sqrt(2)) / 2 = 0.146447
    sysm = System(load="rigid_mass", m=1e-4, gravity=1.0, n_modes=16)
    r = simulate(
        sysm, ConstantSpeed(T=0.5), Initial(tip=0.0, static=True), sample_dt=1e-4,
        rtol=1e-11, atol=1e-14,
    )  # fmt: skip
    F = r.contact_force() / (sysm.m * sysm.gravity)
    hand = 1 - 4 * (1 - r.s) ** 2 / 2
    # the curvature series of 16 modes converges slowly near the clamp: 1e-3 (8 modes: 4e-3)
    assert np.max(np.abs(F - hand)) < 2e-3
    sep = r.separations()
    assert len(sep) == 1
    assert sep[0][0] == 0.0
    assert abs(sep[0][1] - (1 - 1 / np.sqrt(2)) / 2) < 2e-5
    with pytest.warns(RuntimeWarning, match="would lift off"):
        r.check_contact()
    with pytest.raises(ValueError, match=r"first from t = 0 \(s = 0\) to t = 0\.1464"):
        r.check_contact("raise")
    r.check_contact("ignore")
    with pytest.raises(ValueError, match="on_separation = 'stop'"):
        r.check_contact("stop")
    # slower than the critical c = sqrt(2): in contact throughout
    slow = simulate(
        sysm, ConstantSpeed(T=1.0), Initial(tip=0.0, static=True), sample_dt=1e-3,
        rtol=1e-11, atol=1e-14,
    )  # fmt: skip
    assert slow.separations() == []
    slow.check_contact("raise")


def test_contact_force_of_the_other_loads():
    # spring-mass at rest on its spring over the static beam: the suspension carries m g
    sysm = System(m=0.3, omega_q=10.0, n_modes=4, gravity=0.2)
    r = simulate(
        sysm, Stationary(0.6), Initial(tip=0.0, p=0.0, q=0.0, static=True), t_end=5.0,
        rtol=1e-12, atol=1e-15,
    )  # fmt: skip
    assert_allclose(r.contact_force(), sysm.m * sysm.gravity, rtol=1e-10)
    # and equals m (g + absolute vertical acceleration) once the mass oscillates (q row of the
    # model with the cart at rest): -m (omega_q^2 (q - q_e)) = m (g + q'' + v''(s))
    r = simulate(sysm, Stationary(0.6), Initial(tip=0.01, p=0.0, q=0.01), t_end=5.0,
                 sample_dt=1e-3, rtol=1e-12, atol=1e-14)  # fmt: skip
    z = r.q + r.under_cart
    acc = (-z[4:] + 16 * z[3:-1] - 30 * z[2:-2] + 16 * z[1:-3] - z[:-4]) / (12 * 1e-6)
    F = r.contact_force()[2:-2]
    assert_allclose(F, sysm.m * (sysm.gravity + acc), atol=1e-6 * np.max(np.abs(F)))
    f = simulate(System(load="force", m=2.0, gravity=0.1), ConstantSpeed(T=3.0), Initial(tip=0))
    assert_allclose(f.contact_force(), 0.2, rtol=1e-15)


def test_run_stops_where_the_load_lifts_off():
    """``solver.on_separation = 'stop'``: the hand calculation above, crossed tip to root.

    The light rigid mass rides the cantilever's static sag at c = 2 from s = 0.9 towards the
    clamp; its contact force m g (1 - c^2 (1 - s)^2 / 2) changes sign at 1 - s = 1 / sqrt(2),
    i.e. at t* = (0.9 - (1 - 1/sqrt(2))) / 2 = 0.3035534.
    """
    import warnings

    sysm = System(load="rigid_mass", m=1e-4, gravity=1.0, n_modes=16)
    motion = ConstantSpeed(s0=0.9, s1=0.0, T=0.45)
    t_star = (0.9 - (1 - 1 / np.sqrt(2))) / 2
    kw = dict(sample_dt=1e-3, rtol=1e-11, atol=1e-14)
    full = simulate(sysm, motion, Initial(tip=0.0, static=True), **kw)
    assert full.complete
    ((t0, t1),) = full.separations()
    # the contact force meets the hand calculation to 2e-3 m g with 16 modes (test above) and
    # falls through zero at |dF/dt| = 2 c^3 (1 - s) m g = 4 sqrt(2) m g: t0 within 3.5e-4
    # (measured: 9.0e-5)
    assert abs(t0 - t_star) < 3.5e-4 and t1 == full.t[-1]
    with pytest.warns(RuntimeWarning, match="would lift off"):
        warned = simulate(sysm, motion, Initial(tip=0.0, static=True), on_separation="warn", **kw)
    assert warned.complete and warned.t.size == full.t.size
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = simulate(sysm, motion, Initial(tip=0.0, static=True), on_separation="stop", **kw)
    assert not r.complete
    assert f"lift off the beam at t = {t0:.6g}" in r.stats.message
    assert "on_separation = 'stop'" in r.stats.message
    # ends at the first sample past the crossing (to sample precision), same samples before it
    assert r.t[-2] <= t0 < r.t[-1] and r.t[-1] - t0 < 1e-3 + 1e-12
    assert_allclose(r.y, full.y[: r.t.size], rtol=0, atol=0)
    # and the integration itself stopped there (at its next pause, every 1/200 of the run),
    # not at the end: t0 / T = 0.67 of the steps at most, plus a pause
    assert r.stats.steps < (t0 / 0.45 + 0.02) * full.stats.steps
    assert r.summary()["separations"] == [[t0, float(r.t[-1])]]
    assert r.options.on_separation == "stop"
    assert "on_separation" not in full.options.to_dict()  # default: hashes unchanged
    with pytest.raises(ValueError, match="on_separation = 'raise' is not one of"):
        simulate(sysm, motion, on_separation="raise")
    with pytest.raises(ValueError, match="on_separation = 'warn' needs gravity > 0"):
        simulate(System(load="rigid_mass"), motion, on_separation="warn")


def test_lift_off_messages_of_an_si_run_give_seconds_and_metres():
    # the run above with scales attached (as an SI config's): the same crossing, also in SI
    from beamcart.model.params import Scales

    sc = Scales(length=2.0, time=0.5, mass=3.0)
    sysm = System(load="rigid_mass", m=1e-4, gravity=1.0, n_modes=16)
    motion = ConstantSpeed(s0=0.9, s1=0.0, T=0.45)
    kw = dict(sample_dt=1e-3, rtol=1e-11, atol=1e-14)
    r = simulate(sysm, motion, Initial(tip=0.0, static=True), on_separation="stop", scales=sc, **kw)
    assert r.scales == sc and not r.complete
    ((t0, _),) = r.separations()
    s0 = float(motion.position(t0))
    where = f"t = {t0:.6g} = {t0 * sc.time:.4g} s (s = {s0:.4g} = {2.0 * s0:.4g} m)"
    assert r.when(t0) == where and where in r.stats.message
    full = simulate(sysm, motion, Initial(tip=0.0, static=True), scales=sc, **kw)
    with pytest.raises(ValueError, match=r"first from t = .* s \(s = .* m\) to t = .* s;"):
        full.check_contact("raise")
    plain = simulate(sysm, motion, Initial(tip=0.0, static=True), **kw)
    assert plain.scales is None and plain.when(t0) == f"t = {t0:.6g} (s = {s0:.4g})"


def test_a_start_that_does_not_rest_on_the_beam_is_named_as_such():
    # the spring-mass starts unloaded (q = 1e-5 above its seat) under gravity: the suspension
    # pulls at t = 0, so the "lift-off" is the initial state's, and the message says so
    sysm = System(m=0.1, gravity=1.0, n_modes=2)
    r = simulate(sysm, Stationary(0.5), Initial(q=1e-5), t_end=1.0, on_separation="stop")
    assert not r.complete and r.t.size == 1
    assert "the initial state does not rest on the beam" in r.stats.message
    assert "static = true" in r.stats.message
    ok = simulate(sysm, Stationary(0.5), Initial(static=True), t_end=1.0, on_separation="stop")
    assert ok.complete
