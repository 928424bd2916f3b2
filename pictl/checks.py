"""Argument checks for arrays and numbers shared by the pictl modules (shape, finiteness, covariance tests).

The loop check, :func:`pictl.loop.check_loop`, lives with :class:`~pictl.loop.LinearLoop`.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import (
    AllocationError,
    InvalidParameterError,
    NoiseCovarianceError,
    NonFiniteError,
    PictlError,
    ShapeError,
    SingularNoiseError,
)

__all__ = [
    "as_matrix",
    "as_square_stack",
    "check_covariance",
    "check_tau",
    "check_positive",
    "check_nonnegative",
    "check_int",
    "as_real_array",
    "SYMMETRY_RTOL",
    "MAX_ABS",
    "MAX_TAU",
    "MAX_ELEMENTS",
    "check_allocation",
    "check_real",
    "broadcast_batch",
    "noise_scale",
    "is_number",
    "short",
    "describe",
]

_TINY = float(np.finfo(float).tiny)

#: Relative tolerance under which an asymmetric covariance is symmetrised silently.
SYMMETRY_RTOL = 1e-8

#: Largest entry magnitude accepted in a matrix argument: beyond it, the products of the
#: Lyapunov equation and the log-determinants overflow double precision.
MAX_ABS = 1e100

#: Largest lead time ``tau``: the tau-step sums (Eq. 34) take ``tau`` matrix products.
MAX_TAU = 100_000

#: Largest number of float entries one array built from the arguments' sizes and counts may have
#: (10^8 entries, 800 MB): beyond it numpy raises MemoryError or "maximum dimension exceeded".
MAX_ELEMENTS = 100_000_000


def _to_float_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a float array; strings, booleans, complex and ragged input are rejected.

    ``np.asarray(..., dtype=float)`` alone would parse ``"1.5"``, turn ``True`` into 1,
    drop imaginary parts (with only a warning) and make ``None`` a NaN.
    """
    if isinstance(value, (str, bytes)):
        raise ShapeError(f"{name} must be a real numeric array, got a {type(value).__name__}: {value!r:.40}")
    _refuse_masked(name, value)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged rows
        raise ShapeError(f"{name} must be a real numeric array, got {type(value).__name__}: {exc}") from None
    kind = raw.dtype.kind
    if kind == "c":
        raise ShapeError(f"{name} must be real, got a complex array (dtype {raw.dtype})")
    if kind == "b":
        raise ShapeError(f"{name} must be a real numeric array, got booleans")
    if kind == "O":
        for x in raw.flat:
            if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
                raise ShapeError(f"{name} must be a real numeric array, but it holds {type(x).__name__} {x!r:.40}")
    elif kind not in "iuf":
        raise ShapeError(f"{name} must be a real numeric array, got dtype {raw.dtype}")
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ShapeError(f"{name} must be a real numeric array, got {type(value).__name__}: {exc}") from None
    return arr


def _refuse_masked(name: str, value: object) -> None:
    """Refuse ``numpy.ma`` masked arrays (also inside lists): ``np.asarray`` would drop the mask."""
    masked = isinstance(value, np.ma.MaskedArray)
    if not masked and isinstance(value, (list, tuple)):
        stack: list[object] = list(value)
        seen = 0
        while stack and seen < 10_000:  # rows of nested lists; bounded for huge inputs
            x = stack.pop()
            seen += 1
            if isinstance(x, np.ma.MaskedArray):
                masked = True
                break
            if isinstance(x, (list, tuple)):
                stack.extend(x)
    if masked:
        raise ShapeError(
            f"{name} must be a plain real numeric array, got a masked array (numpy.ma): pictl would ignore "
            f"its mask; pass {name}.filled(...) or the unmasked data explicitly"
        )


def noise_scale(value: NDArray[np.float64]) -> NDArray[np.float64]:
    """Power-of-two scale of each matrix of a stack ``(..., n, n)``: ``2^e`` with ``max |value| in [2^(e-1), 2^e)``.

    Dividing by it is exact, so a covariance can be normalised to entries of order 1
    before determinants or factorisations that would underflow or overflow (the
    predictive information does not depend on the noise scale; covariances scale with
    it). A zero matrix has scale 1.
    """
    amax = np.max(np.abs(value), axis=(-2, -1))
    _, e = np.frexp(amax)
    return np.ldexp(1.0, e)


