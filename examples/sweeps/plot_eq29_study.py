"""Figure of the Eq. 29 study from its Parquet store: where does the rule stop, against the certified optimum?

Reads the rows ``pictl sweep examples/sweeps/eq29_vs_optimum.toml --out DIR`` wrote (one per random
under-actuated world: the exact objective K = PI - 0.1 Tr Sigma at the rule's stationary point, the
certified optimum from the convex route, and the cross-check's verdict class) and draws

- left: K at the rule's stationary point against the certified optimum (on the diagonal = the rule found the optimum);
- right: the verdicts per spectral radius of the world matrix T.

Run:  python examples/sweeps/plot_eq29_study.py DIR [FIGURE.png]   (default DIR/eq29_study.png)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from solvers import Conclusion
from solvers.study.store import read_table

CONCLUSIONS = tuple(c.value for c in Conclusion)

COLOURS = dict(zip(CONCLUSIONS, ("tab:green", "tab:olive", "tab:orange", "tab:red", "tab:purple", "tab:brown",
                                  "tab:blue", "tab:gray"), strict=True))


def main(out: Path, figure: Path) -> None:
    t = read_table(out).to_pydict()
    if not t["key"]:
        raise SystemExit(f"{out}: no results stored; run pictl sweep first")
    rho = np.array(t["spectral_radius"], dtype=float)
    value = np.array([np.nan if v is None else v for v in t["value"]])
    bound = np.array([np.nan if v is None else v for v in t["bound"]])
    verdict = np.array(t["conclusion"], dtype=object)
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    for c in CONCLUSIONS:
        sel = (verdict == c) & np.isfinite(value) & np.isfinite(bound)
        if sel.any():
            ax.scatter(bound[sel], value[sel], s=22, color=COLOURS[c], label=f"{c} ({int(sel.sum())})")
    ok = np.isfinite(bound) & np.isfinite(value)
    lo, hi = float(np.nanmin(np.r_[value[ok], bound[ok]])), float(np.nanmax(np.r_[value[ok], bound[ok]]))
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="K = optimum")
    ax.set_xlabel("certified optimum of K = PI - 0.1 Tr Sigma (cvxpy)")
    ax.set_ylabel("K at the rule's stationary point")
    ax.set_title("Eq. 29 against the certified optimum (n = 3, m = 1)")
    ax.legend(fontsize=7)
    radii = sorted(set(rho.tolist()))
    bottom = np.zeros(len(radii))
    for c in CONCLUSIONS:
        counts = np.array([np.sum((rho == r) & (verdict == c)) for r in radii], dtype=float)
        if counts.any():
            bx.bar([str(r) for r in radii], counts, bottom=bottom, color=COLOURS[c], label=c)
            bottom += counts
    bx.set_xlabel("spectral radius of T")
    bx.set_ylabel("worlds")
    bx.set_title("verdict of solvers.crosscheck")
    bx.set_ylim(0, 1.5 * float(np.max(bottom)))  # room for the legend above the bars
    bx.legend(fontsize=7, loc="upper right")
    fig.savefig(figure, dpi=120)
    gap = bound[ok] - value[ok]
    print(f"{len(verdict)} worlds; verdicts: " + ", ".join(f"{c} {int(np.sum(verdict == c))}" for c in CONCLUSIONS
                                                         if np.any(verdict == c)))
    print(f"optimum - K(stationary point): mean {gap.mean():.4f}, max {gap.max():.4f} nats over {ok.sum()} worlds")
    print(f"figure written to {figure}")


if __name__ == "__main__":
    if len(sys.argv) not in (2, 3):
        raise SystemExit(__doc__)
    d = Path(sys.argv[1])
    main(d, Path(sys.argv[2]) if len(sys.argv) == 3 else d / "eq29_study.png")
