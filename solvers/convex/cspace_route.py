"""The certified route at scale: a local optimum over C, certified by the Lagrange dual.

For one-step PI with state- and motor-power terms and budgets, the lifted programs (Newton on the
covariance, or cvxpy) grow like ``q^3`` with ``q = (n - r)(n - r + 1) / 2`` equality rows
(``r = rank V``), while a local solve over the ``n m`` entries of C with pictl's exact adjoint
gradient costs ``O(n^3)`` per step. :func:`solve_cspace_route` runs
:func:`solvers.convex.certificate.certified_optimum` and returns a :class:`solvers.Result`
with ``route == "cspace+dual"``: status ``optimal`` only with a finite dual bound within
``verify_tol`` of the exact value (``docs/math.md``, Sec 7; motor power: the lifted
relaxation's dual, Sec 7a).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pictl import Budget, LinearLoop, Objective
from solvers._result import Result
from solvers.convex.certificate import CertifiedOutcome, certified_optimum
from solvers.convex.options import ConvexOptions
from solvers.convex.outcome import result

__all__ = ["LIFTED_MAX_ROWS", "MOTOR_LIFTED_MAX_ROWS", "ROUTE", "lifted_rows", "solve_cspace_route", "use_cspace"]

ROUTE = "cspace+dual"

#: ``method="auto"`` takes the controller-space route above this many equality rows ``q``; at
#: and below it the lifted Newton method (measured in bench/bench_scale.py: the two are within
#: about 2x there, and the lifted route is the reference the tests cross-check).
AUTO_CSPACE_ROWS = 105
#: The lifted Newton method is tried as a fallback only up to this many rows (its dense
#: ``q x q`` factorisation costs ``q^3``).
LIFTED_MAX_ROWS = 2500
#: Motor-power problems keep the lifted relaxation (a cvxpy program with a 2n x 2n cone, which
#: gives the upper bound) up to this many rows; above it they get the local route over C only.
MOTOR_LIFTED_MAX_ROWS = 400


def lifted_rows(loop: LinearLoop) -> int:
    """``q = (n - r)(n - r + 1) / 2``: the rows of the lifted program's equality constraint."""
    r = int(np.linalg.matrix_rank(loop.V))
    k = loop.n - r
    return k * (k + 1) // 2


def use_cspace(loop: LinearLoop, opts: ConvexOptions) -> bool:
    """Whether the controller-space route runs first (``method="cspace"``, or ``auto`` by size)."""
    return opts.method == "cspace" or (opts.method == "auto" and lifted_rows(loop) > AUTO_CSPACE_ROWS)


def solve_cspace_route(
    loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], opts: ConvexOptions, t0: float
) -> tuple[Result, CertifiedOutcome]:
    """Run the certified controller-space route; the caller decides on a fallback from the status."""
    out = certified_optimum(loop, objective, constraints, C0=opts.initial, verify_tol=opts.verify_tol,
                            verbose=opts.verbose, max_iter=opts.max_iter)
    stats: dict[str, Any] = {
        "formulation": "controller space + Lagrange dual certificate",
        "gap": out.gap,
        "rounds": out.rounds,
        "timings": out.timings,
        "null_dim": None if out.certificate is None else out.certificate.null_dim,
        "lifted_rows": lifted_rows(loop),
    }
    iterations = None if out.local is None else out.local.iterations
    res = result(out.status, f"{ROUTE}: {out.message}", loop, out.C, out.value, out.bound, iterations, t0, stats, ROUTE)
    return res, out
