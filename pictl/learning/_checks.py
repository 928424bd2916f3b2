"""Argument checks shared by :mod:`pictl.learning` (every failure is a :class:`pictl.PictlError`)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError
from pictl.checks import as_matrix, check_covariance, check_int, check_nonnegative, check_positive
from pictl.loop import LinearLoop, check_loop

__all__ = [
    "check_int",
    "check_rate",
    "check_nonnegative",
    "check_positive",
    "check_forgetting",
    "check_loop",
    "check_probability",
    "check_optimum_sigma",
    "start_labels",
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


def check_optimum_sigma(loop: LinearLoop, optimum_sigma: ArrayLike) -> Array:
    """``optimum_sigma`` as a stationary covariance of ``loop``: a finite symmetric positive definite (n, n) matrix.

    Raises
    ------
    ShapeError, NonFiniteError
        Not a finite (n, n) matrix.
    NoiseCovarianceError
        Not symmetric (beyond rounding) or not positive definite: no stationary covariance is.
    """
    return check_covariance("optimum_sigma", as_matrix("optimum_sigma", optimum_sigma, loop.n, loop.n), definite=True)


def start_labels(labels: object, count: int) -> list[str]:
    """The names of ``count`` given starts: ``labels`` (a sequence of strings) or ``"start 0"``, ..."""
    if labels is None:
        return [f"start {i}" for i in range(count)]
    if isinstance(labels, (str, bytes)) or not isinstance(labels, Iterable):
        raise InvalidParameterError(
            f"labels must be a sequence of strings, one per start, got {type(labels).__name__} {labels!r:.40}"
        )
    names = list(labels)
    if len(names) != count:
        raise InvalidParameterError(f"labels must name every start: {len(names)} labels for {count} starts")
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise InvalidParameterError(f"labels[{i}] must be a string, got {type(name).__name__} {name!r:.40}")
    return names
