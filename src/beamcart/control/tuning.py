"""Internal-resonance tuning (thesis sec. 3.2): omega_q*, omega_p = 2 Omega_3, tuning curves.

The controller that applies these targets along the path lives in :mod:`beamcart.control`.

For a frozen cart state the gap ``sigma = Omega_2 - Omega_3`` between the pair that continues
from the q mode and beam mode 1 is minimised over ``omega_q`` (``omega_q*``), and
``omega_p = 2 Omega_3`` at ``omega_q*`` makes ``Omega_1 = 2 Omega_3``. The minimum is interior and
smooth: it is located by a root finder on ``d sigma / d omega_q``, computed exactly by eigenvalue
perturbation (:func:`beamcart.linear.sigma_and_slope`), to ~1e-12 in omega_q.

For the one-mode model with the cart at rest the optimum is known in closed form: with
``eps = m phi_1^2 / (1 + m phi_1^2)`` and ``w_1^2 = k_1^4 / (1 + m phi_1^2)``,
``omega_q* = w_1 sqrt(1 - eps)`` and ``sigma_min = w_1 sqrt(eps / (1 - eps)) > 0``: the
frequencies veer and sigma cannot reach zero once ``m phi_1(s)^2 > 0``.

Other supports (``System.boundary``): everything above holds with ``phi_1`` and ``k_1`` the first
mode of that beam (:func:`beamcart.basis.basis_for`): the tuning pairs the q mode with beam
mode 1 and ``omega_p`` with ``2 Omega_3`` whatever the supports. "No coupling" then means the cart
over a support (``phi_1(s) = 0``: the clamp, or a pinned end), not only the cantilever's root.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import brentq

from ..model.basis import basis_for
from ..model.linear import (
    MODELS,
    frequencies,
    pair_and_slope,
    quartic_from_terms,
    quartic_terms,
    sigma_and_slope,
)
from ..model.motion import Motion
from ..model.params import System, check_real

if TYPE_CHECKING:  # pragma: no cover
    import xarray as xr

__all__ = [
    "Tuning",
    "TuningCurve",
    "sweep_acceleration",
    "sweep_mass",
    "sweep_omega_q",
    "tune",
    "tuning_curve",
]


@dataclass(frozen=True)
class Tuning:
    """The tuned spring frequencies at one cart state and the resulting linear frequencies."""

    s: float
    sdot: float
    sddot: float
    m: float
    omega_q: float
    omega_p: float
    omega2: float
    omega3: float
    model: str

    @property
    def sigma(self) -> float:
        """Remaining frequency gap ``omega2 - omega3`` at the tuned ``omega_q``."""
        return self.omega2 - self.omega3

    def to_dict(self) -> dict[str, Any]:
        """Return a plain-dict form: every field and ``sigma``.

        Returns
        -------
        dict
        """
        d = dataclasses.asdict(self)
        d["sigma"] = self.sigma
        return d


def _slope(system: System, wq: float, s: float, sd: float, sdd: float, model: str) -> float:
    return sigma_and_slope(dataclasses.replace(system, omega_q=wq), s, sd, sdd, model)[1]


def _tune_one_mode(
    system: System, s: np.ndarray, sd: np.ndarray, sdd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched one-mode tuning: ``omega_q*``, Omega_2, Omega_3 for arrays of cart states.

    A bracketing root finder (Illinois with safeguarding bisections) on the exact slope of sigma
    (:func:`beamcart.linear.pair_and_slope`), all states at once, bracketed around the rest-state
    optimum ``w_1 / sqrt(1 + m phi_1^2)``, until every bracket is below 1e-15 relative. States
    without coupling (``m phi_1^2 < 1e-14``, the cart at the clamp) get ``omega_q* = w_1``.
    """
    terms = quartic_terms(system, s, sd, sdd)
    phi1 = terms[0]
    k14 = system.stiffness_scale * basis_for(system, 1).k[0] ** 4
    mu = 1.0 + system.m * phi1**2
    w1 = np.sqrt(k14 / mu)
    coupled = system.m * phi1**2 >= 1e-14

    def g(w: np.ndarray) -> np.ndarray:
        return pair_and_slope(quartic_from_terms(terms, w), w)[2]

    guess = w1 / np.sqrt(mu)
    lo, hi = 0.5 * guess, 1.5 * guess
    g_lo, g_hi = g(lo), g(hi)
    for _ in range(20):
        bad = coupled & ~((g_lo < 0) & (g_hi > 0))
        if not bad.any():
            break
        lo = np.where(bad, 0.7 * lo, lo)
        hi = np.where(bad, 1.3 * hi, hi)
        g_lo, g_hi = g(lo), g(hi)
    else:
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"no minimum of sigma found at s = {s[i]:g} (m = {system.m:g})")
    # Illinois (regula falsi with halving of the retained end), a bisection every 4th step as a
    # safeguard for steep slopes (weak coupling); stops when every bracket is < 1e-15 relative
    side = np.zeros(lo.shape, dtype=int)
    for it in range(200):
        width = np.abs(hi - lo)
        if np.all(~coupled | (width <= 1e-15 * hi)):
            break
        if it % 4 == 3:
            x = 0.5 * (lo + hi)
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                x = hi - g_hi * (hi - lo) / (g_hi - g_lo)
            x = np.where(np.isfinite(x) & (x > lo) & (x < hi), x, 0.5 * (lo + hi))
        gx = g(x)
        left = gx < 0  # root in (x, hi)
        g_hi = np.where(~left & (side == 1), 0.5 * g_hi, g_hi)  # hi retained twice: halve
        g_lo = np.where(left & (side == -1), 0.5 * g_lo, g_lo)
        lo, g_lo = np.where(left, x, lo), np.where(left, gx, g_lo)
        hi, g_hi = np.where(left, hi, x), np.where(left, g_hi, gx)
        side = np.where(left, 1, -1)
    wq = np.where(coupled, 0.5 * (lo + hi), w1)
    W2, W3, _ = pair_and_slope(quartic_from_terms(terms, wq), wq)
    return wq, W2.real, W3.real


