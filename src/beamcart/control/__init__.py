"""Controllers and their registry, tuning, sensors, estimators, response-based tuning.

Layer 4 of 8 (``docs/architecture.md``). ``beamcart.control`` gives the names of
``beamcart.control.controllers`` (as the flat ``beamcart.control`` module of 0.1 did), with
:data:`CONTROLLERS` complete: every controller kind a config accepts.
"""

from .controllers import *  # noqa: F403
from .controllers import __all__ as _controllers_all
from .registry import CONTROLLERS as CONTROLLERS
from .registry import register_controller as register_controller

__all__ = [*_controllers_all, "CONTROLLERS", "register_controller"]
