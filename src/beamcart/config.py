"""TOML run configurations <-> objects, validated with messages that name the field.

A run config has the sections ``[system]``, ``[motion]``, ``[initial]``, ``[controller]`` and
``[solver]``; every key is optional except where a section needs one (``motion.kind`` chooses
the profile, ``controller.kind`` the controller). See ``examples/*.toml``. Unknown sections or
keys are errors (a typo must not silently fall back to a default).

**Physical units.** A ``[physical]`` section (the fields of :class:`beamcart.Physical` plus
``n_modes`` and ``formulation``) replaces ``[system]``; the whole file is then in SI: lengths
(positions s, s0, s1, the table's s, initial tip, p, q) in metres, times (t1, t2, t3, T, the
table's t, t_end, sample_dt, max_step, grid_dt) in seconds, position gains kp, kq in N/m and
velocity gains kdp, kdq in N s/m. They are converted with eq. (2.1): ``t / tau``, ``x / l``,
``K tau^2 / m_cart`` and ``c tau / m_cart``. Results stay nondimensional; ``summary.json``
records the scales.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .control import ConstantGains
from .motion import Motion, _motion_from_dict
from .params import System
from .result import Initial

__all__ = ["ConfigError", "RunConfig", "Solver", "load_config", "parse_config"]


class ConfigError(ValueError):
    """A config problem; the message names the file, the section and the field."""


@dataclass(frozen=True)
class Solver:
    """Solver settings of a run (arguments of :func:`beamcart.simulate`)."""

    t_end: float | None = None
    method: str = "DOP853"
    backend: str = "fast"
    rtol: float = 1e-8
    atol: float = 1e-11
    sample_dt: float = 0.01
    max_step: float = math.inf

    def kwargs(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "backend": self.backend,
            "rtol": self.rtol,
            "atol": self.atol,
            "sample_dt": self.sample_dt,
            "max_step": self.max_step,
        }

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        if d["t_end"] is None:
            del d["t_end"]
        if math.isinf(d["max_step"]):
            del d["max_step"]
        return d


def _controller_from_dict(d: dict[str, Any]) -> Any:
    d = dict(d)
    kind = d.pop("kind", "constant")
    if kind == "constant":
        return ConstantGains(**d)
    if kind == "internal_resonance":
        from .tuning import InternalResonanceController

        return InternalResonanceController(**d)
    raise ValueError(f"controller.kind = {kind!r} is not one of constant, internal_resonance")


@dataclass(frozen=True)
class RunConfig:
    """Everything one simulation needs."""

    system: System = field(default_factory=System)
    motion: Motion = field(default_factory=lambda: _motion_from_dict({"kind": "trapezoid"}))
    initial: Initial = field(default_factory=Initial)
    controller: Any = field(default_factory=ConstantGains)
    solver: Solver = field(default_factory=Solver)
    #: for configs given in SI units: the physical inputs and the scales (not part of the hash)
    provenance: dict[str, Any] | None = field(default=None, compare=False)

    @property
    def t_end(self) -> float:
        if self.solver.t_end is not None:
            return self.solver.t_end
        return self.motion.t_end if self.motion.t_end > 0 else 100.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "system": self.system.to_dict(),
            "motion": self.motion.to_dict(),
            "initial": self.initial.to_dict(),
            "controller": self.controller.to_dict(),
            "solver": self.solver.to_dict(),
        }

    def digest(self) -> str:
        """SHA-256 of the canonical JSON form: equal configs give equal hashes."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def simulate(self, progress: bool = False) -> Any:
        from .simulate import simulate

        return simulate(
            self.system,
            self.motion,
            self.initial,
            self.t_end,
            self.controller,
            progress=progress,
            **self.solver.kwargs(),
        )

    def check(self) -> None:
        """Everything :func:`beamcart.simulate` would check, without running."""
        from .simulate import _validate

        _validate(
            self.system,
            self.motion,
            self.initial,
            self.t_end,
            self.solver.method,
            self.solver.rtol,
            self.solver.atol,
            self.solver.sample_dt,
            self.solver.backend,
            self.solver.max_step,
        )
        self.controller.schedule(self.system, self.motion, self.t_end)


_SECTIONS: dict[str, tuple[str, ...]] = {
    "system": tuple(f.name for f in fields(System)),
    "initial": ("tip", "p", "q"),
    "solver": tuple(f.name for f in fields(Solver)),
}
_MOTION_KEYS = {
    "trapezoid": ("kind", "s0", "s1", "t1", "t2", "t3"),
    "constant_deceleration": ("kind", "s0", "s1", "T"),
    "stationary": ("kind", "s"),
    "table": ("kind", "t", "s", "bc"),
}
_CONTROLLER_KEYS = {
    "constant": ("kind", "kp", "kq", "kdp", "kdq"),
    "internal_resonance": ("kind", "kdp", "kdq", "tuning", "grid_dt"),
}


def _check_keys(where: str, table: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ConfigError(f"[{where}] must be a table of key = value pairs")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(f"[{where}] unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")
    return dict(table)


def _build(where: str, make: Any) -> Any:
    try:
        return make()
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"[{where}] {exc}") from None