def tune(
    system: System, s: float, sdot: float = 0.0, sddot: float = 0.0, model: str = "one_mode"
) -> Tuning:
    """``omega_q*`` minimising sigma at the given cart state, and ``omega_p = 2 Omega_3``.

    Parameters
    ----------
    system : System
        ``m``, ``n_modes`` and ``formulation`` are used (``omega_p``, ``omega_q`` are outputs).
    s, sdot, sddot : float
        Frozen cart state: position in [0, 1] (units of l), speed in [-10, 10] and acceleration
        in [-100, 100] (units of l / tau and l / tau^2).
    model : {"one_mode", "n_mode"}
        The thesis tunes on the one-mode quartic (3.6); ``"n_mode"`` uses all ``n_modes``.

    Returns
    -------
    Tuning
        ``omega_q*``, ``omega_p = 2 Omega_3`` and the pair ``Omega_2``, ``Omega_3`` at
        ``omega_q*``. With no coupling (``m phi_1(s)^2 < 1e-14``, the cart at the clamp)
        ``omega_q* = w_1``.

    Raises
    ------
    ValueError
        If ``model`` is unknown, the cart state is out of range, or no minimum of sigma is
        bracketed.
    """
    if model not in MODELS:
        raise ValueError(f"model = {model!r} is not one of {', '.join(MODELS)}")
    s = check_real("s", s, lo=0.0, hi=1.0)
    sd = check_real("sdot", sdot, lo=-10.0, hi=10.0)
    sdd = check_real("sddot", sddot, lo=-100.0, hi=100.0)
    if model == "one_mode":
        wq1, w21, w31 = _tune_one_mode(system, np.array([s]), np.array([sd]), np.array([sdd]))
        return Tuning(
            s=s,
            sdot=sd,
            sddot=sdd,
            m=system.m,
            omega_q=float(wq1[0]),
            omega_p=2.0 * float(w31[0]),
            omega2=float(w21[0]),
            omega3=float(w31[0]),
            model=model,
        )
    b = basis_for(system, 1)
    phi1 = float(b.values(s)[0])
    w1 = math.sqrt(system.stiffness_scale * b.k[0] ** 4 / (1.0 + system.m * phi1**2))
    if system.m * phi1**2 < 1e-14:
        # no coupling (cart at the clamp): sigma = |omega_q - w_1| has its minimum at w_1
        wq = w1
    else:
        # bracket the sign change of d sigma/d omega_q around the rest-state estimate
        guess = w1 / math.sqrt(1.0 + system.m * phi1**2)
        lo, hi = 0.5 * guess, 1.5 * guess
        g_lo = _slope(system, lo, s, sd, sdd, model)
        g_hi = _slope(system, hi, s, sd, sdd, model)
        grow = 0
        while not (g_lo < 0 < g_hi):
            lo, hi = 0.7 * lo, 1.3 * hi
            g_lo = _slope(system, lo, s, sd, sdd, model)
            g_hi = _slope(system, hi, s, sd, sdd, model)
            grow += 1
            if grow > 20 or not (np.isfinite(g_lo) and np.isfinite(g_hi)):
                raise ValueError(f"no minimum of sigma found at s = {s:g} (m = {system.m:g})")
        wq = brentq(
            lambda w: _slope(system, w, s, sd, sdd, model),
            lo,
            hi,
            xtol=1e-14,
            rtol=4 * np.finfo(float).eps,
            maxiter=200,
        )
    _, _, w2, w3 = sigma_and_slope(dataclasses.replace(system, omega_q=wq), s, sd, sdd, model)
    return Tuning(
        s=s,
        sdot=sd,
        sddot=sdd,
        m=system.m,
        omega_q=float(wq),
        omega_p=2.0 * w3,
        omega2=w2,
        omega3=w3,
        model=model,
    )


