"""Learning rules for the controller ``C`` (Sec 6), optax style with explicit ascent.

A rule is a small stateless object; its state travels separately::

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
``notes/math.md``, erratum to Eq. 19/20), and :func:`pictl.learning.judge` shows how far.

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

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from pictl._errors import DivergenceError, InvalidParameterError, PictlError
from pictl._validation import as_real_array, check_nonnegative, check_positive
from pictl.controllers import Parameterization
from pictl.learning._checks import check_loop, check_rate
from pictl.learning.observation import Observation, RuleState
from pictl.learning.parameterizations import params_from_matrix
from pictl.loop import LinearLoop
from pictl.lyapunov import stationary_covariance
from pictl.objectives import PI, Objective, StatePower, WeightDecay

__all__ = [
    "Rule",
    "LearningRule",
    "GradientAscent",
    "Eq27",
    "Eq29",
    "Eq30",
    "Eq31",
    "Eq32",
    "Normalized",
    "Frozen",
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

Array = NDArray[np.float64]


@runtime_checkable
class Rule(Protocol):
    """What every learning rule provides (see the module docstring)."""

    name: str
    stochastic: bool

    def init(self, C0: ArrayLike) -> RuleState:
        """Initial state for controller ``C0`` (shape (m, n) or (K, m, n))."""
        ...

    def update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        """One online step: ``(dC, new_state)`` with ``new_state.C = state.C + dC``."""
        ...

    def expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """Deterministic mean update at ``C`` with the loop's ``T``, ``V``, ``D``."""
        ...

    def expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        """Apply the mean update to a state (keeps parameters ``theta`` in sync)."""
        ...

    def paired_objective(self, loop: LinearLoop) -> Objective | None:
        """Exact objective ``K`` with ``expected_update = eps grad K`` where ``R`` is normal."""
        ...


def _check_state(state: object) -> RuleState:
    if not isinstance(state, RuleState):
        raise InvalidParameterError(
            f"state must be a pictl.learning.RuleState (from rule.init(C0)), got {type(state).__name__}"
        )
    return state


def _check_obs(obs: object) -> Observation:
    if not isinstance(obs, Observation):
        raise InvalidParameterError(
            f"obs must be a pictl.learning.Observation (see Observation.from_loop), got {type(obs).__name__}"
        )
    return obs


def noise_scale(loop: LinearLoop) -> float:
    """``sigma^2 = Tr D / n``: the isotropic noise level the paper's rules assume (``D = sigma^2 I``)."""
    check_loop(loop)
    return float(np.trace(loop.noise_covariance)) / loop.n


def _swap(X: Array) -> Array:
    return np.swapaxes(X, -1, -2)


def _row_times(x: Array, M: Array) -> Array:
    """``x^T M`` over the last axes, broadcasting leading (ensemble) axes; ``O(size of M)``."""
    if M.ndim == 2:
        return x @ M  # one BLAS product for the whole ensemble
    if M.shape[-1] * M.shape[-2] <= 64:
        return np.einsum("...i,...ij->...j", x, M)  # many tiny matrices: einsum beats batched matmul
    return np.matmul(x[..., None, :], M)[..., 0, :]


