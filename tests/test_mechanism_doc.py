"""docs/mechanism.md: its table is the stored study, and each statement holds on the numbers.

The study is ``examples/mechanism_study.py`` (11 traverses, stored in
``docs/data/mechanism_study.json``); two of its rows are rerun here, so the stored data cannot
drift from the code either.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = json.loads((ROOT / "docs" / "data" / "mechanism_study.json").read_text())
DOC = (ROOT / "docs" / "mechanism.md").read_text()


def _study():
    sys.path.insert(0, str(ROOT / "examples"))
    spec = importlib.util.spec_from_file_location(
        "mechanism_study", ROOT / "examples" / "mechanism_study.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_block_is_the_stored_study():
    mod = _study()
    block = DOC.split("<!-- generated:mechanism -->\n")[1].split("\n<!-- /generated:mechanism -->")[
        0
    ]
    assert block == mod.table(DATA)
    assert list(DATA) == [name for name, _, _ in mod.CASES]


def test_each_statement_of_the_page_holds():
    tuned = DATA["Set 2: tuned (both paths)"]
    for name in (
        "Set 2: p detuned -50 %",
        "Set 2: p detuned +50 %",
        "Set 2: K_dp = 0 (p undamped)",
    ):
        row = DATA[name]  # the 2:1 path removed: the same suppression
        assert row["settling"] == pytest.approx(tuned["settling"], rel=1e-2), name
        assert row["tip_envelope"]["200"] == pytest.approx(tuned["tip_envelope"]["200"], rel=2e-2)
        assert row["max_p_energy_share"] < 1e-3, name  # p holds a small fraction
    assert DATA["Set 2: K_dq = 0 (q undamped)"]["settling"] is None  # no 1:1 damping: none
    for name in ("Set 2: q detuned -20 %", "Set 2: q detuned +20 %"):
        assert DATA[name]["settling"] > tuned["settling"] * 1.2, name  # q's tuning matters
    assert DATA["Set 2: both fixed far off (thesis baseline)"]["settling"] is None
    s1 = DATA["Set 1: tuned, undamped"]
    assert DATA["Set 1: p detuned +50 %"]["max_p_energy_share"] > s1["max_p_energy_share"]


@pytest.mark.parametrize("name", ["Set 2: tuned (both paths)", "Set 2: p detuned +50 %"])
def test_a_fresh_run_gives_the_stored_row(name):
    mod = _study()
    case = DATA[name]
    fresh = mod.run(case["config"], case["changes"])
    assert fresh["settling"] == pytest.approx(case["settling"], rel=1e-9)
    for k in ("peak_p", "peak_q", "max_p_energy_share"):
        assert fresh[k] == pytest.approx(case[k], rel=1e-9), k
    for t, v in case["tip_envelope"].items():
        assert fresh["tip_envelope"][t] == pytest.approx(v, rel=1e-9, abs=1e-14), t
