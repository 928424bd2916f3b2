"""CasADi + IPOPT backend: exact local optima of any pictl objective, with multistart.

The NLP (details in :mod:`solvers._casadi_model`) has the controller ``C`` (or the
parameters ``theta`` of ``C = C(theta)``) and the upper triangle of the stationary
covariance ``Sigma`` as decision variables, the Lyapunov equation
``Sigma = R Sigma R^T + D`` (Eq. 13, ``R = T + V C``, Eq. 10) as an equality on the
upper triangle, and maximises::

    sum_tau w_tau PI(tau)  -  lam_s Tr Sigma  -  lam_m E|a|^2  -  lam_w Tr C^T C

with ``PI(1) = 1/2 ln det Sigma - 1/2 ln det D`` (Eq. 16) and, for ``tau > 1``,
``PI(tau) = 1/2 ln det Sigma - 1/2 ln det Om_tau`` with ``Om_tau`` the sum of Eq. 34 as
an explicit function of ``C`` (Eq. 36), optionally subject to budgets ``Tr Sigma <= P``,
``E|a|^2 = Tr(C Sigma C^T) + Tr Sk <= P`` and ``Tr C^T C <= P``. IPOPT runs with exact
Hessians (hand-derived, checked against CasADi's AD in the tests). ``Result.value`` is
always the exact pictl objective recomputed at the returned ``C``; ``Result.Sigma`` is
pictl's stationary covariance there.

One NLP is built per (shape, controller parameterisation, largest tau, budget kinds,
IPOPT options) and cached at module level; ``T``, ``V``, ``D`` and the objective weights
are NLP parameters and the budget limits are constraint bounds, so re-solving another
loop of the same shape, or with other weights or limits, reuses it (:func:`cache_info`).
Building one takes milliseconds (25 ms at n = 20), so the cache saves little time now;
the solve is dominated by IPOPT's sparse factorisations of an almost dense KKT matrix.

Starts and robustness
---------------------
Every start is stable with the consistent ``Sigma`` from :func:`pictl.stationary_covariance`
(exactly symmetric), so IPOPT starts feasible. Random starts alternate between
``T + V C ~ r Q`` (Q Haar-orthogonal) and Gaussian perturbations of a stabilising gain
(:func:`solvers._casadi_problem.random_start`). Per start, ``(Sigma, D)`` is divided by
the start's mean variance (R and PI unchanged), IPOPT's filter bound ``theta_max_fact``
is 10 (long steps far off the Lyapunov manifold had sent starts into 500-iteration
excursions), and a start that ends in a numerical failure is re-run from its last stable
iterate (at most twice). IPOPT's ``return_status`` maps to ``Result.status``:
``Solve_Succeeded`` and ``Solved_To_Acceptable_Level`` -> ``LOCAL_OPTIMUM`` (the latter
with a note in the message), ``Infeasible_Problem_Detected`` at every start ->
``INFEASIBLE``, divergence without a bounding structure -> ``UNBOUNDED``, anything else
-> ``FAILED`` with IPOPT's reason in words. Exceptions raised inside CasADi become
``FAILED`` results.

Unboundedness
-------------
With ``sum_tau w_tau > 0`` and neither a StatePower/MotorPower penalty nor a budget on
them, the objective is unbounded above whenever the controller is free: take a
stabilising ``C0`` and ``C1 = V^T``; ``tr(T + V (C0 + s C1))`` grows linearly in ``s``,
so the spectral radius of ``R`` reaches 1 at a finite ``s*``, where ``ln det Sigma``
diverges (``u^* Sigma u >= d_min |u|^2 / (1 - |lam|^2)`` along the eigenvector) while
``Om_tau``, ``Tr C^T C`` stay finite. So weight decay does NOT bound PI, not even for a
fully actuated loop. Such problems are reported as ``UNBOUNDED`` without solving. With a
parameterised or bounded controller, or a weight-decay *budget*, the structure does not
decide it (``c`` fixed in the resonance case is bounded; ``Tr C^T C <= P`` with
``sqrt(P) < 1 - ||T||_2`` keeps ``rho(R) < 1``); there the solve runs and divergence
(IPOPT's ``Diverging_Iterates`` or a returned loop with ``rho(R) >= 1 - 1e-6``) is
reported as ``UNBOUNDED``.

Penalty signs
-------------
A StatePower, MotorPower or WeightDecay term must enter as ``- lam * term`` with
``lam >= 0``; a positive weight raises :class:`pictl.InvalidParameterError`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

import pictl
from pictl import Budget, InvalidParameterError, LinearLoop, Objective, PictlError, UnstableLoopError
from solvers._blas_threads import single_blas_thread
from solvers._casadi_model import Model, ModelSpec, build_model
from solvers._casadi_problem import (
    Controller,
    Weights,
    budget_rows,
    make_controller,
    objective_weights,
    parse_bounds,
    random_start,
    stabilizable,
    stabilizing_gain,
    unsupported_budget,
    unsupported_term,
)
from solvers._checks import check_problem
from solvers._result import LocalOptimum, Result, Status

__all__ = ["DEFAULTS", "KNOWN_OPTIONS", "cache_info", "can_pose", "clear_cache", "solve"]

Array = NDArray[np.float64]
BACKEND = "casadi"

#: Options of :func:`solve` and their defaults.
DEFAULTS: dict[str, Any] = {
    "starts": 8,
    "seed": 0,
    "initial": (),
    "return_all": False,
    "parameterization": None,
    "bounds": None,
    "fixed": None,
    "max_iter": 500,
    "tol": 1e-8,
    "ipopt": None,
    "verbose": False,
    "warm": False,
}
KNOWN_OPTIONS: tuple[str, ...] = tuple(DEFAULTS)

#: Readable explanations of IPOPT's return codes.
_IPOPT_TEXT: dict[str, str] = {
    "Maximum_Iterations_Exceeded": "IPOPT stopped at its iteration limit (max_iter={max_iter}) before converging",
    "Maximum_CpuTime_Exceeded": "IPOPT stopped at its CPU-time limit before converging",
    "Maximum_WallTime_Exceeded": "IPOPT stopped at its wall-time limit before converging",
    "Restoration_Failed": "IPOPT's feasibility restoration failed (it could not reduce the constraint violation)",
    "Error_In_Step_Computation": "IPOPT could not compute a search step (singular or ill-conditioned KKT system)",
    "Search_Direction_Becomes_Too_Small": "IPOPT's search direction became too small to make progress",
    "Invalid_Number_Detected": "IPOPT met NaN or infinity in a function evaluation it could not recover from",
    "Not_Enough_Degrees_Of_Freedom": "the problem has fewer degrees of freedom than equality constraints",
    "Diverging_Iterates": "IPOPT's iterates diverged (grew without limit)",
    "User_Requested_Stop": "the solve was stopped by a callback",
    "Feasible_Point_Found": "IPOPT found a feasible point but did not optimise",
    "Infeasible_Problem_Detected": "IPOPT converged to a point of local infeasibility",
    "Insufficient_Memory": "IPOPT ran out of memory",
    "Internal_Error": "IPOPT reported an internal error",
    "Invalid_Option": "an IPOPT option was rejected",
}


# ---- model cache --------------------------------------------------------------------------------

_MODELS: dict[ModelSpec, Model] = {}
_MAX_MODELS = 64  # oldest dropped first (custom parameterisations are keyed by object identity)
_CACHE_STATS: dict[str, float] = {"hits": 0, "misses": 0, "build_time": 0.0}


def cache_info() -> dict[str, float]:
    """Counters of the model cache: ``hits``, ``misses``, ``size``, total ``build_time`` (s)."""
    return {**_CACHE_STATS, "size": len(_MODELS)}


def clear_cache() -> None:
    """Drop every cached NLP and reset the counters."""
    _MODELS.clear()
    _CACHE_STATS.update(hits=0, misses=0, build_time=0.0)


def _get_model(spec: ModelSpec, ctrl: Controller) -> tuple[Model, bool]:
    model = _MODELS.get(spec)
    if model is not None:
        _CACHE_STATS["hits"] += 1
        return model, True
    model = build_model(spec, ctrl.cexpr)
    while len(_MODELS) >= _MAX_MODELS:
        del _MODELS[next(iter(_MODELS))]
    if ctrl.user is not None and ctrl.kind == "custom":
        model.keep.append(ctrl.user)  # its id is part of the key: keep it alive while cached
    _MODELS[spec] = model
    _CACHE_STATS["misses"] += 1
    _CACHE_STATS["build_time"] += model.build_time
    return model, False


# ---- options -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Options:
    starts: int
    seed: int
    initial: tuple[Any, ...]
    return_all: bool
    parameterization: Any
    bounds: Any
    fixed: Any
    ipopt: tuple[tuple[str, Any], ...]
    max_iter: int
    warm: bool

    @property
    def ipopt_warm(self) -> tuple[tuple[str, Any], ...]:
        """IPOPT options of a warm start: keep the given (zero) multipliers, start with a tiny barrier."""
        return tuple(sorted({**dict(self.ipopt), "warm_start_init_point": "yes", "mu_init": 1e-9}.items()))


#: Largest ``starts`` (each start is one IPOPT solve) and ``max_iter`` (IPOPT's option is a C int).
MAX_STARTS = 10_000
MAX_ITER = 2**31 - 1


def _int_option(name: str, v: object, lo: int, hi: int | None = None) -> int:
    """``v`` as an int in ``[lo, hi]`` (an integral float such as ``8.0`` is accepted)."""
    want = f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
    if isinstance(v, bool) or not isinstance(v, (numbers.Integral, numbers.Real)):
        raise InvalidParameterError(f"option {name!r} must be {want}, got {v!r:.40}")
    if isinstance(v, numbers.Integral):
        out = int(v)
    else:
        f = float(v)
        if not math.isfinite(f) or not f.is_integer():
            raise InvalidParameterError(f"option {name!r} must be {want}, got {v!r}")
        out = int(f)
    if out < lo or (hi is not None and out > hi):
        raise InvalidParameterError(f"option {name!r} must be {want}, got {v!r:.40}")
    return out


def _parse_options(options: Mapping[str, Any]) -> _Options:
    unknown = sorted(set(options) - set(KNOWN_OPTIONS))
    if unknown:
        raise InvalidParameterError(
            f"unknown option(s) {', '.join(map(repr, unknown))} for the casadi backend; known options: "
            + ", ".join(KNOWN_OPTIONS)
        )
    o = {**DEFAULTS, **options}
    starts = _int_option("starts", o["starts"], 1, MAX_STARTS)
    seed = _int_option("seed", o["seed"], 0)
    max_iter = _int_option("max_iter", o["max_iter"], 0, MAX_ITER)
    tol = o["tol"]
    if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not math.isfinite(float(tol)) or float(tol) <= 0:
        raise InvalidParameterError(f"option 'tol' must be a finite number > 0, got {tol!r}")
    for name in ("return_all", "verbose", "warm"):
        if not isinstance(o[name], (bool, np.bool_)):
            raise InvalidParameterError(f"option {name!r} must be True or False, got {o[name]!r}")
    initial = o["initial"]
    if initial is None:
        initial = ()
    elif isinstance(initial, np.ndarray) and initial.ndim <= 2:
        initial = (initial,)
    elif isinstance(initial, np.ndarray) and initial.ndim == 3:
        initial = tuple(initial)  # a stack of controllers
    elif not isinstance(initial, (list, tuple)):
        raise InvalidParameterError(
            "option 'initial' must be a list of starting controllers (or parameter vectors), "
            f"got {type(initial).__name__}"
        )
    elif initial and all(isinstance(v, numbers.Real) for v in initial):
        initial = (np.asarray(initial, dtype=float),)  # one parameter vector given flat
    ipopt: dict[str, Any] = {
        "max_iter": max_iter,
        "tol": float(tol),
        "print_level": 5 if o["verbose"] else 0,
        "sb": "yes",
        # Filter bound on the constraint violation (theta_max = 10 for our feasible starts, in
        # the scaled problem): rejects long steps that leave the Lyapunov manifold far behind,
        # which otherwise sent some starts into 500-iteration excursions.
        "theta_max_fact": 10.0,
        # Degenerate optima (flat orbits of equivalent controllers) can stall just above tol
        # through round-off; stop after 5 iterations at the acceptable level instead of 15.
        "acceptable_iter": 5,
    }
    user = o["ipopt"]
    if user is not None:
        if not isinstance(user, Mapping):
            raise InvalidParameterError(f"option 'ipopt' must be a dict of IPOPT options, got {type(user).__name__}")
        for k, v in user.items():
            if not isinstance(k, str):
                raise InvalidParameterError(f"IPOPT option names must be strings, got {k!r}")
            key = k.removeprefix("ipopt.")
            if isinstance(v, bool) or not isinstance(v, (str, numbers.Real)):
                raise InvalidParameterError(f"IPOPT option {k!r} must be a string or a number, got {v!r}")
            if isinstance(v, numbers.Real):
                try:
                    finite = math.isfinite(float(v))
                except OverflowError:
                    finite = False
                if not finite:
                    raise InvalidParameterError(f"IPOPT option {k!r} must be finite, got {v!r:.40}")
            if key == "max_iter":
                v = _int_option("ipopt max_iter", v, 0, MAX_ITER)
            ipopt[key] = v if isinstance(v, str) else (int(v) if isinstance(v, numbers.Integral) else float(v))
        if "max_iter" in ipopt:
            max_iter = int(ipopt["max_iter"])
    return _Options(
        starts,
        seed,
        tuple(initial),
        bool(o["return_all"]),
        o["parameterization"],
        o["bounds"],
        o["fixed"],
        tuple(sorted(ipopt.items())),
        max_iter,
        bool(o["warm"]),
    )


# ---- public API -----------------------------------------------------------------------------------


def can_pose(loop: LinearLoop, objective: Objective, constraints: Sequence[Budget] = ()) -> str | None:
    """``None`` if this backend can pose the problem, else the reason.

    The casadi backend poses any linear combination of ``PI(tau)``, ``StatePower``,
    ``MotorPower`` and ``WeightDecay`` and budgets on the last three (penalty signs are
    checked by :func:`solve`, which raises on bad input).
    """
    return unsupported_term(objective) or unsupported_budget(tuple(constraints))


@dataclass
class _Start:
    index: int
    origin: str
    status: Status
    return_status: str
    message: str
    value: float | None = None
    C: Array | None = None
    theta: Array | None = None
    Sigma: Array | None = None
    rho: float | None = None
    iterations: int = 0
    stats: dict[str, Any] = field(default_factory=dict)
    last_value: float | None = None  # exact value at the last iterate of a start that did not converge


def solve(
    loop: LinearLoop,
    objective: Objective,
    constraints: Sequence[Budget] = (),
    **options: Any,
) -> Result:
    """Maximise ``objective`` over the controller with IPOPT from several starts.

    Parameters
    ----------
    loop : pictl.LinearLoop
    objective : pictl.Objective
        Any combination of ``PI(tau)`` (Eq. 16, 36), ``- lam StatePower``,
        ``- lam MotorPower`` and ``- lam WeightDecay`` with ``lam >= 0``.
    constraints : sequence of pictl.Budget
        ``StatePower() <= P``, ``MotorPower() <= P``, ``WeightDecay() <= P``.
    starts : int, default 8
        Total number of starts: the ``initial`` ones first, then seeded random stable ones.
    seed : int, default 0
        Seed of the random starts.
    initial : list, optional
        User starts: controllers ``C`` (m x n), or parameter vectors with a
        ``parameterization``; for example a learning rule's fixed point. Must be stable.
    return_all : bool, default False
        Fill ``Result.local_optima`` with every distinct local optimum (same value within
        1e-6 relative and same ``Sigma`` within 1e-4 relative count as one), best first.
    parameterization : pictl.Rotation, pictl.FullMatrix or compatible, optional
        Optimise over ``theta`` of ``C = C(theta)`` (``Result.stats["theta"]``).
    bounds : dict, optional
        ``{name: (lo, hi)}`` on parameters (``"c"``, ``"phi"`` or ``"C[i,j]"``); ``None``
        or ``+-inf`` for an open side.
    fixed : dict, optional
        ``{name: value}``: shorthand for equal bounds, e.g. ``fixed={"c": 0.2}``.
    max_iter : int, default 500
        IPOPT iteration limit per start.
    tol : float, default 1e-8
        IPOPT's convergence tolerance.
    ipopt : dict, optional
        Further IPOPT options (``{"mu_strategy": "adaptive"}``).
    verbose : bool, default False
        Let IPOPT print its iterations.
    warm : bool, default False
        The starts are close to an optimum (for example ``initial=[previous.C]`` after a small
        change of T, V, D): run IPOPT in warm-start mode (given zero multipliers, barrier
        1e-9), which takes about 3 instead of 8 iterations there; a start that fails in this
        mode is re-run normally.

    Returns
    -------
    Result
        ``LOCAL_OPTIMUM`` with the best start's ``C``, ``R``, exact ``Sigma`` and exact
        value; ``UNBOUNDED``, ``INFEASIBLE``, ``NOT_SUPPORTED`` or ``FAILED`` with a message.
        ``stats`` holds the best start's raw IPOPT statistics (``return_status``,
        ``iter_count``, timings) plus ``starts`` (one summary per start), ``cache_hit``,
        ``build_time`` and, with a parameterisation, ``theta``.

    Raises
    ------
    PictlError
        Bad input before solving: unknown or malformed options, a positive penalty
        weight, a mis-shaped or unstable start, bad bounds.
    """
    t0 = time.perf_counter()
    constraints = check_problem(loop, objective, constraints)
    opts = _parse_options(options)

    def early(status: Status, message: str, **kw: Any) -> Result:
        return Result(status, message, BACKEND, solve_time=time.perf_counter() - t0, **kw)

    reason = can_pose(loop, objective, constraints)
    if reason is not None:
        return early(Status.NOT_SUPPORTED, reason)
    weights = objective_weights(objective)
    ctrl = make_controller(loop, opts.parameterization)
    if isinstance(ctrl, str):
        return early(Status.NOT_SUPPORTED, ctrl)
    lb, ub = parse_bounds(ctrl, opts.bounds, opts.fixed)
    user_starts = []
    for i, s in enumerate(opts.initial):
        x = np.clip(ctrl.from_start(s, f"initial[{i}]"), lb, ub)
        rho = float(pictl.spectral_radius(loop.T + loop.V @ ctrl.matrix(x)))
        if rho >= 1.0:
            raise UnstableLoopError(
                f"initial[{i}] gives an unstable closed loop (spectral radius {rho:.6g} >= 1, after clipping to "
                "the bounds): starts must be stabilising controllers",
                rho,
            )
        user_starts.append(x)
    kinds, ub_budget = budget_rows(loop, constraints)

    # -- decisions that need no solve ---------------------------------------------------------
    for b in constraints:
        floor, why = _budget_floor(loop, b)
        if b.limit < floor:
            return early(
                Status.INFEASIBLE, f"budget {b!r} is below {floor:.6g}, the minimum over all controllers: {why}"
            )
    pi_total = float(sum(weights.w_pi))
    bounded = weights.w_sp < 0 or weights.w_mp < 0 or any(k in ("state", "motor") for k in kinds)
    # A weight-decay budget may or may not keep C inside the stable region: solve and see.
    free = ctrl.kind == "full" and not (np.any(np.isfinite(lb)) or np.any(np.isfinite(ub))) and "decay" not in kinds
    if pi_total > 0 and not bounded and free:
        return early(Status.UNBOUNDED, _unbounded_message(weights))
    base = stabilizing_gain(loop.T, loop.V) if ctrl.kind == "full" else None
    if ctrl.kind == "full" and base is None and not stabilizable(loop.T, loop.V):
        return early(
            Status.INFEASIBLE,
            "no controller stabilises this loop: (T, V) is not stabilisable (an eigenvalue of T with modulus >= 1 "
            "is not reachable through V, PBH test), so no stationary covariance exists (Eq. 13)",
        )

    # -- starts ------------------------------------------------------------------------------------
    rng = np.random.default_rng(opts.seed)
    starts: list[tuple[str, Array]] = [("initial", x) for x in user_starts]
    n_random = max(0, opts.starts - len(starts))
    missing = 0
    for k in range(n_random):
        xr = random_start(ctrl, loop, lb, ub, rng, base, aim=k % 2 == 0)
        if xr is None:
            missing += 1
        else:
            starts.append(("random", xr))
    if not starts:
        return early(
            Status.FAILED,
            "no stable starting point was found (random starts within the bounds all gave rho(T + V C) >= 0.98); "
            "pass a stabilising controller with initial=[...]",
        )

    spec = ModelSpec(loop.n, loop.m, ctrl.key, ctrl.n_theta, weights.tau_max, kinds, opts.ipopt)
    built_before = _CACHE_STATS["build_time"]
    try:
        model, hit = _get_model(spec, ctrl)
        warm_model = None
        if opts.warm:
            warm_model, hit_w = _get_model(dataclasses.replace(spec, ipopt=opts.ipopt_warm), ctrl)
            hit = hit and hit_w
    except (RuntimeError, ValueError, TypeError, NotImplementedError) as exc:
        if "No such IPOPT option" in str(exc):
            bad = str(exc).rsplit("No such IPOPT option:", 1)[-1].strip().split()[0]
            raise InvalidParameterError(f"option 'ipopt': IPOPT has no option {bad!r}") from None
        return early(Status.FAILED, f"building the CasADi model failed: {_first_line(exc)}")

    with single_blas_thread():  # MUMPS's dense kernels: thread wake-ups cost more than they save here
        outcomes = []
        for k, (origin, x) in enumerate(starts):
            args = (loop, objective, constraints, ctrl, weights, lb, ub, ub_budget, k, origin, x, opts, bounded)
            out = None
            if warm_model is not None:
                out = _run_start(warm_model, *args)
                if out.status is not Status.LOCAL_OPTIMUM:  # warm mode is fragile far from an optimum
                    out = None
            outcomes.append(out if out is not None else _run_start(model, *args))
    cache = {"cache_hit": hit, "build_time": float(_CACHE_STATS["build_time"] - built_before)}
    return _aggregate(outcomes, loop, ctrl, opts, cache, bounded, missing, t0)


# ---- one start ------------------------------------------------------------------------------------


def _budget_floor(loop: LinearLoop, b: Budget) -> tuple[float, str]:
    """Smallest value the budgeted term takes over all controllers, and why."""
    if isinstance(b.term, pictl.StatePower):
        return float(np.trace(loop.noise_covariance)), "Tr Sigma >= Tr D because Sigma - D = R Sigma R^T >= 0 (Eq. 13)"
    if isinstance(b.term, pictl.MotorPower):
        return float(np.trace(loop.motor_noise)), "E|a|^2 = Tr(C Sigma C^T) + Tr Sk >= Tr Sk"
    return 0.0, "Tr C^T C >= 0"


def _first_line(exc: BaseException, limit: int = 300) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:limit]}{'...' if len(text) > limit else ''}"


def _unbounded_message(weights: Weights) -> str:
    extra = (
        " Weight decay alone does not bound it: Tr C^T C stays finite on the stability boundary."
        if weights.w_wd < 0
        else ""
    )
    return (
        "the objective is unbounded above: with PI weight > 0 and neither a StatePower/MotorPower penalty nor a "
        "budget, PI grows without limit as the spectral radius of R = T + V C approaches 1, which a finite C "
        f"reaches (Eq. 13: Sigma diverges).{extra} Add a penalty (PI() - lam * StatePower()) or a budget "
        "(StatePower() <= P)."
    )


def _ipopt_once(
    model: Model,
    loop: LinearLoop,
    ctrl: Controller,
    weights: Weights,
    lb: Array,
    ub: Array,
    ub_budget: tuple[float, ...],
    x_theta: Array,
) -> tuple[Array, dict[str, Any]]:
    """One IPOPT run from the controller ``x_theta`` (with the consistent ``Sigma``); may raise."""
    T, V, D = loop.T, loop.V, loop.noise_covariance
    tri = model.tri
    tau_max = model.spec.tau_max
    S0 = pictl.stationary_covariance(T + V @ ctrl.matrix(x_theta), D)
    # Scale the covariances by the start's mean variance: (Sigma, D) -> (Sigma, D) / s leaves R
    # and the PI unchanged, multiplies Tr Sigma and E|a|^2 by 1/s (their weights by s), and makes
    # IPOPT's absolute tolerances and its filter bound theta_max comparable across loops.
    scale = float(np.trace(S0)) / loop.n
    x0 = np.concatenate([x_theta, tri.pack(S0 / scale)])
    lbx = np.concatenate([lb, np.full(tri.size, -np.inf)])
    ubx = np.concatenate([ub, np.full(tri.size, np.inf)])
    kinds = model.spec.budgets
    ub_scaled = [u / scale if k in ("state", "motor") else u for k, u in zip(kinds, ub_budget, strict=True)]
    lbg = np.concatenate([np.zeros(model.n_eq), np.full(len(ub_budget), -np.inf)])
    ubg = np.concatenate([np.zeros(model.n_eq), np.asarray(ub_scaled, dtype=float)])
    w = weights.vector(tau_max)
    w[tau_max : tau_max + 2] *= scale
    p = model.pack_params(T, V, D / scale, w)
    sol = model.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    return np.asarray(sol["x"], dtype=float).reshape(-1), dict(model.solver.stats())


#: IPOPT outcomes after which a start is re-run from its last iterate (projected back onto the
#: Lyapunov manifold by recomputing Sigma), at most _RESTARTS times.
_RESTART_ON = (
    "Invalid_Number_Detected",
    "Restoration_Failed",
    "Error_In_Step_Computation",
    "Search_Direction_Becomes_Too_Small",
)
_RESTARTS = 2


def _run_start(
    model: Model,
    loop: LinearLoop,
    objective: Objective,
    constraints: tuple[Budget, ...],
    ctrl: Controller,
    weights: Weights,
    lb: Array,
    ub: Array,
    ub_budget: tuple[float, ...],
    index: int,
    origin: str,
    x_theta: Array,
    opts: _Options,
    bounded: bool,
) -> _Start:
    T, V = loop.T, loop.V
    its = 0
    restarts = 0
    while True:
        try:
            x, stats = _ipopt_once(model, loop, ctrl, weights, lb, ub, ub_budget, x_theta)
        except Exception as exc:  # noqa: BLE001 - anything raised inside casadi/IPOPT becomes a status
            return _Start(
                index, origin, Status.FAILED, "exception", f"CasADi/IPOPT raised {_first_line(exc)}", iterations=its
            )
        rs = str(stats.get("return_status", "unknown"))
        its += int(stats.get("iter_count", 0) or 0)
        theta = x[: ctrl.n_theta]
        if rs not in _RESTART_ON or restarts >= _RESTARTS or not np.all(np.isfinite(theta)):
            break
        try:
            if pictl.spectral_radius(T + V @ ctrl.matrix(theta)) >= 0.999:
                break
        except PictlError:
            break
        restarts += 1
        x_theta = np.clip(theta, lb, ub)
    out = _Start(index, origin, Status.FAILED, rs, "", iterations=its, stats=stats)
    if restarts:
        stats["restarts"] = restarts
    try:
        C = ctrl.matrix(theta)
    except PictlError as exc:
        out.message = f"IPOPT returned parameters outside the parameterisation's domain: {exc}"
        return out
    R = T + V @ C
    out.C, out.theta = C, theta
    out.rho = float(pictl.spectral_radius(R)) if np.all(np.isfinite(R)) else math.inf
    diverged = rs == "Diverging_Iterates" or out.rho >= 1.0 - 1e-6
    if diverged and not bounded:
        out.status = Status.UNBOUNDED
        out.message = f"the iterates ran to the stability boundary (rho(R) = {out.rho:.8g}): PI grows without limit"
        return out
    if rs in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        try:
            ev = pictl.evaluate(loop, C)
            out.value = objective.evaluate(ev)
            out.Sigma = ev.Sigma
        except PictlError as exc:
            out.message = f"IPOPT reported {rs} but the returned controller is not usable: {exc}"
            return out
        for b in constraints:
            slack = b.slack(loop, C)
            if slack < -1e-6 * max(1.0, abs(b.limit)):
                out.value = None
                out.message = f"IPOPT reported {rs} but the budget {b!r} is violated by {-slack:.3g}"
                return out
        out.status = Status.LOCAL_OPTIMUM
        out.message = "converged" if rs == "Solve_Succeeded" else "converged to IPOPT's acceptable (looser) tolerance"
        return out
    if rs == "Infeasible_Problem_Detected":
        out.status = Status.INFEASIBLE
        out.message = _IPOPT_TEXT[rs]
        return out
    out.message = _IPOPT_TEXT.get(rs, f"IPOPT returned {rs}").format(max_iter=opts.max_iter)
    if out.rho is not None and out.rho < 1.0:
        try:
            out.last_value = objective.value(loop, C)
            out.message += f"; its last iterate (stable, value {out.last_value:.8g}) is in stats['starts']"
        except PictlError:
            pass
    return out


# ---- aggregation ---------------------------------------------------------------------------------


def _val(s: _Start) -> float:
    """Value of a start that converged (``-inf`` for one that did not)."""
    return -math.inf if s.value is None else float(s.value)


def _distinct(oks: list[_Start]) -> list[_Start]:
    """The distinct optima among converged starts, best first.

    Two starts count as one optimum when their values agree within 1e-6 (relative) and
    the spectra of their ``Sigma`` within 1e-4 (relative): optima of PI objectives come in
    families (orthogonal changes of ``C`` that keep ``Sigma``'s spectrum), so comparing ``C``
    or ``Sigma`` entrywise would list one family many times.
    """
    out: list[tuple[_Start, Array]] = []
    for st in sorted(oks, key=_val, reverse=True):
        spec = np.asarray(np.linalg.eigvalsh(st.Sigma) if st.Sigma is not None else np.zeros(0), dtype=float)
        v = _val(st)
        dup = any(
            abs(v - _val(o)) <= 1e-6 * (1.0 + abs(v))
            and spec.shape == so.shape
            and float(np.max(np.abs(spec - so), initial=0.0)) <= 1e-4 * (1.0 + float(np.max(np.abs(so), initial=0.0)))
            for o, so in out
        )
        if not dup:
            out.append((st, spec))
    return [o for o, _ in out]


def _start_summary(s: _Start) -> dict[str, Any]:
    return {
        "start": s.index,
        "origin": s.origin,
        "status": s.status.value,
        "return_status": s.return_status,
        "value": s.value,
        "iterations": s.iterations,
        "rho": s.rho,
        "message": s.message,
        "last_value": s.last_value,
        "C": s.C,
    }


def _aggregate(
    outcomes: list[_Start],
    loop: LinearLoop,
    ctrl: Controller,
    opts: _Options,
    cache: dict[str, Any],
    bounded: bool,
    missing: int,
    t0: float,
) -> Result:
    n_st = len(outcomes)
    extra: dict[str, Any] = {
        "starts": [_start_summary(s) for s in outcomes],
        **cache,
        "total_iterations": int(sum(s.iterations for s in outcomes)),
    }
    if missing:
        extra["starts_not_found"] = missing
    oks = [s for s in outcomes if s.status is Status.LOCAL_OPTIMUM and s.value is not None]
    unb = [s for s in outcomes if s.status is Status.UNBOUNDED]

    def finish(status: Status, message: str, best: _Start | None = None, **kw: Any) -> Result:
        stats = dict(best.stats) if best is not None else (dict(outcomes[0].stats) if outcomes else {})
        stats.update(extra)
        if best is not None and best.theta is not None and ctrl.user is not None:
            stats["theta"] = ctrl.user_theta(best.theta)
        return Result(
            status,
            message,
            BACKEND,
            iterations=None if best is None else best.iterations,
            solve_time=time.perf_counter() - t0,
            stats=stats,
            **kw,
        )

    if unb and not bounded:
        first_unb = unb[0]
        best_txt = ""
        if oks:
            b = max(oks, key=_val)
            best_txt = f" The best finite stationary point found had value {_val(b):.6g} (start {b.index})."
        return finish(
            Status.UNBOUNDED,
            f"the objective appears unbounded above: from start {first_unb.index} {first_unb.message} (Eq. 13: "
            f"Sigma diverges as rho(R) -> 1); {len(unb)} of {n_st} starts diverged.{best_txt} Add a "
            "StatePower/MotorPower penalty or budget, or bound the controller parameters.",
            first_unb,
        )
    if oks:
        best = max(oks, key=_val)
        C = np.asarray(best.C)
        note = ""
        if best.return_status == "Solved_To_Acceptable_Level":
            note = " IPOPT stopped at its acceptable (looser) tolerance at this start: the optimum is less accurate."
        msg = (
            f"IPOPT converged to a local optimum (KKT point) from {len(oks)} of {n_st} starts; the best, value "
            f"{_val(best):.10g}, came from start {best.index} ({best.origin}). IPOPT is a local method: global "
            f"optimality is not certified.{note}"
        )
        local: tuple[LocalOptimum, ...] = ()
        if opts.return_all:
            local = tuple(LocalOptimum(_val(o), np.asarray(o.C), o.index) for o in _distinct(oks))
        return finish(
            Status.LOCAL_OPTIMUM,
            msg,
            best,
            value=_val(best),
            C=C,
            R=loop.T + loop.V @ C,
            Sigma=best.Sigma,
            local_optima=local,
        )
    if all(s.status is Status.INFEASIBLE for s in outcomes):
        return finish(
            Status.INFEASIBLE,
            f"IPOPT converged to a point of local infeasibility from all {n_st} starts (for this non-convex problem "
            "that is strong evidence, not a certificate, that the budgets cannot be met)",
            outcomes[0],
        )
    counts: dict[str, int] = {}
    for s in outcomes:
        counts[s.return_status] = counts.get(s.return_status, 0) + 1
    first = outcomes[0]
    summary = ", ".join(f"{k} x{v}" for k, v in sorted(counts.items()))
    return finish(
        Status.FAILED,
        f"IPOPT found no local optimum from {n_st} start(s): {first.message} (start {first.index}); "
        f"return statuses: {summary}",
        first,
    )
