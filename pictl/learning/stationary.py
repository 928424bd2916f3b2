"""The stationary points of a learning rule, found directly, and their stability under the rule.

A rule's mean iteration ``C <- C + F(C)`` (``F = rule.expected_update``) may converge, crawl
or leave: on under-actuated loops Eq. 29's mean map is locally expanding and no number of
steps reaches its fixed point. Where the rule *could* settle is a property of ``F`` alone:
:func:`stationary_points` finds the roots ``F(C) = 0`` with a damped Newton method
(Levenberg-Marquardt steps that never leave the rule's domain, :mod:`pictl.learning.domain`),
from several starts, whether the iteration attracts or not. Each root then gets

- its stability under the rule, from the eigenvalues of the mean map's Jacobian ``I + dF/dC``:
  ``attracting`` (every modulus below 1 off the neutral directions), ``saddle`` or
  ``repelling``; eigenvalues of modulus 1 to within the solve's accuracy are *neutral* (the
  directions along which ``Sigma`` does not change, from PI's invariance, Sec 6.3) and never
  counted as unstable;
- the linear rate of the iteration near it and the steps it predicts to ``tol``;
- the exact paired objective's value and :func:`pictl.learning.judge` of the point.

The Jacobian is exact for Eq. 27 and Eq. 29 (:mod:`pictl.learning._mean_map`) and a central
finite difference of ``F`` for every other rule; eigenvalues are dense (``numpy.linalg.eigvals``)
up to :data:`DENSE_MAX` parameters and from ``scipy.sparse.linalg.eigs`` on the matrix-free
Jacobian above.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError
from pictl.checks import as_real_array, check_allocation, check_int, check_positive, check_real, describe
from pictl.display import html_table, repr_fields
from pictl.learning._checks import check_loop, check_optimum_sigma, start_labels
from pictl.learning._mean_map import MeanMap
from pictl.learning._paper_rules import _Eq29
from pictl.learning._roots import DENSE_MAX, Deadline, safe, solve_root, spectrum
from pictl.learning._rule_base import Rule
from pictl.learning._starts import default_starts, eq29_stationary_controller, iterated_start
from pictl.learning.domain import check_start, in_domain, rule_domain
from pictl.learning.fixed_points import Verdict, judge
from pictl.loop import LinearLoop
from pictl.lyapunov import stationary_covariance
from pictl.objectives import Objective

__all__ = [
    "Stability",
    "RuleStationaryPoint",
    "StartRecord",
    "StationaryPoints",
    "stationary_points",
    "classify_stability",
    "eq29_stationary_controller",
    "merge_stationary_points",
    "DENSE_MAX",
    "MAX_ITER",
]

Array = NDArray[np.float64]

#: Largest ``max_iter`` of :func:`stationary_points` (Newton iterations per start; the default is 25).
MAX_ITER = 100_000

class Stability(StrEnum):
    """How a rule's mean iteration behaves near one of its stationary points."""

    #: Every eigenvalue of ``I + dF/dC`` off the neutral directions has modulus below 1.
    ATTRACTING = "attracting"
    #: Some eigenvalues above 1 in modulus, some below: the iteration leaves along the former.
    SADDLE = "saddle"
    #: Every eigenvalue off the neutral directions has modulus above 1.
    REPELLING = "repelling"


