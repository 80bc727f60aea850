"""Energy drift of the two formulations with the cart at rest (numbers quoted in docs/model.md).

Run:  .venv/bin/python examples/energy_drift.py

``examples/validation_tables.py`` quotes the same runs in docs/validation.md (``drift_runs``).
"""

from collections.abc import Iterator

import numpy as np

import beamcart as bc

#: (n_modes, initial tip deflection, cart position) of each case, for both formulations
CASES = ((4, 0.1, 0.8), (4, 0.25, 0.8), (8, 0.1, 0.5), (1, 0.1, 1.0))


def drift_runs() -> Iterator[tuple[str, int, float, float, int, float]]:
    """Yield ``(formulation, n, tip, s, steps, max |E - E0| / E0)`` over 100 time units."""
    for form in ("lagrangian", "thesis"):
        for n, tip, s in CASES:
            system = bc.System(m=1.0, omega_p=3.0, omega_q=1.7, n_modes=n, formulation=form)
            r = bc.simulate(
                system,
                bc.Stationary(s),
                bc.Initial(tip=tip, p=0.02, q=0.05),
                t_end=100,
                rtol=1e-12,
                atol=1e-15,
                sample_dt=0.05,
            )
            drift = float(np.max(np.abs(r.energy - r.energy[0])) / r.energy[0])
            yield form, n, tip, s, r.stats.steps, drift


def main() -> None:
    print(f"{'formulation':12s} {'n':>3s} {'tip':>6s} {'s':>4s} {'steps':>7s} {'max |dE|/E0':>12s}")
    for form, n, tip, s, steps, drift in drift_runs():
        print(f"{form:12s} {n:3d} {tip:6.2f} {s:4.1f} {steps:7d} {drift:12.3e}")


if __name__ == "__main__":
    main()
