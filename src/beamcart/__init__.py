"""beamcart: a cantilever beam carrying a traversing spring-mass cart.

Model, simulation and vibration suppression by internal resonance, after the thesis
"Vibration Suppression in a Traversing Mass Cantilever Beam System". All quantities are
nondimensional (eq. 2.1); :class:`Physical` converts from SI. ``docs/architecture.md`` maps the
modules.
"""

from __future__ import annotations


def _key_numba_cache() -> None:
    """Give the compiled code a cache folder of its own per version of the package's sources.

    numba keys a cached function on its own file only, but the compiled loop of ``integrate.py``
    inlines the right-hand side of ``model.py``: after an edit of ``model.py`` alone the stale
    loop would be loaded and run (found in issue #17's work: the step size collapsed). With
    ``NUMBA_CACHE_DIR`` set (the Makefile sets it), the cache goes to a subfolder named by the
    SHA-256 of every module's source, so any edit compiles afresh. Without it, numba keeps its
    cache next to the sources, where an installation or upgrade rewrites every file anyway.
    This runs before any compiled function is defined.
    """
    import hashlib
    import os
    from pathlib import Path

    import numba.core.config

    base = os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        return
    h = hashlib.sha256()
    for f in sorted(Path(__file__).parent.rglob("*.py")):
        h.update(f.relative_to(Path(__file__).parent).as_posix().encode())
        h.update(f.read_bytes())
    numba.core.config.CACHE_DIR = os.path.join(base, f"beamcart-{h.hexdigest()[:16]}")  # type: ignore[attr-defined]


_key_numba_cache()

from . import _moved

_moved.install()

from .control.controllers import ConstantGains as ConstantGains
from .control.controllers import Gains as Gains
from .control.controllers import InternalResonanceController as InternalResonanceController
from .control.controllers import Measurement as Measurement
from .control.controllers import SampledController as SampledController
from .control.tuning import tune as tune
from .core.version import __version__ as __version__
from .model.basis import Basis as Basis
from .model.basis import ModeBasis as ModeBasis
from .model.basis import cantilever as cantilever
from .model.motion import ConstantDeceleration as ConstantDeceleration
from .model.motion import ConstantSpeed as ConstantSpeed
from .model.motion import Stationary as Stationary
from .model.motion import Tabulated as Tabulated
from .model.motion import Trapezoid as Trapezoid
from .model.motion import from_callable as from_callable
from .model.params import Initial as Initial
from .model.params import Physical as Physical
from .model.params import Scales as Scales
from .model.params import System as System
from .solvers.integrate import SolverOptions as SolverOptions
from .solvers.result import Outputs as Outputs
from .solvers.result import Result as Result
from .solvers.result import load as load
from .solvers.simulate import HarmonicForce as HarmonicForce
from .solvers.simulate import simulate as simulate
from .solvers.simulate import simulate_force as simulate_force
from .solvers.simulate import simulate_many as simulate_many

__all__ = [
    "Basis",
    "ConstantDeceleration",
    "ConstantGains",
    "ConstantSpeed",
    "Gains",
    "HarmonicForce",
    "Initial",
    "InternalResonanceController",
    "Measurement",
    "ModeBasis",
    "Outputs",
    "Physical",
    "Result",
    "SampledController",
    "Scales",
    "SolverOptions",
    "Stationary",
    "System",
    "Tabulated",
    "Trapezoid",
    "__version__",
    "cantilever",
    "from_callable",
    "load",
    "simulate",
    "simulate_force",
    "simulate_many",
    "tune",
]


def __getattr__(name: str) -> object:
    """``beamcart.linear`` and the other flat module names of 0.1 (see ``beamcart._moved``)."""
    if name in _moved.MOVED:
        return _moved.moved_module(name)
    raise AttributeError(f"module 'beamcart' has no attribute {name!r}")
