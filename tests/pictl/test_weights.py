"""The weights record of an objective (pictl.Weights, Objective.weights()): one reader for every solver."""

from __future__ import annotations

import pytest

import pictl
from pictl import PI, MotorPower, StatePower, WeightDecay, Weights
from pictl.evaluation import LoopEvaluation

TAU2 = (
    "PI(tau=2): the convex route covers the one-step PI only (the tau-step PI, Eq. 36, is not a concave "
    "function of Sigma alone); use the casadi backend"
)
DECAY = (
    "WeightDecay (Tr C^T C, Eq. 32) is not a function of Sigma and has no convex reformulation here; "
    "use the casadi backend"
)


class Entropy(pictl.Term):
    """A term of no kind the solvers know (its value is irrelevant here)."""

    __slots__ = ()

    def _term(self, ev: LoopEvaluation, need_grad: bool) -> tuple[float, None, None, None]:
        return 0.0, None, None, None

    def __repr__(self) -> str:
        return "Entropy()"


def test_weights_of_a_combination() -> None:
    wts = (2 * PI() + 0.5 * PI(3) - 0.1 * StatePower() - 0.25 * MotorPower() - 0.01 * WeightDecay()).weights()
    assert isinstance(wts, Weights)
    assert dict(wts.pi) == {1: 2.0, 3: 0.5}
    assert (wts.w, wts.pi_total, wts.tau_max) == (2.0, 2.5, 3)
    assert (wts.state, wts.motor, wts.decay) == (-0.1, -0.25, -0.01)
    assert (wts.lam, wts.mu) == (0.1, 0.25)
    assert wts.pi_by_tau() == (2.0, 0.0, 0.5)
    assert wts.pi_by_tau(5) == (2.0, 0.0, 0.5, 0.0, 0.0)
    assert wts.bonuses == () and wts.unknown == ()
    assert wts.outside_convex == (PI(3), WeightDecay())


def test_weights_of_a_single_term_and_of_zero() -> None:
    assert StatePower().weights() == Weights(state=1.0)
    assert PI(2).weights() == Weights({2: 1.0}, outside_convex=(PI(2),))
    zero = (PI() - PI()).weights()
    assert zero == Weights() and dict(zero.pi) == {}
    assert (zero.w, zero.pi_total, zero.lam, zero.mu, zero.decay, zero.tau_max) == (0.0, 0.0, 0.0, 0.0, 0.0, 1)
    assert zero.pi_by_tau() == (0.0,) and zero.convex_reason is None


def test_equal_terms_are_merged_per_tau() -> None:
    wts = (PI(2) + PI() + 2 * PI(2) - 0.5 * PI()).weights()
    assert dict(wts.pi) == {2: 3.0, 1: 0.5} and list(wts.pi) == [2, 1]  # order of first appearance
    assert wts.pi_by_tau() == (0.5, 3.0)


def test_record_is_frozen_hashable_and_its_mapping_read_only() -> None:
    wts = (PI() - 0.1 * StatePower()).weights()
    assert hash(wts) == hash((PI() - 0.1 * StatePower()).weights())
    with pytest.raises(AttributeError):
        wts.state = 0.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        wts.pi[1] = 2.0  # type: ignore[index]


def test_bonuses_name_the_penalty_terms_with_a_positive_weight() -> None:
    wts = (PI() + 0.1 * WeightDecay() + 0.2 * StatePower() - 0.3 * MotorPower()).weights()
    assert wts.bonuses == (("StatePower", 0.2), ("WeightDecay", 0.1))
    assert (PI() + 0.5 * MotorPower()).weights().bonuses == (("MotorPower", 0.5),)


@pytest.mark.parametrize(
    "objective",
    [
        PI(),
        PI() - 0.1 * StatePower(),
        PI() - 0.1 * StatePower() - 0.2 * MotorPower(),
        3 * PI() - 0.2 * MotorPower(),
        -0.1 * StatePower(),  # w = 0 is allowed: least state power
    ],
)
def test_convex_reason_is_none_for_the_convex_family(objective: pictl.Objective) -> None:
    assert objective.weights().convex_reasons == ()
    assert objective.weights().convex_reason is None


@pytest.mark.parametrize(
    ("objective", "reason"),
    [
        (PI(2) - 0.1 * StatePower(), TAU2),
        (PI() - 0.1 * StatePower() - 0.1 * WeightDecay(), DECAY),
        (PI() + Entropy(), "the convex route does not know the term Entropy()"),
        (
            -2.0 * PI() - 0.1 * StatePower(),
            "a negative weight on PI (-2) asks to minimise a log-determinant, which is not concave",
        ),
        (
            PI() + 0.1 * StatePower(),
            "a positive weight on StatePower (0.1) is a bonus, not a penalty: the objective is then not concave "
            "in Sigma (penalty weights must be >= 0)",
        ),
        (
            PI() - 0.1 * StatePower() + 0.25 * MotorPower(),
            "a positive weight on MotorPower (0.25) is a bonus, not a penalty: the relaxation needs penalty "
            "weights >= 0",
        ),
    ],
)
def test_convex_reason_for_each_kind_of_refusal(objective: pictl.Objective, reason: str) -> None:
    wts = objective.weights()
    assert wts.convex_reasons == (reason,)
    assert wts.convex_reason == reason


def test_convex_reasons_follow_the_objective_then_the_signs() -> None:
    wts = (WeightDecay() + PI(2) + 0.5 * StatePower() - 3 * PI()).weights()
    assert wts.pi_total == -2.0 and wts.w == -3.0
    assert wts.convex_reasons == (
        DECAY,
        TAU2,
        "a negative weight on PI (-2) asks to minimise a log-determinant, which is not concave",
        "a positive weight on StatePower (0.5) is a bonus, not a penalty: the objective is then not concave "
        "in Sigma (penalty weights must be >= 0)",
    )
    assert wts.convex_reason == "; ".join(wts.convex_reasons)


def test_unknown_terms_are_kept_in_order() -> None:
    wts = (Entropy() + PI() - 0.1 * StatePower()).weights()
    assert wts.unknown == (Entropy(),) and wts.outside_convex == (Entropy(),)
    assert (wts.w, wts.lam) == (1.0, 0.1)


def test_weights_check_their_fields() -> None:
    """Weights(state=nan) passed; Weights(pi="x") and pi_by_tau("x") gave Python's errors."""
    from pictl.weights import Weights

    with pytest.raises(pictl.InvalidParameterError, match="Weights: state must be finite, got nan"):
        Weights(state=float("nan"))
    with pytest.raises(pictl.InvalidParameterError, match="Weights: pi must be a mapping lead time -> weight"):
        Weights(pi="x")  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="tau must be an integer >= 1"):
        Weights(pi={0: 1.0})
    with pytest.raises(pictl.InvalidParameterError, match="tau_max must be an integer >= 0"):
        Weights(pi={1: 1.0}).pi_by_tau("x")  # type: ignore[arg-type]
    assert Weights(pi={1: 2, 3: 1}, state=-1).pi_by_tau() == (2.0, 0.0, 1.0)
