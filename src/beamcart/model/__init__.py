"""The model: inputs, supports, mode shapes, motion, the kernel and its linearisation.

``System`` and ``Initial``, the modes of every support, cart motion, the one compiled
right-hand side ``M x'' = f`` of every formulation, and its linearisation.

Layer 2 of 8 (``docs/architecture.md``). ``beamcart.model`` also gives the names of the kernel
module (``beamcart.model.kernel``), where the flat ``beamcart.model`` module of 0.1 had them.
"""

from .kernel import *  # noqa: F403
from .kernel import __all__ as __all__
