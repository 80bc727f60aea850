"""Sensors: what a sampled-data controller may read, and how it reads it (issue #12, item 1).

A controller never sees the plant's parameters, only sensed signals. :class:`Sensors` is the
frozen description of the instrumentation (which signals, the sample period ``dt_c``, white noise
per signal, a delay of whole samples, a quantisation step per signal and the noise seed);
:meth:`Sensors.reader` makes the stateful :class:`SensorReader` that turns the true values at a
sample instant (a :class:`beamcart.control.Measurement` or a dict) into sensed ones.

The sensing chain of one signal ``x`` at sample ``k`` (all nondimensional, eq. 2.1)::

    x_k  ->  + sigma * e_k  ->  quantise: step * round(. / step)  ->  delay d samples  ->  y_k

``e_k`` is standard normal white noise, one independent stream per signal, seeded by
``(seed, index of the signal in SIGNALS)``: a signal's noise does not change when other signals
are added or their noise levels changed, and ``sigma`` only scales the same realisation (common
random numbers across noise levels). For the first ``d`` samples the delayed output repeats the
first sensed value (:attr:`SensorReader.ready` is False until a genuinely delayed value exists).

Config form (a future ``[sensors]`` TOML section, keys = :meth:`Sensors.to_dict`)::

    [sensors]
    signals = ["tip", "under_cart"]   # names from SIGNALS
    dt_c = 0.05                       # sample period (units of tau)
    delay = 1                         # whole samples, >= 0
    seed = 0                          # integer >= 0
    noise = { tip = 1e-3 }            # standard deviation per signal (units of the signal)
    quantum = { tip = 1e-6 }          # quantisation step per signal (0: none)

Signals absent from ``noise``/``quantum`` have none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..model.params import check_real

__all__ = ["MAX_DELAY", "SIGNALS", "SensorReader", "Sensors"]

#: Names of the signals a controller may read (units of eq. 2.1), in a fixed order that also
#: numbers the noise streams. ``tip``: beam tip deflection ``v(1, t)``; ``tip_rate``,
#: ``tip_accel``: its first and second time derivatives; ``under_cart``: deflection ``v(s, t)``
#: under the cart; ``under_cart_accel``: its second total time derivative (what an accelerometer
#: on the cart measures across the beam); ``p``, ``q``, ``pdot``, ``qdot``: the mass relative to
#: the cart and its rates; ``s``, ``sdot``, ``sddot``: the cart's position, speed, acceleration.
#: The accelerations are not (yet) fields of :class:`beamcart.control.Measurement`; pass them in
#: a dict.
SIGNALS = (
    "tip",
    "tip_rate",
    "tip_accel",
    "under_cart",
    "under_cart_accel",
    "p",
    "q",
    "pdot",
    "qdot",
    "s",
    "sdot",
    "sddot",
)

#: Largest delay in samples (a longer one is a unit error, not a sensor).
MAX_DELAY = 100_000


def _per_signal(name: str, value: Any, signals: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    """Normalise a ``{signal: value >= 0}`` mapping to sorted ``((signal, value), ...)`` pairs."""
    if isinstance(value, tuple) and all(isinstance(p, tuple) for p in value):
        value = dict(value)
    if not isinstance(value, Mapping):
        raise ValueError(
            f"sensors.{name} must be a mapping {{signal: value}}, got {value!r} "
            f"({type(value).__name__})"
        )
    out = []
    for key, v in value.items():
        if key not in signals:
            raise ValueError(
                f"sensors.{name} names signal {key!r}, which is not among sensors.signals "
                f"({', '.join(signals)})"
            )
        x = check_real(f"sensors.{name}.{key}", v, lo=0.0, hi=1e6)
        if x > 0.0:
            out.append((str(key), x))
    return tuple(sorted(out, key=lambda p: SIGNALS.index(p[0])))


@dataclass(frozen=True)
class Sensors:
    """The instrumentation a sampled-data controller reads (frozen, validated).

    Parameters
    ----------
    signals : tuple of str
        Signals the controller may read, names from :data:`SIGNALS`, each once (at least one).
    dt_c : float
        Sample period, units of tau, in (0, 100]. A controller using these sensors samples at
        the same period.
    noise : mapping of str to float
        Standard deviation of the additive white Gaussian noise per signal, in the signal's
        units, >= 0 (missing: 0). Stored as sorted ``(signal, sigma)`` pairs (hashable).
    quantum : mapping of str to float
        Quantisation step per signal (round to the nearest multiple), >= 0 (missing or 0: none).
    delay : int
        Delay of every signal, in whole samples, in [0, :data:`MAX_DELAY`].
    seed : int
        Seed of the noise streams, >= 0.
    """

    signals: tuple[str, ...] = ("tip",)
    dt_c: float = 0.05
    noise: Mapping[str, float] | tuple[tuple[str, float], ...] = ()
    quantum: Mapping[str, float] | tuple[tuple[str, float], ...] = ()
    delay: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        sig = self.signals
        if isinstance(sig, str) or not isinstance(sig, tuple | list) or not sig:
            raise ValueError(
                f"sensors.signals must be a non-empty list of names from {', '.join(SIGNALS)}; "
                f"got {sig!r}"
            )
        for name in sig:
            if name not in SIGNALS:
                raise ValueError(
                    f"sensors.signals contains {name!r}, which is not one of {', '.join(SIGNALS)}"
                )
        if len(set(sig)) != len(sig):
            raise ValueError(f"sensors.signals = {list(sig)!r} names a signal twice")
        sig = tuple(str(s) for s in sig)
        set_(self, "signals", sig)
        set_(self, "dt_c", check_real("sensors.dt_c", self.dt_c, lo=0.0, lo_open=True, hi=100.0))
        set_(self, "noise", _per_signal("noise", self.noise, sig))
        set_(self, "quantum", _per_signal("quantum", self.quantum, sig))
        for name, hi in (("delay", MAX_DELAY), ("seed", 2**63 - 1)):
            v = getattr(self, name)
            if isinstance(v, np.integer):
                v = int(v)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= hi:
                raise ValueError(f"sensors.{name} = {v!r} must be an integer in [0, {hi}]")
            set_(self, name, v)

    def noise_std(self, signal: str) -> float:
        """Return the standard deviation of the noise on ``signal`` (0 if none).

        Parameters
        ----------
        signal : str
            A name from :attr:`signals`.

        Returns
        -------
        float
        """
        return dict(self.noise).get(self._known(signal), 0.0)

    def quantum_step(self, signal: str) -> float:
        """Return the quantisation step of ``signal`` (0 if none).

        Parameters
        ----------
        signal : str
            A name from :attr:`signals`.

        Returns
        -------
        float
        """
        return dict(self.quantum).get(self._known(signal), 0.0)

    def _known(self, signal: str) -> str:
        if signal not in self.signals:
            raise ValueError(
                f"signal {signal!r} is not sensed (sensors.signals = {list(self.signals)!r})"
            )
        return signal

    @property
    def lag(self) -> float:
        """Delay in units of tau, ``delay * dt_c``."""
        return self.delay * self.dt_c

    def reader(self) -> SensorReader:
        """Return a fresh stateful reader (empty delay line, noise streams at their start).

        Returns
        -------
        SensorReader
        """
        return SensorReader(self)

    def to_dict(self) -> dict[str, Any]:
        """Config form: one key per field; ``noise`` and ``quantum`` as ``{signal: value}``.

        Returns
        -------
        dict
            TOML/JSON-able; :meth:`from_dict` inverts it.
        """
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("noise", "quantum"):
                v = dict(v)
            elif f.name == "signals":
                v = list(v)
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Sensors:
        """Build from the config form (:meth:`to_dict`, a ``[sensors]`` table).

        Parameters
        ----------
        data : mapping
            Keys among the fields; missing keys take their defaults.

        Returns
        -------
        Sensors

        Raises
        ------
        ValueError
            For an unknown key (named) or an invalid value.
        """
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ValueError(
                f"[sensors] has unknown key {unknown[0]!r} (allowed: {', '.join(names)})"
            )
        kw = dict(data)
        if "signals" in kw and isinstance(kw["signals"], list):
            kw["signals"] = tuple(kw["signals"])
        return cls(**kw)

    def apply(self, series: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Sense whole recorded signals, sample by sample, with a fresh reader.

        Parameters
        ----------
        series : mapping of str to array_like
            True values of every signal in :attr:`signals`, sampled every :attr:`dt_c`, all of
            the same length (e.g. ``result.tip[::5]`` of a run with ``sample_dt = dt_c / 5``).

        Returns
        -------
        dict of str to numpy.ndarray
            The sensed values, exactly what :meth:`SensorReader.read` returns sample by sample.
        """
        arrays = {}
        for name in self.signals:
            if name not in series:
                raise ValueError(f"series has no signal {name!r} (needs {list(self.signals)!r})")
            arrays[name] = np.asarray(series[name], dtype=float)
        n = {a.shape for a in arrays.values()}
        if len(n) != 1 or len(next(iter(n))) != 1:
            raise ValueError("every series must be 1-D and of the same length")
        reader = self.reader()
        out = {name: np.empty_like(a) for name, a in arrays.items()}
        for k in range(next(iter(arrays.values())).size):
            got = reader.read({name: float(a[k]) for name, a in arrays.items()})
            for name in self.signals:
                out[name][k] = got[name]
        return out


