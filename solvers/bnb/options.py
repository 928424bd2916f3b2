"""Options of the branch-and-bound backend (``solvers.maximize(..., backend="bnb", **options)``)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pictl import InvalidParameterError
from solvers._options import Custom, Flag, Integer, Real, option, parameterization_or_none

__all__ = ["MAX_DIM", "MAX_GRID_POINTS", "BnbOptions", "check_box"]

#: Largest number of parameters the backend branches over.
MAX_DIM = 3
#: Most grid points of the local-maxima scan (the per-dimension count is lowered to fit).
MAX_GRID_POINTS = 20_000


def _real(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return None
    return float(v)


def check_box(name: str, value: Any) -> tuple[tuple[str, float, float], ...]:
    """``{parameter: (lo, hi)}`` with finite ``lo <= hi``, as sorted triples (names checked by the backend)."""
    if value is None:
        return ()
    if isinstance(value, tuple) and all(isinstance(t, tuple) and len(t) == 3 for t in value):
        return value
    if not isinstance(value, Mapping) or not value:
        raise InvalidParameterError(f"option {name!r} must be a non-empty dict parameter -> (lo, hi), "
                                    f"got {type(value).__name__}")
    out = []
    for key, side in value.items():
        try:
            lo, hi = side
        except (TypeError, ValueError):
            raise InvalidParameterError(f"option {name!r}: parameter {key!r} needs a pair (lo, hi), "
                                        f"got {side!r:.40}") from None
        flo, fhi = _real(lo), _real(hi)
        if flo is None or fhi is None or not (math.isfinite(flo) and math.isfinite(fhi)):
            raise InvalidParameterError(f"option {name!r}: parameter {key!r} has a side ({lo!r:.20}, {hi!r:.20}) "
                                        "that is not a pair of finite real numbers")
        if flo > fhi:
            raise InvalidParameterError(f"option {name!r}: parameter {key!r} has lo = {flo:g} > hi = {fhi:g}")
        out.append((str(key), flo, fhi))
    return tuple(out)


@dataclass(frozen=True)
class BnbOptions:
    """Options of the branch-and-bound backend.

    Attributes
    ----------
    parameterization : pictl.Rotation, pictl.FullMatrix (m n <= 3) or compatible (required)
        ``C = C(theta)``, at most 3 parameters; another parameterisation needs a method
        ``deviation_bound(lo, hi, centre)`` (an upper bound of ``|C(theta) - C(centre)|_2``).
    box : dict name -> (lo, hi) (required)
        The box of parameters, finite ``lo <= hi``; ``lo == hi`` fixes a parameter.
    tol : float
        Certification tolerance: stop when ``bound - value <= tol * max(1, |bound|)`` (1e-9).
    max_boxes : int
        Most boxes bounded (200000); then the status is ``local_optimum`` with bound and gap.
    grid : int
        Points per free dimension of the local-maxima scan (201; at most 20000 in all).
    certify_local : bool
        Certify each local maximum of the grid scan as the maximum of its basin's box by a branch
        and bound on that box (default True).
    verbose : bool
        Print the search's progress.
    """

    parameterization: Any = option(None, "pictl.Rotation, pictl.FullMatrix (m n <= 3) or an object with "
                                         "deviation_bound (required)",
                                   Custom(parameterization_or_none, "a parameterisation"))
    box: tuple[tuple[str, float, float], ...] = option(
        (), "dict parameter -> (lo, hi), finite lo <= hi (required)", Custom(check_box, "a dict name -> (lo, hi)"))
    tol: float = option(1e-9, "certification tolerance (> 0, default 1e-9)", Real(positive=True))
    max_boxes: int = option(200_000, "most boxes bounded (int >= 1, default 200000)", Integer(1, 10**9))
    grid: int = option(201, "grid points per free dimension of the local-maxima scan (int >= 2, default 201)",
                       Integer(2, MAX_GRID_POINTS))
    certify_local: bool = option(True, "bool: certify each local maximum on its basin's box (default True)", Flag())
    verbose: bool = option(False, "bool: print the search's progress", Flag())
