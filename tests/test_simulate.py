"""simulate() and its Result (SYSTEM.md sec. 4, 6)."""

import dataclasses
import json

import numpy as np
import pytest
import xarray as xr
from numpy.testing import assert_allclose

import beamcart as bc


@pytest.fixture(scope="module")
def short_run():
    sysm = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    return bc.simulate(sysm, bc.Trapezoid(), bc.Initial(tip=0.1), t_end=20.0, sample_dt=0.05)


def test_result_signals(short_run):
    r = short_run
    assert r.complete and r.stats.message == "ok"
    assert r.t[0] == 0 and r.t[-1] == 20.0 and r.t.size == 401
    assert r.alpha.shape == (401, 4) and r.y.shape == (401, 12)
    # eq. (2.25): initial beam in mode 1 with tip deflection v_t0
    assert_allclose(r.tip[0], 0.1, rtol=1e-14)
    assert_allclose(r.alpha[0], [0.05, 0, 0, 0])
    assert (r.p[0], r.q[0]) == (1e-5, 1e-5)
    # tip = sum alpha_i phi_i(1) and under_cart = sum alpha_i phi_i(s)
    b = bc.cantilever(4)
    assert_allclose(r.tip, r.alpha @ b.values(1.0), atol=1e-14)
    assert_allclose(r.under_cart[::40], np.einsum("ti,ti->t", r.alpha[::40], b.values(r.s[::40])))
    assert_allclose(r.s, bc.Trapezoid().position(r.t))
    assert r.stats.steps > 0 and r.stats.rhs_evals > r.stats.steps


def test_xarray_and_netcdf_roundtrip(short_run, tmp_path):
    ds = short_run.to_xarray()
    assert set(["p", "q", "tip", "alpha", "energy", "s"]) <= set(ds.data_vars)
    assert json.loads(ds.attrs["config"])["system"]["m"] == 1.0
    path = short_run.to_netcdf(tmp_path / "r.nc")
    back = xr.open_dataset(path, engine="h5netcdf")
    assert_allclose(back["tip"].values, short_run.tip)
    assert back.attrs["beamcart_version"] == bc.__version__
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    back.close()


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"t_end": -1.0}, "t_end"),
        ({"rtol": 0.5}, "rtol"),
        ({"sample_dt": 0.0}, "sample_dt"),
        ({"sample_dt": 1e-9, "t_end": 100.0}, "at most"),
        ({"backend": "gpu"}, "backend"),
        ({"method": "Euler"}, "method"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_stpes": 10}, "unknown option 'max_stpes'"),
    ],
)
def test_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        bc.simulate(bc.System(), bc.Trapezoid(), bc.Initial(), **{"t_end": 10.0, **kw})


def test_profile_must_cover_run():
    t = np.linspace(0, 10, 11)
    moving = bc.Tabulated(t=tuple(t), s=tuple(0.05 * t), bc="not-a-knot")
    with pytest.raises(ValueError, match="runs past the end of the motion profile"):
        bc.simulate(bc.System(), moving, bc.Initial(), t_end=20.0)


def test_negative_effective_stiffness_rejected():
    with pytest.raises(ValueError, match=r"controller.kq = 100 makes the effective stiffness"):
        bc.simulate(
            bc.System(omega_q=8.0),
            bc.Stationary(0.5),
            controller=bc.ConstantGains(kq=100),
            t_end=1.0,
        )


@pytest.mark.parametrize("backend", ["fast", "scipy"])
def test_unstable_gain_stops_with_message_and_keeps_samples(backend):
    # strongly negative damping: the amplitude explodes; the run must stop, say when, keep data
    sysm = bc.System(m=1.0, omega_p=3.0, omega_q=2.0)
    r = bc.simulate(
        sysm,
        bc.Stationary(1.0),
        bc.Initial(tip=0.1, q=0.01),
        t_end=200.0,
        controller=bc.ConstantGains(kdq=-5.0),
        backend=backend,
    )
    assert not r.complete
    assert "t = " in r.stats.message
    assert 0 < r.t[-1] < 200.0
    assert np.all(np.isfinite(r.y))


