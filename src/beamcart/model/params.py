"""System parameters and the SI <-> nondimensional converter (thesis eq. 2.1).

Everything in beamcart is nondimensional: lengths are divided by the beam length ``l``,
the cart mass by the beam mass ``rho A l``, and time by ``tau = sqrt(rho A l^4 / (E I_z))``.
Frequencies are angular, in radians per unit nondimensional time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from .supports import SUPPORTS, allowing, support

__all__ = [
    "BOUNDARIES",
    "FORMULATIONS",
    "GAIN_LIMIT",
    "LOADS",
    "MAX_MODES",
    "Initial",
    "Physical",
    "Scales",
    "System",
    "check_real",
    "supports",
]

#: Names accepted for :attr:`System.formulation`.
FORMULATIONS = ("lagrangian", "thesis", "large_amplitude")
#: Names accepted for :attr:`System.boundary`: the support at ``x = 0``, then at ``x = 1``
#: (the modes are those of :func:`beamcart.model.basis.basis_for`). The names of the registry
#: :data:`beamcart.model.supports.SUPPORTS`, where every fact about a support is written.
BOUNDARIES = tuple(SUPPORTS)


def supports(boundary: str) -> tuple[str, str]:
    """Return the supports at ``x = 0`` and ``x = 1`` of a :data:`BOUNDARIES` name.

    Parameters
    ----------
    boundary : str
        One of :data:`BOUNDARIES`, e.g. ``"clamped-free"``.

    Returns
    -------
    tuple of str
        ``(left, right)``, e.g. ``("clamped", "free")``: the right end is free (a tip that
        moves) only for the cantilever (:attr:`beamcart.model.supports.Support.ends`).

    Raises
    ------
    ValueError
        If ``boundary`` is not one of :data:`beamcart.model.supports.SUPPORTS`.
    """
    return support(boundary).ends


#: Names accepted for :attr:`System.load`: what the cart carries (``docs/model.md``).
LOADS = ("spring_mass", "rigid_mass", "force")
#: Bound on the magnitude of every feedback gain (a larger one is a unit error, not a design);
#: used by the controllers and the linear analysis alike.
GAIN_LIMIT = 1e8
#: Largest number of Galerkin modes supported (the basis is tested to this many).
MAX_MODES = 16


def check_real(
    name: str,
    value: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    lo_from: str | None = None,
    hi_from: str | None = None,
) -> float:
    """Return ``value`` as a float after checking it is a finite real in the given range.

    Parameters
    ----------
    name : str
        Name used in the message (e.g. ``"controller.kdp"``).
    value : object
        A Python or NumPy real (``np.float32``, ``np.int64``, a 0-d array); not a bool.
    lo, hi : float, optional
        Bounds of the allowed range.
    lo_open, hi_open : bool
        Whether the bounds are excluded.
    lo_from, hi_from : str, optional
        Where a bound comes from when it is not a constant (another field, e.g.
        ``"motion.t1"``): a message about that bound names it, ``(the lower bound is
        motion.t1)``.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        Naming the parameter, its value and the allowed range.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(
        value, int | float | np.integer | np.floating
    ):
        raise ValueError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    v = float(value) + 0.0  # a plain float; -0.0 becomes 0.0 (one value, one hash)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    lo_bad = lo is not None and (v <= lo if lo_open else v < lo)
    hi_bad = hi is not None and (v >= hi if hi_open else v > hi)
    if lo_bad or hi_bad:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        src = lo_from if lo_bad else hi_from  # the bound it broke, when another field sets it
        tail = f" (the {'lower' if lo_bad else 'upper'} bound is {src})" if src else ""
        raise ValueError(
            f"{name} = {v!r} is outside the allowed range {left}{lo_s}, {hi_s}{right}{tail}"
        )
    return v


