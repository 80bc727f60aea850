"""Beam signals at points from the config and the CLI ([outputs], ``beamcart run --at``)."""

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from numpy.testing import assert_allclose

from beamcart.apps.cli import main
from beamcart.io.config import ConfigError, load_config, parse_config
from beamcart.solvers.result import Outputs

ROOT = Path(__file__).resolve().parents[1]


def _benchmarks():
    spec = importlib.util.spec_from_file_location(
        "benchmarks_ex", ROOT / "examples" / "benchmarks.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["benchmarks_ex"] = mod
    spec.loader.exec_module(mod)
    return mod


ALPHA = 0.5  # Fryba's speed parameter c / (2 f_1 L); f_1 = pi / 2 nondimensionally, so c = pi a
BRIDGE = f"""
[system]
boundary = "pinned-pinned"
load = "force"
m = 1.0
gravity = 1.0
self_weight = false
n_modes = 16

[motion]
kind = "constant_speed"
T = {1.0 / (ALPHA * math.pi)!r}

[initial]
tip = 0.0
p = 0.0
q = 0.0
at = 0.5

[solver]
sample_dt = {1.0 / (ALPHA * math.pi) / 4000!r}
rtol = 1e-10
atol = 1e-13

[outputs]
x = [0.5, 0.0]
quantities = ["deflection", "moment"]
"""

# the Biggs bridge as a moving force (docs/benchmarks.md section 3), written in SI
SI_BRIDGE = """
[physical]
length = 25.0
area = 1.0
density = 2303.0
inertia = 2.9
modulus = 2.87e9
mass = 5750.0
k_p = 1595e3
k_q = 1595e3
gravity = 9.81
boundary = "pinned-pinned"
load = "force"
n_modes = 8

[motion]
kind = "constant_speed"
T = 0.9

[initial]
tip = 0.0
p = 0.0
q = 0.0
at = 0.5
static = true

[solver]
t_end = 0.9
sample_dt = 0.0009

[outputs]
x = [12.5, 6.25]
quantities = ["deflection", "slope", "moment", "shear"]
"""


def _parse(text):
    import tomllib

    return parse_config(tomllib.loads(text))


def test_outputs_section_is_validated_with_one_line_messages():
    cfg = _parse(BRIDGE)
    assert cfg.outputs == Outputs(x=(0.5, 0.0), quantities=("deflection", "moment"))
    assert cfg.to_dict()["outputs"] == {"x": [0.5, 0.0], "quantities": ["deflection", "moment"]}
    # points do not change the run: the hash is that of the same run without them
    assert cfg.digest() == _parse(BRIDGE.split("[outputs]")[0]).digest()
    bad = {
        "x = [0.5, 1.5]": r"\[outputs\] x = 1.5 is outside the allowed range \[0, 1\]",
        "x = [0.5, 0.5]": r"\[outputs\] x = \[0.5, 0.5\] lists a point twice",
        'x = "0.5"': r"\[outputs\] x = '0.5' must be a list of positions",
        'x = [0.5]\nquantities = ["torque"]': r"'torque' is not one of deflection, slope",
        "x = [0.5]\nquantities = []": "must name at least one quantity",
        "x = [0.5]\nat = 1": r"\[outputs\] unknown key 'at'",
        'quantities = ["moment"]': r"\[outputs\] quantities are given but no points x",
    }
    head = BRIDGE.split("[outputs]")[0] + "[outputs]\n"
    for body, match in bad.items():
        with pytest.raises(ConfigError, match=match):
            _parse(head + body)
    si_head = SI_BRIDGE.split("[outputs]")[0] + "[outputs]\n"
    with pytest.raises(ConfigError, match=r"x = 30.0 m is not on the beam \[0, 25\] m"):
        _parse(si_head + "x = [12.5, 30.0]")


def test_midspan_amplification_in_the_summary_matches_fryba(tmp_path):
    """The summary's DAF at midspan is Fryba's closed-form one (eq. 1.22, as benchmarks.md)."""
    bm = _benchmarks()
    path = tmp_path / "bridge.toml"
    path.write_text(BRIDGE)
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-plot", "-q", "--at", "0.25"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    pts = summary["points"]
    assert pts["x"] == [0.5, 0.0, 0.25]
    d = pts["deflection"]
    # static reference P L^3 / (48 E I) = 1/48: 16 sine modes miss (96/pi^4) sum_{j>16} j^-4
    # ~ 4e-5 of it (benchmarks.md, section 1)
    assert abs(d["static_max_abs"][0] * 48.0 - 1.0) < 5e-5
    assert d["static_max_abs"][1] == 0.0 and d["daf"][1] is None  # at the support
    # at x = L/4, by Maxwell's reciprocity the largest over the load positions is the largest
    # deflection of the beam under a load at b = L/4, P b (L^2 - b^2)^1.5 / (9 sqrt(3) L E I)
    # (Roark, Table 8.1 case 1e)
    ref = 0.25 * (1 - 0.25**2) ** 1.5 / (9 * math.sqrt(3))
    assert abs(d["static_max_abs"][2] / ref - 1.0) < 5e-5
    daf, t_rel = bm.fryba_daf(ALPHA)
    assert abs(d["daf"][0] - daf) < 1e-4  # the tolerance on the amplification
    T = 1.0 / (ALPHA * math.pi)
    assert abs(d["t_max"][0] / T - t_rel) < 2e-3  # within a few samples of the series' peak
    assert pts["moment"]["max_abs"][1] == 0.0  # no moment at a pinned support
    ds = xr.open_dataset(out / "response.nc", engine="h5netcdf")
    assert list(ds["x"].values) == [0.5, 0.0, 0.25]
    for name in ("deflection", "moment"):
        assert ds[name].dims == ("t", "x")
        assert ds[name].attrs["units"] == "1" and ds[name].attrs["long_name"]
    assert "slope" not in ds
    assert abs(float(np.max(-ds["deflection"].sel(x=0.5))) * 48.0 - daf) < 1e-4
    ds.close()


def test_si_config_gives_points_in_metres_and_writes_si_signals(tmp_path):
    path = tmp_path / "si.toml"
    path.write_text(SI_BRIDGE)
    cfg = load_config(path)
    assert_allclose(cfg.outputs.x, [0.5, 0.25])
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-plot", "-q", "--at", "20"]) == 0
    assert main(["run", str(path), "--out", str(out), "--force", "-q", "--at", "26"]) == 2
    r = cfg.simulate()
    sc = r.scales
    assert sc is not None
    ds = xr.open_dataset(out / "response.nc", engine="h5netcdf")
    assert_allclose(ds["x"].values, [12.5, 6.25, 20.0])
    assert ds["x"].attrs["units"] == "m"
    units = {q: ds[q].attrs["units"] for q in ("deflection", "slope", "moment", "shear")}
    assert units == {"deflection": "m", "slope": "rad", "moment": "N m", "shear": "N"}
    # the signals are on nondimensional t; the auxiliary coordinate `time` gives seconds
    assert ds["time"].dims == ("t",) and ds["time"].attrs["units"] == "s"
    assert_allclose(ds["time"].values, ds["t"].values * ds.attrs["scale_time_s"], rtol=1e-15)
    ei = 2.87e9 * 2.9
    assert_allclose(ds["deflection"].values[:, 0], r.deflection(0.5) * 25.0, rtol=1e-12)
    assert_allclose(ds["moment"].values[:, 1], r.moment(0.25) * ei / 25.0, rtol=1e-9)
    assert_allclose(ds["shear"].values[:, 1], r.shear(0.25) * ei / 25.0**2, rtol=1e-9)
    ds.close()
    si = json.loads((out / "summary.json").read_text())["si"]["points"]
    assert_allclose(si["x_m"], [12.5, 6.25, 20.0])
    # the load P = 5750 kg * 9.81 m/s^2 at midspan, P L^3 / (48 E I), and the beam's own
    # weight (self_weight is on), 5 mu g L^4 / (384 E I) (Roark Table 8.1 cases 1e, 2e); 8 sine
    # modes miss < 3e-4 of the point load's part and far less of the distributed one's
    v0 = 5750 * 9.81 * 25.0**3 / (48 * ei) + 5 * 2303 * 9.81 * 25.0**4 / (384 * ei)
    assert abs(si["deflection_m"]["static_max_abs"][0] / v0 - 1.0) < 1e-4
    # started from the static sag with the load at x = 0: a light load crossing at
    # alpha = 25 / 0.9 / (2 f_1 25) = 0.28 amplifies the total deflection a little
    assert 1.0 < si["deflection_m"]["daf"][0] < 1.2
    assert abs(si["deflection_m"]["t_max_s"][0] - 0.9 * 0.5) < 0.9 * 0.2  # near midpassage


LIFT_OFF = """
[system]
load = "rigid_mass"
m = 1e-4
gravity = 1.0
n_modes = 16

[motion]
kind = "constant_speed"
s0 = 0.9
s1 = 0.0
T = 0.45

[initial]
tip = 0.0
p = 0.0
q = 0.0
static = true

[solver]
sample_dt = 1e-3
rtol = 1e-11
atol = 1e-14
on_separation = "stop"
"""


def test_run_stops_at_lift_off_from_the_config(tmp_path, capsys):
    """[solver] on_separation = "stop" through `beamcart run` (the case of test_loads.py).

    The run ends at the first sample past the lift-off (hand calculation t* = 0.30355), is
    written, marked incomplete with the reason, and exits with status 1 (stopped early).
    """
    path = tmp_path / "lift.toml"
    path.write_text(LIFT_OFF)
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-plot", "-q"]) == 1
    assert "lift off the beam at t = 0.3034" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert summary["config"]["solver"]["on_separation"] == "stop"
    ((t0, t1),) = summary["separations"]
    assert abs(t0 - (0.9 - (1 - 1 / math.sqrt(2))) / 2) < 3.5e-4  # as in test_loads.py
    assert 0 < t1 - t0 <= 1e-3 and t1 == summary["t_final"]
    ds = xr.open_dataset(out / "response.nc", engine="h5netcdf")
    assert float(ds["t"][-1]) == t1 and ds.attrs["complete"] == 0
    ds.close()
    with pytest.raises(ConfigError, match=r"\[solver\] on_separation = 'raise' is not one of"):
        _parse(LIFT_OFF.replace('"stop"', '"raise"'))


def test_run_prints_a_lift_off_warning_as_a_cli_message(tmp_path, capsys):
    """[solver] on_separation = "warn": the CLI prints ``beamcart: warning: ...``, not Python's
    ``file:line: RuntimeWarning`` with the source line, and the run completes (status 0)."""
    path = tmp_path / "lift.toml"
    path.write_text(LIFT_OFF.replace('"stop"', '"warn"'))
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--no-plot", "-q"]) == 0
    err = capsys.readouterr().err
    assert "beamcart: warning: the contact force is negative" in err
    assert "RuntimeWarning" not in err and ".py:" not in err
