"""Where the flat modules of beamcart 0.1 went, and the hook that keeps their old names.

Issue #22 moved them into subpackages; the old names still import, with a
:class:`DeprecationWarning`.

``import beamcart.linear`` (or ``from beamcart import linear``) gives the module
``beamcart.model.linear`` itself, so attributes and monkeypatching reach the real module. The
hook answers only for the names in :data:`MOVED`; it sits outside the layers, like
``__init__``. The old names will be removed in beamcart 0.4.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType
from typing import Any

#: Old flat module -> its home since 0.2. ``beamcart.model`` and ``beamcart.control`` are
#: subpackages now; they still give the names the flat modules had (see their docstrings).
#: ``beamcart.integrate`` was split into ``solvers.tableaux``, ``options`` and ``loop``: its old
#: name gives the package ``beamcart.solvers``, which re-exports their names.
MOVED = {
    "version": "core.version",
    "fileio": "core.fileio",
    "executors": "core.executors",
    "params": "model.params",
    "piecewise": "model.piecewise",
    "basis": "model.basis",
    "motion": "model.motion",
    "exact": "model.exact",
    "linear": "model.linear",
    "plots": "viz.plots",
    "animate": "viz.animate",
    "tuning": "control.tuning",
    "sensors": "control.sensors",
    "estimate": "control.estimate",
    "response": "control.response",
    "integrate": "solvers",
    "result": "solvers.result",
    "references": "analysis.references",
    "spectral": "analysis.spectral",
    "metrics": "analysis.metrics",
    "design": "analysis.design",
    "slowflow": "analysis.slowflow",
    "config": "io.config",
    "sweep": "io.sweep",
    "report": "apps.report",
    "reproduce": "apps.reproduce",
    "explore": "apps.explore",
    "cli": "apps.cli",
}


def moved_module(old: str) -> ModuleType:
    """Return the module that ``beamcart.<old>`` names now, with a DeprecationWarning."""
    warnings.warn(_message(old), DeprecationWarning, stacklevel=3)
    return importlib.import_module(f"beamcart.{MOVED[old]}")


def _message(old: str) -> str:
    return (
        f"beamcart.{old} moved to beamcart.{MOVED[old]} in beamcart 0.2; the old name goes in 0.4"
    )


class _Loader(importlib.abc.Loader):
    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = moved_module(spec.name.rpartition(".")[2])
        spec.loader_state = module.__spec__  # the import system overwrites it: put it back
        return module

    def exec_module(self, module: ModuleType) -> None:
        spec = module.__spec__
        if spec is not None and spec.loader_state is not None:
            module.__spec__ = spec.loader_state

    def get_code(self, fullname: str) -> Any:
        """``python -m beamcart.<old>``: run the new module as ``__main__`` (with the warning)."""
        old = fullname.rpartition(".")[2]
        new = f"beamcart.{MOVED[old]}"
        warnings.warn(_message(old), DeprecationWarning, stacklevel=2)
        src = f"import runpy\nrunpy.run_module({new!r}, run_name='__main__', alter_sys=True)\n"
        return compile(src, f"<{fullname}, moved to {new}>", "exec")

    def is_package(self, fullname: str) -> bool:
        """Say that an old flat name is a module, never a package."""
        return False


class MovedFinder(importlib.abc.MetaPathFinder):
    """Finds ``beamcart.<old>`` for the names of :data:`MOVED` (and nothing else)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        pkg, _, old = fullname.rpartition(".")
        if pkg != "beamcart" or old not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Loader())


def install() -> None:
    """Put :class:`MovedFinder` on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedFinder())
