"""Starts for the root finder of :mod:`pictl.learning.stationary`: inside the rule's domain, where the rule heads.

The closed-form family of Eq. 29's stationary points (:func:`eq29_stationary_controller`),
the mean iteration run a few hundred steps, ``C = 0``, the domain's centre, the least state
power controller, and seeded random controllers inside the (convex, for Eq. 27/29) domain.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError
from pictl.learning._mean_map import MeanMap
from pictl.learning._roots import Deadline, safe
from pictl.learning._rule_base import Rule
from pictl.learning.domain import DomainKind, domain_margin, rule_domain
from pictl.least_power import least_power
from pictl.loop import LinearLoop
from pictl.objectives import StatePower

__all__ = ["eq29_stationary_controller", "default_starts", "iterated_start"]

Array = NDArray[np.float64]


def _random_starts(rule: Rule, loop: LinearLoop, center: Array, count: int, seed: int) -> list[Array]:
    """Seeded controllers inside the (convex, for Eq. 27/29) domain around ``center``."""
    rng = np.random.default_rng(seed)
    out: list[Array] = []
    for _ in range(count):
        G = rng.standard_normal(center.shape)
        G /= max(float(np.linalg.norm(loop.V @ G, 2)), 1e-300)
        lo, hi = 0.0, 1.0
        while domain_margin(rule, loop, center + hi * G) > 0.0 and hi < 1e6:
            lo, hi = hi, 2.0 * hi
        for _ in range(40):  # bisect the domain's edge along G
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if domain_margin(rule, loop, center + mid * G) > 0.0 else (lo, mid)
        out.append(center + float(rng.uniform(0.2, 0.8)) * lo * G)
    return out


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
        ``1 - lam/eps`` of Eq. 29.
    near : array_like, shape (m, n), optional

    Returns
    -------
    ndarray, shape (m, n)
    """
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
    if near is not None:
        Xn = U.T @ loop.closed_loop(near)
        a, _, bt = np.linalg.svd(Xn @ Z)
        O = a @ bt
    X = np.sqrt(gamma) * O @ Z.T
    return np.asarray(np.linalg.solve(U.T @ V, X - U.T @ T), dtype=np.float64)


def default_starts(rule: Rule, loop: LinearLoop, seed: int, random_starts: int) -> list[tuple[str, Array]]:
    """Labelled default starts inside the domain (none when it is empty)."""
    dom = rule_domain(rule, loop)
    if dom.empty or dom.center is None:
        return []
    starts: list[tuple[str, Array]] = []
    zero = np.zeros((loop.m, loop.n))
    if domain_margin(rule, loop, zero) > 0.0:
        starts.append(("C = 0", zero))
    label = "-V^+ T (least |R|_2)" if dom.kind is DomainKind.CONTRACTIVE else "stabilising controller"
    starts.append((label, dom.center))
    try:
        Cp = least_power(loop, StatePower())[1]
    except PictlError:  # pragma: no cover - the domain is not empty, so the loop is stabilisable
        Cp = None
    if Cp is not None and domain_margin(rule, loop, Cp) > 0.0:
        starts.append(("least state power controller", Cp))
    for i, C in enumerate(_random_starts(rule, loop, dom.center, random_starts, seed)):
        starts.append((f"random start {i} (seed {seed})", C))
    return starts


def iterated_start(
    F: MeanMap, starts: list[tuple[str, Array]], steps: int, tol: float, deadline: Deadline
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
