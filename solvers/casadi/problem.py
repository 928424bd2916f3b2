"""Problem analysis for the CasADi backend: the NLP weight vector, budgets, controller maps, starts.

Nothing here imports casadi at module level except the symbolic controller maps, which
only build expressions when the model is built.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

import pictl
from pictl import (
    Budget,
    FullMatrix,
    InvalidParameterError,
    LinearLoop,
    MotorPower,
    NonFiniteError,
    Objective,
    Rotation,
    ShapeError,
    StatePower,
    WeightDecay,
)
from pictl.checks import as_matrix, as_real_array

__all__ = [
    "Controller",
    "budget_rows",
    "make_controller",
    "parse_bounds",
    "random_start",
    "base_gain",
    "start_radius",
    "unsupported_budget",
    "unsupported_term",
    "weight_vector",
]

Array = NDArray[np.float64]

def weight_vector(weights: pictl.Weights, tau_max: int) -> Array:
    """The NLP weight vector of a model with ``tau_max`` PI slots (see :class:`ModelSpec`).

    ``[w_1 .. w_tau_max, w_sp, w_mp, w_wd]``: the PI weight per lead time, then the signed weights
    of StatePower, MotorPower and WeightDecay as in the objective (``w_sp = -lam``).
    """
    w = np.zeros(tau_max + 3)
    w[:tau_max] = weights.pi_by_tau(tau_max)
    w[tau_max:] = (weights.state, weights.motor, weights.decay)
    return w


def unsupported_term(objective: Objective) -> str | None:
    """Reason why a term of ``objective`` cannot be posed, or ``None``."""
    unknown = objective.weights().unknown
    if not unknown:
        return None
    return (
        f"the casadi backend cannot pose the term {unknown[0]!r} "
        "(supported: PI(tau), StatePower, MotorPower, WeightDecay)"
    )


def budget_rows(loop: LinearLoop, constraints: Sequence[Budget]) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """Budget kinds and upper bounds of the constraint rows (motor power minus ``Tr Sk``)."""
    kinds: list[str] = []
    ub: list[float] = []
    for b in constraints:
        if isinstance(b.term, StatePower):
            kinds.append("state")
            ub.append(float(b.limit))
        elif isinstance(b.term, MotorPower):
            kinds.append("motor")
            ub.append(float(b.limit) - float(np.trace(loop.motor_noise)))
        elif isinstance(b.term, WeightDecay):
            kinds.append("decay")
            ub.append(float(b.limit))
    return tuple(kinds), tuple(ub)


def unsupported_budget(constraints: Sequence[Budget]) -> str | None:
    """Reason why a budget cannot be posed, or ``None``."""
    for b in constraints:
        if not isinstance(b.term, (StatePower, MotorPower, WeightDecay)):
            return (
                f"the casadi backend cannot pose the budget {b!r}: budgets are supported on "
                "StatePower, MotorPower and WeightDecay"
            )
    return None


# ---- controllers ------------------------------------------------------------------------------


class Controller:
    """How ``C`` depends on the NLP's controller variables ``theta``.

    For a full ``C`` the NLP variables are ``vec(C)`` in column-major order; the user's
    names and ``theta`` (of :class:`pictl.FullMatrix`) are row-major. ``user`` is the
    parameterisation object given by the user (``None`` for a plain full ``C``).
    """

    def __init__(
        self,
        kind: str,
        m: int,
        n: int,
        names: tuple[str, ...],
        key: tuple[Any, ...],
        cexpr: Callable[[Any], Any] | None,
        user: Any,
    ) -> None:
        self.kind = kind
        self.m, self.n = m, n
        self.names = names
        self.n_theta = len(names)
        self.key = key
        self.cexpr = cexpr
        self.user = user

    # internal <-> user parameter vectors
    def internal_index(self, name: str) -> int:
        """NLP variable index of the parameter called ``name``."""
        i = self.names.index(name)
        if self.kind == "full":
            r, c = divmod(i, self.n)  # user names are row-major
            return r + self.m * c
        return i

    def matrix(self, x_theta: Array) -> Array:
        """``C`` at the NLP variables ``x_theta``."""
        if self.kind == "full":
            return np.asarray(x_theta, dtype=float).reshape(self.m, self.n, order="F")
        return np.asarray(self.user.matrix(np.asarray(x_theta, dtype=float)), dtype=float)

    def user_theta(self, x_theta: Array) -> Array:
        """The user's parameter vector (row-major ``C`` for full)."""
        if self.kind == "full":
            return self.matrix(x_theta).reshape(-1)
        return np.asarray(x_theta, dtype=float).copy()

    def from_start(self, start: ArrayLike, label: str) -> Array:
        """NLP variables from a user start: a matrix ``C`` (full) or a parameter vector.

        Raises
        ------
        ShapeError, NonFiniteError
        """
        if self.kind == "full":
            arr = as_real_array(label, start)
            if arr.ndim == 1 and arr.size == self.m * self.n:
                arr = arr.reshape(self.m, self.n)
            C = as_matrix(label, arr, self.m, self.n)
            return C.reshape(-1, order="F")
        try:
            th = as_real_array(label, start).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"{label} must be a parameter vector of length {self.n_theta}: {exc}") from None
        if th.size != self.n_theta:
            raise ShapeError(
                f"{label} must be a parameter vector {self.names} of length {self.n_theta}, got {th.size} entries"
            )
        if not np.all(np.isfinite(th)):
            raise NonFiniteError(f"{label} contains NaN or infinite entries")
        return th


