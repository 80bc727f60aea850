"""The benchmark's NumPy baseline computes the same model as the compiled kernel."""

import sys
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose

import beamcart as bc
from beamcart.model import make_kernel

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