class LearningRule(ABC):
    """Base class: an unconstrained matrix rule ``C <- C + dC``.

    Subclasses implement :meth:`_direction` (online) and :meth:`_expected` (mean).
    """

    name: str = "rule"
    stochastic: bool = False
    eps: float = 0.0

    def init(self, C0: ArrayLike) -> RuleState:
        """Initial state: ``C0`` (shape (m, n), or (K, m, n) for an ensemble), step 0."""
        return RuleState.of(C0)

    def update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        """One online update from the observation ``obs``; see the module docstring for the formulas."""
        _check_state(state)
        _check_obs(obs)
        dC, skipped = self._direction(state.C, obs)
        return dC, state.advance(state.C + dC, skipped=skipped)

    def expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """The deterministic (mean) update at ``C`` for the loop's ``T``, ``V`` and ``D``.

        Raises
        ------
        UnstableLoopError
            The rule needs the stationary covariance and ``R`` is unstable.
        DivergenceError
            ``C`` lies outside the rule's domain (Eq. 27/29: ``R R^T`` has an eigenvalue >= 1).
        """
        check_loop(loop)
        return self._expected(loop, loop.check_controller(C))

    def expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        """Apply :meth:`expected_update` to ``state`` (used by :func:`find_fixed_point`)."""
        _check_state(state)
        dC = self.expected_update(loop, state.C)
        return dC, state.advance(state.C + dC)

    def paired_objective(self, loop: LinearLoop) -> Objective | None:
        """Exact objective whose ``eps``-scaled gradient the mean update equals where ``R`` is normal."""
        return None

    @abstractmethod
    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]: ...

    @abstractmethod
    def _expected(self, loop: LinearLoop, C: Array) -> Array: ...

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v:g}" for k, v in self._params().items())
        return f"{self.name}({fields})"

    def _params(self) -> dict[str, float]:
        return {"eps": self.eps}


# -- Eq. 27 / 29: the isotropic-noise rules -------------------------------------------------


def _isotropic_direction(R: Array, V: Array, gamma: float | None) -> tuple[Array, Array, Array | None]:
    """``V^T f(R R^T) R`` with ``f(x) = 1/(1-x)`` (Eq. 27) or ``(gamma-x)/(1-x)^2`` (Eq. 29).

    Returns the direction, the mask of robots inside the domain (all eigenvalues of
    ``R R^T`` below 1, i.e. ``Q = I - R R^T`` positive definite) and, when some robot
    is outside, the largest eigenvalue of each ``R R^T`` (else ``None``).

    Inside the domain (the usual case) a Cholesky factorisation of ``Q`` checks it and
    two solves give ``Q^{-1} R`` or ``Q^{-1} Q^{-1} (gamma I - R R^T) R``; otherwise an
    eigen-decomposition of ``R R^T`` serves the robots inside and zeroes the others.
    """
    n = R.shape[-1]
    M = R @ _swap(R)
    Q = np.eye(n) - M
    rhs = R if gamma is None else gamma * R - M @ R
    try:
        if Q.ndim == 2:
            cf = sla.cho_factor(Q, lower=True, check_finite=False)
            X = sla.cho_solve(cf, rhs, check_finite=False)
            if gamma is not None:
                X = sla.cho_solve(cf, X, check_finite=False)
        else:
            np.linalg.cholesky(Q)  # raises unless every Q is positive definite
            X = np.linalg.solve(Q, rhs)
            if gamma is not None:
                X = np.linalg.solve(Q, X)
        return _swap(V) @ X, np.ones(R.shape[:-2], dtype=bool), None
    except np.linalg.LinAlgError:
        pass
    w, U = np.linalg.eigh(M)
    top = w[..., -1]
    inside = top < 1.0
    safe = np.where(inside[..., None], 1.0 - w, 1.0)
    f = 1.0 / safe if gamma is None else (gamma - w) / (safe * safe)
    f = np.where(inside[..., None], f, 0.0)
    G = (U * f[..., None, :]) @ _swap(U)
    return _swap(V) @ (G @ R), inside, top


class Eq27(LearningRule):
    """Eq. 27: ``dC = eps V^T (I - R R^T)^{-1} R``, gradient ascent on Eq. 20.

    Uses the world model ``T``, ``V`` of the observation. Defined while all
    eigenvalues of ``R R^T`` are below 1 (Sec 6.1); online updates outside that
    domain are skipped (counted in ``state.skipped``), the mean update raises.
    The PI has no maximum without a penalty, so this rule has no fixed point.
    """

    name = "eq27"
    _gamma: float | None = None

    def __init__(self, eps: float) -> None:
        self.eps = check_rate(eps)

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        R = obs.T + obs.V @ C
        d, inside, _ = _isotropic_direction(R, obs.V, self._gamma)
        return self.eps * d, int(np.size(inside) - np.count_nonzero(inside))

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        d, inside, top = _isotropic_direction(loop.closed_loop(C), loop.V, self._gamma)
        if not bool(inside):
            largest = float("nan") if top is None else float(top)
            raise DivergenceError(
                f"{self.name} is defined only while all eigenvalues of R R^T are below 1 (Sec 6.1); "
                f"the largest is {largest:.6g}"
            )
        return self.eps * d

    def paired_objective(self, loop: LinearLoop) -> Objective:
        """``PI()``: Eq. 27 is ``eps`` times the gradient of Eq. 20, equal to the exact PI gradient
        where ``R`` is normal and ``D = sigma^2 I`` (any ``sigma``)."""
        check_loop(loop)
        return PI()


