"""simulate_many: a batch of runs in one compiled call equals the runs one by one."""

import numpy as np
import pytest

import beamcart as bc
from beamcart.model.basis import cantilever


class _UserBasis:
    """The clamped-free modes seen as a user basis (the kernel tabulates it)."""

    def __init__(self, n):
        self.b = cantilever(n)
        self.n = n

    def eval(self, x, derivative=0):
        return self.b.eval(x, derivative)

    def stiffness(self):
        return self.b.stiffness()


def _cases():
    s2 = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    ini = bc.Initial(tip=0.1, p=1e-5, q=1e-5)
    short = bc.Trapezoid(t1=5.0, t2=15.0, t3=25.0)
    return [
        dict(system=s2, motion=short, initial=ini,
             controller=bc.InternalResonanceController(kdp=0.3, kdq=0.3)),
        dict(system=s2, motion=short, initial=ini,
             controller=bc.InternalResonanceController(kdp=0.05, kdq=0.5)),
        # lanes differ in n_modes, formulation, motion, t_end, gains and basis
        dict(system=bc.System(m=0.5, n_modes=3, formulation="thesis"), motion=short,
             t_end=20.0, controller=bc.ConstantGains(kdp=0.2, kdq=0.1)),
        dict(system=bc.System(m=0.3, omega_p=3.0, omega_q=2.0, n_modes=2),
             motion=bc.Stationary(0.7), t_end=12.0, basis=_UserBasis(2)),
    ]  # fmt: skip


@pytest.mark.parametrize("method", ["DOP853", "RKF45"])
def test_batch_equals_single_runs_bit_for_bit(method):
    """Each lane takes the steps of its own run: samples, counters and hash are identical."""
    cases = _cases()
    batch = bc.simulate_many(cases, method=method, rtol=1e-8, atol=1e-11, sample_dt=0.05)
    assert len(batch) == len(cases)
    for case, r in zip(cases, batch, strict=True):
        s = bc.simulate(**case, method=method, rtol=1e-8, atol=1e-11, sample_dt=0.05)
        assert r.stats.complete and s.stats.complete
        assert (r.stats.steps, r.stats.rhs_evals, r.stats.rejected) == (
            s.stats.steps, s.stats.rhs_evals, s.stats.rejected,
        )  # fmt: skip
        np.testing.assert_array_equal(r.t, s.t)
        np.testing.assert_array_equal(r.y, s.y)  # the same arithmetic: equal, not just close
        np.testing.assert_array_equal(r.diag, s.diag)
        assert r.config_sha256 == s.config_sha256
    # the lanes are different runs (the test is not comparing one run with itself)
    assert len({r.stats.steps for r in batch}) == len(batch)


def test_sampled_controllers_and_the_scipy_backend_run_one_by_one():
    class Hold:
        dt_c = 1.0

        def update(self, m):
            return bc.Gains(kdp=0.3, kdq=0.3)

        def to_dict(self):
            return {"kind": "hold"}

    sysm = bc.System(m=0.5, omega_p=3.0, omega_q=2.0)
    motion = bc.Trapezoid(t1=2.0, t2=4.0, t3=6.0)
    cases = [
        dict(system=sysm, motion=motion, controller=Hold()),
        dict(system=sysm, motion=motion, controller=bc.ConstantGains(kdp=0.3, kdq=0.3)),
    ]
    batch = bc.simulate_many(cases, rtol=1e-7)
    for case, r in zip(cases, batch, strict=True):
        s = bc.simulate(**case, rtol=1e-7)
        np.testing.assert_array_equal(r.y, s.y)
        assert r.stats.controller_updates == s.stats.controller_updates
    sc = bc.simulate_many(cases[1:], backend="scipy", rtol=1e-7)[0]
    ref = bc.simulate(**cases[1], backend="scipy", rtol=1e-7)
    np.testing.assert_array_equal(sc.y, ref.y)


def test_a_failing_lane_does_not_stop_the_others():
    """A lane that diverges stops with simulate()'s message; the other lanes finish."""
    ok = dict(system=bc.System(m=0.5, omega_p=3.0, omega_q=2.0), motion=bc.Stationary(0.5),
              t_end=20.0)  # fmt: skip
    bad = dict(ok, controller=bc.ConstantGains(kdp=-3.0, kdq=0.0))  # negative damping
    r_ok, r_bad = bc.simulate_many([ok, bad], rtol=1e-7)
    s_bad = bc.simulate(**bad, rtol=1e-7)
    assert r_ok.stats.complete
    assert not r_bad.stats.complete and r_bad.stats.message == s_bad.stats.message
    np.testing.assert_array_equal(r_bad.y, s_bad.y)


@pytest.mark.parametrize(
    ("cases", "match"),
    [
        ([42], "case 0 must be a mapping"),
        ([{"system": bc.System()}], "case 0 lacks 'motion'"),
        ([{"system": bc.System(), "motion": bc.Trapezoid(), "gains": 1}], "unknown key 'gains'"),
        ([{"system": bc.System(), "motion": bc.Trapezoid(), "t_end": -1.0}], "case 0: t_end"),
    ],
)
def test_bad_cases_are_refused_naming_the_case(cases, match):
    with pytest.raises(ValueError, match=match):
        bc.simulate_many(cases)
