"""Sweeps: grids, executors, resume after a kill (issue: fast path and sweeps)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from beamcart.cli import main
from beamcart.config import ConfigError
from beamcart.sweep import load_sweep, run_sweep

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
    assert set(["tip_env_50", "tip_settling", "q_max", "energy_ratio", "controller__kdp"]) <= set(
        t.data_vars
    )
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
        "beamcart.cli",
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
    assert not list(runs.glob("*.tmp"))  # atomic writes: no half-written run file counts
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
    from beamcart.config import load_config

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
