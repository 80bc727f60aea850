"""TOML run configurations <-> objects, validated with messages that name the field.

A run config has the sections ``[system]``, ``[motion]``, ``[initial]``, ``[controller]`` and
``[solver]``; every key is optional except where a section needs one (``motion.kind`` chooses
the profile, ``controller.kind`` the controller). See ``examples/*.toml``. Unknown sections or
keys are errors (a typo must not silently fall back to a default).

**Physical units.** A ``[physical]`` section (the fields of :class:`beamcart.Physical` plus
``n_modes``, ``formulation``, ``boundary`` and ``load``) replaces ``[system]``; the whole file is
then in SI: lengths (positions s, s0, s1, the table's s, initial tip, p, q, at) in metres, times
(t1, t2, t3, T, the table's t, t_end, sample_dt, max_step, grid_dt) in seconds, position gains kp,
kq in N/m and velocity gains kdp, kdq in N s/m. They are converted with eq. (2.1): ``t / tau``,
``x / l``, ``K tau^2 / m_cart`` and ``c tau / m_cart``. Results stay nondimensional;
``summary.json`` records the scales.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ..control.controllers import ConstantGains, InternalResonanceController
from ..control.registry import CONTROLLERS
from ..control.response import DEFAULT_SENSORS
from ..control.sensors import Sensors
from ..core.fileio import digest
from ..model.motion import MOTIONS, Motion, Trapezoid, motion_from_dict
from ..model.params import Initial, Physical, Scales, System
from ..solvers.options import SolverOptions
from ..solvers.result import Outputs, run_record

__all__ = ["PLANT_KEYS", "ConfigError", "RunConfig", "dump_toml", "load_config", "parse_config"]

#: The fields of :class:`System` a ``[plant]`` section may set differently from ``[system]``.
PLANT_KEYS = ("stiffness_scale", "m")
#: Sections of a nondimensional run config, in the order they are written. ``[sensors]`` is
#: read by a controller that senses (``reads_sensors``, e.g. ``kind = "response_tuned"``).
#: ``[outputs]`` chooses the beam signals at points written with the run (not part of its hash).
SECTIONS = ("system", "plant", "motion", "initial", "controller", "sensors", "solver", "outputs")


class ConfigError(ValueError):
    """A config problem; the message names the file, the section and the field."""


def _is_key(f: Any) -> bool:
    """Whether a dataclass field is a key of its own section (not the model, not a section)."""
    return (
        f.init
        and f.name != "model"
        and f.metadata.get("config_key", True)
        and "section" not in f.metadata
    )


def _keys(cls: type) -> tuple[str, ...]:
    """Config keys of a dataclass: its init fields (a registry kind adds ``kind``)."""
    names = tuple(f.name for f in fields(cls) if _is_key(f))
    return ("kind", *names) if hasattr(cls, "kind") else names


@dataclass(frozen=True)
class RunConfig:
    """Everything one simulation needs, as read from a config.

    Parameters
    ----------
    system : System
        The nominal system (``[system]``): what controllers design from.
    motion : Motion
        Cart motion (``[motion]``).
    initial : Initial
        Initial values (``[initial]``).
    controller : Controller
        Gains (``[controller]``).
    solver : SolverOptions
        Solver settings (``[solver]``).
    plant : dict
        ``[plant]``: fields of :data:`PLANT_KEYS` in which the simulated plant differs from
        ``system`` (empty: the plant is the model).
    provenance : dict, optional
        For configs given in SI units: the physical inputs and the scales (not hashed).
    outputs : Outputs
        ``[outputs]``: beam signals at points, written with the run (not hashed: they are
        derived from the run's modal coordinates).
    """

    system: System = field(default_factory=System)
    motion: Motion = field(default_factory=Trapezoid)
    initial: Initial = field(default_factory=Initial)
    controller: Any = field(default_factory=ConstantGains)
    solver: SolverOptions = field(default_factory=SolverOptions)
    plant: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] | None = field(default=None, compare=False)
    outputs: Outputs = field(default_factory=Outputs)

    @property
    def t_end(self) -> float:
        """Final time: ``solver.t_end`` or the end of the motion (100 for a cart at rest)."""
        from ..solvers.checks import default_t_end

        return self.solver.t_end if self.solver.t_end is not None else default_t_end(self.motion)

    @property
    def plant_system(self) -> System:
        """The simulated system: ``system`` with the ``[plant]`` fields replaced."""
        return dataclasses.replace(self.system, **self.plant) if self.plant else self.system

    @property
    def bound_controller(self) -> Any:
        """The controller bound to its model, ``[system]``.

        An :class:`InternalResonanceController` gets ``model = system`` when the plant differs
        (with a perfect model it designs from the plant, the same thing); a controller that
        always needs its own model (``binds_model``, e.g. the response-tuned one) is bound to
        ``system`` always: it never sees the plant.
        """
        ctl = self.controller
        if getattr(ctl, "binds_model", False):
            return ctl.bind(self.system)
        if self.plant_system != self.system and isinstance(ctl, InternalResonanceController):
            return dataclasses.replace(ctl, model=self.system)
        return ctl

    def to_dict(self) -> dict[str, Any]:
        """Return the config as sections (TOML form; ``[plant]`` only when set).

        Returns
        -------
        dict
            ``{"system", "plant", "motion", "initial", "controller", "solver"}``, each a plain
            dict; ``"plant"`` is left out when it is empty.
        """
        ctl = self.controller.to_dict()
        ctl.pop("model", None)  # a bound model is [system]
        sensors = ctl.pop("sensors", None)
        d = {
            "system": self.system.to_dict(),
            "plant": dict(self.plant),
            "motion": self.motion.to_dict(),
            "initial": self.initial.to_dict(),
            "controller": ctl,
            "sensors": sensors,
            "solver": self.solver.to_dict(),
        }
        if not d["plant"]:
            del d["plant"]
        if d["sensors"] is None:
            del d["sensors"]
        if self.outputs.x:
            d["outputs"] = self.outputs.to_dict()
        return d

    def with_points(self, x: list[float]) -> RunConfig:
        """Return this config with more ``[outputs]`` points (``beamcart run --at``).

        Parameters
        ----------
        x : list of float
            Positions in the config's units: units of l, or metres for an SI config.

        Returns
        -------
        RunConfig

        Raises
        ------
        ConfigError
            For a position off the beam, or one already listed.
        """
        sc = self.scales
        for v in x:
            hi = 1.0 if sc is None else sc.length
            if not 0.0 <= v <= hi:
                unit = "" if sc is None else " m"
                raise ConfigError(f"--at {v:g}{unit} is not on the beam [0, {hi:g}]{unit}")
        new = [v * self.si_factor("length") for v in x]
        outputs = _build(
            "outputs",
            lambda: dataclasses.replace(self.outputs, x=(*self.outputs.x, *new)),
        )
        return dataclasses.replace(self, outputs=outputs)

    def record(self) -> dict[str, Any]:
        """Return the run's canonical inputs (:func:`beamcart.result.run_record`).

        The record is that of the simulated plant (:attr:`plant_system`), the bound controller
        (:attr:`bound_controller`) and the solver with ``t_end`` resolved (:attr:`t_end`).

        Returns
        -------
        dict
        """
        solver = dataclasses.replace(self.solver, t_end=self.t_end)
        ctl = self.bound_controller.to_dict()
        return run_record(self.plant_system, self.motion, self.initial, ctl, solver)

    def digest(self) -> str:
        """Return the run's canonical hash: equal to ``Result.config_sha256`` of :meth:`simulate`.

        Returns
        -------
        str
            SHA-256 hex digest of :meth:`record`.
        """
        return digest(self.record())

    def provenance_record(self) -> dict[str, Any]:
        """Return the config's part of every record written about it (JSON and sweep records).

        Returns
        -------
        dict
            ``config_sha256`` (:meth:`digest`), ``config`` (:meth:`to_dict`) and, for a config in
            SI units, ``physical_units`` (:attr:`provenance`: the physical inputs and scales).
        """
        return {
            "config_sha256": self.digest(),
            "config": self.to_dict(),
            **({"physical_units": self.provenance} if self.provenance else {}),
        }

    def simulate(self, progress: bool = False) -> Any:
        """Run it (:func:`beamcart.simulate` on the plant, the controller bound to the model).

        Parameters
        ----------
        progress : bool
            Show a progress bar.

        Returns
        -------
        Result
        """
        from ..solvers.simulate import simulate

        r = simulate(
            self.plant_system,
            self.motion,
            self.initial,
            None,
            self.bound_controller,
            solver=self.solver,
            progress=progress,
            scales=self.scales,
        )
        return r

    @property
    def scales(self) -> Scales | None:
        """The SI scales of eq. (2.1) for a config written in SI units (``[physical]``)."""
        if not self.provenance:
            return None
        sc = self.provenance["scales"]
        return Scales(length=sc["length_m"], time=sc["time_s"], mass=sc["mass_kg"])

    def si_factor(self, kind: str) -> float:
        """Factor from SI units to beamcart's for this config (:func:`si_factor`; 1 if not SI).

        Parameters
        ----------
        kind : str
            A key of :data:`SI_UNITS`.

        Returns
        -------
        float
        """
        sc = self.scales
        if sc is None or self.provenance is None:
            return 1.0
        return si_factor(kind, sc, float(self.provenance["physical"]["mass"]))

    def check(self) -> None:
        """Everything :func:`beamcart.simulate` would check, without running.

        Raises
        ------
        ValueError
            As :func:`beamcart.solvers.checks.validate_inputs` and the controller's schedule.
        """
        from ..control.controllers import is_sampled
        from ..model.kernel import make_kernel
        from ..solvers.checks import (
            check_feasible,
            check_initial_state,
            initial_state,
            validate_inputs,
        )

        plant, ctl = self.plant_system, self.bound_controller
        t_end = validate_inputs(plant, self.motion, self.initial, self.solver, ctl)
        if is_sampled(ctl):
            if getattr(ctl, "binds_model", False):
                ctl.targets()  # the model's tuning must exist along the beam
            kernel = make_kernel(plant, self.motion, None)
        else:
            gains = ctl.schedule(plant, self.motion, t_end)
            kernel = make_kernel(plant, self.motion, gains, ctl.kdp, ctl.kdq)
        check_feasible(kernel, t_end, self.solver, sampled=is_sampled(ctl))
        check_initial_state(kernel, initial_state(plant, self.initial, motion=self.motion))


_SECTIONS: dict[str, tuple[str, ...]] = {
    "system": _keys(System),
    "plant": PLANT_KEYS,
    "initial": _keys(Initial),
    "sensors": _keys(Sensors),
    "solver": _keys(SolverOptions),
    "outputs": _keys(Outputs),
}
_MOTION_KEYS = {kind: _keys(cls) for kind, cls in MOTIONS.items()}
_CONTROLLER_KEYS = {kind: _keys(cls) for kind, cls in CONTROLLERS.items()}


def _check_keys(where: str, table: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ConfigError(f"[{where}] must be a table of key = value pairs")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(f"[{where}] unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")
    return dict(table)


def _build(where: str | None, make: Any) -> Any:
    """Call ``make()``; a ValueError/TypeError becomes a ConfigError naming the section.

    ``where=None`` is for checks of the run as a whole (``[run] ...``; their messages name the
    fields). A message that names the field as ``<section>.<key>`` is shortened to ``[section]
    key`` (never ``[initial] initial.tip``).
    """
    try:
        return make()
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        if where is None:
            raise ConfigError(f"[run] {msg}") from None
        if msg.startswith(f"{where}."):  # the section is in the bracket already
            msg = msg[len(where) + 1 :]
        raise ConfigError(f"[{where}] {msg}") from None


_PHYSICAL_KEYS = (*_keys(Physical), "n_modes", "formulation", "boundary", "load", "self_weight")
#: The keys an SI config (``[physical]``) reads in SI units, by the kind of quantity
#: (:data:`SI_UNITS`, :func:`si_factor`); every other key is nondimensional as written.
SI_KEYS: dict[str, dict[str, str]] = {
    "motion": {"t1": "time", "t2": "time", "t3": "time", "T": "time", "t": "time",
               "s0": "length", "s1": "length", "s": "length"},
    "solver": {"t_end": "time", "sample_dt": "time", "max_step": "time"},
    "controller": {"grid_dt": "time", "kp": "stiffness", "kq": "stiffness",
                   "kdp": "damping", "kdq": "damping"},
    "initial": {"tip": "length", "p": "length", "q": "length", "at": "length"},
    "outputs": {"x": "length"},
    "plant": {"m": "mass"},
}  # fmt: skip

#: SI unit of each kind of quantity of :data:`SI_KEYS` (and ``"force"``, the design limits).
SI_UNITS = {
    "time": "s",
    "length": "m",
    "mass": "kg",
    "stiffness": "N/m",
    "damping": "N s/m",
    "force": "N",
}


def si_factor(kind: str, scales: Scales, cart_mass: float) -> float:
    """Return the factor that turns a value in SI units into beamcart's (eq. 2.1).

    Parameters
    ----------
    kind : str
        A key of :data:`SI_UNITS`: ``"time"`` (s -> units of tau), ``"length"`` (m -> l),
        ``"mass"`` (kg -> rho A l), ``"stiffness"`` (a position gain, N/m -> K tau^2 / m_cart),
        ``"damping"`` (a velocity gain, N s/m -> K_d tau / m_cart) or ``"force"``
        (N -> E I / l^2).
    scales : Scales
        The scales of the config.
    cart_mass : float
        The cart's mass [kg] (the gains are per unit of it, eqs. 3.7-3.8).

    Returns
    -------
    float
    """
    return {
        "time": 1.0 / scales.time,
        "length": 1.0 / scales.length,
        "mass": 1.0 / scales.mass,
        "stiffness": scales.time**2 / cart_mass,
        "damping": scales.time / cart_mass,
        "force": 1.0 / scales.force,
    }[kind]


#: The kind of quantity (:data:`SI_UNITS`) of each design variable, limit and result that a gain
#: design of an SI config reads and reports in SI units (:func:`design_from_si`,
#: :func:`design_si_record`); the detunings are ratios, the same in every unit.
DESIGN_SI_KINDS = {
    "kdp": "damping",
    "kdq": "damping",
    "stroke_p": "length",
    "stroke_q": "length",
    "force_p": "force",
    "force_q": "force",
    "settling": "time",
}


def _design_factor(cfg: RunConfig, name: str) -> float:
    return cfg.si_factor(DESIGN_SI_KINDS[name]) if name in DESIGN_SI_KINDS else 1.0


def design_from_si(
    cfg: RunConfig,
    bounds: dict[str, tuple[float, float]] | None,
    constraints: dict[str, float],
    objective_time: float | None,
) -> tuple[dict[str, tuple[float, float]] | None, dict[str, float], float | None]:
    """Convert a gain design's inputs from the config's units to beamcart's (eq. 2.1).

    For a config in SI units (``[physical]``) the velocity gains are in N s/m, strokes in m,
    forces in N and the objective time in s; for any other config the values are returned as
    given (every factor is 1).

    Parameters
    ----------
    cfg : RunConfig
        The design's run config.
    bounds : dict, optional
        ``{variable: (lo, hi)}`` (:func:`beamcart.analysis.design.optimize_gains`).
    constraints : dict
        ``{name: upper limit}``.
    objective_time : float, optional
        Time of the ``tip_envelope`` objective.

    Returns
    -------
    (bounds, constraints, objective_time)
        Nondimensional, for :func:`~beamcart.analysis.design.optimize_gains`.
    """
    if bounds is not None:
        bounds = {
            k: (lo * _design_factor(cfg, k), hi * _design_factor(cfg, k))
            if k in DESIGN_SI_KINDS
            else (lo, hi)
            for k, (lo, hi) in bounds.items()
        }
    limits = {k: v * _design_factor(cfg, k) for k, v in constraints.items()}
    t = None if objective_time is None else objective_time * cfg.si_factor("time")
    return bounds, limits, t


def design_si_record(
    cfg: RunConfig,
    design: Any,
    bounds: dict[str, tuple[float, float]] | None,
    constraints: dict[str, float],
) -> dict[str, Any]:
    """Return the SI entries of ``design.json`` for a config in SI units (``{}`` otherwise).

    Parameters
    ----------
    cfg : RunConfig
        The design's run config.
    design : GainDesign
        The result of :func:`~beamcart.analysis.design.optimize_gains`.
    bounds, constraints : dict
        The inputs as given, in SI units (:func:`design_from_si`).

    Returns
    -------
    dict
        ``bounds_si`` and ``constraints_si`` as given (the limits keyed ``<name>_<unit>``),
        ``optimum_si`` (the gains in N s/m) and ``at_optimum_si`` (strokes in m, forces in N,
        the settling time in s).
    """
    if cfg.scales is None:
        return {}

    def key(name: str) -> str:
        return f"{name}_{SI_UNITS[DESIGN_SI_KINDS[name]]}"

    shown = ("stroke_p", "stroke_q", "force_p", "force_q", "settling")
    return {
        "bounds_si": bounds,
        "constraints_si": {key(k): v for k, v in constraints.items()},
        "optimum_si": {
            k: v / _design_factor(cfg, k) if k in DESIGN_SI_KINDS else v
            for k, v in design.optimum.items()
        },
        "at_optimum_si": {key(k): design.at_optimum[k] / _design_factor(cfg, k) for k in shown},
    }


def physical_to_nondimensional(data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Convert an SI config (with ``[physical]``) to the nondimensional form, eq. (2.1).

    Returns ``(config, provenance)`` where provenance holds the physical inputs and the scales.
    """
    phys_d = _check_keys("physical", data["physical"], _PHYSICAL_KEYS)
    if "system" in data:
        raise ConfigError("give either [system] (nondimensional) or [physical] (SI), not both")
    ctl_kind = (
        data.get("controller", {}).get("kind") if isinstance(data.get("controller"), dict) else None
    )
    if "sensors" in data or getattr(CONTROLLERS.get(str(ctl_kind)), "reads_sensors", False):
        raise ConfigError(
            "[sensors] and sensing controllers (controller.kind = 'response_tuned') are not "
            "supported in SI configs yet (noise levels and gain rates would need units per "
            "signal); write the config nondimensionally, with [system]"
        )
    extra = {
        k: phys_d.pop(k) for k in ("n_modes", "formulation", "boundary", "load") if k in phys_d
    }
    own = {"self_weight": phys_d.pop("self_weight")} if "self_weight" in phys_d else {}
    phys = _build("physical", lambda: Physical(**phys_d))
    sc = phys.scales()
    system = _build(
        "physical", lambda: dataclasses.replace(phys.to_system(**extra), **own)
    ).to_dict()
    out: dict[str, Any] = {"system": system}

    def conv(section: str, key: str, v: Any, f: float) -> Any:
        if isinstance(v, bool) or not isinstance(v, int | float | list):
            raise ConfigError(f"[{section}] {key} must be a number (SI units with [physical])")
        if isinstance(v, list):
            if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
                raise ConfigError(f"[{section}] {key} must be a list of numbers")
            return [x * f for x in v]
        return v * f

    if isinstance(data.get("outputs"), dict) and isinstance(data["outputs"].get("x"), list):
        for x in data["outputs"]["x"]:
            if isinstance(x, int | float) and not isinstance(x, bool) and not 0 <= x <= phys.length:
                raise ConfigError(
                    f"[outputs] x = {x!r} m is not on the beam [0, {phys.length:g}] m "
                    "(SI config: positions in metres)"
                )
    for section in ("plant", "motion", "initial", "controller", "solver", "outputs"):
        if section not in data:
            continue
        if not isinstance(data[section], dict):
            raise ConfigError(f"[{section}] must be a table of key = value pairs")
        sec = dict(data[section])
        for key, kind in SI_KEYS.get(section, {}).items():
            if key in sec:
                sec[key] = conv(section, key, sec[key], si_factor(kind, sc, phys.mass))
        out[section] = sec
    prov = {
        "physical": dict(data["physical"]),
        "scales": {"length_m": sc.length, "time_s": sc.time, "mass_kg": sc.mass},
    }
    return out, prov


def _in_si_units(msg: str, written: dict[str, Any], converted: dict[str, Any]) -> str:
    """Add the value the user wrote, in SI, to a message about a converted key."""
    for section, table in converted.items():
        if section == "system" or not isinstance(table, dict):
            continue
        for key, value in table.items():
            unit = _si_unit(section, key)
            if unit and f"[{section}] {key} " in msg and key in written.get(section, {}):
                return (
                    f"{msg} (you wrote {key} = {written[section][key]!r} {unit}; that is "
                    f"{value!r} in the nondimensional units of eq. 2.1)"
                )
    sc = physical_to_nondimensional(written)[1]["scales"]
    return (
        f"{msg} (values in the nondimensional units of eq. 2.1: times in tau = "
        f"{sc['time_s']:.4g} s, lengths in l = {sc['length_m']:.4g} m)"
    )


def parse_config(data: dict[str, Any]) -> RunConfig:
    """Validate a config mapping (as read from TOML) and build the objects.

    Parameters
    ----------
    data : dict
        Sections ``system`` (or ``physical``), ``plant``, ``motion``, ``initial``, ``controller``,
        ``solver``.

    Returns
    -------
    RunConfig

    Raises
    ------
    ConfigError
        Naming the section and the field.
    """
    if not isinstance(data, dict):
        raise ConfigError("a config must be a table")
    if "physical" in data:
        converted, prov = physical_to_nondimensional(data)
        try:
            cfg = parse_config(
                {
                    **converted,
                    **{k: v for k, v in data.items() if k not in converted and k != "physical"},
                }
            )
        except ConfigError as exc:
            raise ConfigError(_in_si_units(str(exc), data, converted)) from None
        return dataclasses.replace(cfg, provenance=prov)
    if "system" not in data:
        raise ConfigError(
            "a run config needs a [system] section (nondimensional) or a [physical] section (SI "
            "units); an empty file would silently run every default"
        )
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ConfigError(
            f"unknown section [{unknown[0]}] (allowed: system or physical, "
            f"{', '.join(SECTIONS[1:])})"
        )
    sys_d = _check_keys("system", data.get("system", {}), _SECTIONS["system"])
    system = _build("system", lambda: System(**sys_d))
    plant = _check_keys("plant", data.get("plant", {}), _SECTIONS["plant"])
    _build("plant", lambda: dataclasses.replace(system, **plant))
    mot_d = data.get("motion", {"kind": "trapezoid"})
    kind = mot_d.get("kind", "trapezoid") if isinstance(mot_d, dict) else None
    if kind not in _MOTION_KEYS:
        raise ConfigError(f"[motion] kind = {kind!r} is not one of {', '.join(_MOTION_KEYS)}")
    mot_d = _check_keys("motion", mot_d, _MOTION_KEYS[kind])
    motion = _build("motion", lambda: motion_from_dict(mot_d))
    ini_d = _check_keys("initial", data.get("initial", {}), _SECTIONS["initial"])
    initial = _build("initial", lambda: Initial(**ini_d))
    ctl_d = data.get("controller", {"kind": "constant"})
    ckind = ctl_d.get("kind", "constant") if isinstance(ctl_d, dict) else None
    if ckind not in _CONTROLLER_KEYS:
        raise ConfigError(
            f"[controller] kind = {ckind!r} is not one of {', '.join(_CONTROLLER_KEYS)}"
        )
    senses = getattr(CONTROLLERS[ckind], "reads_sensors", False)
    ctl_d = _check_keys("controller", ctl_d, (*_CONTROLLER_KEYS[ckind], *(("sensors",) * senses)))
    sensors = None
    if senses:
        if "sensors" in ctl_d and "sensors" in data:
            raise ConfigError(
                "give the sensors once: a [sensors] section or a [controller] sensors table "
                "(the controller's own config form), not both"
            )
        sen_d = _check_keys(
            "sensors", ctl_d.pop("sensors", data.get("sensors", {})), _SECTIONS["sensors"]
        )
        sensors = _build(
            "sensors", lambda: Sensors.from_dict({**DEFAULT_SENSORS.to_dict(), **sen_d})
        )
    elif "sensors" in data:
        sensing = [repr(k) for k, c in CONTROLLERS.items() if getattr(c, "reads_sensors", False)]
        raise ConfigError(
            f"[sensors] is read only by a sensing controller (kind = {', '.join(sensing)}); "
            f"controller.kind = {ckind!r} reads none: remove the section"
        )
    controller = _build("controller", lambda: controller_from_dict(ctl_d, sensors=sensors))
    sol_d = _check_keys("solver", data.get("solver", {}), _SECTIONS["solver"])
    solver = _build("solver", lambda: SolverOptions(**sol_d))
    out_d = _check_keys("outputs", data.get("outputs", {}), _SECTIONS["outputs"])
    if "quantities" in out_d and not out_d.get("x"):
        raise ConfigError(
            "[outputs] quantities are given but no points x (e.g. x = [0.5]): nothing would "
            "be written"
        )
    outputs = _build("outputs", lambda: Outputs(**out_d))
    cfg = RunConfig(system, motion, initial, controller, solver, plant=plant, outputs=outputs)
    _build(None, cfg.check)
    return cfg


def controller_from_dict(d: dict[str, Any], sensors: Sensors | None = None) -> Any:
    """Inverse of a controller's ``to_dict`` (registry :data:`beamcart.control.CONTROLLERS`).

    Parameters
    ----------
    d : dict
        Config form with a ``kind`` key (default ``"constant"``).
    sensors : Sensors, optional
        The ``[sensors]`` of the config, for a controller that reads them (it overrides a
        ``sensors`` table inside ``d``).

    Returns
    -------
    Controller
    """
    d = dict(d)
    kind = d.pop("kind", "constant")
    if kind not in CONTROLLERS:
        raise ValueError(f"controller.kind = {kind!r} is not one of {', '.join(CONTROLLERS)}")
    if isinstance(d.get("model"), dict):
        d["model"] = System(**d["model"])
    if sensors is not None:
        d["sensors"] = sensors
    return CONTROLLERS[kind](**d)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file (a run config or a sweep spec) as written.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict

    Raises
    ------
    ConfigError
        ``<path>: cannot read (...)`` or ``<path>: malformed TOML (...)``.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: malformed TOML ({exc})") from None


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a TOML run config; errors are :class:`ConfigError` naming the file."""
    path = Path(path)
    data = read_toml(path)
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
        if isinstance(v, dict):  # inline table (sensors.noise, controller.estimator)
            return "{" + ", ".join(f"{json.dumps(str(k))} = {val(x)}" for k, x in v.items()) + "}"
        if isinstance(v, list | tuple):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = []
    for sec, table in d.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {val(v)}" for k, v in table.items() if v is not None]
        lines.append("")
    return "\n".join(lines)


# ------------------------------------------------------------------------ key reference
def _param_docs(cls: type) -> dict[str, str]:
    """``name -> description`` from the numpydoc ``Parameters``/``Attributes`` of ``cls``."""
    import inspect

    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    lines = doc.splitlines()
    inside = False
    names: list[str] = []
    for i, line in enumerate(lines):
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if line.strip() in ("Parameters", "Attributes") and set(nxt.strip()) == {"-"}:
            inside = True
            continue
        if not inside or set(line.strip()) == {"-"}:
            continue
        if line and not line.startswith(" "):
            if " : " in line or line.strip().isidentifier() or "," in line:
                names = [n.strip() for n in line.split(" : ")[0].split(",")]
                for n in names:
                    out[n] = ""
                continue
            inside = False
            continue
        for n in names:
            out[n] = (out[n] + " " + line.strip()).strip()
    return out


#: SI units of the keys of ``[physical]``
PHYSICAL_UNITS = {
    "length": "m",
    "area": "m2",
    "density": "kg m-3",
    "inertia": "m4",
    "modulus": "Pa",
    "mass": "kg",
    "k_p": "N m-1",
    "k_q": "N m-1",
    "p_e": "m",
    "q_e": "m",
}


def si_unit(section: str, key: str) -> str:
    """Return the SI unit a key is read in when the config has ``[physical]`` ('' if none).

    Parameters
    ----------
    section, key : str
        E.g. ``"solver", "t_end"`` (-> ``"s"``).

    Returns
    -------
    str
    """
    if section == "physical":
        return PHYSICAL_UNITS.get(key, "")
    return _si_unit(section, key)


def _si_unit(section: str, key: str) -> str:
    kind = SI_KEYS.get(section, {}).get(key)
    return SI_UNITS[kind] if kind else ""


def reference_markdown() -> str:
    """Generate the config-key reference (``docs/config.md``) from the dataclasses.

    Every key of every section, its default and its meaning are read from the dataclass that
    takes it (fields and numpydoc), so the reference cannot drift from the code;
    ``tests/test_config.py`` checks that ``docs/config.md`` equals this text. Regenerate with
    ``python -m beamcart.config > docs/config.md``.

    Returns
    -------
    str
        Markdown.
    """
    import dataclasses as dc

    def rows(
        section: str, cls: type, keys: tuple[str, ...] | None = None, defaults: Any = None
    ) -> list[str]:
        docs = _param_docs(cls)
        out = ["| key | default | SI unit | meaning |", "|---|---|---|---|"]
        for f in dc.fields(cls):
            if not _is_key(f) or (keys is not None and f.name not in keys):
                continue
            if defaults is not None:
                v = getattr(defaults, f.name)
                default = repr(dict(v) if f.name in ("noise", "quantum") else v)
            elif f.default is not dc.MISSING:
                default = repr(f.default)
            elif f.default_factory is not dc.MISSING:
                default = "(computed)"
            else:
                default = "required"
            meaning = " ".join(docs.get(f.name, "").split()).replace("|", "/")
            unit = _si_unit(section, f.name)
            out.append(f"| `{f.name}` | {default} | {unit} | {meaning} |")
        return out

    lines = [
        "# Config reference",
        "",
        "Generated from the dataclasses by `python -m beamcart.config > docs/config.md`; "
        "`tests/test_config.py` fails if this page and the code disagree. Every key is "
        "optional unless marked required; unknown sections and keys are errors. A config needs "
        "`[system]` (nondimensional, eq. 2.1) or `[physical]` (SI: then every key with an SI "
        "unit below is read in that unit and converted). The column 'SI unit' applies only to "
        "configs with `[physical]`. Defaults are the nondimensional values of the thesis and are "
        "not converted: an SI config should set every time and length it relies on (`beamcart "
        "validate` lists the defaults a config uses).",
        "",
        "## [system]",
        "",
        *rows("system", System),
        "",
        "## [physical] (instead of [system])",
        "",
        *rows("physical", Physical),
        "| `n_modes` | 4 |  | as in [system] |",
        "| `formulation` | 'lagrangian' |  | as in [system] |",
        "| `boundary` | 'clamped-free' |  | as in [system] |",
        "| `load` | 'spring_mass' |  | as in [system] |",
        "| `self_weight` | True |  | as in [system] |",
        "",
        "## [plant]",
        "",
        "The simulated plant when it differs from the model in `[system]` that controllers "
        "design from (e.g. an EI error). Only these keys:",
        "",
        *rows("plant", System, PLANT_KEYS),
        "",
    ]
    for kind, cls in MOTIONS.items():
        lines += [f'## [motion] kind = "{kind}"', "", *rows("motion", cls), ""]
    lines += ["## [initial]", "", *rows("initial", Initial), ""]
    for kind, cls in CONTROLLERS.items():
        lines += [f'## [controller] kind = "{kind}"', "", *rows("controller", cls), ""]
    sensing = [k for k, c in CONTROLLERS.items() if getattr(c, "reads_sensors", False)]
    lines += [
        "## [sensors]",
        "",
        "What a sensing controller (`kind` = "
        + ", ".join(f'"{k}"' for k in sensing)
        + ") reads; an error with any other controller. Not available in SI configs. "
        "Defaults are those of the response-tuned controller's sensors "
        "(`beamcart.response.DEFAULT_SENSORS`); `noise` and `quantum` are inline tables "
        "`{signal = value}` in the units of the signal (nondimensional).",
        "",
        *rows("sensors", Sensors, defaults=DEFAULT_SENSORS),
        "",
    ]
    lines += ["## [solver]", "", *rows("solver", SolverOptions), ""]
    lines += [
        "## [outputs]",
        "",
        "Beam signals at points, written into `response.nc` (variables on the coordinate `x`, "
        "in SI units for an SI config) and summarised in `summary.json` (`points`: max |value|, "
        "its time, the final value; with gravity, the deflection's static reference and dynamic "
        "amplification factor `daf`). They do not change the run or its hash. `beamcart run "
        "--at X` adds points.",
        "",
        *rows("outputs", Outputs),
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    print(reference_markdown(), end="")
