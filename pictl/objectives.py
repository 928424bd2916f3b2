"""Objectives as small composable expressions (Eq. 16, 28, 32, 36).

Terms: :class:`PI` (one- or tau-step predictive information), :class:`StatePower`
(``Tr Sigma``, the penalty of Eq. 28), :class:`MotorPower` (``E|a|^2``) and
:class:`WeightDecay` (``Tr C^T C``, Eq. 32). They combine linearly::

    K = pictl.PI() - 0.1 * pictl.StatePower()

Every objective has an exact ``value(loop, C)`` and ``gradient(loop, C)`` with
respect to ``C`` (adjoint Lyapunov method, one Schur factorisation for both
solves) and ``parameter_gradient`` for a parameterised controller. A term compared
with a number, ``pictl.StatePower() <= 2.0``, is a :class:`Budget` for the solvers.
"""

from __future__ import annotations

import numbers
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError
from pictl._lazy import sla
from pictl.checks import check_nonnegative, check_parameterization, check_tau
from pictl.controllers import Parameterization
from pictl.evaluation import LoopEvaluation
from pictl.hessian import (
    HessianAtPoint,
    Linearization,
    accumulate_linearizations,
    motor_power_linearization,
    parameter_product,
    pi_tau_linearization,
)
from pictl.loop import LinearLoop
from pictl.weights import Weights, weights_of

__all__ = [
    "Objective",
    "Term",
    "PI",
    "StatePower",
    "MotorPower",
    "WeightDecay",
    "Combination",
    "Budget",
]

Array = NDArray[np.float64]
# value, sigma_bar (Schur), R_bar (Schur), C_bar; None stands for a zero cotangent
_Contribution = tuple[float, "Array | None", "Array | None", "Array | None"]


def _accumulate(acc: Array | None, w: float, x: Array | None) -> Array | None:
    if x is None:
        return acc
    if acc is None:
        return w * x
    acc += w * x
    return acc


def _check_weight(w: object) -> float:
    try:
        ok = not isinstance(w, bool) and isinstance(w, numbers.Real) and bool(np.isfinite(float(w)))
    except OverflowError:  # an int beyond the float range
        ok = False
    if not ok:
        raise InvalidParameterError(f"objective weights must be finite real numbers, got {w!r:.40}")
    return float(w)  # type: ignore[arg-type]


def _evaluation(ev: object) -> LoopEvaluation:
    """``ev`` if it is a :class:`LoopEvaluation`, else :class:`InvalidParameterError`."""
    if not isinstance(ev, LoopEvaluation):
        raise InvalidParameterError(f"ev must be a pictl.LoopEvaluation (pictl.evaluate(loop, C)), got "
                                    f"{type(ev).__name__}")
    return ev


