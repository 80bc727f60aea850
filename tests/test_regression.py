"""Sets 1-4 of Table 4.1 (``examples/setN.toml``) against the runs of the pre-change commit.

Issue #22 moved every module into subpackages, split files and changed how the compiled code is
cached; none of that may change a result. ``tests/data/sets_da71dff.json`` holds the SHA-256 of
the sample times, the tip history and the whole state history of each set, computed at commit
da71dff (the last commit before the move, 2026-12-22) by running the config through
``load_config(...).simulate()``. The test compares bit for bit (the hash), and on a mismatch
says how far the tip moved so a real change can be told from a reordering of arithmetic.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from beamcart.io.config import load_config

ROOT = Path(__file__).resolve().parents[1]
REF = json.loads((ROOT / "tests" / "data" / "sets_da71dff.json").read_text())


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_set_is_bit_for_bit_the_pre_change_run(k):
    ref = REF[f"set{k}"]
    r = load_config(ROOT / "examples" / f"set{k}.toml").simulate()
    assert r.tip.size == ref["n"]
    assert _sha(r.t) == ref["t_sha256"]
    assert _sha(r.tip) == ref["tip_sha256"], (
        f"tip changed: last {r.tip[-1]!r} (was {ref['tip_last']!r}), "
        f"max |tip| {np.abs(r.tip).max()!r} (was {ref['tip_max']!r})"
    )
    assert _sha(r.y) == ref["y_sha256"]
