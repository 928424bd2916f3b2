"""Argument checks shared by the front door, the backends and the cross-check."""

from __future__ import annotations

from collections.abc import Sequence

from pictl import Budget, Objective, PictlError
from pictl._validation import check_loop

__all__ = ["check_problem"]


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
    return out  # type: ignore[return-value]
