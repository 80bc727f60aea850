"""Integration: tableaux, options, compiled loops, backends, the simulators and ``Result``.

Layer 5 of 8 (``docs/architecture.md``). ``beamcart.solvers`` also gives the names of the
tableaux, the solver options and the compiled loop (``tableaux``, ``options``, ``loop``), where
the flat ``beamcart.integrate`` module of 0.1 had them; ``beamcart.integrate`` is this package.
"""

from .loop import *  # noqa: F403
from .loop import __all__ as _loop_all
from .options import *  # noqa: F403
from .options import __all__ as _options_all
from .tableaux import *  # noqa: F403
from .tableaux import __all__ as _tableaux_all

__all__ = [*_tableaux_all, *_options_all, *_loop_all]
