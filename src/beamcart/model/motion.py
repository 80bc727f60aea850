"""Prescribed cart motion s(t) (thesis Figs. 3.1, 3.5, 4.1).

Every profile is stored as a piecewise polynomial (breakpoints + ascending-power coefficients), so
that one compiled routine, :func:`beamcart.piecewise.pp_eval`, evaluates s, s' and s'' inside the
right-hand side whatever the profile. The same representation carries the controller's gain
schedules. Outside its breakpoints a piecewise polynomial is *held*: the value at the nearest end,
with zero derivatives (the cart rests there).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from .params import check_real
from .piecewise import pp_table

__all__ = [
    "MOTIONS",
    "ConstantDeceleration",
    "ConstantSpeed",
    "Motion",
    "Stationary",
    "Tabulated",
    "Trapezoid",
    "from_callable",
]

_CONT_TOL = 1e-9  # allowed jump of s or s' at a breakpoint ("no teleporting")


def _check_piecewise(breaks: np.ndarray, coeffs: np.ndarray, what: str) -> None:
    """Breakpoints ordered, s and s' continuous, s inside [0, 1]."""
    if np.any(np.diff(breaks) <= 0):
        raise ValueError(f"{what}: times must be strictly increasing")
    if not (np.all(np.isfinite(breaks)) and np.all(np.isfinite(coeffs))):
        raise ValueError(f"{what}: times and positions must be finite")
    # continuity at interior breakpoints: left piece evaluated at its right end
    for k in range(1, breaks.size - 1):
        h = breaks[k] - breaks[k - 1]
        left = np.array(
            [
                sum(coeffs[k - 1, j, 0] * h**j for j in range(coeffs.shape[1])),
                sum(j * coeffs[k - 1, j, 0] * h ** (j - 1) for j in range(1, coeffs.shape[1])),
            ]
        )
        right = np.array([coeffs[k, 0, 0], coeffs[k, 1, 0] if coeffs.shape[1] > 1 else 0.0])
        if np.any(np.abs(left - right) > _CONT_TOL):
            raise ValueError(
                f"{what}: position or speed jumps at t = {breaks[k]:g} (the cart cannot teleport)"
            )
    # s in [0, 1] everywhere: dense sampling of every piece plus the breakpoints
    tt = np.concatenate([np.linspace(breaks[k], breaks[k + 1], 65) for k in range(breaks.size - 1)])
    s = pp_table(breaks, coeffs, tt)[0, :, 0]
    bad = np.flatnonzero((s < -1e-12) | (s > 1.0 + 1e-12))
    if bad.size:
        i = bad[0]
        raise ValueError(
            f"{what}: cart position s = {s[i]:.6g} at t = {tt[i]:.6g} leaves the beam; "
            "s must stay in [0, 1]"
        )


def _store(obj: Any, **values: float) -> None:
    """Set validated fields of a frozen profile: plain floats, ``-0.0`` as ``0.0``.

    One run has one config hash: ``t1 = 100`` and ``t1 = 100.0``, ``np.int64(100)`` or a 0-d
    array, ``s = -0.0`` and ``0.0`` all become the same field.
    """
    for k, v in values.items():
        object.__setattr__(obj, k, float(v) + 0.0)


