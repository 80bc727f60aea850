"""Render time of a 400-time-unit run at the default settings (issue #16: under a minute).

    python benchmarks/bench_animate.py [--gif]

Simulates examples/set2.toml (400 time units), then renders it with ``animate`` at the defaults
(30 fps, 10 time units per second: 1201 frames, 800 x 640 pixels, MP4) and prints the wall time,
split into scene setup + drawing + encoding. ``--gif`` renders the same as a GIF at 10 fps
(401 frames) instead.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from beamcart.io.config import load_config
from beamcart.viz.animate import animate

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--gif", action="store_true")
    args = ap.parse_args()
    r = load_config(ROOT / "examples" / "set2.toml").simulate()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / ("movie.gif" if args.gif else "movie.mp4")
        t0 = time.perf_counter()
        m = animate(r, out, fps=10.0) if args.gif else animate(r, out)
        wall = time.perf_counter() - t0
        size = out.stat().st_size
    print(
        json.dumps(
            {
                "t_end": float(r.t[-1]),
                "format": m.format,
                "frames": m.frames,
                "fps": m.fps,
                "video_s": m.duration,
                "wall_s": round(wall, 2),
                "ms_per_frame": round(1000 * wall / m.frames, 2),
                "bytes": size,
            }
        )
    )


if __name__ == "__main__":
    main()
