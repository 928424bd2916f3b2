"""Gradient diagnostics: finite differences and the Taylor-remainder slope."""

from __future__ import annotations

import numpy as np
import pytest

import pictl
from pictl.evaluation import LoopEvaluation
from pictl.objectives import Term


class WrongPI(Term):
    """PI with a deliberately wrong gradient (scaled by 1.5)."""

    __slots__ = ()

    def _term(self, ev: LoopEvaluation, need_grad: bool):  # type: ignore[no-untyped-def]
        val, sb, rb, cb = pictl.PI()._term(ev, need_grad)
        return val, (None if sb is None else 1.5 * sb), rb, cb


class Linear(Term):
    """sum(C): linear in C, so its Taylor remainder is pure round-off."""

    __slots__ = ()

    def _term(self, ev: LoopEvaluation, need_grad: bool):  # type: ignore[no-untyped-def]
        return float(np.sum(ev.C)), None, None, (np.ones_like(ev.C) if need_grad else None)


def make_loop() -> tuple[pictl.LinearLoop, np.ndarray]:
    T = np.array([[0.3, 0.1, 0.0], [0.0, 0.2, 0.4], [0.1, 0.0, -0.2]])
    V = np.array([[1.0], [0.5], [0.0]])
    return pictl.LinearLoop(T, V, np.diag([0.2, 1.0, 3.0]), [[0.4]]), np.array([[0.2, -0.3, 0.1]])


def test_finite_difference_gradient_of_quadratic() -> None:
    loop, C = make_loop()
    np.testing.assert_allclose(pictl.finite_difference_gradient(pictl.WeightDecay(), loop, C), 2 * C, atol=1e-9)


def test_check_gradient_accepts_a_correct_gradient() -> None:
    loop, C = make_loop()
    res = pictl.check_gradient(pictl.PI() - 0.1 * pictl.StatePower(), loop, C)
    assert res.ok
    assert res.taylor_slope == pytest.approx(2.0, abs=0.1)
    assert res.rel_error < 1e-7 and res.max_abs_error < 1e-7
    assert res.steps.shape == res.remainders.shape == (7,)
    assert np.all(np.diff(res.remainders) < 0)  # shrinking steps, shrinking remainders


def test_check_gradient_rejects_a_wrong_gradient() -> None:
    loop, C = make_loop()
    res = pictl.check_gradient(WrongPI(), loop, C)
    assert not res.ok
    assert res.taylor_slope == pytest.approx(1.0, abs=0.1)  # first-order error: slope 1
    assert res.rel_error > 0.1


def test_check_gradient_linear_function_has_no_slope() -> None:
    loop, C = make_loop()
    res = pictl.check_gradient(Linear(), loop, C)
    assert np.isnan(res.taylor_slope)
    assert res.rel_error < 1e-8
    assert not res.ok


def test_check_gradient_keeps_steps_stable_near_the_boundary() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    C = 0.995 * pictl.rotation(0.3)  # rho(R) = 0.995: a step of 0.1 would leave the stable region
    res = pictl.check_gradient(pictl.PI(), loop, C, seed=3)
    assert res.steps.max() < 0.1
    assert res.ok


# -- fuzz review ---------------------------------------------------------------------------

_LOOP2 = pictl.LinearLoop(0.5 * np.eye(2), np.eye(2), np.eye(2))


@pytest.mark.parametrize(
    "kw",
    [
        {"seed": "abc"},
        {"seed": float("nan")},
        {"seed": -1},
        {"h": 0.0},
        {"h": "x"},
        {"steps": [0.1]},
        {"steps": [0.1, -0.01]},
        {"steps": "abc"},
        {"steps": np.zeros((2, 2))},
    ],
)
def test_check_gradient_bad_options(kw) -> None:
    with pytest.raises(pictl.PictlError):
        pictl.check_gradient(pictl.PI(), _LOOP2, np.zeros((2, 2)), **kw)


@pytest.mark.parametrize("objective, loop", [("PI", _LOOP2), (pictl.PI(), "loop"), (pictl.PI(), None)])
def test_finite_difference_gradient_bad_types(objective, loop) -> None:
    with pytest.raises(pictl.InvalidParameterError, match="must be a pictl"):
        pictl.finite_difference_gradient(objective, loop, np.zeros((2, 2)))
    with pytest.raises(pictl.InvalidParameterError, match="must be a pictl"):
        pictl.check_gradient(objective, loop, np.zeros((2, 2)))


def test_finite_difference_jacobian_of_a_known_map() -> None:
    from pictl.diagnostics import finite_difference_jacobian

    def f(x: np.ndarray) -> np.ndarray:
        return np.array([x[0] ** 2 * x[1], np.sin(x[1]), x[0] + 3 * x[1]])

    x = np.array([0.7, -0.4])
    exact = np.array([[2 * 0.7 * -0.4, 0.7**2], [0.0, np.cos(-0.4)], [1.0, 3.0]])
    np.testing.assert_allclose(finite_difference_jacobian(f, x, 1e-6), exact, atol=1e-9)
    np.testing.assert_allclose(finite_difference_jacobian(f, x, 1e-8, f0=f(x)), exact, atol=1e-6)

    def edge(x: np.ndarray) -> np.ndarray:  # defined only for x[0] < 1e-7 + 0.7: the step is halved
        if x[0] > 0.7 + 1e-7:
            raise pictl.UnstableLoopError("outside", 1.0)
        return np.array([x[0] ** 2])

    np.testing.assert_allclose(finite_difference_jacobian(edge, x, 1e-3, undefined=(pictl.UnstableLoopError,)),
                               [[1.4, 0.0]], atol=1e-7)


def test_check_gradient_measures_the_known_error_of_a_wrong_gradient() -> None:
    # WrongPI's gradient is exactly 1.5x the true one: the relative error is 0.5, the max error half the largest entry
    loop, C = make_loop()
    res = pictl.check_gradient(WrongPI(), loop, C)
    g = pictl.PI().gradient(loop, C)
    assert res.rel_error == pytest.approx(0.5, abs=1e-7)
    assert res.max_abs_error == pytest.approx(0.5 * float(np.max(np.abs(g))), rel=1e-6)
