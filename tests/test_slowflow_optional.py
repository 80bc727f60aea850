"""SymPy is optional for the slow flow (issue #22): only the engine needs it.

``derive`` and ``modal_table`` say in one line which extra to install when SymPy is missing; the
package imports and the slow flow runs from the stored term table without it. (This file does
not need SymPy, unlike ``test_slowflow.py``: it simulates a missing SymPy with ``None`` in
``sys.modules``.)
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import beamcart as bc
from beamcart.analysis import slowflow as sf


@pytest.mark.parametrize(
    ("name", "call"),
    [
        ("derive", lambda: sf.derive([], [], [])),
        ("modal_table", lambda: sf.modal_table()),
    ],
)
def test_without_sympy_the_engine_names_the_extra_in_one_line(monkeypatch, name, call):
    monkeypatch.setitem(sys.modules, "sympy", None)  # `import sympy` raises ImportError
    with pytest.raises(ImportError) as err:
        call()
    msg = str(err.value)
    assert msg == (
        f"beamcart.analysis.slowflow.{name} needs SymPy, which is not installed: "
        "pip install 'beamcart[derive]'"
    )
    assert err.value.__suppress_context__  # no chained traceback of the failed import


def test_without_sympy_the_slow_flow_runs_from_the_stored_table(monkeypatch):
    monkeypatch.setitem(sys.modules, "sympy", None)
    assert sf.load_table()["modes"] == 3
    r = sf.solve(bc.System(n_modes=2), bc.Stationary(0.9), bc.Initial(tip=1e-3), t_end=20.0)
    assert r.complete and np.all(np.isfinite(r.envelope("tip")))
    assert sf.triad_at_rest(bc.System(n_modes=2), 0.9).omega_low > 0


def test_the_package_imports_without_sympy():
    code = (
        "import sys; sys.modules['sympy'] = None; "
        "import beamcart.analysis.slowflow as sf; print(len(sf.__all__))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(len(sf.__all__))
