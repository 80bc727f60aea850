"""Suppression metrics."""

import numpy as np

from beamcart.metrics import envelope, envelope_at, settling_time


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
    from beamcart.metrics import energy_transfer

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
