"""The one form of a learning rule: the :class:`Rule` protocol and the private base class behind every factory.

See :mod:`pictl.learning.rules` for the rules and their formulas.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, ShapeError
from pictl.learning._checks import check_loop
from pictl.learning.observation import Observation, RuleState
from pictl.loop import LinearLoop
from pictl.objectives import Objective

__all__ = ["Rule", "noise_scale"]

Array = NDArray[np.float64]


@runtime_checkable
class Rule(Protocol):
    """What every learning rule provides (the factories of :mod:`pictl.learning.rules` build them).

    Optax-like: the rule is stateless, :meth:`init` makes a typed :class:`RuleState`,
    :meth:`update` returns ``(dC, new_state)``. The sign is explicit: rules *ascend*,
    ``new_state.C = state.C + dC``.
    """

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


def _check_pair(state: RuleState, obs: Observation) -> None:
    """``state.C`` is ``(..., m, n)`` for the observation's ``V`` (n x m), with one controller per state ``obs.s``.

    Shape comparisons only: it runs once per simulation step.
    """
    C, s, V = state.C, obs.s, obs.V
    if C.shape[-2:] != V.shape[-1:] + s.shape[-1:] or C.shape[:-2] != s.shape[:-1]:
        n, m = s.shape[-1], V.shape[-1]
        raise ShapeError(
            f"state.C has shape {C.shape}, but the observation is of a loop with n = {n} states and m = {m} motors "
            f"and states s of shape {s.shape}: state.C must have shape {s.shape[:-1] + (m, n)} "
            "(build the state with rule.init for this loop, broadcast to the ensemble)"
        )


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


class _Rule:
    """The one form of every learning rule (private: rules are built by the factories of :mod:`.rules`).

    Optax-like: the rule object is stateless, its :class:`RuleState` travels separately;
    ``init(C0)`` makes the state and ``update(state, obs)`` returns ``(dC, new_state)``.
    The sign is explicit: every rule *ascends* its objective, ``new_state.C = state.C + dC``.

    The public methods check their arguments and call the hooks; a matrix rule
    implements :meth:`_direction` (online step) and :meth:`_expected` (mean step), a
    rule with more state (parameters ``theta``, a projection) overrides
    :meth:`_update`, :meth:`_expected_step` and :meth:`_expected_update`, and a rule
    with a paired exact objective implements :meth:`_paired`.
    """

    name: str = "rule"
    stochastic: bool = False
    eps: float = 0.0

    def init(self, C0: ArrayLike) -> RuleState:
        """Initial state: ``C0`` (shape (m, n), or (K, m, n) for an ensemble), step 0."""
        return RuleState.of(C0)

    def update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        """One online update from the observation ``obs``: ``(dC, new_state)``, ``new_state.C = state.C + dC``.

        Raises
        ------
        InvalidParameterError
            ``state`` is not a :class:`RuleState` or ``obs`` not an :class:`Observation`.
        ShapeError
            ``state.C`` does not fit the observation's loop (``(m, n)`` from ``obs.V``) or its
            robots (one controller per state ``obs.s``).
        """
        state, obs = _check_state(state), _check_obs(obs)
        _check_pair(state, obs)
        return self._update(state, obs)

    def expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        """The deterministic (mean) update at ``C`` for the loop's ``T``, ``V`` and ``D``.

        Raises
        ------
        UnstableLoopError
            The rule needs the stationary covariance and ``R`` is unstable.
        DivergenceError
            ``C`` lies outside the rule's domain (Eq. 27/29: ``R R^T`` has an eigenvalue >= 1, or
            within rounding of 1, :func:`pictl.learning.edge_tolerance`).
        """
        check_loop(loop)
        return self._expected_update(loop, C)

    def expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        """Apply the mean update to ``state`` (keeps parameters ``theta`` in sync; used by ``find_fixed_point``)."""
        check_loop(loop)
        return self._expected_step(loop, _check_state(state))

    def paired_objective(self, loop: LinearLoop) -> Objective | None:
        """Exact objective whose ``eps``-scaled gradient the mean update equals where ``R`` is normal (or None)."""
        check_loop(loop)
        return self._paired(loop)

    # -- hooks: the defaults make a matrix rule C <- C + dC from _direction and _expected

    def _update(self, state: RuleState, obs: Observation) -> tuple[Array, RuleState]:
        dC, skipped = self._direction(state.C, obs)
        return dC, state.advance(state.C + dC, skipped=skipped)

    def _expected_update(self, loop: LinearLoop, C: ArrayLike) -> Array:
        return self._expected(loop, loop.check_controller(C))

    def _expected_step(self, loop: LinearLoop, state: RuleState) -> tuple[Array, RuleState]:
        dC = self._expected(loop, loop.check_controller(state.C))
        return dC, state.advance(state.C + dC)

    def _paired(self, loop: LinearLoop) -> Objective | None:
        return None

    def _domain_kind(self) -> str:
        """Where the mean update is defined (:class:`~pictl.learning.domain.DomainKind`): a stable loop."""
        return "stable loop"

    def _direction(self, C: Array, obs: Observation) -> tuple[Array, int]:  # pragma: no cover - hook
        raise NotImplementedError(f"{type(self).__name__} has no online step")

    def _expected(self, loop: LinearLoop, C: Array) -> Array:  # pragma: no cover - hook
        raise NotImplementedError(f"{type(self).__name__} has no mean step")

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v:g}" for k, v in self._params().items())
        return f"{self.name}({fields})"

    def _params(self) -> dict[str, float]:
        return {"eps": self.eps}
