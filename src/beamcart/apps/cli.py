"""Command-line interface: ``beamcart <command> ...`` (``beamcart --help``).

Each subcommand has an ``_add_<name>`` (arguments) and a ``_cmd_<name>`` (handler). A handler
parses, calls one library function (:mod:`beamcart.io.jobs`,
:func:`beamcart.apps.reproduce.reproduce_to`, :func:`beamcart.apps.explore.serve`), prints what
it returns and chooses the exit status: this is the only module that knows exit codes. Errors
in the input (a bad config, a bad value: a ``ValueError`` of the library) print one line
``beamcart: error: ...`` and exit with status 2, without a traceback and without writing
anything. A full disk (:class:`~beamcart.core.fileio.DiskFullError`) prints its one line and
exits with status 1; the library has removed its temporaries and kept the earlier output.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..model.linear import MODELS
from ..model.params import FORMULATIONS

__all__ = ["main"]

EXIT_OK = 0
EXIT_RUN_FAILED = 1  # the integration stopped early (partial output written, marked)
EXIT_USAGE = 2


def _log(args: argparse.Namespace, msg: str, level: int = 1) -> None:
    """Print to stderr unless --quiet (level 1) / only with --verbose (level 2)."""
    verbosity = 0 if args.quiet else (2 if args.verbose else 1)
    if level <= verbosity:
        print(msg, file=sys.stderr)


def _logger(args: argparse.Namespace, level: int = 1) -> Callable[[str], None]:
    """Return the ``log`` a library function gets: :func:`_log` at ``level``."""
    return lambda msg: _log(args, msg, level)


def _tty(args: argparse.Namespace) -> bool:
    """Whether to draw progress bars: not --quiet, and stderr is a terminal."""
    return not args.quiet and sys.stderr.isatty()


# ----------------------------------------------------------------------------------- run
def _add_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="TOML run config (see examples/)")
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument("--force", action="store_true", help="replace an existing output directory")
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    p.add_argument(
        "--at",
        type=float,
        action="append",
        default=[],
        metavar="X",
        help="also write the beam signals of [outputs] at x = X (units of l; metres for an SI "
        "config); repeatable",
    )


def _cmd_run(args: argparse.Namespace) -> int:
    from ..io.jobs import run

    job = run(
        args.config,
        args.out,
        args.force,
        at=args.at,
        plot=not args.no_plot,
        progress=_tty(args),
        log=_logger(args),
    )
    st = job.result.stats
    _log(
        args,
        f"config sha256 {job.config.digest()}; solver: {st.message}, {st.rejected} rejected "
        f"steps, setup {st.setup_time:.3f} s, integration {st.wall_time:.3f} s",
        level=2,
    )
    _log(
        args,
        f"wrote {job.dest}/ ({', '.join(job.files)}) in {job.wall_time:.2f} s: {st.steps} steps, "
        f"{st.rhs_evals} RHS evaluations",
    )
    if not job.result.complete:
        print(
            f"beamcart: run stopped early: {st.message} (partial result written, marked "
            "incomplete)",
            file=sys.stderr,
        )
        return EXIT_RUN_FAILED
    return EXIT_OK


# ------------------------------------------------------------------------------ validate
def _add_validate(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="TOML run config or sweep spec to check")


def _cmd_validate(args: argparse.Namespace) -> int:
    from ..io.jobs import validate

    found = validate(args.config)
    if found.sweep is not None:
        sw = found.sweep
        _log(args, f"{args.config}: ok, sweep of {len(sw.runs)} runs (sha256 {sw.digest()[:12]})")
        return EXIT_OK
    cfg = found.config
    assert cfg is not None
    sc = cfg.scales
    t_end = f"{cfg.t_end:g}" if sc is None else f"{cfg.t_end * sc.time:g} s"
    _log(args, f"{args.config}: ok (t_end = {t_end}, sha256 {cfg.digest()[:12]})")
    if found.defaults:
        note = " (nondimensional: not converted from SI)"
        used = [f"[{sec}] {k} = {v!r}" + (note if nc else "") for sec, k, v, nc in found.defaults]
        _log(args, "defaults used: " + "; ".join(used))
    return EXIT_OK


# ---------------------------------------------------------------------------------- tune
def _add_tune(p: argparse.ArgumentParser) -> None:
    p.add_argument("--m", type=float, required=True, help="mass ratio m")
    p.add_argument("--s", type=float, help="cart position (single-point tuning)")
    p.add_argument("--sdot", type=float, default=0.0, help="cart speed s' (default 0)")
    p.add_argument("--sddot", type=float, default=0.0, help="cart acceleration s'' (default 0)")
    p.add_argument(
        "--model",
        choices=MODELS,
        default=MODELS[0],
        help="tuning model (default one_mode, as the thesis)",
    )
    p.add_argument("--n-modes", type=int, default=4, help="modes for --model n_mode")
    p.add_argument("--formulation", choices=FORMULATIONS, default=FORMULATIONS[0])
    p.add_argument(
        "--profile",
        choices=("trapezoid",),
        help="tune along a motion profile (default trapezoid t1=100, t2=300, t3=400)",
    )
    p.add_argument("--dt", type=float, default=1.0, help="time step of the tuning curve")
    p.add_argument("--out", help="with --profile: directory for CSV, NetCDF and figure")
    p.add_argument("--force", action="store_true", help="replace an existing --out directory")
    p.add_argument("--json", action="store_true", help="print JSON")


def _cmd_tune(args: argparse.Namespace) -> int:
    from ..io.jobs import tune

    job = tune(
        args.m,
        s=args.s,
        sdot=args.sdot,
        sddot=args.sddot,
        model=args.model,
        n_modes=args.n_modes,
        formulation=args.formulation,
        profile=args.profile,
        dt=args.dt,
        out=args.out,
        force=args.force,
    )
    t, curve = job.point, job.curve
    if t is not None and args.json:
        print(json.dumps(t.to_dict(), indent=2))
    elif t is not None:
        print(f"s = {t.s:g}, s' = {t.sdot:g}, s'' = {t.sddot:g}, m = {t.m:g} ({t.model})")
        print(f"  omega_q* = {t.omega_q:.10g}")
        print(f"  omega_p  = {t.omega_p:.10g}   (= 2 Omega_3)")
        print(f"  Omega_2  = {t.omega2:.10g}")
        print(f"  Omega_3  = {t.omega3:.10g}")
        print(f"  sigma    = {t.sigma:.10g}")
    elif args.json or not args.out:
        keys = ("x", "s", "omega_q", "omega_p", "omega2", "omega3", "sigma")
        print(json.dumps({k: getattr(curve, k).tolist() for k in keys}))
    if job.dest is not None:
        _log(args, f"wrote {job.dest}/ ({', '.join(job.files)})")
    return EXIT_OK


# --------------------------------------------------------------------------- frequencies
def _add_frequencies(p: argparse.ArgumentParser) -> None:
    p.add_argument("--m", type=float, required=True, help="mass ratio m")
    p.add_argument("--s", type=float, required=True, help="cart position")
    p.add_argument("--omega-q", type=float, required=True, help="q spring frequency")
    p.add_argument(
        "--omega-p", type=float, default=None, help="p spring frequency (default 2 x omega-q)"
    )
    p.add_argument("--sdot", type=float, default=0.0)
    p.add_argument("--sddot", type=float, default=0.0)
    p.add_argument("--n-modes", type=int, default=4)
    p.add_argument("--formulation", choices=FORMULATIONS, default=FORMULATIONS[0])
    p.add_argument("--json", action="store_true", help="print JSON")


def _cmd_frequencies(args: argparse.Namespace) -> int:
    from ..io.jobs import frequencies

    job = frequencies(
        args.m,
        args.s,
        args.omega_q,
        args.omega_p,
        sdot=args.sdot,
        sddot=args.sddot,
        n_modes=args.n_modes,
        formulation=args.formulation,
    )
    f, system = job.frequencies, job.system
    if args.json:
        print(json.dumps(f.to_dict(), indent=2))
        return EXIT_OK
    print(
        f"n = {system.n_modes} modes, m = {system.m:g}, s = {args.s:g}, omega_p = "
        f"{system.omega_p:g}, omega_q = {args.omega_q:g}"
    )
    for i, (w, d) in enumerate(zip(f.omega, f.decay, strict=True), 1):
        tag = {f.omega1: " Omega_1 (p)", f.omega2: " Omega_2", f.omega3: " Omega_3"}.get(w, "")
        print(f"  {i:2d}: {w:14.10g}   decay {d:+.3e}{tag}")
    print(f"  sigma = Omega_2 - Omega_3 = {f.sigma:.10g}")
    return EXIT_OK


# ----------------------------------------------------------------------------- reproduce
def _add_reproduce(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", default="out/reproduce", help="output directory (default out/reproduce)"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="shorter FFTs and default tolerance (every figure is still made)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing output directory")


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce_to

    summary = reproduce_to(
        args.out, args.force, quick=args.quick, progress=lambda m: _log(args, f"  {m}")
    )
    dest = Path(args.out)
    _log(
        args,
        f"wrote {dest}/: {len(summary['figures'])} figures, summary.json, report.html "
        f"({summary['wall_time_s']:.1f} s)",
    )
    sup = summary["suppression"]["lagrangian"]
    r200 = sup["tip_envelope_ratio_t200"]
    if r200 is None:  # the tuned envelope is below the noise floor: only a lower bound
        bound = sup["tip_envelope"]["200"].get("lower_bound")
        r200_text = f">= {bound:.3g} (tuned envelope below the noise floor)" if bound else "n/a"
    else:
        r200_text = f"{r200:.3g}"
    _log(
        args,
        f"suppression (tip envelope at t = 200, detuned / tuned, same damping): "
        f"{r200_text}; open {dest / 'report.html'}",
    )
    return EXIT_OK


# -------------------------------------------------------------------------------- design
def _add_design(p: argparse.ArgumentParser) -> None:
    from ..analysis.design import CONSTRAINTS, DEFAULT_BOUNDS, LOCAL_METHODS, OBJECTIVES
    from ..core.executors import EXECUTORS
    from ..io.config import DESIGN_SI_KINDS, SI_UNITS

    p.add_argument("config", help="run config (TOML): the plant, motion, start and controller")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--objective", choices=OBJECTIVES, default=OBJECTIVES[0])
    p.add_argument(
        "--objective-time",
        type=float,
        default=None,
        help="time of the tip_envelope objective (default 200 or the run's end if earlier; s "
        "with [physical])",
    )
    default = " ".join(f"{k}={lo:g}:{hi:g}" for k, (lo, hi) in DEFAULT_BOUNDS.items())
    p.add_argument(
        "--bounds",
        nargs="+",
        metavar="NAME=LO:HI",
        default=None,
        help=f"design variables and their ranges (default {default}; kdp, kdq in N s/m with "
        "[physical]; also detune_p, detune_q)",
    )
    for name in CONSTRAINTS:  # --max-<name>, in its SI unit with [physical]
        unit = SI_UNITS[DESIGN_SI_KINDS[name]]
        p.add_argument(
            f"--max-{name.replace('_', '-')}",
            type=float,
            default=None,
            help=f"upper limit on the peak {name.replace('_', ' ')} ({unit} with [physical])",
        )
    p.add_argument(
        "--grid", type=int, default=None, help="global grid points per variable (default 9)"
    )
    p.add_argument("--samples", type=int, default=None, help="a Sobol sample instead of the grid")
    p.add_argument(
        "--local",
        choices=["auto", *[m for m in LOCAL_METHODS if m], "none"],
        default="auto",
        help="local refinement (auto: cobyqa for beam_energy, else nelder-mead)",
    )
    p.add_argument("--executor", choices=EXECUTORS, default="process")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:port)")
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: CPU count)"
    )
    p.add_argument("--no-plot", action="store_true", help="skip the figures")
    p.add_argument("--force", action="store_true", help="replace an earlier design folder")


def _cmd_design(args: argparse.Namespace) -> int:
    from ..analysis.design import CONSTRAINTS
    from ..io.jobs import design

    limits = {k: getattr(args, f"max_{k}") for k in CONSTRAINTS}
    job = design(
        args.config,
        args.out,
        args.force,
        objective=args.objective,
        objective_time=args.objective_time,
        bounds=args.bounds,
        constraints={k: v for k, v in limits.items() if v is not None},
        grid=args.grid,
        samples=args.samples,
        local=args.local,
        executor=args.executor,
        scheduler=args.scheduler,
        workers=args.workers,
        plot=not args.no_plot,
        progress=_tty(args),
        log=_logger(args),
        detail=_logger(args, level=2),
    )
    u, d = job.units, job.design
    opt = ", ".join(f"{k} = {v:.4g}" + (f" {u[k]}" if u[k] else "") for k, v in job.optimum.items())
    _log(
        args,
        f"optimum {opt}: {d.objective} = {d.value:.4g}; {len(d.points)} runs in "
        f"{d.timings['total']:.1f} s; wrote {job.dest}/",
    )
    if not d.feasible:  # a script must be able to tell: exit 1, also with --quiet
        print(
            "beamcart: error: no design within the bounds meets the limits; design.json holds "
            "the least violating one (feasible = false)",
            file=sys.stderr,
        )
        return EXIT_RUN_FAILED
    return EXIT_OK


# --------------------------------------------------------------------------------- sweep
def _add_sweep(p: argparse.ArgumentParser) -> None:
    from ..core.executors import EXECUTORS

    p.add_argument("spec", help="sweep TOML ([base] config + [grid] or [[runs]])")
    p.add_argument("--out", required=True, help="sweep directory (resumed if it exists)")
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="dask",
        help="where runs execute (default dask: a LocalCluster unless --scheduler)",
    )
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:port)")
    p.add_argument(
        "--scheduler-timeout",
        type=float,
        default=10.0,
        help="seconds to wait for --scheduler to answer before giving up (default 10)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,  # jobs.default_workers()
        help="worker processes for process/dask (default: CPU count)",
    )
    p.add_argument("--force", action="store_true", help="discard an existing sweep directory")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..io.jobs import sweep
    from ..io.sweep import SweepInterrupted

    try:
        job = sweep(
            args.spec,
            args.out,
            args.force,
            executor=args.executor,
            workers=args.workers,
            scheduler=args.scheduler,
            scheduler_timeout=args.scheduler_timeout,
            progress=_tty(args),
            log=_logger(args),
        )
    except SweepInterrupted as exc:  # like `beamcart run`: one line, exit 1, records kept
        done = f"{exc.done} of {exc.total} runs done"
        if exc.rebuilding:
            why = f"nothing replaced: with --force {exc.out} changes only when the whole sweep "
            print(f"beamcart: interrupted ({done}; {why}completes)", file=sys.stderr)
        else:
            print(f"beamcart: interrupted ({done}; run the same command again to resume)",
                  file=sys.stderr)  # fmt: skip
        return EXIT_RUN_FAILED
    info = job.info
    _log(
        args,
        f"wrote {job.dest}/table.nc and table.csv: {info['runs']} runs ({info['ran']} run now, "
        f"{info['skipped']} resumed, {info['failed']} incomplete) in {info['wall_time_s']:.1f} s",
    )
    if info["failed"]:
        print(
            f"beamcart: {info['failed']} of {info['runs']} runs did not complete (see the "
            "'message' column of table.csv)",
            file=sys.stderr,
        )
        return EXIT_RUN_FAILED
    return EXIT_OK


# ---------------------------------------------------------------------------------- plot
def _add_plot(p: argparse.ArgumentParser) -> None:
    p.add_argument("response", help="a response.nc written by `beamcart run`")
    p.add_argument("--out", help="PNG to write (default: <response>.png beside the file)")
    p.add_argument("--force", action="store_true", help="replace an existing PNG")
    p.add_argument("--title", help="figure title (default: the file name)")


def _cmd_plot(args: argparse.Namespace) -> int:
    from ..io.jobs import plot

    dest = plot(args.response, args.out, args.force, title=args.title)
    _log(args, f"wrote {dest}")
    return EXIT_OK


# ------------------------------------------------------------------------------- animate
def _add_animate(p: argparse.ArgumentParser) -> None:
    from ..viz.animate import DEFAULT_FPS, DEFAULT_SPEED

    p.add_argument("response", help="a response.nc written by `beamcart run`")
    p.add_argument("--out", required=True, help="movie to write: *.mp4 (ffmpeg) or *.gif (Pillow)")
    p.add_argument(
        "--fps",
        type=float,
        default=DEFAULT_FPS,
        help=f"frames per second (default {DEFAULT_FPS:g})",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=None,
        help=f"time units per second of video (default {DEFAULT_SPEED:g})",
    )
    p.add_argument("--frames", type=int, default=None, help="number of frames (instead of --speed)")
    p.add_argument(
        "--exaggerate",
        default="auto",
        metavar="auto|X",
        help="factor on every drawn displacement (default auto; shown on each frame)",
    )
    p.add_argument("--start", type=float, default=None, help="first time shown (default 0)")
    p.add_argument("--stop", type=float, default=None, help="last time shown (default the end)")
    p.add_argument("--title", help="title on every frame (default: the run's controller)")
    p.add_argument("--force", action="store_true", help="replace a movie beamcart wrote")


def _cmd_animate(args: argparse.Namespace) -> int:
    from ..io.jobs import animate

    movie = animate(
        args.response,
        args.out,
        args.force,
        fps=args.fps,
        speed=args.speed,
        frames=args.frames,
        exaggerate=args.exaggerate,
        start=args.start,
        stop=args.stop,
        title=args.title,
        progress=_tty(args),
        log=_logger(args),
    )
    _log(
        args,
        f"wrote {Path(args.out)}: {movie.frames} frames, {movie.duration:.2f} s at "
        f"{movie.fps:.4g} fps, {movie.speed:.3g} time units per second, displacements x "
        f"{movie.exaggeration:g} ({movie.render_time:.1f} s)",
    )
    return EXIT_OK


# ------------------------------------------------------------------------------- explore
def _add_explore(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "config",
        nargs="?",
        help="run config (TOML) to start from (default: Set 2 of Table 4.1, examples/set2.toml)",
    )
    p.add_argument("--port", type=int, default=8050, help="TCP port (default 8050)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to bind (default 127.0.0.1: this machine only; anything else exposes "
        "the app to the network)",
    )


def _cmd_explore(args: argparse.Namespace) -> int:
    from .explore import serve

    serve(args.config or None, host=args.host, port=args.port, log=_logger(args))
    _log(args, "explorer stopped")
    return EXIT_OK


# ---------------------------------------------------------------------------------- main


def _add_slowflow(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="run config (TOML): the plant, motion, start and controller")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--force", action="store_true", help="replace an existing output directory")
    p.add_argument(
        "--no-full",
        action="store_true",
        help="skip the full simulation (no overlay, no full-model timing)",
    )
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    p.add_argument(
        "--band",
        type=float,
        default=0.25,
        help="resonance band of the kept terms, rad/tau (default 0.25)",
    )


def _cmd_slowflow(args: argparse.Namespace) -> int:
    from ..io.jobs import slowflow

    job = slowflow(
        args.config,
        args.out,
        args.force,
        full=not args.no_full,
        plot=not args.no_plot,
        band=args.band,
        log=_logger(args),
    )
    _log(args, f"{job.timing}; wrote {job.dest}")
    return EXIT_OK


# ---------------------------------------------------------------------------------- warm
def _add_warm(p: argparse.ArgumentParser) -> None:
    del p  # no arguments: it compiles every kernel a session may use


def _cmd_warm(args: argparse.Namespace) -> int:
    from .warm import warm

    def show(name: str, seconds: float) -> None:
        if not args.quiet:
            print(f"  {seconds:6.1f} s  {name}", flush=True)

    report = warm(show)
    if not args.quiet:
        print(f"compiled-code cache ready in {report.total:.1f} s")
    return EXIT_OK


_EXAMPLES = {
    "run": "beamcart run examples/set2.toml --out out/set2",
    "validate": "beamcart validate examples/set2.toml",
    "tune": (
        "beamcart tune --m 0.1 --s 0.9 --sdot 0.00333\n"
        "  beamcart tune --m 1 --profile trapezoid --out out/tuning"
    ),
    "reproduce": "beamcart reproduce --quick --out out/demo",
    "warm": "beamcart warm",
    "sweep": "beamcart sweep examples/sweep_gains.toml --out out/sweep --workers 2",
    "frequencies": "beamcart frequencies --m 1 --s 0.5 --omega-q 2.4 --omega-p 4.2 --n-modes 8",
    "plot": "beamcart plot out/set2/response.nc --out set2.png",
    "animate": "beamcart animate out/set2/response.nc --out set2.mp4 --speed 20",
    "explore": "beamcart explore examples/set2.toml --port 8050",
    "design": (
        "beamcart design examples/set2.toml --bounds kdp=0:3 kdq=0:3 --max-stroke-q 0.02 "
        "--out out/design"
    ),
    "slowflow": "beamcart slowflow examples/set1.toml --out out/slowflow",
}

COMMANDS: dict[
    str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]
] = {
    "run": (
        "simulate one config; write response.nc, summary.json, response.png",
        _add_run,
        _cmd_run,
    ),
    "validate": ("check a config without running it", _add_validate, _cmd_validate),
    "tune": (
        "tune omega_q, omega_p for internal resonance (one state or along a path)",
        _add_tune,
        _cmd_tune,
    ),
    "reproduce": (
        "run every thesis case; write every figure, summary.json, report.html",
        _add_reproduce,
        _cmd_reproduce,
    ),
    "sweep": (
        "run a grid of configs (resumable; serial, process or Dask executor)",
        _add_sweep,
        _cmd_sweep,
    ),
    "frequencies": (
        "every linear frequency of the n-mode model at one cart state",
        _add_frequencies,
        _cmd_frequencies,
    ),
    "plot": ("re-draw a saved run (response.nc) as a PNG", _add_plot, _cmd_plot),
    "animate": (
        "render a saved run (response.nc) as an MP4 or GIF movie",
        _add_animate,
        _cmd_animate,
    ),
    "explore": (
        "interactive explorer in the browser (local web app; re-simulates on every change)",
        _add_explore,
        _cmd_explore,
    ),
    "design": (
        "optimal damping gains under stroke and force limits (landscape, Pareto front)",
        _add_design,
        _cmd_design,
    ),
    "slowflow": (
        "slow flow (multiple scales): envelopes of a traverse in milliseconds, over the full model",
        _add_slowflow,
        _cmd_slowflow,
    ),
    "warm": (
        "compile every kernel now (into the per-user cache), so later commands start at once",
        _add_warm,
        _cmd_warm,
    ),
}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, like every other beamcart error."""

    def error(self, message: str) -> Any:
        """Print ``beamcart: error: ...`` (one line) and exit with status 2."""
        self.exit(EXIT_USAGE, f"beamcart: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the ``beamcart`` argument parser with one subcommand per entry of ``COMMANDS``.

    Every subcommand gets ``-q/--quiet`` and ``-v/--verbose`` (mutually exclusive), its own
    arguments from its ``_add_<name>`` and its ``_cmd_<name>`` handler as the ``handler``
    default.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = _Parser(
        prog="beamcart",
        description="Cantilever beam with a traversing spring-mass cart: simulation, tuning "
        "for internal resonance, spectral analysis.",
        epilog="examples:\n  " + "\n  ".join(_EXAMPLES.values()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from ..core.provenance import SOFTWARE

    parser.add_argument("--version", action="version", version=SOFTWARE)
    top = parser.add_mutually_exclusive_group()
    top.add_argument("-q", "--quiet", dest="g_quiet", action="store_true", help="print only errors")
    top.add_argument(
        "-v", "--verbose", dest="g_verbose", action="store_true", help="print more detail"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_, add, handler) in COMMANDS.items():
        p = sub.add_parser(
            name,
            help=help_,
            description=help_,
            epilog=f"example:\n  {_EXAMPLES.get(name, '')}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        g = p.add_mutually_exclusive_group()
        g.add_argument("-q", "--quiet", action="store_true", help="print only errors")
        g.add_argument("-v", "--verbose", action="store_true", help="print more detail")
        add(p)
        p.set_defaults(handler=handler)
    return parser


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """Print a library warning as the CLI prints its errors (no source line, no file name)."""
    print(f"beamcart: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 1 run stopped early, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    # -q/-v work before the command (beamcart -q run ...) and after it (beamcart run -q ...)
    args.quiet = args.quiet or args.g_quiet
    args.verbose = args.verbose or args.g_verbose
    if args.quiet and args.verbose:
        print("beamcart: error: --quiet and --verbose exclude each other", file=sys.stderr)
        return EXIT_USAGE
    from ..core.fileio import DiskFullError

    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return int(args.handler(args))
    except DiskFullError as exc:  # no space (or quota) left: nothing replaced, nothing left over
        print(f"beamcart: error: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except ValueError as exc:  # bad input, found by the library: the message names the field
        print(f"beamcart: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:  # a computation that stopped early where no partial result helps
        print(f"beamcart: error: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:  # commands that keep partial results handle it themselves
        print("beamcart: interrupted (nothing was written)", file=sys.stderr)
        return EXIT_RUN_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