def test_rk45_on_scipy_backend():
    r = bc.simulate(
        bc.System(), bc.Stationary(0.5), bc.Initial(), t_end=5.0, method="RK45", backend="scipy"
    )
    assert r.complete


def test_effective_energy_equals_passive_without_gains_and_tracks_gains():
    sysm = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    r = bc.simulate(sysm, bc.Stationary(0.6), bc.Initial(q=0.01), t_end=5.0, sample_dt=0.1)
    assert_allclose(r.energy_effective, r.energy, rtol=1e-14)
    g = bc.ConstantGains(kp=100.0, kq=40.0)
    r = bc.simulate(
        sysm, bc.Stationary(0.6), bc.Initial(q=0.01, p=0.02), t_end=5.0, controller=g, sample_dt=0.1
    )
    assert_allclose(r.gains["kq"], 40.0)
    expect = r.energy - 0.5 * (100.0 * r.p**2 + 40.0 * r.q**2)
    assert_allclose(r.energy_effective, expect, rtol=1e-12)
    # constant gains act as springs of stiffness omega^2 - K: effective energy is conserved
    assert np.ptp(r.energy_effective) / r.energy_effective[0] < 1e-6


def test_scipy_backend_failure_keeps_solver_message():
    """A SciPy step failure reports SciPy's own reason (it came from step()'s return value)."""
    from beamcart.solvers.backends import Progress, Run, run_scipy
    from beamcart.solvers.options import SolverOptions

    class Blowup:
        """A kernel stand-in whose right-hand side is non-finite from its 200th call on.

        Every retry of the step then fails too, so SciPy's own step() shrinks the step below
        its floor and reports failure (our guards between steps never see a small step).
        """

        def __init__(self, kernel):
            self.kernel = kernel
            self.n_modes = kernel.n_modes
            self.calls = 0

        def rhs(self, t, y):
            self.calls += 1
            return np.full(y.shape, np.nan) if self.calls > 200 else self.kernel.rhs(t, y)

    from beamcart.model.kernel import make_kernel

    system = bc.System()
    kern = make_kernel(system, bc.Stationary(0.5))
    y0 = bc.Initial().state(system)
    run = Run(Blowup(kern), y0, np.linspace(0.0, 2.0, 21))  # type: ignore[arg-type]
    opts = SolverOptions(backend="scipy", t_end=2.0)
    run_scipy(run, opts, np.array([2.0]), lambda: True, Progress(False, 2.0))
    assert run.message.startswith("step size collapsed")
    assert "spacing between numbers" in run.message  # SciPy's own words
    assert 0.0 < run.t < 2.0 and run.filled < 21


def test_scipy_final_rounding_remainder_is_not_a_collapse():
    """n = 16, max_step = 1e-4, t_end = 0.5: the last step is a rounding remainder (#10, 15a)."""
    r = bc.simulate(
        bc.System(n_modes=16),
        bc.Stationary(0.5),
        bc.Initial(tip=1e-3),
        t_end=0.5,
        backend="scipy",
        max_step=1e-4,
        sample_dt=0.01,
    )
    assert r.complete, r.stats.message
    assert r.t[-1] == 0.5 and r.t.size == 51


def test_netcdf_round_trip_gives_the_same_result(tmp_path):
    """Result.from_netcdf (beamcart.load) reads back what to_netcdf wrote (#10, item 17)."""
    import xarray as xr

    from beamcart.analysis import metrics

    r = bc.simulate(
        bc.System(),
        bc.Trapezoid(t1=5, t2=10, t3=15),
        controller=bc.InternalResonanceController(kdp=0.3, kdq=0.2),
    )
    path = r.to_netcdf(tmp_path / "r.nc")
    back = bc.load(path)
    np.testing.assert_array_equal(back.t, r.t)
    np.testing.assert_array_equal(back.y, r.y)
    np.testing.assert_array_equal(back.diag, r.diag)
    assert back.system == r.system and back.motion.to_dict() == r.motion.to_dict()
    assert back.stats == r.stats and back.options == r.options
    assert back.config_sha256 == r.config_sha256 and back.controller == r.controller
    assert metrics.summarize(back) == metrics.summarize(r)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert ds.attrs["Conventions"] == "CF-1.8"
        for v in (*ds.data_vars, "t"):
            assert ds[v].attrs.get("units") == "1" and ds[v].attrs.get("long_name"), v
        assert ds["tip"].encoding.get("zlib") or ds["tip"].encoding.get("compression")
    with pytest.raises(ValueError, match="cannot read"):
        bc.load(tmp_path / "missing.nc")