def _check_normal_scale(name: str, amax: float) -> None:
    if 0.0 < amax < _TINY:
        raise NoiseCovarianceError(
            f"{name} has scale {amax:.3g}, below the smallest normal double {_TINY:.3g}: its entries have lost "
            "precision. The predictive information does not depend on the noise scale: multiply the noise "
            "covariances by a common factor"
        )


def broadcast_batch(name_a: str, a: NDArray[np.float64], name_b: str, b: NDArray[np.float64]) -> tuple[int, ...]:
    """Broadcast batch shape of two stacks ``(..., n, n)``, or a :class:`ShapeError` naming both.

    Numpy's broadcasting rules apply to the leading (batch) axes: a single matrix, or a
    stack with size 1 along an axis, pairs with any stack.
    """
    try:
        return tuple(np.broadcast_shapes(a.shape[:-2], b.shape[:-2]))
    except ValueError:
        raise ShapeError(
            f"{name_a} and {name_b} have batch shapes that do not broadcast: {name_a} has shape {a.shape} "
            f"(batch {a.shape[:-2]}), {name_b} has shape {b.shape} (batch {b.shape[:-2]}); along every batch "
            "axis the sizes must be equal or 1"
        ) from None


def _check_entries(name: str, arr: NDArray[np.float64]) -> None:
    """Finite entries of magnitude at most :data:`MAX_ABS`, else :class:`NonFiniteError`."""
    if arr.size == 0:
        return
    amax = float(np.max(np.abs(arr)))
    if amax <= MAX_ABS:
        return
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} contains NaN or infinite entries")
    raise NonFiniteError(
        f"{name} has an entry of magnitude {amax:.3g} > {MAX_ABS:g}: products of such entries overflow; "
        "rescale the problem"
    )


def as_real_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of any shape (rejecting strings, bools, complex)."""
    arr = _to_float_array(name, value)
    _check_entries(name, arr)
    return arr


def as_matrix(
    name: str,
    value: ArrayLike,
    rows: int | None = None,
    cols: int | None = None,
) -> NDArray[np.float64]:
    """Return ``value`` as a finite 2-D float array, checking its shape.

    Parameters
    ----------
    name : str
        Argument name used in error messages.
    value : array_like
        The matrix.
    rows, cols : int, optional
        Required number of rows / columns.

    Raises
    ------
    ShapeError
        Not 2-D, or the wrong size.
    NonFiniteError
        Contains NaN or infinity.
    """
    arr = _to_float_array(name, value)
    if arr.ndim != 2:
        raise ShapeError(f"{name} must be a 2-D matrix, got an array of shape {arr.shape}")
    want_r = "any" if rows is None else rows
    want_c = "any" if cols is None else cols
    if (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        raise ShapeError(f"{name} must have shape ({want_r}, {want_c}), got {arr.shape}")
    _check_entries(name, arr)
    return arr


def as_square_stack(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of shape ``(..., n, n)``."""
    arr = _to_float_array(name, value)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
        raise ShapeError(f"{name} must be a square matrix or a stack (..., n, n), got shape {arr.shape}")
    if arr.shape[-1] == 0:
        raise ShapeError(f"{name} must be at least 1 x 1, got shape {arr.shape}")
    _check_entries(name, arr)
    return arr


