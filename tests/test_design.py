"""beamcart.design: objectives, the optimiser, optimize_gains and `beamcart design` (issue #11)."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import trapezoid

import beamcart as bc
from beamcart.analysis import metrics
from beamcart.analysis.design import (
    THESIS_GAINS,
    check_constraints,
    check_design_bounds,
    evaluate,
    minimize,
    optimize_gains,
)
from beamcart.apps.cli import main

# ---------------------------------------------------------------------------- minimize


def _rosen(x):
    return (1 - x["a"]) ** 2 + 100 * (x["b"] - x["a"] ** 2) ** 2


@pytest.mark.parametrize("local", ["nelder-mead", "cobyqa"])
def test_minimize_finds_the_rosenbrock_minimum(local):
    # exact minimum (1, 1), value 0 (Rosenbrock 1960)
    r = minimize(_rosen, {"a": (-2, 2), "b": (-1, 3)}, grid=11, local=local, xatol=1e-10)
    assert r.x["a"] == pytest.approx(1.0, abs=1e-6)
    assert r.x["b"] == pytest.approx(1.0, abs=1e-6)
    assert r.fun < 1e-12 and r.success and r.feasible
    assert r.nfev == len(r.points) > 121
    assert r.global_best in [p for p, _ in r.points[:121]]


@pytest.mark.parametrize("local", ["nelder-mead", "cobyqa"])
def test_minimize_meets_an_active_constraint_at_its_kkt_point(local):
    # min (a-1)^2 + (b-1)^2 s.t. a + b <= 1: KKT point (1/2, 1/2), value 1/2, multiplier 1
    r = minimize(
        lambda x: (x["a"] - 1) ** 2 + (x["b"] - 1) ** 2,
        {"a": (-2, 2), "b": (-2, 2)},
        grid=11,
        local=local,
        constraints={"sum": lambda x: 1 - x["a"] - x["b"]},
        xatol=1e-10,
    )
    assert r.feasible
    assert r.x["a"] == pytest.approx(0.5, abs=1e-6) and r.x["b"] == pytest.approx(0.5, abs=1e-6)
    assert r.fun == pytest.approx(0.5, abs=1e-6)


def test_minimize_ranks_infeasible_grid_points_last_and_reports_infeasibility():
    # the constraint a >= 10 cannot be met in [0, 1]: least violation wins, flagged infeasible
    r = minimize(
        lambda x: x["a"],
        {"a": (0, 1)},
        grid=5,
        local=None,
        constraints={"c": lambda x: x["a"] - 10},
    )
    assert r.x["a"] == 1.0 and not r.feasible
    r = minimize(lambda x: x["a"], {"a": (0, 1)}, grid=5, local=None)
    assert r.x["a"] == 0.0 and r.feasible and r.message == "global stage only"


def test_minimize_sobol_sample_and_nan_handling():
    r = minimize(
        lambda x: math.nan if x["a"] < 0.2 else (x["a"] - 0.5) ** 2,
        {"a": (0, 1)},
        samples=16,
        local="nelder-mead",
        xatol=1e-9,
    )
    assert r.x["a"] == pytest.approx(0.5, abs=1e-6)
    assert len([p for p in r.points[:16]]) == 16


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"bounds": {"a": (1, 0)}}, "lower must be < the upper"),
        ({"bounds": {"a": (0, math.inf)}}, "upper"),
        ({"bounds": {}}, "non-empty"),
        ({"bounds": {"a": 3}}, "pair"),
        ({"grid": 1}, "grid"),
        ({"samples": 0}, "samples"),
        ({"local": "bfgs"}, "local"),
        ({"xatol": 0}, "xatol"),
    ],
)
def test_minimize_rejects_bad_settings(kw, match):
    args = {"bounds": {"a": (0, 1)}, **kw}
    with pytest.raises(ValueError, match=match):
        minimize(lambda x: x["a"], **args)


# ----------------------------------------------------------------------------- evaluate
@pytest.fixture(scope="module")
def short_run():
    system = bc.System(m=1.0, omega_p=12.0, omega_q=8.0)
    ctl = bc.ConstantGains(kp=5.0, kq=3.0, kdp=0.3, kdq=0.2)
    motion = bc.Trapezoid(t1=5, t2=10, t3=15)
    return bc.simulate(system, motion, bc.Initial(tip=0.1), 20.0, ctl, sample_dt=0.01)


def test_evaluate_defines_each_quantity_as_documented(short_run):
    r = short_run
    ev = evaluate(r, objective_time=10.0)
    e_beam = r.energy_parts_effective["beam"]
    assert ev["beam_energy"] == pytest.approx(trapezoid(e_beam, r.t), rel=1e-14)
    assert ev["stroke_p"] == pytest.approx(np.max(np.abs(r.p)))
    assert ev["stroke_q"] == pytest.approx(np.max(np.abs(r.q)))
    # actuator force m (K q - K_d q') with the constant gains of the run
    assert ev["force_q"] == pytest.approx(np.max(np.abs(1.0 * (3.0 * r.q - 0.2 * r.qdot))))
    assert ev["force_p"] == pytest.approx(np.max(np.abs(1.0 * (5.0 * r.p - 0.3 * r.pdot))))
    env = metrics.envelope(r.t, r.tip)
    assert ev["tip_envelope"] == env[np.argmin(np.abs(r.t - 10.0))]
    assert ev["complete"]
    # the tip has not settled within 20 time units: capped at t_end and flagged
    st = metrics.settling_time(r.t, r.tip)
    assert (ev["settling"], ev["settled"]) == ((20.0, False) if st is None else (st, True))
    assert math.isnan(evaluate(r, objective_time=50.0)["tip_envelope"])  # past the record


def test_beam_energy_is_the_kinetic_plus_strain_energy_of_the_beam(short_run):
    """Independent of Result's bookkeeping: orthonormal modes, E = |a'|^2/2 + sum k^4 a^2/2."""
    r = short_run
    k4 = bc.cantilever(r.system.n_modes).k ** 4
    a, ad = r.alpha, r.alphadot
    e = 0.5 * np.sum(ad**2, axis=1) + 0.5 * np.sum(k4 * a**2, axis=1)
    assert evaluate(r)["beam_energy"] == pytest.approx(trapezoid(e, r.t), rel=1e-10)


# --------------------------------------------------------------------------- checks
@pytest.mark.parametrize(
    ("bounds", "match"),
    [
        ({"kdp": (3, 0)}, "lower must be < the upper"),
        ({"kdp": (-1, 1)}, "within"),
        ({"kdx": (0, 1)}, "unknown design variable"),
        ({"detune_p": (-1.5, 0)}, "within"),
    ],
)
def test_design_bounds_are_checked(bounds, match):
    with pytest.raises(ValueError, match=match):
        check_design_bounds(bounds)


def test_detunings_need_the_internal_resonance_controller():
    with pytest.raises(ValueError, match="not a field of the controller"):
        check_design_bounds({"detune_p": (-0.1, 0.1)}, bc.ConstantGains())
    assert check_design_bounds(None) == {"kdp": (0.0, 3.0), "kdq": (0.0, 3.0)}


def test_constraints_are_checked():
    with pytest.raises(ValueError, match="unknown constraint"):
        check_constraints({"stroke": 0.1})
    with pytest.raises(ValueError, match="stroke_q"):
        check_constraints({"stroke_q": -0.1})
    assert check_constraints({"force_q": 2}) == {"force_q": 2.0}


def test_detuned_controller_scales_its_targets_and_keeps_old_config_hashes():
    system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    motion = bc.Trapezoid(t1=5, t2=10, t3=15)
    exact = bc.InternalResonanceController(kdp=0.3, kdq=0.3, grid_dt=1.0)
    det = bc.InternalResonanceController(
        kdp=0.3, kdq=0.3, grid_dt=1.0, detune_p=0.1, detune_q=-0.05
    )
    assert "detune_p" not in exact.to_dict() and det.to_dict()["detune_q"] == -0.05
    assert (
        bc.InternalResonanceController(**{k: v for k, v in det.to_dict().items() if k != "kind"})
        == det
    )
    t = np.arange(0.0, 14.5, 1.0)  # knots of the tuning grid (at t3 the rest value holds)
    cur = exact.targets(system, motion, t)
    b0, c0 = exact.schedule(system, motion, 20.0)
    b1, c1 = det.schedule(system, motion, 20.0)
    from beamcart.model.piecewise import pp_table

    k0 = pp_table(b0, c0, t)[0]
    k1 = pp_table(b1, c1, t)[0]
    # K = omega^2 - omega*^2  =>  omega*_detuned^2 = (1 + d)^2 omega*^2
    wp0, wq0 = np.sqrt(24.0**2 - k0[:, 0]), np.sqrt(20.0**2 - k0[:, 1])
    wp1, wq1 = np.sqrt(24.0**2 - k1[:, 0]), np.sqrt(20.0**2 - k1[:, 1])
    np.testing.assert_allclose(wp1 / wp0, 1.1, rtol=1e-12)
    np.testing.assert_allclose(wq1 / wq0, 0.95, rtol=1e-12)
    np.testing.assert_allclose(wq0, cur.omega_q, rtol=1e-12)  # spline through the targets
    with pytest.raises(ValueError, match="detune_p"):
        bc.InternalResonanceController(detune_p=1.0)


# ----------------------------------------------------------------------- optimize_gains
@pytest.fixture(scope="module")
def small_design():
    system = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    motion = bc.Trapezoid(t1=5.0, t2=10.0, t3=15.0)
    return optimize_gains(
        system,
        motion,
        bc.Initial(tip=0.1, p=1e-5, q=1e-5),
        controller=bc.InternalResonanceController(grid_dt=1.0),
        bounds={"kdp": (0.0, 2.0), "kdq": (0.0, 2.0)},
        grid=4,
        sample_dt=0.05,
        t_end=30.0,
    )


def test_optimum_is_no_worse_than_any_point_it_evaluated(small_design):
    d = small_design
    vals = [p["beam_energy"] for p in d.points if p["complete"] and p["stage"] != "reference"]
    assert d.value == min(vals) == d.at_optimum["beam_energy"]
    assert d.feasible and set(d.references) == set(THESIS_GAINS)
    assert sum(p["stage"] == "global" for p in d.points) == 16
    assert sum(p["stage"] == "local" for p in d.points) > 3
    # the optimum lies in the bounds and its record is the simulation of that design
    assert all(d.bounds[k][0] <= v <= d.bounds[k][1] for k, v in d.optimum.items())
    assert d.at_optimum["kdp"] == d.optimum["kdp"]


def test_gain_design_exports_and_plots(small_design, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import xarray as xr

    d = small_design
    ds = d.to_xarray()
    ds.to_netcdf(tmp_path / "l.nc", engine="h5netcdf")
    back = xr.open_dataset(tmp_path / "l.nc", engine="h5netcdf")
    assert back["landscape_beam_energy"].shape == (4, 4)
    assert back["beam_energy"].attrs["units"] and back.attrs["Conventions"] == "CF-1.8"
    assert json.loads(back.attrs["design"])["optimum"] == d.optimum
    assert d.plot().axes and d.pareto().axes
    json.dumps(d.to_dict(), allow_nan=True)


def test_pareto_front_is_non_dominated(small_design):
    d = small_design
    front = d.pareto_front("stroke_q")
    pts = [p for p in d.points if p["complete"]]
    for i in front:
        f = d.points[i]
        assert not any(
            p["stroke_q"] <= f["stroke_q"] and p["beam_energy"] < f["beam_energy"] for p in pts
        )


def test_stroke_limit_is_met_and_binds(small_design):
    d = small_design
    lim = 0.85 * d.at_optimum["stroke_q"]  # reachable: kdq = 2 gives 0.74 x
    c = optimize_gains(
        bc.System(m=1.0, omega_p=24.0, omega_q=20.0),
        bc.Trapezoid(t1=5.0, t2=10.0, t3=15.0),
        bc.Initial(tip=0.1, p=1e-5, q=1e-5),
        controller=bc.InternalResonanceController(grid_dt=1.0),
        bounds={"kdp": (0.0, 2.0), "kdq": (0.0, 2.0)},
        constraints={"stroke_q": lim},
        grid=4,
        sample_dt=0.05,
        t_end=30.0,
        references={},
    )
    assert c.feasible and c.at_optimum["stroke_q"] <= lim * (1 + 1e-8)
    assert c.value >= d.value  # a constraint cannot help
    feasible = [p for p in c.points if p["complete"] and p["stroke_q"] <= lim]
    assert c.value <= min(p["beam_energy"] for p in feasible)


@pytest.mark.slow
def test_set2_optimum_beats_the_thesis_gains_and_a_check_grid():
    """Set 2 along the traverse (reduced resolution; examples/design_set2.py runs 41 x 41)."""
    from pathlib import Path

    from beamcart.io.config import load_config

    cfg = load_config(Path(__file__).resolve().parents[1] / "examples" / "set2.toml")
    kw = dict(
        controller=cfg.bound_controller,
        bounds={"kdp": (0.0, 3.0), "kdq": (0.0, 3.0)},
        solver=bc.SolverOptions(t_end=400.0, sample_dt=0.05),
        workers=2,
    )
    d = optimize_gains(cfg.plant_system, cfg.motion, cfg.initial, grid=5, **kw)
    for ref in d.references.values():
        assert d.value < ref["beam_energy"]
    check = optimize_gains(
        cfg.plant_system, cfg.motion, cfg.initial, grid=11, local=None, references={}, **kw
    )
    best = min(p["beam_energy"] for p in check.points if p["complete"])
    assert best >= 0.99 * d.value


# ---------------------------------------------------------------------------------- CLI
CONFIG = """
[system]
m = 1.0
omega_p = 24.0
omega_q = 20.0
[motion]
kind = "trapezoid"
t1 = 5.0
t2 = 10.0
t3 = 15.0
[initial]
tip = 0.1
[controller]
kind = "internal_resonance"
grid_dt = 1.0
[solver]
t_end = 20.0
sample_dt = 0.05
"""


def test_design_cli_end_to_end(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "d"
    args = [
        "design",
        str(cfg),
        "--grid",
        "3",
        "--bounds",
        "kdp=0:1",
        "kdq=0:1",
        "--max-stroke-q",
        "1",
        "--executor",
        "serial",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "design.json",
        "landscape.nc",
        "landscape.png",
        "pareto.png",
    ]
    rec = json.loads((out / "design.json").read_text())
    assert rec["objective"] == "beam_energy" and len(rec["config_sha256"]) == 64
    assert rec["constraints"] == {"stroke_q": 1.0} and rec["feasible"]
    assert set(rec["optimum"]) == {"kdp", "kdq"}
    assert "optimum kdp" in capsys.readouterr().err
    # a user's file in the folder survives --force (only design's own names are replaced)
    (out / "notes.txt").write_text("mine")
    assert main([*args, "--force", "-q"]) == 2
    assert (out / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize(
    "extra",
    [
        ["--bounds", "kdp=3:0"],
        ["--bounds", "kdp=-1:1"],
        ["--bounds", "kdx=0:1"],
        ["--bounds", "kdp"],
        ["--bounds", "kdp=0:1", "kdp=0:2"],
        ["--max-stroke-q", "-1"],
        ["--grid", "1"],
        ["--objective-time", "nan"],
        ["--bounds", "detune_p=-2:0"],
    ],
)
def test_design_cli_bad_arguments_exit_2_and_write_nothing(tmp_path, capsys, extra):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "d"
    assert main(["design", str(cfg), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("beamcart: error:") and err.count("\n") == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


@pytest.mark.system
@pytest.mark.parametrize("executor", ["serial", "process"])
def test_sigint_stops_a_design_within_a_second_and_writes_nothing(tmp_path, executor):
    import os
    import signal
    import subprocess
    import sys
    import time

    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG.replace("t_end = 20.0", "t_end = 200.0"))
    out = tmp_path / "d"
    proc = subprocess.Popen(
        [sys.executable, "-m", "beamcart", "design", str(cfg), "--grid", "9",
         "--executor", executor, "--workers", "2", "--out", str(out), "-v"],
        env={**os.environ}, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()  # "design of ...": the work has started
    assert line.startswith("design of"), line
    time.sleep(2.0)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    import threading

    watchdog = threading.Timer(30.0, proc.kill)  # a hang fails the test instead of stalling it
    watchdog.start()
    lines = []
    for ln in proc.stderr:  # timestamp each line as it arrives
        lines.append((time.perf_counter() - t0, ln.rstrip("\n")))
    proc.wait(timeout=30)
    watchdog.cancel()
    exit_latency = time.perf_counter() - t0
    assert proc.returncode == 1, lines
    assert lines[-1][1] == "beamcart: interrupted (nothing was written)"
    assert not any("Traceback" in ln for _, ln in lines), "\n".join(ln for _, ln in lines)
    # the answer within a second (workers get STOP_GRACE_S = 0.5 s, then are terminated); the
    # interpreter's exit after it takes ~1 s more on a loaded 2-core machine
    assert lines[-1][0] < 1.0, lines
    assert exit_latency < 5.0
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_design_cli_takes_si_bounds_and_limits_with_a_physical_config(tmp_path):
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    out = tmp_path / "d"
    args = ["design", str(root / "examples" / "physical_steel_strip.toml"), "--grid", "2",
            "--local", "none", "--bounds", "kdp=0:10", "kdq=0:10", "--max-stroke-q", "0.05",
            "--executor", "serial", "--no-plot", "--out", str(out), "-q"]  # fmt: skip
    assert main(args) == 0
    rec = json.loads((out / "design.json").read_text())
    sc = rec["physical_units"]["scales"]
    mass = rec["physical_units"]["physical"]["mass"]
    # K_d [N s/m] -> K_d tau / m_cart (the [controller] conversion); stroke [m] -> / l
    assert rec["bounds"]["kdq"][1] == pytest.approx(10.0 * sc["time_s"] / mass, rel=1e-12)
    assert rec["constraints"]["stroke_q"] == pytest.approx(0.05 / sc["length_m"], rel=1e-12)
    assert rec["constraints_si"] == {"stroke_q_m": 0.05}
    assert rec["bounds_si"] == {"kdp": [0.0, 10.0], "kdq": [0.0, 10.0]}
    for k in ("kdp", "kdq"):
        assert rec["optimum_si"][k] == pytest.approx(
            rec["optimum"][k] * mass / sc["time_s"], rel=1e-12
        )
    assert rec["at_optimum_si"]["stroke_q_m"] == pytest.approx(
        rec["at_optimum"]["stroke_q"] * sc["length_m"], rel=1e-12
    )


def test_design_cli_refuses_an_objective_time_past_the_run(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "d"
    args = ["design", str(cfg), "--objective", "tip_envelope", "--out", str(out)]
    assert main([*args, "--objective-time", "50"]) == 2
    assert "past the end of the run (t_end = 20)" in capsys.readouterr().err
    assert main([*args, "--grid", "3", "--samples", "4"]) == 2
    assert "not both" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError, match="past the end"):
        optimize_gains(bc.System(), bc.Trapezoid(t1=5, t2=10, t3=15), objective_time=30.0,
                       t_end=20.0)  # fmt: skip


def test_design_json_is_strict_json_and_tip_envelope_defaults_into_the_run(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "d"
    args = ["design", str(cfg), "--grid", "2", "--local", "none", "--objective", "tip_envelope",
            "--executor", "serial", "--no-plot", "--out", str(out), "-q"]  # fmt: skip
    assert main(args) == 0

    def no_nan(x):
        raise AssertionError(f"non-JSON constant {x}")

    rec = json.loads((out / "design.json").read_text(), parse_constant=no_nan)
    assert rec["objective_time"] == 20.0  # 200 clipped to the run's end
    assert rec["settings"]["local"] is None and rec["settings"]["grid"] == 2


def test_design_whose_runs_all_fail_exits_1_and_writes_nothing(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    # accepted up front (estimate 9.7e3 < 10 x 990), and every corner of the grid needs more
    cfg.write_text(CONFIG + "max_steps = 990\n")
    out = tmp_path / "d"
    args = ["design", str(cfg), "--grid", "2", "--bounds", "kdp=0:0.5", "kdq=0:0.5",
            "--executor", "serial", "--out", str(out)]  # fmt: skip
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "no run of the design finished" in err and "stopped" in err
    assert not out.exists()


def test_infeasible_limits_exit_1_even_when_quiet(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "d"
    args = ["design", str(cfg), "--grid", "2", "--max-stroke-q", "1e-9", "--executor",
            "serial", "--no-plot", "--out", str(out), "-q"]  # fmt: skip
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith("beamcart: error: no design within the bounds meets the limits")
    rec = json.loads((out / "design.json").read_text())
    assert rec["feasible"] is False
    assert rec["evaluations"]["local"] <= 120  # the local budget: 60 runs per variable


def test_nan_constraint_counts_as_violated():
    r = minimize(lambda x: x["a"], {"a": (0, 1)}, grid=3, constraints={"c": lambda x: math.nan})
    assert not r.feasible
