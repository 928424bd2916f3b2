"""The discrete LQR gain of a loop, in pictl's sign convention (``a = C s``, ``C = -K``).

Beside the PI-optimal controller a control engineer wants the gain they already know: the
infinite-horizon discrete LQR minimising ``E sum_t s_t^T Q s_t + a_t^T R a_t`` for the world
``s' = T s + V a + rho`` (Eq. 6-8). python-control's ``dlqr`` computes ``K`` for ``a = -K s``;
pictl's controllers enter as ``a = C s`` (Eq. 8), so the gain returned is ``C = -K``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, UnstableLoopError
from pictl.checks import as_matrix
from pictl.controllability import stabilizable, uncontrollable_modes
from pictl.loop import LinearLoop, check_loop
from pictl.lyapunov import spectral_radius

__all__ = ["lqr_controller", "check_lqr_weights"]

Array = NDArray[np.float64]

#: Relative asymmetry tolerated (and removed) in a weight matrix.
_SYM_RTOL = 1e-10


def _weight(name: str, value: ArrayLike, size: int, definite: bool) -> Array:
    W = as_matrix(name, value, size, size)
    scale = max(1.0, float(np.max(np.abs(W))))
    asym = float(np.max(np.abs(W - W.T)))
    if asym > _SYM_RTOL * scale:
        raise InvalidParameterError(f"{name} must be symmetric, got max |{name} - {name}^T| = {asym:.3g}")
    W = 0.5 * (W + W.T)
    lo = float(np.linalg.eigvalsh(W)[0])
    tol = 1e-12 * scale
    if definite and lo <= tol:
        raise InvalidParameterError(
            f"{name} must be positive definite (every motor value must cost something), got smallest eigenvalue "
            f"{lo:.3g}"
        )
    if not definite and lo < -tol:
        raise InvalidParameterError(f"{name} must be positive semidefinite, got smallest eigenvalue {lo:.3g}")
    return W


def check_lqr_weights(loop: LinearLoop, Q: ArrayLike | None = None, R: ArrayLike | None = None) -> tuple[Array, Array]:
    """Validated LQR weights: ``Q`` (n x n, symmetric PSD, default I), ``R`` (m x m, symmetric PD, default I).

    Raises
    ------
    ShapeError, NonFiniteError
        Wrong shape or non-finite entries.
    InvalidParameterError
        Asymmetric, indefinite ``Q`` or not positive definite ``R``.
    """
    loop = check_loop(loop)
    Qm = np.eye(loop.n) if Q is None else _weight("Q", Q, loop.n, definite=False)
    Rm = np.eye(loop.m) if R is None else _weight("R", R, loop.m, definite=True)
    return Qm, Rm


def lqr_controller(loop: LinearLoop, Q: ArrayLike | None = None, R: ArrayLike | None = None) -> Array:
    """Discrete LQR gain of ``loop`` as a pictl controller ``C = -K``.

    Minimises the average cost ``E[s^T Q s + a^T R a]`` over static state feedback of the
    world ``s' = T s + V a + rho`` (``control.dlqr(T, V, Q, R)``); the noise does not change the
    gain. The closed loop ``R = T + V C`` (Eq. 10) is stable.

    Parameters
    ----------
    loop : LinearLoop
    Q : array_like, shape (n, n), optional
        State weight, symmetric positive semidefinite (default identity); ``(Q^{1/2}, T)`` must be
        detectable.
    R : array_like, shape (m, m), optional
        Motor weight, symmetric positive definite (default identity).

    Returns
    -------
    ndarray, shape (m, n)
        ``C = -K``.

    Raises
    ------
    ShapeError, InvalidParameterError
        Bad weights, or the Riccati equation has no stabilising solution (for example
        ``(Q^{1/2}, T)`` not detectable).
    UnstableLoopError
        ``(T, V)`` is not stabilisable (:func:`pictl.stabilizable`): no gain makes ``R`` stable
        (its ``spectral_radius`` is the largest modulus of the uncontrollable modes, a lower bound
        for every ``C``).

    Examples
    --------
    >>> import numpy as np, pictl
    >>> loop = pictl.LinearLoop([[1.2]], [[1.0]], [[1.0]])
    >>> C = pictl.lqr_controller(loop)
    >>> bool(abs(1.2 + C[0, 0]) < 1)
    True
    """

    Qm, Rm = check_lqr_weights(loop, Q, R)
    if not stabilizable(loop):
        bad = uncontrollable_modes(loop, unstable_only=True)
        modes = ", ".join(f"{complex(z):.4g}" for z in bad)
        raise UnstableLoopError(
            f"loop: (T, V) is not stabilisable (uncontrollable modes on or outside the unit circle: {modes}); "
            "no LQR gain exists",
            float(np.max(np.abs(bad))),
        )
    import control  # lazy: python-control takes about a second to import

    try:
        K, _, _ = control.dlqr(loop.T, loop.V, Qm, Rm)
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise InvalidParameterError(
            f"Q: the discrete Riccati equation with these weights has no stabilising solution ({exc}); "
            "(Q^1/2, T) must be detectable: give every unstable mode of T a positive weight in Q"
        ) from None
    C = -np.asarray(K, dtype=float)
    if not np.all(np.isfinite(C)):
        raise InvalidParameterError("Q, R: the LQR gain is not finite (ill-conditioned weights)")
    rho = float(spectral_radius(loop.T + loop.V @ C))
    if rho >= 1.0:
        raise InvalidParameterError(
            f"Q: the LQR gain leaves the loop unstable (spectral radius {rho:.6g} >= 1): (Q^1/2, T) is not "
            "detectable; give every unstable mode of T a positive weight in Q"
        )
    return C