def check_covariance(
    name: str,
    value: NDArray[np.float64],
    *,
    definite: bool = False,
    singular_error: bool = False,
) -> NDArray[np.float64]:
    """Check that ``value`` is a symmetric positive (semi)definite matrix (or stack).

    Asymmetry up to :data:`SYMMETRY_RTOL` relative to the largest entry (of each
    matrix of a stack) is removed by symmetrisation; more raises. 1 x 1 and 2 x 2
    stacks use closed-form eigenvalues, larger ones ``eigvalsh``.

    Parameters
    ----------
    name : str
        Argument name used in error messages.
    value : ndarray, shape (..., n, n)
        The matrix or stack.
    definite : bool, default False
        Require positive definiteness (smallest eigenvalue above ``1e-12`` times the
        largest entry).
    singular_error : bool, default False
        With ``definite``, report a positive semidefinite but singular matrix as
        :class:`SingularNoiseError` (the predictive information is infinite).

    Returns
    -------
    ndarray
        The symmetrised matrix.

    Raises
    ------
    NoiseCovarianceError
        Asymmetric beyond tolerance, or with a negative eigenvalue (or a non-positive
        one when ``definite``).
    SingularNoiseError
        Singular, when ``definite`` and ``singular_error``.
    """
    if value.size == 0:
        return value.copy()
    n = value.shape[-1]
    if value.ndim == 2 and n == 2:  # one 2 x 2 matrix: plain floats, no array overhead
        return _check_covariance_2x2(name, value, definite, singular_error)
    scale = np.max(np.abs(value), axis=(-2, -1))  # per matrix
    if definite:
        _check_normal_scale(name, float(np.min(np.where(scale > 0, scale, np.inf))))
    if n > 1 and np.any(((scale > 0) & (scale < 2.0**-500)) | (scale > 2.0**500)):  # zero matrices stay
        # scale-free: the eigenvalue tests below run on the matrices normalised by a power of two
        s2 = noise_scale(value)
        try:
            sym = check_covariance(name, value / s2[..., None, None], definite=definite, singular_error=singular_error)
        except NoiseCovarianceError as exc:
            raise type(exc)(f"{exc} (of {name} normalised by its scale, about {float(np.max(s2)):.3g})") from None
        return sym * s2[..., None, None]
    if n == 1:
        sym = value.copy()
    check_symmetric(name, value, NoiseCovarianceError)
    safe = np.maximum(scale, 1e-300)
    if n == 1:
        lo = value[..., 0, 0]
    elif n == 2:
        sym = 0.5 * (value + np.swapaxes(value, -1, -2))
        d11, d12, d22 = sym[..., 0, 0], sym[..., 0, 1], sym[..., 1, 1]
        half = 0.5 * (d11 + d22)
        det = d11 * d22 - d12 * d12
        hi = half + np.sqrt(np.maximum(half * half - det, 0.0))
        # smallest eigenvalue det / hi avoids the cancellation of half - sqrt(...)
        lo = np.where(hi > 0, det / np.where(hi > 0, hi, 1.0), half - np.sqrt(np.maximum(half * half - det, 0.0)))
    else:
        sym = np.asarray(0.5 * (value + np.swapaxes(value, -1, -2)), dtype=np.float64)
        lo = np.asarray(np.linalg.eigvalsh(sym)[..., 0], dtype=np.float64)
    tol = 1e-12 * safe
    if np.any(lo < -tol) or (definite and np.any(lo <= tol)):
        k = int(np.argmin(np.ravel(lo / safe)))
        _raise_not_definite(name, float(np.ravel(lo)[k]), float(np.ravel(tol)[k]), definite, singular_error)
    return sym


def check_symmetric(name: str, value: NDArray[np.float64],
                    error: type[PictlError] = InvalidParameterError) -> None:
    """Check that a matrix or stack ``(..., n, n)`` is symmetric up to :data:`SYMMETRY_RTOL`.

    The tolerance is relative to the largest entry of each matrix; non-finite entries are left to
    the caller (they neither pass nor fail here).

    Raises
    ------
    InvalidParameterError
        ``value`` is asymmetric beyond the tolerance (``error``: :class:`NoiseCovarianceError`
        for a covariance, :func:`check_covariance`).
    """
    if value.size == 0 or value.shape[-1] < 2:
        return
    with np.errstate(invalid="ignore"):
        finite = np.where(np.isfinite(value), value, 0.0)
        asym = np.max(np.abs(finite - np.swapaxes(finite, -1, -2)), axis=(-2, -1))
        rel = asym / np.maximum(np.max(np.abs(finite), axis=(-2, -1)), 1e-300)
    if np.any(rel > SYMMETRY_RTOL):
        k = int(np.argmax(rel))
        _raise_asymmetric(name, float(np.ravel(asym)[k]), float(np.ravel(rel)[k]), error)


