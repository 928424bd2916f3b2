"""Outcomes of the learning tools as string-valued enums (``enum.StrEnum``).

Members compare equal to their values (``StopReason.CONVERGED == "converged"``) and
serialise to them in JSON and f-strings, so code written against the old plain strings
keeps working.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["StopReason", "StationaryKind"]


class StopReason(StrEnum):
    """Why an iteration of a rule's mean update ended (:attr:`FixedPoint.reason`, :attr:`LearningPath.reason`).

    A :func:`~pictl.learning.expected_path` ``stop`` callback may end a path with its own
    string reason instead.
    """

    #: ``|dC|_F`` fell below the tolerance.
    CONVERGED = "converged"
    #: The update failed, became non-finite or made the closed loop unstable.
    DIVERGED = "diverged"
    #: The iterates repeat with a period >= 2.
    CYCLING = "cycling"
    #: All allowed steps ran (``max_steps`` of :func:`~pictl.learning.find_fixed_point`, ``steps`` of a path).
    STEPS = "steps"
    #: The ``time_limit`` of :func:`~pictl.learning.find_fixed_point` passed first.
    TIME = "time limit"


class StationaryKind(StrEnum):
    """What kind of point :func:`~pictl.learning.judge` found (:attr:`Verdict.kind`)."""

    #: The relative gradient is above tolerance.
    NOT_STATIONARY = "not stationary"
    #: Stationary; the Hessian was not computed.
    STATIONARY = "stationary"
    #: Stationary with a negative definite Hessian (up to flat directions).
    MAXIMUM = "maximum"
    #: Stationary with a positive definite Hessian (up to flat directions).
    MINIMUM = "minimum"
    #: Stationary with Hessian eigenvalues of both signs.
    SADDLE = "saddle"
    #: Stationary with every Hessian eigenvalue within tolerance of zero.
    DEGENERATE = "degenerate"
