"""Core benchmark of pictl: batched 2 x 2 PI and value + gradient of a penalised PI.

Every number is a ratio against a baseline measured in the same run (absolute times
drift on shared machines); baseline and candidate are timed interleaved, and the
median of several repeats is reported.

(a) ``pictl.predictive_information(R_stack, D)`` on 10^6 2 x 2 loops, against a
    Python loop over ``scipy.linalg.solve_discrete_lyapunov`` on a subsample.
    Targets: under 2 s, and at least 1000x faster per point. The same for ``tau = 2``
    (closed form of Eq. 34/36): under 2 s and at least 1000x (aim 2000x, as for tau = 1).
(b) ``(pictl.PI() - lam * pictl.StatePower()).value_and_gradient(loop, C)`` at
    n = 10, 50, 200, 500, against ONE ``scipy.linalg.solve_discrete_lyapunov(R, D)``
    at the same n. Target: ratio <= 1.0 at n = 200 (issue 20; 1.5 before).

BLAS threading: both sides of every ratio run with the same BLAS, single-threaded by
default (``PICTL_BENCH_THREADS=1``, set before numpy is imported). On this shared
2-core machine a multi-threaded OpenBLAS call waits for a worker that another process
has descheduled, which adds milliseconds per call at random and swamps the algorithmic
comparison. ``PICTL_BENCH_THREADS=inherit`` keeps the caller's settings; the n = 200
ratio under the inherited settings is printed as well, for information.

Exits with status 1 if a target is missed. Run directly or through ``bench/run.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys

_INHERITED_ENV = dict(os.environ)
_THREADS = os.environ.get("PICTL_BENCH_THREADS", "1")
if _THREADS != "inherit":
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _THREADS

import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402

import pictl  # noqa: E402

N_BATCH = 10**6
N_SUBSAMPLE = 2000
BATCH_LIMIT_S = 2.0
SPEEDUP_TARGET = 1000.0
TAU2_AIM = 2000.0
SIZES = (10, 50, 200, 500)
RATIO_TARGET_N = 200
RATIO_TARGET = 1.0  # issue 20 (1.5 before it)
LAM = 0.1


def per_call(f: Callable[[], object], number: int) -> float:
    """Seconds per call of ``f``, timed over ``number`` consecutive calls."""
    t0 = time.perf_counter()
    for _ in range(number):
        f()
    return (time.perf_counter() - t0) / number


def interleaved(
    base: Callable[[], object], cand: Callable[[], object], repeats: int, number: int = 1
) -> tuple[float, float]:
    """Median seconds per call of ``base`` and ``cand``, timed alternately."""
    base()
    cand()  # warm up (LAPACK workspace queries, thread pools, caches)
    tb: list[float] = []
    tc: list[float] = []
    for _ in range(repeats):
        tb.append(per_call(base, number))
        tc.append(per_call(cand, number))
    return statistics.median(tb), statistics.median(tc)


def batch_case() -> tuple[float, float, float, float, float, float]:
    """Batch seconds, scipy seconds per point, max |error| on the subsample; then the same for tau = 2."""
    rng = np.random.default_rng(2012)
    c = rng.uniform(0.0, 0.95, N_BATCH)
    phi = rng.uniform(-np.pi, np.pi, N_BATCH)
    shear = rng.uniform(-0.5, 0.5, N_BATCH)
    R = c[:, None, None] * pictl.rotation(phi)
    R[:, 0, 1] += shear * (1.0 - c)  # non-normal loops too (all still stable, checked below)
    R = np.ascontiguousarray(R)
    D = np.array([[0.7, 0.2], [0.2, 1.3]])
    if not bool(np.all(pictl.spectral_radius(R) < 1.0)):
        raise RuntimeError("benchmark set-up produced an unstable loop")
    sub = rng.choice(N_BATCH, N_SUBSAMPLE, replace=False)
    Rsub = [R[k] for k in sub]

    def scipy_loop() -> None:
        for Rk in Rsub:
            sla.solve_discrete_lyapunov(Rk, D)

    def batch() -> None:
        pictl.predictive_information(R, D)

    def batch2() -> None:
        pictl.predictive_information(R, D, 2)

    t_loop, t_batch = interleaved(scipy_loop, batch, repeats=5)
    t_loop2, t_batch2 = interleaved(scipy_loop, batch2, repeats=5)
    out = np.asarray(pictl.predictive_information(R, D))
    out2 = np.asarray(pictl.predictive_information(R, D, 2))
    ref, ref2 = [], []
    for Rk in Rsub:
        Sig = sla.solve_discrete_lyapunov(Rk, D)
        ld = np.linalg.slogdet(Sig)[1]
        ref.append(0.5 * (ld - np.linalg.slogdet(D)[1]))
        ref2.append(0.5 * (ld - np.linalg.slogdet(D + Rk @ D @ Rk.T)[1]))  # Eq. 34 with tau = 2
    err = float(np.max(np.abs(out[sub] - np.array(ref))))
    err2 = float(np.max(np.abs(out2[sub] - np.array(ref2))))
    return t_batch, t_loop / N_SUBSAMPLE, err, t_batch2, t_loop2 / N_SUBSAMPLE, err2


def make_loop(n: int) -> tuple[pictl.LinearLoop, np.ndarray]:
    rng = np.random.default_rng(n)
    T = rng.standard_normal((n, n))
    T *= 0.9 / np.max(np.abs(np.linalg.eigvals(T)))
    m = max(1, n // 2)
    V = rng.standard_normal((n, m)) / np.sqrt(n)
    A = rng.standard_normal((n, n))
    Sr = A @ A.T / n + 0.1 * np.eye(n)
    loop = pictl.LinearLoop(T, V, Sr, 0.1 * np.eye(m))
    C = 0.05 * rng.standard_normal((m, n)) / np.sqrt(n)
    return loop, C


def gradient_case(n: int) -> tuple[float, float]:
    """(seconds of one scipy solve, seconds of one value_and_gradient) at size n."""
    loop, C = make_loop(n)
    R = loop.closed_loop(C)
    D = np.array(loop.noise_covariance)
    objective = pictl.PI() - LAM * pictl.StatePower()
    number = {10: 200, 50: 20}.get(n, 1)
    repeats = {10: 9, 50: 9, 200: 11, 500: 5}.get(n, 5)
    return interleaved(
        lambda: sla.solve_discrete_lyapunov(R, D),
        lambda: objective.value_and_gradient(loop, C),
        repeats=repeats,
        number=number,
    )


def inherited_threading_line(n: int) -> str:
    """The n-ratio measured in a subprocess with the caller's BLAS threading (informational)."""
    env = dict(_INHERITED_ENV, PICTL_BENCH_THREADS="inherit")
    try:
        out = subprocess.run(
            [sys.executable, __file__, "--ratio", str(n)],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return "timed out"
    return out.stdout.strip() or f"failed: {out.stderr.strip()[-200:]}"


def ratio_line(n: int) -> tuple[str, float]:
    t_base, t_obj = gradient_case(n)
    ratio = t_obj / t_base
    return f"ratio {ratio:.2f} ({1e3 * t_obj:.3f} ms vs {1e3 * t_base:.3f} ms)", ratio


def main(argv: list[str]) -> int:
    if argv[:1] == ["--ratio"]:  # child process of inherited_threading_line
        print(ratio_line(int(argv[1]))[0], flush=True)
        return 0
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default") if _THREADS == "inherit" else _THREADS
    env = {k: v for k, v in _INHERITED_ENV.items() if "THREAD" in k or k.startswith("OPENBLAS")}
    print(
        f"core: numpy {np.__version__}, scipy {scipy.__version__}, {os.cpu_count()} cores, "
        f"BLAS threads for both sides: {threads}" + (f"; caller's environment {env}" if env else ""),
        flush=True,
    )
    failed: list[str] = []

    t_batch, t_point, err, t_batch2, t_point2, err2 = batch_case()
    speedup = t_point / (t_batch / N_BATCH)
    ok_time = t_batch < BATCH_LIMIT_S
    ok_speed = speedup >= SPEEDUP_TARGET
    ok_err = err < 1e-9
    print(
        f"core: 2x2 batch of {N_BATCH:.0e} points: {t_batch:.3f} s = {1e9 * t_batch / N_BATCH:.1f} ns/point "
        f"(target < {BATCH_LIMIT_S:g} s) [{'ok' if ok_time else 'MISSED'}]",
        flush=True,
    )
    print(
        f"core: scipy solve_discrete_lyapunov loop ({N_SUBSAMPLE} points): {1e6 * t_point:.1f} us/point; "
        f"per-point speedup {speedup:.0f}x (target >= {SPEEDUP_TARGET:.0f}x) [{'ok' if ok_speed else 'MISSED'}]; "
        f"max |PI - scipy PI| on the subsample {err:.1e}",
        flush=True,
    )
    speedup2 = t_point2 / (t_batch2 / N_BATCH)
    ok2 = t_batch2 < BATCH_LIMIT_S and speedup2 >= SPEEDUP_TARGET and err2 < 1e-9
    print(
        f"core: 2x2 batch, tau = 2: {t_batch2:.3f} s = {1e9 * t_batch2 / N_BATCH:.1f} ns/point; per-point speedup "
        f"{speedup2:.0f}x over the scipy loop ({1e6 * t_point2:.1f} us/point) (target >= {SPEEDUP_TARGET:.0f}x, "
        f"aim {TAU2_AIM:.0f}x) [{'ok' if ok2 else 'MISSED'}{'' if speedup2 >= TAU2_AIM else ', below the aim'}]; "
        f"max |PI_2 - scipy PI_2| {err2:.1e}",
        flush=True,
    )
    if not ok2:
        failed.append("tau = 2 batch")
    if not ok_time:
        failed.append("batch time")
    if not ok_speed:
        failed.append("batch speedup")
    if not ok_err:
        failed.append("batch accuracy")

    label = f"PI() - {LAM:g} * StatePower()"
    print(f"core: value+gradient of {label} / one scipy solve_discrete_lyapunov(R, D), median of repeats:", flush=True)
    for n in SIZES:
        text, ratio = ratio_line(n)
        line = f"core:   n = {n:3d}: {text}"
        if n == RATIO_TARGET_N:
            ok = ratio <= RATIO_TARGET
            line += f" (target <= {RATIO_TARGET:g}) [{'ok' if ok else 'MISSED'}]"
            if not ok:
                failed.append(f"gradient ratio at n = {n}")
        print(line, flush=True)
    if _THREADS != "inherit":
        print(
            f"core:   n = {RATIO_TARGET_N:3d} with the caller's BLAS threading (informational): "
            + inherited_threading_line(RATIO_TARGET_N),
            flush=True,
        )

    if failed:
        print(f"core: MISSED: {', '.join(failed)}", flush=True)
        return 1
    print("core: all targets met", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
