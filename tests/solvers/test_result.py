"""solvers.Result: how a solve shows itself (``repr`` and Jupyter's ``_repr_html_``), optimal and failed."""

from __future__ import annotations

import re

import numpy as np

import pictl
import solvers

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
