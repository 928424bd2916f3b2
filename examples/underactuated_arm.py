"""An under-actuated arm from a python-control StateSpace
======================================================

An under-actuated, arm-like loop (n = 6 sensors, m = 2 motors) from a python-control StateSpace.

Three links modelled as masses in a chain, joined by springs and dampers; motors act on
the first and the last link only (the middle one is driven through the couplings). The
continuous model is discretised with ``control.c2d`` and turned into a pictl loop by
``pictl.LinearLoop.from_statespace`` (A -> T, B -> V). The sensors read all positions
and velocities with a little noise.

We ask: which linear feedback C (2 x 6) makes the sensor stream most predictive, when
the state power is penalised, K = PI - 0.05 Tr Sigma (Eq. 16, 28)? cvxpy gives the
certified global optimum; CasADi's multistart local optimum must agree with it.

Run:  python examples/underactuated_arm.py
"""

from __future__ import annotations

import control
import numpy as np

import pictl
import solvers


def arm_statespace(dt: float = 0.25) -> control.StateSpace:
    """Three unit masses in a chain with springs k and dampers b; forces on masses 1 and 3."""
    k, b = 1.0, 0.3
    K = k * np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])  # wall - m1 - m2 - m3
    Bd = b * np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-K, -Bd]])
    B = np.vstack([np.zeros((3, 2)), np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])])
    sys_c = control.ss(A, B, np.eye(6), np.zeros((6, 2)))
    return control.c2d(sys_c, dt, method="zoh")


def main() -> None:
    sysd = arm_statespace()
    loop = pictl.LinearLoop.from_statespace(sysd, sensor_noise=0.01 * np.eye(6))
    print(f"loop: n = {loop.n}, m = {loop.m}, dt = {sysd.dt}")
    C0 = np.zeros((loop.m, loop.n))
    a0 = pictl.analyze(loop, C0)
    print(f"open loop: PI = {a0.pi:.6f} nats, spectral radius = {a0.spectral_radius:.6f}")

    K = pictl.PI() - 0.05 * pictl.StatePower()
    print(f"objective: {K!r}; open-loop value = {K.value(loop, C0):.6f}")
    best = solvers.maximize(loop, K, backend="cvxpy")
    print(f"cvxpy: status = {best.status.value}, value = {best.value:.6f}, bound = {best.bound:.6f}")
    local = solvers.maximize(loop, K, backend="casadi", starts=4, seed=0)
    print(f"casadi: status = {local.status.value}, value = {local.value:.6f}")

    a = pictl.analyze(loop, best.C)
    print(f"optimal loop: PI = {a.pi:.6f} nats, Tr Sigma = {np.trace(a.Sigma):.6f}, "
          f"spectral radius = {a.spectral_radius:.6f}")
    print("optimal C (rows: motor on link 1, motor on link 3; columns: q1 q2 q3 v1 v2 v3) =")
    print(np.array2string(best.C, precision=3, suppress_small=True))
    print(f"gap casadi - cvxpy = {local.value - best.value:.2e}")


if __name__ == "__main__":
    main()
