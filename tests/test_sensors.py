"""Sensors (issue #12, item 1): validation, config form, noise, delay, quantisation, seeding."""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import stats

import beamcart as bc
from beamcart.control import Gains, Measurement
from beamcart.control import sensors as sensmod
from beamcart.control.sensors import SIGNALS, Sensors


def _meas(t: float, **kw: float) -> Measurement:
    vals = dict.fromkeys(
        ("s", "sdot", "sddot", "p", "q", "pdot", "qdot", "tip", "tip_rate", "under_cart"), 0.0
    )
    vals.update(kw)
    return Measurement(t=t, state=np.zeros(8), **vals)


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"signals": ()}, "sensors.signals"),
        ({"signals": "tip"}, "sensors.signals"),
        ({"signals": ("tip", "strain")}, "'strain'"),
        ({"signals": ("tip", "tip")}, "twice"),
        ({"dt_c": 0.0}, "sensors.dt_c"),
        ({"dt_c": math.nan}, "sensors.dt_c"),
        ({"noise": {"tip": -1e-3}}, "sensors.noise.tip"),
        ({"noise": {"q": 1e-3}}, "sensors.noise names signal 'q'"),
        ({"noise": 1e-3}, "sensors.noise must be a mapping"),
        ({"quantum": {"tip": math.inf}}, "sensors.quantum.tip"),
        ({"delay": -1}, "sensors.delay"),
        ({"delay": 1.5}, "sensors.delay"),
        ({"delay": True}, "sensors.delay"),
        ({"seed": -3}, "sensors.seed"),
    ],
)
def test_bad_inputs_raise_naming_the_field(kw, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        Sensors(**kw)


def test_frozen_hashable_and_normalised():
    a = Sensors(signals=("tip", "q"), noise={"q": 2e-3, "tip": 1e-3}, delay=np.int64(2))
    b = Sensors(signals=["tip", "q"], noise={"tip": 1e-3, "q": 2e-3}, delay=2)
    assert a == b and hash(a) == hash(b)
    assert a.noise == (("tip", 1e-3), ("q", 2e-3))  # sorted in SIGNALS order
    assert a.noise_std("q") == 2e-3 and a.quantum_step("tip") == 0.0
    assert a.lag == pytest.approx(2 * 0.05)
    with pytest.raises(ValueError, match="not sensed"):
        a.noise_std("p")
    with pytest.raises(AttributeError):
        a.delay = 3  # type: ignore[misc]


def test_config_form_round_trips_and_the_documented_toml_parses():
    s = Sensors(
        signals=("tip", "under_cart", "qdot"),
        dt_c=0.02,
        noise={"tip": 1e-3, "qdot": 0.5},
        quantum={"under_cart": 1e-6},
        delay=3,
        seed=11,
    )
    d = s.to_dict()
    assert d == {
        "signals": ["tip", "under_cart", "qdot"],
        "dt_c": 0.02,
        "noise": {"tip": 1e-3, "qdot": 0.5},
        "quantum": {"under_cart": 1e-6},
        "delay": 3,
        "seed": 11,
    }
    assert Sensors.from_dict(d) == s
    # the [sensors] example of the module docstring is a valid config
    doc = sensmod.__doc__ or ""
    block = doc.split("    [sensors]\n")[1].split("\n\n")[0]
    toml = "[sensors]\n" + "\n".join(line[4:] for line in block.splitlines())
    parsed = Sensors.from_dict(tomllib.loads(toml)["sensors"])
    assert parsed.signals == ("tip", "under_cart") and parsed.noise_std("tip") == 1e-3
    with pytest.raises(ValueError, match="unknown key 'noise_std'"):
        Sensors.from_dict({"noise_std": {}})


# ------------------------------------------------------------------------------- sensing
def test_noiseless_undelayed_reader_is_the_identity():
    r = Sensors(signals=SIGNALS).reader()
    truth = {name: 0.1 * (i + 1) for i, name in enumerate(SIGNALS)}
    assert r.read(truth) == truth
    assert r.ready and r.count == 1


def test_noise_has_the_stated_standard_deviation_and_is_white():
    # sample variance of n normal draws: (n - 1) s^2 / sigma^2 ~ chi^2_(n-1); a 99.9 % band
    n = 20000
    sigma = {"tip": 1e-3, "q": 0.25}
    sens = Sensors(signals=("tip", "q"), noise=sigma, seed=7)
    out = sens.apply({"tip": np.zeros(n), "q": np.full(n, 2.0)})
    for name, sd in sigma.items():
        e = out[name] - (2.0 if name == "q" else 0.0)
        lo, hi = stats.chi2.ppf([0.0005, 0.9995], n - 1) / (n - 1)
        assert lo <= e.var(ddof=1) / sd**2 <= hi, name
        assert abs(e.mean()) < 3.3 * sd / math.sqrt(n), name  # 99.9 % two-sided
        # white: lag-1 autocorrelation within the 99.9 % band of an i.i.d. sequence
        rho1 = np.corrcoef(e[:-1], e[1:])[0, 1]
        assert abs(rho1) < 3.3 / math.sqrt(n), name
    # independent streams: the cross-correlation is within the same band
    c = np.corrcoef(out["tip"], out["q"])[0, 1]
    assert abs(c) < 3.3 / math.sqrt(n)


def test_noise_is_reproducible_per_seed_and_per_signal():
    n = 200
    zeros = {"tip": np.zeros(n), "q": np.zeros(n)}
    a = Sensors(signals=("tip",), noise={"tip": 1e-3}, seed=3).apply(zeros)["tip"]
    b = Sensors(signals=("tip",), noise={"tip": 1e-3}, seed=3).apply(zeros)["tip"]
    c = Sensors(signals=("tip",), noise={"tip": 1e-3}, seed=4).apply(zeros)["tip"]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # adding a signal (with its own noise) leaves the tip's stream unchanged ...
    d = Sensors(signals=("q", "tip"), noise={"tip": 1e-3, "q": 1.0}, seed=3).apply(zeros)
    np.testing.assert_array_equal(d["tip"], a)
    # ... and a noise level only scales the same realisation (common random numbers)
    e = Sensors(signals=("tip",), noise={"tip": 5e-3}, seed=3).apply(zeros)["tip"]
    np.testing.assert_allclose(e, 5.0 * a, rtol=1e-12)
    # reset restarts the streams
    r = Sensors(signals=("tip",), noise={"tip": 1e-3}, seed=3).reader()
    first = [r.read({"tip": 0.0})["tip"] for _ in range(5)]
    r.reset()
    again = [r.read({"tip": 0.0})["tip"] for _ in range(5)]
    assert first == again == list(a[:5])


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_delay_is_whole_samples_and_holds_the_first_value(delay):
    x = np.arange(1.0, 11.0)
    r = Sensors(signals=("tip",), delay=delay).reader()
    out, ready = [], []
    for v in x:
        out.append(r.read({"tip": v})["tip"])
        ready.append(r.ready)
    expect = [x[max(k - delay, 0)] for k in range(x.size)]
    assert out == expect
    assert ready == [k >= delay for k in range(x.size)]


def test_quantisation_rounds_to_the_nearest_step():
    step = 1e-3
    x = np.linspace(-0.0123, 0.0177, 301)
    out = Sensors(signals=("tip",), quantum={"tip": step}).apply({"tip": x})["tip"]
    k = out / step
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)  # multiples of the step
    assert np.max(np.abs(out - x)) <= step / 2 + 1e-15
    np.testing.assert_allclose(out, step * np.round(x / step), atol=1e-15)