@dataclass(frozen=True)
class RuleStationaryPoint:
    """One root of a rule's mean update (:func:`stationary_points`).

    Attributes
    ----------
    C : ndarray, shape (m, n)
    theta : ndarray or None
        Parameters of a parameterised rule.
    residual : float
        ``|F(C)|_F``, the mean update's size there.
    value : float or None
        The paired exact objective at ``C`` (None without one).
    verdict : Verdict or None
        :func:`pictl.learning.judge` of ``C`` for that objective.
    stability : Stability
    eigenvalues : ndarray of complex, shape (k,)
        The leading eigenvalues of ``I + dF/dC``, largest modulus first (all of them when the
        Jacobian is dense).
    unstable_directions : int
        Eigenvalues of modulus above 1 (beyond the neutral tolerance).
    neutral_directions : int
        Eigenvalues of modulus 1 to within ``neutral_tol``.
    unstable_modes : ndarray, shape (unstable_directions, m, n)
        Real parts of the unstable eigenvectors as controller perturbations, unit Frobenius norm
        (in ``theta`` for a parameterised rule: shape (k, p)).
    rate : float
        Largest modulus off the neutral directions: the linear rate of the iteration near the
        point (``< 1`` for an attracting one).
    neutral_tol : float
        The tolerance on ``| |mu| - 1 |`` used for neutral directions.
    steps_to_tol : float
        For an attracting root, the steps the iteration needs to shrink ``|dC|`` from the
        residual at the start that found it to ``tol`` (``inf`` otherwise).
    exact_jacobian : bool
        The Jacobian was exact (Eq. 27/29), not a finite difference.
    start : str
        Label of the start that found it.
    Sigma : ndarray, shape (n, n)
        Stationary covariance at ``C`` (roots are told apart on it and on ``R R^T``).
    flow_stable : bool
        Every eigenvalue ``nu`` of ``dF/dC`` off the neutral directions has a negative real part:
        the rule's continuous flow attracts, so a small enough learning rate converges.
    step_limit : float
        The largest factor by which the rule's rates (``eps`` and ``lam`` together) may be
        multiplied with the point still attracting, ``min -2 Re(nu) / |nu|^2`` (0 when the flow
        itself is unstable; below 1: the rule oscillates away, its ``eps`` is too large).
    """

    C: Array
    theta: Array | None
    residual: float
    value: float | None
    verdict: Verdict | None
    stability: Stability
    eigenvalues: NDArray[np.complex128]
    unstable_directions: int
    neutral_directions: int
    unstable_modes: Array
    rate: float
    neutral_tol: float
    steps_to_tol: float
    exact_jacobian: bool
    start: str
    Sigma: Array = field(repr=False)
    flow_stable: bool = True
    step_limit: float = float("inf")

    def __repr__(self) -> str:
        return repr_fields("RuleStationaryPoint", [("stability", self.stability), ("rate", self.rate),
                                                   ("unstable", self.unstable_directions),
                                                   ("neutral", self.neutral_directions), ("residual", self.residual),
                                                   ("value", self.value), ("start", self.start)])

    def leading(self, k: int = 4) -> NDArray[np.complex128]:
        """The ``k`` eigenvalues of ``I + dF/dC`` of largest modulus."""
        return self.eigenvalues[:k]

    def summary(self) -> str:
        """One line: class, residual, unstable and neutral directions, leading eigenvalues."""
        lead = ", ".join(_fmt_complex(z) for z in self.leading(3))
        val = "" if self.value is None else f", K = {self.value:.8g}"
        why = ""
        if self.stability is not Stability.ATTRACTING and self.flow_stable:
            why = f"; attracting with the rule's rates scaled below {self.step_limit:.3g}"
        return (
            f"{self.stability} (rate {self.rate:.6g}; {self.unstable_directions} unstable, "
            f"{self.neutral_directions} neutral directions{why}), |F| = {self.residual:.2e}{val}; "
            f"leading eigenvalues {lead}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (complex eigenvalues as ``[re, im]`` pairs)."""
        return {
            "C": self.C.tolist(),
            "theta": None if self.theta is None else self.theta.tolist(),
            "residual": self.residual,
            "value": self.value,
            "stability": str(self.stability),
            "unstable_directions": self.unstable_directions,
            "neutral_directions": self.neutral_directions,
            "rate": self.rate if np.isfinite(self.rate) else None,
            "steps_to_tol": self.steps_to_tol if np.isfinite(self.steps_to_tol) else None,
            "leading_eigenvalues": [[float(z.real), float(z.imag)] for z in self.leading(6)],
            "hessian": None if self.verdict is None else str(self.verdict.kind),
            "stationary_for_objective": None if self.verdict is None else self.verdict.stationary,
            "exact_jacobian": self.exact_jacobian,
            "start": self.start,
            "flow_stable": self.flow_stable,
            "step_limit": self.step_limit if np.isfinite(self.step_limit) else None,
        }


@dataclass(frozen=True)
class StartRecord:
    """What one start of the root finder did (the evidence when no root is found).

    Attributes
    ----------
    label : str
    residual : float
        The least ``|F|_F`` it reached.
    root : int or None
        Index of the root it converged to in :attr:`StationaryPoints.points`.
    iterations : int
    message : str
    """

    label: str
    residual: float
    root: int | None
    iterations: int
    message: str


@dataclass(frozen=True)
class StationaryPoints:
    """Outcome of :func:`stationary_points`: the distinct roots and what every start did.

    Iterating over it, ``len`` and indexing give the roots (:class:`RuleStationaryPoint`),
    attracting ones first, then by objective value.

    Attributes
    ----------
    points : tuple of RuleStationaryPoint
    starts : tuple of StartRecord
    complete : bool
        Every start ran to its end (False when ``time_limit`` cut the search).
    message : str
    seconds : float
        Wall time of the whole search.
    stability_seconds : float
        The part of it spent on Jacobians and eigenvalues at the roots (and judging them).
    """

    points: tuple[RuleStationaryPoint, ...]
    starts: tuple[StartRecord, ...]
    complete: bool
    message: str
    seconds: float
    stability_seconds: float = 0.0

    def __iter__(self) -> Iterator[RuleStationaryPoint]:
        return iter(self.points)

    def __len__(self) -> int:
        return len(self.points)

    def __getitem__(self, i: int) -> RuleStationaryPoint:
        return self.points[i]

    def __repr__(self) -> str:
        return repr_fields("StationaryPoints", [("points", len(self.points)), ("starts", len(self.starts)),
                                                ("complete", self.complete), ("seconds", self.seconds)])

    def _repr_html_(self) -> str:
        rows = [[k, p.stability, p.rate, p.unstable_directions, p.neutral_directions, p.residual, p.value, p.start]
                for k, p in enumerate(self.points)]
        return html_table("stationary points of the rule", ["#", "stability", "rate", "unstable", "neutral",
                                                             "|F|", "value", "found from"], rows, self.message)

    @property
    def attracting(self) -> tuple[RuleStationaryPoint, ...]:
        """The roots the mean iteration converges to from nearby."""
        return tuple(p for p in self.points if p.stability is Stability.ATTRACTING)

    @property
    def least_residual(self) -> float:
        """The least ``|F|`` any start reached."""
        return min((s.residual for s in self.starts), default=float("inf"))

    def evidence(self) -> str:
        """The least ``|F|`` each start reached, one phrase per start."""
        return "; ".join(f"{s.label}: least |F| {s.residual:.3g} after {s.iterations} iterations" for s in self.starts)


def _fmt_complex(z: complex) -> str:
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.8g}"
    return f"{z.real:.8g}{z.imag:+.3g}j"


