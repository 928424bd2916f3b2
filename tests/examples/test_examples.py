"""Smoke tests of the design scripts in examples/: each runs (under 30 s) and prints the right numbers."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pictl
from solvers._registry import get_backend

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
NUM = r"(-?\d+(?:\.\d+)?(?:e[+-]?\d+)?)"


def _backends_ready() -> bool:
    try:
        get_backend("cvxpy")
        get_backend("casadi")
        return True
    except Exception:
        return False


needs_backends = pytest.mark.skipif(not _backends_ready(), reason="solver backends not installed")


def run_example(name: str, *args: str) -> str:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "error"}
    res = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=600)  # a hang guard; speed is not asserted here
    assert res.returncode == 0, res.stderr
    return res.stdout


def grab(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m is not None, (pattern, text)
    return float(m.group(1))


@needs_backends
def test_optimal_controller() -> None:
    out = run_example("optimal_controller.py", str(EXAMPLES / "loops" / "underactuated.toml"))
    m = re.search(rf"cvxpy: status = optimal, value = {NUM}, bound = {NUM}", out)
    assert m is not None, out
    cvx, bound = float(m.group(1)), float(m.group(2))
    cas = grab(rf"casadi: status = local_optimum, value = {NUM}", out)
    assert cas == pytest.approx(cvx, abs=1e-5)  # multistart local optimum = certified global optimum
    assert cvx <= bound + 1e-5
    assert grab(rf"best: \w+, value = {NUM}", out) == pytest.approx(max(cvx, cas), abs=1e-6)
    assert grab(rf"closed loop: PI = {NUM}", out) > 0


@needs_backends
def test_verify_fixed_point() -> None:
    out = run_example("verify_fixed_point.py")
    full, under = out.split("== under-actuated")
    assert grab(rf"PI = {NUM} nats", full) == pytest.approx(np.log(5.0), abs=1e-6)  # (n/2) ln(eps/lam), n = 2
    assert grab(rf"predicted PI \(n/2\) ln\(eps/lam\) = {NUM}", full) == pytest.approx(np.log(5.0), abs=1e-6)
    assert "stationary = True" in full and abs(grab(rf"gap = {NUM}", full)) < 1e-5
    assert "stationary = False" in under and "R normal = False" in under
    assert grab(rf"gap = {NUM}", under) > 0.05  # the optimum is clearly above the rule's fixed point
    assert grab(rf"gradient norm = {NUM}", under) > 0.5
    # the rule's stationary points found directly, with their stability under the rule
    assert "0: attracting (rate 0.6; 0 unstable, 1 neutral directions)" in full
    assert "0: attracting (rate 0.954619; 0 unstable" in under and "saddle (rate 1.01982; 2 unstable" in under


@needs_backends
def test_underactuated_arm() -> None:
    out = run_example("underactuated_arm.py")
    assert "loop: n = 6, m = 2" in out
    sys.path.insert(0, str(EXAMPLES))
    try:
        from underactuated_arm import arm_statespace
    finally:
        sys.path.remove(str(EXAMPLES))
    loop = pictl.LinearLoop.from_statespace(arm_statespace(), sensor_noise=0.01 * np.eye(6))
    a0 = pictl.analyze(loop, np.zeros((2, 6)))
    assert grab(rf"open loop: PI = {NUM}", out) == pytest.approx(a0.pi, abs=1e-6)
    cvx = grab(rf"cvxpy: status = optimal, value = {NUM}", out)
    cas = grab(rf"casadi: status = \w+, value = {NUM}", out)
    assert cas <= cvx + 1e-6 and cas == pytest.approx(cvx, abs=1e-4)
    assert grab(rf"spectral radius = {NUM}\s*$", out.split("optimal loop:")[1].splitlines()[0]) < 1.0


@needs_backends
def test_parameter_sweep(tmp_path: Path) -> None:
    out = run_example("parameter_sweep.py", str(tmp_path))
    assert grab(rf"fully actuated {NUM}", out) == pytest.approx(3.0, rel=1e-9)  # min Tr Sigma = Tr D
    rows = [line.split() for line in out.splitlines() if re.match(r"^\d", line)]
    assert len(rows) == 5
    prev = -np.inf
    for _P, pf, closed, pu, cert in rows:
        assert cert == "True"
        assert float(pf) == pytest.approx(float(closed), abs=1e-5)  # PI* = (n/2) ln(P / (n sigma^2))
        assert float(pu) <= float(pf) + 1e-6  # fewer motors: never a higher optimum at the same budget
        assert float(pu) > prev  # PI increases with the budget
        prev = float(pu)
    assert (tmp_path / "parameter_sweep.png").stat().st_size > 10_000


@needs_backends
def test_continuous_arm(tmp_path: Path) -> None:
    out = run_example("continuous_arm.py", str(tmp_path))
    assert "loop: n = 4, m = 1, dt = 0.1" in out
    lqr_pi = grab(rf"LQR: PI = {NUM} nats", out)
    lqr_tr = grab(rf"Tr Sigma = {NUM}, motor power", out)
    assert grab(rf"\(({NUM[1:-1]}) nats/s\)", out) == pytest.approx(lqr_pi / 0.1, rel=1e-5)
    best = grab(rf"status = optimal, PI = {NUM} nats", out)
    assert best >= lqr_pi - 1e-6  # the certified maximum at the LQR's state power
    assert grab(rf"bound = {NUM}", out) == pytest.approx(best, abs=1e-5)
    assert grab(rf"H2 norm\^2 = {NUM}", out) == pytest.approx(lqr_tr, rel=1e-4)  # the budget binds
    assert "certified = 6" in out
    assert (tmp_path / "continuous_arm.png").stat().st_size > 10_000


def test_loop_files_load_and_evaluate() -> None:
    from pictl.loopfile import load_loop

    for path in sorted((EXAMPLES / "loops").glob("*.toml")):
        spec = load_loop(path)
        assert spec.C is not None and spec.objective is not None and spec.rule is not None
        a = pictl.analyze(spec.loop, spec.C)
        assert a.stability_margin > 0


@needs_backends
def test_notebook_objects_prints_the_reprs() -> None:
    out = run_example("notebook_objects.py")
    lines = out.splitlines()
    assert lines[0].startswith("Result(status=optimal, value=0.173884, bound=0.173884, gap=")
    assert lines[1] == "LoopEvaluation(n=3, m=1, tau=1, pi=0.986152, spectral_radius=0.49754)"
    assert lines[2] == "Tradeoff(PI(1) s.t. StatePower() <= P, 6 levels, 6 solved, 6 certified, backend=auto)"
    assert lines[-1].startswith("Trajectory(rule=eq29, model=rls, robots=10, steps=4000/4000, pi_final_mean=")