def _rotation_expr(theta: Any) -> Any:
    import casadi as ca

    c, phi = theta[0], theta[1]
    return c * ca.vertcat(ca.horzcat(ca.cos(phi), -ca.sin(phi)), ca.horzcat(ca.sin(phi), ca.cos(phi)))


def make_controller(loop: LinearLoop, parameterization: Any) -> Controller | str:
    """The :class:`Controller` for ``parameterization``, or a reason why it cannot be posed.

    Supported: ``None`` or :class:`pictl.FullMatrix` (full ``C``), :class:`pictl.Rotation`
    (the paper's ``C = c U(phi)``, Sec 4.1, as a CasADi expression), and any object with
    ``names``, ``matrix(theta)`` and ``casadi_matrix(theta)`` returning ``C(theta)`` as a
    CasADi expression of a ``casadi.SX`` vector (exact Hessians need a symbolic map).

    Raises
    ------
    ShapeError
        The parameterisation produces a controller of the wrong shape.
    """
    m, n = loop.m, loop.n
    full_names = FullMatrix(m, n).names
    if parameterization is None:
        return Controller("full", m, n, full_names, ("full",), None, None)
    if isinstance(parameterization, FullMatrix):
        if (parameterization.m, parameterization.n) != (m, n):
            raise ShapeError(f"parameterization {parameterization!r} does not match the loop: C must be ({m}, {n})")
        return Controller("full", m, n, full_names, ("full",), None, parameterization)
    if isinstance(parameterization, Rotation):
        if (m, n) != (2, 2):
            raise ShapeError(
                f"pictl.Rotation gives a 2 x 2 controller C = c U(phi); this loop needs C of shape ({m}, {n})"
            )
        return Controller("rotation", 2, 2, ("c", "phi"), ("rotation",), _rotation_expr, parameterization)
    cm = getattr(parameterization, "casadi_matrix", None)
    names = getattr(parameterization, "names", None)
    if callable(cm) and names is not None and callable(getattr(parameterization, "matrix", None)):
        names_t = tuple(str(s) for s in names)
        key = ("custom", type(parameterization).__qualname__, id(parameterization), len(names_t))
        return Controller("custom", m, n, names_t, key, cm, parameterization)
    return (
        f"the casadi backend cannot pose the parameterization {parameterization!r}: exact Hessians need "
        "C(theta) as a CasADi expression. Supported: pictl.FullMatrix, pictl.Rotation, or an object with "
        "names, matrix(theta) and casadi_matrix(theta) (theta a casadi.SX vector)"
    )


