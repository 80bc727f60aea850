"""The response-tuned controller (beamcart.response, issue #12 items 3-4).

Behaviour on synthetic measurements (starts on the model's targets, identifies a frequency
ratio, rate limit, stiffness floor, depends on the sensed signals only), the config form, both
backends, and the stored model-error study (docs/response_tuning.md, sections 8-9).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import beamcart as bc
from beamcart.control import CONTROLLERS, Measurement, is_sampled
from beamcart.control.estimate import NotchFilter, SineFit
from beamcart.control.response import DEFAULT_SENSORS, ResponseTunedController, model_targets
from beamcart.control.sensors import Sensors
from beamcart.io.config import ConfigError, dump_toml, parse_config

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
K1_SQ = 3.5160152685  # k_1^2 of the clamped-free beam (Blevins, Table 8-1: 1.87510407^2)


def _load_study():
    name = "robustness_study"
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


study = _load_study()


def _meas(t: float, tip: float, s: float = 0.0, junk: float = 0.0) -> Measurement:
    """A measurement with the given tip and s; every other field ``junk``."""
    return Measurement(
        t=t,
        s=s,
        sdot=junk,
        sddot=junk,
        p=junk,
        q=junk,
        pdot=junk,
        qdot=junk,
        tip=tip,
        tip_rate=junk,
        under_cart=junk,
        state=np.full(8, junk),
    )


def _feed(ctl, n, w, s_of_t=lambda t: 0.0, amp=0.1, junk=0.0):
    dt = ctl.dt_c
    return [
        ctl.update(_meas(k * dt, amp * math.cos(w * k * dt), s_of_t(k * dt), junk))
        for k in range(n)
    ]


# ------------------------------------------------------------------------- model targets
def test_model_targets_table_matches_tune_and_ignores_only_tiny_speed_terms():
    table = model_targets(NOMINAL)
    rng = np.random.default_rng(1)
    for s in rng.uniform(0.0, 1.0, 12):
        wq, w3, w2 = table(float(s))
        tu = bc.tune(NOMINAL, float(s))
        # cubic spline on 201 points: its error is far below the estimator's (1e-4 relative)
        assert wq == pytest.approx(tu.omega_q, rel=1e-6)
        assert w3 == pytest.approx(tu.omega3, rel=1e-6)
        assert w2 == pytest.approx(tu.omega2, rel=1e-6)
        # Set 2's cruise speed 1/300 and acceleration 1/30000 (trapezoid t1 = 100): the table
        # (cart at rest) differs from the moving tuning by < 2e-5 relative
        mv = bc.tune(NOMINAL, float(s), 1 / 300, 1 / 30000)
        assert abs(mv.omega_q / tu.omega_q - 1) < 2e-5
        assert abs(mv.omega_p / tu.omega_p - 1) < 2e-5
    # at the clamp there is no coupling: omega_q* = Omega_2 = Omega_3 = k_1^2, a double root
    # of the quartic, found to sqrt(machine epsilon) (~1.5e-8) each; their centre to 1e-10
    wq, w3, w2 = table(0.0)
    assert wq == pytest.approx(K1_SQ, rel=1e-9)
    assert (w2, w3) == pytest.approx((K1_SQ, K1_SQ), rel=5e-8)
    assert 0.5 * (w2 + w3) == pytest.approx(K1_SQ, rel=1e-9)


@pytest.mark.parametrize("c", [0.8, 1.2])
def test_a_stiffness_error_scales_every_tuned_frequency_by_its_square_root(c):
    # the principle of the correction (module docstring): time rescaling of eqs. 3.7-3.9
    scaled = dataclasses.replace(NOMINAL, stiffness_scale=c)
    for s in (0.1, 0.5, 0.9):
        a, b = bc.tune(NOMINAL, s), bc.tune(scaled, s)
        assert b.omega_q == pytest.approx(math.sqrt(c) * a.omega_q, rel=1e-9)
        assert b.omega3 == pytest.approx(math.sqrt(c) * a.omega3, rel=1e-9)
        assert b.omega2 == pytest.approx(math.sqrt(c) * a.omega2, rel=1e-9)


# ------------------------------------------------------------------------- behaviour
def test_it_starts_on_the_model_targets_and_holds_them_until_an_estimate():
    ctl = ResponseTunedController(0.3, 0.2, model=NOMINAL)
    assert is_sampled(ctl) and ctl.dt_c == DEFAULT_SENSORS.dt_c
    wq, w3, _ = model_targets(NOMINAL)(0.0)
    kp0 = NOMINAL.omega_p**2 - (2 * w3) ** 2
    kq0 = NOMINAL.omega_q**2 - wq**2
    n_window = round(10.0 / ctl.dt_c)
    # a tone 10 % below the model's frequency: no estimate before the window is full
    gains = _feed(ctl, n_window - 1, 0.9 * K1_SQ)
    for g in gains:
        assert (g.kp, g.kq, g.kdp, g.kdq) == pytest.approx((kp0, kq0, 0.3, 0.2), rel=1e-14)
    assert ctl.ratio == 1.0 and ctl.accepted == 0


def test_it_identifies_the_frequency_ratio_and_moves_the_gains_at_the_rate_limit():
    ctl = ResponseTunedController(0.3, 0.3, model=NOMINAL, gain_rate=2.0)
    gains = _feed(ctl, 600, 0.9 * K1_SQ)
    # at s = 0 the model's pair centre is k_1^2: a pure tone at 0.9 k_1^2 gives r = 0.9
    assert ctl.ratio == pytest.approx(0.9, rel=1e-9)
    kp = np.array([g.kp for g in gains])
    kq = np.array([g.kq for g in gains])
    step = 2.0 * ctl.dt_c
    assert np.max(np.abs(np.diff(kp))) <= step * (1 + 1e-12)
    assert np.max(np.abs(np.diff(kq))) <= step * (1 + 1e-12)
    assert np.max(np.abs(np.diff(kp))) == pytest.approx(step)  # the limit was active
    # and the gains reach the corrected targets once the ramp is done
    wq, w3, _ = model_targets(NOMINAL)(0.0)
    assert kp[-1] == pytest.approx(NOMINAL.omega_p**2 - (2 * 0.9 * w3) ** 2, rel=1e-12)
    assert kq[-1] == pytest.approx(NOMINAL.omega_q**2 - (0.9 * wq) ** 2, rel=1e-12)


def test_no_gain_ever_makes_an_effective_stiffness_non_positive():
    # garbage signals (noise, a random cart path) and a fast rate: the floor holds
    rng = np.random.default_rng(3)
    ctl = ResponseTunedController(0.0, 0.0, model=NOMINAL, gain_rate=1e6, min_stiffness=0.3)
    table = model_targets(NOMINAL)
    s = np.clip(np.cumsum(rng.normal(0, 0.01, 1500)), 0, 1)
    for k in range(1500):
        tip = 0.1 * math.cos(2.6 * k * 0.05) + 0.05 * rng.standard_normal()
        g = ctl.update(_meas(k * 0.05, tip, float(s[k])))
        wq, w3, _ = table(float(s[k]))
        assert NOMINAL.omega_p**2 - g.kp >= 0.3 * (2 * w3) ** 2 * (1 - 1e-12)
        assert NOMINAL.omega_q**2 - g.kq >= 0.3 * wq**2 * (1 - 1e-12)


def test_the_gains_depend_only_on_the_sensed_signals():
    # every field the sensors do not read is scrambled: the gains are the same
    a = ResponseTunedController(0.3, 0.3, model=NOMINAL)
    b = ResponseTunedController(0.3, 0.3, model=NOMINAL)
    ga = _feed(a, 500, 3.2, s_of_t=lambda t: 1e-4 * t * t, junk=0.0)
    gb = _feed(b, 500, 3.2, s_of_t=lambda t: 1e-4 * t * t, junk=123.0)
    assert ga == gb
    assert a.ratio != 1.0  # it did correct


def test_it_never_sees_the_plant_a_recorded_run_replays_to_the_same_gains():
    plant = dataclasses.replace(NOMINAL, stiffness_scale=0.8, m=1.2)
    motion = bc.Trapezoid(t1=20.0, t2=60.0, t3=80.0)
    seen: list[Measurement] = []
    returned: list[bc.Gains] = []

    @dataclasses.dataclass
    class Recording:
        inner: ResponseTunedController
        dt_c: float = 0.05

        def update(self, m):
            seen.append(m)
            returned.append(self.inner.update(m))
            return returned[-1]

        def to_dict(self):
            return self.inner.to_dict()

    ctl = ResponseTunedController(0.3, 0.3, model=NOMINAL)
    r = bc.simulate(plant, motion, bc.Initial(tip=0.1), 30.0, Recording(ctl), sample_dt=0.05)
    assert r.complete and len(seen) == 600
    # a fresh controller fed the same measurements, with no plant anywhere, gives the same gains
    again = ResponseTunedController(0.3, 0.3, model=NOMINAL)
    replay = [again.update(m) for m in seen]
    assert replay == returned
    assert again.ratio == ctl.ratio != 1.0
    # the same object used for a second run starts over (t = 0 resets it)
    r2 = bc.simulate(plant, motion, bc.Initial(tip=0.1), 30.0, ctl, sample_dt=0.05)
    np.testing.assert_array_equal(r2.gains["kp"], r.gains["kp"])


def test_the_controller_needs_a_model_and_validates_its_inputs():
    unbound = ResponseTunedController(0.3, 0.3)
    with pytest.raises(ValueError, match="no model"):
        unbound.update(_meas(0.0, 0.1))
    r = bc.simulate(NOMINAL, bc.Trapezoid(), None, 1.0, unbound)
    assert not r.complete and "no model" in r.stats.message
    for kw, what in (
        ({"confidence": 0.0}, "confidence"),
        ({"band": 1.0}, "band"),
        ({"gain_rate": 0.0}, "gain_rate"),
        ({"min_stiffness": 1.0}, "min_stiffness"),
        ({"signal": "p"}, "signal"),
        ({"tuning": "two_mode"}, "tuning"),
        ({"sensors": Sensors(signals=("tip",))}, "must include 's'"),
        ({"estimator": {"kind": "fft"}}, "estimator.kind"),
        ({"estimator": SineFit(window=0.2)}, "estimator.window"),
    ):
        with pytest.raises(ValueError, match=what):
            ResponseTunedController(0.3, 0.3, model=NOMINAL, **kw)


def test_the_notch_estimator_also_drives_it():
    ctl = ResponseTunedController(0.3, 0.3, model=NOMINAL, estimator=NotchFilter(memory=5.0))
    _feed(ctl, 4000, 0.9 * K1_SQ)
    # the notch's fixed point is exact; its transient decays over a few memories
    assert ctl.ratio == pytest.approx(0.9, rel=1e-6)


# ------------------------------------------------------------------------- config
def _config(**extra):
    d = {
        "system": NOMINAL.to_dict(),
        "plant": {"stiffness_scale": 0.8},
        "motion": {"kind": "trapezoid", "t1": 20.0, "t2": 60.0, "t3": 80.0},
        "initial": {"tip": 0.1},
        "controller": {
            "kind": "response_tuned",
            "kdp": 0.3,
            "kdq": 0.3,
            "estimator": {"kind": "sine_fit", "window": 8.0, "hop": 4},
        },
        "sensors": {"noise": {"tip": 1e-3}, "seed": 7, "delay": 1},
        "solver": {"t_end": 30.0, "sample_dt": 0.05},
    }
    d.update(extra)
    return d


def test_config_round_trip_binds_the_model_and_reads_the_sensors_section():
    assert CONTROLLERS["response_tuned"] is ResponseTunedController
    cfg = parse_config(_config())
    ctl = cfg.controller
    assert ctl.nominal is None  # bound only to run
    assert ctl.sensors == Sensors(
        signals=("tip", "s"), dt_c=0.05, noise={"tip": 1e-3}, seed=7, delay=1
    )
    assert ctl.estimator == SineFit(window=8.0, hop=4)
    bound = cfg.bound_controller
    assert bound.nominal == cfg.system != cfg.plant_system  # the model, never the plant
    again = parse_config(tomllib.loads(dump_toml(cfg.to_dict())))
    assert again == cfg and again.digest() == cfg.digest()
    # the controller's own config form (sensors nested) is a [controller] table too
    d = _config()
    d["controller"] = ctl.to_dict()
    del d["sensors"]
    assert parse_config(d).controller == ctl
    # the hash follows the sensors (a seed is a different run)
    other = parse_config(_config(sensors={"noise": {"tip": 1e-3}, "seed": 8, "delay": 1}))
    assert other.digest() != cfg.digest()


def test_config_errors_name_the_section():
    d = _config()
    d["controller"] = {"kind": "internal_resonance", "kdp": 0.3}
    with pytest.raises(ConfigError, match=r"\[sensors\] is read only by a sensing controller"):
        parse_config(d)
    with pytest.raises(ConfigError, match=r"\[sensors\] unknown key 'noize'"):
        parse_config(_config(sensors={"noize": {}}))
    with pytest.raises(ConfigError, match=r"must include 's'"):
        parse_config(_config(sensors={"signals": ["tip"]}))
    d = _config()
    d["controller"] = {**d["controller"], "sensors": {"seed": 1}}
    with pytest.raises(ConfigError, match="give the sensors once"):
        parse_config(d)
    si = {k: v for k, v in _config().items() if k not in ("system", "plant")}
    si["physical"] = {
        "length": 1.0,
        "area": 1e-4,
        "density": 7800.0,
        "inertia": 1e-10,
        "modulus": 2e11,
        "mass": 1.0,
        "k_p": 100.0,
        "k_q": 50.0,
    }
    with pytest.raises(ConfigError, match="not supported in SI configs"):
        parse_config(si)


@pytest.mark.parametrize("backend", ["fast", "scipy"])
def test_a_config_run_on_both_backends(backend):
    d = _config()
    d["solver"] = {**d["solver"], "backend": backend, "rtol": 1e-8, "atol": 1e-11}
    cfg = parse_config(d)
    r = cfg.simulate()
    assert r.complete and r.config_sha256 == cfg.digest()
    assert r.controller["kind"] == "response_tuned"
    assert r.controller["model"] == cfg.system.to_dict()
    assert r.stats.controller_updates == 600
    ref = parse_config(
        _config(solver={"t_end": 30.0, "sample_dt": 0.05, "rtol": 1e-8, "atol": 1e-11})
    ).simulate()
    # the two backends take the same steps up to rounding (docs/architecture.md)
    np.testing.assert_allclose(r.tip, ref.tip, atol=1e-8)
    np.testing.assert_allclose(r.gains["kp"], ref.gains["kp"], rtol=1e-9)


def test_it_runs_in_a_sweep_with_dotted_keys(tmp_path):
    from beamcart.io.sweep import load_sweep, run_sweep

    spec = tmp_path / "s.toml"
    base = _config()
    text = dump_toml({f"base.{k}": v for k, v in base.items()})
    text += '[grid]\n"sensors.seed" = [0, 1]\n"plant.stiffness_scale" = [0.9]\n'
    spec.write_text(text)
    sweep = load_sweep(spec)
    info = run_sweep(sweep, tmp_path / "out", executor="serial")
    assert info["runs"] == 2 and info["failed"] == 0
    import csv

    rows = list(csv.DictReader((tmp_path / "out" / "table.csv").open()))
    assert [r["sensors.seed"] for r in rows] == ["0", "1"]
    # different noise, different gains, a different run
    assert rows[0]["vibration_energy_final"] != rows[1]["vibration_energy_final"]


# ------------------------------------------------------------------------- the study
def test_the_committed_sweep_spec_is_the_generated_one():
    assert (ROOT / "examples" / "robustness.toml").read_text() == study.spec_text(), (
        "examples/robustness.toml differs from examples/robustness_study.py --spec"
    )


@pytest.mark.parametrize("name", list(study.BLOCKS))
def test_doc_blocks_render_the_stored_study(name):
    assert study.doc_block(name) == study.BLOCKS[name](study.load()), (
        f"docs/response_tuning.md block {name!r} differs from its stored robustness.json; "
        "rewrite with `examples/robustness_study.py --write` after checking why"
    )


def test_the_stored_study_meets_the_issue_goals():
    r = study.load()
    assert len(r["rows"]) == len(study.runs()) and all(x["complete"] for x in r["rows"])
    floor = r["noise_floor"]
    assert all(x["tip_env_200"] > floor for x in r["rows"])  # measurements, not solver noise
    g = study.goals(r)
    assert 0.5 <= g["nominal_env_ratio"] <= 2.0
    assert abs(g["nominal_settling_rel"]) <= 0.10
    for x in g["stiffness"]:
        assert x["response_over_oracle"] <= 2.0
        assert x["noisy_worst_over_oracle"] <= 2.0
        if x["c"] != 1.0:
            assert x["model_over_oracle"] > 2.0  # the model-tuned controller degrades


#: Absolute accuracy of a tip envelope in the study: its rtol times the initial tip.
ENV_FLOOR = study.RATIO_FLOOR * study.base()["initial"]["tip"]


@pytest.mark.slow
def test_stored_study_matches_a_fresh_simulation():
    r = study.load()
    fresh = study.direct_runs()
    stored = r["direct"]
    assert fresh["trace_times"] == stored["trace_times"]
    assert fresh["schedule_rate_max"] == pytest.approx(stored["schedule_rate_max"], rel=1e-9)
    for a, b in zip(fresh["runs"], stored["runs"], strict=True):
        assert (a["gate"], a["stiffness_scale"], a["accepted"]) == (
            b["gate"], b["stiffness_scale"], b["accepted"]
        )  # fmt: skip
        assert a["first_estimate_t"] == pytest.approx(b["first_estimate_t"], abs=1e-9)
        # the ratio errors to the solver's tolerance (rtol 1e-8: below it they are noise)
        assert a["ratio_error"] == pytest.approx(b["ratio_error"], abs=study.RATIO_FLOOR)
        # an envelope is known to the solver's tolerance times the amplitude it decayed from
        # (rtol 1e-8 x initial tip 0.1): at t = 200 it is ~1e-5, so its relative digits below
        # ~1e-4 are rounding, and they moved by 2e-6 between two platforms
        assert a["tip_env_200"] == pytest.approx(b["tip_env_200"], rel=1e-6, abs=ENV_FLOOR)
        assert a["tip_settling"] == pytest.approx(b["tip_settling"], abs=0.05)
    cfg = parse_config(
        {
            **study.base(),
            "plant": {"stiffness_scale": 0.8},
            "controller": {"kind": "response_tuned", "kdp": 0.3, "kdq": 0.3},
        }
    )
    from beamcart.analysis import metrics

    env = metrics.summarize(cfg.simulate())["tip"]["envelope"]["200"]
    (row,) = study._pick(r, "response-tuned", 0.8, 1.0)
    assert env == pytest.approx(row["tip_env_200"], rel=1e-6, abs=ENV_FLOOR)


def test_a_sample_period_far_too_small_is_refused_not_allocated():
    # a window of 10 at dt_c = 1e-9 would be a 1e10-sample buffer (149 GiB): refused up front
    with pytest.raises(ConfigError, match=r"holds 1e\+10 samples .* at most 1000000"):
        parse_config(
            {
                "system": {"m": 1.0, "omega_p": 24.0, "omega_q": 20.0},
                "motion": {"kind": "trapezoid"},
                "controller": {"kind": "response_tuned", "kdp": 0.3, "kdq": 0.3},
                "sensors": {"dt_c": 1e-9},
            }
        ).check()
