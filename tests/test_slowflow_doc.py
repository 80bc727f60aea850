"""docs/slowflow.md quotes what examples/slowflow_study.py computes (#13).

The fast blocks (generated equations, frozen-state coefficients, fixed points) are recomputed
here; the long study (full simulations up to 6000 time units, the design stages, timings) is
stored in ``docs/data/slowflow.json`` and the page's blocks are rendered from it. The slow test
re-simulates a few of its points and checks the stated claims.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
pytest.importorskip("sympy")


def _load():
    spec = importlib.util.spec_from_file_location(
        "slowflow_study", ROOT / "examples" / "slowflow_study.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["slowflow_study"] = mod
    spec.loader.exec_module(mod)
    return mod


st = _load()


@pytest.mark.parametrize("name", list(st.FAST_BLOCKS))
def test_fast_blocks_match_a_fresh_computation(name):
    # each number to one unit in its last printed digit (a rounding flip), the text exactly
    problems = st.docblocks.compare(st.doc_block(name), st.FAST_BLOCKS[name]())
    assert not problems, (
        f"docs/slowflow.md block {name!r} differs from a fresh run; rewrite with "
        "`examples/slowflow_study.py --write` after checking why:\n" + "\n".join(problems)
    )


@pytest.mark.parametrize("name", list(st.BLOCKS))
def test_stored_blocks_render_the_stored_results(name):
    assert st.doc_block(name) == st.BLOCKS[name](st.load())


def test_the_stored_study_supports_the_claims_of_the_page():
    r = st.load()
    for x in r["moving"]:
        if x["tip"] == 1e-3:  # within 5 % at 1e-3, exchange time included
            assert max(x["err_tip"], x["err_p"], x["err_q"]) < 0.05, x["set"]
            assert x["t_half_slow"] == pytest.approx(x["t_half_full"], rel=0.05)
    s1 = {x["tip"]: x for x in r["moving"] if x["set"] == "set1"}
    # Set 1: the p error grows ~linearly from 1e-3 to 1e-2 (tip and q sit at the ~0.5 % floor of
    # the default step and coefficient grid there), every error grows again to 0.1
    assert s1[1e-2]["err_p"] > 5 * s1[1e-3]["err_p"]
    for k in ("err_tip", "err_p", "err_q"):
        assert s1[0.1][k] > s1[1e-3][k], k
    rest = {x["tip"]: x for x in r["rest"]}
    peak_err = {k: abs(x["peak_p_slow"] / x["peak_p_full"] - 1) for k, x in rest.items()}
    assert peak_err[1e-3] < 0.05 and peak_err[1e-3] < peak_err[1e-2] < peak_err[0.1]
    assert peak_err[0.1] > 0.3  # where first order fails (the page says so)
    # cost of one traverse (warm, same process, best of 41): the 100 x, as the page says
    t = r["timing"]
    assert t["set1"]["ratio"] >= 100 and t["set2"]["ratio"] >= 100
    # the Lawson integrator takes Set 2's damping out of the step: fewer steps than RK4's
    law, rk4 = t["set2"]["steps"]["lawson"], t["set2"]["steps"]["rk4"]
    assert law["steps"] < 0.65 * rk4["steps"] and law["linear_rate"] < rk4["linear_rate"] / 5
    for name in ("set1", "set2"):
        for d in t[name]["steps"].values():  # the recorded rates are what set the step
            rate = d["phase_rate"] + d["linear_rate"] + d["coupling_rate"]
            assert d["step"] == pytest.approx(min(1.0, 0.6 / rate), rel=1e-12)
    for name in ("set1", "set2"):
        # the memo makes a warm solve cheaper than rebuilding the modes and the schedule
        assert t[name]["slow"] < t[name]["slow_cold"]
        # the compiled rebuild of the three envelopes (8001 samples) keeps the slow flow with
        # envelopes >= 10 x cheaper than the full model (the NumPy rebuild took ~35 ms);
        # since the solve got faster it costs more than the solve itself (the page says so)
        assert t[name]["ratio_env"] > 10
    d = r["design"]
    assert d["two_stage"]["fun"] <= d["full"]["fun"] * (1 + 1e-4)
    assert d["two_stage"]["nfev"] < d["full"]["nfev"]


def _scaling(r, name, variant):
    return {
        x["tip"]: x for x in r["scaling"]["cases"] if x["set"] == name and x["variant"] == variant
    }


def test_the_stored_error_decomposition_supports_the_claims_of_the_page():
    r = st.load()
    d1, t1 = _scaling(r, "set1", "default"), _scaling(r, "set1", "tight")
    # Set 1: the ~0.5 % floor of tip and q at small amplitude is numerical (coefficient grid);
    # tight settings remove it
    for k in ("err_tip", "err_q"):
        assert t1[1e-3][k] < d1[1e-3][k] / 5, k
    # ... and then the amplitude-dependent part of tip and q grows at least linearly with the
    # amplitude (first order bounds it by O(a); measured ~a^2: the beam feels the nonlinearity
    # only through p's back-reaction)
    for k in ("amp_tip", "amp_q"):
        slope = np.log10(t1[1e-2][k] / t1[1e-3][k])
        assert slope > 1.0, k
    # Set 2: the error does not depend on the amplitude (it is the linear, damped dynamics) ...
    t2, c2 = _scaling(r, "set2", "tight"), _scaling(r, "set2", "corrected")
    for k in ("err_tip", "err_p", "err_q"):
        assert t2[1e-2][k] == pytest.approx(t2[1e-5][k], rel=0.05), k
        # ... and the damped rates with a wider band remove most of it (below 1 %)
        assert c2[1e-3][k] < 0.01 and c2[1e-3][k] < t2[1e-3][k], k
    for tip in (1e-3, 3e-3, 1e-2):  # the amplitude parts of tip and q are tiny there ...
        assert t2[tip]["amp_tip"] < 1e-5 and t2[tip]["amp_q"] < 1e-5, tip
    noise = r["scaling"]["noise"]
    for k in ("tip", "q"):
        # ... at 1e-3 within the full model's own error (the page marks them), above it from
        # 3e-3 on, where, with a fixed step, they grow at least as O(a) (exponent > 1)
        assert t2[1e-3][f"amp_{k}"] < st.NOISE_FACTOR * noise["set2"][k], k
        assert t2[3e-3][f"amp_{k}"] > st.NOISE_FACTOR * noise["set2"][k], k
        assert st._slope(r, "set2", "tight", k) > 1.0, k
        # Set 1's parts, whose growth the test above reads from 1e-3, stand far above it
        assert t1[1e-3][f"amp_{k}"] > 100 * noise["set1"][k], k
    kd = {(x["kdp"], x["kdq"], x["variant"]): x for x in r["scaling"]["kd"]}
    # K_dp alone costs p (the phase of the free oscillation after the acceleration jumps),
    # K_dq alone costs tip and q (the damping coupling of the pair outside the 0.25 band)
    assert kd[(0.3, 0.0, "tight")]["err_p"] > 2 * kd[(0.3, 0.0, "corrected")]["err_p"]
    assert kd[(0.3, 0.0, "tight")]["err_tip"] < 0.002
    for k in ("err_tip", "err_q"):
        assert kd[(0.0, 0.3, "tight")][k] > 3 * kd[(0.0, 0.3, "corrected")][k], k


@pytest.mark.slow
def test_stored_points_match_a_fresh_simulation():
    r = st.load()
    x = next(v for v in r["moving"] if v["set"] == "set1" and v["tip"] == 1e-3)
    y = st.run_moving("set1", 1e-3)
    for k in ("err_tip", "err_p", "err_q", "t_half_full", "peak_p_full"):
        assert y[k] == pytest.approx(x[k], rel=1e-6, abs=1e-12), k
    rest = next(v for v in r["rest"] if v["tip"] == 1e-2)
    z = st.run_rest(1e-2)
    for k in ("peak_p_full", "t_peak_p_full", "peak_p_slow", "period"):
        assert z[k] == pytest.approx(rest[k], rel=1e-6), k
    c = st.moving_case("set2")
    import beamcart as bc
    from beamcart.analysis.design import evaluate

    ctl = dataclasses.replace(c["controller"], **r["design"]["two_stage"]["x"])
    res = bc.simulate(c["system"], c["motion"], c["initial"], None, ctl, solver=c["solver"])
    assert evaluate(res)["beam_energy"] == pytest.approx(r["design"]["two_stage"]["fun"], rel=1e-6)
    assert np.isfinite(r["design"]["slow"]["full_at_x"])
