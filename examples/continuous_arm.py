"""A continuous-time arm: PI-optimal control beside LQR
====================================================

A continuous-time arm from python-control: PI-optimal control beside LQR, and the trade-off curve.

Two links modelled as unit masses in a chain (wall - spring - m1 - spring - m2), with dampers;
one motor pushes the first link only, so the second is driven through the coupling. The model
is a continuous-time ``control.ss`` with white process noise of intensity Q on the velocities
(``ds = (A s + B a) dt + dW``); ``pictl.LinearLoop.from_continuous_statespace`` samples it exactly
(zero-order hold, Van Loan's noise integral) at dt = 0.1 s.

The questions a control engineer asks:

1. What does the LQR gain (Q = I, R = I) give in PI (Eq. 16), state power Tr Sigma and motor power?
2. With the same state power as the LQR, how much more predictive can the sensor stream be?
   (the certified maximum of PI s.t. Tr Sigma <= Tr Sigma_LQR)
3. The whole curve: max PI against the state-power budget, with the LQR point marked.

Run:  python examples/continuous_arm.py [OUTDIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import control
import numpy as np

import pictl
import solvers


def arm() -> control.StateSpace:
    """Continuous-time two-link chain: state (q1, q2, v1, v2), force on link 1."""
    k, b = 1.0, 0.2
    K = k * np.array([[2.0, -1.0], [-1.0, 1.0]])
    Bd = b * np.array([[2.0, -1.0], [-1.0, 1.0]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, -Bd]])
    B = np.array([[0.0], [0.0], [1.0], [0.0]])
    return control.ss(A, B, np.eye(4), np.zeros((4, 1)))


def main(out: Path | None) -> None:
    Q = np.diag([0.01, 0.01, 0.05, 0.05])  # noise intensity, larger on the velocities (forces)
    loop = pictl.LinearLoop.from_continuous_statespace(arm(), Q, dt=0.1, motor_noise=[[1e-3]])
    print(f"loop: n = {loop.n}, m = {loop.m}, dt = {loop.dt}")

    C_lqr = pictl.lqr_controller(loop)  # Q = I, R = I; C = -K of control.dlqr
    a = pictl.analyze(loop, C_lqr)
    sp, mp = pictl.StatePower().value(loop, C_lqr), pictl.MotorPower().value(loop, C_lqr)
    print(f"LQR: PI = {a.pi:.6f} nats ({a.pi_rate:.6f} nats/s), Tr Sigma = {sp:.6f}, motor power = {mp:.6f}")

    best = solvers.maximize(loop, pictl.PI(), constraints=[pictl.StatePower() <= sp])
    b = pictl.analyze(loop, best.C)
    print(f"PI-optimal at the same Tr Sigma: status = {best.status.value}, PI = {b.pi:.6f} nats "
          f"({b.pi_rate:.6f} nats/s), bound = {best.bound:.6f}, "
          f"motor power = {pictl.MotorPower().value(loop, best.C):.6f}")
    sys_cl = loop.closed_loop_statespace(best.C)  # back to python-control
    print(f"closed loop as a StateSpace: H2 norm^2 = {control.norm(sys_cl, 2) ** 2:.6f}, "
          f"slowest pole |z| = {max(abs(control.poles(sys_cl))):.6f}")

    curve = solvers.tradeoff(loop, pictl.StatePower(), levels=6)
    print(f"trade-off: {len(curve.points)} budgets from {curve.levels[0]:.6f} to {curve.levels[-1]:.6f}, "
          f"certified = {int(curve.certified.sum())}, PI from {curve.values[0]:.6f} to {curve.values[-1]:.6f}")
    if out is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out.mkdir(parents=True, exist_ok=True)
        ax = curve.plot(controllers={"LQR (Q = I, R = I)": C_lqr})
        ax.set_title("two-link arm, dt = 0.1 s: max PI vs state power", fontsize=10)
        ax.figure.tight_layout()
        ax.figure.savefig(out / "continuous_arm.png", dpi=110)
        plt.close(ax.figure)
        print(f"wrote {out / 'continuous_arm.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
