"""Energy drift of the two formulations with the cart at rest (numbers quoted in docs/model.md).

Run:  .venv/bin/python examples/energy_drift.py
"""

import numpy as np

import beamcart as bc


def main() -> None:
    print(f"{'formulation':12s} {'n':>3s} {'tip':>6s} {'s':>4s} {'steps':>7s} {'max |dE|/E0':>12s}")
    for form in ("lagrangian", "thesis"):
        for n, tip, s in ((4, 0.1, 0.8), (4, 0.25, 0.8), (8, 0.1, 0.5), (1, 0.1, 1.0)):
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
            drift = np.max(np.abs(r.energy - r.energy[0])) / r.energy[0]
            print(f"{form:12s} {n:3d} {tip:6.2f} {s:4.1f} {r.stats.steps:7d} {drift:12.3e}")


if __name__ == "__main__":
    main()
