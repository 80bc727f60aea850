"""Compile every kernel a session may use, once, into the compiled-code cache.

``make demo`` and the test suite call :func:`warm` before anything else, so that the first real
command of a new shell, and each of the test suite's worker processes, load the compiled code
instead of compiling it (issue #22: two pytest workers used to compile the same kernels side by
side, and the first ``beamcart run`` after ``make demo`` compiled what the demo had not used).
Each case is a tiny run (a fraction of a time unit, two modes): numba compiles per argument
types, not per size, so a short run compiles exactly what a long one does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..analysis import slowflow
from ..control.controllers import ConstantGains, Gains, InternalResonanceController
from ..model.motion import Stationary, Trapezoid
from ..model.params import Initial, System
from ..solvers.batch import simulate_many
from ..solvers.simulate import simulate

__all__ = ["CASES", "WarmReport", "warm"]


class _HoldGains:
    """A sampled-data controller that holds zero gains (compiles the sampled loop)."""

    kind = "warm_hold"
    kdp = 0.0
    kdq = 0.0
    dt_c = 0.05

    def update(self, m: Any) -> Gains:
        return Gains()

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind}


def _run(system: System, **kw: Any) -> None:
    simulate(system, Stationary(1.0), Initial(tip=1e-3), t_end=0.1, **kw)


#: What is compiled, by name: every formulation family, the loads, scheduled and sampled
#: control, the lockstep batch and the slow flow.
CASES: dict[str, Callable[[], Any]] = {
    "small slope (lagrangian, thesis), spring-mass": lambda: _run(
        System(n_modes=2), controller=InternalResonanceController(kdp=0.1, kdq=0.1)
    ),
    "large amplitude": lambda: _run(System(n_modes=2, formulation="large_amplitude")),
    "rigid mass load": lambda: _run(System(n_modes=2, load="rigid_mass")),
    "force load": lambda: _run(System(n_modes=2, load="force")),
    "sampled-data control": lambda: _run(System(n_modes=2), controller=_HoldGains()),
    "batch (simulate_many)": lambda: simulate_many(
        [
            {"system": System(n_modes=2), "motion": Stationary(1.0), "t_end": 0.1},
            {"system": System(n_modes=2), "motion": Stationary(1.0), "t_end": 0.2},
        ]
    ),
    "slow flow": lambda: slowflow.solve(
        System(), Trapezoid(), Initial(tip=1e-3), ConstantGains(), 2.0
    ),
}


@dataclass
class WarmReport:
    """What :func:`warm` did: seconds per case (compile or load, and the tiny run)."""

    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def total(self) -> float:
        """Seconds in all."""
        return sum(self.seconds.values())


def warm(progress: Callable[[str, float], None] | None = None) -> WarmReport:
    """Compile (or load) every kernel of :data:`CASES` into the compiled-code cache.

    Parameters
    ----------
    progress : callable, optional
        Called with ``(case name, seconds)`` after each case.

    Returns
    -------
    WarmReport
        Seconds per case: about 1 s in all when the cache is warm, the cold compile otherwise.
    """
    report = WarmReport()
    for name, case in CASES.items():
        t0 = time.perf_counter()
        case()
        report.seconds[name] = time.perf_counter() - t0
        if progress is not None:
            progress(name, report.seconds[name])
    return report