def classify_stability(mu: NDArray[np.complex128], neutral_tol: float) -> tuple[Stability, int, int, float]:
    """Stability class, unstable and neutral counts and rate from the mean map's eigenvalues ``mu``."""
    mod = np.abs(mu)
    neutral = np.abs(mod - 1.0) <= neutral_tol
    unstable = (mod > 1.0) & ~neutral
    off = mod[~neutral]
    rate = float(np.max(off)) if off.size else 0.0
    n_unst = int(np.count_nonzero(unstable))
    stable = int(np.count_nonzero(~unstable & ~neutral))
    if n_unst == 0:
        kind = Stability.ATTRACTING
    elif stable == 0:
        kind = Stability.REPELLING
    else:
        kind = Stability.SADDLE
    return kind, n_unst, int(np.count_nonzero(neutral)), rate


# -- the public function ----------------------------------------------------------------------


def stationary_points(
    rule: Rule,
    loop: LinearLoop,
    *,
    starts: Sequence[ArrayLike] | None = None,
    seed: int = 0,
    tol: float = 1e-10,
    time_limit: float | None = None,
    random_starts: int = 3,
    objective: Objective | None = None,
    optimum_value: float | None = None,
    optimum_sigma: ArrayLike | None = None,
    max_iter: int = 25,
    labels: Sequence[str] | None = None,
    iterate_steps: int = 300,
) -> StationaryPoints:
    """The roots of a rule's mean update ``F(C) = rule.expected_update(loop, C)`` and their stability.

    Found by a damped Newton method on ``F`` (exact Jacobian for Eq. 27/29, finite differences
    otherwise; matrix-free Newton-GMRES above :data:`DENSE_MAX` parameters) that never leaves
    the rule's domain, independent of whether the mean iteration attracts.

    Parameters
    ----------
    rule : pictl.learning.Rule
    loop : pictl.LinearLoop
    starts : sequence of array_like, optional
        Controllers (or parameter vectors) to start from, tried first; every one must lie in
        the rule's domain. The default starts follow them: ``C = 0`` where it lies in the
        domain, the domain's centre (:func:`pictl.learning.rule_domain`) and
        ``random_starts`` seeded random controllers inside the domain.
    seed : int, default 0
    tol : float, default 1e-10
        A root is where ``|F(C)|_F <= tol`` (the threshold of ``find_fixed_point`` on ``|dC|``).
    time_limit : float, optional
        Seconds; at the limit the roots found so far come back with ``complete = False``.
    random_starts : int, default 3
        Seeded random controllers inside the domain, built one at a time as the search reaches
        them (a time limit stops their construction too). With ``V = 0`` no controller changes
        ``R`` and there is none.
    objective : pictl.Objective, optional
        The exact objective to value and judge the roots by; default ``rule.paired_objective``.
    optimum_value, optimum_sigma : optional
        Passed to :func:`pictl.learning.judge` (the gap and the Sigma distance to a known optimum).
    max_iter : int, default 25
        Newton iterations per start, at most :data:`MAX_ITER`.
    labels : sequence of str, optional
        Names of the given ``starts`` (default ``"start 0"``, ...).
    iterate_steps : int, default 300
        The first start is the mean iteration run this many steps from the first start that
        is not already a root (0: none), so that the roots the rule heads for are found first.

    Returns
    -------
    StationaryPoints
        The distinct roots (attracting first, then by value) and each start's record.

    Raises
    ------
    RuleDomainError, UnstableLoopError
        A given start lies outside the rule's domain.
    ShapeError, NonFiniteError
        A given start is not a finite (m, n) controller (or parameter vector).
    NoiseCovarianceError
        ``optimum_sigma`` is not a symmetric positive definite (n, n) matrix.
    AllocationError
        ``random_starts`` so large that the starts would not fit in memory.
    PictlError
        ``rule`` is not a rule, or a bad argument (``labels`` not one string per start,
        ``max_iter`` above :data:`MAX_ITER`, ...).

    Examples
    --------
    >>> import numpy as np, pictl
    >>> loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    >>> sp = pictl.learning.stationary_points(pictl.learning.eq29(0.01, 0.002), loop, random_starts=0)
    >>> str(sp[0].stability), sp[0].neutral_directions, round(sp[0].rate, 6)
    ('attracting', 1, 0.6)
    """
    check_loop(loop)
    if not isinstance(rule, Rule):
        raise PictlError(f"rule must be a pictl.learning rule (init/update/expected_update), got {type(rule).__name__}")
    tol = check_positive("tol", tol)
    seed = check_int("seed", seed, 0)
    random_starts = check_int("random_starts", random_starts, 0)
    check_allocation("random_starts (random_starts x m x n kept starts)", random_starts * loop.m * loop.n)
    max_iter = check_int("max_iter", max_iter, 1)
    if max_iter > MAX_ITER:
        raise InvalidParameterError(
            f"max_iter must be at most {MAX_ITER} (Newton iterations per start), got {describe(max_iter)}"
        )
    iterate_steps = check_int("iterate_steps", iterate_steps, 0)
    if time_limit is not None:
        time_limit = check_positive("time_limit", time_limit)
    if objective is None:
        objective = rule.paired_objective(loop)
    elif not isinstance(objective, Objective):
        raise PictlError(f"objective must be a pictl.Objective, got {type(objective).__name__}")
    if optimum_value is not None:
        optimum_value = check_real("optimum_value", optimum_value)
    if optimum_sigma is not None:
        optimum_sigma = check_optimum_sigma(loop, optimum_sigma)
    t0 = time.perf_counter()
    deadline = Deadline(time_limit)
    F = MeanMap(rule, loop)
    given: list[tuple[str, Array]] = []
    if starts is not None:
        if isinstance(starts, (str, bytes)) or not isinstance(starts, Sequence):
            raise InvalidParameterError(f"starts must be a sequence of controllers, got {type(starts).__name__}")
        names = start_labels(labels, len(starts))
        for i, (name, S) in enumerate(zip(names, starts, strict=True)):
            arr = as_real_array(f"starts[{i}]", S)
            x = F.x_of(arr, f"starts[{i}]")
            check_start(rule, loop, F.C_of(x), f"starts[{i}]")
            given.append((name, arr))
    all_starts = default_starts(rule, loop, seed, random_starts, given)
    it_start = iterated_start(F, all_starts, iterate_steps, tol, deadline) if iterate_steps else None
    if it_start is not None:
        all_starts.insert(0, it_start)
    if type(rule) is _Eq29 and F.par is None:
        try:
            near = None if it_start is None else it_start[1]
            C29 = eq29_stationary_controller(loop, rule.gamma, near)
        except PictlError:
            C29 = None
        if C29 is not None and in_domain(rule, loop, C29):
            label = "Eq. 29's closed-form family (R R^T = gamma on range V)"
            all_starts.insert(1 if it_start is not None else 0, (label, C29))
    points: list[RuleStationaryPoint] = []
    records: list[StartRecord] = []
    complete = True
    t_stab = 0.0
    for label, S in all_starts:
        if deadline.passed:
            complete = False
            break
        try:
            x0 = F.x_of(S)
        except PictlError as exc:  # a default matrix start a parameterisation cannot represent
            records.append(StartRecord(label, float("inf"), None, 0, f"not used: {exc}"))
            continue
        f0 = safe(F, x0)
        r0 = float("inf") if f0 is None else float(np.linalg.norm(f0))
        x, r, iters, msg = solve_root(F, x0, tol, max_iter, deadline)
        if msg == "time limit":
            complete = False
        idx: int | None = None
        if r <= tol:
            C = F.C_of(x)
            Sig = stationary_covariance(loop.closed_loop(C), loop.noise_covariance)
            for k, pt in enumerate(points):
                if not _distinct(C, pt.C, loop, Sig, pt.Sigma):
                    idx = k
                    break
            if idx is None:
                if deadline.passed:
                    complete = False
                    records.append(StartRecord(label, r, None, iters, msg + "; stability not computed (time limit)"))
                    break
                ts = time.perf_counter()
                points.append(_describe(F, x, r, r0, tol, label, objective, optimum_value, optimum_sigma, Sig))
                t_stab += time.perf_counter() - ts
                idx = len(points) - 1
        records.append(StartRecord(label, r, idx, iters, msg))
    pts, recs = _ordered(points, records)
    seconds = time.perf_counter() - t0
    message = _summary(pts, recs) if all_starts else rule_domain(rule, loop).message
    if not complete:
        message += f"; the time limit ({time_limit:g} s) stopped the search after {len(records)} start(s)"
    return StationaryPoints(tuple(pts), tuple(recs), complete, message, seconds, t_stab)


