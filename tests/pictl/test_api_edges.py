"""API edges (issue 10, items 10 and 11): stack batch shapes, masked arrays, overflowing weights."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pictl

# -- batch shapes that do not broadcast (item 10) -------------------------------------

STACK_FUNCTIONS = [
    ("predictive_information", lambda R, D: pictl.predictive_information(R, D), "D"),
    ("predictive_information tau 3", lambda R, D: pictl.predictive_information(R, D, 3), "D"),
    ("stationary_covariance", lambda R, D: pictl.stationary_covariance(R, D), "D"),
    ("conditional_covariance", lambda R, D: pictl.conditional_covariance(R, D, 2), "D"),
    ("conditional_entropy", lambda R, D: pictl.conditional_entropy(R, D, 2), "D"),
    ("whitened_operator", lambda R, S: pictl.whitened_operator(R, S), "Sigma"),
]


@pytest.mark.parametrize(("label", "func", "other"), STACK_FUNCTIONS, ids=[s[0] for s in STACK_FUNCTIONS])
def test_issue_mismatched_stacks_raise_shape_error(label: str, func, other: str) -> None:  # noqa: ANN001
    R = np.stack([0.5 * np.eye(2)] * 3)
    D = np.stack([np.eye(2)] * 2)
    with pytest.raises(pictl.ShapeError) as info:
        func(R, D)
    msg = str(info.value)
    assert "R" in msg and other in msg and "(3, 2, 2)" in msg and "(2, 2, 2)" in msg


def _non_broadcastable(draw: st.DrawFn) -> tuple[tuple[int, ...], tuple[int, ...]]:
    a = tuple(draw(st.lists(st.integers(1, 4), min_size=1, max_size=3)))
    b = list(draw(st.lists(st.integers(1, 4), min_size=1, max_size=3)))
    axis = draw(st.integers(1, min(len(a), len(b))))
    # make the sizes along one trailing batch axis differ with neither equal to 1
    size_a = a[-axis] if a[-axis] > 1 else 2
    a = a[: len(a) - axis] + (size_a,) + a[len(a) - axis + 1 :]
    b[-axis] = size_a + draw(st.integers(1, 3))
    return a, tuple(b)


@settings(max_examples=40, deadline=None)
@given(st.data(), st.sampled_from([1, 2, 3]))
def test_random_batch_mismatches(data: st.DataObject, n: int) -> None:
    ba, bb = _non_broadcastable(data.draw)
    R = np.broadcast_to(0.4 * np.eye(n), ba + (n, n)).copy()
    D = np.broadcast_to(np.eye(n), bb + (n, n)).copy()
    for _label, func, other in STACK_FUNCTIONS:
        with pytest.raises(pictl.ShapeError, match=rf"R and {other} have batch shapes that do not broadcast"):
            func(R, D)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_broadcasting_that_numpy_allows_still_works(n: int) -> None:
    rng = np.random.default_rng(n)
    R = rng.standard_normal((4, 1, n, n))
    R *= (0.7 / np.asarray(pictl.spectral_radius(R)))[..., None, None]
    D = np.eye(n)
    single = np.array([[pictl.predictive_information(R[i, 0], D)] for i in range(4)])
    assert np.allclose(pictl.predictive_information(R, D), single, rtol=1e-12)  # one D for a stack of R
    Ds = np.stack([D, 2.0 * D, 3.0 * D])  # (3, n, n) against (4, 1, n, n): batch (4, 3)
    out = pictl.predictive_information(R, Ds)
    assert out.shape == (4, 3) and np.allclose(out, np.repeat(single, 3, axis=1), rtol=1e-10)
    S = pictl.stationary_covariance(R, Ds)
    assert S.shape == (4, 3, n, n) and np.allclose(S[:, 2], 3.0 * S[:, 0])
    assert pictl.conditional_covariance(R, Ds, 2).shape == (4, 3, n, n)
    assert pictl.whitened_operator(R, S).shape == (4, 3, n, n)


# -- masked arrays (item 11) ----------------------------------------------------------


def _masked(A: np.ndarray) -> np.ma.MaskedArray:
    mask = np.zeros(A.shape, dtype=bool)
    mask.flat[0] = True
    return np.ma.array(A, mask=mask)


MASKED_ENTRIES = [
    ("R", lambda M: pictl.predictive_information(M, np.eye(2))),
    ("D", lambda M: pictl.predictive_information(0.5 * np.eye(2), M)),
    ("R", lambda M: pictl.stationary_covariance(M, np.eye(2))),
    ("R", lambda M: pictl.SchurLyapunov(M)),
    ("T", lambda M: pictl.LinearLoop(M, np.eye(2), np.eye(2))),
    ("sensor_noise", lambda M: pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), M)),
    ("C", lambda M: pictl.PI().value(pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2)), M)),
    ("X", lambda M: pictl.logdet_spd(M)),
]


@pytest.mark.parametrize(("name", "func"), MASKED_ENTRIES)
def test_masked_arrays_are_refused(name: str, func) -> None:  # noqa: ANN001
    M = _masked(np.array([[0.5, 0.1], [0.1, 0.5]]))
    with pytest.raises(pictl.PictlError, match=rf"^{name} must be a plain real numeric array, got a masked array"):
        func(M)
    with pytest.raises(pictl.PictlError, match="masked array"):
        func([M[0], [0.1, 0.5]])  # a masked row inside a list
    func(np.ma.getdata(M))  # the plain data is fine


# -- weights that overflow (item 11) --------------------------------------------------


def test_issue_overflowing_weights_are_refused() -> None:
    with pytest.raises(pictl.InvalidParameterError, match="overflows to inf"):
        pictl.PI() * 1e308 + pictl.PI() * 1e308
    with pytest.raises(pictl.InvalidParameterError, match="overflows to inf"):
        1e308 * pictl.PI() * 10
    with pytest.raises(pictl.InvalidParameterError, match="overflows"):
        pictl.StatePower() / 1e-320
    with pytest.raises(pictl.InvalidParameterError, match="overflows to -inf"):
        pictl.Combination(((-1e308, pictl.MotorPower()), (-1e308, pictl.MotorPower())))
    assert (1e200 * pictl.PI() - 0.1 * pictl.StatePower()).weights().w == 1e200  # huge but finite: fine


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.7e308, 1.7e308), st.floats(-1.7e308, 1.7e308), st.floats(-1e10, 1e10))
def test_every_weight_is_finite_or_refused(w1: float, w2: float, k: float) -> None:
    try:
        obj = (w1 * pictl.PI() + w2 * pictl.PI(2) - w2 * pictl.StatePower() + w1 * pictl.StatePower()) * k
    except pictl.InvalidParameterError as exc:
        assert "overflow" in str(exc)
        return
    assert all(np.isfinite(w) for w, _ in obj.terms)