_PHYSICAL_KEYS = (
    "length",
    "area",
    "density",
    "inertia",
    "modulus",
    "mass",
    "k_p",
    "k_q",
    "p_e",
    "q_e",
    "n_modes",
    "formulation",
)
_TIME_KEYS = {
    "motion": ("t1", "t2", "t3", "T", "t"),
    "solver": ("t_end", "sample_dt", "max_step"),
    "controller": ("grid_dt",),
}
_LENGTH_KEYS = {"motion": ("s0", "s1", "s"), "initial": ("tip", "p", "q")}


def physical_to_nondimensional(data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Convert an SI config (with ``[physical]``) to the nondimensional form, eq. (2.1).

    Returns ``(config, provenance)`` where provenance holds the physical inputs and the scales.
    """
    from .params import Physical

    phys_d = _check_keys("physical", data["physical"], _PHYSICAL_KEYS)
    if "system" in data:
        raise ConfigError("give either [system] (nondimensional) or [physical] (SI), not both")
    extra = {k: phys_d.pop(k) for k in ("n_modes", "formulation") if k in phys_d}
    phys = _build("physical", lambda: Physical(**phys_d))
    sc = phys.scales()
    system = _build("physical", lambda: phys.to_system(**extra)).to_dict()
    out: dict[str, Any] = {"system": system}

    def conv(section: str, key: str, v: Any, f: float) -> Any:
        if isinstance(v, bool) or not isinstance(v, int | float | list):
            raise ConfigError(f"[{section}] {key} must be a number (SI units with [physical])")
        if isinstance(v, list):
            if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
                raise ConfigError(f"[{section}] {key} must be a list of numbers")
            return [x * f for x in v]
        return v * f

    for section in ("motion", "initial", "controller", "solver"):
        if section not in data:
            continue
        if not isinstance(data[section], dict):
            raise ConfigError(f"[{section}] must be a table of key = value pairs")
        sec = dict(data[section])
        for key in _TIME_KEYS.get(section, ()):
            if key in sec:
                sec[key] = conv(section, key, sec[key], 1.0 / sc.time)
        for key in _LENGTH_KEYS.get(section, ()):
            if key in sec:
                sec[key] = conv(section, key, sec[key], 1.0 / sc.length)
        if section == "controller":
            for key in ("kp", "kq"):
                if key in sec:
                    sec[key] = conv(section, key, sec[key], sc.time**2 / phys.mass)
            for key in ("kdp", "kdq"):
                if key in sec:
                    sec[key] = conv(section, key, sec[key], sc.time / phys.mass)
        out[section] = sec
    prov = {
        "physical": dict(data["physical"]),
        "scales": {"length_m": sc.length, "time_s": sc.time, "mass_kg": sc.mass},
    }
    return out, prov


def parse_config(data: dict[str, Any]) -> RunConfig:
    """Validate a config mapping (as read from TOML) and build the objects."""
    if not isinstance(data, dict):
        raise ConfigError("a config must be a table")
    if "physical" in data:
        converted, prov = physical_to_nondimensional(data)
        cfg = parse_config(
            {
                **converted,
                **{k: v for k, v in data.items() if k not in converted and k != "physical"},
            }
        )
        return dataclasses.replace(cfg, provenance=prov)
    unknown = sorted(set(data) - {"system", "motion", "initial", "controller", "solver"})
    if unknown:
        raise ConfigError(
            f"unknown section [{unknown[0]}] (allowed: system or physical, motion, initial, "
            "controller, solver)"
        )
    sys_d = _check_keys("system", data.get("system", {}), _SECTIONS["system"])
    system = _build("system", lambda: System(**sys_d))
    mot_d = data.get("motion", {"kind": "trapezoid"})
    kind = mot_d.get("kind", "trapezoid") if isinstance(mot_d, dict) else None
    if kind not in _MOTION_KEYS:
        raise ConfigError(f"[motion] kind = {kind!r} is not one of {', '.join(_MOTION_KEYS)}")
    mot_d = _check_keys("motion", mot_d, _MOTION_KEYS[kind])
    motion = _build("motion", lambda: _motion_from_dict(mot_d))
    ini_d = _check_keys("initial", data.get("initial", {}), _SECTIONS["initial"])
    initial = _build("initial", lambda: Initial(**ini_d))
    ctl_d = data.get("controller", {"kind": "constant"})
    ckind = ctl_d.get("kind", "constant") if isinstance(ctl_d, dict) else None
    if ckind not in _CONTROLLER_KEYS:
        raise ConfigError(
            f"[controller] kind = {ckind!r} is not one of {', '.join(_CONTROLLER_KEYS)}"
        )
    ctl_d = _check_keys("controller", ctl_d, _CONTROLLER_KEYS[ckind])
    controller = _build("controller", lambda: _controller_from_dict(ctl_d))
    sol_d = _check_keys("solver", data.get("solver", {}), _SECTIONS["solver"])
    solver = _build("solver", lambda: Solver(**sol_d))
    cfg = RunConfig(system, motion, initial, controller, solver)
    _build("solver", cfg.check)
    return cfg


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a TOML run config; errors are :class:`ConfigError` naming the file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: malformed TOML ({exc})") from None
    try:
        return parse_config(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def dump_toml(d: dict[str, Any]) -> str:
    """Minimal TOML writer for config dicts (tables of scalars and flat lists)."""

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = []
    for sec, table in d.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {val(v)}" for k, v in table.items()]
        lines.append("")
    return "\n".join(lines)
