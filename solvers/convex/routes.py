"""The cvxpy backend's routes by size: the one place that decides which route runs first.

``method="auto"`` takes the certified route over C (:mod:`solvers.convex.local_dual`, route
``"cspace+dual"``) when the lifted program has more than :data:`AUTO_CSPACE_ROWS` equality rows,
else the lifted program (barrier Newton, :mod:`solvers.convex.exact`); motor-power problems take
the lifted relaxation (:mod:`solvers.convex.motor`) up to :data:`MOTOR_LIFTED_MAX_ROWS` rows.
The thresholds are measured in bench/bench_scale.py; option docstrings and help quote them
(``tests/solvers/test_options.py`` keeps the quotes true).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pictl import LinearLoop
from solvers.convex.options import ConvexOptions

__all__ = ["AUTO_CSPACE_ROWS", "LIFTED_MAX_ROWS", "MOTOR_LIFTED_MAX_ROWS", "RoutePlan", "lifted_rows", "plan",
           "takes_start"]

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


@dataclass(frozen=True)
class RoutePlan:
    """Which route runs first and what may follow it.

    Attributes
    ----------
    first : {"cspace", "lifted", "relaxation"}
        The certified route over C, the lifted exact program, or the motor-power relaxation.
    fallback : {"lifted"} or None
        After an uncertified ``cspace`` answer: the lifted program (None: the first answer stands).
    """

    first: str
    fallback: str | None


def lifted_rows(loop: LinearLoop) -> int:
    """``q = (n - r)(n - r + 1) / 2``: the rows of the lifted program's equality constraint."""
    r = int(np.linalg.matrix_rank(loop.V))
    k = loop.n - r
    return k * (k + 1) // 2


def plan(loop: LinearLoop, opts: ConvexOptions, motor: bool) -> RoutePlan:
    """The route plan for ``loop`` under ``opts.method`` (``motor``: the objective has motor power)."""
    rows = lifted_rows(loop)
    cspace = opts.method == "cspace" or (opts.method == "auto" and rows > AUTO_CSPACE_ROWS)
    if motor:
        if cspace and (opts.method == "cspace" or rows > MOTOR_LIFTED_MAX_ROWS):
            return RoutePlan("cspace", None)
        return RoutePlan("relaxation", None)
    if not cspace:
        return RoutePlan("lifted", None)
    return RoutePlan("cspace", None if opts.method == "cspace" or rows > LIFTED_MAX_ROWS else "lifted")


def takes_start(loop: LinearLoop, opts: ConvexOptions, motor: bool) -> bool:
    """Whether the route that runs first uses ``opts.initial`` (only the controller-space route does)."""
    return plan(loop, opts, motor).first == "cspace"
