"""How to integrate: :class:`SolverOptions`, and what the compiled loop is given and returns.

:class:`SolverOptions` is the one definition of every solver setting and its default (the
``[solver]`` keys of a config are its fields). :func:`loop_options` turns it into the scalars of
one compiled run (:class:`LoopOptions`), with the run's guards :data:`Y_LIMIT` (divergence) and
:data:`H_FLOOR_REL` (the smallest step); :class:`LoopWork` is the loop's scratch space, and the
``RUN_*`` codes are what :func:`beamcart.solvers.loop.rk_run` returns. The SciPy backend applies
the same guards between its steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import numpy as np

from ..model.params import check_real
from .tableaux import METHODS, TABLEAUX, LoopTableau

__all__ = [
    "BACKENDS",
    "H_FLOOR_REL",
    "MAX_STEPS",
    "RUN_DIVERGED",
    "RUN_DONE",
    "RUN_MAX_STEPS",
    "RUN_NONFINITE",
    "RUN_PAUSED",
    "RUN_SINGULAR",
    "RUN_STEP_TOO_SMALL",
    "SEPARATION_ACTIONS",
    "Y_LIMIT",
    "LoopOptions",
    "LoopWork",
    "SolverOptions",
    "loop_options",
]

#: ``"fast"``: the compiled loop (:func:`~beamcart.solvers.loop.rk_run`); ``"scipy"``: SciPy's
#: own stepper, the reference.
BACKENDS = ("fast", "scipy")

#: default step budget of one run
MAX_STEPS = 10_000_000
#: Names accepted for :attr:`SolverOptions.on_separation`.
SEPARATION_ACTIONS = ("ignore", "warn", "stop")


@dataclass(frozen=True, kw_only=True)
class SolverOptions:
    """How to integrate: the one definition of every solver setting and its default.

    Parameters
    ----------
    method : {"DOP853", "RKF45", "RK45"}
        Embedded Runge-Kutta pair (:data:`TABLEAUX`).
    backend : {"fast", "scipy"}
        Compiled loop or SciPy's stepper (the reference).
    rtol, atol : float
        Relative and absolute local error tolerances (SciPy's meaning).
    sample_dt : float
        Spacing of the output samples (dense output; steps are chosen adaptively).
    max_step : float
        Largest step allowed (default: unbounded).
    max_steps : int
        Step budget of one run; it stops, incomplete and with a message, when spent.
    t_end : float or None
        Final time; None: the end of the motion profile (100 for a cart at rest).
    on_separation : {"ignore", "warn", "stop"}
        What a run does when the contact force between the load and the beam changes sign
        (the load would lift off; ``Result.separations``): nothing (default), warn
        (``RuntimeWarning``), or stop there: the fast backend stops integrating within 1/200
        of the run after the crossing, and the result ends at the first sample past it,
        marked incomplete with the crossing time (interpolated) as its message.
        Left out of :meth:`to_dict` at its default (hashes unchanged).
    """

    method: str = "DOP853"
    backend: str = "fast"
    rtol: float = 1e-8
    atol: float = 1e-11
    sample_dt: float = 0.01
    max_step: float = math.inf
    max_steps: int = MAX_STEPS
    t_end: float | None = None
    on_separation: str = field(default="ignore", metadata={"omit_default": True})

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.on_separation not in SEPARATION_ACTIONS:
            raise ValueError(
                f"on_separation = {self.on_separation!r} is not one of "
                f"{', '.join(map(repr, SEPARATION_ACTIONS))}"
            )
        if self.method not in TABLEAUX:
            raise ValueError(f"method = {self.method!r} is not one of {', '.join(METHODS)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r} is not one of {', '.join(BACKENDS)}")
        set_(self, "rtol", check_real("rtol", self.rtol, lo=1e-14, hi=0.1))
        set_(self, "atol", check_real("atol", self.atol, lo=1e-300, hi=1.0))
        set_(self, "sample_dt", check_real("sample_dt", self.sample_dt, lo=0.0, lo_open=True))
        ms = self.max_step
        if not (isinstance(ms, int | float) and not isinstance(ms, bool) and math.isinf(ms)):
            set_(self, "max_step", check_real("max_step", ms, lo=0.0, lo_open=True))
        elif ms < 0:
            raise ValueError("max_step must be > 0")
        n = self.max_steps
        if isinstance(n, np.integer):
            n = int(n)
            set_(self, "max_steps", n)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 10**12:
            raise ValueError(f"max_steps = {n!r} must be a positive integer (at most 1e12)")
        if self.t_end is not None:
            set_(self, "t_end", check_real("t_end", self.t_end, lo=0.0, lo_open=True, hi=1e7))

    def to_dict(self) -> dict[str, Any]:
        """Config form (``[solver]``): every field, except an unset ``t_end``/``max_step``.

        Returns
        -------
        dict
        """
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        if d["t_end"] is None:
            del d["t_end"]
        if math.isinf(d["max_step"]):
            del d["max_step"]
        if d["on_separation"] == "ignore":
            del d["on_separation"]
        return d


# ------------------------------------------------------------------ what the compiled loop reads

#: a state component beyond this (1000 beam lengths, or rates to match) means divergence
Y_LIMIT = 1e3
#: smallest step allowed, relative to t_end (SciPy's own floor is 10 ulp of t)
H_FLOOR_REL = 1e-13

# result codes of rk_run
RUN_PAUSED = 0  # passed t_pause; call again to continue
RUN_DONE = 1
RUN_STEP_TOO_SMALL = -1
RUN_NONFINITE = -2
RUN_SINGULAR = -3
RUN_DIVERGED = -4
RUN_MAX_STEPS = -5


class LoopOptions(NamedTuple):
    """Scalars of one compiled run.

    Attributes
    ----------
    rtol, atol, max_step : float
        As :class:`SolverOptions`.
    h_floor : float
        Smallest step allowed besides SciPy's 10 ulp of t.
    y_limit : float
        A state component beyond this stops the run as diverged.
    max_steps : int
        Step budget.
    """

    rtol: float
    atol: float
    max_step: float
    h_floor: float
    y_limit: float
    max_steps: int


class LoopWork(NamedTuple):
    """Scratch arrays of the compiled loop for a state of size ``n`` and ``S`` stages.

    Attributes
    ----------
    K : numpy.ndarray
        Stage derivatives ``(S, n)``.
    ytmp, ynew, fnew, scale, acc : numpy.ndarray
        ``(n,)`` each.
    Q : numpy.ndarray
        Dense-output coefficients of the current step ``(degree, n)``.
    """

    K: np.ndarray
    ytmp: np.ndarray
    ynew: np.ndarray
    fnew: np.ndarray
    scale: np.ndarray
    Q: np.ndarray
    acc: np.ndarray

    @classmethod
    def for_tableau(cls, tab: LoopTableau, n: int) -> LoopWork:
        """Allocate for ``tab`` and a state of size ``n``.

        Parameters
        ----------
        tab : LoopTableau
            The method.
        n : int
            State size.

        Returns
        -------
        LoopWork
        """
        return cls(
            K=np.zeros((tab.A.shape[0], n)),
            ytmp=np.zeros(n),
            ynew=np.zeros(n),
            fnew=np.zeros(n),
            scale=np.zeros(n),
            Q=np.zeros((tab.P.shape[1], n)),
            acc=np.zeros(n),
        )


def loop_options(options: SolverOptions, t_end: float) -> LoopOptions:
    """Return the compiled loop's settings for a run to ``t_end``.

    Parameters
    ----------
    options : SolverOptions
        Tolerances, largest step and step budget.
    t_end : float
        End of the run (the step floor is ``H_FLOOR_REL * t_end``).

    Returns
    -------
    LoopOptions
    """
    return LoopOptions(
        rtol=options.rtol,
        atol=options.atol,
        max_step=options.max_step,
        h_floor=H_FLOOR_REL * t_end,
        y_limit=Y_LIMIT,
        max_steps=options.max_steps,
    )
