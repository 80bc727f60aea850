"""Shared test set-up: numba's cache in a writable folder, a non-interactive matplotlib."""

import os
from pathlib import Path

os.environ.setdefault(
    "NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".cache" / "numba")
)
os.environ.setdefault("MPLBACKEND", "Agg")
