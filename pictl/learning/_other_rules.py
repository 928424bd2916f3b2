"""Exact gradient ascent, the Sec 6.3 normalisation wrapper and the frozen rule (private classes behind
the factories of :mod:`.rules`)."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError
from pictl.checks import as_real_array, check_positive
from pictl.controllers import Parameterization
from pictl.learning._checks import check_rate
from pictl.learning._rule_base import Rule, _Rule
from pictl.learning.observation import Observation, RuleState
from pictl.learning.parameterizations import params_from_matrix
from pictl.loop import LinearLoop
from pictl.objectives import Objective

Array = NDArray[np.float64]


# -- exact gradient ascent ---------------------------------------------------------------------


class _GradientAscent(_Rule):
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

    def _update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        """One exact gradient step per robot on its world model ``(obs.T, obs.V, obs.D)``."""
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
        return dC, RuleState._unchecked(newC, state.step + 1, theta, state.skipped + skipped)

    def _expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        """One exact gradient step on ``loop`` (keeps ``theta`` of a parameterised rule)."""
        C = loop.check_controller(state.C)
        Cn, th = self._step_one(loop, C, state.theta)
        return Cn - C, RuleState._unchecked(Cn, state.step + 1, th if th is not None else state.theta, state.skipped)

    def _expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """``eps dK/dC`` (or, with a parameterisation, the change of ``C(theta)`` after one theta step)."""
        return self._expected_step(loop, self.init(C))[0]

    def _paired(self, loop: LinearLoop) -> Objective:
        """The objective itself (exact everywhere; with a parameterisation, stationary in theta)."""
        return self.objective

    def __repr__(self) -> str:
        extra = "" if self.parameterization is None else f", parameterization={self.parameterization!r}"
        return f"gradient({self.objective!r}, eps={self.eps:g}{extra})"


# -- wrappers ---------------------------------------------------------------------------------


class _Frozen(_Rule):
    """A constant controller: ``dC = 0``. For baselines, sampling studies and model learning."""

    name = "frozen"

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:
        return np.zeros_like(C), 0

    def _expected(self, loop: LinearLoop, C: Array) -> Array:
        return np.zeros_like(C)

    def __repr__(self) -> str:
        return "frozen()"


class _Normalized(_Rule):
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

    def _domain_kind(self) -> str:
        """The inner rule's domain."""
        hook = getattr(self.rule, "_domain_kind", None)
        return str(hook()) if callable(hook) else "stable loop"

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

    def _update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        """The inner rule's step, then the rescaling of every robot's ``C``."""
        _, st = self.rule.update(state, obs)
        C = self._rescale(st.C, strict=False)
        return C - state.C, st._replace(C)

    def _expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        """The inner rule's mean step, then the rescaling."""
        _, st = self.rule.expected_step(loop, state)
        C = self._rescale(st.C, strict=False)
        return C - state.C, st._replace(C)

    def _expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """Mean change of ``C`` after the inner rule's mean step and the rescaling."""
        return self._expected_step(loop, RuleState(loop.check_controller(C)))[0]

    def __repr__(self) -> str:
        return f"normalized({self.rule!r}, norm={self.norm:g})"
