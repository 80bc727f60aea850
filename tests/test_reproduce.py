"""The thesis reproduction (quick mode): every figure, the summary and the report."""

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from beamcart.apps.cli import main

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
    from beamcart.apps.reproduce import CASES
    from beamcart.io.config import load_config

    root = Path(__file__).resolve().parents[1] / "examples"
    for case in CASES:
        path = root / f"{case.name}.toml"
        if not path.exists():
            continue
        cfg = load_config(path)
        ref = case.config(cfg.solver)
        assert cfg.to_dict() == ref.to_dict(), case.name
    assert {p.stem for p in root.glob("set*.toml")} >= {"set1", "set2", "set3", "set4"}


@pytest.mark.system
def test_summary_states_thresholds_floors_and_honest_labels(repro):
    # issue #10, items 7, 9, 10
    s = json.loads((repro / "summary.json").read_text())
    for name in ("set1", "set2", "set3", "set4"):
        sp = s["cases"][name]["spectral"]
        lo, hi = sp["omega3_range"]
        assert hi - lo > sp["psd_resolution"] and sp["harmonic_lines"] is False
        assert sp["peak_threshold"] == 1e-6
        for peaks in sp["peaks"].values():
            assert peaks and all(p["relative_power"] >= sp["peak_threshold"] for p in peaks)
            assert all(p["multiple"] is None and p["parity"] is None for p in peaks)
        cap = s["captions"][CASE_FIGS[name]]
        assert "No harmonic lines" in cap and "dotted" not in cap
    for form in ("lagrangian", "thesis"):
        sup = s["suppression"][form]
        at400 = sup["tip_envelope"]["400"]
        assert at400["tuned"] < sup["noise_floor"] and at400["at_noise_floor"]
        assert sup["tip_envelope_ratio_t400"] is None and at400["lower_bound"] > 1e8
        assert not sup["tip_envelope"]["200"]["at_noise_floor"]
    set2 = s["cases"]["set2"]
    assert set2["energy"]["final_over_initial"] < 1e-12  # residual vibration: gone
    assert set2["energy_total_effective"]["final_over_initial"] > 1e-9  # the static offset
    assert set2["tip"]["envelope_below_noise_floor"] == ["400"]
    html = (repro / "report.html").read_text()
    assert "below the noise floor" in html and "E_vib(400)/E_vib(0)" in html


CASE_FIGS = {"set1": "fig4_4", "set3": "fig4_12", "set2": "fig4_17", "set4": "fig4_22"}


def test_report_gives_only_a_bound_for_a_ratio_at_the_noise_floor():
    from beamcart.apps.report import _suppression_table

    def cmp(tuned, detuned, floor=1e-10):
        low = tuned < floor
        return {
            "tuned": tuned,
            "detuned": detuned,
            "noise_floor": floor,
            "at_noise_floor": low,
            "ratio": None if low else detuned / tuned,
            "lower_bound": detuned / floor if low else None,
        }

    summary = {
        "suppression": {
            "lagrangian": {
                "tip_envelope": {"200": cmp(9.07e-6, 0.0888), "400": cmp(1.0e-11, 0.067)},
                "noise_floor": 1e-10,
                "settling_time_tuned": 119.6,
                "settling_time_detuned": None,
            }
        }
    }
    html = _suppression_table(summary)
    assert "9.79e+03" in html  # above the floor: the ratio
    assert "6.7e+09" not in html  # at the floor: never the raw ratio...
    assert "&ge;&nbsp;6.7e+08" in html and "noise floor 1e-10" in html  # ...only the bound


def test_psd_caption_names_the_markings_drawn():
    from beamcart.apps.reproduce import CASES, _psd_caption

    sp = {
        "omega3_range": [0.65, 3.52],
        "psd_segments": 3,
        "psd_nperseg": 32768,
        "psd_resolution": 0.036,
        "harmonic_lines": False,
        "beam_bands": [[22.03, 22.40], [61.70, 61.90]],
    }
    cap = _psd_caption(CASES[1], sp)
    assert "No harmonic lines" in cap and "dotted" not in cap and "mode 2 22.03-22.40" in cap
    cap = _psd_caption(CASES[1], {**sp, "harmonic_lines": True})
    assert "odd dotted, even dashed" in cap


def test_study_figures_and_numbers_come_from_the_package(tmp_path):
    # package data (beamcart/apps/studies), so an installed wheel shows them as a clone does
    import beamcart
    from beamcart.apps.reproduce import STUDIES, STUDY_FIGURES, _studies

    assert STUDIES.resolve().is_relative_to(Path(beamcart.__file__).resolve().parent)
    written: list[str] = []
    info, captions = _studies(tmp_path, written)
    assert info["included"], info
    assert written == list(STUDY_FIGURES) and set(captions) == set(STUDY_FIGURES)
    for name, (img, _data) in STUDY_FIGURES.items():
        assert (tmp_path / f"{name}.png").read_bytes() == (STUDIES / img).read_bytes()
    assert info["design"]["source"].startswith("beamcart/apps/studies/")
    assert set(info["robustness"]["tip_env_200_no_noise"]) >= {"model-tuned@0.8", "oracle@0.8"}