def _ordered(
    points: Sequence[RuleStationaryPoint], records: Sequence[StartRecord]
) -> tuple[list[RuleStationaryPoint], list[StartRecord]]:
    """Attracting points first, then by value; the records' root indices follow."""
    order = sorted(
        range(len(points)),
        key=lambda k: (points[k].stability is not Stability.ATTRACTING, -(points[k].value or 0.0)),
    )
    remap = {old: new for new, old in enumerate(order)}
    recs = [
        StartRecord(s.label, s.residual, None if s.root is None else remap[s.root], s.iterations, s.message)
        for s in records
    ]
    return [points[k] for k in order], recs


def _summary(points: Sequence[RuleStationaryPoint], records: Sequence[StartRecord]) -> str:
    if points:
        counts = [(k, sum(p.stability is k for p in points)) for k in Stability]
        kinds = ", ".join(f"{c} {k}" for k, c in counts if c)
        return f"{len(points)} stationary point(s) ({kinds}) from {len(records)} start(s)"
    return f"no stationary point found ({len(records)} start(s)): " + "; ".join(
        f"{s.label}: least |F| {s.residual:.3g}" for s in records
    )


def merge_stationary_points(a: StationaryPoints, b: StationaryPoints, loop: LinearLoop) -> StationaryPoints:
    """The union of two searches on the same rule and loop: points told apart on ``Sigma`` and ``R R^T``."""
    points = list(a.points)
    where: dict[int, int] = {}
    for k, p in enumerate(b.points):
        match = next((i for i, q in enumerate(points) if not _distinct(p.C, q.C, loop, p.Sigma, q.Sigma)), None)
        if match is None:
            points.append(p)
            match = len(points) - 1
        where[k] = match
    records = list(a.starts) + [
        StartRecord(s.label, s.residual, None if s.root is None else where[s.root], s.iterations, s.message)
        for s in b.starts
    ]
    pts, recs = _ordered(points, records)
    complete = a.complete and b.complete
    message = _summary(pts, recs)
    for part in (a, b):
        if not part.complete:
            message += "; " + part.message.split("; ")[-1]
    return StationaryPoints(tuple(pts), tuple(recs), complete, message, a.seconds + b.seconds,
                            a.stability_seconds + b.stability_seconds)


