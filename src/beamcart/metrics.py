"""Suppression metrics: envelopes, settling times, energy partition, suppression ratio.

Conventions (the thesis gives none):

* **envelope** of a signal at time t: ``max |x|`` over a centred window of width ``window``
  (default 10 time units, several periods of the slowest mode; one-sided at the record's ends);
* **settling time**: the first time after which the envelope stays below ``fraction`` (default
  5 %) of the envelope at t = 0, or ``None`` if it never does within the record;
* **suppression ratio** of run ``a`` against run ``b`` at time t: ``env_b(t) / env_a(t)``; above
  1 means ``a`` has less vibration left.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.ndimage import maximum_filter1d

from .params import check_real
from .result import Result

__all__ = [
    "ENVELOPE_TIMES",
    "energy_partition",
    "energy_transfer",
    "envelope",
    "envelope_at",
    "settling_time",
    "summarize",
    "suppression_ratio",
]

#: Times at which summaries report envelopes (issue text; the thesis's traverse is 0..400).
ENVELOPE_TIMES = (50.0, 100.0, 200.0, 300.0, 400.0)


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


def energy_partition(result: Result) -> dict[str, np.ndarray]:
    """Energy in beam, q, p and coupling (springs at controlled stiffness) and their shares."""
    parts = result.energy_parts_effective
    total = result.energy_effective
    out = dict(parts)
    with np.errstate(invalid="ignore", divide="ignore"):
        for k, v in parts.items():
            out[f"{k}_share"] = np.where(total > 0, v / total, np.nan)
    out["total"] = total
    return out


def energy_transfer(result: Result, share: float = 0.1) -> dict[str, float | None]:
    """First time each part (beam, q, p) holds at least ``share`` of the energy.

    Springs at controlled stiffness (:meth:`Result.energy_parts_effective`); ``None`` if never.
    Tells the order in which energy moves between the subsystems (thesis sec. 4.3).
    """
    part = energy_partition(result)
    out: dict[str, float | None] = {}
    for name in ("beam", "q", "p"):
        idx = np.flatnonzero(part[f"{name}_share"] >= share)
        out[name] = float(result.t[idx[0]]) if idx.size else None
    return out


def suppression_ratio(
    a: Result, b: Result, t: float = 200.0, signal: str = "tip", window: float = 10.0
) -> float:
    """``env_b(t) / env_a(t)`` for ``signal`` (default the tip deflection)."""
    ea = envelope_at(a.t, getattr(a, signal), [t], window)[f"{t:g}"]
    eb = envelope_at(b.t, getattr(b, signal), [t], window)[f"{t:g}"]
    if ea is None or eb is None:
        raise ValueError(f"t = {t:g} lies outside one of the records")
    return float(eb / ea) if ea > 0 else float("inf")


def summarize(result: Result, window: float = 10.0, fraction: float = 0.05) -> dict[str, Any]:
    """Per-signal max amplitude, envelopes at :data:`ENVELOPE_TIMES` and settling time."""
    out: dict[str, Any] = {}
    for name in ("p", "q", "tip"):
        x = getattr(result, name)
        out[name] = {
            "max_abs": float(np.max(np.abs(x))),
            "envelope": envelope_at(result.t, x, ENVELOPE_TIMES, window),
            "settling_time": settling_time(result.t, x, fraction, window),
        }
    e = result.energy_effective
    out["energy"] = {
        "initial": float(e[0]),
        "final": float(e[-1]),
        "final_over_initial": float(e[-1] / e[0]) if e[0] > 0 else None,
        "definition": "springs at controlled stiffness (Result.energy_effective)",
    }
    out["settling"] = {"fraction": fraction, "window": window}
    out["energy_first_10pct"] = energy_transfer(result, 0.1)
    return out
