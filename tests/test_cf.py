"""CF 1.8 and provenance of every NetCDF file beamcart writes (issue #23 item 6).

``tests/_cfcheck.py`` checks the CF 1.8 rules these files rely on (why not the ``cfchecker``
package: its docstring). It is tested here on files broken one rule at a time, then run on
``response.nc`` (nondimensional with points, and SI), ``slowflow.nc`` (at rest, a trapezoid
traverse whose slow-flow nodes repeat the motion's boundaries, and SI), ``landscape.nc``,
the sweep's ``table.nc`` and ``tuning.nc``: no errors, no warnings.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import h5netcdf
import h5py
import numpy as np
import pytest
from _cfcheck import check, unit_dimension

from beamcart.core import provenance
from beamcart.core.fileio import digest
from beamcart.io import jobs
from beamcart.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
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
AT_REST = (
    "[system]\nm = 1.0\nomega_p = 1.6157761520387126\nomega_q = 0.8845472994973476\n"
    "[motion]\nkind = 'stationary'\ns = 0.9\n[initial]\ntip = 0.001\np = 0.0\nq = 0.0\n"
    "[solver]\nt_end = 60.0\nsample_dt = 0.05\n"
)
GOOD_GLOBALS = {
    "Conventions": "CF-1.8",
    "title": "a test file",
    "history": "written by a test",
    "source": "numbers",
    "references": "none",
}


def _write(path: Path, globals_: dict, variables: dict) -> Path:
    """A NetCDF-4 file: ``variables`` maps name -> (dims, data, attrs)."""
    with h5netcdf.File(path, "w") as f:
        for dims, data, _ in variables.values():
            for d, n in zip(dims, np.shape(data), strict=True):
                if d not in f.dimensions:
                    f.dimensions[d] = n
        for name, (dims, data, attrs) in variables.items():
            if data.dtype.kind in "OU":
                v = f.create_variable(name, dims, dtype=h5py.string_dtype())
                v[...] = np.asarray(data, dtype=object)
            else:
                v = f.create_variable(name, dims, data=data)
            v.attrs.update(attrs)
        f.attrs.update(globals_)
    return path


def _good() -> tuple[dict, dict]:
    t = np.linspace(0.0, 1.0, 5)
    return dict(GOOD_GLOBALS), {
        "t": (("t",), t, {"long_name": "time", "units": "s", "standard_name": "time"}),
        "mode": (("mode",), np.arange(1, 3), {"long_name": "mode", "units": "1"}),
        "tip": (("t", "mode"), np.zeros((5, 2)), {"long_name": "tip", "units": "m"}),
        "label": (("mode",), np.array(["a", "b"], dtype=object), {"long_name": "label"}),
    }


def _broken(change):
    g, v = _good()
    change(g, v)
    return g, v


def _set(v, name, **attrs):
    dims, data, a = v[name]
    v[name] = (dims, data, {**a, **attrs})


def _drop(v, name, key):
    dims, data, a = v[name]
    v[name] = (dims, data, {k: x for k, x in a.items() if k != key})


BROKEN = {
    "no Conventions": (lambda g, v: g.pop("Conventions"), "error", "(2.6.1) global"),
    "Conventions CF-1.6": (lambda g, v: g.update(Conventions="CF-1.6"), "error", "(2.6.1)"),
    "no history": (lambda g, v: g.pop("history"), "error", "(2.6.2) global: no history"),
    "title a number": (lambda g, v: g.update(title=3), "error", "(2.6.2) global: title must"),
    "comment a number": (lambda g, v: g.update(comment=np.int64(1)), "error", "comment must"),
    "a units-less coordinate": (lambda g, v: _drop(v, "mode", "units"), "warning", "(3.1) mode"),
    "a units-less variable": (lambda g, v: _drop(v, "tip", "units"), "warning", "(3.1) tip"),
    "no long_name": (lambda g, v: _drop(v, "label", "long_name"), "warning", "(3) label"),
    "units tau": (lambda g, v: _set(v, "tip", units="tau"), "error", "(3.1) tip: units 'tau'"),
    "units l (the litre)": (lambda g, v: _set(v, "tip", units="l"), "error", "(3.1) tip"),
    "units E I / l^2": (lambda g, v: _set(v, "tip", units="E I / l^2"), "error", "(3.1) tip"),
    "units not a string": (lambda g, v: _set(v, "tip", units=1), "error", "(3) tip: units must"),
    "unknown standard_name": (
        lambda g, v: _set(v, "tip", standard_name="tip_deflection"),
        "error",
        "(3.3) tip: standard_name 'tip_deflection'",
    ),
    "time in metres": (lambda g, v: _set(v, "t", units="m"), "error", "(3.3) t: units 'm'"),
    "a coordinate not monotonic": (
        lambda g, v: v.update(t=(("t",), np.array([0.0, 1.0, 1.0, 2.0, 3.0]), v["t"][2])),
        "error",
        "(5) t: coordinate variable not strictly monotonic",
    ),
    "a coordinate with a gap": (
        lambda g, v: v.update(t=(("t",), np.array([0.0, 1.0, np.nan, 2.0, 3.0]), v["t"][2])),
        "error",
        "(5) t: a coordinate variable holds missing values",
    ),
    "a string coordinate": (
        lambda g, v: v.update(
            mode=(("mode",), np.array(["p", "q"], dtype=object), {"long_name": "mode"})
        ),
        "error",
        "(5) mode: a coordinate variable must be numeric",
    ),
    "_FillValue of another type": (
        lambda g, v: _set(v, "tip", _FillValue=np.float32(np.nan)),
        "error",
        "(2.5.1) tip: _FillValue of type float32",
    ),
    "a coordinates attribute naming nothing": (
        lambda g, v: _set(v, "tip", coordinates="time"),
        "error",
        "(5) tip: coordinates names 'time'",
    ),
    "a bad variable name": (
        lambda g, v: v.update(_tip=v.pop("tip")),
        "warning",
        "(2.3) _tip: variable name",
    ),
    "a half-precision float (not a CF type)": (
        lambda g, v: v.update(
            half=(("mode",), np.zeros(2, np.float16), {"long_name": "half", "units": "1"})
        ),
        "error",
        "(2.2) half: type float16",
    ),
}


def test_the_checker_passes_a_good_file_and_its_units_grammar(tmp_path):
    rep = check(_write(tmp_path / "good.nc", *_good()))
    assert rep.errors == [] and rep.warnings == [], rep
    for units, dim in [("1", (0, 0, 0)), ("N m", (1, 2, -2)), ("N s/m", (1, 0, -1)),
                       ("kg m-3", (1, -3, 0)), ("N m-1", (1, 0, -2)), ("m^2", (0, 2, 0)),
                       ("m.s-1", (0, 1, -1)), ("rad", (0, 0, 0)), ("Pa", (1, -1, -2))]:  # fmt: skip
        assert unit_dimension(units) == dim, units
    for bad in ["", "l", "tau", "1 / tau", "E I / l * tau", "/m", "m /", "rad per unit time"]:
        assert unit_dimension(bad) is None, bad


@pytest.mark.parametrize("case", list(BROKEN))
def test_the_checker_finds_each_broken_rule(tmp_path, case):
    change, severity, expected = BROKEN[case]
    rep = check(_write(tmp_path / "bad.nc", *_broken(change)))
    found = rep.errors if severity == "error" else rep.warnings
    assert any(expected in m for m in found), rep
    assert len(rep.errors) + len(rep.warnings) == 1, rep  # that rule alone


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """Every kind of NetCDF file the commands write, from small inputs."""
    d = tmp_path_factory.mktemp("cf")
    (d / "c.toml").write_text(CONFIG)
    (d / "rest.toml").write_text(AT_REST)
    (d / "s.toml").write_text(f'base = "{d / "c.toml"}"\n[grid]\n"controller.kdq" = [0.0, 0.2]\n')
    files = {}
    jobs.run(d / "c.toml", d / "run", at=[0.5], plot=False)
    files["response.nc"] = d / "run" / "response.nc"
    si = load_config(ROOT / "examples" / "physical_steel_strip.toml")
    short = dataclasses.replace(si, solver=dataclasses.replace(si.solver, t_end=2.0))
    jobs.run(short, d / "run_si", plot=False)
    files["response.nc (SI)"] = d / "run_si" / "response.nc"
    jobs.slowflow(d / "rest.toml", d / "sf", full=False, plot=False)
    files["slowflow.nc"] = d / "sf" / "slowflow.nc"
    jobs.slowflow(d / "c.toml", d / "sf_trap", full=False, plot=False)
    files["slowflow.nc (trapezoid)"] = d / "sf_trap" / "slowflow.nc"
    jobs.slowflow(ROOT / "examples" / "physical_steel_strip.toml", d / "sf_si", full=False,
                  plot=False)  # fmt: skip
    files["slowflow.nc (SI)"] = d / "sf_si" / "slowflow.nc"
    jobs.design(d / "c.toml", d / "des", grid=2, bounds={"kdp": (0.0, 1.0), "kdq": (0.0, 1.0)},
                local="none", executor="serial", plot=False)  # fmt: skip
    files["landscape.nc"] = d / "des" / "landscape.nc"
    jobs.sweep(d / "s.toml", d / "sw", executor="serial")
    files["table.nc"] = d / "sw" / "table.nc"
    jobs.tune(1.0, profile="trapezoid", dt=20.0, out=d / "tu")
    files["tuning.nc"] = d / "tu" / "tuning.nc"
    return files


@pytest.mark.parametrize(
    "name",
    ["response.nc", "response.nc (SI)", "slowflow.nc", "slowflow.nc (trapezoid)",
     "slowflow.nc (SI)", "landscape.nc", "table.nc", "tuning.nc"],
)  # fmt: skip
def test_every_netcdf_file_is_cf_with_no_error_and_no_warning(written, name):
    rep = check(written[name])
    assert rep.errors == [] and rep.warnings == [], rep


def test_response_nc_stores_the_config_once_and_proves_its_hash(written):
    with h5netcdf.File(written["response.nc"], "r") as f:
        a = dict(f.attrs)
    for key in ("Conventions", "title", "history", "source", "references"):
        assert a[key] == provenance.netcdf_attrs(title=a["title"])[key], key
    config = json.loads(a["config"])
    assert digest(config) == a["config_sha256"]  # the stored config is the one hashed
    # once: not also section by section, nor field by field ("solver" holds the statistics,
    # as in summary.json)
    sections = [k for k in a if k in (*config, "solver_options") and k != "solver"]
    assert sections == [] and not [k for k in a if k.startswith("system_")], sorted(a)
    assert "steps" in json.loads(a["solver"]) and "max_steps" not in json.loads(a["solver"])
    assert [k for k in a if "config" in k] == ["config_sha256", "config"]


def test_a_response_nc_of_the_earlier_layout_still_loads(written, tmp_path):
    """Files written before issue #23 kept each section in its own attribute: still readable."""
    import xarray as xr

    import beamcart as bc

    new = bc.load(written["response.nc"])
    with xr.open_dataset(written["response.nc"], engine="h5netcdf") as ds:
        old = ds.load()
    rec = json.loads(old.attrs["config"])
    for key in ("system", "motion", "initial", "controller"):
        old.attrs[key] = json.dumps(rec[key])
    old.attrs["solver_options"] = json.dumps(rec["solver"])
    old.attrs["config"] = json.dumps({"system": {"m": 1.0}})  # the CLI's config-file form
    old.to_netcdf(tmp_path / "old.nc", engine="h5netcdf")
    back = bc.load(tmp_path / "old.nc")
    assert back.config_sha256 == new.config_sha256 and back.system == new.system
    assert back.options == new.options and back.controller == new.controller
    np.testing.assert_array_equal(back.tip, new.tip)