@dataclass(frozen=True, eq=False)
class TuningCurve:
    """Tuning along a coordinate (time, s, m or s''): arrays named like :class:`Tuning`."""

    coord: str
    x: np.ndarray
    s: np.ndarray
    sdot: np.ndarray
    sddot: np.ndarray
    m: np.ndarray
    omega_q: np.ndarray
    omega_p: np.ndarray
    omega2: np.ndarray
    omega3: np.ndarray
    model: str

    @property
    def sigma(self) -> np.ndarray:
        """Remaining frequency gap ``omega2 - omega3`` along the curve."""
        return self.omega2 - self.omega3

    def to_xarray(self) -> xr.Dataset:
        """Convert to an :class:`xarray.Dataset` on the dimension :attr:`coord`.

        Returns
        -------
        xarray.Dataset
            The coordinate ``coord`` (values :attr:`x`), one variable per other field and
            ``sigma``; attributes ``model``, ``beamcart_version`` and ``Conventions``.
        """
        import xarray as xr

        names = ("s", "sdot", "sddot", "m", "omega_q", "omega_p", "omega2", "omega3")
        long = {
            "t": "time",
            "s": "cart position",
            "sdot": "cart speed",
            "sddot": "cart acceleration",
            "m": "mass ratio",
            "omega_q": "tuned q-spring frequency omega_q*",
            "omega_p": "tuned p-spring frequency omega_p = 2 Omega_3",
            "omega2": "linear frequency Omega_2",
            "omega3": "linear frequency Omega_3",
            "sigma": "detuning sigma = Omega_2 - Omega_3",
        }
        data = {
            k: ((self.coord,), getattr(self, k), {"long_name": long[k], "units": "1"})
            for k in names
            if k != self.coord
        }
        data["sigma"] = ((self.coord,), self.sigma, {"long_name": long["sigma"], "units": "1"})
        from ..core.provenance import netcdf_attrs

        attrs = netcdf_attrs(
            model=self.model,
            title="beamcart tuning: the internal-resonance spring frequencies along the cart's "
            "path",
        )
        coord_attrs = {"long_name": long.get(self.coord, self.coord), "units": "1"}
        return xr.Dataset(data, coords={self.coord: (self.coord, self.x, coord_attrs)}, attrs=attrs)

    def to_csv(self, path: Any) -> None:
        """Write the curve as CSV: ``coord``, the other fields and ``sigma``, one row per point.

        Parameters
        ----------
        path : str, Path or file
            Destination, as :func:`numpy.savetxt` accepts it (not written atomically).
        """
        names = ("s", "sdot", "sddot", "m", "omega_q", "omega_p", "omega2", "omega3")
        cols = [self.x] + [getattr(self, k) for k in names if k != self.coord] + [self.sigma]
        header = ",".join([self.coord, *[k for k in names if k != self.coord], "sigma"])
        np.savetxt(
            path, np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.12g"
        )

    def plot(self, **kw: Any) -> Any:
        """Plot the curve in the layout of thesis Figs. 3.3/3.4/3.6.

        Parameters
        ----------
        **kw
            Passed to :func:`beamcart.plots.tuning_plot` (``ax``, ``coord``, ``title``).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..viz.plots import tuning_plot

        return tuning_plot(self, **kw)


def _curve(coord: str, x: np.ndarray, items: list[Tuning], model: str) -> TuningCurve:
    def col(name: str) -> np.ndarray:
        return np.array([getattr(t, name) for t in items])

    return TuningCurve(
        coord=coord,
        x=np.asarray(x, float),
        s=col("s"),
        sdot=col("sdot"),
        sddot=col("sddot"),
        m=col("m"),
        omega_q=col("omega_q"),
        omega_p=col("omega_p"),
        omega2=col("omega2"),
        omega3=col("omega3"),
        model=model,
    )


#: Most cart states one tuning curve may have, per tuning model: the one-mode tuning is batched
#: (~0.25 ms a point), the n-mode one solved point by point (~3 ms a point); both caps are ~30 s.
MAX_TUNING_POINTS = {"one_mode": 100_000, "n_mode": 10_000}


def check_tuning_points(n: int, model: str, what: str = "the tuning grid") -> None:
    """Refuse a tuning curve too long to finish in reasonable time (:data:`MAX_TUNING_POINTS`).

    Parameters
    ----------
    n : int
        Number of cart states.
    model : str
        Tuning model.
    what : str
        How the caller names the grid (for the message).

    Raises
    ------
    ValueError
        With the count, the cap and the fix.
    """
    cap = MAX_TUNING_POINTS.get(model, MAX_TUNING_POINTS["n_mode"])
    if n > cap:
        raise ValueError(
            f"{what} has {n} points; the {model} tuning allows at most {cap} (about 30 s): "
            "use a coarser grid (controller.grid_dt, or tune --dt)"
        )


def tuning_curve(
    system: System, motion: Motion, t: np.ndarray, model: str = "one_mode"
) -> TuningCurve:
    """Tune at each time of ``t`` along ``motion`` (Fig. 3.3 uses it vs s).

    Parameters
    ----------
    system : System
        As :func:`tune`.
    motion : Motion
        Cart motion; s, s' and s'' are frozen at each time.
    t : numpy.ndarray
        Times (units of tau).
    model : {"one_mode", "n_mode"}
        As :func:`tune`; ``"one_mode"`` tunes all times at once.

    Returns
    -------
    TuningCurve
        With ``coord = "t"``.

    Raises
    ------
    ValueError
        As :func:`tune`.
    """
    t = np.asarray(t, dtype=float)
    check_tuning_points(t.size, model)
    s, sd, sdd = motion(t)
    if model == "one_mode":
        wq, w2, w3 = _tune_one_mode(system, np.atleast_1d(s), np.atleast_1d(sd), np.atleast_1d(sdd))
        n = wq.size
        return TuningCurve(
            coord="t",
            x=t,
            s=np.atleast_1d(s),
            sdot=np.atleast_1d(sd),
            sddot=np.atleast_1d(sdd),
            m=np.full(n, system.m),
            omega_q=wq,
            omega_p=2.0 * w3,
            omega2=w2,
            omega3=w3,
            model=model,
        )
    items = [
        tune(system, float(a), float(b), float(c), model)
        for a, b, c in zip(s, sd, sdd, strict=True)
    ]
    return _curve("t", t, items, model)


def sweep_mass(
    system: System,
    masses: np.ndarray,
    s: float = 0.9,
    sdot: float = 0.0,
    sddot: float = 0.0,
    model: str = "one_mode",
) -> TuningCurve:
    """Tuning vs mass ratio at a fixed cart state (Fig. 3.4: s = 0.9, m = 0.1)."""
    items = [tune(dataclasses.replace(system, m=float(m)), s, sdot, sddot, model) for m in masses]
    return _curve("m", np.asarray(masses), items, model)


def sweep_acceleration(
    system: System, travel_times: np.ndarray, s: float = 0.9, model: str = "one_mode"
) -> TuningCurve:
    """Tuning vs s'' for the constant-deceleration traverse (Fig. 3.5-3.6) at position ``s``.

    For ``s(t) = 2t/T - t^2/T^2`` the cart passes ``s`` with speed ``2 sqrt(1 - s) / T`` and
    acceleration ``-2 / T^2``; T from 7 to 407 is the thesis's range.
    """
    T = np.asarray(travel_times, dtype=float)
    sd = 2.0 * math.sqrt(1.0 - s) / T
    sdd = -2.0 / T**2
    items = [tune(system, s, float(a), float(b), model) for a, b in zip(sd, sdd, strict=True)]
    return _curve("sddot", sdd, items, model)


@dataclass(frozen=True, eq=False)
class OmegaSweep:
    """Omega_2, Omega_3 vs omega_q at a fixed cart state (Fig. 3.2)."""

    omega_q: np.ndarray
    omega2: np.ndarray
    omega3: np.ndarray
    s: float
    sdot: float
    sddot: float
    label: str = ""

    @property
    def sigma(self) -> np.ndarray:
        """Frequency gap ``omega2 - omega3`` for each ``omega_q``."""
        return self.omega2 - self.omega3


def sweep_omega_q(
    system: System,
    omega_q: np.ndarray,
    s: float,
    sdot: float = 0.0,
    sddot: float = 0.0,
    model: str = "one_mode",
    label: str = "",
) -> OmegaSweep:
    """Omega_2 and Omega_3 for each ``omega_q`` (Fig. 3.2)."""
    res = [
        frequencies(dataclasses.replace(system, omega_q=float(w)), s, sdot, sddot, model)
        for w in omega_q
    ]
    return OmegaSweep(
        np.asarray(omega_q, float),
        np.array([r.omega2 for r in res]),
        np.array([r.omega3 for r in res]),
        s,
        sdot,
        sddot,
        label,
    )


# ------------------------------------------------------------------------------ controller
