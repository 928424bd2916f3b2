"""A parameter sweep: how much predictive information does a state-power budget buy?

Sweeps the penalty weight lam of K = PI - lam Tr Sigma (Eq. 16, 28) and solves each
problem with solvers.maximize (the certified convex route where it applies), for

- a fully actuated loop (V = I, D = sigma^2 I), where the optimum is known in closed form:
  Sigma* = I / (2 lam), PI* = (n/2) ln(1 / (2 lam sigma^2)), K* = PI* - n/2;
- the under-actuated loop of pictl.learning (n = 3, m = 1, the same noise D = I), where the
  one motor cannot shape Sigma freely: its feasible covariances are a subset of the fully
  actuated ones (Sigma >= D), so its optimal K is never higher.

Writes parameter_sweep.png with the trade-off curves when given an output directory.

Run:  python examples/parameter_sweep.py [OUTDIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

import pictl
import solvers
from pictl import learning

LAMS = (0.02, 0.05, 0.1, 0.2, 0.4)


def sweep(loop: pictl.LinearLoop) -> list[tuple[float, float, float, float]]:
    """(lam, K*, PI*, Tr Sigma*) for each penalty weight."""
    rows = []
    for lam in LAMS:
        r = solvers.maximize(loop, pictl.PI() - lam * pictl.StatePower(), "auto")
        a = pictl.analyze(loop, r.C)
        rows.append((lam, float(r.value), a.pi, float(np.trace(a.Sigma))))
    return rows


def main(out: Path | None) -> None:
    sigma2 = 1.0
    full = pictl.LinearLoop(
        np.array([[0.3, 0.1, 0.0], [0.0, 0.2, 0.1], [0.1, 0.0, 0.1]]), np.eye(3), sigma2 * np.eye(3)
    )
    under = learning.under_actuated_loop()
    print("lam      K_full     PI_full    closed_form  TrSigma_full  K_under    PI_under   TrSigma_under")
    res_full, res_under = sweep(full), sweep(under)
    for (lam, kf, pf, tf), (_, ku, pu, tu) in zip(res_full, res_under, strict=False):
        closed = 1.5 * np.log(1.0 / (2.0 * lam * sigma2))  # (n/2) ln(1/(2 lam sigma^2)), n = 3
        print(f"{lam:<8.3f} {kf:<10.6f} {pf:<10.6f} {closed:<12.6f} {tf:<13.6f} {ku:<10.6f} {pu:<10.6f} {tu:.6f}")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        fig = Figure(figsize=(6, 4), layout="constrained")
        ax = fig.subplots()
        ax.plot([r[3] for r in res_full], [r[2] for r in res_full], "o-", label="fully actuated (n = m = 3)")
        ax.plot([r[3] for r in res_under], [r[2] for r in res_under], "s-", label="under-actuated (n = 3, m = 1)")
        ax.set_xlabel("state power Tr Σ at the optimum (sensor units²)")
        ax.set_title("PI bought per unit of state power, K = PI − λ Tr Σ")
        ax.set_ylabel("optimal PI (nats)")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ticks = [3, 5, 10, 20, 40, 80]
        ax.set_xticks(ticks, [str(t) for t in ticks])
        ax.grid(alpha=0.3)
        ax.legend()
        fig.savefig(out / "parameter_sweep.png", dpi=110)
        print(f"wrote {out / 'parameter_sweep.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