class Eq29(Eq27):
    """Eq. 29: ``dC = eps V^T (I - R R^T)^{-2} (gamma I - R R^T) R``, ``gamma = 1 - lam/eps``.

    Gradient ascent on Eq. 28, ``K = I - lam' Tr Sigma``, with Eq. 19/20 for ``Sigma`` and
    the PI. Fixed points with full actuation (``V`` invertible): ``R R^T = gamma I``,
    where ``I = (n/2) ln(eps/lam)`` (Sec 6.1; the paper prints the per-dimension value).

    Parameters
    ----------
    eps : float
        Learning rate, > 0.
    lam : float
        Penalty weight of the rule, ``0 < lam < eps`` so that ``gamma > 0``.
    """

    name = "eq29"

    def __init__(self, eps: float, lam: float) -> None:
        self.eps = check_rate(eps)
        self.lam = check_positive("lam", lam)
        if self.lam >= self.eps:
            raise InvalidParameterError(
                f"Eq. 29 needs 0 < lam < eps so that gamma = 1 - lam/eps > 0; got lam={lam!r} >= eps={eps!r}"
            )
        self.gamma = 1.0 - self.lam / self.eps
        self._gamma = self.gamma

    def paired_objective(self, loop: LinearLoop) -> Objective:
        """``PI() - lam/(2 eps sigma^2) StatePower()`` with ``sigma^2 = Tr D / n`` (notes/math.md)."""
        check_loop(loop)
        return PI() - (self.lam / (2.0 * self.eps * noise_scale(loop))) * StatePower()

    def _params(self) -> dict[str, float]:
        return {"eps": self.eps, "lam": self.lam}


# -- Eq. 30 / 31 / 32: the stochastic rules ---------------------------------------------------


class Eq30(LearningRule):
    """Eq. 30: ``dC = eps V^T s s^T R``, the stochastic rule without matrix inverse.

    Computed as ``(V^T s)(s^T T + (s^T V) C)``, so a step costs ``O(n^2 + n m)``:
    ``R`` is never formed. Its mean is ``eps V^T Sigma R`` with the exact stationary
    ``Sigma`` (Eq. 13); with ``D = sigma^2 I`` and a normal ``R`` that is
    ``sigma^2`` times Eq. 27.
    """

    name = "eq30"
    stochastic = True

    def __init__(self, eps: float) -> None:
        self.eps = check_rate(eps)

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        s = obs.s
        sV = _row_times(s, obs.V)  # s^T V = (V^T s)^T
        sR = _row_times(s, obs.T) + _row_times(sV, C)  # s^T R = s^T T + (s^T V) C
        return self.eps * np.einsum("...i,...j->...ij", sV, sR), 0

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        R = loop.closed_loop(C)
        Sigma = stationary_covariance(R, loop.noise_covariance)
        return self.eps * (loop.V.T @ Sigma @ R)

    def paired_objective(self, loop: LinearLoop) -> Objective:
        """``sigma^2 PI()``: the mean of Eq. 30 is ``eps sigma^2 dI/dC`` where ``R`` is normal, ``D = sigma^2 I``."""
        check_loop(loop)
        return noise_scale(loop) * PI()


