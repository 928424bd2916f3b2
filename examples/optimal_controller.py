"""Optimal controller for a loop file
==================================

Optimal controller for a loop file: every backend side by side, then the loop it gives.

A design script: read a loop file (TOML), maximise its objective (PI with penalties and
budgets, Eq. 16, 28, 32, 36) over the controller C with each installed backend, and look at
the winning closed loop with pictl.analyze. cvxpy returns a certified global optimum where
its convex route applies (one-step PI with a state-power term or budget); CasADi + IPOPT
returns the best of several local optima for any objective.

Run:  python examples/optimal_controller.py [examples/loops/underactuated.toml]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import pictl
import solvers
from pictl.loopfile import load_loop

HERE = Path(sys.argv[0]).resolve().parent  # the script's directory (also where sphinx-gallery runs it)


def main(path: Path) -> None:
    spec = load_loop(path)
    loop, K = spec.loop, spec.objective
    if K is None:
        raise SystemExit(f"{path} has no [objective]")
    print(f"file: {path.name} ({spec.title}); n = {loop.n}, m = {loop.m}")
    print(f"objective: {K!r}" + "".join(f", {b!r}" for b in spec.budgets))

    results = {}
    for backend, ok in solvers.available().items():
        if not ok or backend == "bnb":  # bnb branches over a parameterisation on a box, not over the full C
            continue
        opts = {"starts": 4, "seed": 0} if backend == "casadi" else {}
        r = solvers.maximize(loop, K, backend, constraints=spec.budgets, **opts)
        results[backend] = r
        bound = "-" if r.bound is None else f"{r.bound:.6f}"
        value = "-" if r.value is None else f"{r.value:.6f}"
        print(f"{backend}: status = {r.status.value}, value = {value}, bound = {bound}")

    # the highest value; on a tie prefer the certified (cvxpy "optimal") answer
    best = max((r for r in results.values() if r.ok), key=lambda r: (round(r.value, 8), r.status.value == "optimal"))
    a = pictl.analyze(loop, best.C, spec.tau)
    print(f"best: {best.backend}, value = {best.value:.6f}")
    print(f"closed loop: PI = {a.pi:.6f} nats, stability margin = {a.stability_margin:.6f}, "
          f"Tr Sigma = {np.trace(a.Sigma):.6f}")
    print("C* =")
    print(np.array2string(best.C, precision=4, suppress_small=True))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "loops" / "underactuated.toml")
