"""Argument checks shared by the front door, the backends and the cross-check."""

from __future__ import annotations

from collections.abc import Sequence

from pictl import Budget, InvalidParameterError, Objective, PictlError
from pictl.loop import check_loop

__all__ = ["check_penalty_signs", "check_problem"]


def check_penalty_signs(objective: Objective) -> None:
    """Refuse a StatePower, MotorPower or WeightDecay term with a positive weight (a bonus, not a penalty).

    Checked at the front door, so that every backend gives the same answer to the same problem.

    Raises
    ------
    InvalidParameterError
        In ``PI - lam * Penalty`` the coefficient ``lam`` is < 0.
    """
    bonuses = objective.weights().bonuses
    if bonuses:
        name, w = bonuses[0]
        raise InvalidParameterError(
            f"penalty weights must be >= 0: the objective contains +{w:g} * {name}(), i.e. "
            f"PI - lam * {name}() with lam = {-w:g} < 0. Write the penalty as PI() - lam * {name}() with lam >= 0."
        )


def check_problem(loop: object, objective: object, constraints: Sequence[object] = ()) -> tuple[Budget, ...]:
    """Check the types of a problem's parts and return the constraints as a tuple.

    Raises
    ------
    PictlError
        ``loop`` is not a :class:`pictl.LinearLoop`, ``objective`` not a
        :class:`pictl.Objective`, or a constraint not a :class:`pictl.Budget`.
    """
    check_loop(loop)
    if not isinstance(objective, Objective):
        raise PictlError(f"objective must be a pictl.Objective, got {type(objective).__name__}")
    try:
        out = tuple(constraints)
    except TypeError:
        raise PictlError(
            f"constraints must be a sequence of pictl.Budget objects (term <= P), got {type(constraints).__name__}"
        ) from None
    for c in out:
        if not isinstance(c, Budget):
            raise PictlError(f"constraints must be pictl.Budget objects (term <= P), got {type(c).__name__}")
    check_penalty_signs(objective)
    return out  # type: ignore[return-value]
