"""Property-based tests (hypothesis): any input gives a result or a clean error, never a crash.

The strategies mix valid values with the classes of bad input users produce: wrong types,
NaN/inf, negative or zero sizes, out-of-range positions, unknown keys, huge and tiny numbers.
Counts per test are in docs/robustness.md (``max_examples`` below).
"""

import math
import tomllib

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import beamcart as bc
from beamcart.apps.cli import main
from beamcart.control.tuning import tune
from beamcart.io.config import ConfigError, dump_toml, parse_config
from beamcart.model.linear import frequencies

FAST = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

weird = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.booleans(),
    st.text(max_size=5),
    st.none(),
    st.lists(st.floats(-2, 2), max_size=3),
)
num = st.one_of(st.floats(-5, 5), st.floats(1e-3, 2.0), weird)


@FAST
@given(m=num, wp=num, wq=num, pe=num, n=st.one_of(st.integers(-2, 20), weird), form=weird)
def test_system_constructor_validates_or_raises_valueerror(m, wp, wq, pe, n, form):
    try:
        s = bc.System(
            m=m,
            omega_p=wp,
            omega_q=wq,
            p_e=pe,
            n_modes=n,
            formulation=form if isinstance(form, str) else "lagrangian",
        )
    except ValueError as exc:
        assert str(exc)  # a message, naming the field
        return
    assert s.m > 0 and math.isfinite(s.m) and 1 <= s.n_modes <= 16


@FAST
@given(s0=num, s1=num, t1=num, t2=num, t3=num)
def test_trapezoid_validates(s0, s1, t1, t2, t3):
    try:
        m = bc.Trapezoid(s0=s0, s1=s1, t1=t1, t2=t2, t3=t3)
    except ValueError:
        return
    s = m.position(np.linspace(0, m.t_end, 50))
    assert np.all((s >= 0) & (s <= 1))


@FAST
@given(
    m=st.floats(1e-3, 5.0),
    s=st.one_of(st.floats(-0.5, 1.5), weird),
    sd=st.one_of(st.floats(-0.1, 0.1), weird),
    sdd=st.one_of(st.floats(-0.05, 0.05), weird),
    model=st.sampled_from(["one_mode", "n_mode", "bogus"]),
)
def test_linear_and_tuning_functions(m, s, sd, sdd, model):
    sysm = bc.System(m=m, omega_p=3.0, omega_q=2.0, n_modes=3)
    try:
        f = frequencies(sysm, s, sd, sdd, model=model)
        t = tune(sysm, s, sd, sdd, model=model)
    except ValueError as exc:
        event("rejected")
        assert str(exc)
        return
    event("accepted")
    assert f.omega2 >= f.omega3 and t.sigma >= -1e-9 and t.omega_q > 0


def _config_strategy():
    system = st.fixed_dictionaries(
        {},
        optional={
            "m": num,
            "omega_p": num,
            "omega_q": num,
            "n_modes": st.one_of(st.integers(0, 20), weird),
            "formulation": st.sampled_from(["lagrangian", "thesis", "other"]),
            "bogus": num,
        },
    )
    motion = st.one_of(
        st.fixed_dictionaries(
            {"kind": st.just("trapezoid")},
            optional={"t1": num, "t2": num, "t3": num, "s0": num, "s1": num},
        ),
        st.fixed_dictionaries({"kind": st.just("stationary")}, optional={"s": num}),
        st.fixed_dictionaries(
            {"kind": st.sampled_from(["constant_deceleration", "zigzag"])}, optional={"T": num}
        ),
    )
    initial = st.fixed_dictionaries({}, optional={"tip": num, "p": num, "q": num})
    controller = st.fixed_dictionaries(
        {"kind": st.sampled_from(["constant", "internal_resonance", "pid"])},
        optional={"kdp": num, "kdq": num},
    )
    solver = st.fixed_dictionaries(
        {},
        optional={
            "t_end": st.one_of(st.floats(0.1, 3.0), weird),
            "rtol": st.one_of(st.floats(1e-12, 1e-2), weird),
            "sample_dt": st.one_of(st.floats(1e-3, 0.5), weird),
            "method": st.sampled_from(["DOP853", "RKF45", "RK45", "Euler"]),
            "backend": st.sampled_from(["fast", "scipy", "gpu"]),
        },
    )
    return st.fixed_dictionaries(
        {},
        optional={
            "system": system,
            "motion": motion,
            "initial": initial,
            "controller": controller,
            "solver": solver,
            "extra": st.just({"x": 1}),
        },
    )


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=_config_strategy())
def test_any_config_parses_or_raises_configerror(data):
    try:
        cfg = parse_config(data)
    except ConfigError as exc:
        event("rejected")
        assert str(exc).startswith("[") or "section" in str(exc)
        return
    event("accepted")
    # a valid config round-trips through its canonical dict
    assert parse_config(cfg.to_dict()).digest() == cfg.digest()


def _tomlable(d):
    """Keep only what TOML can hold (no None, no NaN keys problems)."""
    if isinstance(d, dict):
        return {k: _tomlable(v) for k, v in d.items() if v is not None}
    if isinstance(d, list):
        return [_tomlable(v) for v in d if v is not None]
    return d


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=_config_strategy())
def test_cli_run_exits_cleanly_and_never_leaves_partial_files(tmp_path_factory, data):
    tmp = tmp_path_factory.mktemp("fuzz")
    data = _tomlable(data)
    text = dump_toml(data)
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return  # our minimal writer cannot express this value (e.g. nan as key); skip
    cfg = tmp / "c.toml"
    cfg.write_text(text)
    out = tmp / "out"
    code = main(["run", str(cfg), "--out", str(out), "-q", "--no-plot"])
    event(f"exit {code}")
    assert code in (0, 1, 2)
    if code == 2:
        assert not out.exists()
    else:
        assert sorted(p.name for p in out.iterdir()) == ["response.nc", "summary.json"]
    assert not [p for p in tmp.iterdir() if p.name.startswith(".")]  # no temp dirs left
