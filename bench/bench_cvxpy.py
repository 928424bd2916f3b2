"""Benchmark of the cvxpy backend: certified global optimum of PI - lam * StatePower.

Baselines, measured in the same run: the naive cvxpy formulation of ``docs/math.md``
(original coordinates, ``W`` from an SVD of V, upper-triangle equalities, ``log_det``)
solved with Clarabel and with SCS, at n = 20 (m = 10) and n = 50 (m = 25).

Candidate: ``solvers.maximize(loop, K, "cvxpy")`` end to end on its default route, chosen by
size and printed: ``newton`` (barrier Newton on the lifted program, Gram completion of C, exact
re-evaluation, verification against the dual bound) or ``cspace+dual`` (L-BFGS-B over C and
the Lagrange dual certificate). Also shown, for
information: the backend's own cvxpy route (``method="conic"``, V-coordinates, Clarabel).

Targets (absolute, this machine): the backend's global solve under 1 s at n = 20, m = 10
and under 5 s at n = 50, m = 25, with status ``optimal``; every route agrees on the optimum
to 1e-5. Times are printed as ratios against the naive Clarabel time at the same n.

BLAS threading as in ``bench_core.py``: single-threaded by default
(``PICTL_BENCH_THREADS=1``, set before numpy is imported), ``inherit`` keeps the caller's.

Exits with status 1 if a target is missed. Run directly or through ``bench/run.py``.
"""

from __future__ import annotations

import os
import sys

_THREADS = os.environ.get("PICTL_BENCH_THREADS", "1")
if _THREADS != "inherit":
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _THREADS

import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

import pictl  # noqa: E402
import solvers  # noqa: E402

LAM = 0.1
CASES = ((20, 10, 1.0), (50, 25, 5.0))  # n, m, target seconds
AGREE = 1e-5


def random_loop(n: int, m: int, seed: int = 2012) -> pictl.LinearLoop:
    """A random under-actuated loop with anisotropic noise."""
    rng = np.random.default_rng(seed)
    T = 0.8 * rng.standard_normal((n, n)) / np.sqrt(n)
    V = rng.standard_normal((n, m))
    A = rng.standard_normal((n, n))
    D = A @ A.T / n + 0.5 * np.eye(n)
    return pictl.LinearLoop(T, V, D)


def naive(loop: pictl.LinearLoop, solver: str) -> tuple[float, float]:
    """(seconds, optimum) of the naive cvxpy program, compile + solve."""
    import cvxpy as cp

    T, V, D = loop.T, loop.V, loop.noise_covariance
    n, m = V.shape
    U = np.linalg.svd(V)[0]
    W = U[:, m:].T
    t0 = time.perf_counter()
    S = cp.Variable((n, n), symmetric=True)
    E = W @ (S - D - T @ S @ T.T) @ W.T
    cons = [S - D >> 0, cp.diag(E) == 0, cp.upper_tri(E) == 0]
    obj = 0.5 * cp.log_det(S) - 0.5 * float(np.linalg.slogdet(D)[1]) - LAM * cp.trace(S)
    prob = cp.Problem(cp.Maximize(obj), cons)
    prob.solve(solver=solver)
    return time.perf_counter() - t0, float(prob.value)


def median_time(f: Callable[[], solvers.Result], repeats: int) -> tuple[float, solvers.Result]:
    """Median wall time of ``f`` and its last result."""
    times = []
    res = f()  # warm-up (imports, thread pools)
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), res


def main() -> int:
    failed: list[str] = []
    obj = pictl.PI() - LAM * pictl.StatePower()
    print(f"cvxpy: global optimum of PI() - {LAM:g} * StatePower(), random loops; BLAS threads: {_THREADS}", flush=True)
    for n, m, target in CASES:
        loop = random_loop(n, m)
        t_cl, v_cl = naive(loop, "CLARABEL")
        t_scs, v_scs = naive(loop, "SCS")
        def default(lp: pictl.LinearLoop = loop) -> solvers.Result:
            return solvers.maximize(lp, obj, "cvxpy")

        t_bk, res = median_time(default, repeats=3)
        t0 = time.perf_counter()
        res_c = solvers.maximize(loop, obj, "cvxpy", method="conic")  # one solve: slow at n = 50
        t_conic = time.perf_counter() - t0
        ok_time = t_bk < target
        ok_status = res.status is solvers.Status.OPTIMAL and res.value is not None and res.bound is not None
        value = res.value if res.value is not None else np.nan
        bound = res.bound if res.bound is not None else np.nan
        conic = res_c.value if res_c.value is not None else np.nan
        spread = max(abs(v - value) for v in (v_cl, v_scs, conic))
        ok_agree = bool(spread < AGREE and abs(bound - value) < AGREE)
        print(f"cvxpy: n = {n}, m = {m}:", flush=True)
        print(f"cvxpy:   baseline naive cvxpy + Clarabel: {t_cl:.3f} s (1.00x), optimum {v_cl:.8f}", flush=True)
        print(f"cvxpy:   naive cvxpy + SCS:               {t_scs:.3f} s ({t_scs / t_cl:.3f}x), optimum {v_scs:.8f}",
              flush=True)
        print(f"cvxpy:   backend method='conic' (Clarabel): {t_conic:.3f} s ({t_conic / t_cl:.3f}x), status "
              f"{res_c.status.value}, value {res_c.value}", flush=True)
        print(f"cvxpy:   backend default (route {res.route}): {t_bk:.3f} s "
              f"({t_bk / t_cl:.4f}x of Clarabel, {t_bk / t_scs:.3f}x of SCS), status {res.status.value}, "
              f"value {value:.8f}, bound {bound:.8f}, {res.iterations} iterations "
              f"(target < {target:g} s) [{'ok' if ok_time and ok_status else 'MISSED'}]", flush=True)
        print(f"cvxpy:   largest disagreement between the routes {spread:.1e} (target < {AGREE:g}) "
              f"[{'ok' if ok_agree else 'MISSED'}]", flush=True)
        if not (ok_time and ok_status):
            failed.append(f"time/status at n = {n}")
        if not ok_agree:
            failed.append(f"agreement at n = {n}")
    if failed:
        print(f"cvxpy: MISSED: {', '.join(failed)}", flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