class Motion:
    """Base class of cart-motion profiles: a validated piecewise polynomial s(t).

    Subclasses set ``breaks`` (piece start times plus the final time) and ``coeffs``
    (``(pieces, order, 1)``, ascending powers of ``t - breaks[k]``) in ``__post_init__``.
    """

    kind: ClassVar[str] = ""
    breaks: np.ndarray
    coeffs: np.ndarray

    def _set_piecewise(self, breaks: Any, coeffs: Any) -> None:
        b = np.ascontiguousarray(breaks, dtype=float)
        c = np.ascontiguousarray(coeffs, dtype=float)
        if c.ndim == 2:
            c = c[:, :, None]
        _check_piecewise(b, c, type(self).__name__)
        object.__setattr__(self, "breaks", b)
        object.__setattr__(self, "coeffs", c)

    @property
    def t_end(self) -> float:
        """Time after which the profile is held (the cart rests)."""
        return float(self.breaks[-1])

    def __call__(self, t: float | np.ndarray) -> tuple[Any, Any, Any]:
        """``(s, s', s'')`` at time(s) ``t``."""
        ta = np.asarray(t, dtype=float)
        tab = pp_table(self.breaks, self.coeffs, np.atleast_1d(ta).ravel())[:, :, 0]
        # validation keeps s within 1e-12 of [0, 1]; remove the rounding overshoot
        np.clip(tab[0], 0.0, 1.0, out=tab[0])
        if ta.ndim == 0:
            return float(tab[0, 0]), float(tab[1, 0]), float(tab[2, 0])
        return tab[0].reshape(ta.shape), tab[1].reshape(ta.shape), tab[2].reshape(ta.shape)

    def position(self, t: float | np.ndarray) -> Any:
        """s(t)."""
        return self(t)[0]

    def speed(self, t: float | np.ndarray) -> Any:
        """s'(t)."""
        return self(t)[1]

    def acceleration(self, t: float | np.ndarray) -> Any:
        """s''(t)."""
        return self(t)[2]

    def ends_at_rest(self) -> bool:
        """Tell whether the cart is at rest at ``t_end``, so that holding beyond it is exact.

        Only the speed is tested: ``|s'(t_end)| < 1e-12`` (s'' of the last piece need not vanish,
        e.g. the deceleration of :class:`Trapezoid`).

        Returns
        -------
        bool
        """
        _, v, _ = self(self.t_end)
        return abs(v) < 1e-12

    def to_dict(self) -> dict[str, Any]:
        """Parameters as a plain dict with a ``kind`` key (config form).

        Returns
        -------
        dict
            ``kind`` and every init field of the profile (tuples as lists).
        """
        out: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            if f.init:
                v = getattr(self, f.name)
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


@dataclass(frozen=True)
class Trapezoid(Motion):
    """Accelerate, cruise, decelerate (Figs. 3.1/4.1): s0 -> s1, at rest at both ends.

    Constant acceleration on ``[0, t1]``, constant speed to ``t2``, constant deceleration to
    rest at ``t3``; held at ``s1`` afterwards. The cruise speed is ``2 (s1 - s0) /
    (t3 + t2 - t1)``; the defaults (the thesis gives no numbers) give 1/300.
    ``t1 == t2`` is allowed (a triangular speed profile).

    Parameters
    ----------
    s0, s1 : float
        Start and end positions of the cart, in [0, 1] (units of l).
    t1 : float
        End of the acceleration, > 0.
    t2 : float
        Start of the deceleration, >= t1.
    t3 : float
        Arrival at s1 (at rest), > t2.
    """

    kind: ClassVar[str] = "trapezoid"

    s0: float = 0.0
    s1: float = 1.0
    t1: float = 100.0
    t2: float = 300.0
    t3: float = 400.0
    breaks: np.ndarray = field(init=False, repr=False, compare=False)
    coeffs: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s0 = check_real("motion.s0", self.s0, lo=0.0, hi=1.0)
        s1 = check_real("motion.s1", self.s1, lo=0.0, hi=1.0)
        t1 = check_real("motion.t1", self.t1, lo=0.0, lo_open=True)
        t2 = check_real("motion.t2", self.t2, lo=t1, lo_from="motion.t1")
        t3 = check_real("motion.t3", self.t3, lo=t2, lo_open=True, lo_from="motion.t2")
        _store(self, s0=s0, s1=s1, t1=t1, t2=t2, t3=t3)
        v = 2.0 * (s1 - s0) / (t3 + t2 - t1)
        a, d = v / t1, v / (t3 - t2)
        sa = s0 + 0.5 * a * t1**2
        sb = sa + v * (t2 - t1)
        breaks = [0.0, t1]
        coeffs = [[s0, 0.0, 0.5 * a]]
        if t2 > t1:
            breaks.append(t2)
            coeffs.append([sa, v, 0.0])
        breaks.append(t3)
        coeffs.append([sb, v, -0.5 * d])
        self._set_piecewise(breaks, coeffs)


