"""Rule verdicts at design size: ``solvers.crosscheck`` of Eq. 29 and Eq. 27 on random under-actuated loops.

(a) For n = 20, 50, 100 with m = n/10 motors, ``|T|_2 = 0.8`` (the rules are defined near C = 0),
    eps = 0.001 (lam = 0.0002 for Eq. 29), the paired objectives, both backends: the time of one
    crosscheck with its split (iteration / backends / root finding / stability / confirmation), and
    the ratio of the whole check to the backends alone (measured inside the same call).
    Targets: n = 20 <= 5 s, n = 50 <= 20 s, n = 100 <= 60 s per crosscheck; every check gives a verdict
    other than "not converged".
(b) A loop whose Eq. 29 domain is empty (``pictl.random_loop(50, 5, seed=3)``): reported in under 1 s,
    against one certified solve of the paired objective on a loop where it is defined (ratio).
(c) ``crosscheck(..., time_limit=5)`` at n = 100 returns within 7 s and names what did not finish.

BLAS threading: single-threaded (``PICTL_BENCH_THREADS=1``, set before numpy is imported), as in the
other benchmarks; ``PICTL_BENCH_THREADS=inherit`` keeps the caller's settings.

Exits with status 1 if a target is missed. Run directly or through ``bench/run.py``.
"""

from __future__ import annotations

import os

_THREADS = os.environ.get("PICTL_BENCH_THREADS", "1")
if _THREADS != "inherit":
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _THREADS

import time  # noqa: E402

import numpy as np  # noqa: E402

import pictl  # noqa: E402
import solvers  # noqa: E402
from pictl import learning  # noqa: E402

TARGETS = {20: 5.0, 50: 20.0, 100: 60.0}
EMPTY_LIMIT_S = 1.0
SHORT_LIMIT, SHORT_TARGET = 5.0, 7.0


def design_loop(n: int, seed: int = 3) -> pictl.LinearLoop:
    """A random under-actuated loop with m = n/10 motors and |T|_2 = 0.8."""
    base = pictl.random_loop(n, max(1, n // 10), seed=seed)
    T = base.T * (0.8 / np.linalg.norm(base.T, 2))
    return pictl.LinearLoop(T, base.V, base.sensor_noise)


def main() -> int:
    missed = 0
    print("(a) crosscheck at design size (m = n/10, |T|_2 = 0.8, eps = 0.001, both backends)")
    for n, target in TARGETS.items():
        loop = design_loop(n)
        for rule in (learning.eq29(0.001, 0.0002), learning.eq27(0.001)):
            t0 = time.perf_counter()
            cc = solvers.crosscheck(loop, rule)
            wall = time.perf_counter() - t0
            tm = cc.timings
            split = " / ".join(f"{tm.get(k, 0.0):.2f}" for k in
                               ("iteration", "backends", "root finding", "stability", "confirmation"))
            ratio = wall / max(tm.get("backends", 0.0), 1e-9)
            ok = wall <= target and cc.conclusion != "not converged"
            missed += not ok
            print(f"  n = {n:3d} {rule.name}: {wall:6.2f} s (target {target:g} s) {'ok' if ok else 'MISSED'}; "
                  f"split iteration/backends/roots/stability/confirmation {split} s; "
                  f"{ratio:.2f}x the backends alone; verdict: {cc.conclusion} ({cc.stability})")
    print("(b) empty domain")
    t0 = time.perf_counter()
    cc = solvers.crosscheck(pictl.random_loop(50, 5, seed=3), learning.eq29(0.01, 0.002))
    empty = time.perf_counter() - t0
    loop = design_loop(50)
    t0 = time.perf_counter()
    solvers.maximize(loop, learning.eq29(0.001, 0.0002).paired_objective(loop), "cvxpy")
    solve = time.perf_counter() - t0
    ok = empty <= EMPTY_LIMIT_S and cc.conclusion == "rule undefined on this loop"
    missed += not ok
    print(f"  n = 50: {empty * 1e3:.1f} ms (target {EMPTY_LIMIT_S:g} s) {'ok' if ok else 'MISSED'}; "
          f"{empty / solve:.4f}x one certified solve at n = 50 ({solve:.2f} s)")
    print(f"(c) time_limit = {SHORT_LIMIT:g} s at n = 100")
    t0 = time.perf_counter()
    cc = solvers.crosscheck(design_loop(100), learning.eq29(0.001, 0.0002), time_limit=SHORT_LIMIT)
    wall = time.perf_counter() - t0
    ok = wall <= SHORT_TARGET
    missed += not ok
    print(f"  returned in {wall:.2f} s (target {SHORT_TARGET:g} s) {'ok' if ok else 'MISSED'}; "
          f"complete={cc.complete}; verdict: {cc.conclusion}; {cc.message.split('; time limit reached: ')[-1]}")
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
