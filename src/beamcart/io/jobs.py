"""What each ``beamcart`` command does, as library functions: a script gets what the CLI writes.

Every command of :mod:`beamcart.apps.cli` but ``reproduce`` and ``explore`` (those are
:func:`beamcart.apps.reproduce.reproduce_to` and :func:`beamcart.apps.explore.serve`) is one
function here: :func:`validate`, :func:`run`, :func:`tune`, :func:`frequencies`, :func:`design`,
:func:`sweep`, :func:`plot`, :func:`animate` and :func:`slowflow`. Each one

* takes objects: a :class:`~beamcart.io.config.RunConfig` or the path of a config file (a path
  is recorded as ``config_file``, as the CLI records it), the command's options as keyword
  arguments, an output folder and ``force``;
* checks every input before it touches the filesystem;
* builds its output folder through :func:`beamcart.core.fileio.output_folder` (complete or
  absent; ``force`` replaces only a folder beamcart wrote) and stamps every record with
  :mod:`beamcart.core.provenance`;
* returns a result object holding what the command reports (paths written, timings, SI values).

``beamcart design c.toml --out d`` and ``design("c.toml", "d")`` write the same files.

Errors are exceptions, never exit codes (those are the CLI's): :class:`ValueError` for bad input
(nothing is written; the message names the command's option, ``--band = -1.0 must be in (0,
10]``, as the CLI prints it), :class:`RuntimeError` for a computation that stopped with nothing
worth writing, :class:`~beamcart.core.fileio.DiskFullError` for a full disk (the earlier output
is kept, no temporary is left), :class:`KeyboardInterrupt` for Ctrl-C
(:class:`~beamcart.io.sweep.SweepInterrupted` for a sweep). Messages a command prints while it
works go to ``log`` (one line each).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.executors import MAX_WORKERS
from ..core.fileio import (
    check_output_path,
    digest,
    output_folder,
    write_figure,
    write_json,
    write_netcdf,
    write_text,
)
from ..core.provenance import image_metadata, made_by_beamcart, record, run_description
from ..model.linear import MODELS
from ..model.params import FORMULATIONS, System, check_real
from .config import (
    DESIGN_SI_KINDS,
    SI_UNITS,
    ConfigError,
    RunConfig,
    design_from_si,
    design_si_record,
    load_config,
    read_toml,
    si_unit,
)
from .sweep import Sweep, SweepInterrupted, load_sweep, run_sweep

__all__ = [
    "DesignOutput",
    "FrequenciesOutput",
    "RunOutput",
    "SlowflowOutput",
    "SweepOutput",
    "TuneOutput",
    "Validation",
    "animate",
    "check_scheduler",
    "default_workers",
    "design",
    "frequencies",
    "parse_bounds",
    "plot",
    "run",
    "slowflow",
    "slowflow_timing",
    "sweep",
    "tune",
    "validate",
]

#: A config as a job takes it: the object, or the path of its TOML file.
Config = RunConfig | str | Path
#: Where a job's progress lines go (one line per call).
Log = Callable[[str], None]


def _quiet(_msg: str) -> None:
    """Print nothing (the default ``log``)."""


def _config(config: Config) -> tuple[RunConfig, str | None]:
    """Return the config and the file it came from (as given: ``config_file`` of records)."""
    if isinstance(config, RunConfig):
        return config, None
    return load_config(config), str(config)


def _label(source: str | None) -> str:
    """How progress lines name the config."""
    return "the config" if source is None else source


def default_workers() -> int:
    """Worker processes when none are given: the CPU count (2 if unknown).

    Returns
    -------
    int
    """
    return os.cpu_count() or 2


def _t_end_text(cfg: RunConfig) -> str:
    """``t_end`` for a progress line: nondimensional, and in seconds for an SI config."""
    sc = cfg.scales
    return f"{cfg.t_end:g}" + ("" if sc is None else f" = {sc.time_to_si(cfg.t_end):.4g} s")


def check_scheduler(address: str, timeout: float) -> None:
    """Refuse an unreachable Dask scheduler in ``timeout`` seconds, before anything is written.

    Parameters
    ----------
    address : str
        ``tcp://host:port`` (or ``host:port``; also ``tls://``).
    timeout : float
        Seconds to wait for a connection.

    Raises
    ------
    ValueError
        For a bad timeout or address, or a scheduler that does not answer.
    """
    import socket
    from urllib.parse import urlsplit

    if not math.isfinite(timeout) or timeout <= 0:
        raise ValueError(f"--scheduler-timeout = {timeout!r} must be a finite number > 0")
    u = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = u.hostname, u.port
    except ValueError:
        host, port = None, None
    if u.scheme not in ("tcp", "tls") or not host or port is None:
        raise ValueError(f"--scheduler {address!r} must look like tcp://host:port")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ValueError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s "
            f"({exc.strerror or exc}); is it running? (--scheduler-timeout sets the wait)"
        ) from None


def _check_workers(workers: Any) -> None:
    if isinstance(workers, int) and not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"--workers = {workers} must be in [1, {MAX_WORKERS}]")


def _close(fig: Any) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)


# ------------------------------------------------------------------------------ validate
@dataclass(frozen=True)
class Validation:
    """What :func:`validate` found.

    Attributes
    ----------
    config : RunConfig or None
        The run config (None for a sweep spec).
    sweep : Sweep or None
        The sweep (None for a run config).
    defaults : tuple of (str, str, object, bool)
        ``(section, key, value, not_converted)`` of every key the config leaves to its default
        (not for a sweep); ``not_converted`` marks a default with an SI unit that an SI config
        takes as written (nondimensional).
    """

    config: RunConfig | None
    sweep: Sweep | None
    defaults: tuple[tuple[str, str, Any, bool], ...] = ()


def validate(path: str | Path) -> Validation:
    """Check a run config or a sweep spec without running it (``beamcart validate``).

    Parameters
    ----------
    path : str or Path
        A TOML run config, or a sweep spec (it has ``[grid]`` or ``[[runs]]``).

    Returns
    -------
    Validation

    Raises
    ------
    ConfigError
        Naming the file, the section and the key.
    """
    try:
        head = read_toml(path)
    except ConfigError:
        head = {}  # load_config reports the problem with the right message
    if "grid" in head or "runs" in head:  # a sweep spec: every run's config is checked
        return Validation(config=None, sweep=load_sweep(path))
    cfg = load_config(path)
    si = "physical" in head
    defaults = tuple(
        (sec, key, val, bool(si and si_unit(sec, key)))
        for sec, table in cfg.to_dict().items()
        if not (si and sec == "system")
        for key, val in table.items()
        if key not in (head.get(sec) or {}) and key != "kind"
    )
    return Validation(config=cfg, sweep=None, defaults=defaults)


# ----------------------------------------------------------------------------------- run
@dataclass(frozen=True)
class RunOutput:
    """What :func:`run` wrote.

    Attributes
    ----------
    dest : Path
        The output folder.
    files : tuple of str
        The names written into it, sorted.
    config : RunConfig
        The run's config (with the ``at`` points).
    result : Result
        The run (``result.complete`` is False for a run that stopped early: its partial result
        is written, marked).
    wall_time : float
        Seconds of the simulation.
    summary : dict
        What ``summary.json`` holds.
    """

    dest: Path
    files: tuple[str, ...]
    config: RunConfig
    result: Any
    wall_time: float
    summary: dict[str, Any]


def run(
    config: Config,
    out: str | Path,
    force: bool = False,
    *,
    at: Sequence[float] = (),
    plot: bool = True,
    progress: bool = False,
    log: Log | None = None,
) -> RunOutput:
    """Simulate one config and write ``response.nc``, ``summary.json``, ``response.png``.

    Parameters
    ----------
    config : RunConfig, str or Path
        The run config, or its TOML file.
    out : str or Path
        The output folder (created; replaced with ``force`` if beamcart wrote it).
    force : bool
        Replace an existing output folder that beamcart wrote.
    at : sequence of float
        More ``[outputs]`` points (units of l; metres for an SI config): ``--at``.
    plot : bool
        Draw ``response.png``.
    progress : bool
        Show a progress bar.
    log : callable, optional
        Receives the ``running ...`` line.

    Returns
    -------
    RunOutput

    Notes
    -----
    Ctrl-C during the integration ends it early: the partial result is written, marked
    incomplete (``result.complete`` False). A Ctrl-C anywhere else writes nothing.
    """
    cfg, source = _config(config)
    if at:
        cfg = cfg.with_points(list(at))
    # the writers are imported before the run, not after it: a Ctrl-C is answered by writing
    # the partial result, and importing them then would take most of a second -- with dask
    # installed, xarray's NetCDF writer imports dask.distributed to choose its file lock
    import h5netcdf  # noqa: F401
    import xarray  # noqa: F401

    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        pass
    say = log or _quiet
    with output_folder(out, force) as folder:
        say(
            f"running {_label(source)} (t_end = {_t_end_text(cfg)}, {cfg.solver.method}, "
            f"{cfg.solver.backend} backend)"
        )
        t0 = time.perf_counter()
        result = cfg.simulate(progress=progress)
        wall = time.perf_counter() - t0
        result.to_netcdf(folder / "response.nc", outputs=cfg.outputs)
        summary = record(
            {
                "config_file": source,
                **cfg.provenance_record(),
                "complete": result.complete,
                "wall_time_s": wall,
                **result.summary(cfg.outputs),
            }
        )
        write_json(folder / "summary.json", summary)
        if plot:
            fig = result.plot(title=None if source is None else Path(source).stem)
            write_figure(
                folder / "response.png",
                fig,
                dpi=110,
                metadata=image_metadata(run_description(cfg.digest())),
            )
            _close(fig)
    dest = Path(out)
    files = tuple(sorted(p.name for p in dest.iterdir()))
    return RunOutput(dest, files, cfg, result, wall, summary)


# ---------------------------------------------------------------------------------- tune
@dataclass(frozen=True)
class TuneOutput:
    """What :func:`tune` computed (and wrote).

    Attributes
    ----------
    system : System
        The tuned system.
    point : Tuning or None
        The tuning at one cart state (without a profile).
    curve : TuningCurve or None
        The tuning along the profile.
    dest : Path or None
        The output folder written (a profile with ``out``).
    files : tuple of str
        The names written into it.
    """

    system: System
    point: Any = None
    curve: Any = None
    dest: Path | None = None
    files: tuple[str, ...] = ()


def tune(
    m: float,
    *,
    s: float | None = None,
    sdot: float = 0.0,
    sddot: float = 0.0,
    model: str = MODELS[0],
    n_modes: int = 4,
    formulation: str = FORMULATIONS[0],
    profile: str | None = None,
    dt: float = 1.0,
    out: str | Path | None = None,
    force: bool = False,
) -> TuneOutput:
    """Tune omega_q, omega_p for internal resonance at one cart state or along a profile.

    Parameters
    ----------
    m : float
        Mass ratio.
    s, sdot, sddot : float
        The cart state (without ``profile``).
    model : str
        Tuning model (:data:`beamcart.model.linear.MODELS`).
    n_modes : int
        Modes of the system (``model = "n_mode"``).
    formulation : str
        One of :data:`beamcart.model.params.FORMULATIONS`.
    profile : {"trapezoid"}, optional
        Tune along this motion (the default trapezoid t1 = 100, t2 = 300, t3 = 400).
    dt : float
        Time step of the tuning curve.
    out : str or Path, optional
        With ``profile``: the folder for ``tuning.csv``, ``tuning.nc``, ``tuning.png``.
    force : bool
        Replace an existing ``out`` that beamcart wrote.

    Returns
    -------
    TuneOutput
    """
    from ..control.tuning import MAX_TUNING_POINTS, tuning_curve
    from ..control.tuning import tune as tune_at
    from ..model.motion import Trapezoid

    system = System(m=m, n_modes=n_modes, formulation=formulation)
    if profile is None:
        if s is None:
            raise ValueError("tune needs --s (one cart state) or --profile (a whole path)")
        if out:
            raise ValueError("--out needs --profile (a single state is printed, not written)")
        return TuneOutput(system, point=tune_at(system, s, sdot, sddot, model))
    if profile != "trapezoid":
        raise ValueError(f"--profile {profile!r} is not one of 'trapezoid'")
    motion = Trapezoid()
    if not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"--dt = {dt!r} must be a finite number > 0")
    cap = MAX_TUNING_POINTS[model]
    if motion.t_end / dt > cap:
        raise ValueError(
            f"--dt = {dt:g} gives {motion.t_end / dt:.3g} tuning points over the profile "
            f"(t_end = {motion.t_end:g}); the {model} tuning allows at most {cap} (raise --dt)"
        )
    if dt > motion.t_end / 2:
        raise ValueError(f"--dt = {dt:g} must be at most t_end / 2 = {motion.t_end / 2:g}")
    if out:
        check_output_path(out, force)  # before any work
    import numpy as np

    tt = np.arange(0.0, motion.t_end + 1e-9, dt)
    if tt[-1] < motion.t_end - 1e-9:
        tt = np.append(tt, motion.t_end)  # the curve always reaches the end of the profile
    curve = tuning_curve(system, motion, tt, model)
    if not out:
        return TuneOutput(system, curve=curve)
    with output_folder(out, force) as folder:
        csv = io.StringIO()
        curve.to_csv(csv)
        write_text(folder / "tuning.csv", csv.getvalue())
        ds = curve.to_xarray()
        inputs = {"system": system.to_dict(), "model": model, "dt": dt}
        ds.attrs.update(inputs=json.dumps(inputs), config_sha256=digest(inputs))
        enc = {v: {"zlib": True, "complevel": 4} for v in ds.data_vars}
        write_netcdf(folder / "tuning.nc", ds, enc)
        fig = curve.plot(coord="s", title=f"tuning curve, m = {m:g} ({model})")
        write_figure(folder / "tuning.png", fig, dpi=110)
        _close(fig)
    return TuneOutput(
        system, curve=curve, dest=Path(out), files=("tuning.csv", "tuning.nc", "tuning.png")
    )


# --------------------------------------------------------------------------- frequencies
@dataclass(frozen=True)
class FrequenciesOutput:
    """What :func:`frequencies` computed.

    Attributes
    ----------
    system : System
        The system with the springs' frequencies.
    frequencies : Frequencies
        :func:`beamcart.model.linear.frequencies` of the n-mode model.
    """

    system: System
    frequencies: Any


def frequencies(
    m: float,
    s: float,
    omega_q: float,
    omega_p: float | None = None,
    *,
    sdot: float = 0.0,
    sddot: float = 0.0,
    n_modes: int = 4,
    formulation: str = FORMULATIONS[0],
) -> FrequenciesOutput:
    """Every linear frequency of the n-mode model at one cart state.

    Parameters
    ----------
    m : float
        Mass ratio.
    s : float
        Cart position.
    omega_q : float
        q spring frequency.
    omega_p : float, optional
        p spring frequency (default ``2 omega_q``).
    sdot, sddot : float
        Cart speed and acceleration.
    n_modes : int
        Modes.
    formulation : str
        One of :data:`beamcart.model.params.FORMULATIONS`.

    Returns
    -------
    FrequenciesOutput
    """
    from ..model.linear import frequencies as linear_frequencies

    wq = check_real("--omega-q", omega_q, lo=0.0, lo_open=True, hi=1e6)
    wp = omega_p if omega_p is not None else 2.0 * wq
    check_real("--omega-p" if omega_p is not None else "--omega-p (default 2 x --omega-q)",
               wp, lo=0.0, lo_open=True, hi=1e6)  # fmt: skip
    system = System(m=m, n_modes=n_modes, formulation=formulation, omega_p=wp, omega_q=wq)
    return FrequenciesOutput(system, linear_frequencies(system, s, sdot, sddot, model="n_mode"))


# -------------------------------------------------------------------------------- design
def parse_bounds(items: Sequence[str] | None) -> dict[str, tuple[float, float]] | None:
    """Read design bounds written ``NAME=LO:HI`` (``--bounds kdp=0:3 kdq=0:3``).

    Parameters
    ----------
    items : sequence of str, optional
        One ``NAME=LO:HI`` per variable.

    Returns
    -------
    dict or None
        ``{name: (lo, hi)}`` (None for None).

    Raises
    ------
    ValueError
        For an item of another form, a bound that is not a number, or a name given twice.
    """
    if items is None:
        return None
    out: dict[str, tuple[float, float]] = {}
    for it in items:
        name, sep, rng = it.partition("=")
        name = name.strip()
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2 or not name:
            raise ValueError(f"--bounds {it!r} must look like NAME=LO:HI (e.g. kdp=0:3)")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise ValueError(f"--bounds {it!r}: LO and HI must be numbers") from None
        if name in out:
            raise ValueError(f"--bounds names {name!r} twice")
        out[name] = (lo, hi)
    return out


def _design_flag(msg: str) -> str:
    """Name the options of ``beamcart design`` in a message about the API's arguments."""
    from ..analysis.design import CONSTRAINTS

    for name in CONSTRAINTS:
        msg = msg.replace(f"constraints[{name!r}]", f"--max-{name.replace('_', '-')}")
    return msg.replace("bounds[", "--bounds [")


