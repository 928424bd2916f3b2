"""Where a learning rule is defined, decided before any step is taken.

Every rule needs a stable closed loop ``R = T + V C`` (Eq. 13). The isotropic rules Eq. 27
and Eq. 29 need more: ``(I - R R^T)^{-1}`` must exist and be positive, i.e. every eigenvalue
of ``R R^T`` below 1, ``|R|_2 < 1`` (Sec 6.1). That set is convex in ``C`` and has a closed
form for its best point: with ``W`` an orthonormal basis of ``range(V)^perp``, the rows
``W^T R = W^T T`` do not depend on ``C``, so ``|R|_2 >= |W^T T|_2`` for every controller, with
equality at ``C = -V^+ T`` (``R = W W^T T``). The domain is empty exactly when
``|W^T T|_2 >= 1``, a fact known from one SVD, in milliseconds.

:func:`rule_domain` describes the domain on a loop (kind, floor, a controller inside, empty or
not); :func:`domain_margin` measures a controller's distance to its edge; :func:`check_start`
raises :class:`pictl.RuleDomainError` at once for a start outside it.

The contractive domain is open, and at its edge ``(I - R R^T)^{-1}`` blows up: a margin
``1 - |R|_2^2`` at the rounding level (:func:`edge_tolerance`, ``64 n`` units of roundoff relative
to the scale of ``R R^T``, which is 1 at the edge) is indistinguishable from 0 and counts as
outside, for the rules' mean updates (which raise), their online updates (skipped) and
:func:`in_domain` alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, RuleDomainError, UnstableLoopError
from pictl.controllability import stabilizing_controller, uncontrollable_modes
from pictl.learning._checks import check_loop
from pictl.learning._rule_base import Rule
from pictl.loop import LinearLoop
from pictl.stability import spectral_radius

__all__ = [
    "DomainKind",
    "RuleDomain",
    "rule_domain",
    "domain_kind",
    "domain_margin",
    "contractive_margin",
    "edge_tolerance",
    "in_domain",
    "inside_of",
    "check_start",
    "EDGE_RTOL",
]

Array = NDArray[np.float64]

#: Units of roundoff per dimension in :func:`edge_tolerance` (relative to the scale of ``R R^T``).
EDGE_RTOL = 64.0 * float(np.finfo(float).eps)


class DomainKind(StrEnum):
    """The set of controllers on which a rule's mean update is defined."""

    #: The closed loop is stable: spectral radius of ``R`` below 1 (every rule, Eq. 13).
    STABLE = "stable loop"
    #: Every eigenvalue of ``R R^T`` below 1, ``|R|_2 < 1`` (Eq. 27, 29; Sec 6.1).
    CONTRACTIVE = "contractive loop"


@dataclass(frozen=True)
class RuleDomain:
    """A rule's domain on one loop (:func:`rule_domain`).

    Attributes
    ----------
    kind : DomainKind
    measure : str
        What :func:`domain_margin` measures: ``"largest eigenvalue of R R^T"`` or
        ``"spectral radius of R"`` (the domain is where it is below 1).
    floor : float
        The least value of that measure over all controllers: ``|W^T T|_2^2`` for the
        contractive domain (``W`` an orthonormal basis of ``range(V)^perp``), the largest
        modulus of an uncontrollable mode for the stable one (0 if there is none).
    empty : bool
        ``floor >= 1`` (for the contractive domain: within :func:`edge_tolerance` of 1): no
        controller lies in the domain.
    center : ndarray, shape (m, n), or None
        A controller inside (None when empty): ``-V^+ T`` (the least ``|R|_2``) for the
        contractive domain, :func:`pictl.stabilizing_controller` for the stable one.
    message : str
        One sentence for the user.
    """

    kind: DomainKind
    measure: str
    floor: float
    empty: bool
    center: Array | None
    message: str