def _check_real(label: str, v: object, allow_inf: bool) -> float:
    if v is None and allow_inf:
        return math.nan  # marker: no bound
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise InvalidParameterError(f"{label} must be a real number, got {v!r}")
    f = float(v)
    if math.isnan(f) or (math.isinf(f) and not allow_inf):
        raise InvalidParameterError(f"{label} must be {'a number or +-inf/None' if allow_inf else 'finite'}, got {v!r}")
    return f


def parse_bounds(ctrl: Controller, bounds: Any, fixed: Any) -> tuple[Array, Array]:
    """Lower and upper bounds on the NLP controller variables from the ``bounds``/``fixed`` options.

    Parameters
    ----------
    ctrl : Controller
    bounds : mapping name -> (lo, hi), optional
        ``None`` or ``+-inf`` for a missing side.
    fixed : mapping name -> value, optional
        Shorthand for ``bounds={name: (value, value)}``.

    Raises
    ------
    InvalidParameterError
        Unknown names, malformed pairs, ``lo > hi``, NaN, a name both bounded and fixed.
    """
    lb = np.full(ctrl.n_theta, -np.inf)
    ub = np.full(ctrl.n_theta, np.inf)

    def index(name: object, opt: str) -> int:
        if not isinstance(name, str) or name not in ctrl.names:
            shown = ", ".join(ctrl.names[:8]) + (", ..." if len(ctrl.names) > 8 else "")
            raise InvalidParameterError(f"{opt}: unknown parameter {name!r}; the parameters are {shown}")
        return ctrl.internal_index(name)

    for opt, val in (("bounds", bounds), ("fixed", fixed)):
        if val is not None and not isinstance(val, Mapping):
            raise InvalidParameterError(f"option {opt!r} must be a dict name -> value, got {type(val).__name__}")
    if bounds:
        for name, pair in bounds.items():
            i = index(name, "bounds")
            if not isinstance(pair, (tuple, list)) or len(pair) != 2:
                raise InvalidParameterError(f"bounds[{name!r}] must be a pair (lo, hi), got {pair!r}")
            lo = _check_real(f"bounds[{name!r}][0]", pair[0], True)
            hi = _check_real(f"bounds[{name!r}][1]", pair[1], True)
            lo = -np.inf if math.isnan(lo) else lo
            hi = np.inf if math.isnan(hi) else hi
            if lo > hi:
                raise InvalidParameterError(f"bounds[{name!r}] = {pair!r} has lo > hi")
            lb[i], ub[i] = lo, hi
    if fixed:
        for name, v in fixed.items():
            i = index(name, "fixed")
            if bounds and name in bounds:
                raise InvalidParameterError(f"parameter {name!r} is both bounded and fixed: give one of the two")
            f = _check_real(f"fixed[{name!r}]", v, False)
            lb[i] = ub[i] = f
    return lb, ub


# ---- starts -------------------------------------------------------------------------------------


def start_radius(loop: LinearLoop) -> float:
    """Largest spectral radius a start may have: 0.98, or halfway from the slowest fixed mode to 1.

    Modes of ``T`` that ``V`` cannot reach (PBH test, :func:`pictl.uncontrollable_modes`) stay
    eigenvalues of every ``R = T + V C``; a stable loop with such a mode at 0.99 has no start
    below 0.98, so the threshold moves halfway between that mode and the unit circle (with no
    cap below that: a fixed mode at 0.999999 gives 0.9999995, and C = 0 of a stable T qualifies).
    """
    fixed = pictl.uncontrollable_modes(loop)
    slowest = float(np.max(np.abs(fixed))) if fixed.size else 0.0
    return max(0.98, 0.5 * (1.0 + slowest)) if slowest < 1.0 else 0.999