class Eq31(Eq30):
    """Eq. 31, the Hebbian form of Eq. 30: ``dC_ij = eps a~_i s~_j``.

    ``a~ = V^T s`` is the state propagated back through the world's motor layer
    (the synapse's output signal) and ``s~ = R^T s = T^T s + C^T a~`` propagated
    further back to the controller's input (Sec 6.2.2, backpropagation). Equal to
    Eq. 30 step for step.
    """

    name = "eq31"

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        a_t = _row_times(obs.s, obs.V)  # a~ = V^T s: s propagated back through the motor layer
        s_t = _row_times(obs.s, obs.T) + _row_times(a_t, C)  # s~ = R^T s = T^T s + C^T a~
        return np.einsum("...i,...j->...ij", self.eps * a_t, s_t), 0  # dC_ij = eps a~_i s~_j


class Eq32(Eq30):
    """Eq. 30 plus the weight decay of Eq. 32: ``dC = eps V^T s s^T R - lam C``.

    ``lam`` enters like the paper's penalty weight in Eq. 29 (it multiplies half the
    penalty gradient, ``1/2 d Tr(C^T C)/dC = C``), so the rule ascends
    ``sigma^2 [PI - lam/(2 eps sigma^2) Tr C^T C]``.

    Parameters
    ----------
    eps : float
        Learning rate, > 0.
    lam : float
        Weight decay, >= 0 (0 gives Eq. 30).
    """

    name = "eq32"

    def __init__(self, eps: float, lam: float) -> None:
        self.eps = check_rate(eps)
        self.lam = check_nonnegative("lam", lam)

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        d, _ = super()._direction(C, obs)
        return d - self.lam * C, 0

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        return super()._expected(loop, C) - self.lam * C

    def paired_objective(self, loop: LinearLoop) -> Objective:
        """``sigma^2 PI() - lam/(2 eps) WeightDecay()``."""
        check_loop(loop)
        return noise_scale(loop) * PI() - (self.lam / (2.0 * self.eps)) * WeightDecay()

    def _params(self) -> dict[str, float]:
        return {"eps": self.eps, "lam": self.lam}


# -- exact gradient ascent ---------------------------------------------------------------------


