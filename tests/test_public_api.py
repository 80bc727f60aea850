"""The public API of 0.1 still imports and runs after the move into subpackages (issue #22).

* every name of ``beamcart.__all__`` resolves, and the functions and classes run;
* every flat module of 0.1 (``beamcart.linear``, ...) imports, with a ``DeprecationWarning``
  that names the new home, and is the new module itself (attributes and monkeypatching reach
  it);
* the documented submodule functions of 0.1 import from their old and their new paths;
* the controller registry is complete on ``import beamcart``.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import numpy as np
import pytest

import beamcart as bc
from beamcart import _moved

#: Names ``import beamcart as bc`` gave in 0.1 (da71dff), written out: a name dropped from
#: ``__all__`` must fail here, not vanish silently.
API_01 = [
    "Basis", "ConstantDeceleration", "ConstantGains", "ConstantSpeed", "Gains", "HarmonicForce",
    "Initial", "InternalResonanceController", "Measurement", "ModeBasis", "Outputs", "Physical",
    "Result", "SampledController", "Scales", "SolverOptions", "Stationary", "System", "Tabulated",
    "Trapezoid", "__version__", "cantilever", "from_callable", "load", "simulate",
    "simulate_force", "simulate_many", "tune",
]  # fmt: skip

#: Submodule functions the README and docs of 0.1 name, by their 0.1 module.
DOCUMENTED_01 = {
    "linear": ["frequencies", "state_space", "frequency_response", "linear_matrices"],
    "spectral": ["psd", "spectrogram", "resample", "label_peaks"],
    "metrics": ["envelope", "settling_time", "envelope_at"],
    "config": ["load_config", "parse_config", "RunConfig", "dump_toml"],
    "design": ["optimize_gains", "evaluate", "minimize"],
    "slowflow": ["solve", "modal_coefficients", "derive", "Triad"],
    "sweep": ["run_sweep", "load_sweep"],
    "tuning": ["tune", "tuning_curve"],
    "basis": ["cantilever", "make_basis", "tabulate"],
    "motion": ["motion_from_dict", "MOTIONS"],
    "response": ["ResponseTunedController", "model_targets"],
    "sensors": ["Sensors"],
    "references": [],
    "reproduce": ["CASES"],
    "cli": ["main"],
}


def test_every_01_name_is_still_exported():
    assert set(API_01) <= set(bc.__all__)
    for name in bc.__all__:
        assert getattr(bc, name) is not None, name
    assert callable(bc.clear_caches)


def test_the_01_entry_points_still_run():
    r = bc.simulate(bc.System(n_modes=2), bc.Stationary(1.0), bc.Initial(tip=1e-3), t_end=2.0)
    assert r.t[-1] == 2.0 and np.all(np.isfinite(r.tip))
    case = {"system": bc.System(n_modes=2), "motion": bc.Stationary(1.0)}
    many = bc.simulate_many([{**case, "t_end": 1.0}, {**case, "t_end": 2.0}])
    assert [m.t[-1] for m in many] == [1.0, 2.0]
    assert bc.tune(bc.System(m=0.1), s=0.9).omega_q > 0


#: The public names of the flat ``beamcart.integrate`` of 0.1 (da71dff), written out: split into
#: ``solvers.tableaux``, ``options`` and ``loop``, its old name gives ``beamcart.solvers``.
INTEGRATE_01 = [
    "BACKENDS", "C_BUDGET", "DOP853", "ERROR_DOP853", "ERROR_RMS", "LANE_FIELDS", "LoopOptions",
    "LoopTableau", "LoopWork", "MAX_STEPS", "METHODS", "RK45", "RKF45", "RUN_DIVERGED", "RUN_DONE",
    "RUN_MAX_STEPS", "RUN_NONFINITE", "RUN_PAUSED", "RUN_SINGULAR", "RUN_STEP_TOO_SMALL",
    "SEPARATION_ACTIONS", "SciPyRKF45", "SolverOptions", "TABLEAUX", "Tableau", "pack_lanes",
    "rk_run", "rk_run_many", "rk_sampled", "rooted_trees", "scipy_solver_class",
]  # fmt: skip


def test_every_name_of_the_01_integrate_module_is_still_there():
    from beamcart.solvers import loop, options, tableaux

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        old = importlib.import_module("beamcart.integrate")
    homes = [vars(m) for m in (tableaux, options, loop)]
    for name in INTEGRATE_01:
        assert name in old.__all__, name
        home = [h[name] for h in homes if name in h]
        assert len(home) >= 1 and getattr(old, name) is home[0], name
    assert old.SolverOptions is bc.SolverOptions


@pytest.mark.parametrize("old", sorted(_moved.MOVED))
def test_a_flat_01_module_imports_with_a_warning_and_is_the_new_module(old):
    new = importlib.import_module(f"beamcart.{_moved.MOVED[old]}")
    sys.modules.pop(f"beamcart.{old}", None)
    with pytest.warns(
        DeprecationWarning, match=f"beamcart.{old} moved to beamcart.{_moved.MOVED[old]}"
    ):
        mod = importlib.import_module(f"beamcart.{old}")
    assert mod is new
    assert mod.__spec__.name == new.__name__  # the real module keeps its own spec
    # the import system set bc.<old> to the module; the attribute form warns by itself too
    vars(bc).pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"beamcart.{old} moved"):
        assert getattr(bc, old) is new


@pytest.mark.parametrize("old", sorted(DOCUMENTED_01))
def test_documented_01_functions_import_from_old_and_new_paths(old):
    new = importlib.import_module(f"beamcart.{_moved.MOVED[old]}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        mod = importlib.import_module(f"beamcart.{old}")
    for name in DOCUMENTED_01[old]:
        assert getattr(mod, name) is getattr(new, name), name


def test_model_and_control_still_give_the_names_of_their_01_modules():
    from beamcart.control import CONTROLLERS, InternalResonanceController, register_controller
    from beamcart.model import DIAG_COLUMNS, PAR_FIELDS, make_kernel

    assert callable(make_kernel) and callable(register_controller)
    assert "tip" in DIAG_COLUMNS and len(PAR_FIELDS) > 0
    assert CONTROLLERS["internal_resonance"] is InternalResonanceController


def test_the_registry_is_complete_on_import_beamcart_alone():
    # a fresh interpreter: nothing but `import beamcart` (in 0.1, response_tuned appeared only
    # after beamcart.config was imported)
    code = "import beamcart; from beamcart.control import CONTROLLERS; print(sorted(CONTROLLERS))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['constant', 'internal_resonance', 'response_tuned']"
    from beamcart.io.config import (
        _CONTROLLER_KEYS,  # noqa: F401  (the config reads that registry)
        parse_config,
    )

    for kind in ("constant", "internal_resonance", "response_tuned"):
        assert parse_config({"system": {}, "controller": {"kind": kind}}).controller.kind == kind


def test_import_beamcart_leaves_numba_settings_alone():
    code = (
        "import numba.core.config as c; before = (c.CACHE_DIR, c.DISABLE_JIT);"
        "import beamcart; print(before == (c.CACHE_DIR, c.DISABLE_JIT))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_an_unwritable_cache_folder_is_said_once_at_import(tmp_path):
    bad = tmp_path / "afile"
    bad.write_text("not a folder")
    env = {**__import__("os").environ, "BEAMCART_CACHE_DIR": str(bad)}
    out = subprocess.run(
        [sys.executable, "-c", "import beamcart"], capture_output=True, text=True, env=env
    )
    assert out.returncode == 0
    assert out.stderr.count("cannot write the compiled-code cache") == 1