def _raise_asymmetric(name: str, asym: float, rel: float, error: type[PictlError] = NoiseCovarianceError) -> None:
    raise error(
        f"{name} must be symmetric: largest |{name} - {name}^T| entry is {asym:.3g} "
        f"(relative {rel:.3g}, tolerance {SYMMETRY_RTOL:g})"
    )


def _raise_not_definite(name: str, lo: float, tol: float, definite: bool, singular_error: bool) -> None:
    if lo < -tol:
        raise NoiseCovarianceError(
            f"{name} must be positive {'definite' if definite else 'semidefinite'}, but it is indefinite: "
            f"its smallest eigenvalue is {lo:.3g}"
        )
    if singular_error:
        raise SingularNoiseError(
            f"{name} is singular (smallest eigenvalue {lo:.3g}): the predictive information is infinite (Eq. 16)"
        )
    raise NoiseCovarianceError(f"{name} must be positive definite, but its smallest eigenvalue is {lo:.3g}")


def _check_covariance_2x2(
    name: str, value: NDArray[np.float64], definite: bool, singular_error: bool
) -> NDArray[np.float64]:
    (a, b), (c, d) = value.tolist()
    scale = max(abs(a), abs(b), abs(c), abs(d))
    if definite:
        _check_normal_scale(name, scale)
    if scale > 0.0 and not 2.0**-500 <= scale <= 2.0**500:  # scale-free: test the normalised matrix
        # divide by the power of two (a subnormal scale's inverse 2^1030 would overflow)
        f = math.ldexp(1.0, math.frexp(scale)[1])
        try:
            return _check_covariance_2x2(name, value / f, definite, singular_error) * f
        except NoiseCovarianceError as exc:
            raise type(exc)(f"{exc} (of {name} normalised by its scale {scale:.3g})") from None
    safe = max(scale, 1e-300)
    if abs(b - c) > SYMMETRY_RTOL * safe:
        _raise_asymmetric(name, abs(b - c), abs(b - c) / safe)
    off = 0.5 * (b + c)
    half = 0.5 * (a + d)
    det = a * d - off * off
    root = math.sqrt(max(half * half - det, 0.0))
    hi = half + root
    lo = det / hi if hi > 0 else half - root
    tol = 1e-12 * safe
    if lo < -tol or (definite and lo <= tol):
        _raise_not_definite(name, lo, tol, definite, singular_error)
    return np.array([[a, off], [off, d]])


