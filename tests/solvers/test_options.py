"""The one option validator (solvers._options) and the backend contract it serves."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pictl
import solvers
from solvers._options import Choice, Flag, Integer, Real, option, parse_options


@dataclasses.dataclass(frozen=True)
class Demo:
    """A small options class."""

    n: int = option(3, "a count", Integer(1, 10))
    x: float | None = option(None, "a positive scale", Real(positive=True, optional=True))
    kind: str = option("a", "a or b", Choice(("a", "b")))
    on: bool = option(False, "a switch", Flag())


def test_defaults_and_normalisation() -> None:
    assert parse_options("demo", Demo, {}) == Demo()
    d = parse_options("demo", Demo, {"n": 4.0, "x": 2, "kind": "B", "on": np.True_})
    assert (d.n, d.x, d.kind, d.on) == (4, 2.0, "b", True)
    assert type(d.n) is int and type(d.x) is float and type(d.on) is bool


@pytest.mark.parametrize(
    "given, match",
    [
        ({"m": 1}, r"unknown option\(s\) 'm' for the demo backend; valid options are n: a count; x: a positive"),
        ({"n": 0}, r"option 'n' must be an integer in \[1, 10\], got 0"),
        ({"n": 2.5}, "option 'n' must be an integer"),
        ({"n": True}, "option 'n' must be an integer"),
        ({"n": 10**400}, "option 'n' must be an integer"),
        ({"x": float("nan")}, "option 'x' must be a finite real number > 0 or None"),
        ({"x": -1.0}, "option 'x' must be a finite real number > 0"),
        ({"kind": "c"}, "option 'kind' must be one of 'a', 'b', got 'c'"),
        ({"on": 1}, "option 'on' must be True or False, got 1"),
    ],
)
def test_unknown_or_ill_typed_options_are_named(given: dict, match: str) -> None:
    with pytest.raises(pictl.InvalidParameterError, match=match):
        parse_options("demo", Demo, given)


def test_every_backend_satisfies_the_contract() -> None:
    loop = pictl.random_loop(3, 1, seed=1)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    for name, be in solvers.BACKENDS.items():
        assert isinstance(be, solvers.Backend) and be.name == name and be.packages
        opts = be.Options()
        assert dataclasses.is_dataclass(opts)
        for f in dataclasses.fields(opts):
            assert f.metadata.get("doc") and f.metadata.get("check") is not None, (name, f.name)
        if name == "bnb":  # it branches over a parameterisation on a box: never over the full C by default
            reason = be.can_pose(loop, K, (), opts)
            assert reason is not None and "parameterization" in reason
            r = be.solve(loop, K, (), opts)
            assert r.backend == name and r.status is solvers.Status.NOT_SUPPORTED and r.message == reason
            continue
        assert be.can_pose(loop, K, (), opts) is None
        r = be.solve(loop, K, (), opts)
        assert r.backend == name and r.ok and r.route != "none"


def test_auto_is_decided_once_by_the_options_given() -> None:
    loop = pictl.random_loop(3, 1, seed=2)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    assert solvers.maximize(loop, K).backend == "cvxpy"
    assert solvers.maximize(loop, K, method="conic").route == "clarabel"
    assert solvers.maximize(loop, K, starts=2).backend == "casadi"
    assert solvers.maximize(loop, K, parameterization=pictl.FullMatrix(1, 3), starts=2).backend == "casadi"
    assert solvers.maximize(loop, pictl.PI(tau=2) - 0.1 * pictl.StatePower(), starts=2).backend == "casadi"


def test_the_size_thresholds_are_quoted_where_they_are_explained() -> None:
    # issue 18, item 3: each backend's routes by size are decided in one module
    # (solvers/<backend>/routes.py); every text that quotes a threshold quotes its value
    from pathlib import Path

    from solvers.casadi.options import CasadiOptions
    from solvers.casadi.routes import AUTO_CSPACE_N
    from solvers.convex.options import ConvexOptions
    from solvers.convex.routes import AUTO_CSPACE_ROWS

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert f"{AUTO_CSPACE_ROWS} equality rows" in (ConvexOptions.__doc__ or "")
    assert f"at most {AUTO_CSPACE_ROWS} equality rows" in readme
    assert f"n = {AUTO_CSPACE_N}" in (CasadiOptions.__doc__ or "") and f"n = {AUTO_CSPACE_N}" in (solvers.__doc__ or "")
    assert f"up to n = {AUTO_CSPACE_N}" in readme


@pytest.mark.parametrize("backend", ["casadi", "cvxpy", "bnb"])
@pytest.mark.parametrize("bad", [3, "x", np.eye(2)])
def test_a_value_that_is_no_parameterization_is_an_ill_typed_option(backend: str, bad: object) -> None:
    """A number or a string is no parameterisation: InvalidParameterError (it came back as not_supported)."""
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), np.eye(2))
    K = pictl.PI() - 0.1 * pictl.StatePower()
    extra = {"box": {"c": (0.0, 0.5)}} if backend == "bnb" else {}
    with pytest.raises(pictl.InvalidParameterError, match="parameterization must be a parameterisation of the "
                                                          "controller"):
        solvers.maximize(loop, K, backend, parameterization=bad, **extra)


def test_a_real_parameterization_the_backend_cannot_pose_is_a_status() -> None:
    loop = pictl.random_loop(3, 2, seed=0, spectral_radius=0.8)
    r = solvers.maximize(loop, pictl.PI() - 0.1 * pictl.StatePower(), "cvxpy", parameterization=pictl.FullMatrix(2, 3))
    assert r.status is solvers.Status.NOT_SUPPORTED and "cannot restrict C to" in r.message
