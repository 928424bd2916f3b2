"""Reference problems with known optima, run against every backend.

In the style of cvxpy's ``solver_test_helpers``: each problem states its optimum
(a closed form, or the certified convex optimum where no closed form exists) and
which backends can pose it; every backend must reach the optimum, return a C at
which the exact pictl objective has that value, or say ``not_supported``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

import pictl
import solvers
from solvers import Status


@dataclass(frozen=True)
class Reference:
    name: str
    loop: pictl.LinearLoop
    objective: pictl.Objective
    optimum: float | None  # None: the certified cvxpy optimum is the reference
    constraints: tuple[pictl.Budget, ...] = ()
    unsupported: frozenset[str] = frozenset()
    parameterization: pictl.Parameterization | None = None  # part of the problem: every backend gets it
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    check: Callable[[solvers.Result], None] | None = None


def _full_actuation(n: int, sigma2: float, lam: float) -> Reference:
    # V = I: any Sigma >= D is reachable, so max 1/2 logdet Sigma - 1/2 logdet D - lam Tr Sigma
    # is attained at Sigma* = max(1/(2 lam), sigma^2) I.
    s = max(1.0 / (2.0 * lam), sigma2)
    value = 0.5 * n * np.log(s / sigma2) - lam * n * s
    T = 0.2 * np.eye(n) + 0.1 * np.diag(np.ones(n - 1), 1)
    return Reference(
        f"full actuation n={n} lam={lam}",
        pictl.LinearLoop(T, np.eye(n), sigma2 * np.eye(n)),
        pictl.PI() - lam * pictl.StatePower(),
        value,
    )


def _full_actuation_budget(n: int, sigma2: float, P: float) -> Reference:
    # max PI s.t. Tr Sigma <= P: Sigma* = (P/n) I, value n/2 ln(P/(n sigma^2)).
    return Reference(
        f"full actuation budget n={n} P={P}",
        pictl.LinearLoop(np.zeros((n, n)), np.eye(n), sigma2 * np.eye(n)),
        pictl.PI(),
        0.5 * n * np.log(P / (n * sigma2)),
        constraints=(pictl.StatePower() <= P,),
    )


def _motor_power_random_world(n: int, sigma2: float, mu: float) -> Reference:
    # T = 0, V = I, no motor noise: R = C and Tr(C Sigma C^T) = Tr Sigma - n sigma^2, so
    # PI - mu MotorPower = PI - mu StatePower + mu n sigma^2 and the optimum is the full-actuation one.
    base = _full_actuation(n, sigma2, mu).optimum
    assert base is not None
    return Reference(
        f"motor power, random world n={n}",
        pictl.LinearLoop(np.zeros((n, n)), np.eye(n), sigma2 * np.eye(n)),
        pictl.PI() - mu * pictl.MotorPower(),
        base + mu * n * sigma2,
    )


def _under_actuated(n: int, m: int, seed: int) -> Reference:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    T = 0.6 * A / np.max(np.abs(np.linalg.eigvals(A)))
    V = rng.standard_normal((n, m))
    B = rng.standard_normal((n, n))
    D = B @ B.T / n + 0.5 * np.eye(n)  # anisotropic
    return Reference(
        f"under-actuated n={n} m={m}",
        pictl.LinearLoop(T, V, D),
        pictl.PI() - 0.2 * pictl.StatePower(),
        None,
        options={"casadi": {"starts": 6, "seed": seed}},
    )


def _resonance() -> Reference:
    # Sec 4.2.1: T = w U(omega), C = c U(phi) with c fixed: maximum at phi = omega, I = -ln(1 - mu).
    c, w, omega = 0.3, 0.4, 0.8

    def check(r: solvers.Result) -> None:
        assert r.stats["theta"][1] == pytest.approx(omega, abs=1e-6)

    return Reference(
        "resonance over (c, phi), c fixed",
        pictl.LinearLoop(w * pictl.rotation(omega), np.eye(2), np.eye(2)),
        pictl.PI(),
        float(pictl.cases.resonance_pi(c, omega, w, omega)),
        unsupported=frozenset({"cvxpy"}),
        parameterization=pictl.Rotation(),
        options={"casadi": {"fixed": {"c": c}, "starts": 4}},
        check=check,
    )


def _magic_circle() -> Reference:
    # Sec 4.3: T = w M(omega), C = c U(phi), c = 0.2, w = 0.1, omega = 0.5: phi* = -0.5174.
    c, w, omega = 0.2, 0.1, 0.5
    ref = pictl.cases.magic_circle_optimum(omega, c, w)

    def check(r: solvers.Result) -> None:
        phi = float(np.angle(np.exp(1j * r.stats["theta"][1])))
        assert phi == pytest.approx(ref.phi_star, abs=1e-5)

    return Reference(
        "magic circle over (c, phi), c fixed",
        pictl.LinearLoop(w * pictl.cases.magic_circle(omega), np.eye(2), np.eye(2)),
        pictl.PI(),
        ref.pi_star,
        unsupported=frozenset({"cvxpy"}),
        parameterization=pictl.Rotation(),
        options={"casadi": {"fixed": {"c": c}, "starts": 6}},
        check=check,
    )


REFERENCES = [
    _full_actuation(3, 1.0, 0.2),
    _full_actuation(2, 0.5, 2.0),  # 1/(2 lam) < sigma^2: the optimum is R = 0
    _full_actuation_budget(3, 0.5, 6.0),
    _motor_power_random_world(2, 1.0, 0.25),
    _under_actuated(3, 1, 0),
    _under_actuated(4, 2, 1),
    _under_actuated(5, 3, 2),
    _resonance(),
    _magic_circle(),
]
BACKENDS = ["cvxpy", "casadi"]


@pytest.fixture(scope="module")
def certified() -> dict[str, float]:
    """The certified convex optimum of every problem without a closed form."""
    out = {}
    for ref in REFERENCES:
        if ref.optimum is None:
            r = solvers.maximize(ref.loop, ref.objective, "cvxpy", constraints=ref.constraints)
            assert r.status is Status.OPTIMAL, str(r)
            assert r.bound is not None and r.value is not None and abs(r.bound - r.value) < 1e-6
            out[ref.name] = r.value
    return out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("ref", REFERENCES, ids=[r.name for r in REFERENCES])
def test_reference_problem(ref: Reference, backend: str, certified: dict[str, float]) -> None:
    opts = dict(ref.options.get(backend, {}))
    if ref.parameterization is not None:
        opts["parameterization"] = ref.parameterization
    if backend in ref.unsupported:
        r = solvers.maximize(ref.loop, ref.objective, backend, constraints=ref.constraints, **opts)
        assert r.status is Status.NOT_SUPPORTED and r.value is None and r.message
        return
    r = solvers.maximize(ref.loop, ref.objective, backend, constraints=ref.constraints, **opts)
    assert r.ok, str(r)
    expected = ref.optimum if ref.optimum is not None else certified[ref.name]
    assert r.value == pytest.approx(expected, abs=1e-5), str(r)
    # the returned controller attains the value, exactly
    assert r.C is not None
    assert ref.objective.value(ref.loop, r.C) == pytest.approx(r.value, abs=1e-9)
    for b in ref.constraints:
        assert b.slack(ref.loop, r.C) >= -1e-6 * b.limit
    if backend == "cvxpy":
        assert r.status is Status.OPTIMAL and r.bound is not None and r.bound >= r.value - 1e-7
    if ref.check is not None:
        ref.check(r)


@pytest.mark.parametrize("backend", BACKENDS)
def test_pi_without_penalty_or_budget_is_unbounded_on_every_backend(backend: str) -> None:
    loop = pictl.LinearLoop(0.3 * np.eye(3), np.eye(3)[:, :2], np.eye(3))
    r = solvers.maximize(loop, pictl.PI(), backend)
    assert r.status is Status.UNBOUNDED and r.value is None
    assert "spectral radius" in r.message


@pytest.mark.parametrize("ref", REFERENCES, ids=[r.name for r in REFERENCES])
def test_bnb_says_why_it_cannot_pose_a_reference_problem_without_a_box(ref: Reference) -> None:
    # the bnb backend branches over a box of at most 3 parameters: without box= it is not_supported
    opts = {} if ref.parameterization is None else {"parameterization": ref.parameterization}
    r = solvers.maximize(ref.loop, ref.objective, "bnb", constraints=ref.constraints, **opts)
    assert r.status is Status.NOT_SUPPORTED and r.value is None and r.message
