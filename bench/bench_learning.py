"""Learning benchmark of pictl: the self-referential loop at ensemble scale, rule costs, PI estimation.

Every speed-up is a ratio against a baseline measured in the same run (absolute times
drift on shared machines); rates are medians of several repeats, per-step costs minima (load only adds time).

(a) ``pictl.learning.simulate`` with rule Eq. 30 and the RLS world model, n = m = 2,
    K = 1000 robots, 2000 steps recorded every 100 steps, against a plain per-step
    Python loop over single robots doing the same work (noise, loop step, rank-one
    RLS update, Eq. 30, stability check; no records).
    Targets: >= 2e6 robot-steps per second, and >= 50x the plain loop.
(b) Per-step cost of one robot's ``rule.update`` for Eq. 30/31 (no inverse) and
    Eq. 27/29 (solves with I - R R^T) at n = 10, 50, 200 (V = I, m = n), with the
    log-log exponent fitted over the three sizes (raw) and the marginal exponent
    from n = 50 to 200 after subtracting the fixed per-call cost measured at n = 2
    (numpy dispatch, which flattens the small-n end of the raw fit). Targets: the marginal exponent over
n = 50 -> 200 is <= 2.4 for
    Eq. 30/31 (quadratic) and >= 2.3 for Eq. 27/29 (cubic; LAPACK is not yet fully
    in its n^3 regime at n = 200), and Eq. 29 costs >= 10x Eq. 30 at n = 200.
(c) ``pictl.learning.estimate_pi`` on 10^6 samples of n = 10. Target: under 1 s.

BLAS threading: single-threaded by default (``PICTL_BENCH_THREADS=1``, set before
numpy is imported), as in ``bench_core.py``; ``PICTL_BENCH_THREADS=inherit`` keeps
the caller's settings.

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
from pictl import learning as L  # noqa: E402

K_ROBOTS = 1000
SIM_STEPS = 2000
EPS_SIM = 2e-5  # small enough that Eq. 30 (which has no maximum) stays stable for the run
RECORD_EVERY = 100  # 21 records (PI, model error and RLS condition number of every robot)
RATE_TARGET = 2e6
SPEEDUP_TARGET = 50.0
BASE_ROBOTS, BASE_STEPS = 10, 400
SIZES = (10, 50, 200)
EXP_QUADRATIC_MAX = 2.4
EXP_CUBIC_MIN = 2.3
COST_RATIO_MIN = 10.0
EST_N, EST_DIM, EST_LIMIT_S = 10**6, 10, 1.0


def world() -> pictl.LinearLoop:
    """n = m = 2: T = 0.5 U(0.7), V = I, sensor and motor noise 0.5 I."""
    return pictl.LinearLoop(0.5 * pictl.rotation(0.7), np.eye(2), 0.5 * np.eye(2), 0.5 * np.eye(2))


def ensemble_rate(loop: pictl.LinearLoop, repeats: int = 3) -> tuple[float, bool]:
    """Median robot-steps per second of the vectorised simulation, and whether every run completed."""
    rates, ok = [], True
    for r in range(repeats):
        t0 = time.perf_counter()
        tr = L.simulate(
            loop, L.eq30(EPS_SIM), np.zeros((2, 2)), SIM_STEPS, ensemble=K_ROBOTS, seed=r, model="rls",
            warmup=0, record_every=RECORD_EVERY, progress=False,
        )
        rates.append(K_ROBOTS * tr.steps_done / (time.perf_counter() - t0))
        ok = ok and tr.ok
    return statistics.median(rates), ok


def plain_loop_rate(loop: pictl.LinearLoop, repeats: int = 3) -> float:
    """Robot-steps per second of a straightforward per-robot, per-step Python loop (same algorithm)."""
    T, V = loop.T, loop.V
    Lr = np.linalg.cholesky(np.asarray(loop.sensor_noise))
    Lk = np.linalg.cholesky(np.asarray(loop.motor_noise))
    f, delta = 0.999, 100.0
    rates = []
    for r in range(repeats):
        rng = np.random.default_rng(r)
        t0 = time.perf_counter()
        for _ in range(BASE_ROBOTS):
            s = rng.standard_normal(2)
            C = np.zeros((2, 2))
            theta = np.zeros((2, 4))
            P = delta * np.eye(4)
            for _ in range(BASE_STEPS):
                a = C @ s + Lk @ rng.standard_normal(2)
                s1 = T @ s + V @ a + Lr @ rng.standard_normal(2)
                phi = np.concatenate((s, a))
                Pphi = P @ phi
                g = Pphi / (f + phi @ Pphi)
                e = s1 - theta @ phi
                theta = theta + np.outer(e, g)
                P = (P - np.outer(g, Pphi)) / f
                Th, Vh = theta[:, :2], theta[:, 2:]
                u = Vh.T @ s
                C = C + EPS_SIM * np.outer(u, s @ Th + u @ C)
                R = T + V @ C  # Jury test for 2 x 2, as in the vectorised run
                det = R[0, 0] * R[1, 1] - R[0, 1] * R[1, 0]
                if not (abs(det) < 1.0 and abs(R[0, 0] + R[1, 1]) < 1.0 + det):
                    raise RuntimeError("baseline diverged")
                s = s1
        rates.append(BASE_ROBOTS * BASE_STEPS / (time.perf_counter() - t0))
    return statistics.median(rates)


def per_call(f: Callable[[], object], number: int) -> float:
    """Seconds per call of ``f`` over ``number`` calls (after one warm-up call)."""
    f()
    t0 = time.perf_counter()
    for _ in range(number):
        f()
    return (time.perf_counter() - t0) / number


def rule_costs() -> dict[str, dict[int, float]]:
    """Minimum seconds per single-robot ``update`` for each rule and size (n = 2 is the overhead probe)."""
    rules: dict[str, L.Rule] = {
        "eq30": L.eq30(1e-3),
        "eq31": L.eq31(1e-3),
        "eq27": L.eq27(1e-3),
        "eq29": L.eq29(1e-3, 1e-4),
    }
    out: dict[str, dict[int, float]] = {k: {} for k in rules}
    for n in (2,) + SIZES:
        rng = np.random.default_rng(n)
        T = rng.standard_normal((n, n))
        T *= 0.5 / np.linalg.norm(T, 2)
        loop = pictl.LinearLoop(T, np.eye(n), np.eye(n))
        state = L.RuleState(0.01 * rng.standard_normal((n, n)))
        obs = L.Observation.from_loop(loop, rng.standard_normal(n))
        for name, rule in rules.items():
            number = 400 if name in ("eq30", "eq31") else max(20, 40000 // (n * n))
            # minimum over repeats (timeit's convention): load on a shared machine only adds time
            out[name][n] = min(per_call(lambda r=rule, s=state, o=obs: r.update(s, o), number) for _ in range(5))
    return out


def exponent(ns: tuple[int, ...], ts: list[float]) -> float:
    """Least-squares slope of log t against log n."""
    return float(np.polyfit(np.log(np.asarray(ns, float)), np.log(np.asarray(ts)), 1)[0])


def main() -> int:
    failed = False

    def verdict(ok: bool) -> str:
        nonlocal failed
        failed = failed or not ok
        return "ok" if ok else "MISSED"

    loop = world()
    rate, completed = ensemble_rate(loop)
    base = plain_loop_rate(loop)
    print(f"(a) simulate, Eq. 30 + RLS, n = 2, K = {K_ROBOTS}, {SIM_STEPS} steps (median of 3)")
    print(
        f"    ensemble        : {rate:12.4g} robot-steps/s   target >= {RATE_TARGET:.0e}  "
        f"{verdict(rate >= RATE_TARGET and completed)}"
    )
    print(f"    plain loop      : {base:12.4g} robot-steps/s   ({BASE_ROBOTS} robots x {BASE_STEPS} steps)")
    print(
        f"    speed-up        : {rate / base:12.1f} x              target >= {SPEEDUP_TARGET:g}x  "
        f"{verdict(rate / base >= SPEEDUP_TARGET)}"
    )

    costs = rule_costs()
    print("(b) per-step cost of one robot's update [microseconds]; n = 2 is the per-call overhead")
    print(
        "    rule     "
        + "".join(f"{'n=' + str(n):>10}" for n in (2,) + SIZES)
        + "   exp(raw, 10-200)  exp(marginal, 50-200)"
    )
    marg: dict[str, float] = {}
    for name, c in costs.items():
        raw = [c[n] for n in SIZES]
        over = c[2]
        net = [max(c[n] - over, 1e-9) for n in SIZES[1:]]
        e_raw = exponent(SIZES, raw)
        e_top = float(np.log(net[1] / net[0]) / np.log(SIZES[2] / SIZES[1]))
        marg[name] = e_top
        cells = "".join(f"{c[n] * 1e6:10.1f}" for n in (2,) + SIZES)
        print(f"    {name:8} {cells}   {e_raw:16.2f}  {e_top:21.2f}")
    ok_quad = max(marg["eq30"], marg["eq31"]) <= EXP_QUADRATIC_MAX
    ok_cub = min(marg["eq27"], marg["eq29"]) >= EXP_CUBIC_MIN
    ratio200 = costs["eq29"][200] / costs["eq30"][200]
    print(f"    Eq. 30/31 marginal exponent (50-200) <= {EXP_QUADRATIC_MAX}: {verdict(ok_quad)}")
    print(f"    Eq. 27/29 marginal exponent (50-200) >= {EXP_CUBIC_MIN}: {verdict(ok_cub)}")
    print(
        f"    Eq. 29 / Eq. 30 cost at n = 200 : {ratio200:8.1f} x   target >= {COST_RATIO_MIN:g}x  "
        f"{verdict(ratio200 >= COST_RATIO_MIN)}"
    )

    S = np.random.default_rng(0).standard_normal((EST_N, EST_DIM))
    L.estimate_pi(S[:1000])
    t_est = statistics.median(per_call(lambda: L.estimate_pi(S), 1) for _ in range(3))
    t_small = statistics.median(per_call(lambda: L.estimate_pi(S[: EST_N // 10]), 3) for _ in range(3))
    print(
        f"(c) estimate_pi, N = {EST_N:.0e}, n = {EST_DIM}: {t_est:.3f} s   target < {EST_LIMIT_S:g} s  "
        f"{verdict(t_est < EST_LIMIT_S)}"
    )
    print(f"    N = {EST_N // 10:.0e}: {t_small:.4f} s (time ratio for 10x the samples: {t_est / t_small:.1f})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
