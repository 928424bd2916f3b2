"""CasADi + IPOPT backend benchmark: first solves, re-solves, and scipy BFGS as the baseline.

Problem: a random under-actuated loop (n sensors, m = n / 2 motors, D = I) and the
objective ``PI - 0.1 * StatePower`` (Eq. 16, 28), one IPOPT start (``starts=1``, the same
seeded start everywhere), so that every time is one local solve.

(a) First solve at n = 10 and n = 20 with an empty model cache (build + solve).
    Targets: under 1 s and under 3 s.
(b) Re-solve at n = 20 with new T, V, D (the model perturbed by 1 %, cache hit), cold
    (a random start) and warm (``initial=[previous optimum], warm=True``, the use case of
    re-solving after a model update). Target: the re-solve at least 5x faster than the first solve;
    checked on the warm re-solve, the cold ratio is printed next to it. The build share of
    the first solve is printed too: when the build is cheap, a cold re-solve cannot be 5x
    faster than a first solve, whatever the cache does.
(c) ``scipy.optimize.minimize(method="BFGS")`` with finite-difference gradients on the same
    objective (pictl's exact value) at n = 10, from the same start: speed ratio and the
    values reached (for information; no target).

Times are medians of a few repeats, baselines measured in the same run. BLAS runs
single-threaded (``PICTL_BENCH_THREADS=1`` by default, set before numpy is imported; see
``bench_core.py``). Exits with status 1 if a target is missed. Run directly or through
``bench/run.py``.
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
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import scipy.optimize as sopt  # noqa: E402

import pictl  # noqa: E402
import solvers  # noqa: E402
from solvers import casadi as casadi_backend  # noqa: E402
from solvers.casadi.problem import base_gain, make_controller, random_start, start_radius  # noqa: E402

LAM = 0.1
SEED = 7
REPEATS = 3
FIRST_LIMITS = {10: 1.0, 20: 3.0}
RESOLVE_RATIO = 5.0


def make_loop(n: int, seed: int) -> pictl.LinearLoop:
    """A stable random world ``T`` (spectral radius ~ 0.3), ``V`` Gaussian, ``D = I``."""
    rng = np.random.default_rng(seed)
    m = n // 2
    return pictl.LinearLoop(0.3 * rng.standard_normal((n, n)) / np.sqrt(n), rng.standard_normal((n, m)), np.eye(n))


def perturbed(loop: pictl.LinearLoop, seed: int, eps: float = 0.01) -> pictl.LinearLoop:
    """The loop with T, V and D changed by about ``eps`` (relative)."""
    rng = np.random.default_rng(seed)
    n, m = loop.n, loop.m
    A = rng.standard_normal((n, n))
    T = loop.T + eps * float(np.linalg.norm(loop.T, 2)) * rng.standard_normal((n, n)) / np.sqrt(n)
    V = loop.V + eps * float(np.linalg.norm(loop.V, 2)) * rng.standard_normal((n, m)) / np.sqrt(n)
    return pictl.LinearLoop(T, V, loop.sensor_noise + eps * A @ A.T / n)


def timed(f: Callable[[], solvers.Result]) -> tuple[float, solvers.Result]:
    t0 = time.perf_counter()
    r = f()
    return time.perf_counter() - t0, r


def median_time(f: Callable[[], solvers.Result], repeats: int = REPEATS) -> tuple[float, solvers.Result]:
    out = [timed(f) for _ in range(repeats)]
    return statistics.median(t for t, _ in out), out[-1][1]


def solve(loop: pictl.LinearLoop, **kw: Any) -> solvers.Result:
    r = solvers.maximize(loop, pictl.PI() - LAM * pictl.StatePower(), "casadi", starts=1, seed=SEED, **kw)
    if not r.ok:
        raise SystemExit(f"bench problem not solved: {r}")
    return r


def cold_first(loop: pictl.LinearLoop) -> solvers.Result:
    casadi_backend.clear_cache()
    return solve(loop)


def scipy_bfgs(loop: pictl.LinearLoop, C0: np.ndarray) -> tuple[float, float, int]:
    """(seconds, value reached, function evaluations) of BFGS with finite differences."""
    K = pictl.PI() - LAM * pictl.StatePower()
    m, n = loop.m, loop.n

    def f(c: np.ndarray) -> float:
        try:
            return -K.value(loop, c.reshape(m, n))
        except pictl.UnstableLoopError:
            return 1e10  # outside the stable region: a wall for the line search

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sopt.minimize(f, C0.ravel(), method="BFGS", options={"gtol": 1e-6, "maxiter": 5000})
    return time.perf_counter() - t0, float(-res.fun), int(res.nfev)


def main() -> int:
    failed = 0
    lines: list[str] = []

    def report(ok: bool | None, text: str) -> None:
        nonlocal failed
        tag = "info" if ok is None else ("ok  " if ok else "MISS")
        failed += ok is False
        lines.append(f"[{tag}] {text}")
        print(lines[-1], flush=True)

    # (a) first solves -----------------------------------------------------------------------------
    first: dict[int, tuple[float, solvers.Result]] = {}
    for n, limit in FIRST_LIMITS.items():
        loop = make_loop(n, SEED)
        t, r = median_time(lambda: cold_first(loop))  # noqa: B023 - called right here
        first[n] = (t, r)
        build = float(r.stats.get("build_time", 0.0))
        report(
            t < limit,
            f"first solve n={n}, m={n // 2} (empty cache, 1 start): {t:.3f} s (target < {limit:g} s); "
            f"model build {build * 1e3:.1f} ms, {r.iterations} IPOPT iterations, value {r.value:.8f}",
        )

    # (b) re-solves at n = 20 --------------------------------------------------------------------------
    n = 20
    t_first, r_first = first[n]
    casadi_backend.clear_cache()
    solve(make_loop(n, SEED))  # cache warm again, as after a first solve
    info0 = casadi_backend.cache_info()
    loop2 = perturbed(make_loop(n, SEED), SEED + 1)
    t_cold, r_cold = median_time(lambda: solve(loop2))
    t_warm, r_warm = median_time(lambda: solve(loop2, initial=[r_first.C], warm=True))
    info1 = casadi_backend.cache_info()
    hits = int(info1["hits"] - info0["hits"])
    builds = int(info1["misses"] - info0["misses"])  # 1: the warm-mode solver, built on first use
    build = float(r_first.stats.get("build_time", 0.0))
    report(
        None,
        f"re-solve n={n} with new T, V, D, cold start: {t_cold:.3f} s, first/re-solve = {t_first / t_cold:.2f}x "
        f"({r_cold.iterations} iterations); the model build is {build * 1e3:.1f} ms = "
        f"{100 * build / t_first:.1f} % of the first solve, so no cold re-solve can be 5x faster",
    )
    report(
        t_first / t_warm >= RESOLVE_RATIO and builds <= 1,
        f"re-solve n={n} with new T, V, D, warm start (initial = previous optimum): {t_warm:.3f} s, "
        f"first/re-solve = {t_first / t_warm:.2f}x (target >= {RESOLVE_RATIO:g}x), {r_warm.iterations} iterations, "
        f"{hits} cache hits and {builds} build (the warm-mode solver, once) in {2 * REPEATS} re-solves; "
        f"values cold {r_cold.value:.8f} / warm {r_warm.value:.8f}",
    )

    # (c) scipy BFGS baseline at n = 10 --------------------------------------------------------------
    n = 10
    loop = make_loop(n, SEED)
    solve(loop)  # cached model: time the solve itself
    t_cas, r_cas = median_time(lambda: solve(loop))
    C0 = _start_of(loop)
    t_sp, v_sp, nfev = scipy_bfgs(loop, C0)
    report(
        None,
        f"scipy BFGS (finite differences) n={n}, m={n // 2}: {t_sp:.3f} s, {nfev} evaluations, value {v_sp:.8f}; "
        f"casadi {t_cas:.3f} s, value {r_cas.value:.8f}: casadi {t_sp / t_cas:.1f}x faster, "
        f"value difference casadi - scipy = {float(r_cas.value or np.nan) - v_sp:.2e}",
    )
    # information: default multistart cost
    loop20 = make_loop(20, SEED)
    t_ms, r_ms = timed(lambda: solvers.maximize(loop20, pictl.PI() - LAM * pictl.StatePower(), "casadi", seed=SEED))
    report(
        None,
        f"default multistart n=20 (starts={casadi_backend.CasadiOptions().starts}): {t_ms:.2f} s, "
        f"{r_ms.stats['total_iterations']} iterations, value {r_ms.value:.8f}",
    )
    return 1 if failed else 0


def _start_of(loop: pictl.LinearLoop) -> np.ndarray:
    """The controller of the backend's first random start for ``SEED`` (the same start for BFGS)."""
    ctrl = make_controller(loop, None)
    if isinstance(ctrl, str):  # pragma: no cover - full C is always supported
        raise SystemExit(ctrl)
    lb = np.full(ctrl.n_theta, -np.inf)
    rho_max = start_radius(loop)
    x = random_start(ctrl, loop, lb, -lb, np.random.default_rng(SEED), base_gain(loop, rho_max), aim=True,
                     rho_max=rho_max)
    if x is None:  # pragma: no cover
        raise SystemExit("no start")
    return ctrl.matrix(x)


if __name__ == "__main__":
    sys.exit(main())
