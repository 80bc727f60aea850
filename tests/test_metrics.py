"""Suppression metrics."""

import numpy as np

from beamcart.analysis.metrics import envelope, envelope_at, settling_time


def test_envelope_of_decaying_sinusoid():
    t = np.arange(0, 100, 0.01)
    x = np.exp(-0.05 * t) * np.cos(3 * t)
    env = envelope(t, x, window=10.0)
    # moving max over [t - 5, t + 5]: the first peak of |cos 3 tau| inside the window lies at
    # most pi/3 after its start, so exp(-0.05 (t - 5 + pi/3)) <= env <= exp(-0.05 (t - 5))
    inner = (t > 6) & (t < 94)
    hi = np.exp(-0.05 * (t[inner] - 5))
    lo = np.exp(-0.05 * (t[inner] - 5 + np.pi / 3))
    assert np.all(env[inner] <= hi * (1 + 1e-12)) and np.all(env[inner] >= lo * (1 - 1e-4))
    e = envelope_at(t, x, [50.0, 200.0])
    assert e["200"] is None and abs(e["50"] - np.exp(-0.05 * 45)) < 0.02


def test_settling_time():
    t = np.arange(0, 200, 0.01)
    x = np.exp(-0.05 * t) * np.cos(3 * t)
    ts = settling_time(t, x, fraction=0.05, window=10.0)
    # envelope ~ exp(-0.05 (t - 5)) < 0.05 * env(0) ~ 0.05 -> t ~ 5 + ln(20)/0.05 = 64.9
    assert abs(ts - (5 + np.log(20) / 0.05)) < 1.0
    assert settling_time(t, np.cos(3 * t)) is None  # never settles


def test_energy_transfer_order_in_tuned_case():
    # thesis sec. 4.3: with the beam excited and the system tuned, energy reaches q before p
    import beamcart as bc
    from beamcart.analysis.metrics import energy_transfer

    r = bc.simulate(
        bc.System(m=1.0),
        bc.Trapezoid(),
        bc.Initial(),
        controller=bc.InternalResonanceController(),
        sample_dt=0.05,
    )
    first = energy_transfer(r, 0.1)
    assert first["beam"] == 0.0
    assert first["q"] is not None and first["p"] is not None and first["q"] < first["p"]


def _tuned(kd_p, kd_q, initial=None, **kw):
    import beamcart as bc

    return bc.simulate(
        bc.System(m=1.0),
        bc.Trapezoid(),
        initial or bc.Initial(),
        controller=bc.InternalResonanceController(kd_p, kd_q),
        rtol=1e-8,
        atol=1e-11,
        sample_dt=0.05,
        **kw,
    )


def test_residual_vibration_tells_damping_apart_where_total_energy_does_not():
    # issue #10, item 7: E(400)/E(0) measured the p-spring's static offset under the cart's
    # deceleration (~2.1e-8 whatever the damping); the vibration about the quasi-static
    # equilibrium is what damping removes
    from beamcart.analysis.metrics import summarize

    weak, strong = summarize(_tuned(0.1, 0.1)), summarize(_tuned(0.15, 0.15))
    total = [s["energy_total_effective"]["final_over_initial"] for s in (weak, strong)]
    assert abs(total[0] / total[1] - 1) < 0.1  # the old measure barely changes...
    vib = [s["energy"]["final_over_initial"] for s in (weak, strong)]
    assert vib[0] / vib[1] > 100  # ...the residual vibration drops by orders of magnitude
    assert all(v < t for v, t in zip(vib, total, strict=True))
    assert not strong["energy"]["final_at_noise_floor"]


def test_cart_decelerating_without_vibration_has_no_residual_vibration():
    # the mass started at its quasi-static offset p_s = -s''/omega_p^2, beam and q at rest: the
    # exact solution stays there, so the vibration energy is ~0 although the spring holds energy
    import beamcart as bc
    from beamcart.analysis.metrics import quasi_static_p, summarize, vibration_energy

    sysm = bc.System(m=1.0, omega_p=3.0, omega_q=2.0)
    motion = bc.ConstantDeceleration(T=20.0)
    p_s = -motion.deceleration / sysm.omega_p**2
    r = bc.simulate(
        sysm, motion, bc.Initial(tip=0.0, p=p_s, q=0.0), rtol=1e-10, atol=1e-13, sample_dt=0.01
    )
    np.testing.assert_allclose(quasi_static_p(r)[:-1], p_s, rtol=1e-12)
    static = 0.5 * sysm.m * sysm.omega_p**2 * p_s**2
    s = summarize(r)
    assert abs(s["energy_total_effective"]["final"] / static - 1) < 1e-6  # spring energy stays
    assert np.max(np.abs(vibration_energy(r))) < 1e-12 * static
    assert s["energy"]["final"] < 1e-12 * static and s["energy"]["final_over_initial"] is None


def test_vibration_energy_is_the_total_once_the_cart_rests():
    # after motion.t_end the equilibrium is p = p_e, q = q_e, alpha = 0
    import beamcart as bc
    from beamcart.analysis.metrics import vibration_energy

    r = bc.simulate(bc.System(m=1.0), bc.Trapezoid(t1=5, t2=10, t3=15), t_end=20.0)
    rest = r.t > 15.0 + 1e-9
    np.testing.assert_allclose(vibration_energy(r)[rest], r.energy_effective[rest], rtol=1e-12)


def test_energy_transfer_is_thresholded_against_the_initial_energy():
    # issue #10, item 8: Set 4's q decays in its own damper with the cart at the root, where q
    # does not couple to the beam; a share of the *current* total reported a transfer to the beam
    import beamcart as bc
    from beamcart.analysis.metrics import energy_partition, energy_transfer

    r = _tuned(0.3, 0.9, bc.Initial(tip=1e-5, p=1e-5, q=0.1), t_end=60.0)
    part = energy_partition(r)
    assert np.any(part["beam_share"] >= 0.1)  # the current share does reach 10 %...
    assert np.max(part["beam_of_initial"]) < 1e-6  # ...of almost nothing
    first = energy_transfer(r, 0.1)
    assert first == {"beam": None, "q": 0.0, "p": None}


def test_suppression_ratio_at_the_noise_floor_is_only_a_lower_bound():
    # issue #10, item 10: a tuned envelope below 10 atol is noise
    from types import SimpleNamespace

    from beamcart.analysis.metrics import noise_floor, suppression_at

    t = np.linspace(0.0, 400.0, 8001)

    def run(amp, atol=1e-11):
        return SimpleNamespace(t=t, tip=amp * np.cos(3 * t), stats=SimpleNamespace(atol=atol))

    tuned, quiet, detuned = run(1e-12), run(1e-6), run(0.07)
    assert abs(noise_floor(tuned) - 1e-10) < 1e-24
    low = suppression_at(tuned, detuned, 400.0)
    assert low["at_noise_floor"] and low["ratio"] is None
    assert abs(low["lower_bound"] - 0.07 / 1e-10) < 1e-3 * low["lower_bound"]
    ok = suppression_at(quiet, detuned, 200.0)
    assert not ok["at_noise_floor"] and ok["lower_bound"] is None
    assert abs(ok["ratio"] - 0.07 / 1e-6) < 1e-6 * ok["ratio"]
