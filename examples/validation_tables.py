"""Numbers quoted in docs/validation.md (exact references, tuning cost, detuning margins).

Run:  .venv/bin/python examples/validation_tables.py
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

import beamcart as bc
from beamcart.linear import frequencies
from beamcart.metrics import envelope_at, settling_time
from beamcart.references import (
    exact_point_mass_frequencies,
    exact_tip_spring_mass_frequencies,
    galerkin_point_mass_frequencies,
)
from beamcart.tuning import tune


def convergence() -> None:
    print("## Rigid point mass: first frequency, Galerkin (n modes) vs exact, relative error")
    print("| m | s | exact omega_1 | n=1 | n=2 | n=4 | n=8 | n=12 |")
    print("|---|---|---|---|---|---|---|---|")
    for m, s in itertools.product((0.1, 0.5, 1.0, 2.0), (0.5, 1.0)):
        ex = exact_point_mass_frequencies(m, s, 1)[0]
        errs = [(galerkin_point_mass_frequencies(m, s, n)[0] - ex) / ex for n in (1, 2, 4, 8, 12)]
        print(f"| {m:g} | {s:g} | {ex:.8f} | " + " | ".join(f"{e:.2e}" for e in errs) + " |")
    print("\n## Rigid point mass: second frequency, relative error")
    print("| m | s | exact omega_2 | n=2 | n=4 | n=8 | n=12 |")
    print("|---|---|---|---|---|---|---|")
    for m, s in itertools.product((0.1, 1.0), (0.5, 1.0)):
        ex = exact_point_mass_frequencies(m, s, 2)[1]
        errs = [(galerkin_point_mass_frequencies(m, s, n)[1] - ex) / ex for n in (2, 4, 8, 12)]
        print(f"| {m:g} | {s:g} | {ex:.8f} | " + " | ".join(f"{e:.2e}" for e in errs) + " |")
    print("\n## Spring-mass at the tip (m = 1, omega_q = 2): n-mode model vs exact")
    ex = exact_tip_spring_mass_frequencies(1.0, 2.0, 3)
    print(f"exact: {', '.join(f'{w:.8f}' for w in ex)}")
    for n in (2, 4, 8, 12):
        f = frequencies(bc.System(m=1.0, omega_q=2.0, omega_p=80.0, n_modes=n), 1.0)
        w = np.sort(f.omega[np.abs(f.omega - 80) > 1e-9])[:3]
        errs = ", ".join(f"{(a - b) / b:.2e}" for a, b in zip(w, ex, strict=False))
        print(f"n = {n:2d}: {errs}")


def tuning_cost() -> None:
    print("\n## One-mode tuning evaluated in the 4-mode model (m = 1, cruise speed 1/300)")
    print(
        "| s | omega_q* 1-mode | omega_q* 4-mode | sigma(1-mode tuning, 4-mode model) | "
        "sigma_min 4-mode | |omega_p - 2 Omega_3| / omega_p in 4-mode |"
    )
    print("|---|---|---|---|---|---|")
    sysm = bc.System(m=1.0, n_modes=4)
    for s in (0.2, 0.4, 0.6, 0.8, 1.0):
        one = tune(sysm, s, 1 / 300, 0.0, "one_mode")
        four = tune(sysm, s, 1 / 300, 0.0, "n_mode")
        f = frequencies(
            dataclasses.replace(sysm, omega_q=one.omega_q, omega_p=one.omega_p), s, 1 / 300
        )
        mis = abs(one.omega_p - 2 * f.omega3) / one.omega_p
        print(
            f"| {s:g} | {one.omega_q:.6f} | {four.omega_q:.6f} | {f.sigma:.6f} | "
            f"{four.sigma:.6f} | {mis:.2e} |"
        )
    print("\n## Simulated cost: set 2 tuned on one mode vs on four modes")
    for tuning in ("one_mode", "n_mode"):
        r = bc.simulate(
            bc.System(m=1.0),
            bc.Trapezoid(),
            bc.Initial(),
            controller=bc.InternalResonanceController(0.3, 0.3, tuning=tuning),
        )
        env = envelope_at(r.t, r.tip, [100.0, 200.0])
        print(
            f"{tuning:9s}: tip envelope t=100 {env['100']:.3e}, t=200 {env['200']:.3e}, "
            f"settling (5 %) {settling_time(r.t, r.tip)}"
        )


def detuned_choice() -> None:
    print("\n## Choosing the detuned springs: max |q|, max |p| over the traverse (set 1 initial)")
    print("| omega_p | omega_q | max abs q | max abs p |")
    print("|---|---|---|---|")
    rows = []
    for wp in (6, 9, 12, 15, 18, 24):
        for wq in (6, 8, 10, 12, 16, 20):
            r = bc.simulate(
                bc.System(m=1.0, omega_p=wp, omega_q=wq),
                bc.Trapezoid(),
                bc.Initial(),
                sample_dt=0.05,
            )
            rows.append((float(np.max(np.abs(r.q))), float(np.max(np.abs(r.p))), wp, wq))
    rows.sort(key=lambda x: x[0] * x[1])
    for q, p, wp, wq in rows[:5] + [x for x in rows if (x[2], x[3]) == (12, 8)]:
        print(f"| {wp} | {wq} | {q:.2e} | {p:.2e} |")


def detuning_margins(wp: float = 24.0, wq: float = 20.0) -> None:
    print(f"\n## Detuned case omega_p = {wp:g}, omega_q = {wq:g} (m = 1, 4 modes) along the path")
    sysm = bc.System(m=1.0, omega_p=wp, omega_q=wq)
    motion = bc.Trapezoid()
    worst = {
        "1:2 (Omega_1 vs 2 Omega_k)": np.inf,
        "1:1 (q mode vs beam 1)": np.inf,
        "combination Omega_1 = Omega_j +- Omega_k": np.inf,
    }
    for t in np.linspace(0, 400, 81):
        s, sd, sdd = motion(t)
        f = frequencies(sysm, s, sd, sdd)
        # the three lowest non-p modes (the higher beam modes carry almost no energy)
        others = np.sort([w for w in f.omega if abs(w - f.omega1) > 1e-9])[:3]
        w1 = f.omega1
        worst["1:2 (Omega_1 vs 2 Omega_k)"] = min(
            worst["1:2 (Omega_1 vs 2 Omega_k)"], float(np.min(np.abs(w1 - 2 * others)) / w1)
        )
        worst["1:1 (q mode vs beam 1)"] = min(
            worst["1:1 (q mode vs beam 1)"], (f.omega2 - f.omega3) / f.omega2
        )
        combos = [abs(w1 - (a + b)) for a, b in itertools.combinations(others, 2)]
        combos += [abs(w1 - abs(a - b)) for a, b in itertools.combinations(others, 2)]
        worst["combination Omega_1 = Omega_j +- Omega_k"] = min(
            worst["combination Omega_1 = Omega_j +- Omega_k"], min(combos) / w1
        )
    for k, v in worst.items():
        print(f"closest relative distance, {k}: {v:.3f}")
    tuned = [tune(sysm, *motion(t)) for t in np.linspace(0, 400, 41)]
    wq = [x.omega_q for x in tuned]
    wp = [x.omega_p for x in tuned]
    print(
        f"tuning curve ranges: omega_q* in [{min(wq):.3f}, {max(wq):.3f}], "
        f"omega_p* in [{min(wp):.3f}, {max(wp):.3f}]"
    )


def adiabatic() -> None:
    print("\n## Non-resonant case: energy vs the adiabatic invariant E / omega")
    sysm = bc.System(m=1.0, omega_p=24.0, omega_q=20.0)
    r = bc.simulate(sysm, bc.Trapezoid(), bc.Initial())
    w_start = frequencies(sysm, 0.0).omega3
    w_end = frequencies(sysm, 1.0).omega3
    print(
        f"E(400)/E(0) = {r.energy[-1] / r.energy[0]:.4f}; beam-mode frequency ratio "
        f"omega(s=1)/omega(s=0) = {w_end / w_start:.4f} ({w_end:.4f} / {w_start:.4f})"
    )


if __name__ == "__main__":
    convergence()
    tuning_cost()
    detuned_choice()
    detuning_margins(12.0, 8.0)
    detuning_margins()
    adiabatic()