def _check_rule(rule: object) -> None:
    if not isinstance(rule, Rule):
        from pictl.learning.rules import RULES  # here, not at the top: rules imports this module

        hint = ""
        if isinstance(rule, str) and rule in RULES:
            hint = f"; a rule's name is not a rule: build one with pictl.learning.{rule}(...) or make_rule"
        raise InvalidParameterError(
            f"rule must be a pictl.learning rule (init/update/expected_update), got {type(rule).__name__} "
            f"{rule!r:.40}{hint}"
        )


def edge_tolerance(n: int) -> float:
    """The least margin ``1 - |R|_2^2`` that counts as inside the contractive domain of an ``n``-state loop.

    ``64 n`` units of roundoff: forming ``R R^T`` and factorising ``I - R R^T`` err by about ``n``
    units relative to the scale of ``R R^T`` (1 at the edge), so a smaller margin cannot be told
    from 0 and ``(I - R R^T)^{-1}`` would be dominated by rounding.
    """
    return EDGE_RTOL * max(int(n), 1)


def contractive_margin(R: Array) -> Array:
    """``1 - |R|_2^2`` of a closed loop or of each of a stack ``(..., n, n)`` (the contractive domain's measure)."""
    return np.asarray(1.0 - np.linalg.norm(R, 2, axis=(-2, -1)) ** 2, dtype=np.float64)


def domain_kind(rule: object) -> DomainKind:
    """The kind of domain of ``rule`` (a rule without a declared one needs a stable loop)."""
    hook = getattr(rule, "_domain_kind", None)
    kind = hook() if callable(hook) else DomainKind.STABLE
    return DomainKind(kind)


def _measure(kind: DomainKind) -> str:
    return "largest eigenvalue of R R^T" if kind is DomainKind.CONTRACTIVE else "spectral radius of R"


def rule_domain(rule: object, loop: LinearLoop) -> RuleDomain:
    """Describe where ``rule`` is defined on ``loop``.

    Parameters
    ----------
    rule : pictl.learning.Rule
    loop : pictl.LinearLoop

    Returns
    -------
    RuleDomain

    Raises
    ------
    InvalidParameterError
        ``rule`` is not a rule (a rule's name is not one: build it with its factory) or ``loop``
        not a :class:`pictl.LinearLoop`.

    Examples
    --------
    >>> import numpy as np, pictl
    >>> loop = pictl.LinearLoop(np.diag([0.5, 1.2]), np.array([[1.0], [0.0]]), np.eye(2))
    >>> d = pictl.learning.rule_domain(pictl.learning.eq29(0.01, 0.002), loop)
    >>> d.empty, round(d.floor, 6)
    (True, 1.44)
    """
    _check_rule(rule)
    check_loop(loop)
    kind = domain_kind(rule)
    T, V = loop.T, loop.V
    if kind is DomainKind.CONTRACTIVE:
        U, s, _ = np.linalg.svd(V, full_matrices=True)
        r = int(np.sum(s > 1e-12 * max(1.0, float(s[0]) if s.size else 1.0)))
        W = U[:, r:]
        WT = W.T @ T
        floor = float(np.linalg.norm(WT, 2)) ** 2 if WT.size else 0.0
        empty = not 1.0 - floor > edge_tolerance(loop.n)  # a floor within rounding of 1 leaves no inside
        center = None if empty else -np.linalg.pinv(V) @ T
        if empty:
            message = (
                f"every controller gives R R^T an eigenvalue >= {floor:.6g}: the rows of R outside range(V) are "
                f"rows of T and |W T|_2 = {np.sqrt(floor):.6g} {'>= 1' if floor >= 1.0 else 'within rounding of 1'} "
                "(W an orthonormal basis of range(V)^perp), "
                "so the rule (defined while all eigenvalues of R R^T are below 1, Sec 6.1) is undefined on this loop"
            )
        else:
            message = f"defined where all eigenvalues of R R^T are below 1; the least largest eigenvalue is {floor:.6g}"
        return RuleDomain(kind, _measure(kind), floor, empty, center, message)
    modes = uncontrollable_modes(loop)
    floor = float(np.max(np.abs(modes))) if modes.size else 0.0
    C = stabilizing_controller(loop)
    empty = C is None
    message = (
        f"no controller stabilises the loop (an uncontrollable mode of modulus {floor:.6g} >= 1)"
        if empty
        else "defined where the closed loop T + V C is stable"
    )
    return RuleDomain(kind, _measure(kind), floor, empty, C, message)


