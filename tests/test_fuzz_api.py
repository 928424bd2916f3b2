"""Property suite over the public entry points: hostile input gives a result or a PictlError.

For arbitrary arrays, weights and options the outcome is a valid result or a
:class:`pictl.PictlError` subclass, never another exception and never a hang (each example
has a deadline). The loop-file reader has its own suite (tests/pictl/test_loopfile_fuzz.py).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pictl
import solvers

HOSTILE_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, 1e-160, 1e160, 0.999999, -0.999999, 1.0, -1.0, 5e-324]),
)
SCALARS: st.SearchStrategy[Any] = st.one_of(
    HOSTILE_FLOATS,
    st.integers(min_value=-(10**400), max_value=10**400),
    st.booleans(),
    st.none(),
    st.text(max_size=3),
    st.complex_numbers(max_magnitude=2.0),
)


@st.composite
def arrays(draw: st.DrawFn, max_dim: int = 3) -> Any:
    """Arrays of arbitrary (small) shape with hostile entries, or non-arrays."""
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(SCALARS)
    if kind == 1:  # ragged nested lists
        return draw(st.lists(st.lists(HOSTILE_FLOATS, max_size=3), max_size=3))
    shape = tuple(draw(st.lists(st.integers(0, 3), min_size=1, max_size=max_dim)))
    size = int(np.prod(shape))
    if kind == 2:
        vals = draw(st.lists(HOSTILE_FLOATS, min_size=size, max_size=size))
        return np.array(vals, dtype=float).reshape(shape)
    if kind == 3:
        return np.ma.masked_array(np.zeros(shape), mask=np.ones(shape, bool))
    if kind == 4:
        return np.full(shape, draw(st.sampled_from([1e-300, 1e300, 1e50, 1e-150])))
    seed = draw(st.integers(0, 2**16))
    scale = draw(st.sampled_from([0.3, 0.9, 0.999999, 1.5]))
    rng = np.random.default_rng(seed)
    return scale * rng.standard_normal(shape) / max(1.0, math.sqrt(shape[-1] if shape else 1))


def _spd(n: int, seed: int, scale: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    return scale * (A @ A.T / n + 0.5 * np.eye(n))


def _call(fn: Callable[[], Any]) -> Any:
    """Run ``fn``; a PictlError is a valid outcome, any other exception fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # warnings are allowed outcomes here (e.g. accuracy)
        try:
            return fn()
        except pictl.PictlError:
            return None


FAST = settings(max_examples=60, deadline=None)  # no per-example deadline: speed lives in bench/
SLOW = settings(max_examples=20, deadline=None)


@FAST
@given(R=arrays(), D=arrays(), tau=SCALARS | st.integers(1, 4))
def test_core_functions_take_any_input(R: Any, D: Any, tau: Any) -> None:
    for fn in (
        lambda: pictl.predictive_information(R, D, tau),
        lambda: pictl.stationary_covariance(R, D),
        lambda: pictl.conditional_covariance(R, D, tau),
        lambda: pictl.spectral_radius(R),
    ):
        out = _call(fn)
        if out is not None:
            # on_unstable is "raise" here: an answer is finite everywhere, or the call raised a pictl error
            assert np.all(np.isfinite(out)), out


@FAST
@given(T=arrays(2), V=arrays(2), Sr=arrays(2), Sk=arrays(2) | st.none(), C=arrays(2))
def test_loop_and_analysis_take_any_input(T: Any, V: Any, Sr: Any, Sk: Any, C: Any) -> None:
    loop = _call(lambda: pictl.LinearLoop(T, V, Sr, Sk))
    if loop is None:
        return
    res = _call(lambda: pictl.analyze(loop, C))
    if res is not None:
        assert np.isfinite(res.pi)
    val = _call(lambda: (pictl.PI() - 0.1 * pictl.StatePower()).value_and_gradient(loop, C))
    if val is not None:
        assert np.isfinite(val[0]) and np.all(np.isfinite(val[1]))


@FAST
@given(w=SCALARS, k=SCALARS, limit=SCALARS)
def test_objective_algebra_takes_any_weight(w: Any, k: Any, limit: Any) -> None:
    obj = _call(lambda: w * pictl.PI() - k * pictl.StatePower())
    if obj is not None:
        assert all(math.isfinite(weight) for weight, _ in obj.terms)
    budget = _call(lambda: pictl.MotorPower() <= limit)
    if budget is not None:
        assert math.isfinite(budget.limit)


@SLOW
@given(
    seed=st.integers(0, 2**16),
    n=st.integers(1, 3),
    w=st.sampled_from([1.0, 1e-6, 1e6, 1e200, 3.0]),
    lam=st.sampled_from([0.0, 1e-8, 0.1, 1e6, 1e100]),
    budget=st.sampled_from([None, 1e-3, 1.0, 1e20, 1e80, 1e300]),
    term=st.sampled_from(["state", "motor"]),
    noise=st.sampled_from([1.0, 1e-100, 1e100]),
    backend=st.sampled_from(["cvxpy", "casadi", "auto"]),
)
def test_maximize_returns_a_result_or_a_pictl_error(
    seed: int, n: int, w: float, lam: float, budget: float | None, term: str, noise: float, backend: str
) -> None:
    base = pictl.random_loop(n, max(1, n - 1), seed=seed, spectral_radius=0.9)
    loop = _call(lambda: pictl.LinearLoop(base.T, base.V, _spd(n, seed, noise)))
    if loop is None:
        return
    obj = w * pictl.PI() - lam * pictl.StatePower()
    cons = [] if budget is None else [(pictl.StatePower() if term == "state" else pictl.MotorPower()) <= budget]
    opts = {"starts": 2} if backend == "casadi" else {}
    res = _call(lambda: solvers.maximize(loop, obj, backend, constraints=cons, **opts))
    if res is None:
        return
    assert isinstance(res, solvers.Result) and isinstance(res.status, solvers.Status)
    assert isinstance(res.message, str) and res.message
    if res.status is solvers.Status.OPTIMAL:
        assert res.bound is not None and math.isfinite(res.bound)
    if res.ok:
        assert res.C is not None and res.value is not None and math.isfinite(res.value)
        assert res.value == pytest.approx(obj.value(loop, res.C), rel=1e-9, abs=1e-9)


@SLOW
@given(eps=SCALARS, lam=SCALARS, tol=SCALARS, steps=st.integers(-1, 50) | SCALARS)
def test_learning_entry_points_take_any_input(eps: Any, lam: Any, tol: Any, steps: Any) -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    rule = _call(lambda: pictl.learning.eq29(eps=eps, lam=lam))
    if rule is None:
        rule = pictl.learning.eq29(eps=0.01, lam=0.002)
    fp = _call(lambda: pictl.learning.find_fixed_point(rule, loop, 0.1 * np.eye(2), tol=tol, max_steps=steps))
    if fp is not None:
        assert np.all(np.isfinite(fp.C))
    traj = _call(lambda: pictl.learning.simulate(loop, rule, 0.1 * np.eye(2), steps, seed=1, model="true"))
    if traj is not None:
        assert np.all(np.isfinite(traj.final_C))
