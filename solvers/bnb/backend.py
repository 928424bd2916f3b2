"""The branch-and-bound backend object: certified global maxima over at most 3 parameters.

Route ``"bnb"``: best-first branch and bound on a box of ``theta`` (``C = C(theta)``) with a
rigorous upper bound on every box (:mod:`solvers.bnb.enclosure`, valid up to double-precision
rounding, guarded by residual checks), for ``sum_tau w_tau PI(tau) - lam StatePower()`` with
``w_tau, lam >= 0``. The local maxima and their basins come from a grid scan with bounded
refinement (:mod:`solvers.bnb.maxima`): they are not certified, only the global one is.
Never chosen by ``backend="auto"``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from pictl import PI, Budget, InvalidParameterError, LinearLoop, Objective, PictlError, StatePower, UnstableLoopError
from solvers._checks import check_problem
from solvers._result import LocalOptimum, Result, Status, gap_status
from solvers.bnb.enclosure import Enclosure, deviation_bound
from solvers.bnb.maxima import CLUSTER_TOL, Maximum, local_maxima
from solvers.bnb.options import MAX_DIM, BnbOptions
from solvers.bnb.search import branch_and_bound

__all__ = ["BNB", "BnbBackend", "objective_weights"]


def objective_weights(objective: Objective) -> tuple[dict[int, float], float] | str:
    """``({tau: w_tau}, lam)`` of ``sum w_tau PI(tau) - lam StatePower()``, or why it is not of that form."""
    weights: dict[int, float] = {}
    lam = 0.0
    for w, t in objective.terms:
        if isinstance(t, PI):
            weights[t.tau] = weights.get(t.tau, 0.0) + float(w)
        elif isinstance(t, StatePower):
            lam -= float(w)
        else:
            return f"the bnb backend bounds only sum_tau w_tau PI(tau) - lam StatePower(); {t!r} is not one of them"
    bad = [t for t, w in weights.items() if w < 0.0]
    if bad:
        return f"the bnb backend needs PI weights >= 0; PI(tau={bad[0]}) has weight {weights[bad[0]]:g}"
    if lam < 0.0:
        return f"the bnb backend needs lam >= 0 in - lam StatePower(), got lam = {lam:g}"
    return weights, lam


def _box(loop: LinearLoop, par: Any, opts: BnbOptions) -> tuple[np.ndarray, np.ndarray]:
    names = tuple(par.names)
    if len(names) > MAX_DIM:
        raise InvalidParameterError(
            f"the bnb backend branches over at most {MAX_DIM} parameters; parameterization {par!r:.60} has "
            f"dimension {len(names)}"
        )
    sides = {n: (a, b) for n, a, b in opts.box}
    unknown = sorted(set(sides) - set(names))
    if unknown:
        raise InvalidParameterError(f"option 'box': unknown parameter(s) {', '.join(map(repr, unknown))}; "
                                    f"{par!r:.60} has parameters {', '.join(names)}")
    missing = [n for n in names if n not in sides]
    if missing:
        raise InvalidParameterError(f"option 'box' needs a side (lo, hi) for every parameter; missing "
                                    f"{', '.join(map(repr, missing))}")
    lo = np.array([sides[n][0] for n in names])
    hi = np.array([sides[n][1] for n in names])
    box = ", ".join(f"{n}: [{a:g}, {b:g}]" for n, a, b in zip(names, lo, hi, strict=True))
    corners = [0.5 * (lo + hi)] + [np.where(np.array(bits, dtype=bool), hi, lo)
                                   for bits in np.ndindex(*(2,) * len(names))]
    for theta in corners:
        R = loop.T + loop.V @ par.matrix(theta)
        rho = float(np.max(np.abs(np.linalg.eigvals(R))))
        if not rho < 1.0:
            raise UnstableLoopError(f"the box {{{box}}} leaves the stable region: at theta = "
                                    f"{np.round(theta, 6).tolist()} the closed loop has spectral radius {rho:.6g}", rho)
    deviation_bound(par, lo, hi, 0.5 * (lo + hi))  # a parameterisation without a bound fails here
    return lo, hi


class BnbBackend:
    """Branch and bound over a box of at most 3 parameters (:mod:`solvers.bnb`)."""

    name = "bnb"
    packages: tuple[str, ...] = ("scipy",)
    Options = BnbOptions

    def can_pose(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: BnbOptions
    ) -> str | None:
        """None for ``sum w_tau PI(tau) - lam StatePower()`` (``w_tau, lam >= 0``) without budgets, over a
        ``parameterization`` of at most 3 parameters on a ``box``; else the reason."""
        if constraints:
            return "the bnb backend takes no budgets (constraints)"
        if options.parameterization is None:
            return ("the bnb backend branches over a parameterisation C = C(theta) of at most 3 parameters on a "
                    "box; give parameterization= and box= (it cannot pose a problem over the full C)")
        if not options.box:
            return "the bnb backend needs box= {parameter: (lo, hi)}"
        w = objective_weights(objective)
        return w if isinstance(w, str) else None

    def solve(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: BnbOptions
    ) -> Result:
        """Certified global maximum on the box, and the local maxima of the grid scan (``Result.stats["maxima"]``)."""
        t0 = time.perf_counter()
        cons = check_problem(loop, objective, constraints)
        reason = self.can_pose(loop, objective, cons, options)
        if reason is not None:
            return Result(Status.NOT_SUPPORTED, reason, self.name, route="none")
        wl = objective_weights(objective)
        assert not isinstance(wl, str)  # can_pose checked it
        weights, lam = wl
        par = options.parameterization
        lo, hi = _box(loop, par, options)
        maxima = local_maxima(loop, objective, par, lo, hi, options.grid)
        enc = Enclosure(loop, par, weights, lam, objective)
        seed = (maxima[0].value, maxima[0].theta) if maxima else None
        out = branch_and_bound(enc, lo, hi, options.tol, options.max_boxes, incumbent=seed, verbose=options.verbose)
        theta = out.theta
        try:
            C = par.matrix(theta)
            value = float(objective.value(loop, C))
        except PictlError as exc:
            return Result(Status.FAILED, f"the best point could not be evaluated: {exc}", self.name, route="bnb")
        status = gap_status(value, out.bound if math.isfinite(out.bound) else None, 0.0, options.tol)
        if status is Status.OPTIMAL and not out.closed:
            status = Status.LOCAL_OPTIMUM
        gap = out.bound - value
        tol_abs = options.tol * max(1.0, abs(out.bound))
        if all(np.max(np.abs(mx.theta - theta)) > CLUSTER_TOL for mx in maxima):  # a peak between grid points
            maxima = sorted([*maxima, Maximum(theta, value, 0, theta.copy(), theta.copy())], key=lambda x: -x.value)
        rows = []
        for mx in maxima:
            glob = status is Status.OPTIMAL and out.bound - mx.value <= tol_abs
            rows.append({"theta": mx.theta.tolist(), "value": mx.value, "certified_global": bool(glob),
                         "basin": {"count": mx.basin_count, "lo": mx.basin_lo.tolist(), "hi": mx.basin_hi.tolist()}})
        head = (f"global maximum {value:.12g} certified by branch and bound: bound {out.bound:.12g}, gap {gap:.2e} "
                f"<= tol {tol_abs:.1e}" if status is Status.OPTIMAL else
                f"branch and bound stopped after {out.boxes} boxes without closing the gap: bound {out.bound:.12g}, "
                f"value {value:.12g}, gap {gap:.2e}")
        msg = (f"{head} ({out.boxes} boxes); {len(maxima)} local maxima from a grid scan with bounded refinement "
               "(not certified, only the global maximum is)")
        stats = {"theta": theta.tolist(), "boxes": out.boxes, "pruned": out.pruned, "gap": gap, "maxima": rows,
                 "names": list(par.names)}
        optima = tuple(LocalOptimum(mx.value, par.matrix(mx.theta), i) for i, mx in enumerate(maxima))
        return Result(status, msg, self.name, value=value, route="bnb", C=C, R=loop.closed_loop(C),
                      bound=out.bound, iterations=out.boxes, solve_time=time.perf_counter() - t0, stats=stats,
                      local_optima=optima)


#: The registered instance.
BNB = BnbBackend()
