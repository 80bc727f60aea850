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
the per-run files, so an interrupted-and-resumed sweep gives exactly the same table.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError, parse_config
from .fileio import atomic_write, digest, write_text
from .version import __version__

__all__ = ["EXECUTORS", "Sweep", "load_sweep", "run_sweep"]

EXECUTORS = ("serial", "process", "dask")
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: the base config dict and one override dict per run."""

    base: dict[str, Any]
    runs: tuple[dict[str, Any], ...]
    batch_size: int = 4

    def configs(self) -> list[dict[str, Any]]:
        """Return the full config mapping of every run: the base with its overrides applied.

        Returns
        -------
        list of dict
            One per run, in run order; ``base`` is deep-copied, not modified.

        Raises
        ------
        ConfigError
            If an override key is not of the form ``"section.field"``.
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


def _apply(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    cfg = copy.deepcopy(base)
    for path, value in overrides.items():
        section, _, key = path.partition(".")
        if not key or "." in key:
            raise ConfigError(f"sweep key {path!r} must be 'section.field' (e.g. 'system.m')")
        cfg.setdefault(section, {})[key] = value
    return cfg


def config_hash(cfg: dict[str, Any]) -> str:
    """Return the canonical hash of one run's config (``RunConfig.digest``, as ``beamcart run``).

    Parameters
    ----------
    cfg : dict
        A run config mapping (already validated by :func:`load_sweep`).

    Returns
    -------
    str
    """
    return parse_config(cfg).digest()


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep spec; every run's config is validated before anything runs."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: malformed TOML ({exc})") from None
    unknown = sorted(set(data) - {"base", "grid", "runs", "sweep"})
    if unknown:
        raise ConfigError(
            f"{path}: unknown section [{unknown[0]}] (allowed: base, grid, runs, sweep)"
        )
    base = data.get("base", {})
    if isinstance(base, str):
        from .config import load_config

        base = load_config(
            (path.parent / base) if not Path(base).is_absolute() else Path(base)
        ).to_dict()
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
    opts = data.get("sweep", {})
    bad = sorted(set(opts) - {"batch_size"})
    if bad:
        raise ConfigError(f"{path}: [sweep] unknown key {bad[0]!r} (allowed: batch_size)")
    batch = opts.get("batch_size", 4)
    if isinstance(batch, bool) or not isinstance(batch, int) or not 1 <= batch <= 10_000:
        raise ConfigError(
            f"{path}: [sweep] batch_size = {batch!r} must be an integer in [1, 10000]"
        )
    sweep = Sweep(base=base, runs=runs, batch_size=batch)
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
    row["energy_initial"] = m["energy"]["initial"]
    row["energy_final"] = m["energy"]["final"]
    row["energy_ratio"] = m["energy"]["final_over_initial"]
    return row


def _run_one(index: int, cfg_dict: dict[str, Any], runs_dir: str) -> dict[str, Any]:
    """Simulate one config and record it (worker side); returns the record."""
    from . import metrics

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
    record = {
        "index": index,
        "config_sha256": sha,
        "row": row,
        "wall_time_s": time.perf_counter() - t0,
        "pid": os.getpid(),
    }
    text = json.dumps(record, allow_nan=True)
    atomic_write(path, lambda tmp: tmp.write_text(text))
    return record


def _run_batch(batch: list[tuple[int, dict[str, Any]]], runs_dir: str) -> list[dict[str, Any]]:
    return [_run_one(i, c, runs_dir) for i, c in batch]


def _batches(items: list[Any], size: int) -> list[list[Any]]:
    return [items[i : i + size] for i in range(0, len(items), size)]


def _execute(
    todo: list[tuple[int, dict[str, Any]]],
    runs_dir: Path,
    executor: str,
    workers: int,
    batch_size: int,
    scheduler: str | None,
    on_done: Callable[[dict[str, Any]], None],
) -> None:
    batches = _batches(todo, batch_size)
    if executor == "serial":
        for b in batches:
            for rec in _run_batch(b, str(runs_dir)):
                on_done(rec)
        return
    if executor == "process":
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        ctx = mp.get_context("spawn")  # no fork of a process holding threads/numba state
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futs = [pool.submit(_run_batch, b, str(runs_dir)) for b in batches]
            for f in as_completed(futs):
                for rec in f.result():
                    on_done(rec)
        return
    if executor == "dask":
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as das_completed

        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
            client = Client(cluster)
        try:
            dfuts = client.map(_run_batch, batches, runs_dir=str(runs_dir), pure=False)
            for f in das_completed(dfuts):
                for rec in f.result():
                    path = _run_file(runs_dir, rec["index"], rec["config_sha256"])
                    if not path.exists():  # a remote worker without our filesystem
                        write_text(path, json.dumps(rec, allow_nan=True))
                    on_done(rec)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    raise ValueError(f"executor = {executor!r} is not one of {', '.join(EXECUTORS)}")


def _collect(sweep: Sweep, runs_dir: Path) -> list[dict[str, Any]]:
    rows = []
    for i, cfg in enumerate(sweep.configs()):
        path = _run_file(runs_dir, i, config_hash(cfg))
        rec = json.loads(path.read_text())
        rows.append(
            {"run": i, **{k: sweep.runs[i].get(k) for k in sweep.input_names}, **rec["row"]}
        )
    return rows


def _write_table(rows: list[dict[str, Any]], out: Path) -> None:
    import xarray as xr

    names: list[str] = []
    for r in rows:
        names += [k for k in r if k not in names]
    data = {}
    for k in names:
        if k == "run":
            continue
        vals = [r.get(k) for r in rows]
        if all(isinstance(v, bool) or v is None for v in vals):
            arr = np.array([bool(v) for v in vals])
        elif all(isinstance(v, int | float) or v is None for v in vals):
            arr = np.array([np.nan if v is None else float(v) for v in vals])
        else:
            arr = np.array(["" if v is None else str(v) for v in vals], dtype=object)
        data[k.replace(".", "__")] = (("run",), arr, {"name": k})
    ds = xr.Dataset(data, coords={"run": np.arange(len(rows))})
    atomic_write(out / "table.nc", lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))
    header = ",".join(n for n in names)
    lines = [header] + [
        ",".join("" if r.get(k) is None else str(r.get(k)) for k in names) for r in rows
    ]
    atomic_write(out / "table.csv", lambda tmp: tmp.write_text("\n".join(lines) + "\n"))


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    executor: str = "serial",
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) a sweep into ``out_dir``; returns counts and the table paths."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor = {executor!r} is not one of {', '.join(EXECUTORS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 1024:
        raise ValueError(f"workers = {workers!r} must be an integer in [1, 1024]")
    say = log or (lambda _m: None)
    out = Path(out_dir)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    spec_file = out / "sweep.json"
    spec_sha = sweep.digest()
    if spec_file.exists():
        old = json.loads(spec_file.read_text())
        if old.get("sha256") != spec_sha:
            raise ValueError(
                f"{out} holds a different sweep (spec hash {old.get('sha256', '?')[:12]}"
                f" != {spec_sha[:12]}); use another --out or --force"
            )
    else:
        text = json.dumps(
            {
                "sha256": spec_sha,
                "beamcart_version": __version__,
                "base": sweep.base,
                "runs": list(sweep.runs),
                "batch_size": sweep.batch_size,
            },
            indent=1,
        )
        atomic_write(spec_file, lambda tmp: tmp.write_text(text))
    configs = sweep.configs()
    todo = [
        (i, c) for i, c in enumerate(configs) if not _run_file(runs_dir, i, config_hash(c)).exists()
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
    try:
        if todo:
            _execute(todo, runs_dir, executor, workers, sweep.batch_size, scheduler, on_done)
    finally:
        if bar is not None:
            bar.close()
    rows = _collect(sweep, runs_dir)
    _write_table(rows, out)
    return {
        "runs": len(configs),
        "ran": len(todo),
        "skipped": done0,
        "failed": failed,
        "wall_time_s": time.perf_counter() - t0,
        "table": str(out / "table.nc"),
    }
