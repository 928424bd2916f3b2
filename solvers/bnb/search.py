"""Best-first branch and bound over a box of parameters, on the bounds of :mod:`solvers.bnb.enclosure`."""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from solvers._result import tolerance
from solvers.bnb.enclosure import Enclosure

__all__ = ["SearchOutcome", "branch_and_bound"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SearchOutcome:
    """The incumbent (best exact value found and where), the global upper bound and the effort."""

    value: float
    theta: Array
    bound: float
    boxes: int
    closed: bool
    pruned: int


def branch_and_bound(
    enc: Enclosure, lo: Array, hi: Array, tol: float, max_boxes: int, *,
    incumbent: tuple[float, Array] | None = None, verbose: bool = False,
) -> SearchOutcome:
    """Maximise on ``[lo, hi]``: best-first on the boxes' upper bounds, splitting the widest side.

    Widths are scaled by the initial ones; zero-width sides are fixed and never split. A box
    whose bound is below the incumbent is pruned. Stops when ``bound - incumbent <=
    tolerance(bound, tol)`` (closed) or after ``max_boxes`` bounded boxes. ``incumbent``: an
    exact value attained in the box (for example a refined local maximum) to prune with from the
    start.
    """
    scale = np.where(hi > lo, hi - lo, 1.0)
    free = hi > lo
    best_v, best_t = -math.inf, 0.5 * (lo + hi)
    if incumbent is not None:
        best_v, best_t = float(incumbent[0]), np.array(incumbent[1], dtype=float)
    count = itertools.count()
    heap: list[tuple[float, int, Array, Array]] = []
    boxes = pruned = 0

    def push(a: Array, b: Array) -> None:
        nonlocal best_v, best_t, boxes, pruned
        c = 0.5 * (a + b)
        bb = enc.bound(a, b, c)
        boxes += 1
        if bb.lower is not None and bb.lower > best_v:
            best_v, best_t = bb.lower, c
        up = math.inf if bb.upper is None else bb.upper
        if up < best_v:
            pruned += 1
            return
        heapq.heappush(heap, (-up, next(count), a, b))

    push(lo.copy(), hi.copy())
    closed = False
    while heap:
        up = -heap[0][0]
        if math.isfinite(up) and up - best_v <= tolerance(up, tol):
            closed = True
            break
        if boxes >= max_boxes:
            break
        _, _, a, b = heapq.heappop(heap)
        if up < best_v:
            pruned += 1
            continue
        w = np.where(free, (b - a) / scale, -1.0)
        j = int(np.argmax(w))
        if w[j] <= 1e-15:  # a box that cannot be split further: keep its bound
            heapq.heappush(heap, (-up, next(count), a, b))
            break
        mid = 0.5 * (a[j] + b[j])
        b1, a2 = b.copy(), a.copy()
        b1[j], a2[j] = mid, mid
        push(a, b1)
        push(a2, b)
        if verbose and boxes % 2000 < 2:
            print(f"bnb: {boxes} boxes, {len(heap)} open, incumbent {best_v:.12g}, bound {-heap[0][0]:.12g}")
    if not heap:  # everything pruned below the incumbent: the incumbent is the maximum
        closed = True
        bound = best_v
    else:
        bound = max(-heap[0][0], best_v)
    return SearchOutcome(best_v, best_t, float(bound), boxes, closed, pruned)
