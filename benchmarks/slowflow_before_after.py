"""Compare this checkout's slow flow with an older checkout's: same inputs, arrays side by side.

Each version runs in its own process (``PYTHONPATH`` = its ``src``, its own numba cache) and
saves, for Set 1 and Set 2 (``examples/set*.toml``) under the default settings, ``integrator=
"rk4"`` (where the older version has it; otherwise its only integrator) and ``damped_rates=True``,
the complex amplitudes ``A`` and the three envelopes. Printed: the largest difference of each,
relative to its largest magnitude, and whether the node times agree. A kernel rewrite that keeps
the arithmetic gives rounding-level differences (1e-15); a change of method gives more.

    git worktree add /tmp/bc-before <commit>
    .venv/bin/python benchmarks/slowflow_before_after.py --old-src /tmp/bc-before/src
"""

from __future__ import annotations

import argparse
import inspect
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = {"default": {}, "rk4": {"integrator": "rk4"}, "damped_rates": {"damped_rates": True}}


def worker(out: str) -> None:
    """Run in a worker process: solve every case and save the arrays to ``out`` (``.npz``)."""
    from beamcart.analysis import slowflow as sf
    from beamcart.io.config import load_config

    has_integrator = "integrator" in inspect.signature(sf.solve).parameters
    arrays = {}
    for name in ("set1", "set2"):
        cfg = load_config(ROOT / "examples" / f"{name}.toml")
        a = (cfg.plant_system, cfg.motion, cfg.initial, cfg.bound_controller, cfg.t_end)
        for v, kw in VARIANTS.items():
            if "integrator" in kw and not has_integrator:
                kw = {}
            r = sf.solve(*a, **kw)
            arrays[f"{name}/{v}/t"] = r.t
            arrays[f"{name}/{v}/A"] = r.A
            for g in sf.SIGNALS:
                arrays[f"{name}/{v}/env_{g}"] = r.envelope(g)
    np.savez(out, **arrays)


def run(src: Path, out: Path) -> None:
    env = {
        **os.environ,
        "PYTHONPATH": str(src),
        "NUMBA_CACHE_DIR": str(out.with_suffix(".numba")),
    }
    subprocess.run([sys.executable, __file__, "--worker", str(out)], env=env, check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--old-src", type=Path, help="the older checkout's src folder")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker)
        return 0
    if args.old_src is None or not (args.old_src / "beamcart").is_dir():
        ap.error("--old-src must be a folder holding the older beamcart package")
    with tempfile.TemporaryDirectory() as d:
        old, new = Path(d) / "old.npz", Path(d) / "new.npz"
        run(args.old_src.resolve(), old)
        run(ROOT / "src", new)
        a, b = np.load(old), np.load(new)
        worst = 0.0
        for k in a.files:
            if k.endswith("/t"):
                same = a[k].shape == b[k].shape and np.array_equal(a[k], b[k])
                print(f"{k}: node times {'equal' if same else 'differ'}")
                continue
            if a[k].shape != b[k].shape:  # other nodes: a change of method or step
                print(f"{k}: other nodes, {a[k].shape[0]} against {b[k].shape[0]}")
                continue
            rel = float(np.max(np.abs(a[k] - b[k])) / np.max(np.abs(a[k])))
            worst = max(worst, rel)
            print(f"{k}: {rel:.1e}")
        print(f"largest relative difference where the nodes are the same: {worst:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
