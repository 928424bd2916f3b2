"""Argument checks shared by :mod:`pictl.learning` (every failure is a :class:`pictl.PictlError`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pictl._errors import InvalidParameterError
from pictl.checks import check_int, check_nonnegative, check_positive
from pictl.loop import check_loop

__all__ = [
    "check_int",
    "check_rate",
    "check_nonnegative",
    "check_positive",
    "check_forgetting",
    "check_loop",
    "check_probability",
]

Array = NDArray[np.float64]


def check_rate(value: object, name: str = "eps") -> float:
    """A learning rate: a finite real number > 0."""
    return check_positive(f"learning rate {name}", value)


def check_forgetting(value: object) -> float:
    """RLS forgetting factor, a real number in (0, 1]."""
    f = check_positive("forgetting factor", value)
    if f > 1.0:
        raise InvalidParameterError(f"forgetting factor must lie in (0, 1], got {value!r}")
    return f


def check_probability(name: str, value: object) -> float:
    """A level strictly between 0 and 1 (for confidence intervals)."""
    v = check_positive(name, value)
    if v >= 1.0:
        raise InvalidParameterError(f"{name} must lie strictly between 0 and 1, got {value!r}")
    return v


