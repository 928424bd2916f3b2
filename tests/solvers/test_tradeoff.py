"""solvers.tradeoff: PI-versus-power curves, point by point equal to budget-constrained maximize calls."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

import pictl
import solvers
from solvers.tradeoff import default_levels, minimum_budget

LOOP = pictl.LinearLoop([[0.9, 0.2], [0.0, 0.5]], [[0.0], [1.0]], 0.1 * np.eye(2), [[0.05]])
UNSTABLE = pictl.LinearLoop([[1.2, 0.2], [0.0, 0.5]], [[0.3], [1.0]], 0.1 * np.eye(2))


def _numerical_min(loop: pictl.LinearLoop, term: pictl.Term, C0: np.ndarray) -> float:
    """min of the term over C by L-BFGS with pictl's exact gradient, from a stabilising C0."""

    def f(x: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            v, g = term.value_and_gradient(loop, x.reshape(loop.m, loop.n))
        except pictl.PictlError:
            return 1e6, np.zeros_like(x)
        return v, g.ravel()

    res = minimize(f, C0.ravel(), jac=True, method="L-BFGS-B", options={"ftol": 1e-14, "gtol": 1e-10})
    return float(res.fun)


@pytest.mark.parametrize("loop", [LOOP, UNSTABLE], ids=["stable", "unstable"])
@pytest.mark.parametrize("term", [pictl.StatePower(), pictl.MotorPower()], ids=["state", "motor"])
def test_minimum_budget_is_the_minimum(loop: pictl.LinearLoop, term: pictl.Term) -> None:
    p_min, C = minimum_budget(loop, term)
    assert term.value(loop, C) == pytest.approx(p_min, rel=1e-12)
    assert pictl.spectral_radius(loop.closed_loop(C)) < 1
    C0 = pictl.lqr_controller(loop)
    best = _numerical_min(loop, term, C0)
    assert p_min <= best * (1 + 1e-7)
    assert p_min == pytest.approx(best, rel=1e-5)


def test_minimum_motor_power_of_stable_world_is_motor_noise() -> None:
    p_min, C = minimum_budget(LOOP, pictl.MotorPower())
    assert p_min == pytest.approx(0.05)
    np.testing.assert_array_equal(C, 0)


def test_state_power_curve_is_certified_and_equals_separate_calls() -> None:
    curve = solvers.tradeoff(LOOP, pictl.StatePower(), levels=5)
    p_min = minimum_budget(LOOP, pictl.StatePower())[0]
    assert curve.minimum == pytest.approx(p_min)
    assert curve.levels[0] == pytest.approx(p_min + 0.01 * 9 * p_min)
    assert curve.levels[-1] == pytest.approx(10 * p_min)
    assert len(curve.points) == 5 and curve.ok and np.all(curve.certified)
    for level, point in zip(curve.levels, curve.points, strict=True):
        sep = solvers.maximize(LOOP, pictl.PI(), constraints=[pictl.StatePower() <= float(level)])
        assert point.value == pytest.approx(sep.value, rel=1e-9)
        assert point.bound == pytest.approx(point.value, rel=1e-6)
    assert np.all(np.diff(curve.values) > 0)  # PI non-decreasing (here strictly increasing) in the budget
    np.testing.assert_allclose(curve.powers, curve.levels, rtol=1e-6)  # the budget binds at every level


def test_motor_power_curve_band_and_order_of_given_levels() -> None:
    levels = [0.3, 0.1, 0.6]
    curve = solvers.tradeoff(LOOP, pictl.MotorPower(), levels=levels)
    np.testing.assert_array_equal(curve.levels, levels)
    assert curve.ok
    assert np.all(curve.bounds >= curve.values - 1e-7)  # the relaxation bound is an upper bound
    assert np.all(curve.powers <= np.array(levels) * (1 + 1e-6))
    order = np.argsort(levels)
    assert np.all(np.diff(curve.values[order]) > 0)
    for level, point in zip(levels, curve.points, strict=True):
        sep = solvers.maximize(LOOP, pictl.PI(), constraints=[pictl.MotorPower() <= level])
        assert point.value == pytest.approx(sep.value, rel=1e-8)


def test_casadi_curve_is_warm_started_and_matches_certified_curve() -> None:
    convex = solvers.tradeoff(LOOP, pictl.StatePower(), levels=4)
    local = solvers.tradeoff(LOOP, pictl.StatePower(), levels=convex.levels, backend="casadi")
    assert all(r.backend == "casadi" and r.ok for r in local.points)
    np.testing.assert_allclose(local.values, convex.values, rtol=1e-6)
    assert np.all(np.diff(local.values) >= -1e-9)
    # a separate call from the same start gives the same point
    sep = solvers.maximize(LOOP, pictl.PI(), "casadi", constraints=[pictl.StatePower() <= float(convex.levels[1])],
                           initial=[local.points[0].C], starts=1)
    assert local.points[1].value == pytest.approx(sep.value, rel=1e-9)


def test_convex_curve_at_scale_is_warm_started_on_the_controller_space_route(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # n - rank V = 15: 120 rows of the lifted program, so the cvxpy backend runs the route over C
    loop = pictl.random_loop(16, 1, seed=4, spectral_radius=0.7)
    levels = default_levels(loop, pictl.StatePower(), 3)
    cold = solvers.tradeoff(loop, pictl.StatePower(), levels=levels, backend="cvxpy", warm_start=False)
    starts: list[object] = []
    module = importlib.import_module("solvers.tradeoff")  # the name solvers.tradeoff is the function
    real = module.maximize

    def spy(*args: object, **kwargs: object) -> solvers.Result:
        starts.append(kwargs.get("initial"))
        return real(*args, **kwargs)

    monkeypatch.setattr(module, "maximize", spy)
    warm = solvers.tradeoff(loop, pictl.StatePower(), levels=levels, backend="cvxpy")
    assert all(p.route == "cspace+dual" and p.status is solvers.Status.OPTIMAL for p in warm.points)
    assert starts[0] is None
    for k in (1, 2):  # each later point starts from the previous point's controller
        np.testing.assert_array_equal(starts[k], warm.points[k - 1].C)
    np.testing.assert_allclose(warm.values, cold.values, rtol=1e-9)
    # the lifted route takes no start, so a small loop's curve passes none
    starts.clear()
    solvers.tradeoff(LOOP, pictl.StatePower(), levels=[0.8, 1.5], backend="cvxpy")
    assert starts == [None, None]


def test_tau_two_curve_uses_casadi() -> None:
    curve = solvers.tradeoff(LOOP, pictl.StatePower(), levels=[0.8, 1.5], tau=2)
    assert curve.tau == 2 and all(r.backend == "casadi" for r in curve.points)
    one = solvers.tradeoff(LOOP, pictl.StatePower(), levels=[0.8, 1.5])
    assert np.all(curve.values < one.values)  # I_tau decreases with tau


def test_to_dict_csv_and_plot(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = solvers.tradeoff(LOOP, pictl.MotorPower(), levels=3)
    d = json.loads(json.dumps(curve.to_dict(), allow_nan=False))
    assert d["term"] == "MotorPower()" and len(d["points"]) == 3
    assert d["points"][0]["pi"] == pytest.approx(curve.values[0])
    curve.to_csv(tmp_path / "c.csv")
    rows = (tmp_path / "c.csv").read_text().splitlines()
    assert rows[0].startswith("level,pi,bound,power,status") and len(rows) == 4
    assert float(rows[2].split(",")[1]) == pytest.approx(curve.values[1])
    ax = curve.plot(controllers={"LQR": pictl.lqr_controller(LOOP)})
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("LQR") for t in labels) and any("relaxation" in t for t in labels)
    plt.close(ax.figure)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"term": pictl.PI()}, "term must be"),
        ({"levels": 0}, "levels"),
        ({"levels": "5"}, "levels"),
        ({"levels": [1.0, -1.0]}, "> 0"),
        ({"levels": []}, "non-empty"),
        ({"levels": [1.0, float("nan")]}, "levels"),
        ({"levels": 10**6}, "at most"),
        ({"span": 1.0}, "span"),
        ({"tau": 0}, "tau"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    args = {"term": pictl.StatePower(), "levels": 3, **kwargs}
    with pytest.raises(pictl.PictlError, match=match):
        solvers.tradeoff(LOOP, args.pop("term"), **args)


def test_unstabilisable_loop_has_no_automatic_levels() -> None:
    bad = pictl.LinearLoop([[1.5, 0.0], [0.0, 0.4]], [[0.0], [1.0]], np.eye(2))
    with pytest.raises(pictl.InvalidParameterError, match="not stabilisable"):
        default_levels(bad, pictl.StatePower(), 3)
    curve = solvers.tradeoff(bad, pictl.StatePower(), levels=[5.0])
    assert curve.minimum is None and curve.points[0].status is solvers.Status.INFEASIBLE


def test_repr_and_html_table_one_row_per_level() -> None:
    curve = solvers.tradeoff(LOOP, pictl.StatePower(), levels=[0.6, 1.0, 0.01])
    lines = repr(curve).splitlines()
    assert lines[0] == ("Tradeoff(PI(1) s.t. StatePower() <= P, 3 levels, 2 solved, 2 certified, backend=auto)")
    assert lines[1].split() == ["level", "P", "PI", "bound", "gap", "power", "used", "status", "route", "time", "(s)"]
    rows = [ln.split() for ln in lines[3:]]
    assert [r[0] for r in rows] == ["0.6", "1", "0.01"] and [r[5] for r in rows[:2]] == ["optimal", "optimal"]
    assert float(rows[1][1]) == pytest.approx(curve.values[1], rel=1e-5) and rows[2][1:5] == ["-", "-", "-", "-"]
    assert rows[2][5:7] == ["infeasible", "none"]
    html = curve._repr_html_()
    assert html.count("<tr>") == 4 and f"least feasible P = {curve.minimum:.6g}" in html


def test_automatic_levels_widen_to_include_the_lqr_point() -> None:
    p_min = minimum_budget(LOOP, pictl.StatePower())[0]
    p_lqr = pictl.StatePower().value(LOOP, pictl.lqr_controller(LOOP))  # 0.56825 > 1.01 * p_min = 0.55697
    curve = solvers.tradeoff(LOOP, pictl.StatePower(), levels=3, span=1.01)
    assert curve.levels[-1] == pytest.approx(p_min + 1.1 * (p_lqr - p_min)) and curve.levels[-1] > p_lqr
    zero = np.zeros((1, 2))  # C = 0 spends more: Tr Sigma(0) = 0.8373; include= asks for it instead
    wide = solvers.tradeoff(LOOP, pictl.StatePower(), levels=2, span=1.01, include=[zero])
    p0 = pictl.StatePower().value(LOOP, zero)
    assert wide.levels[-1] == pytest.approx(p_min + 1.1 * (p0 - p_min))
    same = solvers.tradeoff(LOOP, pictl.StatePower(), levels=2, include=[zero])  # already within 10 * p_min
    assert same.levels[-1] == pytest.approx(10 * p_min)


def test_plot_draws_on_a_given_axes_from_the_least_power_point() -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    curve = solvers.tradeoff(LOOP, pictl.StatePower(), levels=[0.01, 0.6, 1.0, 2.0])
    C_lqr = pictl.lqr_controller(LOOP)
    assert curve.plot(ax, controllers={"LQR": C_lqr}) is ax
    fig.canvas.draw()
    curve_line, cert, least, zero, lqr, infeasible = ax.lines
    p_min, C_min = minimum_budget(LOOP, pictl.StatePower())
    np.testing.assert_allclose(curve_line.get_xdata(), [p_min, 0.6, 1.0, 2.0])
    np.testing.assert_allclose(curve_line.get_ydata()[1:], curve.values[1:])
    assert curve_line.get_ydata()[0] == pytest.approx(pictl.PI().value(LOOP, C_min))
    np.testing.assert_allclose(cert.get_xdata(), [0.6, 1.0, 2.0])
    assert (least.get_marker(), float(least.get_xdata()[0])) == ("D", pytest.approx(p_min))
    zero_C = np.zeros((1, 2))  # T is stable: C = 0 is marked
    assert float(zero.get_xdata()[0]) == pytest.approx(pictl.StatePower().value(LOOP, zero_C))
    assert float(zero.get_ydata()[0]) == pytest.approx(pictl.PI().value(LOOP, zero_C))
    assert float(lqr.get_xdata()[0]) == pytest.approx(pictl.StatePower().value(LOOP, C_lqr))
    assert list(infeasible.get_xdata()) == [0.01] and infeasible.get_marker() == "x"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [line.get_label() for line in ax.lines]  # every legend entry is a drawn line
    assert labels[-1] == "infeasible budget" and labels[0] == r"max PI$_{1}$ s.t. $\mathrm{tr}\,\Sigma \leq P$"
    assert ax.get_xlabel() == r"budget $P$ on $\mathrm{tr}\,\Sigma$"


def test_tradeoff_refuses_a_backend_that_cannot_draw_a_curve() -> None:
    """The branch and bound needs a parameterisation and a box: every point came back not_supported."""
    loop = pictl.random_loop(3, 2, seed=0, spectral_radius=0.8)
    for backend in ("bnb", "ipopt", 3):
        with pytest.raises(pictl.InvalidParameterError, match=r"backend must be one of 'auto', 'casadi', 'cvxpy'"):
            solvers.tradeoff(loop, pictl.StatePower(), levels=2, backend=backend)  # type: ignore[arg-type]


def test_to_csv_needs_a_file_name(tmp_path: Path) -> None:
    """None gave TypeError, a directory IsADirectoryError, a file descriptor closed the caller's file."""
    loop = pictl.random_loop(3, 2, seed=0, spectral_radius=0.8)
    curve = solvers.tradeoff(loop, pictl.StatePower(), levels=2)
    for bad in (None, "", ".", tmp_path, 3):
        with pytest.raises(pictl.InvalidParameterError, match="path must be a file name"):
            curve.to_csv(bad)  # type: ignore[arg-type]
    curve.to_csv(tmp_path / "curve.csv")
    header = (tmp_path / "curve.csv").read_text().splitlines()[0]
    assert header == "level,pi,bound,power,status,certified,backend,solve_time"


def test_plot_refuses_controllers_it_cannot_mark_and_a_bad_axes() -> None:
    """A controller of the wrong shape or a NaN one was dropped silently; ax="x" gave AttributeError."""
    curve = solvers.tradeoff(LOOP, pictl.StatePower(), levels=[0.6, 1.0])
    m, n = LOOP.m, LOOP.n
    with pytest.raises(pictl.ShapeError, match=r"controllers\['a'\]: C must have shape"):
        curve.plot(controllers={"a": np.zeros((n + 1, n + 1))})
    with pytest.raises(pictl.NonFiniteError, match=r"controllers\['nan'\]: C contains NaN"):
        curve.plot(controllers={"nan": np.full((m, n), np.nan)})
    with pytest.raises(pictl.InvalidParameterError, match="controllers must be a mapping label -> C"):
        curve.plot(controllers=[np.zeros((m, n))])  # type: ignore[arg-type]
    with pytest.raises(pictl.InvalidParameterError, match="ax must be a matplotlib Axes or None, got str"):
        curve.plot(ax="x")  # type: ignore[arg-type]
