"""solvers.Result: the one certification rule (issue 18 item 1) and how a solve shows itself (repr, _repr_html_)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import pictl
import solvers
from solvers._result import FEAS_TOL, ROUNDING, ROUTES, Result, Status, gap_status, known_route, tolerance

LOOP = pictl.LinearLoop([[0.9, 0.2], [0.0, 0.5]], [[0.0], [1.0]], 0.1 * np.eye(2), [[0.05]])


def _fields(html: str) -> dict[str, str]:
    cells = re.findall(r"<t[hd][^>]*>(.*?)</t[hd]>", html)
    return dict(zip(cells[::2], cells[1::2], strict=True))


def test_optimal_result_shows_status_value_bound_gap_route_time() -> None:
    res = solvers.maximize(LOOP, pictl.PI(), backend="cvxpy", constraints=[pictl.StatePower() <= 1.0])
    text = repr(res)
    assert text.startswith(f"Result(status=optimal, value={res.value:.6g}, bound={res.bound:.6g}, gap=")
    assert ", backend=cvxpy, route=newton, time_s=" in text and "message" not in text
    assert res.value is not None and round(res.value, 5) == 1.39981
    got = _fields(res._repr_html_())
    assert got["status"] == "optimal" and got["route"] == "newton" and got["C shape"] == "1x2"
    assert float(got["gap"]) == float(f"{res.bound - res.value:.2g}")


def test_failed_result_shows_its_message() -> None:
    res = solvers.maximize(LOOP, pictl.PI(), backend="cvxpy", constraints=[pictl.StatePower() <= 1e-9])
    assert res.status is solvers.Status.INFEASIBLE
    assert repr(res) == (f"Result(status=infeasible, value=-, backend=cvxpy, route=none, time_s={res.solve_time:.4g}, "
                         f"message={res.message!r})")
    got = _fields(res._repr_html_())
    assert got["value"] == "-" and got["gap"] == "-" and got["message"].startswith("budget StatePower() &lt;= 1e-09")


def test_tolerance_scales_with_the_bound() -> None:
    assert tolerance(0.5, 1e-6) == 1e-6
    assert tolerance(-200.0, 1e-6) == pytest.approx(2e-4)


@pytest.mark.parametrize(
    ("value", "bound", "violation", "solver_ok", "loose", "expected"),
    [
        (1.0, 1.0 + 5e-7, 0.0, True, None, Status.OPTIMAL),
        (1.0, 1.0 + 5e-7, 0.0, False, None, Status.OPTIMAL_INACCURATE),  # the solver's own doubt
        (1.0, 1.0 + 5e-7, 1e-7, True, None, Status.OPTIMAL_INACCURATE),  # a budget off by more than FEAS_TOL
        (1.0, 1.0 + 5e-7, 1e-5, True, None, Status.FAILED),  # a budget broken beyond verify_tol
        (1.0, 1.0 + 5e-5, 0.0, True, None, Status.LOCAL_OPTIMUM),  # a valid bound, the gap open
        (1.0, 1.0 + 5e-5, 0.0, True, 1e-3, Status.OPTIMAL_INACCURATE),
        (1.0, 1.0 - 1e-9, 0.0, True, None, Status.FAILED),  # the value above the bound: inconsistent
        (1.0, 1.0 - 1e-13, 0.0, True, None, Status.OPTIMAL),  # rounding
        (1.0, None, 0.0, True, None, Status.LOCAL_OPTIMUM),
        (1.0, math.inf, 0.0, True, None, Status.LOCAL_OPTIMUM),
        (None, 1.0, 0.0, True, None, Status.FAILED),
        (math.nan, 1.0, 0.0, True, None, Status.FAILED),
        (-300.0, -300.0 + 2e-4, 0.0, True, None, Status.OPTIMAL),  # tolerance 1e-6 * 300
    ],
)
def test_gap_status(value, bound, violation, solver_ok, loose, expected) -> None:
    assert gap_status(value, bound, violation, 1e-6, solver_ok, loose_tol=loose) is expected


def test_constants() -> None:
    assert ROUNDING == 1e-12 and FEAS_TOL == 1e-9


def test_certified_needs_optimal_and_a_finite_bound() -> None:
    assert Result(Status.OPTIMAL, "", "x", value=1.0, bound=1.0).certified
    assert not Result(Status.OPTIMAL_INACCURATE, "", "x", value=1.0, bound=1.0).certified
    assert not Result(Status.OPTIMAL, "", "x", value=1.0, bound=None).certified
    assert not Result(Status.OPTIMAL, "", "x", value=1.0, bound=math.inf).certified
    assert not Result(Status.LOCAL_OPTIMUM, "", "x", value=1.0, bound=2.0).certified


def test_every_status_has_a_meaning() -> None:
    for s in Status:
        assert len(s.meaning) > 20


def test_the_docstring_lists_every_route() -> None:
    doc = Result.__doc__ or ""
    for name in ROUTES:
        assert f'``"{name}"``' in doc
    assert known_route("lifted+clarabel+cspace") and known_route("lmi+scs+cspace")
    assert not known_route("lifted+clarabel+ipopt") and not known_route("ipopt+cspace")
    assert not known_route("magic")


def test_routes_that_maximize_returns_are_listed() -> None:
    loop = pictl.random_loop(4, 2, seed=1)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    runs = [
        solvers.maximize(loop, K, "cvxpy"),
        solvers.maximize(loop, K, "cvxpy", method="conic"),
        solvers.maximize(loop, K, "cvxpy", method="cspace"),
        solvers.maximize(loop, K - 0.1 * pictl.MotorPower(), "cvxpy"),
        solvers.maximize(loop, K, "casadi", starts=1),
        solvers.maximize(loop, K, "casadi", starts=1, method="cspace"),
        solvers.maximize(loop, pictl.PI(), "cvxpy"),
        solvers.maximize(loop, K, "cvxpy", constraints=[pictl.StatePower() <= 1e-3]),
    ]
    for r in runs:
        assert known_route(r.route), r.route
    assert np.all([r.certified == (r.status is Status.OPTIMAL) for r in runs[:4]])