@dataclass(frozen=True)
class ConstantDeceleration(Motion):
    """Start at s0 with speed ``2 (s1 - s0) / T``, decelerate uniformly to rest at s1 at T.

    The deceleration is ``a = 2 (s1 - s0) / T^2`` (Fig. 3.5). ``T`` from 7 to 407 gives the
    thesis's range of s'' from -0.0408 to -1.2074e-5 (Fig. 3.6).

    Parameters
    ----------
    s0, s1 : float
        Start and end positions of the cart, in [0, 1] (units of l).
    T : float
        Arrival time at s1 (at rest), > 0.
    """

    kind: ClassVar[str] = "constant_deceleration"

    s0: float = 0.0
    s1: float = 1.0
    T: float = 400.0
    breaks: np.ndarray = field(init=False, repr=False, compare=False)
    coeffs: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s0 = check_real("motion.s0", self.s0, lo=0.0, hi=1.0)
        s1 = check_real("motion.s1", self.s1, lo=0.0, hi=1.0)
        T = check_real("motion.T", self.T, lo=0.0, lo_open=True)
        _store(self, s0=s0, s1=s1, T=T)
        dist = s1 - s0
        self._set_piecewise([0.0, T], [[s0, 2.0 * dist / T, -dist / T**2]])

    @property
    def deceleration(self) -> float:
        """``s''`` (constant, negative for s1 > s0)."""
        return -2.0 * (self.s1 - self.s0) / self.T**2


@dataclass(frozen=True)
class ConstantSpeed(Motion):
    """Cross from s0 to s1 at the constant speed ``(s1 - s0) / T``: the classical moving load.

    The cart enters at ``s0`` at ``t = 0`` with its full speed and reaches ``s1`` at ``T``
    (Fryba, *Vibration of Solids and Structures under Moving Loads*, ch. 1: a load that crosses
    the span at constant speed). The speed jumps at both ends (an impulsive start and stop), so
    a run stops at ``T``: the profile does not end at rest and :func:`beamcart.simulate` refuses
    ``t_end > T``. For the free vibration after the passage, continue from the final state with
    the load removed.

    Parameters
    ----------
    s0, s1 : float
        Entry and exit positions, in [0, 1] (units of l); default the whole span.
    T : float
        Crossing time, > 0 (units of tau).
    """

    kind: ClassVar[str] = "constant_speed"

    s0: float = 0.0
    s1: float = 1.0
    T: float = 10.0
    breaks: np.ndarray = field(init=False, repr=False, compare=False)
    coeffs: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s0 = check_real("motion.s0", self.s0, lo=0.0, hi=1.0)
        s1 = check_real("motion.s1", self.s1, lo=0.0, hi=1.0)
        T = check_real("motion.T", self.T, lo=0.0, lo_open=True)
        _store(self, s0=s0, s1=s1, T=T)
        self._set_piecewise([0.0, T], [[s0, (s1 - s0) / T]])

    @property
    def speed_value(self) -> float:
        """The constant speed ``(s1 - s0) / T`` (units of l / tau)."""
        return (self.s1 - self.s0) / self.T

    def ends_at_rest(self) -> bool:
        """Tell whether the cart rests at ``T``: only when ``s0 == s1`` (the speed jumps to 0).

        Returns
        -------
        bool
        """
        return self.s1 == self.s0


@dataclass(frozen=True)
class Stationary(Motion):
    """The cart at rest at ``s`` for all time.

    Parameters
    ----------
    s : float
        Cart position, in [0, 1] (units of l).
    """

    kind: ClassVar[str] = "stationary"

    s: float = 1.0
    breaks: np.ndarray = field(init=False, repr=False, compare=False)
    coeffs: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s = check_real("motion.s", self.s, lo=0.0, hi=1.0)
        _store(self, s=s)
        self._set_piecewise([0.0, 1.0], [[s, 0.0]])

    @property
    def t_end(self) -> float:
        """Time after which the profile is held: 0, the cart rests from the start."""
        return 0.0


