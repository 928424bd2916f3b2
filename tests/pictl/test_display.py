"""How pictl's objects show themselves: ``__repr__`` text and Jupyter's ``_repr_html_`` (issue 19).

Every display is checked on a real object: the loop, an evaluation, a fixed point of Eq. 29 and a
learning trajectory; the helpers of :mod:`pictl.display` on their own.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import pictl
from pictl.display import cell, html_fields, html_table, repr_fields, text_table

L = pictl.learning


@pytest.fixture(scope="module")
def loop() -> pictl.LinearLoop:
    return pictl.LinearLoop([[0.5, 0.1], [0.0, 0.2]], [[1.0], [0.0]], np.eye(2), motor_noise=[[0.1]], dt=0.1)


def _html_cells(html: str) -> list[str]:
    return re.findall(r"<t[hd][^>]*>(.*?)</t[hd]>", html)


def test_cell_formats_each_kind_once() -> None:
    assert [cell(None), cell(True), cell(np.bool_(False)), cell(3), cell(np.int64(4))] == ["-", "yes", "no", "3", "4"]
    assert [cell(0.123456789), cell(np.float64(2e-9), 2), cell(float("nan"))] == ["0.123457", "2e-09", "nan"]
    assert cell(pictl.learning.StopReason.CONVERGED) == "converged"


def test_helpers_escape_and_align() -> None:
    assert repr_fields("X", [("a", 1.0), ("b", None)]) == "X(a=1, b=-)"
    assert text_table(["k", "value"], [["a", 1.5], ["bb", None]]).splitlines() == ["k   value", "--  -----",
                                                                                   "a   1.5", "bb  -"]
    html = html_fields("<T>", [("x<y", "a&b")], note="n")
    assert "&lt;T&gt;" in html and "x&lt;y" in html and "a&amp;b" in html and "<" not in _html_cells(html)[0]
    table = html_table("t", ["h1", "h2"], [[1, 2.5], [None, "s"]], note="more")
    assert _html_cells(table) == ["h1", "h2", "1", "2.5", "-", "s"] and "more" in table


def test_loop_repr_and_html(loop: pictl.LinearLoop) -> None:
    assert repr(loop) == "LinearLoop(n=2, m=1, dt=0.1)"
    cells = _html_cells(loop._repr_html_())
    got = dict(zip(cells[::2], cells[1::2], strict=True))
    assert got["sensors n, motors m"] == "2, 1" and got["dt (s)"] == "0.1"
    assert got["spectral radius of T"] == "0.5" and got["open loop stable"] == "yes"
    assert got["tr sensor noise"] == "2" and got["tr motor noise"] == "0.1"


def test_evaluation_repr_and_html(loop: pictl.LinearLoop) -> None:
    ev = pictl.analyze(loop, [[0.2, 0.0]])
    assert repr(ev) == "LoopEvaluation(n=2, m=1, tau=1, pi=0.363192, spectral_radius=0.7)"
    cells = _html_cells(ev._repr_html_())
    got = dict(zip(cells[::2], cells[1::2], strict=True))
    assert got["pi"] == "0.363192" and got["pi_rate (nats/s)"] == "3.63192" and got["stability_margin"] == "0.3"
    assert float(got["H(S)"]) - float(got["H(S'|S)"]) == pytest.approx(0.363192, abs=1e-5)


def test_fixed_point_repr_and_html(loop: pictl.LinearLoop) -> None:
    fp = L.find_fixed_point(L.eq29(eps=0.03, lam=0.006), loop, np.zeros((1, 2)), tol=1e-6)
    assert repr(fp) == f"FixedPoint(reason=converged, steps={fp.steps}, step_norm=1e-06, C=[[0.394427, -0.099233]])"
    cells = _html_cells(fp._repr_html_())
    assert cells[:4] == ["converged", "yes", "reason", "converged"]
    stopped = L.find_fixed_point(L.eq29(eps=0.1, lam=0.02), loop, np.zeros((1, 2)), max_steps=5)
    assert repr(stopped).startswith("FixedPoint(reason=steps, steps=5, ")


def test_trajectory_repr_and_html(loop: pictl.LinearLoop) -> None:
    tr = L.simulate(loop, L.eq29(eps=0.1, lam=0.02), np.zeros((1, 2)), 200, ensemble=3, seed=1, record_every=50)
    pi, err = float(np.mean(tr.pi_final)), float(np.mean(tr.model_error[-1]))
    assert repr(tr) == (f"Trajectory(rule=eq29, model=rls, robots=3, steps=200/200, pi_final_mean={pi:.6g}, "
                        f"model_error_final={err:.6g})")
    assert pi == pytest.approx(0.169832, abs=1e-6)
    cells = _html_cells(tr._repr_html_())
    got = dict(zip(cells[::2], cells[1::2], strict=True))
    assert got["robots"] == "3" and got["diverged"] == "no" and got["steps"] == "200/200"
