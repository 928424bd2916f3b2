"""Where a learning rule ends up, and whether that is really an optimum of the PI.

:func:`find_fixed_point` iterates a rule's deterministic (mean) update until
``|dC| < tol`` or says why not (diverged, cycling, max steps).
:func:`expected_path` records such an iteration over time. :func:`judge` is the
verdict on a controller for an exact objective: gradient norm (stationary?),
Hessian eigenvalues (maximum? saddle?), spectrum of ``R R^T``, PI, and the gap to
a known optimum, the toolbox's "verifying learning-rule fixed points" (the
paper's rules are gradients of Eq. 20, exact only for normal ``R``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pictl._errors import InvalidParameterError, PictlError, ShapeError, UnstableLoopError
from pictl.approximations import is_normal
from pictl.checks import as_real_array, check_allocation, check_nonnegative, check_real
from pictl.controllers import Parameterization
from pictl.diagnostics import finite_difference_jacobian
from pictl.display import cell, html_fields, repr_fields
from pictl.evaluation import LoopEvaluation
from pictl.hessian import HessianAtPoint, parameter_product
from pictl.information import predictive_information
from pictl.learning._checks import check_int, check_loop, check_optimum_sigma, check_positive
from pictl.learning._iteration import iterate as _iterate
from pictl.learning.domain import check_start
from pictl.learning.observation import RuleState
from pictl.learning.outcomes import StationaryKind, StopReason
from pictl.learning.parameterizations import params_from_matrix
from pictl.learning.rules import Rule
from pictl.loop import LinearLoop
from pictl.objectives import PI, Objective
from pictl.records import record_dict

__all__ = ["FixedPoint", "LearningPath", "Verdict", "find_fixed_point", "expected_path", "judge"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FixedPoint:
    """Outcome of :func:`find_fixed_point`.

    Attributes
    ----------
    converged : bool
        ``|dC|_F < tol`` was reached.
    C : ndarray, shape (m, n)
        Last controller (the last stable, finite one if the iteration diverged).
    steps : int
        Updates applied.
    reason : StopReason
        ``"converged"``, ``"diverged"``, ``"cycling"`` or ``"steps"`` (``max_steps`` ran;
        this reason was called ``"max_steps"`` before it became :class:`StopReason`).
    step_norm : float
        ``|dC|_F`` of the last applied update.
    history : ndarray, shape (steps,)
        ``|dC|_F`` of every applied update.
    message : str
        Details (the error met when diverging, the period when cycling).
    theta : ndarray or None
        Final parameters of a parameterised rule.
    period : int or None
        Period of the detected cycle.
    state : RuleState
        Final rule state.
    """

    converged: bool
    C: Array
    steps: int
    reason: StopReason
    step_norm: float
    history: Array
    message: str = ""
    theta: Array | None = None
    period: int | None = None
    state: RuleState | None = field(default=None, compare=False, repr=False)

    def __repr__(self) -> str:
        return repr_fields("FixedPoint", [("reason", self.reason), ("steps", self.steps),
                                          ("step_norm", cell(self.step_norm, 3)), ("C", np.round(self.C, 6).tolist())])

    def _repr_html_(self) -> str:
        """Jupyter's view: why the iteration stopped, steps, last step norm, period, C, message."""
        return html_fields("FixedPoint", [("converged", self.converged), ("reason", self.reason),
                                          ("steps", self.steps), ("step_norm", cell(self.step_norm, 3)),
                                          ("period", self.period), ("C", np.round(self.C, 6).tolist()),
                                          ("message", self.message)])


@dataclass(frozen=True)
class LearningPath:
    """A recorded iteration of a rule's mean update (:func:`expected_path`).

    Attributes
    ----------
    times : ndarray of int, shape (R,)
    C : ndarray, shape (R, m, n)
    theta : ndarray, shape (R, p), or None
    pi : ndarray, shape (R,)
        Exact one-step PI of the loop at each recorded ``C``.
    reason : StopReason or str
        Why the iteration ended: ``"steps"`` (ran all), ``"converged"``,
        ``"diverged"``, ``"cycling"`` (a :class:`StopReason`), or the string returned by ``stop``.
    message : str
    steps : int
        Updates applied.
    """

    times: Array
    C: Array
    theta: Array | None
    pi: Array
    reason: StopReason | str
    message: str
    steps: int


