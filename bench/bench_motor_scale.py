"""Motor power at scale (issue 16, item 4): a valid bound on the controller-space route.

For ``PI() - 0.1 StatePower() - 0.1 MotorPower()`` and ``PI() - 0.1 StatePower()`` with an
inactive and an active motor budget, at n = 40, m = 4 and n = 100, m = 10, the
lifted relaxation does not fit (``MOTOR_LIFTED_MAX_ROWS``), so the cvxpy backend runs the
controller-space route: L-BFGS-B over C, then the lifted relaxation's Lagrange dual at the
local optimum (``solvers/convex/duals.py``). Baseline, measured in the same run: the local
route alone (``solvers._local.local_optimum`` with the route's first-round tolerances), which
certifies nothing. Reported: the route's time as a ratio to the baseline (target <= 3), the
bound, the gap and the status.

One BLAS thread. ``python bench/bench_motor_scale.py [--quick]``; exits 1 if a target is missed.
"""

from __future__ import annotations

import argparse
import sys
import time

from threadpoolctl import threadpool_limits

import pictl
import solvers
from solvers._local import local_optimum

SEED = 2012
RADIUS = 0.8


def run(n: int, m: int, objective: pictl.Objective, cons: list[pictl.Budget], label: str) -> bool:
    loop = pictl.random_loop(n, m, seed=SEED, spectral_radius=RADIUS)
    t0 = time.perf_counter()
    base = local_optimum(loop, objective, cons, gtol=1e-6, ftol=1e-12)
    t_base = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = solvers.maximize(loop, objective, "cvxpy", constraints=cons)
    t_route = time.perf_counter() - t0
    gap = float("nan") if r.bound is None or r.value is None else r.bound - r.value
    rel = gap / max(1.0, abs(r.bound)) if r.bound is not None else float("nan")
    ratio = t_route / t_base
    ok = r.bound is not None and ratio <= 3.0
    print(f"{label:<34} n={n:3d} m={m:2d}  route {r.route:<12} {r.status.value:<14} value {r.value:.10g}  "
          f"bound {r.bound if r.bound is None else f'{r.bound:.10g}'}  gap {gap:.2e} (rel {rel:.2e})  "
          f"time ratio {ratio:.2f} (baseline {t_base:.2f} s, value {base.value:.10g})  {'ok' if ok else 'MISSED'}",
          flush=True)
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="n = 40, m = 4 only")
    args = ap.parse_args()
    sizes = [(40, 4)] if args.quick else [(40, 4), (100, 10)]
    ok = True
    with threadpool_limits(1):
        for n, m in sizes:
            ok &= run(n, m, pictl.PI() - 0.1 * pictl.StatePower() - 0.1 * pictl.MotorPower(), [],
                      "PI - 0.1 SP - 0.1 MP")
            ok &= run(n, m, pictl.PI() - 0.1 * pictl.StatePower(), [pictl.MotorPower() <= 2.0 * m],
                      f"PI - 0.1 SP, MP <= {2 * m} (inactive)")
            ok &= run(n, m, pictl.PI() - 0.1 * pictl.StatePower(), [pictl.MotorPower() <= 0.3],
                      "PI - 0.1 SP, MP <= 0.3 (active)")
    return 0 if ok or args.quick else 1


if __name__ == "__main__":
    sys.exit(main())