class GradientAscent(LearningRule):
    """Exact gradient ascent ``dC = eps dK/dC`` on any pictl objective (Sec 6, ``Delta p = eps dI/dp``).

    With a ``parameterization`` (for example :class:`pictl.Rotation`, the paper's
    ``C = c U(phi)``) the ascent runs on the parameters, ``dtheta = eps dK/dtheta``,
    and ``C = C(theta)``.

    The gradient is evaluated on the robot's world model (``obs.T``, ``obs.V``,
    ``obs.D``); robots whose model loop is unstable (or whose noise model is
    singular) skip the update, counted in ``state.skipped``.
    """

    name = "gradient"

    def __init__(self, objective: Objective, eps: float, parameterization: Parameterization | None = None) -> None:
        if not isinstance(objective, Objective):
            raise PictlError(f"objective must be a pictl.Objective, got {type(objective).__name__}")
        if parameterization is not None and not isinstance(parameterization, Parameterization):
            raise PictlError(
                "parameterization must provide names, check_params, matrix and jacobian "
                f"(pictl.Parameterization), got {type(parameterization).__name__}"
            )
        self.objective = objective
        self.eps = check_rate(eps)
        self.parameterization = parameterization

    def init(self, C0: ArrayLike) -> RuleState:
        """Initial state; with a parameterisation ``C0`` may be the parameter vector ``theta0``.

        A matrix ``C0`` is converted with :func:`params_from_matrix` (``c U(phi)`` -> ``(c, phi)``).
        """
        p = self.parameterization
        if p is None:
            return RuleState.of(C0)
        arr = as_real_array("C0", C0)
        theta = p.check_params(arr) if arr.ndim <= 1 else p.check_params(params_from_matrix(p, arr))
        return RuleState(np.asarray(p.matrix(theta), dtype=float), 0, theta.copy())

    def _step_one(self, model: LinearLoop, C: Array, theta: Array | None) -> tuple[Array, Array | None]:
        p = self.parameterization
        if p is None or theta is None:
            return C + self.eps * self.objective.gradient(model, C), None
        _, g = self.objective.parameter_gradient(model, p, theta)
        th = theta + self.eps * g
        return np.asarray(p.matrix(th), dtype=float), th

    def update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        """One exact gradient step per robot on its world model ``(obs.T, obs.V, obs.D)``."""
        _check_state(state)
        _check_obs(obs)
        C = state.C
        batch = C.shape[:-2]
        newC = C.copy()
        theta = None if state.theta is None else state.theta.copy()
        shared = obs.T.ndim == 2 and obs.V.ndim == 2 and obs.D.ndim == 2
        model: LinearLoop | None = None
        skipped = 0
        for idx in np.ndindex(*batch):
            try:
                if model is None or not shared:
                    model = obs.model_loop(idx)
                th = None if theta is None else theta[idx]
                Cn, thn = self._step_one(model, C[idx], th)
            except PictlError:
                if shared and model is None:
                    raise
                skipped += 1
                continue
            newC[idx] = Cn
            if theta is not None and thn is not None:
                theta[idx] = thn
        dC = newC - C
        return dC, RuleState(newC, state.step + 1, theta, state.skipped + skipped)

    def expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        """One exact gradient step on ``loop`` (keeps ``theta`` of a parameterised rule)."""
        check_loop(loop)
        _check_state(state)
        C = loop.check_controller(state.C)
        Cn, th = self._step_one(loop, C, state.theta)
        return Cn - C, RuleState(Cn, state.step + 1, th if th is not None else state.theta, state.skipped)

    def expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """``eps dK/dC`` (or, with a parameterisation, the change of ``C(theta)`` after one theta step)."""
        return self.expected_step(loop, self.init(C))[0]

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:  # pragma: no cover - update overridden
        raise NotImplementedError

    def _expected(self, loop: LinearLoop, C: Array) -> Array:  # pragma: no cover - expected_step overridden
        raise NotImplementedError

    def paired_objective(self, loop: LinearLoop) -> Objective:
        """The objective itself (exact everywhere; with a parameterisation, stationary in theta)."""
        check_loop(loop)
        return self.objective

    def __repr__(self) -> str:
        extra = "" if self.parameterization is None else f", parameterization={self.parameterization!r}"
        return f"gradient({self.objective!r}, eps={self.eps:g}{extra})"


# -- wrappers ---------------------------------------------------------------------------------


class Frozen(LearningRule):
    """A constant controller: ``dC = 0``. For baselines, sampling studies and model learning."""

    name = "frozen"

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        return np.zeros_like(C), 0

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        return np.zeros_like(C)

    def __repr__(self) -> str:
        return "frozen()"


