"""Response-based tuning: keep the internal resonance from measured signals (issue #12, item 3).

:class:`ResponseTunedController` is a sampled-data controller (:class:`beamcart.control.
SampledController`). It designs from *its own* model of the system (``model=nominal``, the
controller never sees the plant) and corrects that model with the frequency it measures.

Principle (``docs/response_tuning.md``, section 8):

* **Model targets.** From the model's one-mode (or n-mode) tuning, tabulated once along the
  beam, the controller knows at cart position s the targets ``omega_q*(s)``, ``Omega_3(s)`` (so
  ``omega_p* = 2 Omega_3``) and ``Omega_2(s)`` of its model with the cart at rest.
* **The observable.** While the internal resonance acts, the tuned pair (Omega_2, Omega_3) is
  unresolved by the estimator's window and the tip oscillates at the pair's centre
  ``c(s) = (Omega_2 + Omega_3) / 2`` (``docs/response_tuning.md``, section 5). The controller
  compares the estimate ``w_hat`` with its model's ``c`` at the cart position the estimate
  refers to (``s`` sensed ``lag`` ago, :attr:`beamcart.estimate.FrequencyTracker.lag`; the
  tip and s are sensed with the same delay, so no further correction).
* **The correction.** ``r = w_hat / c_model(s(t - lag))``. A beam whose stiffness is ``c`` times
  the model's has every frequency scaled by ``sqrt(c)`` once the springs are scaled too (time
  rescaling of eqs. 3.7-3.9; the cart's speed terms break it by < 2e-5 on Set 2), so the tuned
  plant shows ``sqrt(c) c_model``: ``r = sqrt(c)`` is a fixed point. Near it, a mistuning ``x``
  of the springs moves the observed centre by about ``x / 2`` (half of the pair moves), so the
  map ``r -> w_hat / c_model`` contracts by about 2 per estimator lag; far from it the tip shows
  the beam-like mode, ``sqrt(c)`` times the model's, and ``r`` jumps near ``sqrt(c)`` at once.
* **Targets applied.** ``omega_q = r omega_q*(s)`` and ``omega_p = 2 r Omega_3(s)``: the model's
  ratio ``omega_q* / Omega_3`` (invariant under the stiffness scaling) applied to the estimated
  ``Omega_3 = r Omega_3(s)``. ``K = omega_model^2 - omega^2`` with the model's passive springs.
* **Gate.** ``r`` is updated only from a new, confident fit (``confidence`` >= the threshold)
  while the model says the pair is unresolved, ``sigma(s) * T <= gate`` with ``T = 2 lag +
  dt_c`` the window. Later the tip follows the stronger component (Omega_2), not the centre, and
  ``r`` is held: a stiffness error is a constant, identified while the vibration is large.
* **Safety.** Until the first accepted estimate ``r = 1`` (the model's targets); ``r`` stays
  within the estimator's band factor; every gain moves at most ``gain_rate * dt_c`` per sample
  (no limit at t = 0, which starts on the model's targets); the effective stiffness
  ``omega^2 - K`` (model's passive springs) never falls below ``min_stiffness`` times the
  model's target ``omega*^2(s)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import InitVar, dataclass, field
from typing import Any, ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from ..core.memo import Memo
from ..model.linear import MODELS
from ..model.params import System, check_real
from .controllers import Gains, Measurement
from .estimate import DFTPeak, NotchFilter, SineFit, estimator_from_dict
from .sensors import Sensors
from .tuning import tune

__all__ = [
    "DEFAULT_SENSORS",
    "READABLE_SIGNALS",
    "ModelTargets",
    "ResponseTunedController",
    "model_targets",
]

#: The instrumentation a response-tuned controller reads unless told otherwise: the tip and the
#: cart position, every 0.05, noise-free (the ``[sensors]`` defaults of such a config).
DEFAULT_SENSORS = Sensors(signals=("tip", "s"), dt_c=0.05)
#: Signals the frequency can be estimated from (fields of :class:`beamcart.control.Measurement`).
READABLE_SIGNALS = ("tip", "tip_rate", "under_cart")
#: Points of the model's tuning table along the beam (cubic spline in s).
TABLE_POINTS = 201


@dataclass(frozen=True, eq=False)
class ModelTargets:
    """The model's tuning along the beam, cart at rest: a cubic spline in ``s`` (units of l).

    Attributes
    ----------
    s : numpy.ndarray
        Grid in [0, 1].
    values : numpy.ndarray
        ``(len(s), 3)``: ``omega_q*``, ``Omega_3``, ``Omega_2`` (rad per unit time).
    model : str
        The tuning model (``"one_mode"`` or ``"n_mode"``).
    """

    s: np.ndarray
    values: np.ndarray
    model: str
    spline: Any = field(repr=False)
    _coef: list[list[list[float]]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # per interval: the spline's cubic in (s - s_i), highest power first, per channel
        c = np.asarray(self.spline.c)  # (4, n - 1, 3)
        object.__setattr__(self, "_coef", [c[:, i, :].T.tolist() for i in range(c.shape[1])])

    def __call__(self, s: float) -> tuple[float, float, float]:
        """Return ``(omega_q*, Omega_3, Omega_2)`` at cart position ``s`` (clipped to [0, 1]).

        The spline evaluated by Horner's rule in plain floats (a few microseconds; the
        controller calls it every sample).
        """
        s = min(max(s, 0.0), 1.0)
        n1 = self.s.size - 1
        i = min(int(s * n1), n1 - 1)  # uniform grid on [0, 1]
        x = s - i / n1
        out = []
        for a, b, c, d in self._coef[i]:
            out.append(((a * x + b) * x + c) * x + d)
        return out[0], out[1], out[2]


_TABLES = Memo("response.model_targets", 32)


def model_targets(model: System, tuning: str = "one_mode", n: int = TABLE_POINTS) -> ModelTargets:
    """Tabulate the tuning of ``model`` along the beam (cached per model and tuning).

    Parameters
    ----------
    model : System
        The controller's model (its springs are not used: the targets are outputs).
    tuning : {"one_mode", "n_mode"}
        Tuning model, as :func:`beamcart.tuning.tune`.
    n : int
        Grid points in [0, 1], >= 8.

    Returns
    -------
    ModelTargets
        At the cart at rest (``sdot = sddot = 0``). On Set 2 (cruise speed 1/300, acceleration
        3.3e-5) the speed terms change ``omega_q*`` and ``omega_p*`` by less than 2e-5 relative
        (``tests/test_response.py``); the spline's own error is below 1e-6.
    """
    key = (model.m, model.n_modes, model.formulation, model.stiffness_scale, tuning, n)
    hit = _TABLES.get(key)
    if hit is not None:
        return hit
    if isinstance(n, bool) or not isinstance(n, int) or n < 8:
        raise ValueError(f"n = {n!r} must be an integer >= 8")
    s = np.linspace(0.0, 1.0, n)
    vals = np.empty((n, 3))
    for i, si in enumerate(s):
        tu = tune(model, float(si), 0.0, 0.0, tuning)
        vals[i] = tu.omega_q, tu.omega3, tu.omega2
    table = ModelTargets(s, vals, tuning, CubicSpline(s, vals, axis=0, bc_type="not-a-knot"))
    return _TABLES.put(key, table)


class _RunState:
    """Per-run state of a controller: sensing, estimation, correction, held gains."""

    def __init__(self, ctl: ResponseTunedController) -> None:
        self.reader = ctl.sensors.reader()
        self.tracker = ctl.estimator.tracker(ctl.sensors.dt_c)
        self.s_hist: list[float] = []
        self.ratio = 1.0
        self.accepted = 0
        self.kp: float | None = None
        self.kq: float | None = None
        self.t_last: float | None = None
        self.history: list[tuple[float, float, float, float, float]] = []


@dataclass(frozen=True)
class ResponseTunedController:
    """Internal-resonance gains from the model, corrected by the measured frequency (#12).

    See the module docstring for the method and ``docs/response_tuning.md`` (section 8) for its
    justification and measured performance.

    Parameters
    ----------
    kdp, kdq : float
        Velocity feedback gains (damping) on p and q, as for the internal-resonance
        controller.
    estimator : SineFit, DFTPeak, NotchFilter or mapping
        Frequency estimator (a spec or its config form ``{kind = ..., ...}``); default
        ``SineFit(window=10, hop=5)``: the choice of ``docs/response_tuning.md``, refitted every
        0.25 units of tau.
    sensors : Sensors or mapping
        What the controller reads; must include ``s`` and :attr:`signal`. Its ``dt_c`` is the
        controller's sample period. Default :data:`DEFAULT_SENSORS`. In a config, the
        ``[sensors]`` section (keys missing there take the values of :data:`DEFAULT_SENSORS`).
    model : System
        The controller's model of the system (keyword only; stored as :attr:`nominal`). A config
        binds it to ``[system]``. Without one the controller cannot run.
    tuning : {"one_mode", "n_mode"}
        Tuning model of the targets (the thesis: one mode).
    signal : {"tip", "tip_rate", "under_cart"}
        The sensed signal whose frequency is estimated.
    confidence : float
        Smallest estimator confidence accepted, in (0, 1].
    gate : float
        An estimate updates the correction only while ``sigma(s) * T <= gate`` (rad), with
        ``sigma = Omega_2 - Omega_3`` of the model where the estimate refers to and ``T = 2 lag
        + dt_c`` the estimator's window; in (0, 100].
    band : float
        Search band ``(w / band, w * band)`` around the model's corrected centre ``w``; the
        correction ratio is kept within ``[1 / band, band]``. In (1, 4].
    gain_rate : float
        Largest change of K_p or K_q per unit time (units of 1 / tau^3), > 0.
    min_stiffness : float
        Smallest effective stiffness ``omega^2 - K`` as a fraction of the model's own target
        ``omega*^2(s)`` (``omega_q*^2``, ``(2 Omega_3)^2``), in (0, 1).
    """

    kind: ClassVar[str] = "response_tuned"
    #: a config binds the model to ``[system]`` (:meth:`bind`); ``[sensors]`` is read
    binds_model: ClassVar[bool] = True
    reads_sensors: ClassVar[bool] = True

    kdp: float = 0.0
    kdq: float = 0.0
    estimator: Any = field(default_factory=lambda: SineFit(window=10.0, hop=5))
    sensors: Any = field(default=DEFAULT_SENSORS, metadata={"section": "sensors"})
    tuning: str = "one_mode"
    signal: str = "tip"
    confidence: float = 0.9
    gate: float = 1.5
    band: float = 1.4
    gain_rate: float = 2.0
    min_stiffness: float = 0.25
    nominal: System | None = field(default=None, metadata={"config_key": False})
    model: InitVar[System | None] = None
    _run: _RunState | None = field(
        default=None, init=False, repr=False, compare=False, metadata={"config_key": False}
    )

    def __post_init__(self, model: System | None) -> None:
        set_ = object.__setattr__
        for name in ("kdp", "kdq"):
            set_(self, name, check_real(f"controller.{name}", getattr(self, name), lo=-1e8, hi=1e8))
        if model is not None:
            if not isinstance(model, System):
                raise ValueError(f"controller.model must be a beamcart.System, got {model!r}")
            if self.nominal is not None and self.nominal != model:
                raise ValueError("give controller.model or controller.nominal, not two models")
            set_(self, "nominal", model)
        if self.nominal is not None and not isinstance(self.nominal, System):
            raise ValueError(f"controller.model must be a beamcart.System, got {self.nominal!r}")
        est = self.estimator
        if isinstance(est, Mapping):
            est = estimator_from_dict(est)
        if not isinstance(est, SineFit | DFTPeak | NotchFilter):
            raise ValueError(
                f"controller.estimator must be an estimator spec (SineFit, DFTPeak, "
                f"NotchFilter) or its config form, got {est!r}"
            )
        set_(self, "estimator", est)
        sen = self.sensors
        if isinstance(sen, Mapping):
            sen = Sensors.from_dict({**DEFAULT_SENSORS.to_dict(), **sen})
        if not isinstance(sen, Sensors):
            raise ValueError(f"controller.sensors must be a beamcart Sensors, got {sen!r}")
        if self.signal not in READABLE_SIGNALS:
            raise ValueError(
                f"controller.signal = {self.signal!r} is not one of {', '.join(READABLE_SIGNALS)}"
            )
        for need in ("s", self.signal):
            if need not in sen.signals:
                raise ValueError(
                    f"sensors.signals = {list(sen.signals)!r} must include {need!r} (the "
                    "response-tuned controller reads the cart position and the signal "
                    f"{self.signal!r})"
                )
        set_(self, "sensors", sen)
        if self.tuning not in MODELS:
            raise ValueError(
                f"controller.tuning = {self.tuning!r} is not one of {', '.join(MODELS)}"
            )
        chk = check_real
        set_(self, "confidence", chk("controller.confidence", self.confidence, lo=0.0, hi=1.0))
        if self.confidence == 0.0:
            raise ValueError("controller.confidence = 0 must lie in (0, 1]")
        set_(self, "gate", chk("controller.gate", self.gate, lo=0.0, lo_open=True, hi=100.0))
        set_(self, "band", chk("controller.band", self.band, lo=1.0, lo_open=True, hi=4.0))
        set_(
            self,
            "gain_rate",
            chk("controller.gain_rate", self.gain_rate, lo=0.0, lo_open=True, hi=1e8),
        )
        ms = chk("controller.min_stiffness", self.min_stiffness, lo=0.0, lo_open=True, hi=1.0)
        if ms == 1.0:
            raise ValueError("controller.min_stiffness = 1 must lie in (0, 1)")
        set_(self, "min_stiffness", ms)
        # the estimator must be able to run at the sensors' rate (raises a named error if not)
        self.estimator.tracker(sen.dt_c)

    # ------------------------------------------------------------------ protocol
    @property
    def dt_c(self) -> float:
        """Sample period: the sensors' ``dt_c`` (units of tau)."""
        return float(self.sensors.dt_c)

    def bind(self, model: System) -> ResponseTunedController:
        """Return a copy designing from ``model`` (a config binds ``[system]``).

        Parameters
        ----------
        model : System
            The controller's model.

        Returns
        -------
        ResponseTunedController
        """
        return dataclasses.replace(self, nominal=model)

    def targets(self) -> ModelTargets:
        """Return the model's tuning table (:func:`model_targets`).

        Returns
        -------
        ModelTargets
        """
        return model_targets(self._model(), self.tuning)

    def _model(self) -> System:
        if self.nominal is None:
            raise ValueError(
                "the response-tuned controller has no model: construct it with "
                "model=<the nominal System> (a config binds [system])"
            )
        return self.nominal

    def reset(self) -> None:
        """Forget the run: sensors, estimator, correction and held gains start over."""
        object.__setattr__(self, "_run", _RunState(self))

    @property
    def ratio(self) -> float:
        """Current correction ``r`` of the model's frequencies (1 before any estimate)."""
        return 1.0 if self._run is None else self._run.ratio

    @property
    def accepted(self) -> int:
        """Estimates accepted into the correction so far in this run."""
        return 0 if self._run is None else self._run.accepted

    @property
    def history(self) -> np.ndarray:
        """Per sample of this run: ``t, w_hat (NaN if none), r, K_p, K_q``.

        Returns
        -------
        numpy.ndarray
            Shape ``(samples, 5)``.
        """
        if self._run is None or not self._run.history:
            return np.zeros((0, 5))
        return np.array(self._run.history)

    def update(self, measurement: Measurement) -> Gains:
        """Gains to hold until the next sample, from the sensed signals only.

        Parameters
        ----------
        measurement : Measurement
            The true signals at the sample instant; only :attr:`sensors` are read from it,
            through their noise, quantisation and delay. A sample at ``t < dt_c / 2`` starts a
            new run (:meth:`reset`).

        Returns
        -------
        Gains
        """
        dt = self.dt_c
        if self._run is None or measurement.t < 0.5 * dt:
            self.reset()
        st = self._run
        assert st is not None
        model = self._model()
        table = self.targets()
        y = st.reader.read(measurement)
        s = min(max(y["s"], 0.0), 1.0)
        st.s_hist.append(s)
        wq_s, w3_s, w2_s = table(s)
        centre = 0.5 * (w2_s + w3_s)
        trk = st.tracker
        window = 2.0 * trk.lag + dt
        w_hat = None
        if (w2_s - w3_s) * window > self.gate:
            # the model's pair is resolved here: an estimate would not be used, and the
            # window restarts if the pair closes again (saves the fits of a long traverse)
            if trk.count:
                trk.reset()
        else:
            if self._fit_due(trk):
                w = st.ratio * centre
                trk.set_band(w / self.band, min(w * self.band, 0.999 * math.pi / dt))
            before = trk.count
            w_hat = trk.update(y[self.signal])
        if (
            w_hat is not None
            and self._new_estimate(before, trk)
            and trk.confidence >= self.confidence
        ):
            lag_samples = trk.lag / dt
            s_ref = self._s_at(st.s_hist, lag_samples)
            _, w3_r, w2_r = table(s_ref)
            if (w2_r - w3_r) * (2.0 * trk.lag + dt) <= self.gate:
                r = w_hat / (0.5 * (w2_r + w3_r))
                st.ratio = min(max(r, 1.0 / self.band), self.band)
                st.accepted += 1
        wq_t, wp_t = st.ratio * wq_s, 2.0 * st.ratio * w3_s
        wq2, wp2 = model.omega_q**2, model.omega_p**2
        kp_t = wp2 - wp_t * wp_t
        kq_t = wq2 - wq_t * wq_t
        if st.kp is None or st.kq is None:
            kp, kq = kp_t, kq_t  # the first sample starts on the targets
        else:
            step = self.gain_rate * dt
            kp = st.kp + min(max(kp_t - st.kp, -step), step)
            kq = st.kq + min(max(kq_t - st.kq, -step), step)
        # floor of the effective stiffness: a fraction of the model's own target (r = 1)
        kp = min(kp, wp2 - self.min_stiffness * (2.0 * w3_s) ** 2)
        kq = min(kq, wq2 - self.min_stiffness * wq_s**2)
        st.kp, st.kq = kp, kq
        st.history.append((measurement.t, math.nan if w_hat is None else w_hat, st.ratio, kp, kq))
        return Gains(kp=kp, kq=kq, kdp=self.kdp, kdq=self.kdq)

    def _fit_due(self, trk: Any) -> bool:
        """Whether the tracker's next update fits (then its band must be current)."""
        n = getattr(trk, "n_window", None)
        if n is None:
            return True
        hop = int(getattr(self.estimator, "hop", 1))
        c = trk.count + 1
        return bool(c >= n and (c - n) % hop == 0)

    def _new_estimate(self, before: int, trk: Any) -> bool:
        """Whether the tracker's last update produced a new estimate (not a held one)."""
        hop = int(getattr(self.estimator, "hop", 1))
        n = getattr(trk, "n_window", None)
        if n is None:
            return True
        return bool(trk.count >= n and (trk.count - n) % hop == 0 and trk.count > before)

    @staticmethod
    def _s_at(hist: list[float], lag_samples: float) -> float:
        """Sensed s ``lag_samples`` samples before the newest (linear between samples)."""
        x = len(hist) - 1 - lag_samples
        if x <= 0:
            return hist[0]
        i = math.floor(x)
        f = x - i
        if i + 1 >= len(hist):
            return hist[-1]
        return (1.0 - f) * hist[i] + f * hist[i + 1]

    def to_dict(self) -> dict[str, Any]:
        """Config form: ``kind``, the fields, ``estimator`` and ``sensors`` as tables, ``model``.

        Returns
        -------
        dict
            JSON-able; ``model`` only when bound. A config writes ``sensors`` as its own
            ``[sensors]`` section and leaves ``model`` to ``[system]``.
        """
        out: dict[str, Any] = {"kind": self.kind}
        for f in dataclasses.fields(self):
            if not f.metadata.get("config_key", True):
                continue
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if hasattr(v, "to_dict") else v
        if self.nominal is not None:
            out["model"] = self.nominal.to_dict()
        return out
