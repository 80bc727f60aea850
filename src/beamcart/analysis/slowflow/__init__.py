"""The slow flow: first-order multiple scales of the tuned system (thesis Appendix A, finished).

Three parts (``docs/slowflow.md`` has the derivation, the checks and their numbers), in the
modules of this package in pipeline order (``docs/architecture.md``):

1. **The engine** (:func:`derive`, SymPy, imported only when called; ``engine``). For
   oscillators ``u_k'' + Omega_k^2 u_k = eps f_k(u, u', u'', forcing)`` with ``Omega_k`` slowly
   varying it derives the modulation equations (:class:`Modulation`).
2. **Beamcart's slow flow.** The engine derives the generic three-mode modulation equations
   once; their term table is stored in ``slowflow_terms.json`` and read at run time without
   SymPy (``table``: :func:`load_table`; :func:`modal_table` re-derives it, a test compares).
   Their coefficients along a traverse come from the modes of the linearisation at rest at every
   cart state (``coefficients``: :func:`modal_coefficients`, :func:`quadratic_forces`).
3. **Use.** :func:`solve` integrates the slow flow along a traverse (``traverse``, with the
   compiled RK4 of ``kernel``; coefficients on the step grid), :class:`SlowFlowResult`
   (``result``) rebuilds tip, p and q from amplitudes and phases and takes
   :func:`beamcart.analysis.metrics.envelope` of them; :func:`fast_objective` is the gain
   design's fast stage. :class:`Triad` (``triad``) is the 2:1 slow flow at a frozen state in
   closed form: invariants, exchange period, phase-locked states and their stability, damped
   decay.

Scaling: the engine treats every right-hand-side term as O(eps), so the slow flow is first order
in the amplitude (the quadratic coupling), the damping, the detuning and the cart speed. It
drops the O(s'^2, s'') changes of the modes except their frequency shift (Phi'' and C Phi'), the
O(a^2) frequency shifts of second order, and the cubic terms of the small-slope model.
``solve(..., damped_rates=True)`` keeps the O(a^2 mu) terms as well (the rates in the quadratic
terms, the jump and initial conditions with each mode's own linear rate: first order in the
damping too); ``docs/slowflow.md`` measures what that and a wider ``band`` remove.

Speed: the modes and coefficients on the coefficient grid, the table's coefficients, the RK4
and the rebuild of the signals are compiled (numba; the RK4 steps without reference counting);
the gain schedule and the modes on the coefficient grid are memoised per controller tuning and
path (:func:`clear_cache`), the velocity gains entering afterwards.

The names below are the package's API (those of the single module ``slowflow.py`` before the
split); the helpers its modules share are public in their modules but not here.
"""

from .coefficients import ModalCoefficients, clear_cache, modal_coefficients, quadratic_forces
from .engine import Modulation, derive
from .result import MODE_NAMES, SIGNALS, SlowFlowResult
from .table import TERMS_FILE, load_table, modal_table
from .traverse import (
    INTEGRATORS,
    MAX_COEF_POINTS,
    MAX_SAMPLES,
    MAX_STEPS,
    fast_objective,
    solve,
)
from .triad import Triad, triad_at_rest

__all__ = [
    "INTEGRATORS",
    "MAX_COEF_POINTS",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "MODE_NAMES",
    "SIGNALS",
    "TERMS_FILE",
    "ModalCoefficients",
    "Modulation",
    "SlowFlowResult",
    "Triad",
    "clear_cache",
    "derive",
    "fast_objective",
    "load_table",
    "modal_coefficients",
    "modal_table",
    "quadratic_forces",
    "solve",
    "triad_at_rest",
]