class Normalized:
    """Sec 6.3: apply ``rule``, then rescale ``C`` to the Frobenius norm ``norm`` (per robot).

    The paper's alternative to penalty terms ("a normalization of the controller
    matrix after each learning step"). The fixed points are those of the rule
    projected on the sphere ``|C|_F = norm``, so there is no paired unconstrained
    objective (:meth:`paired_objective` returns ``None``).

    Parameters
    ----------
    rule : Rule
        A matrix rule (not a parameterised gradient ascent).
    norm : float
        Target Frobenius norm, > 0.
    """

    def __init__(self, rule: Rule, norm: float) -> None:
        if not isinstance(rule, Rule):
            raise PictlError(f"rule must be a pictl.learning rule, got {type(rule).__name__}")
        if getattr(rule, "parameterization", None) is not None:
            raise InvalidParameterError("normalized() needs a matrix rule; this one runs on parameters theta")
        self.rule = rule
        self.norm = check_positive("norm", norm)
        self.name = f"normalized({rule.name})"
        self.stochastic = bool(rule.stochastic)
        self.eps = float(getattr(rule, "eps", 0.0))

    def _rescale(self, C: Array, strict: bool) -> Array:
        nrm = np.sqrt(np.sum(C * C, axis=(-2, -1)))
        if strict and np.any(nrm == 0.0):
            raise InvalidParameterError("normalized(): C0 must be non-zero so that it can be rescaled to the norm")
        scale = np.where(nrm > 0.0, self.norm / np.where(nrm > 0.0, nrm, 1.0), 1.0)
        return C * scale[..., None, None]

    def init(self, C0: ArrayLike) -> RuleState:
        """Initial state with ``C0`` rescaled to the target norm."""
        st = self.rule.init(C0)
        return dataclasses.replace(st, C=self._rescale(st.C, strict=True))

    def update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        """The inner rule's step, then the rescaling of every robot's ``C``."""
        _check_state(state)
        _check_obs(obs)
        _, st = self.rule.update(state, obs)
        C = self._rescale(st.C, strict=False)
        return C - state.C, dataclasses.replace(st, C=C)

    def expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        """The inner rule's mean step, then the rescaling."""
        _check_state(state)
        _, st = self.rule.expected_step(loop, state)
        C = self._rescale(st.C, strict=False)
        return C - state.C, dataclasses.replace(st, C=C)

    def expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """Mean change of ``C`` after the inner rule's mean step and the rescaling."""
        check_loop(loop)
        return self.expected_step(loop, RuleState(loop.check_controller(C)))[0]

    def paired_objective(self, loop: LinearLoop) -> None:
        """``None``: a projected rule is not the gradient of an unconstrained objective."""
        check_loop(loop)
        return None

    def __repr__(self) -> str:
        return f"normalized({self.rule!r}, norm={self.norm:g})"


# -- constructors and registry ----------------------------------------------------------------


def gradient_ascent(objective: Objective, eps: float, parameterization: Parameterization | None = None) -> GradientAscent:
    """Exact gradient ascent ``dC = eps dK/dC`` on ``objective`` (or on ``theta`` of a parameterisation)."""
    return GradientAscent(objective, eps, parameterization)


def eq27(eps: float) -> Eq27:
    """Eq. 27, ``dC = eps V^T (I - R R^T)^{-1} R``."""
    return Eq27(eps)


def eq29(eps: float, lam: float) -> Eq29:
    """Eq. 29, ``dC = eps V^T (I - R R^T)^{-2} (gamma I - R R^T) R`` with ``gamma = 1 - lam/eps``, ``0 < lam < eps``."""
    return Eq29(eps, lam)


def eq30(eps: float) -> Eq30:
    """Eq. 30, ``dC = eps V^T s s^T R`` (stochastic, no inverse)."""
    return Eq30(eps)


def eq31(eps: float) -> Eq31:
    """Eq. 31, the Hebbian form ``dC = eps a~ s~^T`` of Eq. 30."""
    return Eq31(eps)


def eq32(eps: float, lam: float) -> Eq32:
    """Eq. 30 with the weight decay of Eq. 32: ``dC = eps V^T s s^T R - lam C``."""
    return Eq32(eps, lam)


def normalized(rule: Rule, norm: float) -> Normalized:
    """Sec 6.3: ``rule`` followed by rescaling ``C`` to Frobenius norm ``norm``."""
    return Normalized(rule, norm)


def frozen() -> Frozen:
    """A rule that never changes ``C``."""
    return Frozen()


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
        Unknown name, or arguments the constructor does not take.
    """
    if not isinstance(spec, Mapping) or "name" not in spec:
        raise InvalidParameterError(f"a rule spec must be a mapping with a 'name' key, got {spec!r}")
    kwargs = dict(spec)
    name = kwargs.pop("name")
    if name not in RULES:
        raise InvalidParameterError(f"unknown rule name {name!r}; expected one of {sorted(RULES)}")
    if name == "normalized" and isinstance(kwargs.get("rule"), Mapping):
        kwargs["rule"] = make_rule(kwargs["rule"])
    try:
        rule: Rule = RULES[name](**kwargs)
    except TypeError as exc:
        raise InvalidParameterError(f"rule {name!r}: {exc}") from None
    return rule
