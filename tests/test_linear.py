"""Linearised frequencies (thesis sec. 3.1-3.2), state space and frequency response."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.analysis.references import (
    exact_point_mass_frequencies,
    exact_tip_spring_mass_frequencies,
    galerkin_point_mass_frequencies,
)
from beamcart.model.kernel import make_kernel
from beamcart.model.linear import (
    INPUTS,
    OUTPUTS,
    frequencies,
    frequency_response,
    linear_matrices,
    state_space,
)
from beamcart.model.motion import Tabulated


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


# ---------------------------------------------------------------- state space (issue #11)

STATES = [  # (s, sdot, sddot, kp, kq, kdp, kdq): at rest, moving, accelerating, with gains
    (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    (0.6, 0.0, 0.0, 1.5, 0.8, 0.3, 0.9),
    (0.35, 0.04, 0.0, 0.0, 0.0, 0.3, 0.3),
    (0.8, -0.05, 0.02, 2.0, 1.0, 0.1, 0.5),
]


def _sys(formulation="lagrangian", n=4):
    return bc.System(m=0.7, omega_p=3.3, omega_q=2.4, n_modes=n, formulation=formulation)


@pytest.mark.parametrize("formulation", ["thesis", "lagrangian"])
@pytest.mark.parametrize("state", STATES)
def test_poles_are_the_n_mode_frequencies(formulation, state):
    s, sd, sdd, kp, kq, kdp, kdq = state
    sysm = _sys(formulation)
    ss = state_space(sysm, s, sd, sdd, kp=kp, kq=kq, kdp=kdp, kdq=kdq)
    # linear.frequencies takes the position gains as lowered spring frequencies
    eff = bc.System(
        m=sysm.m,
        omega_p=math.sqrt(sysm.omega_p**2 - kp),
        omega_q=math.sqrt(sysm.omega_q**2 - kq),
        n_modes=sysm.n_modes,
        formulation=formulation,
    )
    f = frequencies(eff, s, sd, sdd, model="n_mode", kdp=kdp, kdq=kdq)
    lam = ss.poles()
    up = lam[lam.imag > 0]
    assert up.size == f.omega.size == sysm.n_modes + 2
    assert_allclose(up.imag, f.omega, rtol=1e-10, atol=1e-10)
    assert_allclose(-up.real, f.decay, rtol=1e-10, atol=1e-10)
    # poles come in conjugate pairs (real A)
    assert_allclose(np.sort_complex(lam), np.sort_complex(np.conj(lam)), atol=1e-10)


@pytest.mark.parametrize("formulation", ["thesis", "lagrangian"])
def test_state_matrix_is_the_jacobian_of_the_kernel_with_gains(formulation):
    # the simulator's right-hand side with constant K_p, K_q, K_dp, K_dq, differentiated
    sysm = bc.System(m=0.8, omega_p=4.0, omega_q=2.5, n_modes=3, formulation=formulation)
    t = np.linspace(0, 10, 101)
    motion = Tabulated(t=tuple(t), s=tuple(0.2 + 0.05 * t + 0.002 * t**2), bc="not-a-knot")
    kp, kq, kdp, kdq = 1.2, 0.7, 0.2, 0.3
    gains = (np.array([0.0, 20.0]), np.array([[[kp, kq]]]))
    kern = make_kernel(sysm, motion, gains, kdp=kdp, kdq=kdq)
    t0 = 5.0
    s, sd, sdd = motion(t0)
    A = state_space(sysm, s, sd, sdd, kp=kp, kq=kq, kdp=kdp, kdq=kdq).A
    n2 = 10
    y0 = np.zeros(n2)
    y0[0] = -sdd / (sysm.omega_p**2 - kp)  # p's equilibrium under the constant s'' forcing
    h = 1e-6
    J = np.zeros((n2, n2))
    for j in range(n2):
        e = np.zeros(n2)
        e[j] = h
        J[:, j] = (kern.rhs(t0, y0 + e) - kern.rhs(t0, y0 - e)) / (2 * h)
    assert_allclose(J, A, atol=1e-7)


@pytest.mark.parametrize("state", STATES)
def test_cart_force_is_the_simulators_feedback(state):
    # closing u = m (K_q q - K_dq q') through the "cart_force" column reproduces the gains
    s, sd, sdd, _, kq, _, kdq = state
    sysm = _sys()
    open_ = state_space(sysm, s, sd, sdd)
    closed = state_space(sysm, s, sd, sdd, kq=kq, kdq=kdq)
    nx = sysm.n_modes + 2
    Fb = np.zeros(2 * nx)
    Fb[1], Fb[nx + 1] = sysm.m * kq, -sysm.m * kdq
    b = open_.B[:, INPUTS.index("cart_force")]
    assert_allclose(open_.A + np.outer(b, Fb), closed.A, atol=1e-12)


def test_base_load_uses_the_mode_integrals():
    # int_0^1 phi_i dx = -phi_i'''(0) / k_i^4 = 2 sigma_i / k_i (eq. 2.33 and phi'''' = k^4 phi)
    from beamcart.model.basis import mode_consts

    sysm = bc.System(m=0.3, n_modes=16)
    b = bc.cantilever(16)
    g = state_space(sysm, 0.4).forcing[:, INPUTS.index("base")]
    sigma = np.array([mode_consts(float(k))[1] for k in b.k])
    assert_allclose(-g[2:] - 0.3 * b.values(0.4), 2 * sigma / b.k, rtol=1e-12)
    assert g[0] == 0 and g[1] == -0.3


def _tail(n, power):
    """sum_{i > n} 4 / k_i^power with the asymptotic k_i = (i - 1/2) pi (to 1e-12 for i > 16)."""
    i = np.arange(n + 1, 200000)
    return float(np.sum(4.0 / ((i - 0.5) * np.pi) ** power))


def test_static_receptances_are_beam_statics():
    # omega = 0 against Euler-Bernoulli statics (E I = l = 1): a tip load P deflects
    # v(x) = P x^2 (3 - x) / 6, a uniform load w deflects the tip by w / 8. The modal sums
    # converge from below with the tails sum 4 / k_i^4 (point loads), 4 / k_i^5 (uniform).
    m, wq, s, n = 0.7, 2.4, 0.55, 16
    sysm = bc.System(m=m, omega_p=3.3, omega_q=wq, n_modes=n)
    ss = state_space(sysm, s)
    H = {(i, o): complex(ss.response(0.0, i, o)) for i in INPUTS for o in OUTPUTS}
    assert all(abs(h.imag) == 0.0 for h in H.values())
    t4, t5 = _tail(n, 4), _tail(n, 5)
    assert 0 < 1 / 3 - H["tip_force", "tip"].real < 1.01 * t4
    assert abs(H["tip_force", "under_cart"].real - s**2 * (3 - s) / 6) < t4
    assert H["tip_force", "p"] == 0 and abs(H["tip_force", "q"]) < 1e-15
    # the actuator force between cart and mass: no static load on the beam
    assert abs(H["cart_force", "tip"]) < 1e-15 and abs(H["cart_force", "under_cart"]) < 1e-15
    assert_allclose(H["cart_force", "q"].real, 1 / (m * wq**2), rtol=1e-13)
    # clamp acceleration a = 1: load -1 per unit length and -m at s (through the q-spring)
    exact = -(1 / 8 + m * s**2 * (3 - s) / 6)
    assert abs(H["base", "tip"].real - exact) < t5 + m * t4
    assert_allclose(H["base", "q"].real, -1 / wq**2, rtol=1e-13)
    assert H["base", "p"] == 0


def _bare_tip_receptance(omega):
    """Exact tip receptance of the continuous cantilever (E I = rho A = l = 1), b^4 = omega^2."""
    b = math.sqrt(omega)
    return (math.sin(b) * math.cosh(b) - math.cos(b) * math.sinh(b)) / (
        b**3 * (1 + math.cos(b) * math.cosh(b))
    )


def test_tip_receptance_is_the_truncated_continuous_beam():
    # With the mass at the tip and the cart at rest the attachment acts on the beam only
    # through v(1): as an apparent mass M_a = m wq^2 / (wq^2 - omega^2), so exactly
    # H = H_b / (1 - omega^2 M_a H_b) with H_b the bare beam's tip receptance. The n-mode
    # model has H_b,n = sum_{i <= n} phi_i(1)^2 / (k_i^4 - omega^2), the exact H_b minus the
    # tail over i > n (phi_i(1)^2 = 4; k_i exact up to 16, then (i - 1/2) pi, exact to e^-50).
    m, wq = 0.4, 2.9
    k = np.concatenate([bc.cantilever(16).k, (np.arange(17, 400000) - 0.5) * np.pi])
    omegas = [0.7, 2.0, 5.0, 11.0, 30.0, 45.0]
    for n in (1, 4, 8, 16):
        sysm = bc.System(m=m, omega_p=3.0, omega_q=wq, n_modes=n)
        fr = frequency_response(sysm, omegas, s=1.0)
        assert np.all(fr.response.imag == 0)  # undamped
        for w, h in zip(omegas, fr.response.real, strict=True):
            hbn = _bare_tip_receptance(w) - float(np.sum(4.0 / (k[n:] ** 4 - w**2)))
            ma = m * wq**2 / (wq**2 - w**2)
            assert_allclose(h, hbn / (1 - w**2 * ma * hbn), rtol=1e-9), (n, w)


@pytest.mark.parametrize("state", STATES)
def test_python_control_damp_and_frequency_response_agree(state):
    ct = pytest.importorskip("control")
    s, sd, sdd, kp, kq, kdp, kdq = state
    ss = state_space(_sys(n=3), s, sd, sdd, kp=kp, kq=kq, kdp=kdp, kdq=kdq)
    sysc = ss.to_control("beam")
    assert list(sysc.input_labels) == list(INPUTS)
    assert list(sysc.output_labels) == list(OUTPUTS)
    wn, zeta, poles = ct.damp(sysc, doprint=False)
    mine_wn, mine_zeta = ss.damping()
    key = np.lexsort((poles.real, poles.imag))
    assert_allclose(poles[key], ss.poles(), rtol=1e-10, atol=1e-10)
    assert_allclose(wn[key], mine_wn, rtol=1e-10)
    assert_allclose(zeta[key], mine_zeta, rtol=1e-10, atol=1e-12)
    omega = np.array([0.0, 0.3, 1.1, 2.5, 4.0, 9.0, 21.0, 60.0])
    ref = ct.frequency_response(sysc, omega=omega).complex  # (outputs, inputs, omega)
    for j, inp in enumerate(INPUTS):
        for i, out in enumerate(OUTPUTS):
            h = frequency_response(
                _sys(n=3), omega, s=s, sdot=sd, sddot=sdd, kp=kp, kq=kq, kdp=kdp, kdq=kdq,
                input=inp, output=out,
            ).response  # fmt: skip
            scale = np.max(np.abs(ref[i, j])) + 1e-300
            assert np.max(np.abs(h - ref[i, j])) <= 1e-10 * scale, (inp, out)


def test_peak_is_stationary_and_finds_narrow_resonances():
    sysm = bc.System(m=0.05, omega_p=9.0, omega_q=3.4, n_modes=2)
    kw = dict(s=1.0, kdq=0.01)
    coarse = frequency_response(sysm, np.linspace(0.0, 8.0, 5), **kw)  # spacing 2 >> widths
    fine = frequency_response(sysm, np.linspace(2.0, 5.0, 300001), **kw)
    w, h = coarse.peak()
    i = int(np.argmax(fine.magnitude))
    assert_allclose(w, fine.omega[i], atol=1e-5)  # the spacing of the fine scan
    # a scan at spacing 1e-8 around it: nothing higher, and its best within 1e-10
    local = np.abs(coarse.state_space.response(np.linspace(w - 1e-3, w + 1e-3, 200001)))
    assert h >= local.max() * (1 - 1e-15) and h - local.max() < 1e-10 * h
    # stationary: the exact slope d|H|^2/d omega vanishes there to rounding
    peaks = coarse.peaks()
    assert len(peaks) == 2
    for wp, hp in peaks:
        assert abs(coarse._slope(np.array([wp]))[0]) * wp < 1e-9 * hp**2
        for d in (1e-7, -1e-7):
            assert coarse.state_space.response(wp * (1 + d)).__abs__() <= hp
    # below the first resonance |H| still rises: the band's maximum is at its end
    lo = frequency_response(sysm, [0.0, 0.5], s=1.0, kdq=0.01)
    assert lo.peaks() == [] and lo.peak() == (0.5, float(lo.magnitude[-1]))
    # the cart at the clamp: q is a single oscillator m (wq^2 - w^2 + i kdq w) q = u; with
    # zeta = kdq / (2 wq) > 1/sqrt(2) its receptance falls from omega = 0
    sdof = frequency_response(sysm, np.linspace(0, 10, 11), s=0.0, kdq=2 * 3.4, input="cart_force",
                              output="q")  # fmt: skip
    assert sdof.peak() == (0.0, 1 / (0.05 * 3.4**2))
    w = sdof.omega
    assert_allclose(sdof.response, 1 / (0.05 * (3.4**2 - w**2 + 2j * 3.4 * w)), rtol=1e-13)


def test_frequency_response_xarray_and_plot(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    fr = frequency_response(_sys(n=2), np.linspace(0, 10, 51), s=0.9, kdq=0.4, output="q")
    ds = fr.to_xarray()
    assert set(ds.data_vars) == {"real", "imag", "magnitude", "phase"}
    for v in ds.variables.values():
        assert "units" in v.attrs and "long_name" in v.attrs
    assert ds.attrs["input"] == "tip_force" and ds.attrs["output"] == "q"
    assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["kdq"] == 0.4
    assert_allclose(ds["real"] + 1j * ds["imag"], fr.response)
    ds.to_netcdf(tmp_path / "fr.nc", engine="h5netcdf")
    ssx = fr.state_space.to_xarray()
    assert ssx["A"].shape == (8, 8) and list(ssx["input"].values) == list(INPUTS)
    fig = fr.plot()
    assert len(fig.axes) == 2
    import matplotlib.pyplot as plt

    _, ax = plt.subplots()
    assert fr.plot(ax=ax) is ax.figure
    plt.close("all")


def test_bad_inputs_name_the_parameter():
    sysm = _sys(n=1)
    for omega, match in [
        ([-1.0, 2.0], "omega"),
        ([0.0, np.nan], "omega"),
        ([2.0, 1.0], "increasing"),
        ([], "empty"),
        ([[0.0, 1.0]], "one-dimensional"),
        (["a"], "omega"),
    ]:
        with pytest.raises(ValueError, match=match):
            frequency_response(sysm, omega, s=0.5)
    with pytest.raises(ValueError, match="input = 'force'"):
        frequency_response(sysm, [1.0], s=0.5, input="force")
    with pytest.raises(ValueError, match="output = 'mass'"):
        frequency_response(sysm, [1.0], s=0.5, output="mass")
    with pytest.raises(ValueError, match="kdq"):
        state_space(sysm, 0.5, kdq=np.inf)
    with pytest.raises(ValueError, match=r"s = 1\.5"):
        state_space(sysm, 1.5)
    with pytest.raises(ValueError, match="input"):
        state_space(sysm, 0.5).response([1.0], input="tip")
    ss = state_space(sysm, 0.5)
    with pytest.raises(ValueError):
        ss.A[0, 0] = 1.0  # read-only
