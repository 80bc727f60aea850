"""Config files (beamcart.config): round trips, SI conversion per key, [plant], registries."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.control import CONTROLLERS
from beamcart.io.config import (
    PLANT_KEYS,
    ConfigError,
    RunConfig,
    dump_toml,
    load_config,
    parse_config,
)
from beamcart.model.motion import MOTIONS
from beamcart.solvers.options import SolverOptions

FULL = {
    "system": {"m": 0.8, "omega_p": 5.0, "omega_q": 2.5, "n_modes": 3, "formulation": "thesis"},
    "plant": {"stiffness_scale": 1.05, "m": 0.85},
    "motion": {"kind": "trapezoid", "s0": 0.1, "s1": 0.9, "t1": 10.0, "t2": 30.0, "t3": 40.0},
    "initial": {"tip": 0.05, "p": 0.0, "q": 1e-4},
    "controller": {"kind": "internal_resonance", "kdp": 0.2, "kdq": 0.1, "grid_dt": 1.0},
    "solver": {"rtol": 1e-7, "sample_dt": 0.05, "max_steps": 200000, "method": "RKF45"},
}


def test_round_trip_toml_objects_toml():
    cfg = parse_config(FULL)
    text = dump_toml(cfg.to_dict())
    again = parse_config(tomllib.loads(text))
    assert again == cfg
    assert dump_toml(again.to_dict()) == text
    assert again.digest() == cfg.digest()
    assert cfg.solver.max_steps == 200000  # settable from TOML
    assert cfg.plant_system.stiffness_scale == 1.05 and cfg.plant_system.m == 0.85
    assert cfg.bound_controller.model == cfg.system  # the controller designs from [system]


@pytest.mark.parametrize("kind", sorted(MOTIONS))
def test_every_motion_kind_round_trips(kind):
    cls = MOTIONS[kind]
    obj = cls(t=(0.0, 1.0, 2.0, 3.0), s=(0.0, 0.2, 0.5, 0.6)) if kind == "table" else cls()
    cfg = parse_config({"system": {}, "motion": obj.to_dict()})
    assert cfg.motion == obj or cfg.motion.to_dict() == obj.to_dict()


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_every_controller_kind_round_trips(kind):
    obj = CONTROLLERS[kind]()
    cfg = parse_config({"system": {}, "controller": obj.to_dict()})
    assert cfg.controller == obj


def test_config_keys_come_from_the_dataclasses():
    # a new field of a dataclass is a new config key without touching config.py
    import dataclasses

    sol = {f.name for f in dataclasses.fields(SolverOptions)}
    d = {"system": {}, "solver": {k: getattr(SolverOptions(), k) for k in sol}}
    d["solver"].pop("t_end")
    d["solver"]["max_step"] = 1.0
    assert parse_config(d).solver.max_step == 1.0
    with pytest.raises(ConfigError, match=r"\[solver\] unknown key 'rtoll'"):
        parse_config({"system": {}, "solver": {"rtoll": 1e-6}})
    with pytest.raises(ConfigError, match=r"\[plant\] unknown key 'omega_q'"):
        parse_config({"system": {}, "plant": {"omega_q": 3.0}})
    assert set(PLANT_KEYS) <= {f.name for f in dataclasses.fields(bc.System)}


# ----------------------------------------------------------------------------------- SI

STEEL = {
    "length": 2.0,
    "area": 1e-4,
    "density": 7850.0,
    "inertia": 1e-9,
    "modulus": 2.0e11,
    "mass": 1.57,
    "k_p": 4000.0,
    "k_q": 1000.0,
    "p_e": 0.01,
    "q_e": -0.02,
    "n_modes": 3,
}


def _scales():
    phys = bc.Physical(**{k: v for k, v in STEEL.items() if k != "n_modes"})
    return phys, phys.scales()


def test_si_conversion_per_key():
    phys, sc = _scales()
    tau, l, mc = sc.time, sc.length, phys.mass
    data = {
        "physical": dict(STEEL),
        "plant": {"m": 1.7, "stiffness_scale": 0.9},
        "motion": {"kind": "trapezoid", "s0": 0.2, "s1": 1.8, "t1": 2.0, "t2": 6.0, "t3": 8.0},
        "initial": {"tip": 0.02, "p": 0.001, "q": 0.002},
        "controller": {"kind": "constant", "kp": 10.0, "kq": 5.0, "kdp": 2.0, "kdq": 1.0},
        "solver": {"t_end": 8.0, "sample_dt": 0.01, "max_step": 0.5},
    }
    cfg = parse_config(data)
    s = cfg.system
    # eq. (2.1): m / (rho A l); omega = sqrt(k / m_cart) tau; lengths / l; times / tau
    assert_allclose(s.m, 1.57 / (7850.0 * 1e-4 * 2.0), rtol=1e-14)
    assert_allclose(s.omega_p, math.sqrt(4000.0 / 1.57) * tau, rtol=1e-14)
    assert_allclose(s.omega_q, math.sqrt(1000.0 / 1.57) * tau, rtol=1e-14)
    assert_allclose([s.p_e, s.q_e], [0.01 / l, -0.02 / l], rtol=1e-14)
    assert_allclose(cfg.plant["m"], 1.7 / sc.mass, rtol=1e-14)
    assert cfg.plant["stiffness_scale"] == 0.9  # a ratio: no unit
    m = cfg.motion
    assert_allclose([m.s0, m.s1], [0.1, 0.9], rtol=1e-14)
    assert_allclose([m.t1, m.t2, m.t3], np.array([2.0, 6.0, 8.0]) / tau, rtol=1e-14)
    i = cfg.initial
    assert_allclose([i.tip, i.p, i.q], np.array([0.02, 0.001, 0.002]) / l, rtol=1e-14)
    c = cfg.controller
    assert_allclose([c.kp, c.kq], np.array([10.0, 5.0]) * tau**2 / mc, rtol=1e-14)
    assert_allclose([c.kdp, c.kdq], np.array([2.0, 1.0]) * tau / mc, rtol=1e-14)
    sol = cfg.solver
    assert_allclose([sol.t_end, sol.sample_dt, sol.max_step], np.array([8.0, 0.01, 0.5]) / tau)
    assert cfg.provenance["scales"]["time_s"] == tau


def test_si_and_system_together_is_refused():
    with pytest.raises(ConfigError, match="either"):
        parse_config({"physical": dict(STEEL), "system": {}})


def test_config_simulates_the_plant_and_hashes_like_the_result(tmp_path):
    cfg = parse_config({**FULL, "solver": {"sample_dt": 0.1}})
    r = cfg.simulate()
    assert r.system == cfg.plant_system
    assert r.config_sha256 == cfg.digest()
    assert r.attrs()["config_sha256"] == cfg.digest()


def test_load_config_names_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[system]\nm = -1\n")
    with pytest.raises(ConfigError, match=r"bad.toml: \[system\] m = -1"):
        load_config(p)


def test_runconfig_defaults_are_the_dataclass_defaults():
    cfg = RunConfig()
    assert cfg.solver == SolverOptions() and cfg.system == bc.System()
    assert cfg.t_end == cfg.motion.t_end


def test_docs_config_md_is_generated_from_the_code():
    """docs/config.md is `python -m beamcart.config`'s output: the reference cannot drift."""
    from pathlib import Path

    from beamcart.io.config import reference_markdown

    doc = Path(__file__).resolve().parents[1] / "docs" / "config.md"
    assert doc.read_text() == reference_markdown(), (
        "docs/config.md is stale: run `python -m beamcart.config > docs/config.md`"
    )
    text = reference_markdown()
    for section, keys in (("system", bc.System), ("solver", SolverOptions)):
        import dataclasses

        for f in dataclasses.fields(keys):
            assert f"| `{f.name}` |" in text, (section, f.name)


