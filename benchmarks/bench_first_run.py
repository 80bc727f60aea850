"""The first `beamcart run` in a new shell: cold (empty compiled-code cache) and warm (issue #22).

Each measurement is a new process (`python -m beamcart run CONFIG --out DIR --force`), so it
pays for the interpreter, the imports, loading or compiling the kernels, the run and the
writing of its outputs, as a user's first command does. Three cases, in one run of this script:

* ``cold``: ``BEAMCART_CACHE_DIR`` set to an empty folder: everything compiles;
* ``warm``: the same folder again: everything loads from the cache (what a new shell sees after
  ``make demo``, which fills the per-user cache);
* ``import``: ``python -c "import beamcart.apps.cli"`` alone, the floor under ``warm``.

Also, with ``--compiled``, which compiled functions the cold run compiles and for how long
(numba's compile events, the function's own time without its callees). Prints the load average
before and after, since every number here moves with the machine's load.

    .venv/bin/python benchmarks/bench_first_run.py [--config examples/set2.toml] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PROFILE = r"""
import sys, time
from collections import defaultdict
from numba.core import event
class L(event.Listener):
    def __init__(self):
        self.stack, self.own = [], defaultdict(float)
    def on_start(self, e):
        f = e.data["dispatcher"].py_func
        self.stack.append([f"{f.__module__}.{f.__qualname__}", time.perf_counter(), 0.0])
    def on_end(self, e):
        name, t0, child = self.stack.pop()
        dt = time.perf_counter() - t0
        self.own[name] += dt - child
        if self.stack:
            self.stack[-1][2] += dt
lis = L()
event.register("numba:compile", lis)
from beamcart.apps.cli import main
rc = main(sys.argv[1:])
for k, v in sorted(lis.own.items(), key=lambda kv: -kv[1])[:25]:
    print(f"{v:7.2f} s  {k}")
print(f"{sum(lis.own.values()):7.2f} s  in all")
"""


def _timed(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="examples/set2.toml")
    ap.add_argument("--repeat", type=int, default=3, help="cold/warm pairs (each cold is fresh)")
    ap.add_argument("--compiled", action="store_true", help="list what a cold run compiles")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    rows: dict[str, list[float]] = {"cold": [], "warm": [], "import": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "out")
        run = [sys.executable, "-m", "beamcart", "run", args.config, "--out", out, "--force"]
        for i in range(args.repeat):
            env = dict(os.environ, BEAMCART_CACHE_DIR=str(Path(tmp) / f"cache{i}"))
            env.pop("NUMBA_CACHE_DIR", None)
            rows["cold"].append(_timed(run, env))
            rows["warm"].append(_timed(run, env))
            rows["import"].append(_timed([sys.executable, "-c", "import beamcart.apps.cli"], env))
        if args.compiled:
            env = dict(os.environ, BEAMCART_CACHE_DIR=str(Path(tmp) / "profile"))
            res = subprocess.run(
                [sys.executable, "-c", PROFILE, "run", args.config, "--out", out, "--force"],
                env=env, capture_output=True, text=True, check=True, cwd=ROOT,
            )  # fmt: skip
            print("what a cold run compiles (own time, without callees):")
            print("\n".join(res.stdout.splitlines()[-26:]))
    print(f"{'case':<8} {'best':>7} {'median':>7} {'worst':>7}   (s, wall, new process each)")
    for k, v in rows.items():
        v = sorted(v)
        print(f"{k:<8} {v[0]:7.2f} {v[len(v) // 2]:7.2f} {v[-1]:7.2f}")
    med = {k: sorted(v)[len(v) // 2] for k, v in rows.items()}
    print(f"cold / warm (medians): {med['cold'] / med['warm']:.1f}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