def test_order_is_noise_then_quantisation_then_delay():
    spec = Sensors(signals=("tip",), noise={"tip": 0.3}, quantum={"tip": 0.1}, delay=2, seed=5)
    x = np.linspace(0.0, 1.0, 12)
    out = spec.apply({"tip": x})["tip"]
    e = Sensors(signals=("tip",), noise={"tip": 0.3}, seed=5).apply({"tip": np.zeros(12)})["tip"]
    q = 0.1 * np.round((x + e) / 0.1)
    np.testing.assert_allclose(out[2:], q[:-2], atol=1e-15)
    np.testing.assert_allclose(out[:2], q[0], atol=1e-15)


def test_reads_a_measurement_and_checks_the_sample_clock():
    spec = Sensors(signals=("tip", "under_cart", "qdot", "s"), dt_c=0.1)
    r = spec.reader()
    got = r.read(_meas(0.0, tip=0.01, under_cart=0.002, qdot=-0.5, s=0.3))
    assert got == {"tip": 0.01, "under_cart": 0.002, "qdot": -0.5, "s": 0.3}
    r.read(_meas(0.1))
    with pytest.raises(ValueError, match=re.escape("every dt_c = 0.1")):
        r.read(_meas(0.25))
    r.reset()
    r.read(_meas(7.0))  # a new run may start anywhere after reset
    acc = Sensors(signals=("tip_accel",)).reader()
    with pytest.raises(ValueError, match=r"carries no signal 'tip_accel'.*dict"):
        acc.read(_meas(0.0))
    assert acc.read({"tip_accel": 2.5}) == {"tip_accel": 2.5}
    with pytest.raises(ValueError, match="no signal 'tip'"):
        spec.reader().read({"q": 1.0})
    with pytest.raises(ValueError, match="true value of tip"):
        Sensors().reader().read({"tip": math.nan})


@dataclass
class _Recorder:
    """A sampled-data controller with zero gains that records what its sensors read."""

    sensors: Sensors
    kind = "recorder"

    def __post_init__(self) -> None:
        self.reader = self.sensors.reader()
        self.seen: list[tuple[float, float]] = []

    @property
    def dt_c(self) -> float:
        return self.sensors.dt_c

    def update(self, m: Measurement) -> Gains:
        self.seen.append((m.t, self.reader.read(m)["tip"]))
        return Gains()

    def to_dict(self) -> dict:
        return {"kind": self.kind, "sensors": self.sensors.to_dict()}


def test_sensing_inside_a_simulation_reads_the_true_tip_at_the_sample_instants():
    # a free beam (no feedback) vibrating in mode 1: the sensed tip at k dt_c is the result's
    # tip sampled there (sample_dt = dt_c), delayed by two samples
    dt_c = 0.1
    ctl = _Recorder(Sensors(signals=("tip",), dt_c=dt_c, delay=2))
    res = bc.simulate(
        bc.System(m=0.1),
        bc.Stationary(s=0.5),
        bc.Initial(tip=0.01),
        t_end=3.0,
        controller=ctl,
        sample_dt=dt_c,
    )
    assert res.stats.complete
    t_seen = np.array([t for t, _ in ctl.seen])
    tip_seen = np.array([v for _, v in ctl.seen])
    np.testing.assert_allclose(t_seen, res.t[: t_seen.size], atol=1e-12)
    np.testing.assert_allclose(tip_seen[2:], res.tip[: t_seen.size - 2], rtol=0, atol=1e-12)
    assert np.ptp(res.tip) > 0.01  # it did vibrate