def test_si_config_errors_quote_the_value_as_written():
    data = {"physical": dict(STEEL), "solver": {"sample_dt": -0.01}}
    with pytest.raises(ConfigError, match=r"you wrote sample_dt = -0\.01 s"):
        parse_config(data)


def test_equal_values_give_equal_hashes():
    import numpy as np

    base = {"system": {}, "motion": {"kind": "trapezoid", "t1": 100.0}, "initial": {"tip": 0.0}}
    alt = {"system": {}, "motion": {"kind": "trapezoid", "t1": 100}, "initial": {"tip": -0.0}}
    assert parse_config(base).digest() == parse_config(alt).digest()
    a = bc.ConstantDeceleration(T=400.0).to_dict()
    assert a == bc.ConstantDeceleration(T=np.int64(400)).to_dict()
    assert type(bc.Stationary(s=np.array(0.5)).s) is float


def test_si_checks_across_sections_say_which_units_they_print():
    data = {"physical": dict(STEEL), "solver": {"t_end": 40.0, "sample_dt": 100.0}}
    with pytest.raises(ConfigError, match=r"\[run\] sample_dt .* times in tau = .* s, lengths"):
        parse_config(data)


def test_si_factors_are_the_conversions_the_config_applies():
    """One table of SI conversions (config.SI_KEYS, si_factor) serves the reader and the CLI."""
    from pathlib import Path

    from beamcart.io.config import SI_KEYS, SI_UNITS, load_config, si_unit

    root = Path(__file__).resolve().parents[1]
    cfg = load_config(root / "examples" / "physical_steel_strip.toml")
    sc = cfg.scales
    assert sc is not None
    # eq. (2.1) by hand: tau = sqrt(rho A l^4 / (E I)), rho A l, forces in E I / l^2
    rho_a, l_m, ei = 7850.0 * 2.5e-4, 2.0, 2.1e11 * 5.208e-10
    tau = math.sqrt(rho_a * l_m**4 / ei)
    assert sc.time == pytest.approx(tau, rel=1e-12)
    assert sc.force == pytest.approx(ei / l_m**2, rel=1e-12)
    assert sc.energy == pytest.approx(ei / l_m, rel=1e-12)
    assert cfg.si_factor("force") == pytest.approx(l_m**2 / ei, rel=1e-12)
    # the gains of [controller] (5 N s/m) went through the same factor the design CLI uses
    assert cfg.controller.kdp == pytest.approx(5.0 * cfg.si_factor("damping"), rel=1e-15)
    assert cfg.si_factor("damping") == pytest.approx(tau / 3.925, rel=1e-12)
    assert cfg.t_end == pytest.approx(40.0 * cfg.si_factor("time"), rel=1e-15)
    for section, keys in SI_KEYS.items():
        for key, kind in keys.items():
            assert si_unit(section, key) == SI_UNITS[kind]
    assert si_unit("solver", "rtol") == ""
    # a nondimensional config converts nothing
    assert load_config(root / "examples" / "set2.toml").si_factor("damping") == 1.0