@dataclass(frozen=True, eq=False)
class Tabulated(Motion):
    """A user profile from samples ``(t_i, s_i)``, interpolated by a C2 cubic spline.

    Parameters
    ----------
    t, s : sequence of float
        Strictly increasing times and positions in [0, 1] (at least 4 samples).
    bc : {"clamped", "not-a-knot", "natural"}
        Spline end conditions; ``"clamped"`` (default) starts and ends at rest.
    """

    kind: ClassVar[str] = "table"

    t: tuple[float, ...]
    s: tuple[float, ...]
    bc: str = "clamped"
    breaks: np.ndarray = field(init=False, repr=False)
    coeffs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            t = np.asarray(self.t, dtype=float)
            s = np.asarray(self.s, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"motion.t / motion.s must be arrays of numbers ({exc})") from None
        if t.ndim != 1 or s.ndim != 1:
            raise ValueError("motion.t and motion.s must be flat lists of numbers")
        if t.size != s.size or t.size < 4:
            raise ValueError(
                f"motion.t and motion.s need the same length >= 4 (got {t.size} and {s.size})"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(s))):
            raise ValueError("motion.t / motion.s must be finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("motion.t must be strictly increasing")
        if self.bc not in ("clamped", "not-a-knot", "natural"):
            raise ValueError(f"motion.bc = {self.bc!r} is not one of clamped, not-a-knot, natural")
        object.__setattr__(self, "t", tuple((t + 0.0).tolist()))
        object.__setattr__(self, "s", tuple((s + 0.0).tolist()))
        spl = CubicSpline(t, s, bc_type=self.bc)
        # scipy stores descending powers c[3-j, k]; convert to ascending (pieces, order)
        coeffs = spl.c[::-1].T.copy()
        self._set_piecewise(spl.x, coeffs)


def from_callable(
    fun: Callable[..., Any], t_end: float, num: int = 2001, bc: str = "clamped"
) -> Tabulated:
    """Sample a user function ``s = fun(t)`` on ``[0, t_end]`` and spline it (:class:`Tabulated`).

    ``num`` samples are taken; the spline's derivatives supply s' and s''.

    Parameters
    ----------
    fun : callable
        Cart position (units of l) as a function of time (units of tau). It is called once with
        the array of sample times; if the result does not have their shape, once per sample.
    t_end : float
        End of the profile, > 0.
    num : int
        Number of equally spaced samples on ``[0, t_end]``, >= 4.
    bc : {"clamped", "not-a-knot", "natural"}
        Spline end conditions (:class:`Tabulated`).

    Returns
    -------
    Tabulated

    Raises
    ------
    ValueError
        If ``t_end`` or ``num`` is out of range, ``fun`` returns non-finite positions, or the
        samples fail the checks of :class:`Tabulated` (e.g. s outside [0, 1]).
    """
    t_end = check_real("t_end", t_end, lo=0.0, lo_open=True)
    if isinstance(num, bool) or not isinstance(num, int) or num < 4:
        raise ValueError(f"num = {num!r} must be an integer >= 4")
    t = np.linspace(0.0, t_end, num)
    try:
        s = np.asarray(fun(t), dtype=float)
    except Exception:  # a scalar-only function (e.g. math.sin): call it point by point
        s = np.empty(0)
    if s.shape != t.shape:
        try:
            s = np.array([float(fun(float(ti))) for ti in t])
        except Exception as exc:
            raise ValueError(
                f"the motion callable failed for t = {t[0]:g}..{t_end:g}: "
                f"{type(exc).__name__}: {exc} (it must map a time to a position in [0, 1])"
            ) from None
    if not np.all(np.isfinite(s)):
        raise ValueError("the motion callable returned non-finite positions")
    return Tabulated(t=tuple(t), s=tuple(s), bc=bc)


#: Motion profiles the config can build, by ``kind``.
MOTIONS: dict[str, type[Motion]] = {
    cls.kind: cls for cls in (Trapezoid, ConstantDeceleration, ConstantSpeed, Stationary, Tabulated)
}


def motion_from_dict(d: dict[str, Any]) -> Motion:
    """Inverse of :meth:`Motion.to_dict` (registry :data:`MOTIONS`).

    Parameters
    ----------
    d : dict
        Config form with a ``kind`` key (default ``"trapezoid"``).

    Returns
    -------
    Motion

    Raises
    ------
    ValueError
        If ``kind`` is not one of :data:`MOTIONS` or the profile's own checks fail.
    """
    d = dict(d)
    kind = d.pop("kind", "trapezoid")
    if kind not in MOTIONS:
        raise ValueError(f"motion.kind = {kind!r} is not one of {', '.join(MOTIONS)}")
    return MOTIONS[kind](**d)