@dataclass(frozen=True)
class DesignOutput:
    """What :func:`design` wrote.

    Attributes
    ----------
    dest : Path
        The output folder.
    design : GainDesign
        The design (nondimensional).
    record : dict
        What ``design.json`` holds.
    optimum : dict of str to float
        The optimum in the config's units (SI for an SI config).
    units : dict of str to str
        The unit of each value of ``optimum`` (``""``: nondimensional or a ratio).
    """

    dest: Path
    design: Any
    record: dict[str, Any]
    optimum: dict[str, float]
    units: dict[str, str]


def design(
    config: Config,
    out: str | Path,
    force: bool = False,
    *,
    objective: str | None = None,
    objective_time: float | None = None,
    bounds: dict[str, tuple[float, float]] | Sequence[str] | None = None,
    constraints: dict[str, float] | None = None,
    grid: int | None = None,
    samples: int | None = None,
    local: str = "auto",
    executor: str = "process",
    scheduler: str | None = None,
    workers: int | None = None,
    plot: bool = True,
    progress: bool = False,
    log: Log | None = None,
    detail: Log | None = None,
) -> DesignOutput:
    """Find the damping gains that suppress best within limits; write the design and landscape.

    Writes ``design.json`` (the summary and, for an SI config, the ``*_si`` entries),
    ``landscape.nc`` and, with ``plot``, ``landscape.png`` and ``pareto.png``.

    Parameters
    ----------
    config : RunConfig, str or Path
        The run config (plant, motion, start, controller), or its TOML file.
    out : str or Path
        The output folder.
    force : bool
        Replace an earlier design folder.
    objective : str, optional
        One of :data:`beamcart.analysis.design.OBJECTIVES` (default the first).
    objective_time : float, optional
        Time of the ``tip_envelope`` objective (s for an SI config).
    bounds : dict or sequence of str, optional
        ``{variable: (lo, hi)}``, or ``NAME=LO:HI`` items (:func:`parse_bounds`); ``kdp``,
        ``kdq`` in N s/m for an SI config.
    constraints : dict, optional
        ``{name: upper limit}`` over :data:`~beamcart.analysis.design.CONSTRAINTS`; strokes in m
        and forces in N for an SI config.
    grid : int, optional
        Global grid points per variable (default 9), 2..201.
    samples : int, optional
        A Sobol sample of this size instead of the grid.
    local : {"auto", "nelder-mead", "cobyqa", "none"}
        Local refinement.
    executor : {"serial", "process", "dask"}
        Where the global stage runs.
    scheduler : str, optional
        Address of a running Dask scheduler (``executor = "dask"``).
    workers : int, optional
        Worker processes (default the CPU count).
    plot : bool
        Draw the landscape and the Pareto front.
    progress : bool
        Show a progress bar.
    log : callable, optional
        Receives the ``design of ...`` line.
    detail : callable, optional
        Receives the optimiser's lines (:func:`~beamcart.analysis.design.optimize_gains`).

    Returns
    -------
    DesignOutput
        ``design.feasible`` is False when no design within the bounds meets the limits
        (``design.json`` then holds the least violating one).
    """
    from ..analysis.design import (
        OBJECTIVES,
        check_constraints,
        check_design_bounds,
        optimize_gains,
    )

    cfg, source = _config(config)
    if bounds is not None and not isinstance(bounds, Mapping):
        bounds = parse_bounds(bounds)
    objective = OBJECTIVES[0] if objective is None else objective
    workers = default_workers() if workers is None else workers
    given = dict(constraints or {})
    nd_bounds, nd_limits, nd_time = design_from_si(cfg, bounds, given, objective_time)
    si = cfg.scales is not None
    unit = " s" if si else ""
    ot = objective_time
    if ot is not None and (not math.isfinite(ot) or ot < 0):
        raise ValueError(f"--objective-time = {ot!r} must be a number >= 0")
    if nd_time is not None and nd_time > cfg.t_end:
        raise ValueError(
            f"--objective-time = {ot:g}{unit} is past the end of the run "
            f"(t_end = {cfg.t_end / cfg.si_factor('time'):g}{unit})"
        )
    if samples is not None and grid is not None:
        raise ValueError("give --grid or --samples, not both")
    if samples is not None and not 1 <= samples <= 100_000:
        raise ValueError(f"--samples = {samples} must be in [1, 100000]")
    grid = 9 if grid is None else grid
    if not 2 <= grid <= 201:
        raise ValueError(f"--grid = {grid} must be in [2, 201]")
    _check_workers(workers)
    if scheduler and executor != "dask":
        raise ValueError("--scheduler needs --executor dask")
    ctl = cfg.bound_controller
    try:  # every argument is checked before anything is written
        b = check_design_bounds(nd_bounds, ctl)
        lims = check_constraints(nd_limits)
    except ValueError as exc:  # name the options, not the API's arguments
        raise ValueError(_design_flag(str(exc))) from None
    n_runs = (grid ** len(b)) if samples is None else samples
    if n_runs > 100_000:
        raise ValueError(
            f"--grid {grid} over {len(b)} variables is {n_runs} runs (at most 100000); "
            "lower --grid or use --samples"
        )
    if scheduler:
        check_scheduler(scheduler, 10.0)
    with output_folder(out, force) as folder:
        (log or _quiet)(
            f"design of {_label(source)}: {n_runs} global runs of t_end = "
            f"{cfg.t_end / cfg.si_factor('time'):g}{unit}"
        )
        result = optimize_gains(
            cfg.plant_system,
            cfg.motion,
            cfg.initial,
            controller=ctl,
            objective=objective,
            objective_time=nd_time,
            bounds=b,
            constraints=lims,
            grid=grid,
            samples=samples,
            local=None if local == "none" else local,
            workers=workers,
            executor=executor,
            scheduler=scheduler,
            solver=dataclasses.replace(cfg.solver, t_end=cfg.t_end),
            progress=progress,
            log=detail,
        )
        rec = record(
            {
                "config_file": source,
                **cfg.provenance_record(),
                **result.to_dict(),
                **design_si_record(cfg, result, bounds, given),
            }
        )
        write_json(folder / "design.json", rec)
        ds = result.to_xarray()
        ds.attrs.update(config_sha256=cfg.digest())
        write_netcdf(folder / "landscape.nc", ds)
        if plot:
            for name, fig in (("landscape.png", result.plot()), ("pareto.png", result.pareto())):
                write_figure(folder / name, fig, dpi=110)
                _close(fig)
    optimum = rec.get("optimum_si", result.optimum)
    units = {
        k: SI_UNITS[DESIGN_SI_KINDS[k]] if si and k in DESIGN_SI_KINDS else "" for k in optimum
    }
    return DesignOutput(Path(out), result, rec, optimum, units)


