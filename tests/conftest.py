"""Shared test set-up: a non-interactive matplotlib.

Compiled code goes where every entry point puts it (``beamcart.core.jit``: the per-user cache,
or ``$BEAMCART_CACHE_DIR``), keyed by the hash of the sources, so the suite reuses what
``make demo`` compiled and never loads code compiled from other sources.
"""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
