"""Verify a learning rule's fixed point
====================================

Verify a learning rule's fixed point: is it really an optimum of the PI?

The paper's rules (Eq. 27, 29, 30) are gradients of Eq. 20, which is exact only when the
closed loop R is normal. This script runs rule Eq. 29 to its fixed point in two loops,
judges that point against the rule's paired exact objective
K = PI - lam/(2 eps sigma^2) Tr Sigma (gradient, Hessian), and compares it with the
optimum found by the solvers:

- full actuation (V = I): the fixed point is the optimum, with PI = (n/2) ln(eps/lam);
- under-actuated (n = 3, m = 1): the rule converges, but NOT to a stationary point of K.

It then lists every stationary point of the rule found directly (pictl.learning.stationary_points),
with its stability under the rule: where the rule could settle, whether its iteration gets there.

Run:  python examples/verify_fixed_point.py
"""

from __future__ import annotations

import numpy as np

import pictl
import solvers
from pictl import learning


def verify(name: str, loop: pictl.LinearLoop, rule: learning.Rule) -> None:
    K = rule.paired_objective(loop)
    fp = learning.find_fixed_point(rule, loop, np.zeros((loop.m, loop.n)))
    best = solvers.maximize(loop, K, "auto")
    v = learning.judge(loop, K, fp.C, optimum_value=best.value, optimum_sigma=best.Sigma)
    print(f"== {name}: {rule!r}, K = {K!r}")
    print(f"fixed point: {fp.reason} after {fp.steps} steps")
    print(f"K at fixed point = {v.value:.6f}, PI = {v.pi:.6f} nats")
    print(f"optimum ({best.backend}, {best.status.value}) = {best.value:.6f}")
    print(f"gradient norm = {v.gradient_norm:.3e}, stationary = {v.stationary}, kind = {v.kind}, "
          f"R normal = {v.normal}")
    print(f"gap = {v.gap:.3e}")
    sp = learning.stationary_points(rule, loop)
    print(f"stationary points of the rule: {sp.message}")
    for k, p in enumerate(sp):
        print(f"  {k}: {p.summary()}")


def main() -> None:
    rule = learning.eq29(eps=0.01, lam=0.002)
    full = pictl.LinearLoop(np.array([[0.2, -0.1], [0.1, 0.2]]), np.eye(2), np.eye(2))
    verify("full actuation", full, rule)
    print(f"predicted PI (n/2) ln(eps/lam) = {pictl.cases.isotropic_fixed_point_pi(2, 0.01, 0.002):.6f}")
    verify("under-actuated", pictl.paper.under_actuated_loop(), rule)


if __name__ == "__main__":
    main()
