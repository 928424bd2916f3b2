"""Local maxima on a box and their basins: a grid, discrete ascent, bounded L-BFGS-B refinement.

Not a certificate: a maximum between grid points whose basin holds no grid point is missed.
The global maximum is certified by the branch and bound (:mod:`solvers.bnb.search`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl import LinearLoop, Objective
from solvers._evaluator import Evaluator
from solvers.bnb.options import MAX_GRID_POINTS

__all__ = ["Maximum", "local_maxima"]

Array = NDArray[np.float64]
#: Distinct maxima differ by more than this in theta (max norm).
CLUSTER_TOL = 1e-6


@dataclass
class Maximum:
    """A refined local maximum with its basin: the grid points whose discrete ascent reaches it."""

    theta: Array
    value: float
    basin_count: int
    basin_lo: Array
    basin_hi: Array


def _grid_axes(lo: Array, hi: Array, grid: int) -> list[Array]:
    free = int(np.sum(hi > lo))
    per = grid if free == 0 else min(grid, max(2, int(math.floor(MAX_GRID_POINTS ** (1.0 / free)))))
    return [np.linspace(a, b, per) if b > a else np.array([a]) for a, b in zip(lo, hi, strict=True)]


def local_maxima(
    loop: LinearLoop, objective: Objective, par: Any, lo: Array, hi: Array, grid: int
) -> list[Maximum]:
    """Every local maximum the grid's discrete ascent and the bounded refinement reach, best first."""
    from scipy.optimize import minimize  # scipy.optimize is loaded only when a scan runs

    axes = _grid_axes(lo, hi, grid)
    shape = tuple(len(a) for a in axes)
    ev = Evaluator(loop, objective, parameterization=par)
    vals = np.full(shape, -np.inf)
    for idx in itertools.product(*(range(s) for s in shape)):
        v = ev.value(np.array([axes[k][i] for k, i in enumerate(idx)]))
        if v is not None:
            vals[idx] = v
    # discrete steepest ascent over the 3^d - 1 neighbours
    flat = vals.ravel()
    target = np.arange(flat.size)
    offsets = [o for o in itertools.product((-1, 0, 1), repeat=len(shape)) if any(o)]
    for i in range(flat.size):
        idx = tuple(int(a) for a in np.unravel_index(i, shape))
        best, bv = i, (flat[i], i)
        for o in offsets:  # ties go to the larger index: a plateau ascends to one point, never in a cycle
            j = tuple(int(a + b) for a, b in zip(idx, o, strict=True))
            if all(0 <= j[k] < shape[k] for k in range(len(shape))):
                jj = int(np.ravel_multi_index(j, shape))
                if (flat[jj], jj) > bv:
                    best, bv = jj, (flat[jj], jj)
        target[i] = best
    for _ in range(flat.size):  # follow the pointers to the discrete maxima
        nxt = target[target]
        if np.array_equal(nxt, target):
            break
        target = nxt
    free = np.array([len(a) > 1 for a in axes])
    bounds = [(a, b) for a, b in zip(lo, hi, strict=True)]
    found: list[tuple[Array, float, list[int]]] = []
    for top in np.unique(target):
        if not np.isfinite(flat[top]):
            continue
        x0 = np.array([axes[k][i] for k, i in enumerate(np.unravel_index(int(top), shape))])

        def fun(x: Array) -> tuple[float, Array]:
            out = ev.value_grad(x)
            if out is None:
                return 1e300, np.zeros_like(x)
            return -out[0], np.where(free, -out[1], 0.0)

        res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 500})
        x = np.clip(np.asarray(res.x, dtype=float), lo, hi)
        v = ev.value(x)
        if v is None or v < flat[top]:
            x, v = x0, float(flat[top])
        members = [int(i) for i in np.flatnonzero(target == top)]
        for k, (t, fv, mem) in enumerate(found):
            if np.max(np.abs(t - x)) <= CLUSTER_TOL:
                found[k] = (t if fv >= v else x, max(fv, v), mem + members)
                break
        else:
            found.append((x, float(v), members))
    out = []
    for t, fv, mem in sorted(found, key=lambda f: -f[1]):
        pts = np.array([[axes[k][i] for k, i in enumerate(np.unravel_index(m, shape))] for m in mem])
        out.append(Maximum(t, fv, len(mem), pts.min(axis=0), pts.max(axis=0)))
    return out
