"""Outputs never lose data: kill -9 mid-write, Ctrl-C mid-run, failure mid-run (issue 6)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import xarray as xr

from beamcart.apps.cli import main

LONG = """
[system]
m = 1.0
omega_p = 3.0
omega_q = 1.7
[motion]
kind = "stationary"
s = 0.8
[initial]
tip = 0.1
[solver]
t_end = {t_end}
rtol = 1e-12
atol = 1e-15
sample_dt = 0.01
"""


def _cmd(cfg, out, *extra):
    return [sys.executable, "-m", "beamcart", "run", str(cfg), "--out", str(out), *extra]


def _check_complete_or_absent(out: Path) -> str:
    if not out.exists():
        return "absent"
    names = sorted(p.name for p in out.iterdir())
    assert names == ["response.nc", "response.png", "summary.json"], names
    json.loads((out / "summary.json").read_text())
    with xr.open_dataset(out / "response.nc", engine="h5netcdf") as ds:
        assert ds.sizes["t"] > 0
    return "complete"


@pytest.mark.system
def test_kill_9_at_any_moment_leaves_no_corrupt_output(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(LONG.format(t_end=300.0))
    seen = set()
    for delay in (0.3, 1.0, 1.8, 2.4, 3.0, 3.6, 4.5):
        out = tmp_path / f"out_{delay}"
        p = subprocess.Popen(_cmd(cfg, out, "-q"), stderr=subprocess.DEVNULL)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
        seen.add(_check_complete_or_absent(out))
    assert "absent" in seen  # some kills landed before the output was committed
    # the next run cleans up the temporary folders of the killed ones and succeeds
    out = tmp_path / "out_0.3"
    assert main(["run", str(cfg), "--out", str(out), "-q", "--force"]) == 0
    assert not list(tmp_path.glob(".out_0.3.tmp-*"))


def _default_sigint() -> None:
    """Give the child the terminal's SIGINT disposition.

    A test suite started in the background by a non-interactive shell (``make test-all &``)
    inherits SIGINT as *ignored*, and so would the command under test: Python then installs no
    handler and Ctrl-C could never reach it. A user's terminal has the default disposition.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.system
def test_ctrl_c_leaves_a_valid_partial_result(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(LONG.format(t_end=20000.0))  # far longer than we wait
    out = tmp_path / "out"
    p = subprocess.Popen(
        _cmd(cfg, out), stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint
    )
    line = p.stderr.readline()  # "running ..." is printed just before integrating
    assert line.startswith("running"), line
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 1, err
    assert "interrupted" in err
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] is False and "interrupted by the user" in s["solver"]["message"]
    with xr.open_dataset(out / "response.nc", engine="h5netcdf") as ds:
        assert ds.attrs["complete"] == 0
        assert 0 < float(ds["t"][-1]) < 20000.0


def test_failing_run_writes_marked_partial_result(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        LONG.format(t_end=200.0).replace(
            "[solver]", '[controller]\nkind = "constant"\nkdq = -5.0\n[solver]'
        )
    )
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "-q"]) == 1
    assert "stopped early" in capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] is False and "t = " in s["solver"]["message"]


@pytest.mark.parametrize("flag", ["--quiet", "--verbose"])
def test_quiet_and_verbose(tmp_path, capsys, flag):
    cfg = tmp_path / "c.toml"
    cfg.write_text(LONG.format(t_end=2.0))
    assert main(["run", str(cfg), "--out", str(tmp_path / "o"), flag, "--no-plot"]) == 0
    err = capsys.readouterr().err
    if flag == "--quiet":
        assert err == ""
    else:
        assert "wrote" in err and "sha256" in err


def test_outputs_record_version_config_and_hash(tmp_path):
    from beamcart import __version__

    cfg = tmp_path / "c.toml"
    cfg.write_text(LONG.format(t_end=2.0))
    out = tmp_path / "o"
    assert main(["run", str(cfg), "--out", str(out), "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    with xr.open_dataset(out / "response.nc", engine="h5netcdf") as ds:
        assert ds.attrs["beamcart_version"] == __version__
        assert ds.attrs["config_sha256"] == s["config_sha256"]
        assert json.loads(ds.attrs["config"]) == s["config"]
    from PIL import Image  # matplotlib depends on pillow

    info = Image.open(out / "response.png").info
    assert s["config_sha256"] in info["Description"] and __version__ in info["Software"]
    _ = os


@pytest.mark.system
def test_ctrl_c_answers_within_two_seconds_on_a_stiff_config(tmp_path):
    """A stiff run that is allowed (budget raised) still stops within 2 s of SIGINT (#10, 12)."""
    cfg = tmp_path / "stiff.toml"
    cfg.write_text(
        "[system]\nm = 1.0\nomega_q = 1e5\nn_modes = 8\n[solver]\nmax_steps = 1000000000\n"
    )
    out = tmp_path / "out"
    p = subprocess.Popen(
        _cmd(cfg, out, "--no-plot"),
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    line = p.stderr.readline()
    assert line.startswith("running"), line
    time.sleep(1.5)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=60)[1]
    latency = time.perf_counter() - t0
    assert p.returncode == 1, err
    assert "interrupted" in err
    assert latency < 2.0, f"{latency:.2f} s to stop (writing the partial result included)"
    assert json.loads((out / "summary.json").read_text())["complete"] is False
