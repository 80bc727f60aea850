"""Suppression metrics: envelopes, settling times, energy partition, suppression ratio.

Conventions (the thesis gives none):

* **envelope** of a signal at time t: ``max |x|`` over a centred window of width ``window``
  (default 10 time units, several periods of the slowest mode; one-sided at the record's ends);
* **settling time**: the first time after which the envelope stays below ``fraction`` (default
  5 %) of the envelope at t = 0, or ``None`` if it never does within the record;
* **suppression ratio** of run ``a`` against run ``b`` at time t: ``env_b(t) / env_a(t)``; above
  1 means ``a`` has less vibration left;
* **noise floor** of a run: ``10 atol`` (:data:`NOISE_FLOOR_FACTOR` times the solver's absolute
  tolerance). An envelope below it is integration noise, not a measurement, and a ratio with
  such an envelope in the denominator is reported only as a lower bound
  (:func:`suppression_at`);
* **residual vibration energy** (:func:`vibration_energy`): the energy of the motion *about the
  quasi-static equilibrium* the prescribed cart acceleration imposes, not the total energy. While
  the cart accelerates, the mass sits on its p-spring at the static offset
  ``p_s = p_e - s''/(omega_p^2 - K_p)``; that offset stores ``m (omega_p^2 - K_p)(p_s - p_e)^2/2``
  of spring energy whatever the damping (~2.1e-8 E(0) at the end of the thesis's traverse), which
  is not vibration and must not be counted as such;
* **energy transfer**: the first time a part holds a given share of the *initial* total energy
  E(0) (:func:`energy_transfer`), not of the current total, which can itself have decayed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.ndimage import maximum_filter1d

from ..model.params import check_real
from ..solvers.result import Result

__all__ = [
    "ENVELOPE_TIMES",
    "NOISE_FLOOR_FACTOR",
    "energy_partition",
    "energy_transfer",
    "envelope",
    "envelope_at",
    "noise_floor",
    "quasi_static_p",
    "settling_time",
    "summarize",
    "suppression_at",
    "suppression_ratio",
    "vibration_energy",
    "vibration_energy_parts",
]

#: Times at which summaries report envelopes (issue text; the thesis's traverse is 0..400).
ENVELOPE_TIMES = (50.0, 100.0, 200.0, 300.0, 400.0)

#: An amplitude below ``NOISE_FLOOR_FACTOR * atol`` is at the integration's noise floor.
NOISE_FLOOR_FACTOR = 10.0


def envelope(t: np.ndarray, x: np.ndarray, window: float = 10.0) -> np.ndarray:
    """Compute the moving maximum of ``|x|`` over a centred window of ``window`` time units.

    The window holds an odd number of samples, ``round(window / dt) | 1`` with ``dt`` the median
    sample spacing, and is one-sided at the record's ends.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (units of tau), increasing and about evenly spaced.
    x : numpy.ndarray
        Signal at ``t``, same length.
    window : float
        Width of the window (units of tau), > 0.

    Returns
    -------
    numpy.ndarray
        The envelope, same shape as ``x`` (just ``|x|`` for fewer than 2 samples).

    Raises
    ------
    ValueError
        If ``window`` is not a positive finite number.
    """
    t = np.asarray(t, dtype=float)
    window = check_real("window", window, lo=0.0, lo_open=True)
    if t.size < 2:
        return np.abs(np.asarray(x, dtype=float))
    dt = float(np.median(np.diff(t)))
    size = max(1, round(window / dt) | 1)  # odd, centred
    return maximum_filter1d(np.abs(np.asarray(x, dtype=float)), size=size, mode="nearest")


def envelope_at(
    t: np.ndarray, x: np.ndarray, times: Any = ENVELOPE_TIMES, window: float = 10.0
) -> dict[str, float | None]:
    """Envelope values at the given times (``None`` past the end of the record)."""
    env = envelope(t, x, window)
    out: dict[str, float | None] = {}
    for tt in times:
        if tt > t[-1] + 1e-9 or tt < t[0]:
            out[f"{tt:g}"] = None
        else:
            out[f"{tt:g}"] = float(env[int(np.argmin(np.abs(t - tt)))])
    return out


def settling_time(
    t: np.ndarray, x: np.ndarray, fraction: float = 0.05, window: float = 10.0
) -> float | None:
    """First time after which the envelope stays below ``fraction`` of its initial value."""
    fraction = check_real("fraction", fraction, lo=0.0, lo_open=True, hi=1.0)
    env = envelope(t, x, window)
    ref = env[0]
    if ref <= 0:
        return None
    above = np.flatnonzero(env > fraction * ref)
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    if last >= t.size - 1:
        return None  # still above at the end of the record
    return float(t[last + 1])


def noise_floor(result: Result) -> float:
    """Return the amplitude below which a signal of ``result`` is integration noise.

    Parameters
    ----------
    result : Result
        A simulation.

    Returns
    -------
    float
        ``NOISE_FLOOR_FACTOR * atol`` of the run (:data:`NOISE_FLOOR_FACTOR` = 10): the solver
        controls each state component only to about ``atol`` once it is that small, so envelopes
        and the ratios built from them mean nothing below this.
    """
    return NOISE_FLOOR_FACTOR * float(result.stats.atol)


def quasi_static_p(result: Result) -> np.ndarray:
    """Return the quasi-static position of the mass along the beam, ``p_s(t)``.

    With the beam at rest (``alpha = 0``) and the mass at rest relative to the cart, the p row of
    (3.7) reduces to ``s'' + (omega_p^2 - K_p(t)) (p - p_e) = 0``: under the prescribed cart
    acceleration the mass sits at ``p_s = p_e - s''(t) / (omega_p^2 - K_p(t))``. The q row and
    the beam rows (3.8)-(3.9) have no forcing in that state, so ``q_s = q_e`` and the beam has
    no static deflection (the model has no gravity). After the cart has come to rest
    (``t > motion.t_end``) ``p_s = p_e``; at ``t = motion.t_end`` the profile still reports its
    last piece's ``s''``.

    Parameters
    ----------
    result : Result
        A simulation (``s''`` from ``result.motion``, ``K_p`` from the recorded gains).

    Returns
    -------
    numpy.ndarray
        ``p_s`` at ``result.t``; NaN where the controlled p-spring ``omega_p^2 - K_p`` is not
        positive (no static equilibrium).
    """
    sysm = result.system
    _s, _sd, sdd = result.motion(result.t)
    wp2 = sysm.omega_p**2 - result.gains["kp"]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(wp2 > 0, sysm.p_e - np.asarray(sdd) / wp2, np.nan)


def vibration_energy_parts(result: Result) -> dict[str, np.ndarray]:
    """Return the parts of the vibration energy about the quasi-static equilibrium.

    As :meth:`Result.energy_parts_effective` (springs at their controlled stiffness), except
    that the p part is measured from the quasi-static offset :func:`quasi_static_p`:
    ``m p'^2/2 + m (omega_p^2 - K_p)(p - p_s)^2/2``. The beam, q and coupling parts are
    unchanged: their quasi-static values are ``alpha = 0``, ``q = q_e`` (see
    :func:`quasi_static_p`).

    Parameters
    ----------
    result : Result
        A simulation.

    Returns
    -------
    dict of numpy.ndarray
        ``beam``, ``p``, ``q``, ``coupling``.
    """
    sysm = result.system
    parts = result.energy_parts_effective
    wp2 = sysm.omega_p**2 - result.gains["kp"]
    dp = result.p - quasi_static_p(result)
    parts["p"] = 0.5 * sysm.m * (result.pdot**2 + wp2 * dp**2)  # directly: no cancellation
    return parts


def vibration_energy(result: Result) -> np.ndarray:
    """Return the residual vibration energy: the energy about the quasi-static equilibrium.

    ``E_vib = E_eff - m (omega_p^2 - K_p) [(p - p_e)^2 - (p - p_s)^2] / 2``, the sum of
    :func:`vibration_energy_parts`, with ``E_eff`` = :attr:`Result.energy_effective` and
    ``p_s`` = :func:`quasi_static_p`. It is zero for a run that starts at the quasi-static state
    and stays there, however hard the cart accelerates, and it is what damping removes. The total
    ``E_eff`` also holds the static spring energy ``m (omega_p^2 - K_p)(p_s - p_e)^2 / 2`` of the
    offset, which does not depend on damping (``docs/validation.md``, section 6).

    Parameters
    ----------
    result : Result
        A simulation.

    Returns
    -------
    numpy.ndarray
        ``E_vib`` at ``result.t`` (units of ``E I / l``).
    """
    return np.sum(list(vibration_energy_parts(result).values()), axis=0)


def energy_partition(result: Result) -> dict[str, np.ndarray]:
    """Energy in beam, q, p and coupling (springs at controlled stiffness) and their shares.

    Parameters
    ----------
    result : Result
        A simulation.

    Returns
    -------
    dict of numpy.ndarray
        The parts (:attr:`Result.energy_parts_effective`), ``total``; ``<part>_share`` = part /
        current total (misleading once the total has decayed: a part can hold a large share of
        almost nothing) and ``<part>_of_initial`` = part / E(0), the initial total.
    """
    parts = result.energy_parts_effective
    total = result.energy_effective
    out = dict(parts)
    e0 = float(total[0]) if total.size else 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        for k, v in parts.items():
            out[f"{k}_share"] = np.where(total > 0, v / total, np.nan)
            out[f"{k}_of_initial"] = v / e0 if e0 > 0 else np.full_like(v, np.nan)
    out["total"] = total
    return out


def energy_transfer(result: Result, share: float = 0.1) -> dict[str, float | None]:
    """First time each part (beam, q, p) holds at least ``share`` of the initial energy E(0).

    Springs at controlled stiffness (:meth:`Result.energy_parts_effective`); ``None`` if never.
    Tells the order in which energy moves between the subsystems (thesis sec. 4.3). The
    threshold is ``share * E(0)``, not a share of the current total: when damping drains the
    total, a part would otherwise "receive" energy by holding a share of almost nothing (Set 4's
    beam at t ~ 20, while q's energy dies in its own damper with the cart still at the root).

    Parameters
    ----------
    result : Result
        A simulation.
    share : float
        Fraction of E(0), in (0, 1].

    Returns
    -------
    dict
        ``{"beam": t or None, "q": ..., "p": ...}``.
    """
    share = check_real("share", share, lo=0.0, lo_open=True, hi=1.0)
    part = energy_partition(result)
    out: dict[str, float | None] = {}
    for name in ("beam", "q", "p"):
        idx = np.flatnonzero(part[f"{name}_of_initial"] >= share)
        out[name] = float(result.t[idx[0]]) if idx.size else None
    return out


def suppression_ratio(
    a: Result, b: Result, t: float = 200.0, signal: str = "tip", window: float = 10.0
) -> float:
    """``env_b(t) / env_a(t)`` for ``signal`` (default the tip deflection), noise floor ignored.

    See :func:`suppression_at` for the ratio with the noise floor taken into account.
    """
    ea = envelope_at(a.t, getattr(a, signal), [t], window)[f"{t:g}"]
    eb = envelope_at(b.t, getattr(b, signal), [t], window)[f"{t:g}"]
    if ea is None or eb is None:
        raise ValueError(f"t = {t:g} lies outside one of the records")
    return float(eb / ea) if ea > 0 else float("inf")


def suppression_at(
    a: Result, b: Result, t: float = 200.0, signal: str = "tip", window: float = 10.0
) -> dict[str, Any]:
    """Suppression ratio ``env_b(t) / env_a(t)`` with the noise floor of run ``a``.

    Parameters
    ----------
    a, b : Result
        The run whose vibration should be smaller (tuned) and the reference (detuned).
    t : float
        Time of the comparison.
    signal : str
        A signal of :class:`Result` (default ``"tip"``).
    window : float
        Envelope window.

    Returns
    -------
    dict
        ``tuned`` and ``detuned`` (the two envelopes), ``noise_floor`` (:func:`noise_floor` of
        ``a``), ``at_noise_floor`` (``env_a < noise_floor``), ``ratio`` (``env_b / env_a``, or
        None at the noise floor) and ``lower_bound`` (``env_b / noise_floor`` at the noise
        floor, else None): below the floor ``env_a`` is noise and only the bound is a
        measurement.

    Raises
    ------
    ValueError
        If ``t`` lies outside one of the records.
    """
    ea = envelope_at(a.t, getattr(a, signal), [t], window)[f"{t:g}"]
    eb = envelope_at(b.t, getattr(b, signal), [t], window)[f"{t:g}"]
    if ea is None or eb is None:
        raise ValueError(f"t = {t:g} lies outside one of the records")
    floor = noise_floor(a)
    low = ea < floor
    return {
        "t": float(t),
        "tuned": ea,
        "detuned": eb,
        "noise_floor": floor,
        "at_noise_floor": bool(low),
        "ratio": None if low else (float(eb / ea) if ea > 0 else None),
        "lower_bound": float(eb / floor) if low else None,
    }


def _ratio(num: float, den: float) -> float | None:
    return float(num / den) if den > 0 and np.isfinite(num) else None


def summarize(result: Result, window: float = 10.0, fraction: float = 0.05) -> dict[str, Any]:
    """Summarise a run: amplitudes, envelopes, settling, residual vibration, energy transfer.

    Parameters
    ----------
    result : Result
        A simulation.
    window : float
        Envelope window (units of tau).
    fraction : float
        Settling threshold, a fraction of the initial envelope.

    Returns
    -------
    dict
        Per signal ``p``, ``q``, ``tip``: ``max_abs``, ``envelope`` at :data:`ENVELOPE_TIMES`,
        ``settling_time`` and ``envelope_below_noise_floor`` (the times whose envelope is below
        :func:`noise_floor`). ``noise_floor``: the floor and its definition. ``energy``: the
        residual vibration energy :func:`vibration_energy` (``initial``, ``final``,
        ``final_over_initial``, ``noise_floor_ratio`` = ``(noise floor / largest initial
        amplitude)^2``, below which the ratio is noise, and ``final_at_noise_floor``).
        ``energy_total_effective``: the total :attr:`Result.energy_effective`, which includes
        the static spring energy of the p offset under the cart's acceleration (not a vibration
        measure). ``energy_first_10pct``: :func:`energy_transfer` at 10 % of E(0).
    """
    floor = noise_floor(result)
    out: dict[str, Any] = {}
    for name in ("p", "q", "tip"):
        x = getattr(result, name)
        env = envelope_at(result.t, x, ENVELOPE_TIMES, window)
        out[name] = {
            "max_abs": float(np.max(np.abs(x))),
            "envelope": env,
            "settling_time": settling_time(result.t, x, fraction, window),
            "envelope_below_noise_floor": [
                k for k, v in env.items() if v is not None and v < floor
            ],
        }
    out["noise_floor"] = {
        "amplitude": floor,
        "definition": f"{NOISE_FLOOR_FACTOR:g} x atol of the run: envelopes below it are "
        "integration noise",
    }
    ev = vibration_energy(result)
    amp0 = max(abs(result.initial.tip), abs(result.initial.p), abs(result.initial.q))
    floor_ratio = (floor / amp0) ** 2 if amp0 > 0 else None
    ratio = _ratio(float(ev[-1]), float(ev[0]))
    out["energy"] = {
        "definition": "residual vibration energy about the quasi-static equilibrium "
        "(p_s = p_e - s''/(omega_p^2 - K_p), q = q_e, alpha = 0), springs at controlled "
        "stiffness (beamcart.metrics.vibration_energy)",
        "initial": float(ev[0]),
        "final": float(ev[-1]),
        "final_over_initial": ratio,
        "noise_floor_ratio": floor_ratio,
        "final_at_noise_floor": bool(
            ratio is not None and floor_ratio is not None and ratio < floor_ratio
        ),
    }
    e = result.energy_effective
    out["energy_total_effective"] = {
        "definition": "total energy, springs at controlled stiffness (Result.energy_effective); "
        "includes the static spring energy of the p offset under the cart's acceleration, "
        "so it is not a measure of vibration",
        "initial": float(e[0]),
        "final": float(e[-1]),
        "final_over_initial": _ratio(float(e[-1]), float(e[0])),
    }
    out["settling"] = {"fraction": fraction, "window": window}
    out["energy_first_10pct"] = energy_transfer(result, 0.1)
    out["energy_transfer_definition"] = (
        "first time each part holds >= 10 % of the initial total energy E(0)"
    )
    return out