# --------------------------------------------------------------------------------- sweep
@dataclass(frozen=True)
class SweepOutput:
    """What :func:`sweep` wrote.

    Attributes
    ----------
    dest : Path
        The sweep folder.
    info : dict
        :func:`~beamcart.io.sweep.run_sweep`'s counts (``runs``, ``ran``, ``skipped``,
        ``failed``, ``wall_time_s``, ``table``).
    """

    dest: Path
    info: dict[str, Any]


def sweep(
    spec: Sweep | str | Path,
    out: str | Path,
    force: bool = False,
    *,
    executor: str = "dask",
    workers: int | None = None,
    scheduler: str | None = None,
    scheduler_timeout: float = 10.0,
    progress: bool = False,
    log: Log | None = None,
) -> SweepOutput:
    """Run (or resume) a grid of configs into ``out``: ``runs/``, ``table.nc``, ``table.csv``.

    Parameters
    ----------
    spec : Sweep, str or Path
        The sweep, or its TOML spec.
    out : str or Path
        The sweep folder: resumed in place if it holds the same sweep; with ``force`` a folder
        beamcart wrote is rebuilt beside it and replaced only when the whole sweep completes.
    force : bool
        Start afresh.
    executor : {"serial", "process", "dask"}
        Where the runs execute.
    workers : int, optional
        Worker processes (default the CPU count).
    scheduler : str, optional
        Address of an existing Dask scheduler.
    scheduler_timeout : float
        Seconds to wait for ``scheduler`` to answer.
    progress : bool
        Show a progress bar.
    log : callable, optional
        Receives one-line progress messages.

    Returns
    -------
    SweepOutput
        ``info["failed"]`` counts the runs that did not complete.

    Raises
    ------
    SweepInterrupted
        On Ctrl-C, with ``out`` (the folder) and ``rebuilding`` (True: ``force`` was rebuilding
        the folder beside it, which is left unchanged; False: the finished runs are recorded in
        place and the same call resumes).
    """
    sw = spec if isinstance(spec, Sweep) else load_sweep(spec)
    workers = default_workers() if workers is None else workers
    if scheduler and executor != "dask":
        raise ValueError("--scheduler needs --executor dask")
    if scheduler:
        check_scheduler(scheduler, scheduler_timeout)
    _check_workers(workers)
    if executor == "dask":
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise ValueError(
                "the dask executor needs dask[distributed] (pip install "
                "'beamcart[sweep]'); or use --executor process"
            ) from None
    # every argument is valid: only now touch the filesystem. Resuming in place adds run records
    # and rewrites the table; it deletes nothing
    dest = Path(out)
    rebuilding = False
    try:
        with output_folder(dest, force, resume="sweep.json") as folder:
            rebuilding = folder != dest
            info = run_sweep(
                sw,
                folder,
                executor=executor,
                workers=workers,
                scheduler=scheduler,
                progress=progress,
                log=log,
            )
    except SweepInterrupted as exc:
        exc.out, exc.rebuilding = dest, rebuilding
        raise
    return SweepOutput(dest, info)


