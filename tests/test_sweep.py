"""Sweeps: grids, executors, resume after a kill (issue: fast path and sweeps)."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from beamcart.apps.cli import main
from beamcart.io.config import ConfigError
from beamcart.io.sweep import load_sweep, run_sweep

SPEC = """
[base.system]
m = 1.0
[base.motion]
kind = "trapezoid"
t1 = 5.0
t2 = 10.0
t3 = 15.0
[base.controller]
kind = "constant"
[base.solver]
t_end = {t_end}
sample_dt = 0.05
[grid]
"controller.kdp" = {kdp}
"controller.kdq" = [0.0, 0.5]
"system.m" = [0.5, 1.0]
[sweep]
batch_size = 2
"""


def _spec(tmp_path, t_end=15.0, kdp="[0.0, 0.3]", name="s.toml"):
    p = tmp_path / name
    p.write_text(SPEC.format(t_end=t_end, kdp=kdp))
    return p


def _table(d):
    with xr.open_dataset(Path(d) / "table.nc", engine="h5netcdf") as ds:
        return ds.load()


def test_grid_and_serial_run(tmp_path):
    sw = load_sweep(_spec(tmp_path))
    assert len(sw.runs) == 8 and sw.input_names == ["controller.kdp", "controller.kdq", "system.m"]
    info = run_sweep(sw, tmp_path / "out", executor="serial")
    assert info["runs"] == 8 and info["ran"] == 8 and info["failed"] == 0
    t = _table(tmp_path / "out")
    assert t.sizes["run"] == 8
    assert set(
        ["tip_env_50", "tip_settling", "q_max", "vibration_energy_ratio", "controller__kdp"]
    ) <= set(t.data_vars)
    assert np.all(np.isfinite(t["tip_max"].values)) and bool(t["complete"].all())
    # a second call resumes: nothing to run
    again = run_sweep(sw, tmp_path / "out", executor="serial")
    assert again["ran"] == 0 and again["skipped"] == 8


@pytest.mark.system
def test_process_and_dask_executors_match_serial(tmp_path):
    sw = load_sweep(_spec(tmp_path))
    run_sweep(sw, tmp_path / "serial", executor="serial")
    run_sweep(sw, tmp_path / "proc", executor="process", workers=2)
    run_sweep(sw, tmp_path / "dask", executor="dask", workers=2)
    ref = _table(tmp_path / "serial")
    for d in ("proc", "dask"):
        xr.testing.assert_identical(_table(tmp_path / d), ref)


@pytest.mark.system
def test_resume_after_kill_gives_identical_table(tmp_path):
    # 32 runs of a longer traverse so the sweep is still running when we kill it
    spec = _spec(tmp_path, t_end=60.0, kdp="[0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]")
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "beamcart",
        "sweep",
        str(spec),
        "--out",
        str(out),
        "--executor",
        "serial",
        "-q",
    ]
    proc = subprocess.Popen(cmd, env={**os.environ})
    runs = out / "runs"
    deadline = time.time() + 120
    while time.time() < deadline:
        if runs.exists() and len(list(runs.glob("run_*.json"))) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_at_kill = len(list(runs.glob("run_*.json")))
    assert 3 <= done_at_kill < 32, done_at_kill  # really interrupted mid-sweep
    assert not (out / "table.nc").exists()
    # atomic writes: every run record there is whole; a kill during a write can leave only that
    # write's temporary (.run_<i>_<hash>.json.<8 chars>.tmp), which counts as no result
    for f in runs.glob("run_*.json"):
        json.loads(f.read_text())
    for f in runs.glob("*.tmp"):
        assert re.fullmatch(r"\.run_\d+_[0-9a-f]+\.json\.[a-z0-9_]{8}\.tmp", f.name), f.name
    assert main(["sweep", str(spec), "--out", str(out), "--executor", "serial", "-q"]) == 0
    ref_out = tmp_path / "clean"
    assert main(["sweep", str(spec), "--out", str(ref_out), "--executor", "serial", "-q"]) == 0
    xr.testing.assert_identical(_table(out), _table(ref_out))


def test_spec_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[grid]\n"system.mass" = [1.0]\n')
    with pytest.raises(ConfigError, match="unknown key 'mass'"):
        load_sweep(bad)
    bad.write_text('[grid]\n"system.m" = [1.0, -1.0]\n')
    with pytest.raises(ConfigError, match=r"run 1 \(system.m = -1.0\)"):
        load_sweep(bad)
    bad.write_text('[grid]\n"system.m" = []\n')
    with pytest.raises(ConfigError, match="non-empty list"):
        load_sweep(bad)
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2


def test_refuses_to_mix_different_sweeps(tmp_path):
    run_sweep(load_sweep(_spec(tmp_path)), tmp_path / "out", executor="serial")
    other = load_sweep(_spec(tmp_path, kdp="[0.9]", name="t.toml"))
    with pytest.raises(ValueError, match="holds a different sweep"):
        run_sweep(other, tmp_path / "out", executor="serial")


def test_shipped_sweep_example_validates():
    root = Path(__file__).resolve().parents[1]
    sw = load_sweep(root / "examples" / "sweep_gains.toml")
    assert len(sw.runs) == 36


def test_one_hash_for_run_sweep_record_and_result(tmp_path):
    """`beamcart run X`, a one-run sweep of X and the Result carry the same config hash."""
    import json

    import beamcart as bc
    from beamcart.io.config import load_config

    cfg_path = tmp_path / "x.toml"
    cfg_path.write_text(
        '[system]\nm = 0.7\n[plant]\nstiffness_scale = 1.05\n[motion]\nkind = "trapezoid"\n'
        't1 = 4.0\nt2 = 8.0\nt3 = 12.0\n[controller]\nkind = "internal_resonance"\nkdp = 0.2\n'
        "[solver]\nsample_dt = 0.05\n"
    )
    assert main(["run", str(cfg_path), "--out", str(tmp_path / "run"), "--no-plot", "-q"]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    with xr.open_dataset(tmp_path / "run" / "response.nc", engine="h5netcdf") as ds:
        nc_hash = ds.attrs["config_sha256"]
    spec = tmp_path / "one.toml"
    spec.write_text('base = "x.toml"\n[[runs]]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "sw"), "--executor", "serial"]) == 0
    (record,) = [json.loads(p.read_text()) for p in (tmp_path / "sw" / "runs").glob("*.json")]
    cfg = load_config(cfg_path)
    result = cfg.simulate()
    api = bc.simulate(
        cfg.plant_system,
        cfg.motion,
        cfg.initial,
        controller=bc.InternalResonanceController(kdp=0.2, model=cfg.system),
        sample_dt=0.05,
    )
    hashes = {
        summary["config_sha256"],
        nc_hash,
        record["config_sha256"],
        result.config_sha256,
        result.attrs()["config_sha256"],
        api.config_sha256,
        cfg.digest(),
    }
    assert len(hashes) == 1 and len(hashes.pop()) == 64


# ----------------------------------------------------------------------------------------------
# table files, SI sweeps, exit codes, interruption

SHORT = """
[base.system]
m = 1.0
[base.motion]
kind = "trapezoid"
t1 = 1.0
t2 = 2.0
t3 = 3.0
[base.solver]
t_end = {t_end}
sample_dt = 0.05
[grid]
"controller.kdp" = {kdp}
[sweep]
batch_size = {batch}
"""


def _short(tmp_path, kdp="[0.0, 0.1]", t_end=4.0, batch=1, name="short.toml", kdq=None):
    text = SHORT.format(t_end=t_end, kdp=kdp, batch=batch)
    if kdq is not None:
        text = text.replace("[sweep]", f'"controller.kdq" = {kdq}\n[sweep]')
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_round_trips_messages_with_commas_quotes_and_newlines(tmp_path, monkeypatch):
    import pandas as pd

    from beamcart.io.config import RunConfig

    nasty = 'solver said "no", then: a, b\nand a second line'
    orig = RunConfig.simulate

    def failing(self, progress=False):
        if self.controller.kdp > 0:
            raise RuntimeError(nasty)
        return orig(self, progress)

    monkeypatch.setattr(RunConfig, "simulate", failing)
    sw = load_sweep(_short(tmp_path, kdp="[0.0, 0.1, 0.2]"))
    info = run_sweep(sw, tmp_path / "out", executor="serial")
    assert info["failed"] == 2
    df = pd.read_csv(tmp_path / "out" / "table.csv")
    assert len(df) == 3 and list(df["run"]) == [0, 1, 2]
    assert list(df["controller.kdp"]) == [0.0, 0.1, 0.2]
    assert df["message"][0] == "ok"
    assert list(df["message"][1:]) == [f"RuntimeError: {nasty}"] * 2
    assert list(df["complete"]) == [True, False, False]
    assert np.isfinite(df["tip_max"][0]) and df["tip_max"][1:].isna().all()
    t = _table(tmp_path / "out")
    assert t["message"].values[1] == f"RuntimeError: {nasty}"


def test_all_missing_numbers_are_nan_not_false(tmp_path):
    import pandas as pd

    # runs of 4 time units: nothing settles, no envelope time (50, 100, ...) is reached
    run_sweep(load_sweep(_short(tmp_path)), tmp_path / "out", executor="serial")
    t = _table(tmp_path / "out")
    for name in ("p_settling", "q_settling", "tip_settling", "tip_env_50", "p_env_400"):
        assert t[name].dtype == np.float64, (name, t[name].dtype)
        assert np.all(np.isnan(t[name].values)), name
        assert np.isnan(t[name].encoding["_FillValue"]), name
    assert t["complete"].dtype == bool and bool(t["complete"].all())
    assert t["tip_max"].dtype == np.float64 and np.all(np.isfinite(t["tip_max"].values))
    with xr.open_dataset(tmp_path / "out" / "table.nc", engine="h5netcdf", decode_cf=False) as raw:
        assert np.isnan(raw["p_settling"].attrs["_FillValue"])
    df = pd.read_csv(tmp_path / "out" / "table.csv")
    assert df["p_settling"].isna().all() and df["complete"].dtype == bool


# the [physical] values of examples/physical_steel_strip.toml, shorter times (seconds)
SI_BASE = """
[physical]
length = 2.0
area = 2.5e-4
density = 7850.0
inertia = 5.208e-10
modulus = 2.1e11
mass = 3.925
k_p = 2000.0
k_q = 1500.0
n_modes = 4

