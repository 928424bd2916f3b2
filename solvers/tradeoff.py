"""PI-versus-power trade-off curves: one budget-constrained :func:`solvers.maximize` per level.

``tradeoff(loop, pictl.StatePower())`` maximises ``PI(tau)`` subject to ``Tr Sigma <= P`` for a
range of budgets ``P``; with ``pictl.MotorPower()`` the budget is on ``E|a|^2``. Every point is
exactly the result of ``solvers.maximize(loop, pictl.PI(tau), backend, constraints=[term <= P])``:

* state power, one-step PI, ``backend="auto"``: the exact convex program, so every point is a
  certified global optimum (``Result.bound`` equals ``Result.value``);
* motor power, ``backend="auto"``: the convex relaxation gives an upper bound per point, the
  polished controller the attained value; the plot shows the two as a band (they meet where
  the relaxation is tight);
* CasADi (``backend="casadi"``, ``tau > 1``, or CasADi-only options): local optima, warm-started
  from the previous point's controller (``initial=[C_prev]``; later points then use
  ``starts=1``, a continuation, unless ``starts`` is given).
* the convex backend's controller-space route (large loops, :func:`solvers.convex.routes.plan`)
  starts each point from the previous point's controller too (``initial=C_prev``): its
  one-budget solve (:mod:`solvers._budget_newton`) reads the previous multiplier off that
  start, so a point costs a few warm penalised Newton solves. The lifted routes take no start.

Automatic levels
----------------
The smallest feasible budget ``P_min`` is the minimum of the term over stabilising controllers
(:func:`minimum_budget`): for ``StatePower`` the minimum-variance controller (the discrete
Riccati equation with state weight I and no motor cost, on an orthonormal basis of range(V)),
for ``MotorPower`` ``Tr Sk`` at ``C = 0`` when ``T`` is stable, else the minimal-energy
stabilising controller (Riccati with no state weight). The PI grows without limit with the
budget (like ``1/2 ln P`` per driven direction, as ``rho(R) -> 1``), so the budget never stops
binding and there is no asymptote to approach; the upper end is a multiple instead:
``P_max = span * P_min`` for state power and ``P_max = P_min + span * e`` for motor power with
``e`` the motor power above ``Tr Sk`` spent by the minimum-variance controller (or
``Tr D / ||V||_2^2`` when that is zero). The levels are ``P_min + (P_max - P_min) * g`` with
``g`` geometrically spaced from ``1e-2`` to 1 (dense near the minimum, where the curve is steep).
"""

from __future__ import annotations

import csv
import numbers
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

import pictl
from pictl import PI, InvalidParameterError, LinearLoop, MotorPower, PictlError, StatePower, Term, UnstableLoopError
from pictl.checks import as_real_array, check_file_path, check_int, check_positive, check_tau
from pictl.display import cell, html_table, new_axes, text_table
from pictl.loop import check_loop
from pictl.records import plain
from solvers._front import maximize
from solvers._registry import choose
from solvers._result import Result, Status
from solvers.convex.problem import analyse
from solvers.convex.routes import takes_start

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["Tradeoff", "tradeoff", "minimum_budget", "default_levels", "MAX_LEVELS", "FIRST_FRACTION",
           "TRADEOFF_BACKENDS"]

Array = NDArray[np.float64]

#: Most levels one curve may have (each is a full solve).
MAX_LEVELS = 1000
#: The first automatic level sits this fraction of the way from ``P_min`` to ``P_max``.
FIRST_FRACTION = 1e-2


def _check_term(term: object) -> StatePower | MotorPower:
    if isinstance(term, (StatePower, MotorPower)):
        return term
    raise InvalidParameterError(f"term must be pictl.StatePower() or pictl.MotorPower(), got {term!r:.60}")


def minimum_budget(loop: LinearLoop, term: Term) -> tuple[float, Array]:
    """The smallest budget any stabilising controller meets, and a controller attaining it
    (:func:`pictl.least_power`, for a ``term`` checked to be StatePower or MotorPower)."""
    return pictl.least_power(check_loop(loop), _check_term(term))