def _distinct(a: Array, b: Array, loop: LinearLoop, Sa: Array, Sb: Array) -> bool:
    """Two roots differ in ``Sigma`` (relative) or in ``R R^T`` (absolute: its eigenvalues lie in [0, 1))."""
    Ra, Rb = loop.closed_loop(a), loop.closed_loop(b)
    ds = float(np.linalg.norm(Sa - Sb)) / max(float(np.linalg.norm(Sb)), 1e-300)
    dr = float(np.linalg.norm(Ra @ Ra.T - Rb @ Rb.T)) / max(1.0, float(np.linalg.norm(Rb @ Rb.T)))
    return ds > 1e-6 or dr > 1e-6


def _describe(
    F: MeanMap,
    x: Array,
    r: float,
    r0: float,
    tol: float,
    label: str,
    objective: Objective | None,
    optimum_value: float | None,
    optimum_sigma: ArrayLike | None,
    Sigma: Array,
) -> RuleStationaryPoint:
    loop = F.loop
    f = F(x)
    mu, vecs, ntol = spectrum(F, x, f)
    kind, n_unst, n_neut, rate = classify_stability(mu, ntol)
    mod = np.abs(mu)
    unst = np.flatnonzero((mod > 1.0) & (np.abs(mod - 1.0) > ntol))
    shape = (x.size,) if F.par is not None else (loop.m, loop.n)
    modes = np.empty((unst.size,) + shape)
    for k, j in enumerate(unst):
        v = np.real(vecs[:, j])
        if float(np.linalg.norm(v)) < 1e-8:
            v = np.imag(vecs[:, j])
        modes[k] = (v / max(float(np.linalg.norm(v)), 1e-300)).reshape(shape)
    C = F.C_of(x)
    verdict = None
    value = None
    if objective is not None:
        verdict = judge(
            loop,
            objective,
            x if F.par is not None else C,
            optimum_value=optimum_value,
            optimum_sigma=optimum_sigma,
            parameterization=F.par,
        )
        value = verdict.value
    nu = mu[np.abs(mod - 1.0) > ntol] - 1.0
    flow_stable = bool(np.all(nu.real < 0.0))
    step_limit = float(np.min(-2.0 * nu.real / np.abs(nu) ** 2)) if (flow_stable and nu.size) else float("inf")
    if not flow_stable:
        step_limit = 0.0
    steps = float("inf")
    if kind is Stability.ATTRACTING and 0.0 < rate < 1.0:
        steps = max(0.0, float(np.log(tol / max(r0, tol)) / np.log(rate)))
    elif kind is Stability.ATTRACTING and rate == 0.0:
        steps = 1.0
    return RuleStationaryPoint(
        C=C.copy(),
        theta=None if F.par is None else x.copy(),
        residual=r,
        value=value,
        verdict=verdict,
        stability=kind,
        eigenvalues=mu,
        unstable_directions=n_unst,
        neutral_directions=n_neut,
        unstable_modes=modes,
        rate=rate,
        neutral_tol=ntol,
        steps_to_tol=steps,
        exact_jacobian=F.exact,
        start=label,
        Sigma=Sigma,
        flow_stable=flow_stable,
        step_limit=step_limit,
    )
