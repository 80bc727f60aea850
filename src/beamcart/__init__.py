"""beamcart: a cantilever beam carrying a traversing spring-mass cart.

Model, simulation and vibration suppression by internal resonance, after the thesis
"Vibration Suppression in a Traversing Mass Cantilever Beam System". All quantities are
nondimensional (eq. 2.1); :class:`Physical` converts from SI. ``docs/architecture.md`` maps the
modules.
"""

from __future__ import annotations

from .core import jit as _jit

_jit.install()  # numba's cache for beamcart's files (core/jit.py); before any compiled function

from . import _moved

_moved.install()

from .control.controllers import ConstantGains as ConstantGains
from .control.controllers import Gains as Gains
from .control.controllers import InternalResonanceController as InternalResonanceController
from .control.controllers import Measurement as Measurement
from .control.controllers import SampledController as SampledController
from .control.tuning import tune as tune
from .core.memo import clear_caches as clear_caches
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
from .solvers.batch import simulate_many as simulate_many
from .solvers.force import HarmonicForce as HarmonicForce
from .solvers.force import simulate_force as simulate_force
from .solvers.options import SolverOptions as SolverOptions
from .solvers.result import Outputs as Outputs
from .solvers.result import Result as Result
from .solvers.result import load as load
from .solvers.simulate import simulate as simulate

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
    "clear_caches",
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
