"""Starts for the root finder of :mod:`pictl.learning.stationary`: inside the rule's domain, where the rule heads.

The closed-form family of Eq. 29's stationary points (:func:`eq29_stationary_controller`),
the mean iteration run a few hundred steps, ``C = 0``, the domain's centre, the least state
power controller, and seeded random controllers inside the (convex, for Eq. 27/29) domain.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError
from pictl.checks import check_positive
from pictl.learning._checks import check_loop
from pictl.learning._mean_map import MeanMap
from pictl.learning._roots import Deadline, safe
from pictl.learning._rule_base import Rule
from pictl.learning.domain import DomainKind, domain_kind, in_domain, inside_of, rule_domain
from pictl.least_power import least_power
from pictl.loop import LinearLoop
from pictl.objectives import StatePower

__all__ = ["eq29_stationary_controller", "default_starts", "iterated_start", "LazyStarts"]

Array = NDArray[np.float64]


def _random_starts(rule: Rule, loop: LinearLoop, center: Array, count: int, seed: int) -> Iterator[Array]:
    """Seeded controllers inside the (convex, for Eq. 27/29) domain around ``center``, built one at a time.

    Each is ``center + t G`` for a random direction ``G`` with ``|V G|_2 = 1`` and ``t`` a random
    fraction of the distance to the domain's edge along ``G``. Directions of ``C`` that ``V``
    annihilates do not move ``R = T + V C``, so ``G`` is drawn in the others; with ``V = 0`` no
    direction moves ``R`` and there is no random start.
    """
    V = loop.V
    sv = np.linalg.svd(V, compute_uv=False)
    rank = int(np.sum(sv > 1e-12 * float(sv[0]))) if sv.size and float(sv[0]) > 0.0 else 0
    if rank == 0:
        return
    P = None if rank == loop.m else np.linalg.pinv(V, rcond=1e-12) @ V  # onto the directions that move R
    kind = domain_kind(rule)
    rng = np.random.default_rng(seed)
    for _ in range(count):
        G = rng.standard_normal(center.shape)
        if P is not None:
            G = P @ G
        G /= float(np.linalg.norm(V @ G, 2))
        lo, hi = 0.0, 1.0
        while inside_of(kind, loop, center + hi * G) and hi < 1e6:
            lo, hi = hi, 2.0 * hi
        for _ in range(40):  # bisect the domain's edge along G
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if inside_of(kind, loop, center + mid * G) else (lo, mid)
        yield center + float(rng.uniform(0.2, 0.8)) * lo * G


class LazyStarts:
    """Labelled starts whose random tail is built only as an iteration reaches it (and then kept).

    A search under a time limit stops between starts, so it never waits for starts it will not
    use; iterating again replays the starts built so far before building more.
    """

    def __init__(self, head: Sequence[tuple[str, Array]], tail: Iterator[tuple[str, Array]]) -> None:
        self._items: list[tuple[str, Array]] = list(head)
        self._tail: Iterator[tuple[str, Array]] | None = tail

    def _more(self) -> bool:
        if self._tail is None:
            return False
        item = next(self._tail, None)
        if item is None:
            self._tail = None
            return False
        self._items.append(item)
        return True

    def __iter__(self) -> Iterator[tuple[str, Array]]:
        k = 0
        while k < len(self._items) or self._more():
            yield self._items[k]
            k += 1

    def __bool__(self) -> bool:
        return bool(self._items) or self._more()

    def insert(self, index: int, item: tuple[str, Array]) -> None:
        """Insert ``item`` before the start at ``index`` (of those built so far)."""
        self._items.insert(index, item)


def eq29_stationary_controller(loop: LinearLoop, gamma: float, near: ArrayLike | None = None) -> Array:
    """A closed-form root of Eq. 29's mean update: ``range(V)`` an eigenspace of ``R R^T`` with eigenvalue ``gamma``.

    With ``U``, ``W`` orthonormal bases of ``range(V)`` and its complement, write ``R`` by rows as
    ``X = U^T R`` (free: ``U^T T + U^T V C``) and ``Y = W^T R = W^T T`` (fixed). Eq. 29's update
    ``eps V^T g(R R^T) R`` with ``g(x) = (gamma - x)/(1 - x)^2`` vanishes when ``X X^T = gamma I``
    and ``Y X^T = 0``: then ``R R^T = diag(gamma I, Y Y^T)`` and ``g(gamma) = 0`` on range(V). So
    ``X = sqrt(gamma) O Z^T`` with ``Z`` an orthonormal basis of ``m`` directions of ``null(Y)`` and
    ``O`` orthogonal: a family of dimension ``m (m - 1)/2`` (the neutral directions). With full
    actuation it is the paper's ``R R^T = gamma I`` (Sec 6.1). ``near`` picks the member closest
    to a controller (orthogonal Procrustes on ``X``); default ``O = I``.

    Parameters
    ----------
    loop : pictl.LinearLoop
        ``V`` must have full column rank.
    gamma : float
        ``1 - lam/eps`` of Eq. 29, strictly between 0 and 1 (``0 < lam < eps``): ``X X^T = gamma I``
        needs ``gamma > 0``, and the root lies in the rule's domain (``R R^T`` below 1) only for
        ``gamma < 1``.
    near : array_like, shape (m, n), optional

    Returns
    -------
    ndarray, shape (m, n)

    Raises
    ------
    InvalidParameterError
        ``loop`` is not a :class:`pictl.LinearLoop`, ``V`` lacks full column rank, or ``gamma``
        is not a real number in (0, 1).
    ShapeError, NonFiniteError
        ``near`` is not a finite (m, n) controller.
    """
    check_loop(loop)
    gamma = check_positive("gamma", gamma)
    if not gamma < 1.0:
        raise InvalidParameterError(
            f"gamma must lie strictly between 0 and 1 (gamma = 1 - lam/eps of Eq. 29 with 0 < lam < eps), "
            f"got {gamma!r}"
        )
    near_C = None if near is None else loop.check_controller(near, "near")
    T, V, n, m = loop.T, loop.V, loop.n, loop.m
    Uf, sv, _ = np.linalg.svd(V, full_matrices=True)
    if sv.size < m or float(sv[-1]) <= 1e-12 * max(1.0, float(sv[0])):
        raise InvalidParameterError("loop: V must have full column rank for the closed-form Eq. 29 stationary point")
    U, W = Uf[:, :m], Uf[:, m:]
    Y = W.T @ T
    if Y.size:
        _, ys, yvt = np.linalg.svd(Y, full_matrices=True)
        rank = int(np.sum(ys > 1e-12 * max(1.0, float(ys[0]) if ys.size else 1.0)))
        Z = yvt[rank:].T[:, :m]
    else:
        Z = np.eye(n)
    O = np.eye(m)
    if near_C is not None:
        Xn = U.T @ loop.closed_loop(near_C)
        a, _, bt = np.linalg.svd(Xn @ Z)
        O = a @ bt
    X = np.sqrt(gamma) * O @ Z.T
    return np.asarray(np.linalg.solve(U.T @ V, X - U.T @ T), dtype=np.float64)


def default_starts(
    rule: Rule, loop: LinearLoop, seed: int, random_starts: int, given: Sequence[tuple[str, Array]] = ()
) -> LazyStarts:
    """``given``, then the labelled default starts inside the domain (none when it is empty).

    The ``random_starts`` random ones are built lazily (:class:`LazyStarts`), so that a time
    limit stops their construction too.
    """
    dom = rule_domain(rule, loop)
    if dom.empty or dom.center is None:
        return LazyStarts(given, iter(()))
    starts: list[tuple[str, Array]] = list(given)
    zero = np.zeros((loop.m, loop.n))
    if in_domain(rule, loop, zero):
        starts.append(("C = 0", zero))
    label = "-V^+ T (least |R|_2)" if dom.kind is DomainKind.CONTRACTIVE else "stabilising controller"
    starts.append((label, dom.center))
    try:
        Cp = least_power(loop, StatePower())[1]
    except PictlError:  # pragma: no cover - the domain is not empty, so the loop is stabilisable
        Cp = None
    if Cp is not None and in_domain(rule, loop, Cp):
        starts.append(("least state power controller", Cp))
    randoms = _random_starts(rule, loop, dom.center, random_starts, seed)
    tail = ((f"random start {i} (seed {seed})", C) for i, C in enumerate(randoms))
    return LazyStarts(starts, tail)


def iterated_start(
    F: MeanMap, starts: Iterable[tuple[str, Array]], steps: int, tol: float, deadline: Deadline
) -> tuple[str, Array] | None:
    """The mean iteration run ``steps`` steps from the first start that is not already a root."""
    for label, S in starts:
        x = F.x_of(S)
        f = safe(F, x)
        if f is None or float(np.linalg.norm(f)) <= tol:
            continue
        done = 0
        while done < steps and not deadline.passed:
            done += 1
            xn = x + f
            fn = safe(F, xn)
            if fn is None:
                break
            x, f = xn, fn
            if float(np.linalg.norm(f)) <= tol:
                break
        C = F.C_of(x)
        return f"the mean iteration after {done} steps from {label}", (x if F.par is not None else C)
    return None