def default_levels(loop: LinearLoop, term: Term, count: int, span: float = 10.0, reach: float | None = None) -> Array:
    """Automatic budgets from just above the smallest feasible one (see the module docstring).

    Parameters
    ----------
    loop : pictl.LinearLoop
    term : pictl.StatePower or pictl.MotorPower
    count : int
        Number of levels (>= 1); one level is ``P_max``.
    span : float, default 10
        ``P_max = span * P_min`` (state power) or ``P_min + span * e`` (motor power); > 1.
    reach : float, optional
        A budget the levels must cover (the power of a controller to compare with, such as the
        LQR gain's): when it exceeds ``P_max``, ``P_max`` becomes ``P_min + 1.1 (reach - P_min)``.

    Returns
    -------
    ndarray, shape (count,)
        Increasing budgets.
    """
    count = check_int("levels", count, 1)
    if count > MAX_LEVELS:
        raise InvalidParameterError(f"levels must be at most {MAX_LEVELS} (each is a solve), got {count}")
    span = check_positive("span", span)
    if span <= 1.0:
        raise InvalidParameterError(f"span must be > 1 (the upper end is span times a scale), got {span!r}")
    term = _check_term(term)
    p_min, _ = minimum_budget(loop, term)
    if isinstance(term, StatePower):
        p_max = span * p_min
    else:
        _, C_mv = minimum_budget(loop, StatePower())
        e = float(term.value(loop, C_mv)) - float(np.trace(loop.motor_noise))
        if not e > 1e-12 * max(1.0, p_min):
            e = float(np.trace(loop.noise_covariance)) / float(np.linalg.norm(loop.V, 2)) ** 2
        p_max = p_min + span * e
    if reach is not None and np.isfinite(reach) and reach > p_max:
        p_max = p_min + 1.1 * (float(reach) - p_min)
    g = np.array([1.0]) if count == 1 else np.geomspace(FIRST_FRACTION, 1.0, count)
    return p_min + (p_max - p_min) * g


def _check_levels(levels: object) -> Array | int:
    if isinstance(levels, numbers.Integral) and not isinstance(levels, bool):
        return int(levels)
    if isinstance(levels, (str, bytes)) or not isinstance(levels, (Sequence, np.ndarray)):
        raise InvalidParameterError(f"levels must be a count (int >= 1) or a sequence of budgets, got {levels!r:.60}")
    try:
        arr = as_real_array("levels", levels)
    except PictlError as exc:
        raise InvalidParameterError(str(exc)) from None
    if arr.ndim != 1 or arr.size == 0:
        raise InvalidParameterError(f"levels must be a non-empty 1-D sequence of budgets, got shape {arr.shape}")
    if arr.size > MAX_LEVELS:
        raise InvalidParameterError(f"levels must have at most {MAX_LEVELS} budgets, got {arr.size}")
    if np.any(arr <= 0):
        raise InvalidParameterError(f"every budget in levels must be > 0, got {float(arr.min())!r}")
    return arr.astype(float)


