"""The thesis reproduction (quick mode): every figure, the summary and the report."""

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from beamcart.cli import main

EXPECTED = [f"fig3_{i}" for i in range(1, 8)] + [f"fig4_{i}" for i in range(1, 26)]


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "out"
    assert main(["reproduce", "--quick", "--out", str(out), "-q"]) == 0
    return out


@pytest.mark.system
def test_every_thesis_figure_written(repro):
    names = {p.stem for p in repro.glob("*.png")}
    assert set(EXPECTED) <= names
    summary = json.loads((repro / "summary.json").read_text())
    assert set(EXPECTED) <= set(summary["figures"])
    assert all(summary["captions"].get(f) for f in summary["figures"])


@pytest.mark.system
def test_summary_measures_the_claims(repro):
    s = json.loads((repro / "summary.json").read_text())
    for name in ("set1", "set2", "set3", "set4", "nonresonant", "set2_detuned"):
        c = s["cases"][name]
        assert c["complete"]
        assert set(c["tip"]["envelope"]) == {"50", "100", "200", "300", "400"}
        assert c["solver"]["steps"] > 0
    for form in ("lagrangian", "thesis"):
        sup = s["suppression"][form]
        # the thesis's central claim, measured: tuned + damped beats detuned + same damping
        assert sup["tip_envelope_ratio_t200"] > 10
        assert sup["settling_time_tuned"] is not None
    # spectral claim: p near even multiples of Omega_3, the beam near odd ones (set 1)
    frac = s["cases"]["set1"]["spectral"]["even_harmonic_power_fraction"]
    assert frac["p"] > 0.9 and frac["tip"] < 0.5
    # Fig. 3.6: acceleration has little influence; Fig. 3.4: gap grows with m
    assert s["chapter3"]["fig3_6_relative_spread_omega_q"] < 0.01
    assert s["chapter3"]["fig3_4_sigma_increases_with_m"]


@pytest.mark.system
def test_report_is_self_contained(repro):
    html = (repro / "report.html").read_text()
    assert html.count("<figure") == len(json.loads((repro / "summary.json").read_text())["figures"])
    assert "http://" not in html and "https://" not in html


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.system
@pytest.mark.browser
def test_report_renders_every_figure_in_headless_chromium(repro):
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium on this machine (make test installs Debian's chromium)")
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--virtual-time-budget=20000",
            "--dump-dom",
            (repro / "report.html").resolve().as_uri(),
        ]
        dom = subprocess.run(cmd, capture_output=True, text=True, timeout=180).stdout
    n = json.loads((repro / "summary.json").read_text())["figures"]
    assert f'data-rendered="{len(n)}/{len(n)}"' in dom, dom[-500:]


def test_example_configs_match_the_reproduced_cases():
    # examples/setN.toml are the user-facing copies of the reproduction's cases
    from beamcart.config import load_config
    from beamcart.reproduce import CASES

    root = Path(__file__).resolve().parents[1] / "examples"
    for case in CASES:
        path = root / f"{case.name}.toml"
        if not path.exists():
            continue
        cfg = load_config(path)
        ref = case.config(cfg.solver)
        assert cfg.to_dict() == ref.to_dict(), case.name
    assert {p.stem for p in root.glob("set*.toml")} >= {"set1", "set2", "set3", "set4"}