[motion]
kind = "trapezoid"
t1 = 1.0
t2 = 2.0
t3 = 3.0

[initial]
tip = 0.05
p = 0.0
q = 0.0

[controller]
kind = "constant"
kdp = 5.0
kdq = 5.0

[solver]
t_end = 3.0
sample_dt = 0.005
"""


def _si_base(tmp_path):
    import tomllib

    folder = tmp_path / "cfg"
    folder.mkdir(exist_ok=True)
    (folder / "strip.toml").write_text(SI_BASE)
    return folder, tomllib.loads(SI_BASE)


def _with(base, **overrides):
    import copy

    cfg = copy.deepcopy(base)
    for path, v in overrides.items():
        section, key = path.split("__")
        cfg[section][key] = v
    return cfg


def test_si_sweep_overrides_are_in_si_units(tmp_path, monkeypatch):
    import json

    import pandas as pd

    from beamcart.io.config import load_config, parse_config

    folder, base = _si_base(tmp_path)
    spec = folder / "si.toml"
    spec.write_text(
        'base = "strip.toml"\n[grid]\n"controller.kdp" = [0.0, 20.0]\n"solver.t_end" = [2.0, 3.0]\n'
    )
    monkeypatch.chdir(tmp_path)  # a relative base is found from the spec's folder, not the cwd
    sw = load_sweep(Path("cfg") / "si.toml")
    assert sw.physical and sw.base == base  # the base as written, not converted
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--executor", "serial", "-q"]) == 0
    records = {}
    for p in (out / "runs").glob("run_*.json"):
        rec = json.loads(p.read_text())
        records[rec["index"]] = rec
    assert sorted(records) == [0, 1, 2, 3]
    t = _table(out)
    expected = [(0.0, 2.0), (0.0, 3.0), (20.0, 2.0), (20.0, 3.0)]
    for i, (kdp, t_end) in enumerate(expected):
        cfg = parse_config(_with(base, controller__kdp=kdp, solver__t_end=t_end))
        assert records[i]["config_sha256"] == cfg.digest()
        assert records[i]["config"] == json.loads(json.dumps(cfg.to_dict()))
        # the same hash as `beamcart run` on the SI file with the value written in it
        one = tmp_path / f"one_{i}.toml"
        one.write_text(
            SI_BASE.replace("kdp = 5.0", f"kdp = {kdp}").replace("t_end = 3.0", f"t_end = {t_end}")
        )
        assert load_config(one).digest() == cfg.digest()
        # the table: the values as written and their nondimensional equivalents
        assert t["controller__kdp"].values[i] == kdp and t["solver__t_end"].values[i] == t_end
        assert t["nondim__controller__kdp"].values[i] == cfg.controller.kdp
        assert t["nondim__solver__t_end"].values[i] == cfg.solver.t_end
    tau = parse_config(base).provenance["scales"]["time_s"]
    np.testing.assert_allclose(t["nondim__solver__t_end"].values, np.array([2, 3, 2, 3]) / tau)
    assert t["nondim__controller__kdp"].values[2] > 0  # 20 N s/m, not a nondimensional 20
    assert t["nondim__controller__kdp"].values[2] != 20.0
    df = pd.read_csv(out / "table.csv")
    assert list(df["controller.kdp"]) == [0.0, 0.0, 20.0, 20.0]
    assert list(df["nondim.solver.t_end"]) == list(t["nondim__solver__t_end"].values)


def test_si_sweep_over_physical_mass(tmp_path):
    import json

    from beamcart.io.config import parse_config

    folder, base = _si_base(tmp_path)
    spec = folder / "mass.toml"
    spec.write_text('base = "strip.toml"\n[grid]\n"physical.mass" = [3.925, 7.85]\n')
    info = run_sweep(load_sweep(spec), tmp_path / "out", executor="serial")
    assert info["failed"] == 0
    t = _table(tmp_path / "out")
    assert list(t["physical__mass"].values) == [3.925, 7.85]
    np.testing.assert_allclose(t["nondim__system__m"].values, [1.0, 2.0])
    # the SI gains are the same; their nondimensional values scale with 1 / mass
    np.testing.assert_allclose(
        t["nondim__controller__kdp"].values[0], 2 * t["nondim__controller__kdp"].values[1]
    )
    for p in (tmp_path / "out" / "runs").glob("*.json"):
        rec = json.loads(p.read_text())
        mass = [3.925, 7.85][rec["index"]]
        cfg = parse_config(_with(base, physical__mass=mass))
        assert rec["config_sha256"] == cfg.digest()
        assert rec["physical_units"]["physical"]["mass"] == mass


def test_sweep_keys_must_match_the_base_units(tmp_path, capsys):
    folder, _ = _si_base(tmp_path)
    si = folder / "bad_si.toml"
    si.write_text('base = "strip.toml"\n[grid]\n"system.m" = [0.5, 1.0]\n')
    with pytest.raises(ConfigError, match=r"sweep key 'system\.m'.*SI units.*physical\.") as e:
        load_sweep(si)
    assert "\n" not in str(e.value)
    nd = _short(tmp_path).read_text().replace('"controller.kdp"', '"physical.mass"')
    (tmp_path / "bad_nd.toml").write_text(nd)
    with pytest.raises(ConfigError, match=r"sweep key 'physical\.mass'.*no \[physical\]"):
        load_sweep(tmp_path / "bad_nd.toml")


@pytest.mark.parametrize(
    "spec, message",
    [
        ('base = "strip.toml"\n[grid]\n"system.m" = [0.5]\n', "sweep key 'system.m'"),
        ('base = "missing.toml"\n[grid]\n"controller.kdp" = [0.5]\n', "cannot read"),
        ('base = "broken.toml"\n[grid]\n"controller.kdp" = [0.5]\n', "malformed TOML"),
        ('[grid]\n"physical.mass" = [1.0]\n', "sweep key 'physical.mass'"),
        ('sweep = 3\n[grid]\n"controller.kdp" = [0.5]\n', "[sweep] must be a table"),
    ],
)
def test_bad_sweep_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, spec, message):
    folder, _ = _si_base(tmp_path)
    (folder / "broken.toml").write_text("[physical\nlength = 2.0\n")
    path = folder / "spec.toml"
    path.write_text(spec)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--executor", "serial"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("beamcart: error: ") and err.count("\n") == 1, err
    assert message in err and "Traceback" not in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg"]


def test_incomplete_runs_exit_1(tmp_path, capsys):
    # a strongly negative damping gain diverges: that run is recorded as incomplete
    spec = _short(tmp_path, kdp="[0.0, -50.0]", t_end=15.0)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--executor", "serial"]) == 1
    err = capsys.readouterr().err
    assert "beamcart: 1 of 2 runs did not complete" in err
    t = _table(tmp_path / "out")
    assert list(t["complete"].values) == [True, False]
    assert "diverged" in str(t["message"].values[1])


def _interrupt_on_call(monkeypatch, n):
    """Make the n-th simulate() receive a Ctrl-C, which it survives as simulate() does."""
    from beamcart.io.config import RunConfig

    orig = RunConfig.simulate
    calls = []

    def sim(self, progress=False):
        calls.append(1)
        if len(calls) == n:
            try:
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                pass  # simulate() ends the integration there and marks the result incomplete
        return orig(self, progress)

    monkeypatch.setattr(RunConfig, "simulate", sim)


def test_serial_interrupt_records_no_interrupted_run_and_exits_1(tmp_path, capsys, monkeypatch):
    import json

    spec = _short(tmp_path, kdp="[0.0, 0.1, 0.2, 0.3, 0.4, 0.5]")
    out = tmp_path / "out"
    _interrupt_on_call(monkeypatch, 4)
    assert main(["sweep", str(spec), "--out", str(out), "--executor", "serial", "-q"]) == 1
    err = capsys.readouterr().err
    assert err == (
        "beamcart: interrupted (3 of 6 runs done; run the same command again to resume)\n"
    )
    recs = [json.loads(p.read_text()) for p in (out / "runs").glob("run_*.json")]
    assert sorted(r["index"] for r in recs) == [0, 1, 2]
    assert all(r["row"]["complete"] for r in recs)
    assert not (out / "table.nc").exists() and not list(out.rglob("*.tmp"))
    monkeypatch.undo()
    info = run_sweep(load_sweep(spec), out, executor="serial")
    assert info["skipped"] == 3 and info["ran"] == 3 and info["failed"] == 0


def test_interrupt_with_force_keeps_the_old_folder(tmp_path, capsys, monkeypatch):
    spec = _short(tmp_path, kdp="[0.0, 0.1, 0.2]")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--executor", "serial", "-q"]) == 0
    before = sorted(p.name for p in out.rglob("*"))
    _interrupt_on_call(monkeypatch, 2)
    cmd = ["sweep", str(spec), "--out", str(out), "--executor", "serial", "-q", "--force"]
    assert main(cmd) == 1
    err = capsys.readouterr().err
    assert err.startswith("beamcart: interrupted (1 of 3 runs done; nothing replaced")
    assert err.count("\n") == 1
    assert sorted(p.name for p in out.rglob("*")) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "short.toml"]


@pytest.mark.system
def test_sigint_to_a_process_sweep_exits_1_quietly_and_resumes(tmp_path, capsys):
    import json

    # 64 runs of 40 time units (~0.1 s each), one per task: SIGINT lands while runs are in flight
    grid = "[0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]"
    spec = _short(tmp_path, kdp=grid, kdq=grid, t_end=40.0)
    out = tmp_path / "out"
    args = ["sweep", str(spec), "--out", str(out), "--executor", "process", "--workers", "2"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "beamcart", *args, "-q"],
        env={**os.environ},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    runs = out / "runs"
    deadline = time.time() + 20
    while time.time() < deadline and proc.poll() is None:
        if runs.exists() and len(list(runs.glob("run_*.json"))) >= 2:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=20)
    files = list(runs.glob("run_*.json"))
    n = len(files)
    assert proc.returncode == 1, stderr
    assert stderr == (
        f"beamcart: interrupted ({n} of 64 runs done; run the same command again to resume)\n"
    )
    assert stdout == ""
    assert 2 <= n < 64
    recs = [json.loads(p.read_text()) for p in files]
    assert all(r["row"]["complete"] and r["row"]["message"] == "ok" for r in recs)
    assert not (out / "table.nc").exists() and not list(out.rglob("*.tmp"))
    # the same command again resumes: only the missing runs are run
    assert main([*args]) == 0
    err = capsys.readouterr().err
    assert f"64 runs, {n} already done, {64 - n} to run" in err
    t = _table(out)
    assert t.sizes["run"] == 64 and bool(t["complete"].all())


def test_unreachable_scheduler_is_refused_quickly_and_writes_nothing(tmp_path, capsys):
    spec = _spec(tmp_path)
    out = tmp_path / "o"
    t0 = time.perf_counter()
    rc = main(["sweep", str(spec), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1",
               "--scheduler-timeout", "2"])  # fmt: skip
    assert rc == 2 and time.perf_counter() - t0 < 10
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in err and err.count("\n") == 1
    assert not out.exists()
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", "nonsense"]) == 2
    assert "must look like tcp://host:port" in capsys.readouterr().err


def test_damaged_run_records_are_run_again_and_bad_state_is_one_line(tmp_path, capsys):
    spec = _spec(tmp_path)
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--executor", "serial", "-q"]) == 0
    table = (out / "table.csv").read_text()
    recs = sorted((out / "runs").glob("*.json"))
    recs[0].write_text("{}")
    recs[1].write_text("garbage")
    assert main(["sweep", str(spec), "--out", str(out), "--executor", "serial"]) == 0
    assert "2 to run" in capsys.readouterr().err
    assert (out / "table.csv").read_text() == table
    (out / "sweep.json").write_text('{"sha256": 5}')
    assert main(["sweep", str(spec), "--out", str(out), "--executor", "serial"]) == 2
    assert "not a readable beamcart sweep record" in capsys.readouterr().err
    empty = tmp_path / "e.toml"
    empty.write_text("runs = []\n[base.system]\nm = 1.0\n")
    assert main(["sweep", str(empty), "--out", str(tmp_path / "e"), "--executor", "serial"]) == 2
    assert "is empty" in capsys.readouterr().err