# ---------------------------------------------------------------------------------- plot
def _is_beamcart_png(path: Path) -> bool:
    try:
        from PIL import Image

        with Image.open(path) as im:
            return made_by_beamcart(str(im.info.get("Software", "")))
    except Exception:
        return False


def plot(
    response: str | Path,
    out: str | Path | None = None,
    force: bool = False,
    *,
    title: str | None = None,
) -> Path:
    """Re-draw a saved run (``response.nc``) as a PNG.

    Parameters
    ----------
    response : str or Path
        A ``response.nc`` written by :func:`run`.
    out : str or Path, optional
        The PNG (default ``<response>.replot.png`` beside the file).
    force : bool
        Replace an existing PNG that beamcart made.
    title : str, optional
        Figure title (default the file name).

    Returns
    -------
    Path
        The PNG written.
    """
    from ..solvers.result import Result

    src = Path(response)
    if not src.is_file():
        raise ValueError(f"{src}: no such file")
    dest = Path(out) if out else src.with_name(f"{src.stem}.replot.png")
    if dest.suffix.lower() != ".png":
        raise ValueError(f"--out {dest} must be a .png file")
    if dest.exists() and not dest.is_file():
        raise ValueError(f"--out {dest} exists and is not a file")
    if dest.exists() and not force:
        raise ValueError(f"{dest} exists (use --force to replace it)")
    if dest.exists() and not _is_beamcart_png(dest):
        raise ValueError(f"--out {dest} is not a figure beamcart made; --force will not replace it")
    check_output_path(dest.parent / ".beamcart-plot-check", force=False, flag="--out")
    result = Result.from_netcdf(src)
    fig = result.plot(title=title or src.stem)
    meta = image_metadata(run_description(result.config_sha256))
    write_figure(dest, fig, format="png", dpi=110, metadata=meta)
    _close(fig)
    return dest


