"""Command-line interface: ``beamcart <command> ...`` (``beamcart --help``).

Each subcommand has an ``_add_<name>`` (arguments) and a ``_cmd_<name>`` (handler). Errors in
the input (a bad config, a bad value) print one line ``beamcart: error: ...`` and exit with
status 2, without a traceback and without writing anything.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.fileio import OutputDir, check_output_path, write_json
from ..model.linear import MODELS
from ..model.params import FORMULATIONS

__all__ = ["main"]

EXIT_OK = 0
EXIT_RUN_FAILED = 1  # the integration stopped early (partial output written, marked)
EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


def _log(args: argparse.Namespace, msg: str, level: int = 1) -> None:
    """Print to stderr unless --quiet (level 1) / only with --verbose (level 2)."""
    verbosity = 0 if args.quiet else (2 if args.verbose else 1)
    if level <= verbosity:
        print(msg, file=sys.stderr)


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


def _load(path: str) -> Any:
    from ..io.config import ConfigError, load_config

    try:
        return load_config(path)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None


def _t_end_text(cfg: Any) -> str:
    """``t_end`` for a progress line: nondimensional, and in seconds for an SI config."""
    sc = cfg.scales
    return f"{cfg.t_end:g}" + ("" if sc is None else f" = {sc.time_to_si(cfg.t_end):.4g} s")


def _cmd_run(args: argparse.Namespace) -> int:
    from ..core.version import __version__

    cfg = _load(args.config)
    if args.at:
        from ..io.config import ConfigError

        try:
            cfg = cfg.with_points(args.at)
        except ConfigError as exc:
            raise UsageError(str(exc)) from None
    # the writers are imported before the run, not after it: a Ctrl-C is answered by writing
    # the partial result, and importing them then would take most of a second -- with dask
    # installed, xarray's NetCDF writer imports dask.distributed to choose its file lock
    import h5netcdf  # noqa: F401
    import xarray  # noqa: F401

    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        pass

    out = OutputDir(args.out, args.force)
    try:
        _log(
            args,
            f"running {args.config} (t_end = {_t_end_text(cfg)}, {cfg.solver.method}, "
            f"{cfg.solver.backend} backend)",
        )
        t0 = time.perf_counter()
        result = cfg.simulate(progress=not args.quiet and sys.stderr.isatty())
        wall = time.perf_counter() - t0
        result.to_netcdf(
            out.path("response.nc"),
            extra_attrs={"config": json.dumps(cfg.to_dict())},
            outputs=cfg.outputs,
        )
        summary = {
            "beamcart_version": __version__,
            "config_file": str(args.config),
            "config_sha256": cfg.digest(),
            "config": cfg.to_dict(),
            **({"physical_units": cfg.provenance} if cfg.provenance else {}),
            "complete": result.complete,
            "wall_time_s": wall,
            **result.summary(cfg.outputs),
        }
        write_json(out.path("summary.json"), summary)
        if not args.no_plot:
            fig = result.plot(title=Path(args.config).stem)
            fig.savefig(
                out.path("response.png"),
                dpi=110,
                metadata={
                    "Software": f"beamcart {__version__}",
                    "Description": f"config sha256 {cfg.digest()}",
                },
            )
            import matplotlib.pyplot as plt

            plt.close(fig)
        dest = out.commit()
    except BaseException:
        out.discard()
        raise
    files = ", ".join(sorted(p.name for p in dest.iterdir()))
    _log(
        args,
        f"config sha256 {cfg.digest()}; solver: {result.stats.message}, "
        f"{result.stats.rejected} rejected steps, setup "
        f"{result.stats.setup_time:.3f} s, integration {result.stats.wall_time:.3f} s",
        level=2,
    )
    _log(
        args,
        f"wrote {dest}/ ({files}) in {wall:.2f} s: {result.stats.steps} steps, "
        f"{result.stats.rhs_evals} RHS evaluations",
    )
    if not result.complete:
        print(
            f"beamcart: run stopped early: {result.stats.message} "
            f"(partial result written, marked incomplete)",
            file=sys.stderr,
        )
        return EXIT_RUN_FAILED
    return EXIT_OK


# ------------------------------------------------------------------------------ validate
def _add_validate(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="TOML run config or sweep spec to check")


def _cmd_validate(args: argparse.Namespace) -> int:
    from ..io.config import ConfigError, read_toml

    try:
        head = read_toml(args.config)
    except ConfigError:
        head = {}  # _load reports the problem with the right message
    if "grid" in head or "runs" in head:  # a sweep spec: validate every run's config
        from ..io.config import ConfigError
        from ..io.sweep import load_sweep

        try:
            sweep = load_sweep(args.config)
        except ConfigError as exc:
            raise UsageError(str(exc)) from None
        _log(
            args,
            f"{args.config}: ok, sweep of {len(sweep.runs)} runs (sha256 {sweep.digest()[:12]})",
        )
        return EXIT_OK
    cfg = _load(args.config)
    sc = cfg.scales
    t_end = f"{cfg.t_end:g}" if sc is None else f"{cfg.t_end * sc.time:g} s"
    _log(args, f"{args.config}: ok (t_end = {t_end}, sha256 {cfg.digest()[:12]})")
    from ..io.config import si_unit

    si = "physical" in head
    defaults = [
        f"[{sec}] {key} = {val!r}"
        + (" (nondimensional: not converted from SI)" if si and si_unit(sec, key) else "")
        for sec, table in cfg.to_dict().items()
        if not (si and sec == "system")
        for key, val in table.items()
        if key not in (head.get(sec) or {}) and key != "kind"
    ]
    if defaults:
        _log(args, "defaults used: " + "; ".join(defaults))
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


def _system(args: argparse.Namespace, **kw: Any) -> Any:
    from ..model.params import System

    return System(m=args.m, n_modes=args.n_modes, formulation=args.formulation, **kw)


def _cmd_tune(args: argparse.Namespace) -> int:
    from ..control.tuning import tune, tuning_curve

    system = _system(args)
    if args.profile is None:
        if args.s is None:
            raise UsageError("tune needs --s (one cart state) or --profile (a whole path)")
        if args.out:
            raise UsageError("--out needs --profile (a single state is printed, not written)")
        t = tune(system, args.s, args.sdot, args.sddot, args.model)
        if args.json:
            print(json.dumps(t.to_dict(), indent=2))
        else:
            print(f"s = {t.s:g}, s' = {t.sdot:g}, s'' = {t.sddot:g}, m = {t.m:g} ({t.model})")
            print(f"  omega_q* = {t.omega_q:.10g}")
            print(f"  omega_p  = {t.omega_p:.10g}   (= 2 Omega_3)")
            print(f"  Omega_2  = {t.omega2:.10g}")
            print(f"  Omega_3  = {t.omega3:.10g}")
            print(f"  sigma    = {t.sigma:.10g}")
        return EXIT_OK
    from ..core.fileio import atomic_write
    from ..model.motion import Trapezoid

    motion = Trapezoid()
    if not math.isfinite(args.dt) or args.dt <= 0:
        raise UsageError(f"--dt = {args.dt!r} must be a finite number > 0")
    from ..control.tuning import MAX_TUNING_POINTS

    cap = MAX_TUNING_POINTS[args.model]
    if motion.t_end / args.dt > cap:
        raise UsageError(
            f"--dt = {args.dt:g} gives {motion.t_end / args.dt:.3g} tuning points over the "
            f"profile (t_end = {motion.t_end:g}); the {args.model} tuning allows at most {cap} "
            "(raise --dt)"
        )
    if args.dt > motion.t_end / 2:
        raise UsageError(f"--dt = {args.dt:g} must be at most t_end / 2 = {motion.t_end / 2:g}")
    if args.out:
        check_output_path(args.out, args.force)  # before any work
    tt = np.arange(0.0, motion.t_end + 1e-9, args.dt)
    if tt[-1] < motion.t_end - 1e-9:
        tt = np.append(tt, motion.t_end)  # the curve always reaches the end of the profile
    curve = tuning_curve(system, motion, tt, args.model)
    if args.json or not args.out:
        print(
            json.dumps(
                {
                    k: getattr(curve, k).tolist()
                    for k in ("x", "s", "omega_q", "omega_p", "omega2", "omega3", "sigma")
                }
            )
        )
    if args.out:
        out = OutputDir(args.out, args.force)
        try:
            curve.to_csv(out.path("tuning.csv"))
            ds = curve.to_xarray()
            from ..core.fileio import digest

            inputs = {"system": system.to_dict(), "model": args.model, "dt": args.dt}
            ds.attrs.update(inputs=json.dumps(inputs), config_sha256=digest(inputs))
            enc = {v: {"zlib": True, "complevel": 4} for v in ds.data_vars}
            atomic_write(
                out.path("tuning.nc"),
                lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf", encoding=enc),
            )
            fig = curve.plot(coord="s", title=f"tuning curve, m = {args.m:g} ({args.model})")
            fig.savefig(out.path("tuning.png"), dpi=110)
            dest = out.commit()
        except BaseException:
            out.discard()
            raise
        _log(args, f"wrote {dest}/ (tuning.csv, tuning.nc, tuning.png)")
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
    from ..model.linear import frequencies
    from ..model.params import check_real

    wq = check_real("--omega-q", args.omega_q, lo=0.0, lo_open=True, hi=1e6)
    wp = args.omega_p if args.omega_p is not None else 2.0 * wq
    check_real("--omega-p" if args.omega_p is not None else "--omega-p (default 2 x --omega-q)",
               wp, lo=0.0, lo_open=True, hi=1e6)  # fmt: skip
    system = _system(args, omega_p=wp, omega_q=wq)
    f = frequencies(system, args.s, args.sdot, args.sddot, model="n_mode")
    if args.json:
        print(json.dumps(f.to_dict(), indent=2))
        return EXIT_OK
    print(
        f"n = {system.n_modes} modes, m = {system.m:g}, s = {args.s:g}, omega_p = {wp:g}, "
        f"omega_q = {args.omega_q:g}"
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
    from .reproduce import reproduce

    out = OutputDir(args.out, args.force)
    try:
        summary = reproduce(out.tmp, quick=args.quick, progress=lambda m: _log(args, f"  {m}"))
        dest = out.commit()
    except BaseException:
        out.discard()
        raise
    sup = summary["suppression"]["lagrangian"]
    _log(
        args,
        f"wrote {dest}/: {len(summary['figures'])} figures, summary.json, report.html "
        f"({summary['wall_time_s']:.1f} s)",
    )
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
_DESIGN_LIMITS = {  # --max-<flag> -> constraint, and its SI unit with [physical]
    "stroke_p": "m",
    "stroke_q": "m",
    "force_p": "N",
    "force_q": "N",
}


def _add_design(p: argparse.ArgumentParser) -> None:
    from ..analysis.design import DEFAULT_BOUNDS, LOCAL_METHODS, OBJECTIVES
    from ..core.executors import EXECUTORS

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
    for name, unit in _DESIGN_LIMITS.items():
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
        "--workers", type=int, default=os.cpu_count() or 2, help="worker processes (CPU count)"
    )
    p.add_argument("--no-plot", action="store_true", help="skip the figures")
    p.add_argument("--force", action="store_true", help="replace an earlier design folder")


def _parse_bounds(items: list[str] | None) -> dict[str, tuple[float, float]] | None:
    if items is None:
        return None
    out: dict[str, tuple[float, float]] = {}
    for it in items:
        name, sep, rng = it.partition("=")
        name = name.strip()
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2 or not name:
            raise UsageError(f"--bounds {it!r} must look like NAME=LO:HI (e.g. kdp=0:3)")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise UsageError(f"--bounds {it!r}: LO and HI must be numbers") from None
        if name in out:
            raise UsageError(f"--bounds names {name!r} twice")
        out[name] = (lo, hi)
    return out


def _cmd_design(args: argparse.Namespace) -> int:
    from ..analysis.design import check_constraints, check_design_bounds, optimize_gains
    from ..core.version import __version__

    cfg = _load(args.config)
    bounds = _parse_bounds(args.bounds)
    limits = {
        name: getattr(args, f"max_{name}")
        for name in _DESIGN_LIMITS
        if getattr(args, f"max_{name}") is not None
    }
    bounds_written, limits_written = bounds, dict(limits)
    # SI configs: bounds, limits and the objective time are in SI; convert them (eq. 2.1)
    si = cfg.scales
    f_gain, f_len = cfg.si_factor("damping"), cfg.si_factor("length")
    f_force, f_time = cfg.si_factor("force"), cfg.si_factor("time")
    if bounds is not None:
        bounds = {
            k: (lo * f_gain, hi * f_gain) if k in ("kdp", "kdq") else (lo, hi)
            for k, (lo, hi) in bounds.items()
        }
    limits = {k: v * (f_len if k.startswith("stroke") else f_force) for k, v in limits.items()}
    ot = args.objective_time
    if ot is not None and (not math.isfinite(ot) or ot < 0):
        raise UsageError(f"--objective-time = {ot!r} must be a number >= 0")
    if ot is not None and ot * f_time > cfg.t_end:
        unit = " s" if si is not None else ""
        raise UsageError(
            f"--objective-time = {ot:g}{unit} is past the end of the run "
            f"(t_end = {cfg.t_end / f_time:g}{unit})"
        )
    if args.samples is not None and args.grid is not None:
        raise UsageError("give --grid or --samples, not both")
    if args.samples is not None and not 1 <= args.samples <= 100_000:
        raise UsageError(f"--samples = {args.samples} must be in [1, 100000]")
    grid = 9 if args.grid is None else args.grid
    if not 2 <= grid <= 201:
        raise UsageError(f"--grid = {grid} must be in [2, 201]")
    if not 1 <= args.workers <= 1024:
        raise UsageError(f"--workers = {args.workers} must be in [1, 1024]")
    if args.scheduler and args.executor != "dask":
        raise UsageError("--scheduler needs --executor dask")
    ctl = cfg.bound_controller
    try:  # every argument is checked before anything is written
        bounds = check_design_bounds(bounds, ctl)
        limits = check_constraints(limits)
    except ValueError as exc:  # name the flags, not the API's arguments
        msg = str(exc)
        for name in _DESIGN_LIMITS:
            msg = msg.replace(f"constraints[{name!r}]", f"--max-{name.replace('_', '-')}")
        msg = msg.replace("bounds[", "--bounds [")
        raise UsageError(msg) from None
    n_runs = (grid ** len(bounds)) if args.samples is None else args.samples
    if n_runs > 100_000:
        raise UsageError(
            f"--grid {grid} over {len(bounds)} variables is {n_runs} runs (at most 100000); "
            "lower --grid or use --samples"
        )
    if args.scheduler:
        _check_scheduler(args.scheduler, 10.0)
    out = OutputDir(args.out, args.force)
    try:
        unit = " s" if si is not None else ""
        _log(
            args,
            f"design of {args.config}: {n_runs} global runs of t_end = "
            f"{cfg.t_end / f_time:g}{unit}",
        )
        design = optimize_gains(
            cfg.plant_system,
            cfg.motion,
            cfg.initial,
            controller=ctl,
            objective=args.objective,
            objective_time=None if ot is None else ot * f_time,
            bounds=bounds,
            constraints=limits,
            grid=grid,
            samples=args.samples,
            local=None if args.local == "none" else args.local,
            workers=args.workers,
            executor=args.executor,
            scheduler=args.scheduler,
            solver=dataclasses.replace(cfg.solver, t_end=cfg.t_end),
            progress=not args.quiet and sys.stderr.isatty(),
            log=lambda m: _log(args, m, level=2),
        )
        record = {
            "beamcart_version": __version__,
            "config_file": str(args.config),
            "config_sha256": cfg.digest(),
            "config": cfg.to_dict(),
            **({"physical_units": cfg.provenance} if cfg.provenance else {}),
            **design.to_dict(),
        }
        if si is not None:
            record["bounds_si"] = bounds_written  # as given: K_d in N s/m, detunings as is
            record["constraints_si"] = {  # as given, in the units of _DESIGN_LIMITS
                f"{k}_{_DESIGN_LIMITS[k]}": v for k, v in limits_written.items()
            }
            record["optimum_si"] = {
                k: v / f_gain if k in ("kdp", "kdq") else v for k, v in design.optimum.items()
            }
            record["at_optimum_si"] = {
                "stroke_p_m": design.at_optimum["stroke_p"] / f_len,
                "stroke_q_m": design.at_optimum["stroke_q"] / f_len,
                "force_p_N": design.at_optimum["force_p"] / f_force,
                "force_q_N": design.at_optimum["force_q"] / f_force,
                "settling_s": design.at_optimum["settling"] / f_time,
            }
        write_json(out.path("design.json"), record)
        ds = design.to_xarray()
        ds.attrs.update(config_sha256=cfg.digest(), beamcart_version=__version__)
        from ..core.fileio import atomic_write

        atomic_write(out.path("landscape.nc"), lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))
        if not args.no_plot:
            import matplotlib.pyplot as plt

            for name, fig in (("landscape.png", design.plot()), ("pareto.png", design.pareto())):
                fig.savefig(out.path(name), dpi=110)
                plt.close(fig)
        dest = out.commit()
    except BaseException:
        out.discard()
        raise
    shown = record.get("optimum_si", design.optimum)
    opt = ", ".join(
        f"{k} = {v:.4g}" + (" N s/m" if si is not None and k in ("kdp", "kdq") else "")
        for k, v in shown.items()
    )
    _log(
        args,
        f"optimum {opt}: {design.objective} = {design.value:.4g}; {len(design.points)} runs in "
        f"{design.timings['total']:.1f} s; wrote {dest}/",
    )
    if not design.feasible:  # a script must be able to tell: exit 1, also with --quiet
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
        default=os.cpu_count() or 2,
        help="worker processes for process/dask (default: CPU count)",
    )
    p.add_argument("--force", action="store_true", help="discard an existing sweep directory")


def _check_scheduler(address: str, timeout: float) -> None:
    """Refuse an unreachable Dask scheduler in ``timeout`` seconds, before anything is written."""
    import socket
    from urllib.parse import urlsplit

    if not math.isfinite(timeout) or timeout <= 0:
        raise UsageError(f"--scheduler-timeout = {timeout!r} must be a finite number > 0")
    u = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = u.hostname, u.port
    except ValueError:
        host, port = None, None
    if u.scheme not in ("tcp", "tls") or not host or port is None:
        raise UsageError(f"--scheduler {address!r} must look like tcp://host:port")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise UsageError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s "
            f"({exc.strerror or exc}); is it running? (--scheduler-timeout sets the wait)"
        ) from None


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..io.config import ConfigError
    from ..io.sweep import SweepInterrupted, load_sweep, run_sweep

    try:
        sweep = load_sweep(args.spec)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if args.scheduler and args.executor != "dask":
        raise UsageError("--scheduler needs --executor dask")
    if args.scheduler:
        _check_scheduler(args.scheduler, args.scheduler_timeout)
    if isinstance(args.workers, int) and not 1 <= args.workers <= 1024:
        raise UsageError(f"--workers = {args.workers} must be in [1, 1024]")
    if args.executor == "dask":
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise UsageError(
                "the dask executor needs dask[distributed] (pip install "
                "'beamcart[sweep]'); or use --executor process"
            ) from None
    # every argument is valid: only now touch the filesystem
    # resuming in place adds run records and rewrites the table; it deletes nothing
    out = check_output_path(args.out, force=args.force, resume="sweep.json")
    fresh = None
    if args.force and out.is_dir() and any(out.iterdir()):
        fresh = OutputDir(out, force=True)  # built beside, swapped in at the end
    target = fresh.tmp if fresh is not None else out
    try:
        info = run_sweep(
            sweep,
            target,
            executor=args.executor,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet and sys.stderr.isatty(),
            log=lambda m: _log(args, m),
        )
        if fresh is not None:
            fresh.commit()
    except SweepInterrupted as exc:  # like `beamcart run`: one line, exit 1, records kept
        if fresh is not None:
            fresh.discard()
            print(
                f"beamcart: interrupted ({exc.done} of {exc.total} runs done; nothing replaced: "
                f"with --force {out} changes only when the whole sweep completes)",
                file=sys.stderr,
            )
        else:
            print(
                f"beamcart: interrupted ({exc.done} of {exc.total} runs done; run the same "
                "command again to resume)",
                file=sys.stderr,
            )
        return EXIT_RUN_FAILED
    except BaseException:
        if fresh is not None:
            fresh.discard()
        raise
    _log(
        args,
        f"wrote {out}/table.nc and table.csv: {info['runs']} runs ({info['ran']} run now, "
        f"{info['skipped']} resumed, {info['failed']} incomplete) in "
        f"{info['wall_time_s']:.1f} s",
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


def _is_beamcart_png(path: Path) -> bool:
    try:
        from PIL import Image

        with Image.open(path) as im:
            return str(im.info.get("Software", "")).startswith("beamcart")
    except Exception:
        return False


def _cmd_plot(args: argparse.Namespace) -> int:
    from ..core.fileio import atomic_write
    from ..solvers.result import Result

    src = Path(args.response)
    if not src.is_file():
        raise UsageError(f"{src}: no such file")
    dest = Path(args.out) if args.out else src.with_name(f"{src.stem}.replot.png")
    if dest.suffix.lower() != ".png":
        raise UsageError(f"--out {dest} must be a .png file")
    if dest.exists() and not dest.is_file():
        raise UsageError(f"--out {dest} exists and is not a file")
    if dest.exists() and not args.force:
        raise UsageError(f"{dest} exists (use --force to replace it)")
    if dest.exists() and not _is_beamcart_png(dest):
        raise UsageError(f"--out {dest} is not a figure beamcart made; --force will not replace it")
    check_output_path(dest.parent / ".beamcart-plot-check", force=False, flag="--out")
    result = Result.from_netcdf(src)
    fig = result.plot(title=args.title or src.stem)
    from ..core.version import __version__

    atomic_write(
        dest,
        lambda tmp: fig.savefig(
            tmp,
            format="png",
            dpi=110,
            metadata={
                "Software": f"beamcart {__version__}",
                "Description": f"config sha256 {result.config_sha256}",
            },
        ),
    )
    import matplotlib.pyplot as plt

    plt.close(fig)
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
    from ..model.params import check_real
    from ..solvers.result import Result
    from ..viz.animate import (
        animate,
        check_gif_fps,
        frame_times,
        is_beamcart_movie,
        movie_format,
    )

    src = Path(args.response)
    if not src.is_file():
        raise UsageError(f"{src}: no such file")
    dest = Path(args.out)
    movie_format(dest)  # a ValueError naming --out
    if dest.exists() and not dest.is_file():
        raise UsageError(f"--out {dest} exists and is not a file")
    if dest.exists() and not args.force:
        raise UsageError(f"{dest} exists (use --force to replace it)")
    if dest.exists() and not is_beamcart_movie(dest):
        raise UsageError(f"--out {dest} is not a movie beamcart made; --force will not replace it")
    check_output_path(dest.parent / ".beamcart-animate-check", force=False, flag="--out")
    if args.exaggerate == "auto":
        exaggerate: Any = "auto"
    else:
        try:
            exaggerate = float(args.exaggerate)
        except ValueError:
            raise UsageError(
                f"--exaggerate {args.exaggerate!r} must be 'auto' or a number"
            ) from None
    result = Result.from_netcdf(src)
    # every argument is checked before the render starts (frame_times raises ValueError)
    n = frame_times(result.t, args.fps, args.speed, args.frames, args.start, args.stop).size
    if exaggerate != "auto":
        check_real("--exaggerate", exaggerate, lo=1e-3, hi=1e9)
    if movie_format(dest) == "gif":
        check_gif_fps(args.fps, "--fps")
    _log(args, f"rendering {n} frames of {src} into {dest}")
    step = max(1, n // 10)
    tty = not args.quiet and sys.stderr.isatty()

    def report(done: int, total: int) -> None:
        if done % step == 0 or done == total:
            _log(args, f"  {done}/{total} frames", level=1)

    movie = animate(
        result,
        dest,
        fps=args.fps,
        speed=args.speed,
        frames=args.frames,
        exaggerate=exaggerate,
        start=args.start,
        stop=args.stop,
        title=args.title,
        progress=True if tty else report,
    )
    _log(
        args,
        f"wrote {dest}: {movie.frames} frames, {movie.duration:.2f} s at {movie.fps:.4g} fps, "
        f"{movie.speed:.3g} time units per second, displacements x {movie.exaggeration:g} "
        f"({movie.render_time:.1f} s)",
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
    import socket

    if not 1 <= args.port <= 65535:
        raise UsageError(f"--port = {args.port} must be in [1, 65535]")
    if args.host.strip() == "":
        raise UsageError("--host must not be empty")
    try:
        import dash  # noqa: F401
    except ImportError:
        raise UsageError("the explorer needs Dash (pip install 'beamcart[explore]')") from None
    cfg = _load(args.config) if args.config else None
    if cfg is not None and cfg.motion.kind != "trapezoid":
        raise UsageError(
            f"{args.config}: the explorer stretches a trapezoid traverse; [motion] kind = "
            f"{cfg.motion.kind!r}"
        )
    try:  # the port must be free before the app is built
        with socket.create_server((args.host, args.port)):
            pass
    except OSError as exc:
        raise UsageError(
            f"cannot listen on {args.host}:{args.port} ({exc.strerror or exc}); choose another "
            "--port"
        ) from None
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        _log(args, f"note: --host {args.host} makes the explorer reachable from the network")
    from .explore import run

    try:  # Ctrl-C stops the server (werkzeug returns from it, or it raises here)
        run(cfg, host=args.host, port=args.port, log=lambda m: _log(args, m))
    except KeyboardInterrupt:
        pass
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
    from ..analysis.metrics import envelope
    from ..analysis.slowflow import SIGNALS, solve
    from ..core.version import __version__

    cfg = _load(args.config)
    if not (math.isfinite(args.band) and 0 < args.band <= 10):
        raise UsageError(f"--band = {args.band!r} must be in (0, 10]")
    check_output_path(args.out, args.force)  # before any work
    sc = cfg.scales
    try:  # everything is computed (and checked) before anything is written
        with warnings.catch_warnings():  # a divergence is the error below, not also a warning
            warnings.filterwarnings("ignore", message="the slow flow diverged")
            slow = solve(
                cfg.plant_system,
                cfg.motion,
                cfg.initial,
                cfg.bound_controller,
                cfg.t_end,
                band=args.band,
                sample_dt=max(cfg.solver.sample_dt, 1e-3),
            )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not slow.complete:
        raise RuntimeError(f"{slow.message}; nothing was written")
    t_slow = slow.wall_time
    full = None
    t_full = None
    if not args.no_full:
        from ..solvers.simulate import simulate

        _log(args, f"full simulation of {args.config} (t_end = {_t_end_text(cfg)}) for the overlay")
        t0 = time.perf_counter()
        full = simulate(
            cfg.plant_system,
            cfg.motion,
            cfg.initial,
            None,
            cfg.bound_controller,
            solver=dataclasses.replace(cfg.solver, t_end=cfg.t_end),
        )
        t_full = time.perf_counter() - t0
        if not full.complete:  # an overlay on part of a run would be misread: nothing written
            from ..core.executors import INTERRUPTED_MESSAGE

            if full.stats.message.startswith(INTERRUPTED_MESSAGE):
                raise KeyboardInterrupt
            raise RuntimeError(
                f"the full simulation for the overlay stopped early ({full.stats.message}); "
                "nothing was written (--no-full skips it)"
            )
    ts = slow.sample_t
    summary: dict[str, Any] = {}
    for name in SIGNALS:
        es = slow.envelope(name)
        rec: dict[str, Any] = {
            "peak": float(np.max(es)),
            "t_peak": float(ts[np.argmax(es)]),
            "final": float(es[-1]),
        }
        if full is not None:
            ef = envelope(full.t, getattr(full, name))
            esf = np.interp(full.t, ts, es)
            rec["full_peak"] = float(np.max(ef))
            rec["full_final"] = float(ef[-1])
            rec["max_error_over_peak"] = float(np.max(np.abs(ef - esf)) / max(np.max(ef), 1e-300))
            if rec["max_error_over_peak"] > 0.2:  # said, not only stored
                warnings.warn(
                    f"the slow flow's {name} envelope differs from the full model's by "
                    f"{100 * rec['max_error_over_peak']:.0f} % of its peak: first order keeps "
                    "only the near-resonant coupling (a case far from Omega_1 ~ 2 Omega_3, or "
                    "at a large amplitude, is outside it; docs/slowflow.md)",
                    RuntimeWarning,
                    stacklevel=1,
                )
        summary[name] = rec
    record = {
        "beamcart_version": __version__,
        "config_file": str(args.config),
        "config_sha256": cfg.digest(),
        "config": cfg.to_dict(),
        "model": "first-order multiple scales (beamcart.slowflow)",
        "band": args.band,
        "step": slow.step,
        "terms_kept": int(slow.rows.size),
        "timings": {
            "slowflow_s": t_slow,
            "full_s": t_full,
            "ratio": (t_full / t_slow) if t_full else None,
        },
        "envelopes": summary,
    }
    if sc is not None:  # the same in SI units (the NetCDF has the times in s alongside)

        def in_si(k: str, v: float) -> tuple[str, float]:
            return ("t_peak_s", v * sc.time) if k == "t_peak" else (f"{k}_m", v * sc.length)

        record["physical_units"] = cfg.provenance
        record["si"] = {
            "envelopes": {
                name: dict(in_si(k, v) for k, v in rec.items() if k != "max_error_over_peak")
                for name, rec in summary.items()
            },
            "scales": {"length_m": sc.length, "time_s": sc.time, "mass_kg": sc.mass},
        }
    out = OutputDir(args.out, args.force)
    try:
        write_json(out.path("slowflow.json"), record)
        ds = slow.to_xarray(sc)
        ds.attrs.update(config_sha256=cfg.digest())
        from ..core.fileio import atomic_write

        atomic_write(out.path("slowflow.nc"), lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))
        if not args.no_plot:
            import matplotlib.pyplot as plt

            fig = slow.plot(full)
            fig.savefig(out.path("slowflow.png"), dpi=110)
            plt.close(fig)
        dest = out.commit()
    except BaseException:
        out.discard()
        raise
    ratio = ""
    if t_full:
        x = t_full / t_slow
        ratio = f", {x:.0f} x" if x >= 10 else f", {x:.2g} x"
        ratio += f" less than the full model's {t_full:.2f} s"
    _log(
        args,
        f"slow flow in {1e3 * t_slow:.1f} ms (a first call: it includes the modes along the "
        f"path and any compilation){ratio}; wrote {dest}",
    )
    return 0


_EXAMPLES = {
    "run": "beamcart run examples/set2.toml --out out/set2",
    "validate": "beamcart validate examples/set2.toml",
    "tune": (
        "beamcart tune --m 0.1 --s 0.9 --sdot 0.00333\n"
        "  beamcart tune --m 1 --profile trapezoid --out out/tuning"
    ),
    "reproduce": "beamcart reproduce --quick --out out/demo",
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
    from ..core.version import __version__

    parser.add_argument("--version", action="version", version=f"beamcart {__version__}")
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
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return int(args.handler(args))
    except UsageError as exc:
        print(f"beamcart: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:  # validation inside the library: the message names the field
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
