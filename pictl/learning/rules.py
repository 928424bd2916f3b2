"""Learning rules for the controller ``C`` (Sec 6), optax style with explicit ascent.

A rule is a small stateless object built by a factory below (the classes behind the
factories are private; all share one form, :class:`pictl.learning._rule_base._Rule`);
its typed state travels separately, and every update is an ascent step, ``C <- C + dC``::

    rule = eq29(eps=0.01, lam=0.002)
    state = rule.init(C0)
    dC, state = rule.update(state, obs)       # obs: Observation of one step
    dC_mean = rule.expected_update(loop, C)   # deterministic (mean) update

Rules provided (``R = T + V C``, ``Q = I - R R^T``, ``gamma = 1 - lam/eps``), each
with its paired exact objective ``K`` (``expected_update = eps grad K`` where ``R`` is
normal and ``D = sigma^2 I``):

- ``gradient_ascent(K, eps)``: ``dC = eps dK/dC`` (exact adjoint gradient), or
  ``dtheta = eps dK/dtheta`` with a parameterisation; paired with ``K`` itself, everywhere.
- ``eq27(eps)``: ``dC = eps V^T Q^{-1} R`` (Eq. 27); ``K = PI()``.
- ``eq29(eps, lam)``: ``dC = eps V^T Q^{-2} (gamma I - R R^T) R`` (Eq. 29);
  ``K = PI() - lam/(2 eps sigma^2) StatePower()``.
- ``eq30(eps)``: ``dC = eps V^T s s^T R`` (Eq. 30, stochastic); ``K = sigma^2 PI()``.
- ``eq31(eps)``: ``dC_ij = eps a~_i s~_j`` with ``a~ = V^T s``, ``s~ = R^T s`` (Eq. 31,
  Hebbian); ``K = sigma^2 PI()``.
- ``eq32(eps, lam)``: Eq. 30 ``- lam C`` (weight decay, Eq. 32);
  ``K = sigma^2 PI() - lam/(2 eps) WeightDecay()``.
- ``normalized(rule, norm)``: the rule's step, then ``C <- norm C / |C|_F`` (Sec 6.3);
  no paired objective (a projected rule).
- ``frozen()``: ``dC = 0`` (a constant controller, for baselines); none.

``sigma^2 = Tr D / n``. The pairings are exact where ``R`` is normal and
``D = sigma^2 I`` (then Eq. 19/20 are exact and so are their gradients); elsewhere
Eq. 27/29/30 follow the gradient of Eq. 20, not of the exact PI (see
``docs/math.md``, erratum to Eq. 19/20), and :func:`pictl.learning.judge` shows how far.

Derivations. With ``Q = I - R R^T``, ``d(-1/2 ln det Q)/dR = Q^{-1} R`` and
``d Tr Q^{-1}/dR = 2 Q^{-2} R`` (Appendix 8.2), so
``eps [Q^{-1} R - lam/(2 eps sigma^2) 2 sigma^2 Q^{-2} R] = eps Q^{-2}(gamma I - R R^T) R``
(Eq. 29). At a normal ``R`` with ``D = sigma^2 I`` the exact gradients coincide:
the adjoint ``P = R^T P R + Sigma^{-1}`` is ``I / sigma^2`` and ``dI/dR = P R Sigma =
Q^{-1} R``; likewise ``d Tr Sigma/dR = 2 sigma^2 Q^{-2} R``. Eq. 30 replaces
``Q^{-1} = Sigma / sigma^2`` by the sample ``s s^T`` (sigma^2 absorbed into eps),
so its mean is ``eps V^T Sigma R = eps sigma^2 dI/dC``.

Notes on the paper's text. Sec 6.2.1 writes ``(I - R R^T) = Sigma_s D^{-1}``; Eq. 19
gives ``(I - R R^T)^{-1} = Sigma_s D^{-1}``. Sec 6.2.2 writes ``s~ = C^T a~ = R^T s``,
which holds for its two-layer network without world dynamics (``T = 0``); in general
``s~ = R^T s = T^T s + C^T a~`` (used here). Without a penalty (Eq. 27, 30, 31) the
PI has no maximum: the rules drive ``R`` to the stability boundary.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from pictl._errors import InvalidParameterError
from pictl.checks import describe
from pictl.controllers import Parameterization
from pictl.learning._other_rules import _Frozen, _GradientAscent, _Normalized
from pictl.learning._paper_rules import _Eq27, _Eq29, _Eq30, _Eq31, _Eq32
from pictl.learning._rule_base import Rule, noise_scale
from pictl.objectives import Objective

__all__ = [
    "Rule",
    "gradient_ascent",
    "eq27",
    "eq29",
    "eq30",
    "eq31",
    "eq32",
    "normalized",
    "frozen",
    "RULES",
    "make_rule",
    "noise_scale",
]


# -- constructors and registry ----------------------------------------------------------------


def gradient_ascent(
    objective: Objective, eps: float, parameterization: Parameterization | None = None
) -> _GradientAscent:
    """Exact gradient ascent ``dC = eps dK/dC`` on ``objective`` (or on ``theta`` of a parameterisation)."""
    return _GradientAscent(objective, eps, parameterization)


def eq27(eps: float) -> _Eq27:
    """Eq. 27, ``dC = eps V^T (I - R R^T)^{-1} R``."""
    return _Eq27(eps)


def eq29(eps: float, lam: float) -> _Eq29:
    """Eq. 29, ``dC = eps V^T (I - R R^T)^{-2} (gamma I - R R^T) R`` with ``gamma = 1 - lam/eps``, ``0 < lam < eps``."""
    return _Eq29(eps, lam)


def eq30(eps: float) -> _Eq30:
    """Eq. 30, ``dC = eps V^T s s^T R`` (stochastic, no inverse)."""
    return _Eq30(eps)


def eq31(eps: float) -> _Eq31:
    """Eq. 31, the Hebbian form ``dC = eps a~ s~^T`` of Eq. 30."""
    return _Eq31(eps)


def eq32(eps: float, lam: float) -> _Eq32:
    """Eq. 30 with the weight decay of Eq. 32: ``dC = eps V^T s s^T R - lam C``."""
    return _Eq32(eps, lam)


def normalized(rule: Rule, norm: float) -> _Normalized:
    """Sec 6.3: ``rule`` followed by rescaling ``C`` to Frobenius norm ``norm``."""
    return _Normalized(rule, norm)


def frozen() -> _Frozen:
    """A rule that never changes ``C``."""
    return _Frozen()


#: Rule constructors by name, as used by loop files (``[rule] name = "eq29", eps = 0.01, lam = 0.002``).
RULES: dict[str, Callable[..., Any]] = {
    "eq27": eq27,
    "eq29": eq29,
    "eq30": eq30,
    "eq31": eq31,
    "eq32": eq32,
    "gradient": gradient_ascent,
    "normalized": normalized,
    "frozen": frozen,
}


def make_rule(spec: Mapping[str, Any]) -> Rule:
    """Build a rule from a mapping such as ``{"name": "eq29", "eps": 0.01, "lam": 0.002}``.

    ``{"name": "normalized", "rule": {...}, "norm": 1.0}`` nests. For ``"gradient"``
    the ``objective`` entry must be a :class:`pictl.Objective`.

    Raises
    ------
    InvalidParameterError
        A name that is not a string or not a known rule, or arguments the constructor does not take.
    """
    if not isinstance(spec, Mapping) or "name" not in spec:
        raise InvalidParameterError(f"a rule spec must be a mapping with a 'name' key, got {spec!r}")
    kwargs = dict(spec)
    name = kwargs.pop("name")
    if not isinstance(name, str) or name not in RULES:
        if isinstance(name, str):
            what = f"unknown rule name {name!r:.60}"
        else:
            what = f"the rule name must be a string, got {describe(name)}"
        raise InvalidParameterError(f"{what}; expected one of {sorted(RULES)}")
    if name == "normalized" and isinstance(kwargs.get("rule"), Mapping):
        kwargs["rule"] = make_rule(kwargs["rule"])
    try:
        rule: Rule = RULES[name](**kwargs)
    except TypeError as exc:
        raise InvalidParameterError(f"rule {name!r}: {exc}") from None
    return rule