# ------------------------------------------------------------------------------- animate
def animate(
    response: str | Path,
    out: str | Path,
    force: bool = False,
    *,
    fps: float | None = None,
    speed: float | None = None,
    frames: int | None = None,
    exaggerate: str | float = "auto",
    start: float | None = None,
    stop: float | None = None,
    title: str | None = None,
    progress: bool = False,
    log: Log | None = None,
) -> Any:
    """Render a saved run (``response.nc``) as an MP4 or GIF movie.

    Parameters
    ----------
    response : str or Path
        A ``response.nc`` written by :func:`run`.
    out : str or Path
        The movie: ``*.mp4`` (ffmpeg) or ``*.gif`` (Pillow).
    force : bool
        Replace a movie beamcart wrote.
    fps : float, optional
        Frames per second (default :data:`beamcart.viz.animate.DEFAULT_FPS`).
    speed : float, optional
        Time units per second of video.
    frames : int, optional
        Number of frames (instead of ``speed``).
    exaggerate : "auto" or float
        Factor on every drawn displacement (a number or its text).
    start, stop : float, optional
        The times shown.
    title : str, optional
        Title on every frame.
    progress : bool
        Show a progress bar; otherwise every tenth frame is reported to ``log``.
    log : callable, optional
        Receives the ``rendering ...`` line and the frame counts.

    Returns
    -------
    beamcart.viz.animate.Movie
    """
    from ..solvers.result import Result
    from ..viz.animate import (
        DEFAULT_FPS,
        check_gif_fps,
        frame_times,
        is_beamcart_movie,
        movie_format,
    )
    from ..viz.animate import animate as render

    fps = DEFAULT_FPS if fps is None else fps
    say = log or _quiet
    src = Path(response)
    if not src.is_file():
        raise ValueError(f"{src}: no such file")
    dest = Path(out)
    movie_format(dest)  # a ValueError naming --out
    if dest.exists() and not dest.is_file():
        raise ValueError(f"--out {dest} exists and is not a file")
    if dest.exists() and not force:
        raise ValueError(f"{dest} exists (use --force to replace it)")
    if dest.exists() and not is_beamcart_movie(dest):
        raise ValueError(f"--out {dest} is not a movie beamcart made; --force will not replace it")
    check_output_path(dest.parent / ".beamcart-animate-check", force=False, flag="--out")
    ex: Any = "auto"
    if exaggerate != "auto":
        try:
            ex = float(exaggerate)
        except ValueError:
            raise ValueError(f"--exaggerate {exaggerate!r} must be 'auto' or a number") from None
    result = Result.from_netcdf(src)
    # every argument is checked before the render starts (frame_times raises ValueError)
    n = frame_times(result.t, fps, speed, frames, start, stop).size
    if ex != "auto":
        check_real("--exaggerate", ex, lo=1e-3, hi=1e9)
    if movie_format(dest) == "gif":
        check_gif_fps(fps, "--fps")
    say(f"rendering {n} frames of {src} into {dest}")
    step = max(1, n // 10)

    def report(done: int, total: int) -> None:
        if done % step == 0 or done == total:
            say(f"  {done}/{total} frames")

    return render(
        result,
        dest,
        fps=fps,
        speed=speed,
        frames=frames,
        exaggerate=ex,
        start=start,
        stop=stop,
        title=title,
        progress=True if progress else report,
    )


# ------------------------------------------------------------------------------ slowflow
@dataclass(frozen=True)
class SlowflowOutput:
    """What :func:`slowflow` wrote.

    Attributes
    ----------
    dest : Path
        The output folder.
    slow : SlowFlowResult
        The slow flow.
    full : Result or None
        The full simulation of the overlay (None with ``full=False``).
    slow_time, full_time : float or None
        Wall seconds of each (``full_time`` None without the full simulation).
    record : dict
        What ``slowflow.json`` holds.
    first_call : bool
        Whether this was the process's first slow flow (its time includes compilation and the
        modes along the path).
    """

    dest: Path
    slow: Any
    full: Any
    slow_time: float
    full_time: float | None
    record: dict[str, Any]
    first_call: bool = False

    @property
    def timing(self) -> str:
        """The timing line ``beamcart slowflow`` prints (:func:`slowflow_timing`)."""
        return slowflow_timing(self.slow_time, self.full_time, self.first_call)


def slowflow_timing(slow_s: float, full_s: float | None, first_call: bool) -> str:
    """Say how long the slow flow took, against the full model when it ran.

    Parameters
    ----------
    slow_s : float
        Wall seconds of the slow flow.
    full_s : float or None
        Wall seconds of the full simulation (None: not run).
    first_call : bool
        The process's first slow flow: its time includes compilation and the modes along the
        path, which later calls in the same process reuse (``docs/slowflow.md``, "Cost").

    Returns
    -------
    str
        ``slow flow X ms [(first call, ...)] [vs full model Y s: Z x faster|slower]``.
    """
    line = f"slow flow {1e3 * slow_s:.1f} ms"
    if first_call:
        line += " (first call, includes compilation and modes along the path)"
    if full_s:
        x = full_s / slow_s
        z, word = (x, "faster") if x >= 1 else (1 / x, "slower")
        times = f"{z:.0f}" if z >= 10 else f"{z:.2g}"
        line += f" vs full model {full_s:.2f} s: {times} x {word}"
    return line


def slowflow(
    config: Config,
    out: str | Path,
    force: bool = False,
    *,
    full: bool = True,
    plot: bool = True,
    band: float = 0.25,
    log: Log | None = None,
) -> SlowflowOutput:
    """Slow flow (multiple scales) of a run, over the full model; write envelopes and figure.

    Writes ``slowflow.json`` (envelopes, timings; for an SI config also in SI units),
    ``slowflow.nc`` and, with ``plot``, ``slowflow.png``. Everything is computed (and checked)
    before anything is written.

    Parameters
    ----------
    config : RunConfig, str or Path
        The run config, or its TOML file.
    out : str or Path
        The output folder (checked before any work).
    force : bool
        Replace an existing output folder that beamcart wrote.
    full : bool
        Also run the full simulation (the overlay, the full-model timing, the errors).
    plot : bool
        Draw ``slowflow.png``.
    band : float
        Resonance band of the kept terms, rad/tau, in (0, 10].
    log : callable, optional
        Receives the ``full simulation of ...`` line.

    Returns
    -------
    SlowflowOutput

    Raises
    ------
    RuntimeError
        If the slow flow diverges or the full simulation stops early (nothing is written).
    """
    import numpy as np

    from ..analysis.metrics import envelope
    from ..analysis.slowflow import SIGNALS, solve
    from ..analysis.slowflow.kernel import sf_run
    from ..core.executors import INTERRUPTED_MESSAGE
    from ..solvers.simulate import simulate

    cfg, source = _config(config)
    if not (math.isfinite(band) and 0 < band <= 10):
        raise ValueError(f"--band = {band!r} must be in (0, 10]")
    check_output_path(out, force)  # before any work
    sc = cfg.scales
    first_call = not sf_run.signatures  # the compiled kernel not loaded yet in this process
    with warnings.catch_warnings():  # a divergence is the error below, not also a warning
        warnings.filterwarnings("ignore", message="the slow flow diverged")
        slow = solve(
            cfg.plant_system,
            cfg.motion,
            cfg.initial,
            cfg.bound_controller,
            cfg.t_end,
            band=band,
            sample_dt=max(cfg.solver.sample_dt, 1e-3),
        )
    if not slow.complete:
        raise RuntimeError(f"{slow.message}; nothing was written")
    t_slow = slow.wall_time
    res = None
    t_full = None
    if full:
        (log or _quiet)(
            f"full simulation of {_label(source)} (t_end = {_t_end_text(cfg)}) for the overlay"
        )
        t0 = time.perf_counter()
        res = simulate(
            cfg.plant_system,
            cfg.motion,
            cfg.initial,
            None,
            cfg.bound_controller,
            solver=dataclasses.replace(cfg.solver, t_end=cfg.t_end),
        )
        t_full = time.perf_counter() - t0
        if not res.complete:  # an overlay on part of a run would be misread: nothing written
            if res.stats.message.startswith(INTERRUPTED_MESSAGE):
                raise KeyboardInterrupt
            raise RuntimeError(
                f"the full simulation for the overlay stopped early ({res.stats.message}); "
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
        if res is not None:
            ef = envelope(res.t, getattr(res, name))
            esf = np.interp(res.t, ts, es)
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
    ds = slow.to_xarray(sc)
    ds.attrs.update(config_sha256=cfg.digest())
    slow_record = record(
        {
            "config_file": source,
            **cfg.provenance_record(),
            "model": ds.attrs["model"],  # what slowflow.nc says it is
            "band": band,
            "step": slow.step,
            "terms_kept": int(slow.rows.size),
            "timings": {
                "slowflow_s": t_slow,
                "full_s": t_full,
                "ratio": (t_full / t_slow) if t_full else None,
            },
            "envelopes": summary,
        }
    )
    if sc is not None:  # the same in SI units (the NetCDF has the times in s alongside)

        def in_si(k: str, v: float) -> tuple[str, float]:
            return ("t_peak_s", v * sc.time) if k == "t_peak" else (f"{k}_m", v * sc.length)

        slow_record["si"] = {
            "envelopes": {
                name: dict(in_si(k, v) for k, v in rec.items() if k != "max_error_over_peak")
                for name, rec in summary.items()
            },
            "scales": {"length_m": sc.length, "time_s": sc.time, "mass_kg": sc.mass},
        }
    with output_folder(out, force) as folder:
        write_json(folder / "slowflow.json", slow_record)
        write_netcdf(folder / "slowflow.nc", ds)
        if plot:
            fig = slow.plot(res)
            write_figure(folder / "slowflow.png", fig, dpi=110)
            _close(fig)
    return SlowflowOutput(Path(out), slow, res, t_slow, t_full, slow_record, first_call)
