"""Controllers (beamcart.control): the sampled-data seam and the plant-vs-model seam (issue #9)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import beamcart as bc
from beamcart import control
from beamcart.control import CONTROLLERS, config_dict, is_sampled

SYS = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
MOTION = bc.Trapezoid(t1=20, t2=60, t3=80)


@dataclass
class HoldGains:
    """A sampled-data controller that returns fixed gains, switching once at ``t_switch``."""

    before: bc.Gains
    after: bc.Gains
    t_switch: float = np.inf
    dt_c: float = 0.5
    seen: list[float] = dataclasses.field(default_factory=list)

    def update(self, m: bc.Measurement) -> bc.Gains:
        self.seen.append(m.t)
        return self.before if m.t < self.t_switch else self.after

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "hold", "dt_c": self.dt_c}


@pytest.mark.parametrize("backend", ["fast", "scipy"])
def test_sampled_constant_gains_equal_scheduled_constant_gains(backend):
    g = bc.Gains(kp=3.0, kq=1.0, kdp=0.3, kdq=0.2)
    kw = dict(t_end=80.0, rtol=1e-9, atol=1e-12, backend=backend)
    ref = bc.simulate(SYS, MOTION, controller=bc.ConstantGains(**dataclasses.asdict(g)), **kw)
    ctl = HoldGains(g, g, dt_c=0.5)
    r = bc.simulate(SYS, MOTION, controller=ctl, **kw)
    assert r.complete and ref.complete
    # the segments change the step sequence, not the solution: agreement to the tolerance
    amp = np.max(np.abs(ref.tip))
    assert np.max(np.abs(r.tip - ref.tip)) < 10 * 1e-9 * amp
    assert np.max(np.abs(r.q - ref.q)) < 10 * 1e-9 * max(np.max(np.abs(ref.q)), 1e-6)
    # it was sampled exactly every dt_c from t = 0, and the result records the held gains
    assert_allclose(ctl.seen, np.arange(0.0, 80.0, 0.5), atol=1e-12)
    assert r.stats.controller_updates == 160
    for name, v in dataclasses.asdict(g).items():
        assert_array_equal(r.gains[name], v)


@pytest.mark.parametrize("backend", ["fast", "scipy"])
def test_gains_switch_exactly_at_the_sample_instant(backend):
    a = bc.Gains(kdp=0.0, kdq=0.0)
    b = bc.Gains(kp=2.0, kq=1.5, kdp=0.5, kdq=0.4)
    ctl = HoldGains(a, b, t_switch=50.0, dt_c=2.5)
    r = bc.simulate(SYS, MOTION, controller=ctl, t_end=80.0, backend=backend)
    before, after = r.t < 50.0, r.t >= 50.0
    for name in ("kp", "kq", "kdp", "kdq"):
        assert_array_equal(r.gains[name][before], getattr(a, name))
        assert_array_equal(r.gains[name][after], getattr(b, name))
    assert r.t[np.argmax(after)] == 50.0
    # the damping acts from t = 50 on: the mass's energy falls only then
    assert r.energy_parts["q"][-1] < r.energy_parts["q"][np.searchsorted(r.t, 50.0)]


def test_sampled_controller_sees_the_measured_signals():
    seen: list[bc.Measurement] = []

    @dataclass
    class Spy:
        dt_c: float = 10.0

        def update(self, m: bc.Measurement) -> bc.Gains:
            seen.append(m)
            return bc.Gains()

        def to_dict(self) -> dict[str, Any]:
            return {"kind": "spy"}

    r = bc.simulate(SYS, MOTION, controller=Spy(), t_end=80.0, sample_dt=0.5)
    assert [m.t for m in seen] == [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]
    for m in seen:
        i = int(np.argmin(np.abs(r.t - m.t)))
        assert r.t[i] == m.t
        got = [m.p, m.q, m.tip, m.s, m.sdot]
        assert_allclose(got, [r.p[i], r.q[i], r.tip[i], r.s[i], r.sdot[i]], rtol=1e-9, atol=1e-13)
        assert_allclose(m.under_cart, r.under_cart[i], rtol=1e-9, atol=1e-13)


def test_sampled_controller_with_unstable_gains_stops_with_a_message():
    bad = HoldGains(bc.Gains(), bc.Gains(kq=1e3), t_switch=10.0, dt_c=1.0)
    r = bc.simulate(SYS, MOTION, controller=bad, t_end=80.0)
    assert not r.complete
    assert "kq" in r.stats.message and "t = 10" in r.stats.message
    assert r.t[-1] <= 10.0 + 1e-12


def test_controller_registry_and_config_forms():
    import beamcart.control.response  # noqa: F401  (registers its kind: control.register_controller)

    assert set(CONTROLLERS) == {"constant", "internal_resonance", "response_tuned"}
    with pytest.raises(ValueError, match="already registered"):
        control.register_controller(type("Other", (), {"kind": "constant"}))
    for kind, cls in CONTROLLERS.items():
        ctl = cls()
        d = ctl.to_dict()
        assert d["kind"] == kind == cls.kind
        assert cls(**{k: v for k, v in d.items() if k != "kind"}) == ctl
    assert not is_sampled(bc.ConstantGains()) and is_sampled(HoldGains(bc.Gains(), bc.Gains()))
    nominal = bc.System(m=0.9)
    d = config_dict(bc.InternalResonanceController(model=nominal))
    assert d["model"] == nominal.to_dict()


# ------------------------------------------------------------------------ plant vs model


def _ir(**kw):
    return bc.InternalResonanceController(kdp=0.3, kdq=0.3, **kw)


def test_model_equal_to_plant_changes_nothing_to_the_last_digit():
    plant = bc.System(m=1.0)
    kw = dict(t_end=80.0)
    a = bc.simulate(plant, MOTION, controller=_ir(), **kw)
    b = bc.simulate(plant, MOTION, controller=_ir(model=plant), **kw)
    c = bc.simulate(plant, MOTION, controller=_ir(model=dataclasses.replace(plant)), **kw)
    for r in (b, c):
        assert_array_equal(r.y, a.y)
        assert_array_equal(r.gains["kp"], a.gains["kp"])
        assert r.config_sha256 == a.config_sha256


def test_stiffness_error_keeps_the_schedule_and_changes_the_response():
    nominal = bc.System(m=1.0)
    plant = dataclasses.replace(nominal, stiffness_scale=1.1)  # EI 10 % stiffer than modelled
    ctl = _ir(model=nominal)
    kw = dict(t_end=80.0)
    ref = bc.simulate(nominal, MOTION, controller=_ir(), **kw)
    r = bc.simulate(plant, MOTION, controller=ctl, **kw)
    # the controller designs from its model: the same gains
    assert_array_equal(r.gains["kp"], ref.gains["kp"])
    assert_array_equal(r.gains["kq"], ref.gains["kq"])
    # the plant answers differently: its first beam frequency is sqrt(1.1) higher
    assert np.max(np.abs(r.tip - ref.tip)) > 1e-3
    assert r.config_sha256 != ref.config_sha256
    # and a controller that knows the plant tunes to it (a different schedule)
    own = bc.simulate(plant, MOTION, controller=_ir(), **kw)
    assert np.max(np.abs(own.gains["kq"] - r.gains["kq"])) > 1e-3


def test_stiffness_scale_scales_the_bare_beam_frequencies():
    from beamcart.model.linear import frequencies

    base = bc.System(m=1e-9, omega_p=500.0, omega_q=400.0, n_modes=3)
    stiff = dataclasses.replace(base, stiffness_scale=1.21)
    w0 = np.sort(frequencies(base, 0.5, model="n_mode").omega)[:3]
    w1 = np.sort(frequencies(stiff, 0.5, model="n_mode").omega)[:3]
    assert_allclose(w1 / w0, 1.1, rtol=1e-7)  # sqrt(1.21); the 1e-9 mass shifts by ~1e-9


def test_a_failing_sampled_controller_keeps_the_run_so_far():
    @dataclass
    class Breaks:
        dt_c: float = 0.5
        ret: Any = "raise"

        def update(self, m: bc.Measurement) -> Any:
            if m.t >= 2.5:
                if self.ret == "raise":
                    raise RuntimeError("sensor lost")
                return self.ret
            return bc.Gains()

        def to_dict(self) -> dict[str, Any]:
            return {"kind": "breaks"}

    for ctl, words in ((Breaks(), "raised RuntimeError"), (Breaks(ret=None), "returned None")):
        r = bc.simulate(SYS, MOTION, controller=ctl, t_end=10.0)
        assert not r.complete and words in r.stats.message and "t = 2.5" in r.stats.message
        assert r.t[-1] == pytest.approx(2.5)

    class NoDict:
        dt_c = 1.0

        def update(self, m):
            return bc.Gains()

    with pytest.raises(ValueError, match="to_dict must be a method"):
        bc.simulate(SYS, MOTION, controller=NoDict(), t_end=1.0)


# ---------------------------------------------------------------- the fast sampled path (#12)


@dataclass
class RampGains:
    """A sampled-data controller whose gains change at every sample (a ramp in K_q, K_p)."""

    dt_c: float = 0.05

    def update(self, m: bc.Measurement) -> bc.Gains:
        return bc.Gains(kp=2.0 + 0.01 * m.t, kq=1.0 + 0.2 * m.tip, kdp=0.3, kdq=0.2)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "ramp", "dt_c": self.dt_c}


def _segment_per_call(method: str, t_end: float) -> tuple[np.ndarray, tuple[int, int, int]]:
    """The sampled run as it was done before the compiled generator: one rk_run per segment.

    Python measures (with NumPy), asks the controller, writes the gains into the kernel,
    restarts the derivative through Kernel.rhs and calls rk_run up to the sample instant.
    """
    from beamcart.model.kernel import frame
    from beamcart.solvers.loop import rk_run
    from beamcart.solvers.options import H_FLOOR_REL, Y_LIMIT, LoopOptions, LoopWork
    from beamcart.solvers.simulate import prepare
    from beamcart.solvers.tableaux import TABLEAUX

    ctl = RampGains()
    p = prepare(SYS, MOTION, bc.Initial(tip=0.1), t_end, ctl, method=method, rtol=1e-9)
    kern, run, n = p.kernel, p.run, p.kernel.n_modes
    tab = TABLEAUX[method].loop_arrays()
    opts = LoopOptions(1e-9, 1e-11, np.inf, H_FLOOR_REL * t_end, Y_LIMIT, 10**7)
    lw = LoopWork.for_tableau(tab, run.y.size)
    counters = np.array([1, 0, 0, 0, 10**9], dtype=np.int64)
    state, y, f = np.zeros(2), run.y, np.empty(run.y.size)
    for tb in p.ends:
        frame(state[0], y, kern.data, kern.work)
        ev, alpha = kern.work.ev, y[2 : 2 + n]
        m = bc.Measurement(
            float(state[0]), ev[0, 0], ev[1, 0], ev[2, 0], y[0], y[1], y[n + 2], y[n + 3],
            kern.data.tip @ alpha, kern.data.tip @ y[n + 4 :], kern.work.ph[0] @ alpha, y.copy(),
        )  # fmt: skip
        kern.data.gc[:, 0, :] = ctl.update(m).as_array()
        f[:] = kern.rhs(state[0], y)
        counters[2] += 1
        code = rk_run(tab, opts, kern.data, kern.work, lw, state, y, f, float(tb), np.inf,
                      run.t_out, run.y_out, counters, kern.exact)  # fmt: skip
        assert code == 1  # RUN_DONE
    return run.y_out, (int(counters[1]), int(counters[2]), int(counters[3]))


@pytest.mark.parametrize("method", ["DOP853", "RKF45"])
def test_fast_sampled_path_equals_one_rk_run_per_segment_bit_for_bit(method):
    # the compiled generator (integrate.rk_sampled) keeps the loop state between samples and
    # measures in compiled code: the same steps, the same arithmetic as one call per segment
    y_ref, counts = _segment_per_call(method, 20.0)
    r = bc.simulate(SYS, MOTION, bc.Initial(tip=0.1), 20.0, RampGains(), method=method, rtol=1e-9)
    assert r.complete
    assert (r.stats.steps, r.stats.rhs_evals, r.stats.rejected) == counts
    assert_array_equal(r.y, y_ref)
    assert r.stats.controller_updates == 400
    # the held gains are the controller's, changed exactly at the sample instants
    i = np.searchsorted(r.t, 10.0)
    assert r.t[i] == 10.0 and r.gains["kp"][i] == 2.0 + 0.01 * 10.0
    assert r.gains["kp"][i - 1] == 2.0 + 0.01 * (10.0 - 0.05)


def test_measurement_vector_layout_is_the_measurement_fields():
    from beamcart.model.kernel import MEASURE_FIELDS

    names = tuple(f.name for f in dataclasses.fields(bc.Measurement))
    assert names == (*MEASURE_FIELDS, "state")  # simulate builds Measurement(*vector, state)


def test_gains_fast_construction_validates_like_check_real():
    import math

    g = bc.Gains(kp=-0.0, kq=1.5, kdp=0.3, kdq=-0.0)
    assert math.copysign(1.0, g.kp) == 1.0 and math.copysign(1.0, g.kdq) == 1.0  # -0.0 -> 0.0
    assert bc.Gains(kp=np.float32(2.0), kq=3).kq == 3.0 and type(bc.Gains(kq=3).kq) is float
    for bad, match in ((np.nan, "finite"), (np.inf, "finite"), (2e8, "outside"),
                       (-2e8, "outside"), (True, "real number"), ("1", "real number")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            bc.Gains(kdq=bad)


def test_sampled_run_can_be_interrupted_and_keeps_its_samples():
    @dataclass
    class Interrupts:
        dt_c: float = 0.5

        def update(self, m: bc.Measurement) -> bc.Gains:
            if m.t >= 5.0:
                raise KeyboardInterrupt
            return bc.Gains()

        def to_dict(self) -> dict[str, Any]:
            return {"kind": "interrupts"}

    r = bc.simulate(SYS, MOTION, controller=Interrupts(), t_end=20.0, progress=True)
    assert not r.complete and "interrupted by the user at t = 5" in r.stats.message
    assert r.t[-1] == pytest.approx(5.0)