def base_gain(loop: LinearLoop, rho_max: float) -> Array | None:
    """A controller with ``rho(T + V C) < rho_max`` to perturb for random starts, or None.

    :func:`pictl.stabilizing_controller` (``C = 0`` for a stable ``T``, else an LQR gain);
    when that closed loop is slower than ``rho_max``, the stabilising controller of the loop
    scaled by ``1 / rho_max`` (``rho((T + V C) / a) < 1`` means ``rho(T + V C) < a``).
    """
    C = pictl.stabilizing_controller(loop)
    if C is not None and pictl.spectral_radius(loop.T + loop.V @ C) < rho_max:
        return C
    scaled = LinearLoop(loop.T / rho_max, loop.V / rho_max, loop.noise_covariance)
    C2 = pictl.stabilizing_controller(scaled)
    if C2 is not None and pictl.spectral_radius(loop.T + loop.V @ C2) < rho_max:
        return C2
    return C


def _haar_orthogonal(n: int, rng: np.random.Generator) -> Array:
    Q, Rq = np.linalg.qr(rng.standard_normal((n, n)))
    return Q * np.sign(np.diag(Rq))


def random_start(
    ctrl: Controller,
    loop: LinearLoop,
    lb: Array,
    ub: Array,
    rng: np.random.Generator,
    base: Array | None,
    aim: bool = False,
    tries: int = 60,
    rho_max: float = 0.98,
) -> Array | None:
    """A random NLP controller vector with a stable closed loop (``rho(T + V C) < rho_max``), or ``None``.

    Full ``C``, ``aim=False``: ``C = C0 + a G`` with ``C0`` stabilising
    (:func:`base_gain`), ``G`` Gaussian normalised to ``||V G||_2 = 1`` and
    ``a ~ U(0.2, 0.95)``, halved until stable. ``aim=True``: the least-squares ``C`` for
    ``T + V C = r Q`` with ``Q`` Haar-orthogonal and ``r ~ U(0.3, 0.95)``, a closed loop with
    every singular value excited (such starts avoid the optima that switch a direction off,
    which are common for tau > 1; Gaussian ones do better under-actuated, so the backend
    alternates). Parameterised: uniform within finite bounds, else ``c ~ U(0, 1) / ||V||``
    and ``phi ~ U(-pi, pi)`` for :class:`pictl.Rotation`, ``N(0, 0.5^2)`` otherwise;
    resampled until stable.
    """
    T, V = loop.T, loop.V
    for _ in range(tries):
        if ctrl.kind == "full":
            if aim:
                target = rng.uniform(0.3, 0.95) * _haar_orthogonal(ctrl.n, rng)
                C = np.linalg.lstsq(V, target - T, rcond=None)[0]
                x = np.clip(C.reshape(-1, order="F"), lb, ub)
                if pictl.spectral_radius(T + V @ ctrl.matrix(x)) < rho_max:
                    return x
                continue
            if base is None:
                return None
            G = rng.standard_normal((ctrl.m, ctrl.n))
            nv = float(np.linalg.norm(V @ G, 2))
            G = G / (nv if nv > 0 else 1.0)
            a = float(rng.uniform(0.2, 0.95))
            for _ in range(30):
                x = np.clip((base + a * G).reshape(-1, order="F"), lb, ub)
                if pictl.spectral_radius(T + V @ ctrl.matrix(x)) < rho_max:
                    return x
                a *= 0.5
            continue
        x = np.empty(ctrl.n_theta)
        vnorm = max(float(np.linalg.norm(V, 2)), 1e-12)
        for i, name in enumerate(ctrl.names):
            lo, hi = lb[i], ub[i]
            if np.isfinite(lo) and np.isfinite(hi):
                x[i] = rng.uniform(lo, hi) if hi > lo else lo
            elif ctrl.kind == "rotation" and name == "c":
                x[i] = rng.uniform(0.0, 1.0) / vnorm
            elif ctrl.kind == "rotation" and name == "phi":
                x[i] = rng.uniform(-np.pi, np.pi)
            else:
                x[i] = 0.5 * rng.standard_normal()
        x = np.clip(x, lb, ub)
        try:
            C = ctrl.matrix(x)
        except pictl.PictlError:
            continue
        if pictl.spectral_radius(T + V @ C) < rho_max:
            return x
    return None
