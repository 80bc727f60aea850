"""The benchmark's NumPy baseline computes the same model as the compiled kernel."""

import sys
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.model.kernel import make_kernel

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from numpy_model import NumpyModel


def test_numpy_baseline_matches_kernel():
    system = bc.System(m=1.0, omega_p=5.0, omega_q=3.0)
    motion = bc.Trapezoid(t1=5, t2=10, t3=20)
    kern = make_kernel(system, motion, None, 0.3, 0.2)
    npm = NumpyModel(1.0, 5.0, 3.0, bc.cantilever(4).k, motion, None, 0.3, 0.2)
    rng = np.random.default_rng(0)
    for t in (2.0, 7.5, 15.0):
        y = rng.normal(scale=0.02, size=12)
        assert_allclose(npm(t, y), kern.rhs(t, y), rtol=1e-9, atol=1e-9)


def test_performance_doc_step_counts_match_a_fresh_run():
    """The (c) row of docs/performance.md quotes what the benchmark's fast run does."""
    import re

    doc = (Path(__file__).resolve().parents[1] / "docs" / "performance.md").read_text()
    row = next(ln for ln in doc.splitlines() if ln.startswith("| (c) fast backend, cold"))
    steps, nfev = (int(x.replace(",", "")) for x in re.findall(r"\| ([\d,]+) ", row)[:2])
    r = bc.simulate(
        bc.System(m=1.0, omega_p=24.0, omega_q=20.0),
        bc.Trapezoid(),
        bc.Initial(tip=0.1, p=1e-5, q=1e-5),
        400.0,
        bc.InternalResonanceController(kdp=0.3, kdq=0.3),
        rtol=1e-8,
        atol=1e-11,
        sample_dt=0.01,
    )
    assert (r.stats.steps, r.stats.rhs_evals) == (steps, nfev)