def domain_margin(rule: object, loop: LinearLoop, C: ArrayLike) -> float:
    """``1 - measure(C)``: positive inside the rule's domain, the distance of the measure to its edge.

    The measure is the largest eigenvalue of ``R R^T`` (Eq. 27, 29) or the spectral radius of
    ``R`` (every other rule). For Eq. 27/29 a margin up to :func:`edge_tolerance` (rounding level)
    counts as outside: :func:`in_domain` says whether ``C`` lies inside.

    Raises
    ------
    InvalidParameterError
        ``rule`` is not a rule or ``loop`` not a :class:`pictl.LinearLoop`.
    ShapeError, NonFiniteError
        ``C`` is not a finite (m, n) controller.
    """
    _check_rule(rule)
    check_loop(loop)
    R = loop.closed_loop(C)
    if domain_kind(rule) is DomainKind.CONTRACTIVE:
        return float(contractive_margin(R))
    return 1.0 - float(spectral_radius(R))


def in_domain(rule: object, loop: LinearLoop, C: ArrayLike) -> bool:
    """Whether ``C`` lies in ``rule``'s domain: margin above :func:`edge_tolerance` (Eq. 27/29) or above 0.

    Raises as :func:`domain_margin` does.
    """
    _check_rule(rule)
    check_loop(loop)
    return inside_of(domain_kind(rule), loop, loop.check_controller(C))


def inside_of(kind: DomainKind, loop: LinearLoop, C: Array) -> bool:
    """:func:`in_domain` for a known kind and a checked controller (no argument checks: for inner loops)."""
    R = loop.T + loop.V @ C
    if kind is DomainKind.CONTRACTIVE:
        return float(contractive_margin(R)) > edge_tolerance(loop.n)
    return float(spectral_radius(R)) < 1.0


def check_start(rule: object, loop: LinearLoop, C0: ArrayLike, name: str = "C0") -> None:
    """Raise at once when the start ``C0`` lies outside ``rule``'s domain.

    Raises
    ------
    UnstableLoopError
        ``T + V C0`` is unstable.
    RuleDomainError
        Eq. 27/29: ``R R^T`` has an eigenvalue >= 1 at ``C0``, or within :func:`edge_tolerance`
        of 1 (the message says whether any controller would do, with the floor of :func:`rule_domain`).
    InvalidParameterError
        ``rule`` is not a rule or ``loop`` not a :class:`pictl.LinearLoop`.
    """
    _check_rule(rule)
    check_loop(loop)
    C = loop.check_controller(C0, name)
    R = loop.closed_loop(C)
    rho = float(spectral_radius(R))
    if not rho < 1.0:
        raise UnstableLoopError(
            f"{name} makes the closed loop T + V {name} unstable (spectral radius {rho:.6g} >= 1): "
            f"start from a stable {name}",
            rho,
        )
    if domain_kind(rule) is not DomainKind.CONTRACTIVE:
        return
    margin = float(contractive_margin(R))
    tol = edge_tolerance(loop.n)
    if margin > tol:
        return
    top = 1.0 - margin
    dom = rule_domain(rule, loop)
    where = (
        dom.message
        if dom.empty
        else f"controllers inside exist (for example -V^+ T, largest eigenvalue {dom.floor:.6g})"
    )
    name_of = getattr(rule, "name", type(rule).__name__)
    what = f"{top:.6g} >= 1" if margin <= 0.0 else f"1 - {margin:.3g}, within rounding ({tol:.3g}) of 1,"
    raise RuleDomainError(
        f"{name} lies outside the domain of {name_of}: R R^T has the eigenvalue {what} there; {where}",
        top,
        dom.floor,
    )