class Objective(ABC):
    """A differentiable scalar function of the controller ``C`` of a loop (to maximise)."""

    @property
    @abstractmethod
    def terms(self) -> tuple[tuple[float, Term], ...]:
        """The objective as a linear combination ``((weight, term), ...)``."""

    # -- evaluation ----------------------------------------------------------
    def _contribute(self, ev: LoopEvaluation, need_grad: bool) -> _Contribution:
        val = 0.0
        sb: Array | None = None
        rb: Array | None = None
        cb: Array | None = None
        for w, term in self.terms:
            v, s, r, c = term._contribute(ev, need_grad)
            val += w * v
            if need_grad:
                sb = _accumulate(sb, w, s)
                rb = _accumulate(rb, w, r)
                cb = _accumulate(cb, w, c)
        return val, sb, rb, cb

    def value(self, loop: LinearLoop, C: ArrayLike) -> float:
        """Exact value of the objective at controller ``C``.

        Parameters
        ----------
        loop : LinearLoop
            World and noise.
        C : array_like, shape (m, n)
            Controller.

        Returns
        -------
        float

        Raises
        ------
        ShapeError, NonFiniteError
            ``C`` has the wrong shape or non-finite entries.
        UnstableLoopError
            If ``R = T + V C`` has spectral radius >= 1.
        """
        return self.evaluate(LoopEvaluation(loop, C))

    def evaluate(self, ev: LoopEvaluation) -> float:
        """Value on a precomputed :class:`LoopEvaluation`."""
        return float(self._contribute(_evaluation(ev), False)[0])

    def value_and_gradient(self, loop: LinearLoop, C: ArrayLike) -> tuple[float, Array]:
        """Exact value and gradient ``dK/dC`` in one pass.

        The terms' cotangents are summed, then a single adjoint Lyapunov solve
        ``G = R^T G R + dK/dSigma`` (sharing the Schur factorisation of the forward
        solve) gives ``dK/dR = 2 G R Sigma + (direct terms)`` and ``dK/dC = V^T dK/dR``.

        Parameters
        ----------
        loop : LinearLoop
            World and noise.
        C : array_like, shape (m, n)
            Controller.

        Returns
        -------
        value : float
        gradient : ndarray, shape (m, n)

        Raises
        ------
        UnstableLoopError
            If ``R = T + V C`` has spectral radius >= 1.
        """
        return self.value_and_gradient_on(LoopEvaluation(loop, C))

    def value_and_gradient_on(self, ev: LoopEvaluation) -> tuple[float, Array]:
        """Value and gradient on a precomputed :class:`LoopEvaluation` (see :meth:`value_and_gradient`).

        Parameters
        ----------
        ev : LoopEvaluation
            The loop under the controller; its Schur factorisation and forward solve are reused.

        Returns
        -------
        value : float
        gradient : ndarray, shape (m, n)
            ``dK/dC`` at ``ev.C``. It agrees with :meth:`value_and_gradient` at ``ev.C`` to rounding
            (about 1e-14 relative): an evaluation whose Schur factor ``S`` has been formed (for
            Hessian-vector products) multiplies by it, a fresh one by ``U^T R U`` in factored form.
        """
        ev = _evaluation(ev)
        val, sb, rb, cb = self._contribute(ev, True)
        return float(val), ev.gradient_C(sb, rb, cb)

    def gradient(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """Exact gradient ``dK/dC``, shape (m, n) (adjoint Lyapunov equation).

        See :meth:`value_and_gradient`.
        """
        return self.value_and_gradient(loop, C)[1]

    def parameter_gradient(
        self, loop: LinearLoop, controller: Parameterization, theta: ArrayLike
    ) -> tuple[float, Array]:
        """Value and gradient with respect to the parameters of ``C = controller.matrix(theta)``.

        For :class:`pictl.Rotation` (the paper's ``C = c U(phi)``) the gradient is
        ``(dK/dc, dK/dphi)``.

        Parameters
        ----------
        loop : LinearLoop
            World and noise.
        controller : Parameterization
            Maps ``theta`` to ``C`` and provides the Jacobian ``dC/dtheta``.
        theta : array_like, shape (p,)
            Parameters.

        Returns
        -------
        value : float
        gradient : ndarray, shape (p,)
            ``sum_ij dK/dC_ij dC_ij/dtheta_p`` (chain rule through the exact ``dK/dC``).
        """
        check_parameterization(controller, "controller", ("check_params", "matrix", "jacobian"))
        theta = controller.check_params(theta)
        val, g = self.value_and_gradient(loop, controller.matrix(theta))
        J = controller.jacobian(theta)
        return val, np.einsum("pij,ij->p", J, g)

    # -- second order --------------------------------------------------------
    def _linearize(self, ev: LoopEvaluation) -> Linearization:
        return accumulate_linearizations([(w, t._linearize(ev)) for w, t in self.terms])

    def hessian_at(self, loop: LinearLoop, C: ArrayLike) -> HessianAtPoint:
        """Value, gradient and a Hessian-vector product operator at ``C`` (one Schur factorisation).

        Parameters
        ----------
        loop : LinearLoop
            World and noise.
        C : array_like, shape (m, n)
            Controller.

        Returns
        -------
        HessianAtPoint
            ``value``, ``gradient`` and ``product(dC)``: each product is two Stein solves on
            the Schur factors of ``R`` (forward-over-adjoint differentiation of Eq. 13).

        Raises
        ------
        UnstableLoopError
            If ``R = T + V C`` has spectral radius >= 1.
        """
        return HessianAtPoint(self, LoopEvaluation(loop, C))

    def hessian_vector_product(self, loop: LinearLoop, C: ArrayLike, dC: ArrayLike) -> Array:
        """Exact Hessian of the objective over ``C`` applied to a direction ``dC``.

        The directional derivative of the exact adjoint gradient (``docs/math.md`` Sec 3)
        along ``dC``: a forward Stein solve for ``dSigma`` (tangent of Eq. 13) and an adjoint
        one for ``dG``, both on the Schur factorisation of ``R = T + V C`` (Eq. 10).

        Parameters
        ----------
        loop : LinearLoop
            World and noise.
        C : array_like, shape (m, n)
            Controller.
        dC : array_like, shape (m, n)
            Direction.

        Returns
        -------
        ndarray, shape (m, n)
            ``sum_kl d^2K / dC_ij dC_kl dC_kl``.

        Raises
        ------
        ShapeError
            ``dC`` (or ``C``) has the wrong shape.
        UnstableLoopError
            If ``R = T + V C`` has spectral radius >= 1.

        Examples
        --------
        >>> import numpy as np, pictl
        >>> loop = pictl.random_loop(3, 1, seed=0, spectral_radius=0.5)
        >>> K = pictl.PI() - 0.1 * pictl.StatePower()
        >>> H = K.hessian_vector_product(loop, np.zeros((1, 3)), np.ones((1, 3)))
        >>> H.shape
        (1, 3)
        """
        return self.hessian_at(loop, C).product(dC)

    def parameter_hessian_vector_product(
        self, loop: LinearLoop, controller: Parameterization, theta: ArrayLike, dtheta: ArrayLike
    ) -> Array:
        """Exact Hessian over the parameters of ``C = controller.matrix(theta)`` applied to ``dtheta``.

        ``J^T H_C (J dtheta) + <dK/dC, dJ[dtheta]>`` with ``J = dC/dtheta``; the controller must
        provide ``jacobian_derivative(theta, dtheta)`` (as :class:`pictl.Rotation` and
        :class:`pictl.FullMatrix` do).

        Parameters
        ----------
        loop : LinearLoop
            World and noise.
        controller : Parameterization
            Maps ``theta`` to ``C``.
        theta, dtheta : array_like, shape (p,)
            Parameters and direction.

        Returns
        -------
        ndarray, shape (p,)

        Raises
        ------
        InvalidParameterError
            ``controller`` has no ``jacobian_derivative``.
        ShapeError
            ``dtheta`` has the wrong size.
        """
        check_parameterization(controller, "controller", ("check_params", "matrix", "jacobian"))
        theta = controller.check_params(theta)
        hess = self.hessian_at(loop, controller.matrix(theta))
        return parameter_product(hess, controller, theta, dtheta)

    # -- algebra -------------------------------------------------------------
    def __add__(self, other: object) -> Combination:
        if not isinstance(other, Objective):
            return NotImplemented
        return Combination(self.terms + other.terms)

    def __sub__(self, other: object) -> Combination:
        if not isinstance(other, Objective):
            return NotImplemented
        return Combination(self.terms + tuple((-w, t) for w, t in other.terms))

    def __mul__(self, k: object) -> Combination:
        if isinstance(k, Objective):
            return NotImplemented
        kk = _check_weight(k)
        for w, t in self.terms:
            if not np.isfinite(kk * w):
                raise InvalidParameterError(
                    f"scaling the weight {w:g} of {t!r} by {kk:g} overflows to {kk * w}: weights must stay finite "
                    f"(below about {np.finfo(float).max:.3g} in magnitude); rescale the objective"
                )
        return Combination(tuple((kk * w, t) for w, t in self.terms))

    __rmul__ = __mul__

    def __truediv__(self, k: object) -> Combination:
        kk = _check_weight(k)
        if kk == 0.0:
            raise InvalidParameterError("cannot divide an objective by zero")
        if not np.isfinite(1.0 / kk):
            raise InvalidParameterError(f"dividing an objective by {kk:g} overflows its weights to inf; rescale it")
        return self * (1.0 / kk)

    def __neg__(self) -> Combination:
        return self * -1.0

    def weights(self) -> Weights:
        """The objective's weights by kind of term, read once (:class:`pictl.Weights`).

        Returns
        -------
        Weights
            The PI weight per lead time, the penalties ``lam`` and ``mu`` of
            ``w PI - lam StatePower - mu MotorPower``, the weight-decay weight, unknown terms and
            why the convex route cannot pose the objective (``convex_reason``).

        Examples
        --------
        >>> import pictl
        >>> (pictl.PI() - 0.1 * pictl.StatePower()).weights().lam
        0.1
        """
        return weights_of(self)

    def __repr__(self) -> str:
        parts = []
        for i, (w, t) in enumerate(self.terms):
            sign = "-" if w < 0 else ("+" if i else "")
            mag = abs(w)
            coef = "" if mag == 1.0 else f"{mag:g} * "
            parts.append(f"{sign} {coef}{t!r}".strip() if i else f"{sign}{coef}{t!r}")
        return " ".join(parts) if parts else "0"


class Term(Objective):
    """A basic objective term; subclasses implement :meth:`_term`.

    ``kind`` names the term for :func:`pictl.weights.weights_of` (``"pi"``, ``"state"``,
    ``"motor"``, ``"decay"``; ``None`` for a user's own term).
    """

    kind: ClassVar[str | None] = None

    @property
    def terms(self) -> tuple[tuple[float, Term], ...]:
        return ((1.0, self),)

    def _contribute(self, ev: LoopEvaluation, need_grad: bool) -> _Contribution:
        return self._term(ev, need_grad)

    @abstractmethod
    def _term(self, ev: LoopEvaluation, need_grad: bool) -> _Contribution: ...

    def _linearize(self, ev: LoopEvaluation) -> Linearization:
        """Directional derivatives of the term's cotangents (see :mod:`pictl.hessian`)."""
        raise InvalidParameterError(f"objective: the term {type(self).__name__} provides no second derivatives")

    def __le__(self, limit: object) -> Budget:
        return Budget(self, check_nonnegative(f"budget on {self!r}", limit))

    def __ge__(self, other: object) -> Budget:
        raise InvalidParameterError("budgets are upper limits: write term <= P")

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and vars_of(self) == vars_of(other)

    def __hash__(self) -> int:
        return hash((type(self).__name__, vars_of(self)))


def vars_of(t: Term) -> tuple[object, ...]:
    """Identity of a term for equality: its class-specific parameters."""
    return tuple(getattr(t, s) for s in getattr(t, "__slots__", ()))


class PI(Term):
    """Predictive information ``I(S_{t+tau}; S_t)`` in nats (Eq. 16; Eq. 36 for tau > 1).

    Parameters
    ----------
    tau : int, default 1
        Lead time.

    Notes
    -----
    Gradient for tau = 1: ``dI/dR = P R Sigma`` with ``P = R^T P R + Sigma^{-1}``.
    For tau > 1, with ``A = R^tau`` and ``Om = Sigma - A Sigma A^T`` (Eq. 34):
    ``dI/dSigma = (Sigma^{-1} - Om^{-1} + A^T Om^{-1} A) / 2`` through the
    Lyapunov equation, plus the direct term
    ``sum_k (R^k)^T Om^{-1} A Sigma (R^{tau-1-k})^T``.
    """

    kind: ClassVar[str | None] = "pi"

    __slots__ = ("tau",)

    def __init__(self, tau: int = 1) -> None:
        self.tau = check_tau(tau)

    def _term(self, ev: LoopEvaluation, need_grad: bool) -> _Contribution:
        n = ev.loop.n
        val = ev.pi_over(self.tau)  # Eq. 37: no difference of nearly equal log-determinants
        if not need_grad:
            return val, None, None, None
        if self.tau == 1:
            return val, 0.5 * ev.Y_inv, None, None
        S, Y = ev.lyap.S, ev.Y
        powers = [np.eye(n)]
        for _ in range(self.tau):
            powers.append(powers[-1] @ S)
        A = powers[self.tau]
        Dw = ev.D_schur
        Om = Dw.copy()
        for _ in range(self.tau - 1):  # Eq. 34, summed directly for accuracy
            Om = Dw + S @ Om @ S.T
        Om = 0.5 * (Om + Om.T)
        L, info = sla.lapack.dpotrf(Om, lower=1, clean=1)
        if info != 0:
            raise PictlError(
                f"the {self.tau}-step conditional covariance (Eq. 34) is numerically not positive definite"
            )
        Om_inv = sla.cho_solve((L, True), np.eye(n), check_finite=False)
        Om_inv = 0.5 * (Om_inv + Om_inv.T)
        sb = 0.5 * (ev.Y_inv - Om_inv + A.T @ Om_inv @ A)
        M = Om_inv @ A @ Y
        rb = np.zeros((n, n))
        for k in range(self.tau):
            rb += powers[k].T @ M @ powers[self.tau - 1 - k].T
        return val, sb, rb, None

    def _linearize(self, ev: LoopEvaluation) -> Linearization:
        return pi_tau_linearization(ev, self.tau)

    def __repr__(self) -> str:
        return "PI()" if self.tau == 1 else f"PI(tau={self.tau})"


class StatePower(Term):
    """State power ``Tr Sigma_s`` (the penalty of Eq. 28), exact for any noise.

    Gradient: ``d Tr(Sigma)/dR = 2 Q R Sigma`` with ``Q = R^T Q R + I``.
    """

    kind: ClassVar[str | None] = "state"

    __slots__ = ()

    def _term(self, ev: LoopEvaluation, need_grad: bool) -> _Contribution:
        val = float(np.trace(ev.Y))
        if not need_grad:
            return val, None, None, None
        return val, np.eye(ev.loop.n), None, None

    def _linearize(self, ev: LoopEvaluation) -> Linearization:
        return lambda t: (None, None, None)  # Sigma_bar = I is constant

    def __repr__(self) -> str:
        return "StatePower()"


class MotorPower(Term):
    """Motor power ``E|a|^2 = Tr(C Sigma C^T) + Tr Sk``."""

    kind: ClassVar[str | None] = "motor"

    __slots__ = ()

    def _term(self, ev: LoopEvaluation, need_grad: bool) -> _Contribution:
        Cs = ev.C @ ev.lyap.U  # the controller in Schur coordinates
        CsY = Cs @ ev.Y
        val = float(np.sum(CsY * Cs) + np.trace(ev.loop.motor_noise))
        if not need_grad:
            return val, None, None, None
        return val, Cs.T @ Cs, None, 2.0 * CsY @ ev.lyap.U.T

    def _linearize(self, ev: LoopEvaluation) -> Linearization:
        return motor_power_linearization(ev)

    def __repr__(self) -> str:
        return "MotorPower()"


class WeightDecay(Term):
    """Weight decay ``Tr C^T C`` (the penalty of Eq. 32)."""

    kind: ClassVar[str | None] = "decay"

    __slots__ = ()

    def _term(self, ev: LoopEvaluation, need_grad: bool) -> _Contribution:
        C = ev.C
        val = float(np.sum(C * C))
        if not need_grad:
            return val, None, None, None
        return val, None, None, 2.0 * C

    def _linearize(self, ev: LoopEvaluation) -> Linearization:
        return lambda t: (None, None, 2.0 * t.dC)

    def __repr__(self) -> str:
        return "WeightDecay()"


class Combination(Objective):
    """A linear combination of terms; equal terms are merged and zero weights dropped."""

    def __init__(self, terms: tuple[tuple[float, Term], ...]) -> None:
        merged: dict[Term, float] = {}
        if isinstance(terms, (str, bytes)) or not isinstance(terms, (tuple, list)):
            raise InvalidParameterError(
                f"Combination needs a tuple of (weight, term) pairs, got {type(terms).__name__}"
            )
        for pair in terms:
            if not isinstance(pair, (tuple, list)) or len(pair) != 2 or not isinstance(pair[1], Term):
                raise InvalidParameterError(f"Combination needs (weight, term) pairs, got {pair!r:.60}")
            w, t = pair
            merged[t] = merged.get(t, 0.0) + _check_weight(w)
        for t, w in merged.items():
            if not np.isfinite(w):  # finite weights whose sum (or product) overflows
                raise InvalidParameterError(
                    f"the weight of {t!r} in this objective overflows to {w}: weights must stay finite "
                    f"(below about {np.finfo(float).max:.3g} in magnitude); rescale the objective"
                )
        self._terms = tuple((w, t) for t, w in merged.items() if w != 0.0)

    @property
    def terms(self) -> tuple[tuple[float, Term], ...]:
        return self._terms


@dataclass(frozen=True)
class Budget:
    """An upper limit ``term <= limit`` on a :class:`StatePower` or :class:`MotorPower` term."""

    term: Term
    limit: float

    def __post_init__(self) -> None:
        if not isinstance(self.term, Term):
            raise InvalidParameterError(f"a budget bounds a term such as StatePower(), got {self.term!r:.60}")
        # >= 0: a budget may equal the least power, which is 0 for motor power on a stable world
        object.__setattr__(self, "limit", check_nonnegative(f"budget on {self.term!r}", self.limit))

    def value(self, loop: LinearLoop, C: ArrayLike) -> float:
        """The term's value at ``C`` (compare with :attr:`limit`)."""
        return self.term.value(loop, C)

    def slack(self, loop: LinearLoop, C: ArrayLike) -> float:
        """``limit - term(C)``: non-negative when the budget holds."""
        return self.limit - self.value(loop, C)

    def __repr__(self) -> str:
        return f"{self.term!r} <= {self.limit:g}"
