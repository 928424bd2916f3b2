"""The one option validator: keyword options -> a backend's frozen, typed ``Options`` dataclass.

Every option of every backend is a dataclass field declared with :func:`option`, which
records its documentation and its :class:`Check`. :func:`parse_options` rejects unknown
names (listing the valid ones with their documentation) and runs each given value through
its check, so a wrong name or type raises :class:`pictl.InvalidParameterError` before any
solver runs. The same checks validate IPOPT's own options (:mod:`solvers.casadi.options`).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from pictl import InvalidParameterError
from pictl.checks import check_parameterization

__all__ = [
    "choices_of",
    "Check",
    "Choice",
    "Custom",
    "Flag",
    "Integer",
    "Real",
    "option",
    "parse_options",
]

T = TypeVar("T")

#: Largest integer option (IPOPT, Clarabel and SCS take iteration counts as C ints).
C_INT_MAX = 2**31 - 1


class Check:
    """Validate and normalise one option value; subclasses say what they accept."""

    def __call__(self, name: str, value: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> str:
        """What the check accepts, in words (for error messages)."""
        return "any value"


def _finite_real(value: Any) -> float | None:
    """``float(value)`` for a finite real number that is not a bool, else None."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return None
    try:
        f = float(value)
    except OverflowError:  # an int beyond the float range
        return None
    return f if math.isfinite(f) else None


@dataclass(frozen=True)
class Real(Check):
    """A finite real number, optionally ``> 0`` (``positive``), ``>= 0`` (``nonnegative``) or None."""

    positive: bool = False
    nonnegative: bool = False
    optional: bool = False

    def __call__(self, name: str, value: Any) -> float | None:
        if value is None and self.optional:
            return None
        f = _finite_real(value)
        if f is None or (self.positive and f <= 0) or (self.nonnegative and f < 0):
            raise InvalidParameterError(f"option {name!r} must be {self.describe()}, got {value!r:.40}")
        return f

    def describe(self) -> str:
        text = "a finite real number" + (" > 0" if self.positive else " >= 0" if self.nonnegative else "")
        return text + (" or None" if self.optional else "")


@dataclass(frozen=True)
class Integer(Check):
    """An integer in ``[lo, hi]`` (an integral float such as ``8.0`` is accepted), or None if optional."""

    lo: int = 0
    hi: int | None = C_INT_MAX
    optional: bool = False

    def __call__(self, name: str, value: Any) -> int | None:
        if value is None and self.optional:
            return None
        out: int | None = None
        if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
            out = int(value)
        else:
            f = _finite_real(value)
            if f is not None and f.is_integer():
                out = int(f)
        if out is None or out < self.lo or (self.hi is not None and out > self.hi):
            raise InvalidParameterError(f"option {name!r} must be {self.describe()}, got {value!r:.40}")
        return out

    def describe(self) -> str:
        text = f"an integer >= {self.lo}" if self.hi is None else f"an integer in [{self.lo}, {self.hi}]"
        return text + (" or None" if self.optional else "")


@dataclass(frozen=True)
class Flag(Check):
    """True or False."""

    def __call__(self, name: str, value: Any) -> bool:
        if not isinstance(value, (bool, np.bool_)):
            raise InvalidParameterError(f"option {name!r} must be True or False, got {value!r:.40}")
        return bool(value)

    def describe(self) -> str:
        return "True or False"


@dataclass(frozen=True)
class Choice(Check):
    """One of a few strings (case-insensitive; normalised to lower case)."""

    values: tuple[str, ...]

    def __call__(self, name: str, value: Any) -> str:
        if not isinstance(value, str) or value.lower() not in self.values:
            raise InvalidParameterError(f"option {name!r} must be {self.describe()}, got {value!r:.40}")
        return value.lower()

    def describe(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


@dataclass(frozen=True)
class Custom(Check):
    """A check written as a function ``(name, value) -> normalised value``."""

    func: Callable[[str, Any], Any]
    text: str

    def __call__(self, name: str, value: Any) -> Any:
        return self.func(name, value)

    def describe(self) -> str:
        return self.text


def parameterization_or_none(name: str, value: Any) -> Any:
    """``None`` or a parameterisation (:func:`pictl.checks.check_parameterization`: ``names`` and ``matrix(theta)``).

    Whether a backend can pose it is that backend's question (it needs the loop: a status
    ``not_supported`` with the reason); a value that is no parameterisation at all (a number, a
    string) is an ill-typed option.
    """
    return None if value is None else check_parameterization(value, name)


def option(default: Any, doc: str, check: Check) -> Any:
    """A dataclass field of an ``Options`` class, with its documentation and its check.

    ``default`` may be a zero-argument callable for mutable defaults (a ``default_factory``).
    """
    meta = {"doc": doc, "check": check}
    if callable(default) and not isinstance(default, type):
        return dataclasses.field(default_factory=default, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def choices_of(cls: type, name: str) -> tuple[Any, ...]:
    """The allowed values of the :class:`Choice` option ``name`` of the ``Options`` dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name and isinstance(f.metadata.get("check"), Choice):
            return tuple(f.metadata["check"].values)
    raise KeyError(f"{cls.__name__} has no choice option {name!r}")


def parse_options(backend: str, cls: type[T], options: Mapping[str, Any]) -> T:
    """Map keyword ``options`` onto the dataclass ``cls`` (the options of ``backend``).

    Parameters
    ----------
    backend : str
        Backend name, for the messages.
    cls : dataclass type
        Its fields are declared with :func:`option`.
    options : mapping
        The keyword options as given by the user.

    Returns
    -------
    instance of cls
        Defaults for the options not given, checked and normalised values for the others.

    Raises
    ------
    InvalidParameterError
        An unknown option (the message lists the valid ones) or a value its check rejects.
    """
    if isinstance(options, cls):
        return options
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(str(k) for k in options if k not in fields)
    if unknown:
        valid = "; ".join(f"{n}: {f.metadata.get('doc', '')}" for n, f in fields.items())
        raise InvalidParameterError(
            f"unknown option(s) {', '.join(map(repr, unknown))} for the {backend} backend; valid options are {valid}"
        )
    values: dict[str, Any] = {}
    for key, value in options.items():
        check = fields[key].metadata.get("check")
        values[key] = check(key, value) if check is not None else value
    return cls(**values)