@dataclass(frozen=True, kw_only=True)
class System:
    """The beam + spring-mass system, nondimensional (thesis eq. 2.1, 2.12).

    Parameters
    ----------
    m : float
        Mass ratio ``m_cart / (rho A l)``, > 0. The thesis uses 0.1 (Ch. 3) and 1 (Ch. 4).
    omega_p, omega_q : float
        Natural frequencies of the mass on its springs along (p) and across (q) the beam,
        ``omega_p^2 = k_p rho A l^4 / (m E I_z)``; rad per unit time, > 0.
    p_e, q_e : float
        Equilibrium positions of the mass relative to the cart (eq. 2.12), in units of ``l``.
    n_modes : int
        Number of Galerkin modes (those of ``boundary``), 1..16 (the thesis uses 4).
    formulation : {"lagrangian", "thesis", "large_amplitude"}
        ``"lagrangian"`` (default): the Lagrange equations of the discretised Lagrangian (2.11),
        energy-consistent. ``"thesis"``: the printed equations (2.30)-(2.32)/(3.7)-(3.9), which
        drop the slope-variation terms of the beam rows. ``"large_amplitude"``: exact
        kinematics (inextensible cantilever, the spring frame turning with the slope, energies
        to fourth order; clamped-free, ``load`` spring_mass or force). See ``docs/model.md``.
    stiffness_scale : float
        Factor on the beam's bending stiffness EI relative to the one that sets the time scale
        (eq. 2.1): the modal stiffnesses ``k_i^4`` become ``stiffness_scale * k_i^4`` and the
        bare-beam frequencies scale by its square root. 1 (default) is the nominal beam; a plant
        whose EI is 10 % off its model has 1.1 or 0.9. In (0.01, 100].
    boundary : {"clamped-free", "pinned-pinned", "clamped-clamped", "clamped-pinned"}
        Supports at ``x = 0`` and ``x = 1`` (:data:`BOUNDARIES`); selects the Galerkin modes
        (:func:`beamcart.basis.basis_for`). ``"clamped-free"`` (default) is the thesis's
        cantilever; the others are the classical bridge and girder supports. Left out of
        :meth:`to_dict` at its default, so existing configs keep their hash.
    load : {"spring_mass", "rigid_mass", "force"}
        What the cart carries (:data:`LOADS`). ``"spring_mass"`` (default): the thesis's mass
        on the p and q springs. ``"rigid_mass"``: a point mass ``m`` fixed to the cart, following
        the beam at ``x = s(t)`` (q = p = 0 by construction, no spring). ``"force"``: a massless
        load of weight ``m * gravity`` (the classical moving force). For the last two the states
        p, q stay 0 and ``omega_p``, ``omega_q``, ``p_e``, ``q_e`` are unused. Left out of
        :meth:`to_dict` at its default.
    gravity : float
        Gravity ``g rho A l^3 / (E I)`` (nondimensional; :class:`Physical` converts from
        m/s^2), acting on the beam and the mass towards negative v and q, >= 0. Default 0 (the
        thesis: no gravity). Left out of :meth:`to_dict` at its default.
    self_weight : bool
        Whether gravity also loads the beam with its own weight (default True). False is the
        classical moving-load convention (Fryba; Yang & Yau): deflections counted from the
        beam's static equilibrium under its own weight, whose sag is neglected; only the load
        is weighed. Left out of :meth:`to_dict` at its default.

    The defaults ``omega_p = 24``, ``omega_q = 20`` are the *detuned* set of the non-resonant case
    (Fig. 4.2): far above the m = 1 tuning curves (omega_q* <= 3.52, 2 Omega_3 <= 7.04) and, of a
    grid of candidates simulated along the traverse, the one where the mass moves least
    (``docs/validation.md``). The resonant cases schedule the gains along the path.
    """

    m: float = 1.0
    omega_p: float = 24.0
    omega_q: float = 20.0
    p_e: float = 0.0
    q_e: float = 0.0
    n_modes: int = 4
    formulation: str = "lagrangian"
    stiffness_scale: float = 1.0
    boundary: str = field(default="clamped-free", metadata={"omit_default": True})
    load: str = field(default="spring_mass", metadata={"omit_default": True})
    gravity: float = field(default=0.0, metadata={"omit_default": True})
    self_weight: bool = field(default=True, metadata={"omit_default": True})

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "m", check_real("m", self.m, lo=0.0, lo_open=True, hi=1e6))
        set_(self, "omega_p", check_real("omega_p", self.omega_p, lo=0.0, lo_open=True, hi=1e6))
        set_(self, "omega_q", check_real("omega_q", self.omega_q, lo=0.0, lo_open=True, hi=1e6))
        set_(self, "p_e", check_real("p_e", self.p_e, lo=-1.0, hi=1.0))
        set_(self, "q_e", check_real("q_e", self.q_e, lo=-1.0, hi=1.0))
        set_(
            self,
            "stiffness_scale",
            check_real("stiffness_scale", self.stiffness_scale, lo=0.01, lo_open=True, hi=100.0),
        )
        n = self.n_modes
        if isinstance(n, np.integer):
            n = int(n)
            set_(self, "n_modes", n)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_MODES:
            raise ValueError(f"n_modes = {n!r} must be an integer in [1, {MAX_MODES}]")
        if self.formulation not in FORMULATIONS:
            raise ValueError(
                f"formulation = {self.formulation!r} is not one of {', '.join(FORMULATIONS)}"
            )
        entry = support(self.boundary)
        if self.load not in LOADS:
            raise ValueError(f"load = {self.load!r} is not one of {', '.join(LOADS)}")
        if not entry.allows(load=self.load):
            others = allowing(lambda s: s.allows(load=self.load))
            raise ValueError(
                f"boundary = {self.boundary!r} does not allow load = {self.load!r}; these do: "
                f"{', '.join(others)}"
            )
        set_(self, "gravity", check_real("gravity", self.gravity, lo=0.0, hi=1e6))
        if not isinstance(self.self_weight, bool | np.bool_):
            raise ValueError(f"self_weight = {self.self_weight!r} must be true or false")
        set_(self, "self_weight", bool(self.self_weight))

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for configs and NetCDF attributes).

        Returns
        -------
        dict
            One entry per field; fields marked ``omit_default`` (added after the first release)
            only when they differ from their default, so the hash of every existing config is
            unchanged.
        """
        return _plain_dict(self)


def _plain_dict(obj: Any) -> dict[str, Any]:
    """Fields of a dataclass as a dict, leaving out ``omit_default`` fields at their default."""
    return {
        f.name: getattr(obj, f.name)
        for f in fields(obj)
        if not (f.metadata.get("omit_default") and getattr(obj, f.name) == f.default)
    }


@dataclass(frozen=True)
class Scales:
    """Reference scales that make the problem nondimensional (eq. 2.1).

    Attributes
    ----------
    length : float
        Beam length ``l`` [m].
    time : float
        ``tau = sqrt(rho A l^4 / (E I_z))`` [s]; nondimensional time is ``t / tau``.
    mass : float
        Beam mass ``rho A l`` [kg].
    """

    length: float
    time: float
    mass: float

    def time_to_si(self, t: Any) -> Any:
        """Nondimensional time -> seconds."""
        return t * self.time

    def time_from_si(self, t_s: Any) -> Any:
        """Seconds -> nondimensional time."""
        return t_s / self.time

    def frequency_to_si(self, omega: Any) -> Any:
        """Nondimensional angular frequency -> rad/s."""
        return omega / self.time

    def frequency_from_si(self, omega_si: Any) -> Any:
        """Angular frequency in rad/s -> nondimensional."""
        return omega_si * self.time

    def length_to_si(self, x: Any) -> Any:
        """Nondimensional length -> metres."""
        return x * self.length

    @property
    def force(self) -> float:
        """Force scale ``E I / l^2 = rho A l^2 / tau^2`` [N] (a shear, a contact force)."""
        return self.mass * self.length / self.time**2

    @property
    def energy(self) -> float:
        """Energy and moment scale ``E I / l = rho A l^3 / tau^2`` [J = N m]."""
        return self.force * self.length


@dataclass(frozen=True, kw_only=True)
class Physical:
    """Physical (SI) description of the system; :meth:`to_system` applies eq. (2.1).

    Parameters
    ----------
    length : float
        Beam length ``l`` [m].
    area : float
        Cross-section area ``A`` [m^2].
    density : float
        Volume density ``rho`` [kg/m^3].
    inertia : float
        Second moment of area ``I_z`` [m^4].
    modulus : float
        Young's modulus ``E`` [Pa].
    mass : float
        Mass carried by the cart [kg].
    k_p, k_q : float
        Spring stiffnesses along and across the beam [N/m].
    p_e, q_e : float
        Equilibrium offsets of the mass [m].
    gravity : float
        Gravitational acceleration [m/s^2], >= 0; default 0 (no gravity, as the thesis).
    """

    length: float
    area: float
    density: float
    inertia: float
    modulus: float
    mass: float
    k_p: float
    k_q: float
    p_e: float = 0.0
    q_e: float = 0.0
    gravity: float = field(default=0.0, metadata={"omit_default": True})

    def __post_init__(self) -> None:
        for name in ("length", "area", "density", "inertia", "modulus", "mass", "k_p", "k_q"):
            check_real(name, getattr(self, name), lo=0.0, lo_open=True)
        for name in ("p_e", "q_e"):
            check_real(name, getattr(self, name))
        check_real("gravity", self.gravity, lo=0.0)

    def scales(self) -> Scales:
        """Return the reference length, time and mass of eq. (2.1).

        Returns
        -------
        Scales
            ``l`` [m], ``tau = sqrt(rho A l^4 / (E I_z))`` [s] and ``rho A l`` [kg].
        """
        l = self.length
        try:
            rho_a = self.density * self.area
            tau = math.sqrt(rho_a * l**4 / (self.modulus * self.inertia))
            mass = rho_a * l
        except (ZeroDivisionError, OverflowError):
            tau = mass = math.nan
        if not all(math.isfinite(v) and v > 0 for v in (tau, mass)):
            raise ValueError(
                "the physical values give no finite time or mass scale (tau = sqrt(rho A l^4 / "
                "(E I)), rho A l): they over- or underflow double precision; check the units"
            )
        return Scales(length=l, time=tau, mass=mass)

    def to_system(
        self,
        *,
        n_modes: int = 4,
        formulation: str = "lagrangian",
        boundary: str = "clamped-free",
        load: str = "spring_mass",
    ) -> System:
        """Convert to the nondimensional :class:`System` (eq. 2.1).

        ``m = mass / (rho A l)``, ``omega_{p,q} = sqrt(k_{p,q} / mass) tau``,
        ``p_e, q_e`` divided by ``l`` and ``gravity = g rho A l^3 / (E I) = g tau^2 / l``;
        ``stiffness_scale`` is left at 1.

        Parameters
        ----------
        n_modes : int
            Number of Galerkin modes, 1..16.
        formulation : {"lagrangian", "thesis", "large_amplitude"}
            Equations of motion (:attr:`System.formulation`).
        boundary : str
            Supports (:attr:`System.boundary`), one of :data:`BOUNDARIES`.
        load : str
            What the cart carries (:attr:`System.load`), one of :data:`LOADS`.

        Returns
        -------
        System

        Raises
        ------
        ValueError
            If the resulting values are outside the ranges :class:`System` accepts.
        """
        sc = self.scales()
        # omega^2 = k rho A l^4 / (m E I) = k tau^2 / m
        return System(
            m=self.mass / sc.mass,
            omega_p=math.sqrt(self.k_p / self.mass) * sc.time,
            omega_q=math.sqrt(self.k_q / self.mass) * sc.time,
            p_e=self.p_e / sc.length,
            q_e=self.q_e / sc.length,
            n_modes=n_modes,
            formulation=formulation,
            boundary=boundary,
            load=load,
            gravity=self.gravity * sc.time**2 / sc.length,
        )


@dataclass(frozen=True)
class Initial:
    """Initial values (thesis eqs. 2.24-2.25): all velocities zero.

    Parameters
    ----------
    tip : float
        Initial deflection ``v_t0`` at ``x = at`` (units of l); the beam starts in its first
        mode, ``alpha_1(0) = v_t0 / phi_1(at)`` (``phi_1(1) = 2`` for the clamped-free basis, so
        with the default ``at = 1`` it is the thesis's initial tip deflection).
    p, q : float
        Initial displacements ``p_0``, ``q_0`` of the mass relative to the cart (units of l).
    at : float
        Where ``tip`` is measured, in [0, 1] (units of l); default 1, the tip of the cantilever.
        For supports with ``phi_1(1) = 0`` (a pinned or clamped end at x = 1) give e.g.
        ``at = 0.5`` (midspan). Left out of :meth:`to_dict` at its default (hashes unchanged).
    static : bool
        Start from the static deflection under gravity with the load at ``s(0)``
        (:func:`beamcart.model.static_state`); ``tip``, ``p``, ``q`` are then added to it as
        perturbations. Default False (the undeflected beam); left out of :meth:`to_dict` then.
    """

    tip: float = 0.1
    p: float = 1e-5
    q: float = 1e-5
    at: float = field(default=1.0, metadata={"omit_default": True})
    static: bool = field(default=False, metadata={"omit_default": True})

    def __post_init__(self) -> None:
        for name in ("tip", "p", "q"):
            object.__setattr__(
                self, name, check_real(f"initial.{name}", getattr(self, name), lo=-1.0, hi=1.0)
            )
        object.__setattr__(self, "at", check_real("initial.at", self.at, lo=0.0, hi=1.0))
        if not isinstance(self.static, bool | np.bool_):
            raise ValueError(f"initial.static = {self.static!r} must be true or false")
        object.__setattr__(self, "static", bool(self.static))

    def state(self, system: System, tip_value: float = 2.0) -> np.ndarray:
        """Return the first-order initial state ``(p, q, alpha, p', q', alpha')``.

        Parameters
        ----------
        system : System
            Gives the number of modes.
        tip_value : float
            ``phi_1(at)`` of the basis in use (2 for the clamped-free modes at ``at = 1``).

        Returns
        -------
        numpy.ndarray
            Shape ``(2 (n + 2),)``.
        """
        n = system.n_modes
        y0 = np.zeros(2 * (n + 2))
        y0[0] = self.p
        y0[1] = self.q
        y0[2] = self.tip / tip_value
        return y0

    def to_dict(self) -> dict[str, float]:
        """Plain-dict form (config section ``[initial]``; ``at`` only when not 1).

        Returns
        -------
        dict
        """
        return _plain_dict(self)
