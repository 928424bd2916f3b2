"""The branch-and-bound route ``"bnb"``: the box checked, the grid scan, the search, the Result.

Loaded when a solve runs (:meth:`solvers.bnb.backend.BnbBackend.solve`), so that ``import
solvers`` loads neither the search nor scipy.optimize.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from pictl import Budget, InvalidParameterError, LinearLoop, Objective, PictlError, ShapeError, UnstableLoopError
from solvers._checks import check_problem
from solvers._result import LocalOptimum, Result, Status, gap_status, tolerance
from solvers.bnb.backend import BnbBackend, objective_weights
from solvers.bnb.enclosure import Enclosure, deviation_bound
from solvers.bnb.maxima import CLUSTER_TOL, Maximum, local_maxima
from solvers.bnb.options import MAX_DIM, BnbOptions
from solvers.bnb.search import branch_and_bound

__all__ = ["solve"]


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
    shape = np.shape(par.matrix(corners[0]))
    if shape != (loop.m, loop.n):
        raise ShapeError(f"parameterization {par!r:.60} gives a controller of shape {shape}; this loop needs C of "
                         f"shape ({loop.m}, {loop.n})")
    for theta in corners:
        R = loop.T + loop.V @ par.matrix(theta)
        rho = float(np.max(np.abs(np.linalg.eigvals(R))))
        if not rho < 1.0:
            raise UnstableLoopError(f"the box {{{box}}} leaves the stable region: at theta = "
                                    f"{np.round(theta, 6).tolist()} the closed loop has spectral radius {rho:.6g}", rho)
    deviation_bound(par, lo, hi, 0.5 * (lo + hi))  # a parameterisation without a bound fails here
    return lo, hi


def solve(
    backend: BnbBackend, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: BnbOptions
) -> Result:
    """Certified global maximum on the box, and the local maxima of the grid scan (``Result.stats["maxima"]``).

    Parameters
    ----------
    backend : BnbBackend
        The registered backend (its ``can_pose`` and name).
    loop, objective, constraints, options
        As for :meth:`solvers.bnb.backend.BnbBackend.solve`.
    """
    t0 = time.perf_counter()
    cons = check_problem(loop, objective, constraints)
    reason = backend.can_pose(loop, objective, cons, options)
    if reason is not None:
        return Result(Status.NOT_SUPPORTED, reason, backend.name, route="none")
    wl = objective_weights(objective)
    if isinstance(wl, str):  # pragma: no cover - can_pose gave this reason above
        return Result(Status.NOT_SUPPORTED, wl, backend.name, route="none")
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
        return Result(Status.FAILED, f"the best point could not be evaluated: {exc}", backend.name, route="bnb")
    status = gap_status(value, out.bound if math.isfinite(out.bound) else None, 0.0, options.tol)
    if status is Status.OPTIMAL and not out.closed:
        status = Status.LOCAL_OPTIMUM
    gap = out.bound - value
    tol_abs = options.tol * max(1.0, abs(out.bound))
    if all(np.max(np.abs(mx.theta - theta)) > CLUSTER_TOL for mx in maxima):  # a peak between grid points
        maxima = sorted([*maxima, Maximum(theta, value, 0, theta.copy(), theta.copy())], key=lambda x: -x.value)
    rows = []
    local_boxes = 0
    for mx in maxima:
        glob = status is Status.OPTIMAL and out.bound - mx.value <= tol_abs
        cert = _basin_certificate(enc, mx, lo, hi, options) if options.certify_local and not glob else None
        local_boxes += 0 if cert is None else int(cert["boxes"])
        rows.append({"theta": mx.theta.tolist(), "value": mx.value, "certified_global": bool(glob),
                     "certified_local": bool(glob or (cert is not None and cert["certified"])),
                     "basin_bound": out.bound if glob else (None if cert is None else cert["bound"]),
                     "basin": {"count": mx.basin_count, "lo": mx.basin_lo.tolist(), "hi": mx.basin_hi.tolist()}})
    head = (f"global maximum {value:.12g} certified by branch and bound: bound {out.bound:.12g}, gap {gap:.2e} "
            f"<= tol {tol_abs:.1e}" if status is Status.OPTIMAL else
            f"branch and bound stopped after {out.boxes} boxes without closing the gap: bound {out.bound:.12g}, "
            f"value {value:.12g}, gap {gap:.2e}")
    n_local = sum(r["certified_local"] for r in rows)
    how = (f"{n_local} of them certified as the maximum of their basin's box by branch and bound"
           if options.certify_local else "not certified (certify_local=False)")
    msg = (f"{head} ({out.boxes} boxes); {len(maxima)} local maxima from a grid scan with bounded refinement, "
           f"{how}")
    stats = {"theta": theta.tolist(), "boxes": out.boxes, "pruned": out.pruned, "gap": gap, "maxima": rows,
             "names": list(par.names), "local_boxes": local_boxes}
    optima = tuple(LocalOptimum(mx.value, par.matrix(mx.theta), i) for i, mx in enumerate(maxima))
    return Result(status, msg, backend.name, value=value, route="bnb", C=C, R=loop.closed_loop(C),
                  bound=out.bound, iterations=out.boxes, solve_time=time.perf_counter() - t0, stats=stats,
                  local_optima=optima)



def _basin_certificate(enc: Enclosure, mx: Maximum, lo: np.ndarray, hi: np.ndarray,
                       options: BnbOptions) -> dict[str, Any]:
    """Branch and bound on the box of a local maximum's basin: is its value the box's maximum?

    Certified when the maximum lies strictly inside the basin's box along every free side (or on
    a side that is the search box's own boundary: a maximum of the problem on the box), and the
    box's upper bound is within ``tol * max(1, |bound|)`` of the maximum's exact value: no point of
    the box exceeds it by more than that, so it is a local maximum to within tol. A basin of one
    grid point gets no certificate.
    """
    a, b = np.maximum(mx.basin_lo, lo), np.minimum(mx.basin_hi, hi)
    free = hi > lo
    t = mx.theta
    left = (a < t) | ((t == lo) & (a < b))
    right = (t < b) | ((t == hi) & (a < b))
    inside = bool(np.all(~free | (left & right)))
    if not inside:
        return {"certified": False, "bound": None, "boxes": 0}
    sub = branch_and_bound(enc, a, b, options.tol, options.max_boxes, incumbent=(mx.value, mx.theta))
    ok = sub.closed and sub.bound - mx.value <= tolerance(sub.bound, options.tol)
    return {"certified": bool(ok), "bound": float(sub.bound), "boxes": sub.boxes}