def _integer(value: object) -> int | None:
    """``value`` as an int if it is an integer or an integral real (``2.0``), else None (bools are not)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real) and float(value).is_integer():
        return int(float(value))
    return None


def check_tau(tau: object) -> int:
    """Return ``tau`` as an int >= 1, or raise :class:`InvalidParameterError`."""
    out = _integer(tau)  # 2.0 is accepted as 2
    if out is None or out < 1:
        raise InvalidParameterError(f"tau must be an integer >= 1, got {tau!r}")
    if out > MAX_TAU:
        raise InvalidParameterError(f"tau must be at most {MAX_TAU}, got {tau!r}")
    return out


def check_int(name: str, value: object, minimum: int | None) -> int:
    """Return ``value`` as an int >= ``minimum`` (any int if None) or raise :class:`InvalidParameterError`.

    Integral floats (``3.0``) and numpy integers are accepted; bools, strings, NaN and
    fractions are not.
    """
    out = _integer(value)
    if out is None:
        want = "an integer" if minimum is None else f"an integer >= {minimum}"
        raise InvalidParameterError(f"{name} must be {want}, got {value!r:.40}")
    if minimum is not None and out < minimum:
        raise InvalidParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return out


def check_parameterization(value: object, name: str = "parameterization",
                           needs: tuple[str, ...] = ("matrix",)) -> Any:
    """``value`` if it is a controller parameterisation (:class:`pictl.Parameterization`), else an error.

    Raises :class:`InvalidParameterError` naming ``name`` otherwise.

    A parameterisation has ``names`` and the methods in ``needs`` (``matrix(theta)`` by default;
    gradients over theta need ``check_params`` and ``jacobian`` too).
    """
    if getattr(value, "names", None) is None or not all(callable(getattr(value, m, None)) for m in needs):
        raise InvalidParameterError(
            f"{name} must be a parameterisation of the controller (an object with names and "
            f"{', '.join(f'{m}(theta)' for m in needs)}, for example pictl.Rotation() or pictl.FullMatrix(m, n)), "
            f"got {value!r:.60}"
        )
    return value


def check_file_path(path: object, name: str = "path") -> Path:
    """``path`` as a :class:`pathlib.Path` naming a file to write, or :class:`InvalidParameterError`.

    A ``str`` or ``os.PathLike`` that is not empty, not ``"."`` and not an existing directory.
    """
    if not isinstance(path, (str, os.PathLike)) or str(path) in ("", "."):
        raise InvalidParameterError(f"{name} must be a file name (str or os.PathLike), got {path!r:.60}")
    p = Path(path)
    if p.is_dir():
        raise InvalidParameterError(f"{name} must be a file name, but {str(p)!r} is a directory")
    return p


def check_allocation(what: str, entries: int, limit: int = MAX_ELEMENTS) -> None:
    """Raise :class:`AllocationError` (an :class:`InvalidParameterError`) if an array of ``entries``
    floats for ``what`` would exceed ``limit``."""
    if entries > limit:
        size = f"{float(entries):.3g}" if entries < 1e300 else f"about 10^{len(str(int(entries))) - 1}"
        raise AllocationError(
            f"{what} would need an array of {size} entries (more than {limit:.3g}); reduce the sizes or counts"
        )


def _check_real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidParameterError(f"{name} must be a real number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an int beyond the float range
        raise InvalidParameterError(f"{name} must be finite, got {value!r:.40}") from None
    if not np.isfinite(v):
        raise InvalidParameterError(f"{name} must be finite, got {value!r}")
    return v


def check_real(name: str, value: object) -> float:
    """Return ``value`` as a finite float, or raise :class:`InvalidParameterError`."""
    return _check_real(name, value)


def check_positive(name: str, value: object) -> float:
    """Return ``value`` as a finite float > 0, or raise :class:`InvalidParameterError`."""
    v = _check_real(name, value)
    if v <= 0:
        raise InvalidParameterError(f"{name} must be > 0, got {value!r}")
    return v


def check_nonnegative(name: str, value: object) -> float:
    """Return ``value`` as a finite float >= 0, or raise :class:`InvalidParameterError`."""
    v = _check_real(name, value)
    if v < 0:
        raise InvalidParameterError(f"{name} must be >= 0, got {value!r}")
    return v


# -- how a message names a value (loop files, study specs) ----------------------------------------------


def is_number(x: object) -> bool:
    """Whether ``x`` is a real number (``bool`` is not one, though Python counts it as an int)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def short(x: object, limit: int = 60) -> str:
    """``str(x)`` cut to ``limit`` characters (a 4000-digit integer or a long string stays readable)."""
    text = str(x)
    return text if len(text) <= limit else f"{text[: limit - 20]}...{text[-12:]} ({len(text)} characters)"


def describe(x: object) -> str:
    """``x`` as an error message names it: ``the string 'abc'``, ``a table``, ``a list of 3 entries``, ``0.5``."""
    if isinstance(x, str):
        return f"the string {short(repr(x))}"
    if isinstance(x, bool):
        return f"the boolean {str(x).lower()}"
    if isinstance(x, Mapping):
        return "a table"
    if isinstance(x, list):
        return f"a list of {len(x)} entries"
    if isinstance(x, numbers.Integral) and abs(int(x)) > 10**30:
        return f"an integer of {len(str(abs(int(x))))} digits"
    if is_number(x):
        return repr(x)
    return f"{type(x).__name__} {short(repr(x))}"
