"""docs/validation.md quotes what its script computes (issue #10, item 22).

Every result in the page sits in a block that ``examples/validation_tables.py`` writes; these
tests rerun the script and fail when a quoted number differs from a fresh run by more than one
unit in its last printed digit, or the text around the numbers has changed. The fast blocks take
~15 s together; the slow ones (a 36-run grid, the energy-drift runs at rtol 1e-12) run under
``-m slow``.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load():
    sys.path.insert(0, str(ROOT / "examples"))
    spec = importlib.util.spec_from_file_location(
        "validation_tables", ROOT / "examples" / "validation_tables.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["validation_tables"] = mod
    spec.loader.exec_module(mod)
    return mod


vt = _load()
FAST = [n for n, b in vt.BLOCKS.items() if not b.slow]
SLOW = [n for n, b in vt.BLOCKS.items() if b.slow]


def _check(name: str) -> None:
    problems = vt.compare(vt.doc_block(name), vt.BLOCKS[name].make())
    assert not problems, (
        f"docs/validation.md block {name!r} disagrees with a fresh run of "
        "examples/validation_tables.py (rewrite it with `--write --only "
        f"{name}` after checking why):\n" + "\n".join(problems)
    )


@pytest.mark.parametrize("name", FAST)
def test_doc_block_matches_a_fresh_run(name):
    _check(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW)
def test_slow_doc_block_matches_a_fresh_run(name):
    _check(name)


def test_every_block_appears_once_and_every_marker_has_a_block():
    text = vt.DOC.read_text(encoding="utf-8")
    for name in vt.BLOCKS:
        assert text.count(f"<!-- generated:{name} -->") == 1, name
        assert text.count(f"<!-- /generated:{name} -->") == 1, name
    assert set(re.findall(r"<!-- generated:(\w+) -->", text)) == set(vt.BLOCKS)


def test_the_doc_names_the_commands_that_regenerate_it():
    text = vt.DOC.read_text(encoding="utf-8")
    assert "examples/validation_tables.py --write" in text
    assert ".venv/bin/python examples/detuned_alternatives.py" in text


def test_compare_allows_a_rounding_flip_and_nothing_more():
    assert vt.compare("q 62.6, ratio 9.79e3", "q 62.5, ratio 9.80e3") == []
    assert vt.compare("q 62.6", "q 62.8")  # two units in the last digit
    assert vt.compare("ratio 9.79e3", "ratio 9.77e3")
    assert vt.compare("3 segments", "4 segments")  # integers are exact
    assert vt.compare("settling at t = 119.6", "settling never")  # text changed
