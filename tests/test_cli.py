"""Command line: beamcart run / validate (issue: core CLI)."""

import json
from pathlib import Path

import pytest

from beamcart.apps.cli import main

EXAMPLE = """
[system]
m = 1.0
omega_p = 12.0
omega_q = 8.0
[motion]
kind = "trapezoid"
t1 = 5.0
t2 = 10.0
t3 = 15.0
[initial]
tip = 0.1
[controller]
kind = "constant"
kdp = 0.3
kdq = 0.3
[solver]
t_end = 20.0
sample_dt = 0.05
"""


def _write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_run_end_to_end(tmp_path, capsys):
    cfg = _write(tmp_path, EXAMPLE)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["response.nc", "response.png", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    assert summary["config"]["controller"]["kdp"] == 0.3
    assert summary["solver"]["steps"] > 0 and len(summary["config_sha256"]) == 64
    assert summary["tip"]["max_abs"] == pytest.approx(0.1, rel=1e-6)
    assert "wrote" in capsys.readouterr().err
    # refuses to overwrite, then replaces with --force
    assert main(["run", str(cfg), "--out", str(out)]) == 2
    assert main(["run", str(cfg), "--out", str(out), "--force", "-q"]) == 0


def test_shipped_examples_validate():
    from pathlib import Path

    for p in sorted(Path(__file__).resolve().parents[1].glob("examples/*.toml")):
        assert main(["validate", "-q", str(p)]) == 0, p


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (EXAMPLE.replace("m = 1.0", "mass = 1.0"), "unknown key 'mass'"),
        (EXAMPLE.replace("m = 1.0", "m = -1.0"), "m = -1.0 is outside the allowed range"),
        (
            EXAMPLE.replace('kind = "trapezoid"', 'kind = "stationary"\ns = 1.5').replace(
                "t1 = 5.0\nt2 = 10.0\nt3 = 15.0\n", ""
            ),
            "s = 1.5 is outside the allowed range",
        ),
        (EXAMPLE.replace("[system]", "[system"), "malformed TOML"),
        (EXAMPLE + "\n[extra]\nx = 1\n", "unknown section [extra]"),
        (EXAMPLE.replace("t_end = 20.0", "t_end = -20.0"), "t_end"),
        (EXAMPLE.replace("kdp = 0.3", 'kdp = "high"'), "[controller] kdp must be a real number"),
    ],
)
def test_bad_config_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, text, match):
    cfg = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("beamcart: error:")
    assert match in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]  # no temp dirs left


