"""solvers.sweep on a real dask cluster (scheduler + 2 worker processes) and on a LocalCluster."""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path

import numpy as np
import pytest
import sweep_helpers

import pictl
import solvers
from solvers.study import FunctionTask, PITask, SolveTask, TaskFailure
from solvers.study.store import read_table

OBJ = pictl.PI() - 0.1 * pictl.StatePower()


def _loops(k: int, offset: int = 0) -> list[pictl.LinearLoop]:
    return [pictl.random_loop(4, 2, seed=offset + s, spectral_radius=0.5) for s in range(k)]


def _same(a: solvers.Result, b: solvers.Result) -> None:
    assert a.status is b.status
    assert a.backend == b.backend
    assert a.value == pytest.approx(b.value, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(a.Sigma, b.Sigma, rtol=1e-7, atol=1e-10)


def _chunks_on_scheduler(client_address: str) -> int:
    import distributed

    def count(dask_scheduler: object) -> int:
        prefixes = dask_scheduler.task_prefixes  # type: ignore[attr-defined]
        tp = prefixes.get("pictl-sweep-chunk")
        return 0 if tp is None else int(tp.state_counts.get("memory", 0))  # cumulative: chunks computed

    with distributed.Client(client_address, set_as_default=False) as c:
        return int(c.run_on_scheduler(count))


def test_cluster_results_equal_sequential_maximize_in_order(cluster: object) -> None:
    loops = _loops(6)
    seq = [solvers.maximize(lp, OBJ) for lp in loops]
    before = _chunks_on_scheduler(cluster.address)  # type: ignore[attr-defined]
    problems: list[object] = [(lp, OBJ) for lp in loops]
    problems.insert(2, SolveTask(loops[0], OBJ, backend="no-such-backend"))
    problems.append(FunctionTask(sweep_helpers.fail, ("boom",)))
    res = solvers.sweep(problems, scheduler=cluster.address, progress=False)  # type: ignore[attr-defined]
    assert len(res) == 8
    for got, want in zip([r for i, r in enumerate(res) if i not in (2, 7)], seq, strict=False):
        _same(got, want)
    bad = res[2]
    assert isinstance(bad, solvers.Result) and bad.status is solvers.Status.FAILED
    assert "no-such-backend" in bad.message
    assert isinstance(res[7], TaskFailure) and res[7].message == "RuntimeError: boom"
    assert res.stats.failed == 2 and res.stats.computed == 8
    # the scheduler ran the chunks, and the tasks ran on the cluster's worker processes
    assert _chunks_on_scheduler(cluster.address) - before == res.stats.chunks  # type: ignore[attr-defined]
    import distributed

    with distributed.Client(cluster.address, set_as_default=False) as c:  # type: ignore[attr-defined]
        known = set(c.scheduler_info()["workers"])
    assert set(res.stats.workers) <= known and len(res.stats.workers) >= 1


def test_interrupted_sweep_resumes_computing_only_missing_tasks(cluster: object, tmp_path: Path) -> None:
    tasks = [FunctionTask(sweep_helpers.slow_square, (i, 0.2)) for i in range(12)]
    ctrl_c = FunctionTask(sweep_helpers.interrupt, (os.getpid(), 0.3))  # a real Ctrl-C of this process, mid-sweep
    out = tmp_path / "study"
    with pytest.raises(KeyboardInterrupt):
        solvers.sweep(tasks[:2] + [ctrl_c] + tasks[2:], scheduler=cluster.address, progress=False,  # type: ignore[attr-defined]
                      out=out, chunk_size=1)
    stored = set(read_table(out).column("key").to_pylist())
    kept = [t for t in tasks if t.key in stored]
    assert 1 <= len(kept) < len(tasks)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["computed"] == len(stored)
    res = solvers.sweep(tasks, scheduler=cluster.address, progress=False, out=out)  # type: ignore[attr-defined]
    assert res.stats.computed == len(tasks) - len(kept)
    assert res.stats.reused == len(kept)
    assert list(res) == [i * i for i in range(12)]
    assert read_table(out).num_rows == len(stored) + res.stats.computed
    again = solvers.sweep(tasks, scheduler=cluster.address, progress=False, out=out)  # type: ignore[attr-defined]
    assert again.stats.computed == 0 and again.stats.reused == len(tasks)


def test_resume_restores_solver_results(tmp_path: Path) -> None:
    solves = [SolveTask(lp, OBJ, "cvxpy") for lp in _loops(4, offset=20)]
    first = solvers.sweep(solves[:2], scheduler="synchronous", progress=False, out=tmp_path)
    res = solvers.sweep(solves, scheduler="synchronous", progress=False, out=tmp_path)
    assert res.stats.computed == 2 and res.stats.reused == 2
    for got, want in zip(res[:2], first, strict=True):
        _same(got, want)
    for got, t in zip(res, solves, strict=True):
        _same(got, solvers.maximize(t.loop, t.objective, "cvxpy"))


def test_killing_a_worker_mid_sweep_loses_no_task(cluster: object) -> None:
    """Runs last in this module: it kills one of the module cluster's two workers."""
    tasks = [FunctionTask(sweep_helpers.slow_square, (i, 0.5)) for i in range(12)]
    victim = cluster.workers[0]  # type: ignore[attr-defined]
    timer = threading.Timer(1.6, victim.kill)
    timer.start()
    try:
        res = solvers.sweep(tasks, scheduler=cluster.address, progress=False)  # type: ignore[attr-defined]
    finally:
        timer.cancel()
    assert victim.poll() is not None, "the worker was not killed during the sweep"
    assert list(res) == [i * i for i in range(12)]
    assert res.stats.failed == 0 and res.stats.lost == 0


def test_local_cluster_default_path_and_automatic_chunking(tmp_path: Path) -> None:
    loops = _loops(3, offset=40)
    tiny = [FunctionTask(math.sqrt, (float(i),)) for i in range(400)]
    C = np.stack([0.1 * k * np.ones((2, 4)) for k in range(3)])
    problems: list[object] = [(lp, OBJ) for lp in loops] + [PITask(loops[0], C)] + tiny
    res = solvers.sweep(problems, workers=2, progress=False, out=tmp_path / "o")
    for got, lp in zip(res[:3], loops, strict=False):
        _same(got, solvers.maximize(lp, OBJ))
    want = [pictl.predictive_information(loops[0].closed_loop(c), loops[0].noise_covariance) for c in C]
    np.testing.assert_allclose(res[3].values, want, rtol=1e-12)
    assert list(res[4:]) == [math.sqrt(float(i)) for i in range(400)]
    assert len(res.stats.workers) == 2
    assert res.stats.chunk_size > 1 and res.stats.chunks < len(problems) / 2  # tiny tasks were batched
    table = read_table(tmp_path / "o")
    assert table.num_rows == len(problems)
    assert sorted(table.column("index").to_pylist()) == list(range(len(problems)))


def test_duplicates_are_computed_once_and_bad_problems_raise() -> None:
    lp = _loops(1)[0]
    res = solvers.sweep([(lp, OBJ), (lp, OBJ)], scheduler="synchronous", progress=False)
    assert res[0] is res[1] and res.stats.computed == 1
    with pytest.raises(pictl.PictlError, match=r"problems\[1\]"):
        solvers.sweep([(lp, OBJ), "nope"], scheduler="synchronous", progress=False)
    with pytest.raises(pictl.PictlError, match="workers"):
        solvers.sweep([(lp, OBJ)], workers=0, progress=False)
    for bad, why in ((-1.0, "must be >= 0"), (float("nan"), "must be finite"), (float("inf"), "must be finite"),
                     (True, "must be a real number"), ("5", "must be a real number")):
        with pytest.raises(pictl.PictlError, match=f"^save_every {why}, got "):
            solvers.sweep([(lp, OBJ)], scheduler="synchronous", progress=False, save_every=bad)  # type: ignore[arg-type]


def test_repr_and_html_show_stats_and_a_row_per_result() -> None:
    lp = _loops(1)[0]
    res = solvers.sweep([(lp, OBJ), FunctionTask(math.sqrt, (-1.0,))], scheduler="synchronous", progress=False)
    lines = repr(res).splitlines()
    assert lines[0].startswith("SweepResults(2 results: 2 computed, 0 reused, 1 failed, ")
    assert lines[1].split() == ["#", "kind", "status", "value", "bound", "gap", "time", "(s)", "message"]
    solve, failure = lines[3].split(), lines[4].split()
    assert solve[:3] == ["0", "Result", "optimal"] and float(solve[3]) == pytest.approx(res[0].value, rel=1e-5)
    assert failure[:4] == ["1", "TaskFailure", "failed", "-"] and "ValueError: math domain error" in lines[4]
    html = res._repr_html_()
    assert html.count("<tr>") == 3 and "math domain error" in html


def test_the_ctrl_c_race_of_distributed_sync_is_dropped_and_nothing_else() -> None:
    # issue 17, item 10: a real SIGINT while Client waits in sync() made tornado log
    # "Exception in callback functools.partial(<function sync.<locals>.cancel ...>)" with a NameError
    import logging

    from solvers.study.run import _CancelRaceFilter

    def record(msg: str, exc: BaseException | None) -> logging.LogRecord:
        info = None if exc is None else (type(exc), exc, None)
        return logging.LogRecord("tornado.application", logging.ERROR, __file__, 1, msg, (), info)

    race = "Exception in callback functools.partial(<function sync.<locals>.cancel at 0x7f>)"
    f = _CancelRaceFilter()
    assert not f.filter(record(race, NameError("cannot access free variable 'future'")))
    assert f.filter(record(race, ValueError("other")))
    assert f.filter(record("Exception in callback functools.partial(<function other>)", NameError("x")))
    assert f.filter(record("a worker died", None))


def test_sweep_options_and_tasks_are_checked_before_any_work() -> None:
    """A review's fuzz: these gave TypeError or distributed's ValueError, or passed silently (a
    complex C lost its imaginary part; out="" wrote the store into the working directory)."""
    from solvers.study import SimulateTask

    loop = pictl.random_loop(2, 2, seed=0, spectral_radius=0.5)
    K = pictl.PI() - 0.1 * pictl.StatePower()
    bad_calls = [
        (lambda: solvers.sweep(3), pictl.InvalidParameterError, "problems must be an iterable"),  # type: ignore[arg-type]
        (lambda: solvers.sweep([], out=3), pictl.InvalidParameterError, "out must be a directory name"),  # type: ignore[arg-type]
        (lambda: solvers.sweep([], out=""), pictl.InvalidParameterError, "out must be a directory name"),
        (lambda: solvers.sweep([(loop, K)], scheduler="bogus"), pictl.InvalidParameterError,
         "scheduler must be None, 'synchronous' or a scheduler address"),
        (lambda: solvers.sweep([], target_chunk_seconds=float("nan")), pictl.InvalidParameterError,
         "target_chunk_seconds"),
        (lambda: solvers.sweep([], progress="no"), pictl.InvalidParameterError, "progress must be True or False"),  # type: ignore[arg-type]
        (lambda: PITask(loop, [[0.1 + 3j, 0.0], [0.0, 0.0]]), pictl.ShapeError, "PITask: C must be real"),
        (lambda: PITask(loop, np.zeros((3, 3))), pictl.ShapeError, r"PITask: C must have shape \(2, 2\)"),
        (lambda: PITask(loop, np.zeros((2, 2)), tau=0), pictl.PictlError, "tau"),
        (lambda: SimulateTask(loop, pictl.learning.eq29(0.01, 0.002), "x", 5), pictl.ShapeError,
         "SimulateTask: C0 must be a real numeric array"),
        (lambda: SolveTask(loop, K, constraints=3), pictl.InvalidParameterError,  # type: ignore[arg-type]
         "SolveTask: constraints must be a sequence of pictl.Budget"),
    ]
    for call, error, match in bad_calls:
        with pytest.raises(error, match=match):
            call()
