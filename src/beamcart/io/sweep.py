"""Parameter sweeps: grids over config fields, run on serial, process or Dask executors, resumable.

A sweep spec (TOML) has a ``[base]`` run config (inline sections, or ``base = "path.toml"``) and
either a ``[grid]`` of dotted config paths with value lists (Cartesian product) or a list of
``[[runs]]`` tables of overrides::

    base = "examples/set2.toml"
    [grid]
    "controller.kdp" = [0.0, 0.1, 0.3]
    "controller.kdq" = [0.0, 0.3, 0.9]
    "system.m" = [0.5, 1.0]
    "motion.t3" = [300.0, 400.0]

Every run is identified by its index and the SHA-256 of its full config. When a run finishes its
worker writes ``runs/run_<index>_<hash>.json`` atomically, so a sweep that is killed loses only the
runs in flight; the same command again skips every run whose file exists. At the end the rows are
collected into ``table.nc`` (NetCDF, dimension ``run``) and ``table.csv``: the inputs (overridden
fields) and the metrics (envelopes, settling times, energy) of each run. Wall-clock times stay in
the per-run files, so an interrupted-and-resumed sweep gives exactly the same table. A missing
number (a settling time never reached, a metric of a failed run) is NaN in ``table.nc`` and an
empty field in ``table.csv``.

**SI sweeps.** The base is the config *as written*: with ``base = "path.toml"`` the file's TOML
tables (a relative path is taken from the spec's folder), not its converted form. When the base
has a ``[physical]`` section every override is in its SI units (``controller.kdp`` in N s/m,
``solver.t_end`` in s, ``plant.m`` in kg), ``physical.<field>`` keys can be swept and
``system.<field>`` keys cannot (and the other way round for a nondimensional base). Each run's
config is converted by :func:`beamcart.config.parse_config`, so its hash is that of
``beamcart run`` on the same file. The table then also has ``nondim.<section>.<field>`` columns:
the nondimensional value of every overridden field and of every field that differs between runs
(e.g. ``nondim.system.m`` and the gains when ``physical.mass`` is swept).

**Interruptions.** Ctrl-C (SIGINT) stops the runs in flight (they are not recorded), shuts the
workers down and raises :class:`SweepInterrupted`; the finished runs' files stay and the same
command resumes.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import provenance
from ..core.executors import (
    EXECUTORS,
    INTERRUPTED_MESSAGE,
    check_workers,
    interruptible,
    run_items,
    stop_requested,
)
from ..core.fileio import digest, write_netcdf, write_text
from .config import ConfigError, RunConfig, parse_config, read_toml

__all__ = ["EXECUTORS", "Sweep", "SweepInterrupted", "load_sweep", "run_sweep"]

MAX_RUNS = 1_000_000
#: The CF ``title`` of a sweep's ``table.nc``.
TABLE_TITLE = "beamcart sweep: the inputs and metrics of each run, one row per run"
#: Prefix of the columns holding the nondimensional values of an SI sweep.
NONDIM = "nondim."


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C (SIGINT); the finished runs are recorded, the rest are not.

    Parameters
    ----------
    done : int
        Runs whose record exists (finished before or during this call).
    total : int
        Runs of the sweep.

    Attributes
    ----------
    out : Path or None
        The sweep folder, when :func:`beamcart.io.jobs.sweep` ran it.
    rebuilding : bool
        Whether the sweep was being rebuilt beside ``out`` (``force``): ``out`` is unchanged and
        nothing is kept; otherwise the finished runs are recorded and the same call resumes.
    """

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"sweep interrupted ({done} of {total} runs done)")
        self.done = done
        self.total = total
        self.out: Path | None = None
        self.rebuilding = False


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the base config as written and one override dict per run.

    Parameters
    ----------
    base : dict
        The base run config as written (TOML tables; SI units if it has ``[physical]``).
    runs : tuple of dict
        Overrides (``"section.field": value``, in the base's units), one per run.
    batch_size : int
        Runs per task sent to a worker.
    """

    base: dict[str, Any]
    runs: tuple[dict[str, Any], ...]
    batch_size: int = 4

    @property
    def physical(self) -> bool:
        """Whether the base is in SI units (has a ``[physical]`` section)."""
        return "physical" in self.base

    def configs(self) -> list[dict[str, Any]]:
        """Return the full config mapping of every run: the base with its overrides applied.

        Returns
        -------
        list of dict
            One per run, in run order, in the units of the base (convert with
            :func:`beamcart.config.parse_config`); ``base`` is deep-copied, not modified.

        Raises
        ------
        ConfigError
            If an override key is not of the form ``"section.field"``, or names ``system`` for
            an SI base or ``physical`` for a nondimensional one.
        """
        return [_apply(self.base, ov) for ov in self.runs]

    def digest(self) -> str:
        """SHA-256 of the spec (base config and overrides).

        Returns
        -------
        str
        """
        return digest({"base": self.base, "runs": list(self.runs)})

    @property
    def input_names(self) -> list[str]:
        """Dotted config paths overridden by any run, in order of first appearance."""
        names: list[str] = []
        for ov in self.runs:
            names += [k for k in ov if k not in names]
        return names


def _check_key(base: dict[str, Any], path: str) -> None:
    """Refuse an override key that is malformed or in the wrong unit system for ``base``."""
    section, _, key = path.partition(".")
    if not key or "." in key:
        raise ConfigError(f"sweep key {path!r} must be 'section.field' (e.g. 'system.m')")
    if section == "system" and "physical" in base:
        raise ConfigError(
            f"sweep key {path!r}: the base is in SI units ([physical]); sweep "
            f"'physical.<field>' (e.g. 'physical.mass') instead of [system] fields"
        )
    if section == "physical" and "physical" not in base:
        raise ConfigError(
            f"sweep key {path!r}: the base has no [physical] section (it is nondimensional); "
            f"sweep 'system.<field>' instead"
        )


def _apply(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    cfg = copy.deepcopy(base)
    for path, value in overrides.items():
        _check_key(base, path)
        section, _, key = path.partition(".")
        table = cfg.setdefault(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"sweep key {path!r}: [{section}] of the base is not a table")
        table[key] = value
    return cfg


def _read_base(spec: Path, name: str) -> dict[str, Any]:
    """Read the run config a spec's ``base = "..."`` names, as written (no conversion)."""
    file = Path(name) if Path(name).is_absolute() else spec.parent / name
    try:
        return read_toml(file)
    except ConfigError as exc:
        raise ConfigError(f"{spec}: base {exc}") from None


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep spec; every run's config is validated before anything runs.

    Parameters
    ----------
    path : str or Path
        The spec (TOML): ``base`` (inline tables or the path of a run config, relative to the
        spec's folder), ``[grid]`` or ``[[runs]]``, optional ``[sweep]``.

    Returns
    -------
    Sweep

    Raises
    ------
    ConfigError
        One line naming the spec, and the run and field at fault.
    """
    path = Path(path)
    data = read_toml(path)
    unknown = sorted(set(data) - {"base", "grid", "runs", "sweep"})
    if unknown:
        raise ConfigError(
            f"{path}: unknown section [{unknown[0]}] (allowed: base, grid, runs, sweep)"
        )
    base = data.get("base", {})
    if isinstance(base, str):
        base = _read_base(path, base)
    elif not isinstance(base, dict):
        raise ConfigError(f"{path}: base must be a table or the path of a run config")
    grid = data.get("grid")
    listed = data.get("runs")
    if (grid is None) == (listed is None):
        raise ConfigError(f"{path}: give exactly one of [grid] or [[runs]]")
    if grid is not None:
        if not isinstance(grid, dict) or not grid:
            raise ConfigError(f"{path}: [grid] must map 'section.field' keys to value lists")
        for k, v in grid.items():
            if not isinstance(v, list) or not v:
                raise ConfigError(f"{path}: [grid] {k!r} must be a non-empty list of values")
        n = math.prod(len(v) for v in grid.values())
        if n > MAX_RUNS:
            raise ConfigError(f"{path}: the grid has {n} runs; at most {MAX_RUNS} are allowed")
        keys = list(grid)
        runs = tuple(
            dict(zip(keys, vals, strict=True)) for vals in itertools.product(*grid.values())
        )
    else:
        if not isinstance(listed, list) or not all(isinstance(r, dict) for r in listed):
            raise ConfigError(f"{path}: [[runs]] must be a list of tables of overrides")
        runs = tuple(dict(r) for r in listed)
        if not runs:
            raise ConfigError(f"{path}: [[runs]] is empty: a sweep needs at least one run")
    opts = data.get("sweep", {})
    if not isinstance(opts, dict):
        raise ConfigError(f"{path}: [sweep] must be a table (allowed key: batch_size)")
    bad = sorted(set(opts) - {"batch_size"})
    if bad:
        raise ConfigError(f"{path}: [sweep] unknown key {bad[0]!r} (allowed: batch_size)")
    batch = opts.get("batch_size", 4)
    if isinstance(batch, bool) or not isinstance(batch, int) or not 1 <= batch <= 10_000:
        raise ConfigError(
            f"{path}: [sweep] batch_size = {batch!r} must be an integer in [1, 10000]"
        )
    sweep = Sweep(base=base, runs=runs, batch_size=batch)
    for key in sweep.input_names:
        try:
            _check_key(base, key)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    for i, cfg in enumerate(sweep.configs()):
        try:
            parse_config(cfg)
        except ConfigError as exc:
            raise ConfigError(f"{path}: run {i} ({_describe(sweep.runs[i])}): {exc}") from None
    return sweep


def _describe(ov: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in ov.items()) or "base"


# ------------------------------------------------------------------------------ running
def _run_file(runs_dir: Path, index: int, digest: str) -> Path:
    return runs_dir / f"run_{index:05d}_{digest[:12]}.json"


def _flatten_metrics(m: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for sig in ("p", "q", "tip"):
        row[f"{sig}_max"] = m[sig]["max_abs"]
        row[f"{sig}_settling"] = m[sig]["settling_time"]
        for t, v in m[sig]["envelope"].items():
            row[f"{sig}_env_{t}"] = v
    # residual vibration energy about the quasi-static equilibrium (metrics.vibration_energy),
    # not the total: the total holds the static offset of the p spring under deceleration
    row["vibration_energy_initial"] = m["energy"]["initial"]
    row["vibration_energy_final"] = m["energy"]["final"]
    row["vibration_energy_ratio"] = m["energy"]["final_over_initial"]
    return row


def _run_one(item: tuple[int, dict[str, Any]], runs_dir: str) -> dict[str, Any]:
    """Simulate one config and record it (worker side); returns the record.

    An interrupted run (SIGINT) raises KeyboardInterrupt and writes nothing.
    """
    from ..analysis import metrics

    index, cfg_dict = item
    t0 = time.perf_counter()
    cfg = parse_config(cfg_dict)
    sha = cfg.digest()
    path = _run_file(Path(runs_dir), index, sha)
    try:
        r = cfg.simulate()
        row = _flatten_metrics(metrics.summarize(r))
        row.update(
            complete=r.complete,
            message=r.stats.message,
            steps=r.stats.steps,
            rhs_evals=r.stats.rhs_evals,
        )
    except Exception as exc:  # a failing run is recorded, not fatal for the sweep
        row = {"complete": False, "message": f"{type(exc).__name__}: {exc}"}
    if stop_requested() or (
        not row["complete"] and str(row["message"]).startswith(INTERRUPTED_MESSAGE)
    ):
        raise KeyboardInterrupt  # stopped by Ctrl-C: not a result, the run is redone on resume
    record = {
        "index": index,
        **cfg.provenance_record(),
        "row": row,
        "wall_time_s": time.perf_counter() - t0,
        "pid": os.getpid(),
    }
    write_text(path, json.dumps(record, allow_nan=True))
    return record


def _execute(
    todo: list[tuple[int, dict[str, Any]]],
    runs_dir: Path,
    executor: str,
    workers: int,
    batch_size: int,
    scheduler: str | None,
    on_done: Callable[[dict[str, Any]], None],
) -> None:
    def record(rec: dict[str, Any]) -> None:
        path = _run_file(runs_dir, rec["index"], rec["config_sha256"])
        if not path.exists():  # a remote Dask worker without our filesystem
            write_text(path, json.dumps(rec, allow_nan=True))
        on_done(rec)

    run_items(
        _run_one,
        todo,
        executor=executor,
        workers=workers,
        batch_size=batch_size,
        scheduler=scheduler,
        on_done=record,
        kwargs={"runs_dir": str(runs_dir)},
    )


def _nondim_names(sweep: Sweep, parsed: list[RunConfig]) -> list[str]:
    """Nondimensional fields an SI sweep's table shows: the overridden ones and all that vary."""
    if not sweep.physical:
        return []
    dicts = [p.to_dict() for p in parsed]
    names = []
    for section in dict.fromkeys(s for d in dicts for s in d):
        for key in dict.fromkeys(k for d in dicts for k in d.get(section, {})):
            vals = [d.get(section, {}).get(key) for d in dicts]
            if f"{section}.{key}" in sweep.input_names or any(v != vals[0] for v in vals):
                names.append(f"{section}.{key}")
    return names


def _valid_record(path: Path) -> bool:
    """Tell whether ``path`` is a complete run record (a damaged one is run again)."""
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(rec, dict) and isinstance(rec.get("row"), dict)


def _collect(
    sweep: Sweep, parsed: list[RunConfig], hashes: list[str], runs_dir: Path
) -> list[dict[str, Any]]:
    nondim = _nondim_names(sweep, parsed)
    rows = []
    for i, (cfg, sha) in enumerate(zip(parsed, hashes, strict=True)):
        rec = json.loads(_run_file(runs_dir, i, sha).read_text())
        d = cfg.to_dict()
        values = {}
        for name in nondim:
            section, _, key = name.partition(".")
            values[NONDIM + name] = d.get(section, {}).get(key)
        rows.append(
            {
                "run": i,
                **{k: sweep.runs[i].get(k) for k in sweep.input_names},
                **values,
                **rec["row"],
            }
        )
    return rows


def _column(vals: list[Any]) -> tuple[np.ndarray, dict[str, Any]]:
    """One table column as an array and its NetCDF encoding.

    Booleans only when every value is a real bool; numbers (with None as NaN) as float64 with
    ``_FillValue = NaN``; anything else as strings (None as "").
    """
    if all(isinstance(v, bool | np.bool_) for v in vals):
        return np.array([bool(v) for v in vals]), {}
    if all(v is None or isinstance(v, int | float | np.integer | np.floating) for v in vals):
        arr = np.array([np.nan if v is None else float(v) for v in vals], dtype=np.float64)
        return arr, {"_FillValue": np.nan}
    return np.array(["" if v is None else str(v) for v in vals], dtype=object), {}


def _csv_value(v: Any) -> Any:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return v


def _long_name_and_units(name: str, si: bool) -> dict[str, str]:
    """CF attributes of a table column: inputs in the base's units, metrics nondimensional."""
    from .config import si_unit

    section, _, key = name.partition(".")
    if section in ("system", "physical", "plant", "motion", "initial", "controller", "solver"):
        unit = si_unit(section, key) if si else ""
        return {"long_name": f"input {name}", "units": unit or "1"}
    if name.startswith("nondim."):
        return {"long_name": f"input {name[7:]}, nondimensional (eq. 2.1)", "units": "1"}
    return {"long_name": name.replace("_", " "), "units": "1"}


def _write_table(
    rows: list[dict[str, Any]], out: Path, attrs: dict[str, Any] | None = None, si: bool = False
) -> None:
    import xarray as xr

    names: list[str] = []
    for r in rows:
        names += [k for k in r if k not in names]
    data = {}
    encoding = {}
    for k in names:
        if k == "run":
            continue
        arr, enc = _column([r.get(k) for r in rows])
        var = k.replace(".", "__")
        meta = {"name": k}
        if arr.dtype != object:
            meta.update(_long_name_and_units(k, si))
        else:  # text: a long name, no units
            meta["long_name"] = _long_name_and_units(k, si)["long_name"]
            enc = {**enc, "zlib": True, "complevel": 4}
        data[var] = (("run",), arr, meta)
        if enc:
            encoding[var] = enc
    ds = xr.Dataset(
        data,
        coords={"run": ("run", np.arange(len(rows)), {"long_name": "run index", "units": "1"})},
        attrs=provenance.netcdf_attrs(attrs, title=TABLE_TITLE),
    )
    write_netcdf(out / "table.nc", ds, encoding)
    text = io.StringIO(newline="")
    w = csv.writer(text, lineterminator="\n")  # quotes fields with , " or newlines
    w.writerow(names)
    w.writerows([_csv_value(r.get(k)) for k in names] for r in rows)
    write_text(out / "table.csv", text.getvalue())


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    executor: str = "serial",
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) a sweep into ``out_dir``; returns counts and the table paths.

    Parameters
    ----------
    sweep : Sweep
        From :func:`load_sweep`.
    out_dir : str or Path
        Sweep folder: ``sweep.json``, ``runs/``, ``table.nc``, ``table.csv``. Runs whose record
        exists there are skipped.
    executor : {"serial", "process", "dask"}
        Where the runs execute.
    workers : int
        Worker processes for ``process`` and ``dask``.
    scheduler : str, optional
        Address of an existing Dask scheduler.
    progress : bool
        Show a progress bar.
    log : callable, optional
        Receives one-line progress messages.

    Returns
    -------
    dict
        ``runs``, ``ran``, ``skipped``, ``failed`` (incomplete runs of this call),
        ``wall_time_s`` and ``table`` (path of ``table.nc``).

    Raises
    ------
    ValueError
        For a bad executor or worker count, or an ``out_dir`` holding a different sweep.
    SweepInterrupted
        On Ctrl-C (SIGINT): the runs in flight are dropped, the finished ones stay recorded and
        no table is written.
    """
    check_workers(executor, workers)
    say = log or (lambda _m: None)
    out = Path(out_dir)
    spec_sha = sweep.digest()
    configs = sweep.configs()
    parsed = [parse_config(c) for c in configs]
    hashes = [p.digest() for p in parsed]
    spec_file = out / "sweep.json"
    if spec_file.exists():
        try:
            old = json.loads(spec_file.read_text(encoding="utf-8"))
            if not isinstance(old, dict) or not isinstance(old.get("sha256"), str):
                raise ValueError("no spec hash")
        except (OSError, ValueError) as exc:
            raise ValueError(
                f"{spec_file} is not a readable beamcart sweep record ({exc}); use another "
                "--out, or remove the folder if it is a damaged sweep of yours"
            ) from None
        if old.get("sha256") != spec_sha:
            raise ValueError(
                f"{out} holds a different sweep (spec hash {old.get('sha256', '?')[:12]}"
                f" != {spec_sha[:12]}); use another --out or --force"
            )
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    if not spec_file.exists():
        text = json.dumps(
            provenance.record(
                sha256=spec_sha, base=sweep.base, runs=list(sweep.runs), batch_size=sweep.batch_size
            ),
            indent=1,
        )
        write_text(spec_file, text)

    def n_done() -> int:
        return sum(_valid_record(_run_file(runs_dir, i, h)) for i, h in enumerate(hashes))

    todo = [
        (i, c)
        for i, (c, h) in enumerate(zip(configs, hashes, strict=True))
        if not _valid_record(_run_file(runs_dir, i, h))  # damaged records run again
    ]
    done0 = len(configs) - len(todo)
    say(
        f"sweep: {len(configs)} runs, {done0} already done, {len(todo)} to run "
        f"({executor}, {workers if executor != 'serial' else 1} worker(s))"
    )
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(configs), initial=done0, unit="run", desc="sweep")
    failed = 0

    def on_done(rec: dict[str, Any]) -> None:
        nonlocal failed
        failed += 0 if rec["row"].get("complete") else 1
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    with interruptible():
        try:
            try:
                if todo:
                    _execute(
                        todo, runs_dir, executor, workers, sweep.batch_size, scheduler, on_done
                    )
            finally:
                if bar is not None:
                    bar.close()
            rows = _collect(sweep, parsed, hashes, runs_dir)
            _write_table(rows, out, {"sweep_sha256": spec_sha}, si=sweep.physical)
        except KeyboardInterrupt:
            raise SweepInterrupted(n_done(), len(configs)) from None
    return {
        "runs": len(configs),
        "ran": len(todo),
        "skipped": done0,
        "failed": failed,
        "wall_time_s": time.perf_counter() - t0,
        "table": str(out / "table.nc"),
    }