@dataclass(frozen=True)
class Tradeoff:
    """A PI-versus-power curve: one :class:`solvers.Result` per budget.

    Attributes
    ----------
    loop : pictl.LinearLoop
    term : pictl.StatePower or pictl.MotorPower
        The budgeted term.
    tau : int
        Lead time of the PI maximised.
    levels : ndarray
        The budgets, in the order solved.
    points : tuple of Result
        ``points[i]`` maximises ``PI(tau)`` subject to ``term <= levels[i]``.
    backend : str
        The backend asked for.
    minimum : float or None
        The smallest feasible budget (:func:`minimum_budget`), None if it could not be computed.
    """

    loop: LinearLoop
    term: Term
    tau: int
    levels: Array
    points: tuple[Result, ...]
    backend: str
    minimum: float | None = None
    options: dict[str, Any] = field(default_factory=dict)

    # -- columns ------------------------------------------------------------------------------
    @property
    def values(self) -> Array:
        """Attained PI per level (NaN where the solve found no controller)."""
        return np.array([r.value if r.ok and r.value is not None else np.nan for r in self.points])

    @property
    def bounds(self) -> Array:
        """Certified upper bound on the PI per level (NaN where the backend gives none)."""
        return np.array([r.bound if r.ok and r.bound is not None else np.nan for r in self.points])

    @property
    def powers(self) -> Array:
        """The term's value at each point's controller (the power actually spent; <= the level)."""
        out = []
        for r in self.points:
            try:
                out.append(float(self.term.value(self.loop, r.C)) if r.ok and r.C is not None else np.nan)
            except PictlError:
                out.append(np.nan)
        return np.array(out)

    @property
    def statuses(self) -> tuple[Status, ...]:
        """Status of each point."""
        return tuple(r.status for r in self.points)

    @property
    def certified(self) -> NDArray[np.bool_]:
        """Whether each point is a certified global optimum (:attr:`solvers.Result.certified`)."""
        return np.array([r.certified for r in self.points], dtype=bool)

    @property
    def ok(self) -> bool:
        """Whether every point found a controller."""
        return all(r.ok for r in self.points)

    # -- output -------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (:func:`pictl.records.plain`): the curve's columns and every point's result."""
        out: dict[str, Any] = plain({
            "term": repr(self.term),
            "tau": self.tau,
            "backend": self.backend,
            "minimum": self.minimum,
            "dt": self.loop.dt,
            "levels": [float(x) for x in self.levels],
            "points": [
                {"level": lv, "pi": v, "bound": b, "power": p, "certified": bool(c),
                 **{k: res[k] for k in ("status", "message", "backend", "C", "solve_time", "iterations")}}
                for lv, v, b, p, c, res in zip(self.levels, self.values, self.bounds, self.powers, self.certified,
                                               (r.to_dict() for r in self.points), strict=True)
            ],
        })
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write ``level, pi, bound, power, status, certified, backend, solve_time`` (one row per level).

        Raises
        ------
        pictl.InvalidParameterError
            ``path`` is no file name (not a str or os.PathLike, empty, or a directory).
        """
        with open(check_file_path(path), "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["level", "pi", "bound", "power", "status", "certified", "backend", "solve_time"])
            for lv, v, b, p, c, r in zip(self.levels, self.values, self.bounds, self.powers, self.certified,
                                         self.points, strict=True):
                w.writerow([repr(float(lv)), "" if np.isnan(v) else repr(float(v)), "" if np.isnan(b) else
                            repr(float(b)), "" if np.isnan(p) else repr(float(p)), r.status.value, int(bool(c)),
                            r.backend, f"{r.solve_time:.6f}"])

    def _rows(self) -> list[list[object]]:
        def gap(r: Result) -> str | None:
            return None if r.value is None or r.bound is None else cell(r.bound - r.value, 2)

        return [[float(lv), r.value, r.bound, gap(r), p if np.isfinite(p) else None, r.status, r.route,
                 round(r.solve_time, 4)]
                for lv, r, p in zip(self.levels, self.points, self.powers, strict=True)]

    _HEADERS = ("level P", "PI", "bound", "gap", "power used", "status", "route", "time (s)")

    def _title(self) -> str:
        n_ok = sum(r.ok for r in self.points)
        return (f"Tradeoff(PI({self.tau}) s.t. {self.term!r} <= P, {len(self.points)} levels, {n_ok} solved, "
                f"{int(np.sum(self.certified))} certified, backend={self.backend})")

    def __repr__(self) -> str:
        return self._title() + "\n" + text_table(self._HEADERS, self._rows())

    def _repr_html_(self) -> str:
        """Jupyter's view: one row per level (PI, bound, gap, power used, status, route, time)."""
        note = "" if self.minimum is None else f"least feasible P = {self.minimum:.6g}"
        return html_table(self._title(), self._HEADERS, self._rows(), note)

    def plot(self, ax: Axes | None = None, *, controllers: Mapping[str, ArrayLike] | None = None,
             uncontrolled: bool = True) -> Axes:
        """Draw PI against the budget; optionally mark controllers (e.g. ``{"LQR": C_lqr}``).

        The curve starts at the least feasible budget, where the least-power controller is the only
        feasible one (``C = 0`` for motor power in a stable world). State-power curves mark certified
        points with filled circles; motor-power curves shade the band between the attained PI and
        the relaxation bound where the two differ visibly. Levels without a controller (an
        infeasible budget, a failed solve) are marked with a cross on the x axis. A controller is
        drawn at ``(term(C), PI_tau(C))``. Imports matplotlib.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw into (default: a new figure's).
        controllers : mapping of label to C, optional
            Controllers to mark.
        uncontrolled : bool, default True
            Mark ``C = 0`` as well when the open loop ``T`` is stable.

        Returns
        -------
        matplotlib Axes
            Its lines: the curve, the certified / not certified markers, the least-power point,
            ``C = 0``, the controllers, the infeasible levels (each only when there is one).

        Raises
        ------
        pictl.PictlError
            A controller of the wrong shape, with non-finite entries or that does not stabilise
            the loop (the message names its label); ``ax`` not an Axes.
        """
        if controllers is not None and not isinstance(controllers, Mapping):
            raise InvalidParameterError(f"controllers must be a mapping label -> C, got {type(controllers).__name__}")
        pi = PI(self.tau)

        def mark(C: ArrayLike) -> tuple[float, float]:
            """``(term(C), PI_tau(C))`` from one evaluation of the loop under ``C``."""
            ev = pictl.evaluate(self.loop, C)
            return float(self.term.evaluate(ev)), float(pi.evaluate(ev))

        given: dict[str, tuple[float, float]] = {}  # the caller's controllers, checked first
        for label, C in (controllers or {}).items():
            try:
                given[str(label)] = mark(C)
            except PictlError as exc:
                raise type(exc)(f"controllers[{label!r}]: {exc}") from None
        ax = new_axes(ax)
        x, v, b = self.levels, self.values, self.bounds
        order = np.argsort(x)
        x, v, b, cert = x[order], v[order], b[order], self.certified[order]
        what = r"\mathrm{tr}\,\Sigma" if isinstance(self.term, StatePower) else r"\mathbb{E}\,|a|^2"
        start: list[tuple[float, float]] = []
        if self.minimum is not None:
            try:
                p0, C0 = minimum_budget(self.loop, self.term)
                start = [(float(p0), float(pi.value(self.loop, C0)))]
            except PictlError:
                start = []
        ok = np.isfinite(v)
        cx, cy = [p for p, _ in start] + list(x[ok]), [q for _, q in start] + list(v[ok])
        tight = not np.any(np.isfinite(b) & ok & (b - v > 1e-3 * max(1e-12, float(np.nanmax(v) - np.nanmin(v)))
                                                  if np.any(ok) else False))
        relax = isinstance(self.term, MotorPower) and np.any(np.isfinite(b))
        note = " (= relaxation bound)" if relax and tight else ""
        ax.plot(cx, cy, "-", color="C0", label=f"max PI$_{{{self.tau}}}$ s.t. ${what} \\leq P${note}")
        if np.any(cert):
            ax.plot(x[cert], v[cert], "o", color="C0", ms=4, ls="none", label="certified global optimum")
        if np.any(~cert & ok):
            ax.plot(x[~cert & ok], v[~cert & ok], "o", mfc="white", color="C0", ms=4, ls="none",
                    label="not certified")
        if relax and not tight:
            ax.fill_between(x, v, np.where(np.isfinite(b), b, v), color="C0", alpha=0.2,
                            label="attained .. relaxation bound")
            ax.plot(x, b, "--", color="C0", lw=0.8)
        if start:
            zero = not np.any(C0)
            ax.plot(*start[0], "D", color="C0", ms=5, ls="none", zorder=4,
                    label=("$C = 0$" if zero else "least-power controller") + f": P = {start[0][0]:.3g}, "
                    f"PI = {_short(start[0][1])}")
        marks = dict(given)
        if uncontrolled and not (start and not np.any(C0)):
            if float(np.max(np.abs(np.linalg.eigvals(self.loop.T)))) < 1.0:
                marks = {"$C = 0$": mark(np.zeros((self.loop.m, self.loop.n))), **marks}
        for i, (label, (px, py)) in enumerate(marks.items()):
            ax.plot([px], [py], marker="*sD^vP"[i % 6], ms=11 if i == 0 else 8, ls="none", color=f"C{i + 1}",
                    mec="black", mew=0.5, label=f"{label}: P = {px:.3g}, PI = {_short(py)}")
        bad = x[~ok]
        if bad.size:
            infeasible = all(self.points[i].status is Status.INFEASIBLE for i in order[~ok])
            ax.plot(bad, np.zeros_like(bad), "x", color="C3", ms=8, mew=1.8, ls="none", clip_on=False,
                    transform=ax.get_xaxis_transform(),
                    label="infeasible budget" if infeasible else "no controller found at this budget")
        ax.set_xlabel(f"budget $P$ on ${what}$")
        ax.set_ylabel(f"PI$_{{{self.tau}}}$ (nats)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        return ax


def _short(x: float) -> str:
    """Three significant digits, and 0 for round-off (a PI of -1e-16 is 0)."""
    return f"{round(x, 9) + 0.0:.3g}"


def _reach(loop: LinearLoop, term: StatePower | MotorPower, include: Sequence[ArrayLike] | None) -> float | None:
    """The largest power of the controllers ``include`` (default: the LQR gain) that the levels must cover."""
    if include is None:
        try:
            include = [pictl.lqr_controller(loop)]
        except PictlError:  # no LQR gain (e.g. not stabilisable): default_levels says why
            return None
    if isinstance(include, (str, bytes)) or not isinstance(include, Sequence):
        raise InvalidParameterError(f"include must be a sequence of controllers, got {type(include).__name__}")
    powers = []
    for i, C in enumerate(include):
        try:
            powers.append(float(term.value(loop, loop.check_controller(C, f"include[{i}]"))))
        except UnstableLoopError:  # an unstable controller has no finite power to reach
            continue
    return max(powers, default=None)


def _warm_options(loop: LinearLoop, objective: pictl.Objective, cons: list[pictl.Budget], backend: str,
                  options: Mapping[str, Any], C_prev: Array) -> dict[str, Any]:
    """``options`` with the previous point's controller as the start, where the route that runs takes one.

    The backend is the one :func:`solvers.maximize` will use for these arguments (decided by
    ``choose``); a start the caller gave (``initial``) is kept.
    """
    opts = dict(options)
    if "initial" in options:
        return opts
    chosen, parsed = choose(backend, loop, objective, tuple(cons), options)
    if chosen.name == "casadi":
        opts["initial"] = [C_prev]
        opts.setdefault("starts", 1)
    elif chosen.name == "cvxpy" and takes_start(loop, parsed, analyse(loop, objective, tuple(cons)).motor):
        opts["initial"] = C_prev
    return opts


#: The backends a trade-off curve runs on (the branch and bound needs a parameterisation and a box).
TRADEOFF_BACKENDS = ("auto", "casadi", "cvxpy")


def tradeoff(
    loop: LinearLoop,
    term: Term,
    levels: int | Sequence[float] | ArrayLike = 12,
    tau: int = 1,
    backend: str = "auto",
    *,
    span: float = 10.0,
    warm_start: bool = True,
    include: Sequence[ArrayLike] | None = None,
    **options: Any,
) -> Tradeoff:
    """Maximise ``PI(tau)`` under a budget ``term <= P`` for each level ``P``.

    Parameters
    ----------
    loop : pictl.LinearLoop
    term : pictl.StatePower or pictl.MotorPower
        The budgeted term (``Tr Sigma``, Eq. 13, or ``E|a|^2``).
    levels : int or sequence of float, default 12
        A count of automatic levels (see the module docstring) or the budgets themselves.
    tau : int, default 1
        Lead time of the PI (Eq. 16, 36).
    backend : {"auto", "casadi", "cvxpy"}
        As in :func:`solvers.maximize`.
    span : float, default 10
        Upper end of the automatic levels (module docstring).
    warm_start : bool, default True
        Start each point from the previous point's controller where the route takes a start
        (CasADi; the convex backend's controller-space route).
    include : sequence of (m, n) controllers, optional
        Controllers whose power the automatic levels must reach (:func:`default_levels`'s
        ``reach``), so that their points sit within the curve; default the LQR gain of
        :func:`pictl.lqr_controller` (``Q = I``, ``R = I``). Ignored with explicit levels.
    **options
        Passed to every :func:`solvers.maximize` call.

    Returns
    -------
    Tradeoff

    Raises
    ------
    PictlError
        Bad arguments (before any solve), or automatic levels on a loop that is not stabilisable.

    Examples
    --------
    >>> import numpy as np, pictl, solvers
    >>> loop = pictl.LinearLoop([[0.9, 0.2], [0.0, 0.5]], [[0.0], [1.0]], 0.1 * np.eye(2))
    >>> curve = solvers.tradeoff(loop, pictl.StatePower(), levels=3)   # doctest: +SKIP
    >>> curve.values                                                   # doctest: +SKIP
    """
    loop = check_loop(loop)
    term = _check_term(term)
    tau = check_tau(tau)
    if not isinstance(warm_start, (bool, np.bool_)):
        raise InvalidParameterError(f"warm_start must be True or False, got {warm_start!r:.40}")
    if not isinstance(backend, str) or backend not in TRADEOFF_BACKENDS:
        raise InvalidParameterError(f"backend must be one of {', '.join(map(repr, TRADEOFF_BACKENDS))} (a budget "
                                    f"curve over the full controller), got {backend!r:.40}")
    lv = _check_levels(levels)
    minimum: float | None
    if isinstance(lv, int):
        arr = default_levels(loop, term, lv, span, _reach(loop, term, include))
        minimum = float(minimum_budget(loop, term)[0])
    else:
        arr = lv
        try:
            minimum = float(minimum_budget(loop, term)[0])
        except PictlError:
            minimum = None
    objective = PI(tau)
    points: list[Result] = []
    prev: Result | None = None
    for level in arr:
        cons = [term <= float(level)]
        opts = dict(options)
        if warm_start and prev is not None and prev.ok and prev.C is not None:
            opts = _warm_options(loop, objective, cons, backend, options, np.asarray(prev.C))
        res = maximize(loop, objective, backend, constraints=cons, **opts)
        points.append(res)
        if res.ok and res.C is not None:
            prev = res
    return Tradeoff(loop, term, tau, np.asarray(arr, dtype=float), tuple(points), backend, minimum, dict(options))
