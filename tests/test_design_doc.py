"""docs/design.md quotes what examples/design_set2.py and classical_limits.py compute (#11).

The studies take ~10 minutes, so they run once (``--run``) into
``src/beamcart/apps/studies/design_set2.json``; the page's blocks are rendered from that file.
The fast test fails when the page and the file disagree; the slow one re-simulates the optimum
and the thesis's gain pairs and compares their objectives and metrics with the file.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_named(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _load():
    return _load_named("design_set2")


ds2 = _load()
cl = _load_named("classical_limits")


@pytest.mark.parametrize("name", list(ds2.BLOCKS))
def test_design_doc_blocks_render_the_stored_results(name):
    body = ds2.BLOCKS[name](ds2.load())
    assert ds2.doc_block(name) == body, (
        f"docs/design.md block {name!r} differs from its stored design_set2.json; "
        "rewrite it with `examples/design_set2.py --write` after checking why"
    )


def test_dense_grid_did_not_beat_the_optimum_by_more_than_one_percent():
    r = ds2.load()
    assert r["dense"]["grid"] >= 41 and r["dense"]["runs"] >= 41 * 41
    assert r["dense"]["best_over_optimum"] >= 0.99
    for ref in r["references"].values():
        assert r["optimum"]["at"]["beam_energy"] < ref["beam_energy"]


@pytest.mark.slow
def test_stored_optimum_and_references_match_a_fresh_simulation():
    import beamcart as bc
    from beamcart.analysis.design import evaluate

    r = ds2.load()
    c = ds2.case()
    for rec in [r["optimum"]["at"], *r["references"].values()]:
        ctl = dataclasses.replace(c["controller"], kdp=rec["kdp"], kdq=rec["kdq"])
        res = bc.simulate(c["system"], c["motion"], c["initial"], None, ctl, solver=c["solver"])
        ev = evaluate(res)
        for k in ("beam_energy", "stroke_q", "force_q", "settling"):
            assert ev[k] == pytest.approx(rec[k], rel=1e-6), k
        # the envelope at t = 200 is ~1e-5 of the start; solver noise is ~1e-9 absolute
        assert ev["tip_envelope"] == pytest.approx(rec["tip_envelope"], rel=1e-3, abs=1e-9)


@pytest.mark.parametrize("name", list(cl.BLOCKS))
def test_classical_limit_tables_match_a_fresh_run(name):
    # each number to one unit in its last printed digit: the optimiser's values are good to
    # ~1e-9 (the table's error column), so an 8th decimal on a rounding boundary prints either
    # way, and did on two platforms
    problems = cl.docblocks.compare(cl.doc_block(name), cl.BLOCKS[name]())
    assert not problems, (
        f"docs/design.md block {name!r} differs from a fresh run of "
        "examples/classical_limits.py (rewrite with --write after checking why):\n"
        + "\n".join(problems)
    )
