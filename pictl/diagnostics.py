"""Gradient diagnostics: central finite differences and the Taylor-remainder slope.

In the style of pymanopt's ``check_gradient``, but returning numbers instead of
plotting: for a correct gradient ``g``, the remainder
``|f(C + t H) - f(C) - t <g, H>|`` decays like ``t^2``, so its log-log slope is 2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError, ShapeError
from pictl.checks import as_real_array, check_int, check_positive
from pictl.loop import LinearLoop, check_loop
from pictl.lyapunov import stable_mask
from pictl.objectives import Objective


def _check_args(objective: object, loop: object, C: ArrayLike, h: object) -> tuple[Array, float]:
    if not isinstance(objective, Objective):
        raise InvalidParameterError(f"objective must be a pictl.Objective, got {type(objective).__name__}")
    check_loop(loop)
    return loop.check_controller(C), check_positive("h", h)  # type: ignore[attr-defined]

__all__ = ["GradientCheck", "finite_difference_gradient", "finite_difference_jacobian", "check_gradient"]

Array = NDArray[np.float64]


def finite_difference_gradient(objective: Objective, loop: LinearLoop, C: ArrayLike, h: float = 1e-6) -> Array:
    """Central finite-difference gradient of ``objective`` w.r.t. ``C``.

    Parameters
    ----------
    objective : Objective
        The function to differentiate.
    loop : LinearLoop
        World and noise.
    C : array_like, shape (m, n)
        Controller at which to differentiate.
    h : float, default 1e-6
        Step of the central differences.

    Returns
    -------
    ndarray, shape (m, n)
    """
    C, h = _check_args(objective, loop, C, h)
    g = np.zeros_like(C)
    for idx in np.ndindex(*C.shape):
        E = np.zeros_like(C)
        E[idx] = h
        g[idx] = (objective.value(loop, C + E) - objective.value(loop, C - E)) / (2 * h)
    return g


def finite_difference_jacobian(
    fun: Callable[[Array], Array],
    x: Array,
    h: float,
    *,
    undefined: tuple[type[BaseException], ...] = (PictlError,),
    f0: Array | None = None,
) -> Array:
    """Finite-difference Jacobian of a vector function ``fun`` at ``x``, halving steps that leave its domain.

    Central differences, or forward ones when ``f0 = fun(x)`` is given. A step for which ``fun``
    raises one of ``undefined`` (an unstable loop, a rule's domain left) is halved, up to 40 times;
    :func:`pictl.learning.judge` (Hessians from exact gradients) and the mean-update Jacobians of
    :mod:`pictl.learning.stationary` use it.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> ndarray`` (any shape; flattened).
    x : ndarray, shape (p,)
    h : float
        First step, > 0.
    undefined : tuple of exception types
    f0 : ndarray, optional

    Returns
    -------
    ndarray, shape (size of fun(x), p)

    Raises
    ------
    PictlError
        No step of any length inside the domain (``x`` on its edge).
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    cols = []
    for j in range(x.size):
        step = h
        for _ in range(40):
            e = np.zeros(x.size)
            e[j] = step
            try:
                if f0 is None:
                    col = (np.ravel(fun(x + e)) - np.ravel(fun(x - e))) / (2.0 * step)
                else:
                    col = (np.ravel(fun(x + e)) - np.ravel(f0)) / step
                break
            except undefined:
                step *= 0.5
        else:
            raise PictlError("cannot take finite-difference steps: the point sits on the edge of the domain")
        cols.append(col)
    return np.stack(cols, axis=1) if cols else np.zeros((np.size(f0) if f0 is not None else 0, 0))


@dataclass(frozen=True)
class GradientCheck:
    """Outcome of :func:`check_gradient`.

    Attributes
    ----------
    max_abs_error : float
        ``max |g - g_fd|`` against central finite differences.
    rel_error : float
        ``|g - g_fd| / max(|g_fd|, 1e-12)`` (Frobenius).
    taylor_slope : float
        Log-log slope of the first-order Taylor remainder, fitted on the smaller half of
        the steps above round-off (2 for a correct gradient, 1 for a wrong one).
    steps, remainders : ndarray
        The step sizes and remainders the slope was fitted on.
    """

    max_abs_error: float
    rel_error: float
    taylor_slope: float
    steps: Array
    remainders: Array

    @property
    def ok(self) -> bool:
        """Relative error below 1e-5 and a Taylor slope of at least 1.8.

        A wrong gradient leaves a first-order remainder (slope 1). Slopes above 2 (up to
        3) occur for a correct gradient when the second derivative along the direction
        is small compared with the third over the fitted steps.
        """
        return bool(self.taylor_slope >= 1.8) and self.rel_error < 1e-5


def check_gradient(
    objective: Objective,
    loop: LinearLoop,
    C: ArrayLike,
    *,
    seed: int = 0,
    h: float = 1e-6,
    steps: ArrayLike | None = None,
) -> GradientCheck:
    """Compare ``objective.gradient`` with finite differences and fit the Taylor slope.

    The direction ``H`` is a seeded random unit matrix; it is scaled so the largest
    step keeps the loop stable.

    Parameters
    ----------
    objective : Objective
        The function whose exact gradient is checked.
    loop : LinearLoop
        World and noise.
    C : array_like, shape (m, n)
        Controller at which to check.
    seed : int, default 0
        Seed of the random direction ``H``.
    h : float, default 1e-6
        Step of the central finite differences.
    steps : array_like, optional
        Step sizes ``t`` of the Taylor remainder ``|f(C + t H) - f(C) - t <g, H>|``;
        default ``logspace(-1, -4, 7)``.

    Returns
    -------
    GradientCheck
        ``taylor_slope`` is 2 for a correct gradient, 1 for a wrong one, NaN when the
        remainder is at round-off (a function linear along ``H``).
    """
    C, h = _check_args(objective, loop, C, h)
    seed = check_int("seed", seed, 0)
    if steps is not None:
        steps = as_real_array("steps", steps)
        if steps.ndim != 1 or steps.size < 2 or not np.all(steps > 0):
            raise ShapeError(f"steps must be a 1-D array of at least two positive step sizes, got shape {steps.shape}")
    f0, g = objective.value_and_gradient(loop, C)
    g_fd = finite_difference_gradient(objective, loop, C, h)
    rng = np.random.default_rng(seed)
    H = rng.standard_normal(C.shape)
    H /= np.linalg.norm(H)
    ts = np.asarray(np.logspace(-1, -4, 7) if steps is None else steps, dtype=float)
    # shrink until the largest step is stable
    scale = 1.0
    for _ in range(60):
        R = loop.T + loop.V @ (C + scale * ts.max() * H)
        if bool(stable_mask(R)):
            break
        scale *= 0.5
    ts = ts * scale
    slope_dir = float(np.sum(g * H))
    rem = np.array([abs(objective.value(loop, C + t * H) - f0 - t * slope_dir) for t in ts])
    good = np.nonzero(rem > 1e-12 * max(abs(f0), 1.0))[0]
    if good.size >= 2:
        # fit on the smaller half of the usable steps: at large steps higher-order terms can
        # dominate a small quadratic coefficient and push the apparent slope towards 3
        use = good[np.argsort(ts[good])[: max(2, (good.size + 1) // 2)]]
        slope = float(np.polyfit(np.log(ts[use]), np.log(rem[use]), 1)[0])
    else:
        slope = float("nan")  # remainder at round-off: the function is locally linear along H
    err = g - g_fd
    return GradientCheck(
        float(np.max(np.abs(err))),
        float(np.linalg.norm(err) / max(float(np.linalg.norm(g_fd)), 1e-12)),
        slope,
        ts,
        rem,
    )
