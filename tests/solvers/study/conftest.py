"""A real dask cluster on 127.0.0.1 for the sweep tests: `dask scheduler` and two `dask worker` processes."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
if str(HERE) not in sys.path:  # sweep_helpers must import under the same name here and on the workers
    sys.path.insert(0, str(HERE))


def worker_env() -> dict[str, str]:
    """Environment of worker processes: the worktree and this folder importable, one BLAS thread."""
    path = os.pathsep.join([str(ROOT), str(HERE), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return {**os.environ, "PYTHONPATH": path, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]]


def _stop(p: subprocess.Popen[bytes]) -> None:
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


@contextlib.contextmanager
def start_cluster(n_workers: int = 2) -> Iterator[Cluster]:
    """Start a scheduler and ``n_workers`` single-threaded workers without nannies; stop them by PID."""
    import distributed

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = worker_env()
    procs: list[subprocess.Popen[bytes]] = []
    try:
        sched = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(sched)
        workers = []
        for i in range(n_workers):
            w = subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
                 "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}", "--death-timeout", "60"],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            procs.append(w)
            workers.append(w)
        deadline = time.monotonic() + 90
        while True:  # the scheduler may take a moment to listen
            try:
                with distributed.Client(address, timeout=5, set_as_default=False) as c:
                    c.wait_for_workers(n_workers, timeout=max(1.0, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline or sched.poll() is not None:
                    raise
                time.sleep(0.5)
        yield Cluster(address, sched, workers)
    finally:
        for p in reversed(procs):
            _stop(p)


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    """Scheduler + two workers for one test module, torn down by PID."""
    with start_cluster(2) as c:
        yield c