class SensorReader:
    """Stateful sensing of one run: noise streams, delay line, sample clock.

    Made by :meth:`Sensors.reader`; call :meth:`read` once per sample instant, in time order,
    ``dt_c`` apart. The same spec and the same true values give the same sensed values (the
    noise is seeded); :meth:`reset` starts over.

    Parameters
    ----------
    spec : Sensors
        The instrumentation.
    """

    def __init__(self, spec: Sensors) -> None:
        if not isinstance(spec, Sensors):
            raise ValueError(f"spec must be a beamcart.sensors.Sensors, got {type(spec).__name__}")
        self.spec = spec
        self._sigma = np.array([spec.noise_std(s) for s in spec.signals])
        self._step = np.array([spec.quantum_step(s) for s in spec.signals])
        self.reset()

    def reset(self) -> None:
        """Empty the delay line and restart the noise streams and the sample clock."""
        spec = self.spec
        self._rngs = [np.random.default_rng([spec.seed, SIGNALS.index(s)]) for s in spec.signals]
        self._line = np.zeros((spec.delay + 1, len(spec.signals)))
        self._count = 0
        self._t_last: float | None = None

    @property
    def count(self) -> int:
        """Number of samples read since the last reset."""
        return self._count

    @property
    def ready(self) -> bool:
        """True once the output is a genuinely delayed value (``count > delay``)."""
        return self._count > self.spec.delay

    def _true_values(self, truth: Any) -> tuple[np.ndarray, float | None]:
        vals = np.empty(len(self.spec.signals))
        is_map = isinstance(truth, Mapping)
        for i, name in enumerate(self.spec.signals):
            if is_map:
                if name not in truth:
                    raise ValueError(
                        f"the true values have no signal {name!r} (got {sorted(truth)!r})"
                    )
                v = truth[name]
            else:
                if not hasattr(truth, name):
                    raise ValueError(
                        f"a {type(truth).__name__} carries no signal {name!r}; pass the true "
                        "values as a dict {signal: value}"
                    )
                v = getattr(truth, name)
            vals[i] = check_real(f"true value of {name}", v)
        t = truth.get("t") if is_map else getattr(truth, "t", None)
        return vals, (None if t is None else check_real("t", t))

    def read(self, truth: Mapping[str, float] | Any) -> dict[str, float]:
        """Sense one sample: add noise, quantise, delay.

        Parameters
        ----------
        truth : mapping or beamcart.control.Measurement
            True values at the sample instant, by signal name (attributes of a
            ``Measurement``). If it carries a time ``t``, successive calls must be ``dt_c``
            apart (checked to 1e-6 dt_c): the delay counts samples, so they must be uniform.

        Returns
        -------
        dict of str to float
            The sensed value of each signal of :attr:`Sensors.signals`.

        Raises
        ------
        ValueError
            A signal is missing or not finite, or the samples are not ``dt_c`` apart.
        """
        spec = self.spec
        x, t = self._true_values(truth)
        if t is not None:
            if self._t_last is not None and not math.isclose(
                t - self._t_last, spec.dt_c, rel_tol=1e-6, abs_tol=1e-12
            ):
                raise ValueError(
                    f"sample at t = {t:.9g} follows t = {self._t_last:.9g}; the sensors sample "
                    f"every dt_c = {spec.dt_c:g} (call reset() to start a new run)"
                )
            self._t_last = t
        e = np.array([rng.standard_normal() for rng in self._rngs])
        y = x + self._sigma * e
        q = self._step > 0.0
        y[q] = self._step[q] * np.round(y[q] / self._step[q])
        line = self._line
        if self._count == 0:
            line[:] = y  # the delayed output holds the first value until it is genuine
        line[self._count % line.shape[0]] = y
        self._count += 1
        out = line[self._count % line.shape[0]]
        return {name: float(out[i]) for i, name in enumerate(spec.signals)}