@pytest.mark.parametrize("backend", ["fast", "scipy"])
def test_a_singular_trial_stage_only_rejects_the_step(backend):
    """15-16 modes, m = 1, s = 0.9, tip 1e-3 used to stop at t = 0 blaming the slope (#10, 15a)."""
    r = bc.simulate(
        bc.System(m=1.0, n_modes=16), bc.Stationary(0.9), bc.Initial(tip=1e-3), t_end=2.0,
        backend=backend,
    )  # fmt: skip
    assert r.complete, r.stats.message
    assert r.t[-1] == 2.0


def test_a_sigint_whose_keyboardinterrupt_is_lost_still_stops_the_run():
    """A SIGINT is recorded before any handler runs, so the run stops even if the exception
    Python raises for it is swallowed (as inside library code during numba compilation)."""
    import os
    import signal
    import threading

    old = signal.signal(signal.SIGINT, lambda signum, frame: None)  # swallows the interrupt
    try:
        timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        r = bc.simulate(
            bc.System(m=1.0, omega_p=3.0, omega_q=1.7),
            bc.Stationary(s=0.8),
            bc.Initial(tip=0.1),
            20000.0,
            rtol=1e-12,
        )
        timer.join()
    finally:
        signal.signal(signal.SIGINT, old)
    assert not r.complete
    assert r.stats.message.startswith("interrupted by the user")
    assert 0.0 < r.t[-1] < 20000.0


@pytest.mark.parametrize(
    ("t_end", "dt", "size"), [(0.7, 0.1, 8), (0.3, 0.1, 4), (1.0, 0.25, 5), (0.65, 0.1, 8)]
)
def test_the_last_sample_is_t_end_whatever_the_rounding_of_t_end_over_sample_dt(t_end, dt, size):
    """0.7 / 0.1 = 6.999...: the samples are 0, dt, ... and t_end itself, never one short.

    (A tester found a complete run ending at 0.6: 7 x 0.1 = 0.70000000000000007 > t_end was
    never reached, so the last sample was silently dropped.)
    """
    r = bc.simulate(bc.System(m=1.0), bc.Stationary(s=0.5), bc.Initial(tip=0.1), t_end=t_end,
                    sample_dt=dt)  # fmt: skip
    assert r.complete and r.t[-1] == t_end and r.t.size == size
    assert np.all(np.diff(r.t)[:-1] == pytest.approx(dt, rel=1e-9)) and np.diff(r.t)[-1] > 0


def test_summary_of_a_supported_right_end_reports_the_midspan():
    # pinned-pinned: the tip does not move; the summary gives v(1/2, t) as the response plot
    from beamcart.model.params import Scales

    sysm = bc.System(m=0.1, n_modes=3, boundary="pinned-pinned", load="force", gravity=1.0)
    r = bc.simulate(sysm, bc.ConstantSpeed(T=2.0), bc.Initial(tip=0.0), sample_dt=0.01)
    s = r.summary()
    mid = r.deflection(0.5)
    assert s["midspan"] == {"max_abs": float(np.max(np.abs(mid))), "final": float(mid[-1])}
    assert s["midspan"]["max_abs"] > 1e3 * s["tip"]["max_abs"]  # the tip is a pin
    si = dataclasses.replace(r, scales=Scales(length=2.0, time=1.0, mass=1.0)).summary()["si"]
    assert si["midspan_m"]["max_abs"] == pytest.approx(2.0 * s["midspan"]["max_abs"], rel=1e-15)
    cantilever = bc.simulate(bc.System(), bc.Stationary(0.9), t_end=1.0).summary()
    assert "midspan" not in cantilever
