"""The branch-and-bound backend: certified global maxima over a box of at most 3 parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import pictl
import solvers
from solvers import Status
from solvers.bnb.enclosure import Enclosure

M, CC = 0.05, 0.8
FIG2 = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.diag([1 - M, 1 + M]))
BOX = {"c": (CC, CC), "phi": (0.0, math.pi)}


def _dense_maxima(tau: int) -> list[tuple[float, float]]:
    """Interior maxima of the Fig. 2 landscape: a 4001-point grid, refined by bounded Brent search."""
    phi = np.linspace(0.0, math.pi, 4001)
    y = pictl.cases.random_world_landscape(phi, CC, M, tau)
    out = []
    for i in range(1, len(phi) - 1):
        if y[i] >= y[i - 1] and y[i] > y[i + 1]:
            r = minimize_scalar(lambda p: -float(pictl.cases.random_world_landscape(p, CC, M, tau)),
                                bounds=(phi[i - 1], phi[i + 1]), method="bounded", options={"xatol": 1e-12})
            out.append((float(r.x), -float(r.fun)))
    return out


@pytest.mark.parametrize("tau", [1, 2, 3, 4])
def test_fig2_global_maxima_are_certified(tau: int) -> None:
    r = solvers.maximize(FIG2, pictl.PI(tau), "bnb", parameterization=pictl.Rotation(), box=BOX, tol=1e-8,
                         certify_local=False)
    assert r.status is Status.OPTIMAL and r.certified and r.route == "bnb", str(r)
    dense = _dense_maxima(tau)
    top = max(v for _, v in dense)
    assert r.value == pytest.approx(top, abs=1e-9)
    assert r.bound is not None and 0.0 <= r.bound - r.value <= 1e-8 * max(1.0, abs(r.bound))
    found = [(x["theta"][1], x["value"]) for x in r.stats["maxima"]]
    inner = sorted((p, v) for p, v in found if 1e-6 < p < math.pi - 1e-6)
    assert len(inner) == len(dense)  # the same maxima (tau = 1: 1, 2: 2, 3: 3, 4: 4)
    for (p, v), (pd, vd) in zip(inner, sorted(dense), strict=True):  # flat maxima: positions to 1e-4 only
        assert p == pytest.approx(pd, abs=1e-4) and v == pytest.approx(vd, abs=1e-9)
    glob = [x for x in r.stats["maxima"] if x["certified_global"]]
    assert len(glob) == (1 if tau == 1 else 2)
    assert sum(x["basin"]["count"] for x in r.stats["maxima"]) == 201
    assert len(r.local_optima) == len(r.stats["maxima"])


def test_every_local_maximum_of_fig2_is_certified_on_its_basin() -> None:
    # tau = 4 on [0, pi/2]: the global maximum and a local one at phi = 1.152 (value 0.1837175553)
    half = {"c": (CC, CC), "phi": (0.0, math.pi / 2)}
    r = solvers.maximize(FIG2, pictl.PI(4), "bnb", parameterization=pictl.Rotation(), box=half, tol=1e-7)
    assert r.status is Status.OPTIMAL, str(r)
    rows = r.stats["maxima"]
    assert [x["certified_global"] for x in rows] == [True, False]
    assert all(x["certified_local"] for x in rows) and r.stats["local_boxes"] > 0
    local = rows[1]
    assert local["theta"][1] == pytest.approx(1.152, abs=1e-3)
    assert local["value"] == pytest.approx(0.1837175553, abs=1e-9)
    assert 0.0 <= local["basin_bound"] - local["value"] <= 1e-7 * max(1.0, local["basin_bound"])
    assert "2 of them certified as the maximum of their basin's box" in r.message
    off = solvers.maximize(FIG2, pictl.PI(4), "bnb", parameterization=pictl.Rotation(), box=half, tol=1e-7,
                           certify_local=False)
    assert [x["certified_local"] for x in off.stats["maxima"]] == [True, False]  # the global one needs no run
    assert off.stats["local_boxes"] == 0 and "not certified (certify_local=False)" in off.message


class Bump:
    """``C = diag(0.3 + 0.5 exp(-|theta - p|^2 / s^2), 0.3)``: a narrow peak between the points of a 100 x 100 grid."""

    names = ("x", "y")
    peak = np.array([0.6 + 0.2 * 70.5 / 99.0, 0.3 + 0.2 * 40.5 / 99.0])
    s = 0.0005

    def check_params(self, theta: np.ndarray) -> np.ndarray:
        return np.asarray(theta, dtype=float).reshape(2)

    def _b(self, theta: np.ndarray) -> float:
        d = np.asarray(theta, dtype=float) - self.peak
        return float(np.exp(-np.dot(d, d) / self.s**2))

    def matrix(self, theta: np.ndarray) -> np.ndarray:
        return np.diag([0.3 + 0.5 * self._b(theta), 0.3])

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        d = np.asarray(theta, dtype=float) - self.peak
        g = -2.0 * d / self.s**2 * self._b(theta) * 0.5
        return g[:, None, None] * np.diag([1.0, 0.0])[None]

    def deviation_bound(self, lo: np.ndarray, hi: np.ndarray, centre: np.ndarray) -> float:
        near = np.clip(self.peak, lo, hi)
        far = np.where(np.abs(lo - self.peak) > np.abs(hi - self.peak), lo, hi)
        bmax, bmin, bc = self._b(near), self._b(far), self._b(centre)
        return 0.5 * max(bmax - bc, bc - bmin) * (1 + 1e-12) + 1e-16


def test_a_narrow_peak_the_grid_misses_is_found_and_certified() -> None:
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    par, obj = Bump(), pictl.PI()
    r = solvers.maximize(loop, obj, "bnb", parameterization=par, box={"x": (0.6, 0.8), "y": (0.3, 0.5)},
                         grid=100, tol=1e-6)
    assert r.status is Status.OPTIMAL, str(r)
    peak = -0.5 * math.log((1.0 - 0.8**2) * (1.0 - 0.3**2))  # R = diag(0.8, 0.3), D = I: -1/2 ln det(I - R R^T)
    assert r.value == pytest.approx(peak, abs=1e-6)
    assert np.allclose(r.stats["theta"], Bump.peak, atol=1e-4)
    g0, g1 = np.linspace(0.6, 0.8, 100), np.linspace(0.3, 0.5, 100)
    grid_best = max(obj.value(loop, par.matrix([x, y])) for x in g0 for y in g1)
    assert grid_best < peak - 0.4  # the 100 x 100 grid sees only the flat floor
    assert r.stats["boxes"] > 10 and any(x["certified_global"] for x in r.stats["maxima"])


@pytest.mark.parametrize("seed", range(4))
def test_the_bound_of_a_box_holds_at_random_points_in_it(seed: int) -> None:
    rng = np.random.default_rng(seed)
    loop = pictl.random_loop(2, 2, seed=seed)
    obj = 0.7 * pictl.PI() + 0.5 * pictl.PI(3) - 0.2 * pictl.StatePower()
    for par, names in ((pictl.Rotation(), 2), (pictl.FullMatrix(1, 2), 2)):
        lp = loop if names and not isinstance(par, pictl.FullMatrix) else pictl.LinearLoop(
            loop.T, loop.V[:, :1], loop.sensor_noise)
        enc = Enclosure(lp, par, {1: 0.7, 3: 0.5}, 0.2, obj)
        checked = 0
        for _ in range(40):
            c = rng.uniform(-0.6, 0.6, size=2)
            w = 10.0 ** rng.uniform(-4, -0.7, size=2)
            lo, hi = c - w * rng.uniform(size=2), c + w * rng.uniform(size=2)
            b = enc.bound(lo, hi, 0.5 * (lo + hi))
            if b.upper is None:
                continue
            for theta in rng.uniform(lo, hi, size=(30, 2)):
                assert obj.value(lp, par.matrix(theta)) <= b.upper + 1e-12 * (1 + abs(b.upper))
            checked += 1
        assert checked > 5


def _run(**opts: object) -> solvers.Result:
    return solvers.maximize(FIG2, pictl.PI(), "bnb", **opts)  # type: ignore[arg-type]


@pytest.mark.parametrize(("box", "match"), [
    ({"c": (0.5, float("nan")), "phi": (0.0, 1.0)}, "'c'"),
    ({"c": (0.5, 0.6), "phi": (0.0, float("inf"))}, "'phi'"),
    ({"c": (0.6, 0.5), "phi": (0.0, 1.0)}, "'c' has lo = 0.6 > hi = 0.5"),
    ({"c": (0.5, 0.6), "psi": (0.0, 1.0)}, "unknown parameter.*'psi'"),
])
def test_bad_boxes_are_named(box: dict, match: str) -> None:
    with pytest.raises(pictl.InvalidParameterError, match=match):
        _run(parameterization=pictl.Rotation(), box=box)


def test_a_box_leaving_the_stable_region_is_named() -> None:
    with pytest.raises(pictl.UnstableLoopError, match=r"the box \{c: \[0.5, 1.2\], phi"):
        _run(parameterization=pictl.Rotation(), box={"c": (0.5, 1.2), "phi": (0.0, 1.0)})


def test_too_many_parameters_are_named() -> None:
    with pytest.raises(pictl.InvalidParameterError, match=r"FullMatrix\(2, 2\) has dimension 4"):
        _run(parameterization=pictl.FullMatrix(2, 2), box={f"C[{i},{j}]": (0.0, 0.1) for i in (0, 1) for j in (0, 1)})


def test_a_parameterization_without_deviation_bound_is_named() -> None:
    class Plain(Bump):
        deviation_bound = None  # type: ignore[assignment]

    with pytest.raises(pictl.InvalidParameterError, match="Plain.*deviation_bound"):
        _run(parameterization=Plain(), box={"x": (0.0, 1.0), "y": (0.0, 1.0)})


def test_unsupported_objectives_and_auto_never_choose_bnb() -> None:
    r = _run(parameterization=pictl.Rotation(), box=BOX, tol=1e-6)
    assert r.ok
    r = solvers.maximize(FIG2, pictl.PI() - 0.1 * pictl.MotorPower(), "bnb", parameterization=pictl.Rotation(),
                         box=BOX)
    assert r.status is Status.NOT_SUPPORTED and "MotorPower" in r.message
    assert solvers.maximize(FIG2, pictl.PI() - 0.1 * pictl.StatePower()).backend != "bnb"
    with pytest.raises(pictl.InvalidParameterError, match="auto never chooses it: pass backend='bnb'"):
        solvers.maximize(FIG2, pictl.PI(), parameterization=pictl.Rotation(), box=BOX)


def test_max_boxes_gives_a_bound_and_a_gap_never_optimal() -> None:
    r = _run(parameterization=pictl.Rotation(), box=BOX, max_boxes=5)
    assert r.status is Status.LOCAL_OPTIMUM and r.bound is not None and r.bound > r.value
    assert r.stats["gap"] > 0 and "without closing the gap" in r.message


def test_large_weights_are_scaled_back_in_the_maxima() -> None:
    obj = 50.0 * pictl.PI(2)  # the front door divides the weights by 50 for the backend
    r = solvers.maximize(FIG2, obj, "bnb", parameterization=pictl.Rotation(), box={"c": (CC, CC), "phi": (0.2, 0.7)},
                         tol=1e-7)
    assert r.status is Status.OPTIMAL and r.value == pytest.approx(50.0 * 0.5277174565073477, abs=1e-8)
    assert r.stats["maxima"][0]["value"] == pytest.approx(r.value, abs=1e-9)
    assert r.bound is not None and r.stats["gap"] == pytest.approx(r.bound - r.value, abs=1e-9)


def test_a_parameterisation_of_another_shape_is_refused() -> None:
    """pictl.Rotation() gives a 2 x 2 controller: on a loop with one motor numpy's matmul failed."""
    loop = pictl.random_loop(2, 1, seed=0, spectral_radius=0.5)
    msg = r"gives a controller of shape \(2, 2\); this loop needs C of shape \(1, 2\)"
    with pytest.raises(pictl.ShapeError, match=msg):
        solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "bnb", parameterization=pictl.Rotation(),
                         box={"c": (0.0, 0.1), "phi": (0.0, 1.0)})
