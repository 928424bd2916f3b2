"""A budget sweep: the PI a state-power budget buys
================================================

A budget sweep: how much predictive information does a state-power budget buy?

One call of ``solvers.tradeoff`` per loop maximises PI (Eq. 16) subject to ``Tr Sigma <= P``
(Eq. 13) for a range of budgets P, each point a certified global optimum (the convex route):

- the under-actuated loop of pictl.learning (n = 3, m = 1, D = I), with automatic budgets from
  just above its least feasible state power (the minimum-variance controller) to 10 times it;
- a fully actuated loop (V = I, the same noise D = sigma^2 I) on the same budgets, where the
  optimum is known in closed form: Sigma* = (P / n) I and PI* = (n/2) ln(P / (n sigma^2)).
  Its feasible covariances contain the under-actuated ones, so its curve is never lower.

Writes parameter_sweep.png with both curves when given an output directory.

Run:  python examples/parameter_sweep.py [OUTDIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import pictl
import solvers


def main(out: Path | None) -> None:
    sigma2 = 1.0
    under = pictl.paper.under_actuated_loop()
    T = np.array([[0.3, 0.1, 0.0], [0.0, 0.2, 0.1], [0.1, 0.0, 0.1]])
    full = pictl.LinearLoop(T, np.eye(3), sigma2 * np.eye(3))
    cu = solvers.tradeoff(under, pictl.StatePower(), levels=5)
    cf = solvers.tradeoff(full, pictl.StatePower(), levels=cu.levels)
    print(f"least feasible Tr Sigma: under-actuated {cu.minimum:.6f}, fully actuated {cf.minimum:.6f}")
    print("P          PI_full    closed_form  PI_under   certified")
    for P, pf, pu, c1, c2 in zip(cu.levels, cf.values, cu.values, cf.certified, cu.certified, strict=True):
        closed = 1.5 * np.log(P / (3 * sigma2))  # (n/2) ln(P / (n sigma^2)), n = 3
        print(f"{P:<10.6f} {pf:<10.6f} {closed:<12.6f} {pu:<10.6f} {bool(c1 and c2)}")
    if out is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        ax.plot(cf.levels, cf.values, "o-", color="C1", ms=4, label="fully actuated (n = m = 3)")
        cu.plot(ax)
        ax.set_title("PI bought by a state-power budget Tr Σ <= P", fontsize=10)
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        fig.savefig(out / "parameter_sweep.png", dpi=110)
        plt.close(fig)
        print(f"wrote {out / 'parameter_sweep.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
