"""python-control ``StateSpace`` in and out: strict reading of ``(A, B, C, D, dt)``.

The paper's sensors ARE the state (Eq. 6: ``s[t+1] = T s[t] + V a[t] + rho``), so a system
whose output is not the state (``C != I`` or ``D != 0``) is refused with a message saying how
to transform it. python-control itself is imported only by :func:`to_statespace` (it takes
about a second to import); reading a system needs only its attributes.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from pictl._errors import PictlError

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = ["read_statespace", "loop_dt", "to_statespace"]

Array = NDArray[np.float64]

#: Relative tolerance for "C is the identity" and "D is zero".
IDENTITY_RTOL = 1e-12


def _real(name: str, value: Any) -> Array:
    arr = np.asarray(value)
    if arr.dtype.kind == "c":
        if np.any(np.imag(arr) != 0):
            raise PictlError(
                f"sys.{name} is complex: pictl's loops are real (Eq. 6-10); give a real realisation, e.g. "
                "the real Schur or modal form (control.canonical_form(sys, 'modal'))"
            )
        arr = np.real(arr)
    if arr.dtype.kind not in "iuf":
        raise PictlError(f"sys.{name} must be a real numeric matrix, got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2:
        raise PictlError(f"sys.{name} must be a 2-D matrix, got shape {arr.shape}")
    return arr


def read_statespace(sys: Any, *, continuous: bool) -> tuple[Array, Array, float | bool | None]:
    """``(A, B, dt)`` of a StateSpace whose output is its state, else a :class:`PictlError`.

    Parameters
    ----------
    sys : control.StateSpace
        Any object with ``A``, ``B``, ``C``, ``D`` and ``dt`` attributes.
    continuous : bool
        Whether a continuous-time system (``dt == 0``) is expected; otherwise a discrete one.

    Returns
    -------
    A, B : ndarray
    dt : float, True or None
        ``sys.dt`` as given (True: discrete with unspecified sampling time).

    Raises
    ------
    PictlError
        Not a StateSpace, complex matrices, ``C`` not the identity, ``D`` not zero, or
        continuous- vs discrete-time not as expected.
    """
    if not all(hasattr(sys, k) for k in ("A", "B", "C", "D", "dt")):
        raise PictlError(f"sys must be a control.StateSpace, got {type(sys).__name__}")
    A = _real("A", sys.A)
    B = _real("B", sys.B)
    Cm = _real("C", sys.C)
    Dm = _real("D", sys.D)
    n = A.shape[0]
    scale = max(1.0, float(np.max(np.abs(A), initial=0.0)), float(np.max(np.abs(B), initial=0.0)))
    if Cm.shape != (n, n) or not np.allclose(Cm, np.eye(n), rtol=0.0, atol=IDENTITY_RTOL * scale):
        raise PictlError(
            f"sys.C must be the {n} x {n} identity (pictl's sensors are the state, Eq. 6), got a matrix of "
            f"shape {Cm.shape}" + ("" if Cm.shape != (n, n) else " that is not the identity")
            + ". If C is square and invertible, change coordinates to s = C x: "
            "control.similarity_transform(sys, sys.C) gives a system with C = I; if the outputs are not the "
            "full state, pictl's loop does not apply (it assumes full state feedback a = C s)"
        )
    if Dm.size and np.any(np.abs(Dm) > IDENTITY_RTOL * scale):
        raise PictlError(
            f"sys.D must be zero (the sensors s are the state, with no direct feedthrough of the motor values), "
            f"got max |D| = {float(np.max(np.abs(Dm))):.3g}; drop the feedthrough or model it as part of the state"
        )
    dt = sys.dt
    is_cont = dt is not None and not isinstance(dt, bool) and dt == 0
    if continuous and not is_cont:
        raise PictlError(
            f"sys must be continuous-time (dt = 0), got dt={dt!r}; use LinearLoop.from_statespace for a "
            "discrete-time system"
        )
    if not continuous and (is_cont or dt is None or dt is False):
        raise PictlError(
            f"sys must be a discrete-time StateSpace (dt > 0 or True), got dt={dt!r}; for a continuous-time "
            "system use LinearLoop.from_continuous_statespace(sys, process_noise, dt) (exact zero-order hold "
            "with Van Loan's noise), or discretise it yourself with control.c2d(sys, Ts)"
        )
    return A, B, dt


def loop_dt(dt: object) -> float | None:
    """The sampling interval a loop stores: a finite float > 0, else None (unknown or ``True``)."""
    if dt is None or isinstance(dt, (bool, np.bool_)):
        return None
    try:
        v = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v > 0 else None


def to_statespace(R: Array, D: Array, dt: float | None) -> control.StateSpace:
    """``control.StateSpace(R, chol(D), I, 0, dt)``: the closed loop with unit white noise as its input.

    Its controllability Gramian is the stationary covariance Sigma (Eq. 13) and its squared
    H2 norm is ``Tr Sigma``.
    """
    import control  # lazy: python-control takes about a second to import

    n = R.shape[0]
    L = np.linalg.cholesky(0.5 * (D + D.T))
    return control.StateSpace(R, L, np.eye(n), np.zeros((n, n)), True if dt is None else dt)