def test_missing_config_file(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--help"])
    assert exc.value.code == 0
    assert "example:" in capsys.readouterr().out


def test_physical_units_config_converts_with_eq_2_1(tmp_path):
    import math

    from beamcart.io.config import load_config

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    cfg = load_config(root / "examples" / "physical_steel_strip.toml")
    l, A, rho, I, E, M = 2.0, 2.5e-4, 7850.0, 5.208e-10, 2.1e11, 3.925
    tau = math.sqrt(rho * A * l**4 / (E * I))
    assert cfg.system.m == pytest.approx(M / (rho * A * l))
    assert cfg.system.omega_p == pytest.approx(math.sqrt(2000.0 / M) * tau)
    assert cfg.motion.t3 == pytest.approx(40.0 / tau)
    assert cfg.initial.tip == pytest.approx(0.05 / l)
    assert cfg.controller.kdp == pytest.approx(5.0 * tau / M)
    assert cfg.solver.t_end == pytest.approx(40.0 / tau)
    assert cfg.provenance["scales"]["time_s"] == pytest.approx(tau)
    out = tmp_path / "o"
    assert (
        main(
            [
                "run",
                str(root / "examples" / "physical_steel_strip.toml"),
                "--out",
                str(out),
                "-q",
                "--no-plot",
            ]
        )
        == 0
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["physical_units"]["scales"]["time_s"] == pytest.approx(tau)


def test_physical_and_system_together_is_an_error(tmp_path, capsys):
    cfg = _write(tmp_path, "[physical]\nlength = 1.0\n[system]\nm = 1.0\n")
    assert main(["validate", str(cfg)]) == 2
    assert "not both" in capsys.readouterr().err


def test_tune_command_json_and_text(capsys):
    from beamcart import System
    from beamcart.control.tuning import tune

    assert main(["tune", "--m", "0.1", "--s", "0.9", "--sdot", "0.00333", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    ref = tune(System(m=0.1), 0.9, 0.00333)
    assert d["omega_q"] == pytest.approx(ref.omega_q, rel=1e-12)
    assert d["omega_p"] == pytest.approx(2 * d["omega3"], rel=1e-12)
    assert main(["tune", "--m", "0.1", "--s", "0.9", "--model", "n_mode"]) == 0
    assert "omega_q*" in capsys.readouterr().out
    assert main(["tune", "--m", "0.1"]) == 2  # neither --s nor --profile
    assert main(["tune", "--m", "0.1", "--s", "1.5"]) == 2


def test_tune_profile_writes_curve(tmp_path):
    out = tmp_path / "t"
    assert (
        main(["tune", "--m", "1", "--profile", "trapezoid", "--dt", "20", "--out", str(out), "-q"])
        == 0
    )
    assert sorted(p.name for p in out.iterdir()) == ["tuning.csv", "tuning.nc", "tuning.png"]
    rows = (out / "tuning.csv").read_text().splitlines()
    assert rows[0].startswith("t,s,") and len(rows) == 1 + 21


def test_frequencies_command(capsys):
    assert (
        main(
            [
                "frequencies",
                "--m",
                "1",
                "--s",
                "0.5",
                "--omega-q",
                "2.4",
                "--omega-p",
                "4.2",
                "--n-modes",
                "8",
                "--json",
            ]
        )
        == 0
    )
    d = json.loads(capsys.readouterr().out)
    assert len(d["omega"]) == 10 and d["omega1"] == pytest.approx(4.2)
    assert main(["frequencies", "--m", "1", "--s", "0.5", "--omega-q", "-2"]) == 2


def test_plot_redraws_a_saved_run(tmp_path, capsys):
    cfg = _write(tmp_path, EXAMPLE)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-plot", "-q"]) == 0
    png = tmp_path / "fig.png"
    assert main(["plot", str(out / "response.nc"), "--out", str(png), "-q"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(out / "response.nc"), "--out", str(png)]) == 2  # exists
    assert "use --force" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "nope.nc")]) == 2
    (tmp_path / "junk.nc").write_text("not netcdf")
    assert main(["plot", str(tmp_path / "junk.nc")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("beamcart: error:") for e in err)


def test_si_config_reports_in_si(tmp_path, capsys):
    import json

    out = tmp_path / "si"
    assert main(["run", "examples/physical_steel_strip.toml", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    sc = s["si"]["scales"]
    t_end = s["t_final"]  # the run is complete
    assert s["complete"]
    assert f"(t_end = {t_end:g} = {t_end * sc['time_s']:.4g} s," in capsys.readouterr().err
    assert abs(s["si"]["t_final_s"] - s["t_final"] * sc["time_s"]) < 1e-12 * s["si"]["t_final_s"]
    assert abs(s["si"]["tip_m"]["max_abs"] - s["tip"]["max_abs"] * sc["length_m"]) < 1e-15
    import beamcart as bc

    r = bc.load(out / "response.nc")
    assert r.scales is not None and r.scales.time == sc["time_s"]
    fig = r.plot()
    assert fig.axes[-1].get_xlabel() == "t [s]"


def test_missing_physical_key_is_named(tmp_path, capsys):
    text = Path("examples/physical_steel_strip.toml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("modulus")]
    cfg = _write(tmp_path, "\n".join(lines))
    assert main(["validate", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "[physical]" in err and "modulus" in err and err.count("\n") == 1


def test_empty_config_is_refused_and_validate_lists_defaults(tmp_path, capsys):
    cfg = _write(tmp_path, "# nothing here\n")
    assert main(["validate", str(cfg)]) == 2
    assert "needs a [system] section" in capsys.readouterr().err
    cfg = _write(tmp_path, "[system]\nm = 0.5\n")
    assert main(["validate", str(cfg)]) == 0
    err = capsys.readouterr().err
    assert "defaults used:" in err and "[solver] rtol = 1e-08" in err and "m = 0.5" not in err


def test_quiet_and_verbose_work_before_the_command(tmp_path, capsys):
    cfg = _write(tmp_path, EXAMPLE)
    assert main(["-q", "validate", str(cfg)]) == 0
    assert capsys.readouterr().err == ""
    assert main(["validate", str(cfg), "-q"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["-q", "validate", str(cfg), "-v"]) == 2


def test_every_netcdf_file_is_cf_with_version_and_hash(tmp_path):
    import xarray as xr

    out = tmp_path / "tune"
    assert main(["tune", "--m", "1", "--profile", "trapezoid", "--dt", "20", "--out", str(out),
                 "-q"]) == 0  # fmt: skip
    spec = tmp_path / "s.toml"
    cfg = _write(tmp_path, EXAMPLE)
    spec.write_text(f'base = "{cfg.name}"\n[grid]\n"controller.kdq" = [0.0, 0.2]\n')
    sw = tmp_path / "sw"
    assert main(["sweep", str(spec), "--out", str(sw), "--executor", "serial", "-q"]) == 0
    for path in (out / "tuning.nc", sw / "table.nc"):
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["beamcart_version"]
            assert len(ds.attrs.get("config_sha256", ds.attrs.get("sweep_sha256", ""))) == 64
            for v in ds.data_vars:
                if ds[v].dtype.kind == "f":
                    assert ds[v].attrs.get("units") and ds[v].attrs.get("long_name"), (path, v)