def _check_start(rule: Rule, loop: LinearLoop, C0: ArrayLike) -> RuleState:
    check_loop(loop)
    if not isinstance(rule, Rule):
        raise PictlError(f"rule must be a pictl.learning rule, got {type(rule).__name__}")
    state = rule.init(C0)
    if state.C.ndim != 2:
        raise ShapeError(f"C0 must be a single controller (m, n), got a stack of shape {state.C.shape}")
    check_start(rule, loop, state.C, "C0")
    return state


def find_fixed_point(
    rule: Rule,
    loop: LinearLoop,
    C0: ArrayLike,
    *,
    tol: float = 1e-10,
    max_steps: int = 200000,
    cycle_window: int = 16,
    time_limit: float | None = None,
) -> FixedPoint:
    """Iterate ``C <- C + rule.expected_update(loop, C)`` until ``|dC|_F < tol``.

    Parameters
    ----------
    rule : Rule
    loop : pictl.LinearLoop
        Supplies ``T``, ``V``, ``D`` (the true world, or a model).
    C0 : array_like
        Start (or, for a parameterised gradient rule, ``theta0``); the loop must
        be stable there.
    tol : float, default 1e-10
        Convergence threshold on ``|dC|_F``.
    max_steps : int, default 200000
    cycle_window : int, default 16
        Longest cycle period looked for: the iteration is ``"cycling"`` when an
        iterate comes back to one ``p <= cycle_window`` steps earlier (to within
        ``1e-6 |dC|``) while the steps stay above ``tol``.
    time_limit : float, optional
        Seconds; the iteration stops with reason ``"time limit"`` when they pass.

    Returns
    -------
    FixedPoint
        ``reason`` is ``"converged"``, ``"diverged"`` (the loop left the stable
        region, a value became non-finite, or the rule's domain was left; ``C`` is
        then the last good point), ``"cycling"``, ``"steps"`` (``max_steps`` ran) or
        ``"time limit"``, a :class:`StopReason`.

    Raises
    ------
    UnstableLoopError
        ``C0`` is not stabilising.
    RuleDomainError
        ``C0`` lies outside the rule's domain (Eq. 27/29: ``R R^T`` has an eigenvalue >= 1);
        the message says whether any controller lies inside (:func:`pictl.learning.rule_domain`).

    Notes
    -----
    Where the iteration cannot converge (a saddle, a crawl), :func:`pictl.learning.stationary_points`
    finds the rule's stationary points directly and says which ones attract.
    """
    tol = check_positive("tol", tol)
    max_steps = check_int("max_steps", max_steps, 1)
    window = check_int("cycle_window", cycle_window, 2)
    on_step = None
    if time_limit is not None:
        end = time.perf_counter() + check_positive("time_limit", time_limit)

        def on_step(k: int, st: RuleState) -> str | None:
            return StopReason.TIME if k % 64 == 0 and time.perf_counter() >= end else None

    state = _check_start(rule, loop, C0)
    state, norms, reason, message, period = _iterate(rule, loop, state, max_steps, tol, window, on_step)
    reason = StopReason(reason)  # no stop callback here: always one of the enum's reasons
    return FixedPoint(
        reason == StopReason.CONVERGED,
        state.C.copy(),
        int(norms.size),
        reason,
        float(norms[-1]) if norms.size else float("inf"),
        norms,
        message,
        None if state.theta is None else state.theta.copy(),
        period,
        state,
    )


