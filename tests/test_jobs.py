"""The commands as library functions (issue #22): a script gets exactly what the CLI writes.

``beamcart.io.jobs`` holds one function per command; the CLI's handlers only parse, call it and
print. These tests call the functions directly and compare what they write with what the CLI
writes for the same inputs (the same files, the same JSON and NetCDF content apart from
timings), and check that the handlers hold no library logic (each is a few dozen lines).
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from beamcart.apps.cli import main
from beamcart.core import provenance
from beamcart.core.fileio import OutputError
from beamcart.io import jobs
from beamcart.io.config import design_from_si, design_si_record, load_config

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
SLOW = (
    "[system]\nm = 1.0\nomega_p = 1.6157761520387126\nomega_q = 0.8845472994973476\n"
    "[motion]\nkind = 'stationary'\ns = 0.9\n[initial]\ntip = 0.001\np = 0.0\nq = 0.0\n"
    "[solver]\nt_end = 60.0\nsample_dt = 0.05\n"
)
#: Entries that hold wall-clock times (they differ between two runs of anything; also every
#: ``*_time`` of the solver's statistics)
TIMINGS = {"wall_time_s", "timings", "timings_s", "pid"}

#: The longest a command handler of apps/cli.py may be (lines). Before the library functions
#: of issue #22 they were up to 144 (design), 135 (slowflow), 86 (run), 74 (tune, sweep).
MAX_HANDLER_LINES = 40


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items() if k not in TIMINGS and not k.endswith("_time")}
    if isinstance(o, list):
        return [_clean(v) for v in o]
    return o


def _nc(path: Path) -> dict:
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        attrs = {}
        for k, v in ds.attrs.items():
            if k in ("solver", "design"):  # JSON with timings inside
                v = _clean(json.loads(v))
            elif k in TIMINGS or k.endswith("_time"):
                continue
            attrs[k] = v.tolist() if isinstance(v, np.ndarray) else v
        data = {k: ds[k].values for k in [*ds.data_vars, *ds.coords] if "wall_time" not in k}
    return {"attrs": attrs, "data": data}


def _same_folder(a: Path, b: Path) -> None:
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for name in names:
        if name.endswith(".json"):
            ja, jb = (json.loads((d / name).read_text()) for d in (a, b))
            assert _clean(ja) == _clean(jb), name
        elif name.endswith(".nc"):
            na, nb = _nc(a / name), _nc(b / name)
            assert na["attrs"] == nb["attrs"], name
            assert na["data"].keys() == nb["data"].keys(), name
            for k, v in na["data"].items():
                np.testing.assert_array_equal(v, nb["data"][k], err_msg=f"{name}: {k}")
        elif name.endswith(".csv"):
            assert (a / name).read_text() == (b / name).read_text(), name
        elif name.endswith(".png"):
            from PIL import Image

            with Image.open(a / name) as ia, Image.open(b / name) as ib:
                assert ia.size == ib.size, name
                assert ia.info.get("Description") == ib.info.get("Description"), name


@pytest.fixture
def cfg_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # config_file is recorded as given: the same relative name
    (tmp_path / "c.toml").write_text(CONFIG)
    return "c.toml"


def test_run_writes_what_beamcart_run_writes(cfg_file, tmp_path):
    assert main(["run", cfg_file, "--out", "cli", "--at", "0.5", "-q"]) == 0
    job = jobs.run(cfg_file, "lib", at=[0.5])
    _same_folder(tmp_path / "cli", tmp_path / "lib")
    assert job.dest == Path("lib") and job.result.complete
    assert job.files == ("response.nc", "response.png", "summary.json")
    assert job.summary == json.loads(Path("lib/summary.json").read_text())
    assert job.summary["config_file"] == cfg_file
    # a RunConfig object: the same run, recorded without a file
    obj = jobs.run(load_config(cfg_file), "obj", plot=False)
    s = json.loads(Path("obj/summary.json").read_text())
    assert s["config_file"] is None and s["config_sha256"] == job.summary["config_sha256"]
    assert obj.files == ("response.nc", "summary.json")


def test_design_writes_what_beamcart_design_writes(cfg_file, tmp_path):
    opts = ["--grid", "2", "--bounds", "kdp=0:1", "kdq=0:1", "--max-stroke-q", "1",
            "--local", "none", "--executor", "serial"]  # fmt: skip
    assert main(["design", cfg_file, *opts, "--out", "cli", "-q"]) == 0
    job = jobs.design(
        cfg_file,
        "lib",
        grid=2,
        bounds={"kdp": (0.0, 1.0), "kdq": (0.0, 1.0)},
        constraints={"stroke_q": 1.0},
        local="none",
        executor="serial",
    )
    _same_folder(tmp_path / "cli", tmp_path / "lib")
    assert job.design.feasible and set(job.optimum) == {"kdp", "kdq"}
    assert job.units == {"kdp": "", "kdq": ""}
    # the bounds may also be given as the CLI writes them; bad input names the option
    with pytest.raises(ValueError, match=r"--max-stroke-q = -1\.0 is outside"):
        jobs.design(cfg_file, "bad", bounds=["kdp=0:1"], constraints={"stroke_q": -1.0})
    with pytest.raises(ValueError, match="must look like NAME=LO:HI"):
        jobs.design(cfg_file, "bad", bounds=["kdp"])
    assert not Path("bad").exists()


def test_tune_sweep_slowflow_and_plot_write_what_the_cli_writes(cfg_file, tmp_path):
    cli = ["tune", "--m", "1", "--profile", "trapezoid", "--dt", "20", "-q"]
    assert main([*cli, "--out", "t_cli"]) == 0
    job = jobs.tune(1.0, profile="trapezoid", dt=20.0, out="t_lib")
    _same_folder(tmp_path / "t_cli", tmp_path / "t_lib")
    assert job.files == ("tuning.csv", "tuning.nc", "tuning.png") and job.point is None

    Path("s.toml").write_text(f'base = "{cfg_file}"\n[grid]\n"controller.kdq" = [0.0, 0.2]\n')
    assert main(["sweep", "s.toml", "--out", "sw_cli", "--executor", "serial", "-q"]) == 0
    sw = jobs.sweep("s.toml", "sw_lib", executor="serial")
    _same_folder(tmp_path / "sw_cli", tmp_path / "sw_lib")
    _same_folder(tmp_path / "sw_cli" / "runs", tmp_path / "sw_lib" / "runs")
    assert sw.info["runs"] == 2 and sw.info["failed"] == 0

    Path("slow.toml").write_text(SLOW)
    assert main(["slowflow", "slow.toml", "--out", "sf_cli", "--no-full", "-q"]) == 0
    sf = jobs.slowflow("slow.toml", "sf_lib", full=False)
    _same_folder(tmp_path / "sf_cli", tmp_path / "sf_lib")
    assert sf.full is None and sf.full_time is None and sf.record["terms_kept"] > 0

    jobs.run(cfg_file, "r", plot=False)
    assert main(["plot", "r/response.nc", "--out", "cli.png", "-q"]) == 0
    assert jobs.plot("r/response.nc", "lib.png") == Path("lib.png")
    from PIL import Image

    with Image.open("cli.png") as a, Image.open("lib.png") as b:
        assert a.info["Software"] == b.info["Software"] == provenance.SOFTWARE
        assert a.info["Description"] == b.info["Description"]


def test_jobs_check_every_input_before_writing(cfg_file, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    for call in (
        lambda: jobs.run(cfg_file, mine),
        lambda: jobs.design(cfg_file, mine),
        lambda: jobs.slowflow(cfg_file, mine),
        lambda: jobs.tune(1.0, profile="trapezoid", dt=20.0, out=mine),
    ):
        with pytest.raises(OutputError, match="already exists and is not empty"):
            call()
    with pytest.raises(ValueError, match=r"--band = -1\.0"):
        jobs.slowflow(cfg_file, "x", band=-1.0)
    with pytest.raises(ValueError, match="--objective-time = 50 is past the end"):
        jobs.design(cfg_file, "x", objective="tip_envelope", objective_time=50.0)
    with pytest.raises(ValueError, match="needs --s"):
        jobs.tune(0.1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "mine"]
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]


def test_design_si_conversion_lives_with_the_config():
    cfg = load_config(ROOT / "examples" / "physical_steel_strip.toml")
    mass = cfg.provenance["physical"]["mass"]
    sc = cfg.scales
    b, lim, t = design_from_si(cfg, {"kdp": (0.0, 10.0), "detune_p": (-0.1, 0.1)},
                               {"stroke_q": 0.05, "force_p": 100.0}, 10.0)  # fmt: skip
    assert b["kdp"] == (0.0, 10.0 * sc.time / mass) and b["detune_p"] == (-0.1, 0.1)
    assert lim == {"stroke_q": 0.05 / sc.length, "force_p": 100.0 / sc.force}
    assert t == 10.0 / sc.time

    from types import SimpleNamespace

    design = SimpleNamespace(  # what design_si_record reads of a GainDesign
        optimum={"kdp": 0.5, "detune_p": 0.01},
        at_optimum={"stroke_p": 0.1, "stroke_q": 0.2, "force_p": 1.0, "force_q": 2.0,
                    "settling": 3.0},
    )  # fmt: skip
    rec = design_si_record(cfg, design, {"kdp": (0.0, 10.0)}, {"stroke_q": 0.05})
    assert rec["constraints_si"] == {"stroke_q_m": 0.05}
    assert rec["optimum_si"]["kdp"] == pytest.approx(0.5 * mass / sc.time, rel=1e-15)
    assert rec["optimum_si"]["detune_p"] == 0.01
    assert rec["at_optimum_si"]["force_q_N"] == pytest.approx(2.0 * sc.force, rel=1e-15)
    assert rec["at_optimum_si"]["settling_s"] == pytest.approx(3.0 * sc.time, rel=1e-15)
    nondim = load_config(ROOT / "examples" / "set2.toml")
    assert design_si_record(nondim, design, None, {}) == {}
    assert design_from_si(nondim, None, {"stroke_q": 0.5}, None) == (None, {"stroke_q": 0.5}, None)


def test_provenance_has_one_home():
    r = provenance.record({"a": 1}, b=2)
    assert list(r) == ["beamcart_version", "a", "b"]
    attrs = provenance.netcdf_attrs(model="x", title="t")
    assert list(attrs) == ["Conventions", "title", "history", "source", "references",
                           "beamcart_version", "model"]  # fmt: skip
    assert attrs["Conventions"] == "CF-1.8" and provenance.SOFTWARE in attrs["history"]
    assert provenance.made_by_beamcart(provenance.SOFTWARE + "; config sha256 0")
    assert not provenance.made_by_beamcart("Matplotlib version3.9")
    # no module writes the version or the conventions by hand
    pkg = ROOT / "src" / "beamcart"
    allowed = {"core/version.py", "core/provenance.py", "core/jit.py", "__init__.py"}
    for f in sorted(pkg.rglob("*.py")):
        rel = f.relative_to(pkg).as_posix()
        text = f.read_text()
        if rel in allowed:
            continue
        assert "__version__" not in text, rel
        assert '"CF-1.8"' not in text, rel


def _handlers() -> dict[str, int]:
    tree = ast.parse((ROOT / "src" / "beamcart" / "apps" / "cli.py").read_text())
    return {
        n.name: n.end_lineno - n.lineno + 1
        for n in tree.body
        if isinstance(n, ast.FunctionDef) and n.name.startswith("_cmd_")
    }


def test_every_command_handler_is_thin():
    from beamcart.apps.cli import COMMANDS

    lengths = _handlers()
    assert sorted(lengths) == sorted(f"_cmd_{name}" for name in COMMANDS)
    long = {k: n for k, n in lengths.items() if n > MAX_HANDLER_LINES}
    assert not long, f"handlers over {MAX_HANDLER_LINES} lines: {long}"
    # the CLI computes nothing: no numerics, no files of its own
    text = (ROOT / "src" / "beamcart" / "apps" / "cli.py").read_text()
    for word in ("numpy", "OutputDir", "output_folder", "write_json", "atomic_write", "si_factor"):
        assert word not in text, word


def test_output_folder_commits_at_the_end_and_discards_on_any_error(tmp_path):
    from beamcart.core.fileio import output_folder

    dest = tmp_path / "o"
    with output_folder(dest, force=False) as folder:
        (folder / "summary.json").write_text(json.dumps(provenance.record()))
        assert not dest.exists()  # built beside, moved at the end
    assert sorted(p.name for p in dest.iterdir()) == ["summary.json"]
    for exc in (RuntimeError("x"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), output_folder(dest, force=True) as folder:
            (folder / "summary.json").write_text("{}")
            raise exc
        assert json.loads((dest / "summary.json").read_text())["beamcart_version"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no temporary folders left
    # a resumable folder is written in place (and kept on an error)
    sw = tmp_path / "sw"
    with pytest.raises(RuntimeError), output_folder(sw, force=False, resume="sweep.json") as f:
        assert f == sw  # not created: the writer makes it
        f.mkdir()
        (f / "sweep.json").write_text(json.dumps(provenance.record()))
        raise RuntimeError("stopped")
    assert (sw / "sweep.json").is_file()
    with output_folder(sw, force=True, resume="sweep.json") as f:  # --force: rebuilt beside
        assert f != sw
    assert sw.is_dir() and not any(sw.iterdir())
