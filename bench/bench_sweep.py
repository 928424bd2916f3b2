"""Sweep benchmark: solvers.sweep on dask.distributed against itself and against a plain loop.

Every number is a ratio or a difference against a baseline measured in the same run
(absolute times drift on this shared machine). The clusters are started (and warmed up:
every worker has imported the backends) before timing, so cluster start-up is excluded;
it is printed separately.

(a) Speed-up of a CPU-bound sweep (certified cvxpy solves, n = 20, m = 5, ~0.3 s each)
    on a LocalCluster of 2 workers over 1 worker. Target: >= 1.6x on 2 cores (not met
    when other processes hold the cores: the load average is printed).
(b) Per-task overhead of the dask route for small tasks: one ``PITask`` (Eq. 16, 4 x 4,
    ~0.3 ms) per dask task (``chunk_size=1``) against a plain in-process loop over the
    same tasks (``run_chunk``: the same wrapper, one BLAS thread); the overhead is (t_dask - t_loop / workers) / tasks.
(c) The effect of chunking: the same small tasks with the automatic chunk size.

The machine's own parallelism is measured in the same run (2 plain processes over 1 on
pure-Python work, before and after (a)); the exit status is 1 only if the target (a) is
missed while that baseline shows two free cores (>= 1.8x).
Run directly or through ``bench/run.py``.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import pictl  # noqa: E402
from solvers.study import PITask, SolveTask, sweep  # noqa: E402
from solvers.study.run import run_chunk  # noqa: E402

THREADS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def cluster(n: int):  # type: ignore[no-untyped-def]
    import distributed

    root = str(Path(__file__).resolve().parents[1])
    env = {**THREADS_ENV, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)}
    return distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                    silence_logs=logging.ERROR, env=env)


def burn(n: int) -> int:
    """Pure-Python CPU work (the machine's parallelism baseline)."""
    acc = 0
    for i in range(n):
        acc += i * i
    return acc


def machine_speedup(n: int = 4_000_000) -> float:
    """Speed-up of 2 plain processes over 1 on pure-Python work, right now (1.0 = no free core)."""
    import multiprocessing as mp

    t0 = time.perf_counter()
    burn(n)
    burn(n)
    t1 = time.perf_counter() - t0
    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(burn, [10, 10])  # start-up excluded
        t0 = time.perf_counter()
        pool.map(burn, [n, n])
        t2 = time.perf_counter() - t0
    return t1 / t2


def timed(fn):  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> int:
    load0 = os.getloadavg()[0]
    print(f"machine: {os.cpu_count()} cores, load average {load0:.2f} at start (shared machine: noisy)")
    obj = pictl.PI() - 0.05 * pictl.StatePower()
    heavy = [SolveTask(pictl.random_loop(20, 5, seed=s, spectral_radius=0.7), obj, "cvxpy") for s in range(12)]
    warm = [SolveTask(pictl.random_loop(3, 1, seed=100 + s), obj, "cvxpy") for s in range(4)]
    loop = pictl.random_loop(4, 2, seed=0, spectral_radius=0.5)
    rng = np.random.default_rng(0)
    small = [PITask(loop, 0.2 * rng.standard_normal((1, 2, 4))) for _ in range(600)]

    t_plain_heavy, seq = timed(lambda: [r for r, _, _ in run_chunk(heavy)])
    per_heavy = t_plain_heavy / len(heavy)
    t_plain_small, seq_small = timed(lambda: [r for r, _, _ in run_chunk(small)])
    per_small = t_plain_small / len(small)

    t_start, cl2 = timed(lambda: cluster(2))
    cl1 = cluster(1)
    try:
        addr = {1: cl1.scheduler_address, 2: cl2.scheduler_address}
        for n in (1, 2):
            sweep(warm, scheduler=addr[n], progress=False)  # every worker imports pictl, solvers, cvxpy
        reps: dict[int, list[float]] = {1: [], 2: []}
        machine = [machine_speedup()]
        for _ in range(3):  # interleaved, so that a burst of load hits both sides
            for n in (1, 2):
                t, res = timed(lambda n=n: sweep(heavy, scheduler=addr[n], progress=False))
                reps[n].append(t)
                assert all(abs(a.value - b.value) <= 1e-9 * max(1.0, abs(b.value))
                           for a, b in zip(res, seq, strict=True))
        machine.append(machine_speedup())
        times = {n: float(np.median(v)) for n, v in reps.items()}
        ratios = sorted(a / b for a, b in zip(reps[1], reps[2], strict=False))
        print(f"   (LocalCluster start-up with 2 workers: {t_start:.2f} s, excluded below)")
        small_times: dict[str, float] = {}
        chunks: dict[str, int] = {}
        small_times["chunk 1"], r1 = timed(lambda: sweep(small, scheduler=addr[2], progress=False, chunk_size=1))
        small_times["auto"], r2 = timed(lambda: sweep(small, scheduler=addr[2], progress=False))
        chunks["chunk 1"], chunks["auto"] = r1.stats.chunks, r2.stats.chunks
        for a, b, c in zip(r1, r2, seq_small, strict=False):
            np.testing.assert_array_equal(a.values, c.values)
            np.testing.assert_array_equal(b.values, c.values)
        auto_size = r2.stats.chunk_size
    finally:
        cl1.close()
        cl2.close()

    speedup = times[1] / times[2]
    print(f"(a) CPU-bound sweep, {len(heavy)} cvxpy solves n = 20, m = 5 ({per_heavy * 1e3:.0f} ms each in a plain "
          f"loop): 1 worker {times[1]:.2f} s, 2 workers {times[2]:.2f} s, speed-up {speedup:.2f}x (target >= 1.6x; "
          f"per repeat {', '.join(f'{r:.2f}' for r in ratios)}); "
          f"1 worker against the plain loop: {times[1] / t_plain_heavy:.2f}x")
    m = float(np.mean(machine))
    print(f"    baseline in the same run: 2 plain processes over 1 on pure-Python work: {machine[0]:.2f}x before, "
          f"{machine[1]:.2f}x after (what the machine could give); sweep / machine = {speedup / m:.2f}")
    w = 2
    ov1 = (small_times["chunk 1"] - t_plain_small / w) / len(small)
    ova = (small_times["auto"] - t_plain_small / w) / len(small)
    print(f"(b) {len(small)} small tasks (PITask 4 x 4, {per_small * 1e3:.3f} ms each in a plain loop, "
          f"{t_plain_small:.3f} s): one dask task each on 2 workers {small_times['chunk 1']:.2f} s = "
          f"{small_times['chunk 1'] / t_plain_small:.1f}x the plain loop; overhead {ov1 * 1e3:.2f} ms per dask task")
    print(f"(c) automatic chunking (largest chunk {auto_size} tasks, {chunks['auto']} dask tasks instead of "
          f"{chunks['chunk 1']}): {small_times['auto']:.2f} s = {small_times['auto'] / t_plain_small:.1f}x the plain "
          f"loop, {small_times['chunk 1'] / small_times['auto']:.1f}x faster than one task per dask task; "
          f"remaining overhead {ova * 1e3:.3f} ms per task")
    print(f"    batching pays for tasks shorter than ~{10 * ov1 * 1e3:.0f} ms (10x the per-dask-task overhead: "
          "unbatched they lose > 10% to scheduling); sweep batches them into chunks of >= 50 ms automatically")
    load1 = os.getloadavg()[0]
    print(f"load average {load1:.2f} at the end")
    if speedup < 1.6 and m >= 1.8:
        print("speed-up target missed although the machine had two free cores")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