def expected_path(
    rule: Rule,
    loop: LinearLoop,
    C0: ArrayLike,
    steps: int,
    *,
    record_every: int = 1,
    tol: float = 0.0,
    stop: Callable[[RuleState], str | None] | None = None,
) -> LearningPath:
    """Record the iteration of the rule's mean update (the deterministic learning dynamics).

    Parameters
    ----------
    rule, loop, C0
        As in :func:`find_fixed_point`.
    steps : int
        Maximum number of updates.
    record_every : int, default 1
    tol : float, default 0
        Stop early once ``|dC|_F < tol`` (0: never).
    stop : callable, optional
        ``stop(state) -> str | None``; a string ends the run with that reason.

    Returns
    -------
    LearningPath
    """
    steps = check_int("steps", steps, 0)
    every = check_int("record_every", record_every, 1)
    tol = check_nonnegative("tol", tol)
    if stop is not None and not callable(stop):
        raise InvalidParameterError(f"stop must be a callable stop(state) -> str | None, got {type(stop).__name__}")
    state = _check_start(rule, loop, C0)
    check_allocation("the recorded path (steps / record_every x C)", (steps // every + 2) * int(state.C.size))
    times = [0]
    Cs = [state.C.copy()]
    ths = [None if state.theta is None else state.theta.copy()]

    def on_step(k: int, st: RuleState) -> str | None:
        if k % every == 0:
            times.append(k)
            Cs.append(st.C.copy())
            ths.append(None if st.theta is None else st.theta.copy())
        return None if stop is None else stop(st)

    reason: StopReason | str
    if steps == 0:
        final, reason, message, done = state, StopReason.STEPS, "", 0
    else:
        final, norms, reason, message, _ = _iterate(rule, loop, state, steps, tol if tol > 0 else -1.0, 2, on_step)
        done = int(norms.size)
    if times[-1] != done:
        times.append(done)
        Cs.append(final.C.copy())
        ths.append(None if final.theta is None else final.theta.copy())
    Carr = np.stack(Cs)
    D = loop.noise_covariance
    pis = np.array([float(predictive_information(loop.closed_loop(C), D)) for C in Carr])
    theta = None if ths[0] is None else np.stack([t for t in ths if t is not None])
    return LearningPath(np.asarray(times, dtype=np.int64), Carr, theta, pis, reason, message, done)


# -- the verdict ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    """What :func:`judge` says about a controller ``C`` for an exact objective ``K``.

    Attributes
    ----------
    objective : str
        ``repr`` of ``K``.
    C : ndarray, shape (m, n)
    theta : ndarray or None
        Parameters, when judged in a parameterisation.
    value : float
        ``K(C)``.
    pi : float
        Exact one-step PI (Eq. 16).
    gradient : ndarray
        ``dK/dC`` (or ``dK/dtheta``).
    gradient_norm : float
    gradient_scale : float
        ``sum_i |w_i| |grad term_i|``: the size of the competing term gradients,
        against which stationarity is judged.
    relative_gradient : float
        ``gradient_norm / gradient_scale``. For a single term, which has no competing
        gradient (its own would make every point, its exact maximum included, relative
        1), the relative increase a Newton step predicts, ``g^T |H|^+ g / (2 |K|)`` over
        the Hessian's eigendirections above ``1e-6`` of its largest, when the Hessian is
        computed (``measure`` says which). Both are unchanged when ``K``, the units of
        ``C`` (``V -> a V``) or ``theta`` are rescaled.
    stationary : bool
        ``relative_gradient <= rtol``.
    rtol : float
    hessian_eigenvalues : ndarray or None
        Of the exact Hessian (Hessian-vector products, :meth:`pictl.Objective.hessian_at`),
        or, for a term without second derivatives, a parameterisation without
        ``jacobian_derivative`` or an explicit ``h``, of the symmetrised central
        finite-difference Hessian of the exact gradient (``None`` if not computed).
    flat_directions : int
        Hessian eigenvalues within ``1e-6`` of the largest in magnitude (for example the
        orthogonal invariance of the PI, Sec 6.3); the finite-difference Hessian adds an
        absolute floor of ``1e-9`` for its rounding.
    kind : StationaryKind
        ``"maximum"``, ``"saddle"``, ``"minimum"``, ``"degenerate"`` (all flat),
        ``"stationary"`` (Hessian not computed) or ``"not stationary"``.
    rrt_spectrum : ndarray, shape (n,)
        Eigenvalues of ``R R^T`` (ascending).
    spectral_radius : float
    normal : bool
        ``R R^T = R^T R`` (to 1e-8): where the paper's Eq. 19/20, and so its rules,
        are exact.
    optimum_value, gap : float or None
        The given optimum and ``optimum_value - value``.
    sigma_gap : float or None
        ``|Sigma - Sigma*|_F / |Sigma*|_F`` against the given optimal covariance.
    measure : {"relative gradient", "Newton gain"}
        What ``relative_gradient`` holds: the ratio to the competing term gradients, or (a
        single term, with the Hessian) the relative gain of a Newton step.
    """

    objective: str
    C: Array
    theta: Array | None
    value: float
    pi: float
    gradient: Array
    gradient_norm: float
    gradient_scale: float
    relative_gradient: float
    stationary: bool
    rtol: float
    hessian_eigenvalues: Array | None
    flat_directions: int
    kind: StationaryKind
    rrt_spectrum: Array
    spectral_radius: float
    normal: bool
    optimum_value: float | None = None
    gap: float | None = None
    sigma_gap: float | None = None
    measure: str = "relative gradient"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (:func:`pictl.records.record_dict`: arrays as nested lists, NaN as None)."""
        return record_dict(self)

    def __str__(self) -> str:
        def arr(x: Array | None) -> str:
            return "not computed" if x is None else np.array2string(np.asarray(x), precision=4, separator=", ")

        lines = [
            f"verdict for K = {self.objective}",
            f"  kind              : {self.kind}"
            + (f" ({self.flat_directions} flat directions)" if self.flat_directions else ""),
            f"  K(C)              : {self.value:.6g}",
            f"  PI                : {self.pi:.6g} nats",
            f"  |grad K|          : {self.gradient_norm:.3g} ({self.measure} {self.relative_gradient:.3g}; "
            f"stationary if <= {self.rtol:g}) -> {'stationary' if self.stationary else 'NOT stationary'}",
            f"  Hessian eigs      : {arr(self.hessian_eigenvalues)}",
            f"  R R^T spectrum    : {arr(self.rrt_spectrum)}",
            f"  spectral radius   : {self.spectral_radius:.6g}",
            f"  R normal          : {'yes' if self.normal else 'no (the paper rules follow Eq. 20, not the exact PI)'}",
        ]
        if self.optimum_value is not None:
            lines.append(f"  optimum           : {self.optimum_value:.6g} (gap {self.gap:.3g})")
        if self.sigma_gap is not None:
            lines.append(f"  Sigma vs optimum  : relative difference {self.sigma_gap:.3g}")
        return "\n".join(lines)


def _newton_gain(gc: Array, eig: Array, value: float) -> float:
    """``sum_i gc_i^2 / (2 |eig_i|) / |value|`` over the eigendirections with ``|eig_i| > 1e-6 max |eig|``.

    The relative change of the value a Newton step predicts, with the gradient ``gc`` in the
    Hessian's eigenbasis: the single-term stationarity measure of :func:`judge` (units of the
    value over units of the value, whatever the units of the parameters: the threshold is
    relative). Infinite for a nonzero gradient on an all-zero Hessian.
    """
    top = float(np.max(np.abs(eig))) if eig.size else 0.0
    if top == 0.0:
        gain = 0.0 if not np.any(gc) else float("inf")
    else:
        keep = np.abs(eig) > 1e-6 * top
        gain = 0.5 * float(np.sum(gc[keep] ** 2 / np.abs(eig[keep])))
    if value != 0.0:
        return gain / abs(value)
    return 0.0 if gain == 0.0 else float("inf")


def _exact_hessian(
    objective: Objective, ev: LoopEvaluation, parameterization: Parameterization | None, theta: Array | None
) -> Array | None:
    """The exact Hessian over C (or ``theta``), one Hessian-vector product per column.

    None when a term of ``objective`` has no second derivatives or ``parameterization`` no
    ``jacobian_derivative`` (:func:`judge` then takes finite differences of the exact gradient).
    Exact, the Hessian scales with the units of C (``V -> a V`` multiplies it by ``a^2``) and a
    relative threshold counts its flat directions whatever the units; a difference step does not
    scale so (measured: with ``V -> 1e6 V`` the default step called a maximum a saddle, with
    ``V -> 1e-6 V`` the absolute floor called every direction flat).
    """
    try:
        hess = HessianAtPoint(objective, ev)
        if parameterization is None:
            m, n = ev.C.shape
            eye = np.eye(m * n)
            cols = [hess.product(eye[i].reshape(m, n)).reshape(-1) for i in range(m * n)]
        else:
            if theta is None:  # pragma: no cover - judge sets theta with a parameterisation
                return None
            eye = np.eye(theta.size)
            cols = [parameter_product(hess, parameterization, theta, eye[i]) for i in range(theta.size)]
    except (InvalidParameterError, NotImplementedError):  # a term or a parameterisation without second derivatives
        return None
    return np.column_stack(cols) if cols else np.zeros((0, 0))


def judge(
    loop: LinearLoop,
    objective: Objective,
    C: ArrayLike,
    *,
    optimum_value: float | None = None,
    optimum_sigma: ArrayLike | None = None,
    rtol: float = 1e-6,
    hessian: bool | str = "auto",
    h: float | None = None,
    parameterization: Parameterization | None = None,
) -> Verdict:
    """Judge a controller against an exact objective: stationary? maximum? how far from the optimum?

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        For example a rule's ``paired_objective(loop)``.
    C : array_like, shape (m, n)
        The controller (or, with ``parameterization``, its parameters ``theta``).
    optimum_value : float, optional
        Known optimal value of ``objective`` (for example from a solver), for the gap.
    optimum_sigma : array_like, shape (n, n), optional
        Stationary covariance at the optimum, compared with ``Sigma(C)``: symmetric positive
        definite (:func:`pictl.learning._checks.check_optimum_sigma`).
    rtol : float, default 1e-6
        Stationary when ``|grad K| <= rtol * sum_i |w_i| |grad term_i|``; a single term
        (no competing gradient) when a Newton step would raise ``|K|`` by at most
        ``rtol`` (relative), which needs the Hessian (without it a single term is
        stationary only where its gradient is exactly zero).
    hessian : bool or "auto"
        Compute the Hessian (``"auto"``: when there are at most 100 parameters): exact, one
        Hessian-vector product per parameter, whenever every term has second derivatives
        (all of pictl's do) and ``parameterization`` a ``jacobian_derivative``; else by
        central finite differences of the exact gradient.
    h : float, optional
        Finite-difference step; given, the Hessian is a finite-difference one with this step
        (default, where finite differences are needed: ``1e-5 max(1, |C|_max)``).
    parameterization : pictl.Parameterization, optional
        Judge in the parameters ``theta`` of ``C = C(theta)``.

    Returns
    -------
    Verdict
        Printable (``str``) and serialisable (``to_dict``).

    Raises
    ------
    UnstableLoopError
        ``T + V C`` is unstable.
    NoiseCovarianceError
        ``optimum_sigma`` is not symmetric positive definite.
    """
    check_loop(loop)
    if not isinstance(objective, Objective):
        raise PictlError(f"objective must be a pictl.Objective, got {type(objective).__name__}")
    rtol = check_positive("rtol", rtol)
    if hessian not in (True, False, "auto"):
        raise PictlError(f"hessian must be True, False or 'auto', got {hessian!r}")
    theta: Array | None = None
    if parameterization is not None and not isinstance(parameterization, Parameterization):
        raise InvalidParameterError(
            f"parameterization must be a pictl.Parameterization, got {type(parameterization).__name__}"
        )
    if optimum_value is not None:
        optimum_value = check_real("optimum_value", optimum_value)
    Sopt = None if optimum_sigma is None else check_optimum_sigma(loop, optimum_sigma)
    if h is not None:
        h = check_positive("h", h)
    if parameterization is not None:
        arr = as_real_array("C", C)
        theta = parameterization.check_params(arr if arr.ndim <= 1 else params_from_matrix(parameterization, arr))
        Cm = loop.check_controller(parameterization.matrix(theta))
    else:
        Cm = loop.check_controller(C)
    ev = LoopEvaluation(loop, Cm)  # raises UnstableLoopError

    def grad(x: Array) -> tuple[float, Array]:
        if parameterization is None:
            return objective.value_and_gradient(loop, x.reshape(Cm.shape))
        return objective.parameter_gradient(loop, parameterization, x)

    x0 = Cm.reshape(-1) if theta is None else theta
    value, g = grad(x0)
    g = np.asarray(g, dtype=float).reshape(-1)
    gnorm = float(np.linalg.norm(g))
    scale = 0.0
    for w, term in objective.terms:
        if parameterization is None or theta is None:
            tg = term.gradient(loop, Cm)
        else:
            tg = term.parameter_gradient(loop, parameterization, theta)[1]
        scale += abs(w) * float(np.linalg.norm(tg))
    rel = gnorm / scale if scale > 0 else (0.0 if gnorm == 0 else float("inf"))
    single = sum(1 for w, _ in objective.terms if w != 0) <= 1
    measure = "relative gradient"

    eig: Array | None = None
    flat = 0
    p = x0.size
    if hessian is True or (hessian == "auto" and p <= 100):
        H = _exact_hessian(objective, ev, parameterization, theta) if h is None else None
        floor = 0.0
        if H is None:  # no second derivatives to be had, or a step asked for: finite differences
            step = 1e-5 * max(1.0, float(np.max(np.abs(x0)))) if h is None else h
            H = finite_difference_jacobian(lambda x: np.asarray(grad(x)[1], dtype=float), x0, step,
                                           undefined=(UnstableLoopError,))
            floor = 1e-9  # the differences' rounding (an absolute floor: it depends on the units of C)
        H = 0.5 * (H + H.T)
        hess_eig, vecs = np.linalg.eigh(H)
        hess_eig = np.asarray(hess_eig, dtype=float)
        htol = 1e-6 * max(float(np.max(np.abs(hess_eig))), 1e-300) + floor
        flat = int(np.count_nonzero(np.abs(hess_eig) <= htol))
        pos = int(np.count_nonzero(hess_eig > htol))
        neg = int(np.count_nonzero(hess_eig < -htol))
        eig = hess_eig
        if single:
            rel = _newton_gain(vecs.T @ g, hess_eig, float(value))
            measure = "Newton gain"
    stationary = rel <= rtol
    if not stationary:
        kind = StationaryKind.NOT_STATIONARY
    elif eig is None:
        kind = StationaryKind.STATIONARY
    elif pos and neg:
        kind = StationaryKind.SADDLE
    elif neg:
        kind = StationaryKind.MAXIMUM
    elif pos:
        kind = StationaryKind.MINIMUM
    else:
        kind = StationaryKind.DEGENERATE

    R = ev.R
    rrt = np.asarray(np.linalg.eigvalsh(R @ R.T), dtype=np.float64)
    pi = float(PI().evaluate(ev))
    gap = None if optimum_value is None else float(optimum_value) - float(value)
    sgap = None
    if Sopt is not None:
        sgap = float(np.linalg.norm(ev.Sigma - Sopt) / max(float(np.linalg.norm(Sopt)), 1e-300))
    return Verdict(
        objective=repr(objective),
        C=Cm.copy(),
        theta=None if theta is None else theta.copy(),
        value=float(value),
        pi=pi,
        gradient=g.reshape(Cm.shape) if theta is None else g,
        gradient_norm=gnorm,
        gradient_scale=float(scale),
        relative_gradient=float(rel),
        stationary=bool(stationary),
        rtol=rtol,
        hessian_eigenvalues=eig,
        flat_directions=flat,
        kind=kind,
        rrt_spectrum=rrt,
        spectral_radius=float(ev.spectral_radius),
        normal=bool(is_normal(R, 1e-8)),
        optimum_value=None if optimum_value is None else float(optimum_value),
        gap=gap,
        sigma_gap=sgap,
        measure=measure,
    )
