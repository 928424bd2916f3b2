"""The weights of an objective, read once: :class:`Weights` (``Objective.weights()``).

An objective is a linear combination of terms. Its weights, in the sign convention of the paper
(Eq. 28, 32: penalties enter with a minus sign),

    K = sum_tau w_tau PI(tau) - lam StatePower() - mu MotorPower() + decay WeightDecay(),

are what the solvers and the diagnostics need to know about it: the PI weight per lead time, the
penalties ``lam`` and ``mu`` (>= 0 for a penalty, < 0 for a bonus), the weight-decay weight, the
terms of no known kind, and whether the convex route (``w PI(1) - lam StatePower() - mu
MotorPower()`` with ``w, lam, mu >= 0``) can pose the objective, with a readable reason when not.
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pictl._errors import InvalidParameterError
from pictl.checks import check_int, check_real, check_tau

if TYPE_CHECKING:  # pragma: no cover - the terms name their kind (Term.kind), so nothing is imported
    from pictl.objectives import Objective, Term

__all__ = ["Weights", "weights_of"]

#: The penalty terms in the order their signs are checked and reported.
PENALTIES = ("StatePower", "MotorPower", "WeightDecay")


@dataclass(frozen=True)
class Weights:
    """The weights of an objective by kind of term (see :meth:`pictl.Objective.weights`).

    Parameters
    ----------
    pi : mapping of int to float
        Total weight of ``PI(tau)`` for each lead time ``tau`` present, in order of first appearance.
    state, motor, decay : float
        Total signed weights of ``StatePower()``, ``MotorPower()`` and ``WeightDecay()`` as written in
        the objective (a penalty has a negative weight).
    unknown : tuple of Term
        Terms of no kind above (a user's own :class:`pictl.Term`), in the objective's order.
    outside_convex : tuple of Term
        Terms the convex route cannot pose (``PI(tau)`` with ``tau > 1``, ``WeightDecay()`` and the
        unknown terms), in the objective's order.

    Examples
    --------
    >>> import pictl
    >>> wts = (2 * pictl.PI() + pictl.PI(3) - 0.1 * pictl.StatePower()).weights()
    >>> wts.w, wts.lam, wts.mu, dict(wts.pi)
    (2.0, 0.1, 0.0, {1: 2.0, 3: 1.0})
    >>> print(wts.convex_reason)  # doctest: +ELLIPSIS
    PI(tau=3): the convex route covers the one-step PI only ...
    """

    pi: Mapping[int, float] = field(default_factory=dict)
    state: float = 0.0
    motor: float = 0.0
    decay: float = 0.0
    unknown: tuple[Term, ...] = ()
    outside_convex: tuple[Term, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.pi, Mapping):
            raise InvalidParameterError(f"Weights: pi must be a mapping lead time -> weight, got {self.pi!r:.40}")
        pi = {check_tau(tau): check_real(f"Weights: pi[{tau!r:.20}]", w) for tau, w in self.pi.items()}
        object.__setattr__(self, "pi", types.MappingProxyType(pi))
        for name in ("state", "motor", "decay"):
            object.__setattr__(self, name, check_real(f"Weights: {name}", getattr(self, name)))

    def __hash__(self) -> int:
        return hash((tuple(self.pi.items()), self.state, self.motor, self.decay, self.unknown, self.outside_convex))

    # -- the weights in the sign convention K = w PI - lam StatePower - mu MotorPower ------------
    @property
    def w(self) -> float:
        """Weight of the one-step ``PI()`` (0 if absent)."""
        return float(self.pi.get(1, 0.0))

    @property
    def pi_total(self) -> float:
        """Sum of the PI weights over every lead time."""
        return float(sum(self.pi.values()))

    @property
    def lam(self) -> float:
        """State-power penalty: the objective has ``- lam * StatePower()`` (``lam < 0`` is a bonus)."""
        return 0.0 - self.state

    @property
    def mu(self) -> float:
        """Motor-power penalty: the objective has ``- mu * MotorPower()`` (``mu < 0`` is a bonus)."""
        return 0.0 - self.motor

    @property
    def tau_max(self) -> int:
        """Largest lead time of a PI term (1 without PI terms)."""
        return max(self.pi, default=1)

    def pi_by_tau(self, tau_max: int | None = None) -> tuple[float, ...]:
        """Weights of ``PI(1), ..., PI(tau_max)`` (0 for a lead time that is absent).

        Parameters
        ----------
        tau_max : int, optional
            Number of lead times; default :attr:`tau_max`.

        Returns
        -------
        tuple of float
        """
        top = self.tau_max if tau_max is None else check_int("tau_max", tau_max, 0)
        return tuple(float(self.pi.get(tau, 0.0)) for tau in range(1, top + 1))

    # -- the sign rule and the convex route -----------------------------------------------------
    @property
    def bonuses(self) -> tuple[tuple[str, float], ...]:
        """Penalty terms with a positive weight (a bonus, not a penalty): ``((name, weight), ...)``.

        In the order StatePower, MotorPower, WeightDecay.
        """
        signed = dict(zip(PENALTIES, (self.state, self.motor, self.decay), strict=True))
        return tuple((name, w) for name, w in signed.items() if w > 0.0)

    @property
    def convex_reasons(self) -> tuple[str, ...]:
        """Why the convex route cannot pose the objective, one reason per obstacle (empty if it can).

        The route poses ``w PI() - lam StatePower() - mu MotorPower()`` with ``w, lam, mu >= 0``
        (``docs/math.md``): one reason for each term outside that family, in the objective's order,
        then one for each weight of the wrong sign (a negative total PI weight, a bonus on
        StatePower, a bonus on MotorPower).
        """
        reasons = [_outside_reason(t) for t in self.outside_convex]
        if self.pi_total < 0:
            reasons.append(
                f"a negative weight on PI ({self.pi_total:g}) asks to minimise a log-determinant, which is not concave"
            )
        if self.lam < 0:
            reasons.append(
                f"a positive weight on StatePower ({-self.lam:g}) is a bonus, not a penalty: the objective is then "
                "not concave in Sigma (penalty weights must be >= 0)"
            )
        if self.mu < 0:
            reasons.append(
                f"a positive weight on MotorPower ({-self.mu:g}) is a bonus, not a penalty: the relaxation needs "
                "penalty weights >= 0"
            )
        return tuple(reasons)

    @property
    def convex_reason(self) -> str | None:
        """:attr:`convex_reasons` joined by ``"; "``, or None when the convex route can pose the objective."""
        reasons = self.convex_reasons
        return "; ".join(reasons) if reasons else None


def _outside_reason(term: Term) -> str:
    if term.kind == "pi":
        return (
            f"{term!r}: the convex route covers the one-step PI only (the tau-step PI, Eq. 36, "
            "is not a concave function of Sigma alone); use the casadi backend"
        )
    if term.kind == "decay":
        return (
            "WeightDecay (Tr C^T C, Eq. 32) is not a function of Sigma and has no convex "
            "reformulation here; use the casadi backend"
        )
    return f"the convex route does not know the term {term!r}"


def weights_of(objective: Objective) -> Weights:
    """Read the weights of ``objective`` (the one reader; :meth:`pictl.Objective.weights` calls it).

    Parameters
    ----------
    objective : Objective

    Returns
    -------
    Weights
    """
    pi: dict[int, float] = {}
    signed = dict.fromkeys(PENALTIES, 0.0)
    unknown: list[Term] = []
    outside: list[Term] = []
    for w, term in objective.terms:
        kind = getattr(term, "kind", None)
        if kind == "pi":
            tau = int(term.tau)  # type: ignore[attr-defined]
            pi[tau] = pi.get(tau, 0.0) + float(w)
            if tau != 1:
                outside.append(term)
        elif kind == "state":
            signed["StatePower"] += float(w)
        elif kind == "motor":
            signed["MotorPower"] += float(w)
        elif kind == "decay":
            signed["WeightDecay"] += float(w)
            outside.append(term)
        else:
            unknown.append(term)
            outside.append(term)
    return Weights(pi, signed["StatePower"], signed["MotorPower"], signed["WeightDecay"], tuple(unknown),
                   tuple(outside))
