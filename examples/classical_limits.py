"""Classical absorber limits of the beam model: the numbers quoted in docs/design.md.

Run:  .venv/bin/python examples/classical_limits.py            # print the tables
      .venv/bin/python examples/classical_limits.py --write    # rewrite them in docs/design.md

``tests/test_design_doc.py`` regenerates the tables (~6 s) and fails when the page differs.

One beam mode, the cart at rest at the tip, tip force -> tip deflection: the q-mass is a tuned
mass damper with mu = 4 m, omega_1 = k_1^2, f = omega_q / k_1^2, zeta = K_dq / (2 omega_q).
``beamcart.design.minimize`` (11 x 11 grid, then bounded Nelder-Mead with xatol 1e-10,
fatol 1e-14) is run on (i) the H-infinity norm of the tip receptance and (ii) minus the smallest
modal damping ratio; the results are compared with the closed forms of beamcart.references.
The same cases are asserted in tests/test_design_classical.py.
"""

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

import beamcart as bc
from beamcart.analysis.design import minimize
from beamcart.analysis.references import (
    den_hartog_fixed_points,
    den_hartog_tuning,
    hinf_optimum,
    max_damping_tuning,
)
from beamcart.model.linear import frequency_response, state_space

sys.path.insert(0, str(Path(__file__).resolve().parent))
import docblocks  # the scripts next to this one

K1 = float(bc.cantilever(1).k[0])
W1 = K1**2
PHI1 = float(bc.cantilever(1).values(1.0)[0])
STATIC = PHI1**2 / K1**4
GRID = np.linspace(0.5 * W1, 1.6 * W1, 81)
MUS = (0.05, 0.1, 0.2)
OPTIONS = {"grid": 11, "local": "nelder-mead", "xatol": 1e-10, "fatol": 1e-14}


def plant(mu: float, omega_q: float) -> bc.System:
    return bc.System(m=mu / PHI1**2, omega_p=40.0, omega_q=omega_q, n_modes=1)


def hinf(mu: float, x: dict[str, float]) -> float:
    fr = frequency_response(plant(mu, x["omega_q"]), GRID, s=1.0, kdq=x["kdq"])
    return fr.peak()[1] / STATIC


def min_damping(mu: float, x: dict[str, float]) -> float:
    A = np.asarray(state_space(plant(mu, x["omega_q"]), 1.0, kdq=x["kdq"]).A)
    A = np.delete(np.delete(A, [0, 3], axis=0), [0, 3], axis=1)  # p decouples at rest
    lam = np.linalg.eigvals(A)
    return float(np.min(-lam.real / np.abs(lam)))


def rel(a: float, b: float) -> str:
    return f"{abs(a / b - 1):.1e}"


def _bound(err: float) -> str:
    """An error as the next power of ten above it: the digits below are optimiser noise."""
    return f"< 1e{math.floor(math.log10(err)) + 1:d}" if err > 0 else "0"


def block_hinf() -> str:
    lines = [
        "| mu | f exact | f found | zeta exact | zeta found | peak exact | peak found "
        "| max rel. error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for mu in MUS:
        f, z, pk = hinf_optimum(mu)
        res = minimize(lambda x, mu=mu: hinf(mu, x),
                       bounds={"omega_q": (0.7 * W1, 1.1 * W1), "kdq": (0.05, 2.5)},
                       **OPTIONS)  # fmt: skip
        ff, zf = res.x["omega_q"] / W1, res.x["kdq"] / (2 * res.x["omega_q"])
        err = max(abs(ff / f - 1), abs(zf / z - 1), abs(res.fun / pk - 1))
        lines.append(
            f"| {mu} | {f:.8f} | {ff:.8f} | {z:.8f} | {zf:.8f} | {pk:.8f} | {res.fun:.8f} "
            f"| {_bound(err)} |"
        )
    return "\n".join(lines)


def block_damping() -> str:
    lines = [
        "| mu | f exact | f found | zeta exact | zeta found | xi exact | xi found "
        "| max rel. error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for mu in MUS:
        f, z, xi = max_damping_tuning(mu)
        res = minimize(lambda x, mu=mu: -min_damping(mu, x),
                       bounds={"omega_q": (0.7 * W1, 1.1 * W1), "kdq": (0.05, 4.0)},
                       **OPTIONS)  # fmt: skip
        ff, zf = res.x["omega_q"] / W1, res.x["kdq"] / (2 * res.x["omega_q"])
        err = max(abs(ff / f - 1), abs(zf / z - 1), abs(-res.fun / xi - 1))
        lines.append(
            f"| {mu} | {f:.8f} | {ff:.8f} | {z:.8f} | {zf:.8f} | {xi:.8f} | {-res.fun:.8f} "
            f"| {_bound(err)} |"
        )
    return "\n".join(lines)


def block_den_hartog() -> str:
    lines = [
        "| mu | sqrt(1 + 2/mu) | max rel. deviation at P and Q | H-inf of Den Hartog design "
        "| exact H-inf optimum |",
        "|---|---|---|---|---|",
    ]
    for mu in MUS:
        f, zdh = den_hartog_tuning(mu)
        gp, gq = den_hartog_fixed_points(mu, f)
        h0 = math.sqrt(1 + 2 / mu)
        dev = 0.0
        for z in (0.02, 0.1, zdh, 0.3, 1.0):
            fr = frequency_response(plant(mu, f * W1), [gp * W1, gq * W1], s=1.0,
                                    kdq=2 * z * f * W1)  # fmt: skip
            dev = max(dev, float(np.max(np.abs(np.abs(fr.response) / STATIC / h0 - 1))))
        dh = hinf(mu, {"omega_q": f * W1, "kdq": 2 * zdh * f * W1})
        # rounding level: quoted as a bound (1e-13), not as a measured number
        assert dev < 1e-13, dev
        lines.append(f"| {mu} | {h0:.8f} | < 1e-13 | {dh:.6f} | {hinf_optimum(mu)[2]:.6f} |")
    return "\n".join(lines)


BLOCKS = {
    "classical_hinf": block_hinf,
    "classical_damping": block_damping,
    "classical_den_hartog": block_den_hartog,
}
DOC = Path(__file__).resolve().parents[1] / "docs" / "design.md"


def doc_block(name: str) -> str:
    """The body of block ``name`` of the page."""
    return docblocks.read_block(DOC, name)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite the blocks of docs/design.md")
    args = ap.parse_args(argv)
    for name, make in BLOCKS.items():
        t0 = time.perf_counter()
        body = make()
        if args.write:
            docblocks.write_block(DOC, name, body)
        else:
            print(f"<!-- {name} ({time.perf_counter() - t0:.1f} s) -->\n{body}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
