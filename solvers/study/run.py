""":func:`sweep`: run many independent tasks on dask.distributed, in input order, resumable.

The scheduling is dask's: this module only cuts the tasks into chunks, submits them
with retries, streams finished chunks into the store and restores the input order.

Chunking: a dask task costs milliseconds of scheduling, transfer and round trip
(``bench/bench_sweep.py`` measures it: 7 to 17 ms per task on this loaded 2-core
machine), so short tasks are run in chunks. The first chunks hold one task each; from
their measured run times the chunk size becomes ``ceil(target / mean task time)``
(``target`` 50 ms by default), capped so that every worker still gets about four
chunks of the remaining work.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
import uuid
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pictl import InvalidParameterError
from pictl.checks import check_nonnegative, check_positive
from pictl.display import RunProgress, cell, html_table, text_table
from solvers._result import Result, Status
from solvers.study.store import Store, outcome, result_row, summarize
from solvers.study.tasks import Task, TaskFailure, as_task, execute

__all__ = ["sweep", "SweepResults", "SweepStats", "run_chunk", "SYNCHRONOUS"]

#: ``scheduler=SYNCHRONOUS`` runs every task in the calling process (no dask; for debugging and baselines).
SYNCHRONOUS = "synchronous"

_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}


@dataclass
class SweepStats:
    """What a :func:`sweep` call did.

    Attributes
    ----------
    total : int
        Tasks given.
    computed : int
        Tasks run in this call (unique hashes not found in ``out``).
    reused : int
        Tasks restored from ``out`` (and duplicates of a computed task).
    failed : int
        Results with a failed status (task errors and lost chunks).
    lost : int
        Tasks whose chunk was lost for good (retries exhausted); not stored, rerun next time.
    chunks : int
        Dask tasks submitted.
    chunk_size : int
        Largest chunk used.
    workers : tuple of str
        Addresses of the workers that ran tasks.
    elapsed : float
        Wall time of the call in seconds.
    interrupted : bool
    """

    total: int = 0
    computed: int = 0
    reused: int = 0
    failed: int = 0
    lost: int = 0
    chunks: int = 0
    chunk_size: int = 0
    workers: tuple[str, ...] = ()
    elapsed: float = 0.0
    interrupted: bool = False
    worker_of: dict[int, str] = field(default_factory=dict, repr=False)


class SweepResults(list):
    """The results of :func:`sweep` in input order (a ``list``), with :attr:`stats` (:class:`SweepStats`)."""

    stats: SweepStats

    #: Results shown by ``repr`` and ``_repr_html_`` (the first ones; a count of the rest).
    SHOWN = 20
    _HEADERS = ("#", "kind", "status", "value", "bound", "gap", "time (s)", "message")

    def _title(self) -> str:
        st = getattr(self, "stats", None)
        if st is None:
            return f"SweepResults({len(self)} results)"
        return (f"SweepResults({len(self)} results: {st.computed} computed, {st.reused} reused, {st.failed} failed, "
                f"{len(st.workers)} workers, {st.elapsed:.1f} s{', interrupted' if st.interrupted else ''})")

    def _rows(self) -> list[list[object]]:
        rows: list[list[object]] = []
        for i, res in enumerate(self[: self.SHOWN]):
            o: dict[str, Any] = {"status": "not run"} if res is None else outcome(res)
            v, b = o.get("value"), o.get("bound")
            gap = o.get("gap", None if v is None or b is None else b - v)
            t = o.get("solve_time")
            rows.append([i, type(res).__name__, o.get("conclusion") or o["status"], v, b,
                         None if gap is None else cell(gap, 2), None if t is None else round(t, 4),
                         str(o.get("message", ""))[:60]])
        return rows

    def _more(self) -> str:
        return f"... {len(self) - self.SHOWN} more" if len(self) > self.SHOWN else ""

    def __repr__(self) -> str:
        more = self._more()
        return "\n".join([self._title(), text_table(self._HEADERS, self._rows())] + ([more] if more else []))

    def _repr_html_(self) -> str:
        """Jupyter's view: the call's statistics and a row per result (the first :attr:`SHOWN`)."""
        return html_table(self._title(), self._HEADERS, self._rows(), self._more())


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"local-{os.getpid()}"


def run_chunk(tasks: list[Task]) -> list[tuple[Any, float, str]]:
    """Run tasks one after another on one BLAS thread: ``(result, wall time, worker)`` each.

    This is the function dask runs on a worker; errors of a task become its failed result.
    """
    try:
        from threadpoolctl import threadpool_limits

        limits: Any = threadpool_limits(limits=1)
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency of the venv
        limits = contextlib.nullcontext()
    worker = _worker_address()
    out = []
    with limits:
        for t in tasks:
            t0 = time.perf_counter()
            res = execute(t)
            out.append((res, time.perf_counter() - t0, worker))
    return out


def _lost(task: Task, exc: BaseException) -> Any:
    msg = f"lost: the chunk did not complete ({type(exc).__name__}: {exc})"
    if task.kind == "solve":
        return Result(status=Status.FAILED, message=msg, backend=str(getattr(task, "backend", "?")))
    return TaskFailure(task.kind, type(exc).__name__, msg)


def _failed(res: Any) -> bool:
    st = getattr(res, "status", None)
    return st is Status.FAILED or (isinstance(res, TaskFailure))


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A ``distributed.Client``: to ``scheduler``, or to a new LocalCluster torn down on exit."""
    import distributed

    cluster = None
    client = None
    race = _CancelRaceFilter()
    tornado_log = logging.getLogger("tornado.application")
    tornado_log.addFilter(race)
    try:
        if scheduler is None:
            nw = workers or os.cpu_count() or 1
            root = str(Path(__file__).resolve().parents[2])  # the directory holding pictl/ and solvers/
            path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
            cluster = distributed.LocalCluster(
                n_workers=nw, threads_per_worker=1, processes=True, dashboard_address=None,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},  # no dashboard; its HTTP server on a free port
                # CRITICAL: a worker whose heartbeat meets the scheduler already gone (Ctrl-C reaches
                # the whole process group) logs an ERROR with a traceback; a task's own failure comes
                # back through its future, so nothing the sweep reports is lost
                silence_logs=logging.CRITICAL, env={**_THREAD_ENV, "PYTHONPATH": path},
            )
            client = distributed.Client(cluster, set_as_default=False)
        else:
            client = distributed.Client(scheduler, set_as_default=False)
        yield client
    finally:
        # client first (it cancels its futures), then the cluster; callbacks still queued on the
        # event loop when Ctrl-C lands (as_completed's trackers) may log tracebacks as the loop
        # stops (tornado: "NameError: cannot access free variable 'future'"): silenced meanwhile
        with _quiet_loggers():
            if client is not None:
                with contextlib.suppress(Exception):
                    client.close(timeout=10)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=10)
        tornado_log.removeFilter(race)


class _CancelRaceFilter(logging.Filter):
    """Drops distributed's log of a Ctrl-C that lands while ``Client`` waits in ``sync()``.

    The interrupt makes ``distributed.utils.sync`` schedule its ``cancel`` callback before the
    future it cancels exists; tornado then logs ``NameError: cannot access free variable
    'future'`` with a traceback (seen on a real SIGINT to ``pictl sweep --workers 2``). Nothing is
    lost: the sweep stops, stores what finished and exits with 130. Every other record passes.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, NameError) and "sync.<locals>.cancel" in record.getMessage())


@contextlib.contextmanager
def _quiet_loggers() -> Iterator[None]:
    """Silence the loggers of tornado, asyncio and distributed while a client and cluster shut down."""
    loggers = [logging.getLogger(n) for n in ("tornado", "tornado.application", "asyncio", "distributed")]
    saved = [(lg.level, lg.disabled) for lg in loggers]
    for lg in loggers:
        lg.disabled = True
    try:
        yield
    finally:
        for lg, (level, disabled) in zip(loggers, saved, strict=True):
            lg.setLevel(level)
            lg.disabled = disabled


def sweep(
    problems: Iterable[Any],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    out: str | os.PathLike[str] | None = None,
    retries: int = 3,
    chunk_size: int | None = None,
    target_chunk_seconds: float = 0.05,
    save_every: float = 5.0,
) -> SweepResults:
    """Run independent problems on dask.distributed; results in input order.

    Parameters
    ----------
    problems : iterable
        ``(loop, objective)`` pairs (solved with ``solvers.maximize(loop, objective)``) or
        task objects of :mod:`solvers.study.tasks`: ``SolveTask`` (backend, constraints,
        options), ``CrossCheckTask``, ``PITask`` (Eq. 16, 36 over a batch), ``SimulateTask``,
        ``FunctionTask``.
    scheduler : str, optional
        ``None`` starts a ``distributed.LocalCluster`` (processes, one thread each) for the
        call and tears it down after; ``"tcp://host:port"`` uses that cluster (its workers
        need pictl installed); ``"synchronous"`` runs in this process without dask.
    workers : int, optional
        Worker processes of the LocalCluster (default ``os.cpu_count()``).
    progress : bool, default True
        A progress bar on stderr.
    out : path, optional
        Directory of the Parquet store (:mod:`solvers.study.store`): results are written as
        they finish, and tasks whose hash is already there are restored, not computed.
    retries : int, default 3
        ``client.submit(..., retries=retries)``: a chunk that raised outside the tasks' own
        error handling is run again. A chunk whose worker died is rescheduled on another
        worker by the scheduler (up to ``distributed.scheduler.allowed-failures`` times,
        default 3); a chunk lost for good comes back as failed results, which are not
        stored, so a rerun computes them.
    chunk_size : int, optional
        Tasks per dask task; default automatic (chunks of about ``target_chunk_seconds``).
    target_chunk_seconds : float, default 0.05
    save_every : float, default 5.0
        With ``out``: seconds between part files (finished results are buffered in between
        and written at the end, on Ctrl-C too); a smaller value loses less to a killed process.

    Returns
    -------
    SweepResults
        A list of results in input order: ``solvers.Result`` for solves (``status=FAILED``
        with the error as message if a solve raised), ``CrossCheck``, ``PIBatch``,
        ``Trajectory``, or a ``TaskFailure``; ``.stats`` says what ran where.

    Raises
    ------
    PictlError
        A problem that is neither a pair nor a task, bad options.
    KeyboardInterrupt
        After closing the client and the cluster, and storing every finished result.
    """
    t_start = time.perf_counter()
    if retries is None or isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise InvalidParameterError(f"retries must be an integer >= 0, got {retries!r:.40}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidParameterError(f"workers must be an integer >= 1, got {workers!r:.40}")
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1):
        raise InvalidParameterError(f"chunk_size must be an integer >= 1, got {chunk_size!r:.40}")
    if scheduler is not None and not (isinstance(scheduler, str) and (scheduler == SYNCHRONOUS or "://" in scheduler)):
        raise InvalidParameterError(f"scheduler must be None, {SYNCHRONOUS!r} or a scheduler address such as "
                                    f"'tcp://host:8786', got {scheduler!r:.60}")
    if not isinstance(progress, (bool, np.bool_)):
        raise InvalidParameterError(f"progress must be True or False, got {progress!r:.40}")
    if out is not None and (not isinstance(out, (str, os.PathLike)) or str(out) == ""):
        raise InvalidParameterError(f"out must be a directory name (str or os.PathLike) or None, got {out!r:.60}")
    save_every = check_nonnegative("save_every", save_every)
    target_chunk_seconds = check_positive("target_chunk_seconds", target_chunk_seconds)
    if isinstance(problems, (str, bytes)) or not isinstance(problems, Iterable):
        raise InvalidParameterError(f"problems must be an iterable of (loop, objective) pairs or tasks, got "
                                    f"{type(problems).__name__}")
    tasks = [as_task(p, i) for i, p in enumerate(problems)]
    keys = [t.key for t in tasks]
    stats = SweepStats(total=len(tasks))
    results: list[Any] = [None] * len(tasks)
    by_key: dict[str, list[int]] = {}
    for i, k in enumerate(keys):
        by_key.setdefault(k, []).append(i)

    store = None
    if out is not None:
        # takes the store's lock (StoreLockedError when another sweep writes there)
        store = Store(out, flush_seconds=save_every)
        try:
            for k, res in store.finished(by_key).items():
                for i in by_key[k]:
                    results[i] = res
        except BaseException:
            store.close()
            raise
    todo = [idx[0] for k, idx in by_key.items() if results[idx[0]] is None]
    stats.reused = len(tasks) - len(todo)
    bar = RunProgress(len(tasks), bool(progress) and len(tasks) > 0, "sweep", done=stats.reused)
    try:
        if todo:
            runner = _run_synchronous if scheduler == SYNCHRONOUS else _run_dask
            runner(tasks, todo, by_key, results, stats, store, bar, scheduler, workers, retries, chunk_size,
                   target_chunk_seconds)
    except KeyboardInterrupt:
        stats.interrupted = True
        raise
    finally:
        bar.close()
        stats.elapsed = time.perf_counter() - t_start
        stats.workers = tuple(sorted(set(stats.worker_of.values())))
        stats.failed = sum(1 for r in results if r is not None and _failed(r))
        if store is not None:
            try:
                store.flush()
                store.write_summary(summarize([t.kind for t in tasks], results, {
                    "computed": stats.computed, "reused": stats.reused, "failed": stats.failed, "lost": stats.lost,
                    "interrupted": stats.interrupted, "elapsed": stats.elapsed, "workers": list(stats.workers),
                    "chunks": stats.chunks, "chunk_size": stats.chunk_size, "run": store.run,
                    "scheduler": scheduler or f"LocalCluster({workers or os.cpu_count()} workers)",
                }))
            finally:
                store.close()
    res_list = SweepResults(results)
    res_list.stats = stats
    return res_list


def _record(i: int, triple: tuple[Any, float, str], tasks: list[Task], by_key: dict[str, list[int]],
            results: list[Any], stats: SweepStats, rows: list[dict[str, Any]], run: str | None) -> None:
    res, wall, worker = triple
    t = tasks[i]
    for j in by_key[t.key]:
        results[j] = res
    stats.worker_of[i] = worker
    stats.computed += 1
    if run is not None:

        rows.append(result_row(i, t, res, wall, worker, run))


def _run_synchronous(tasks: list[Task], todo: list[int], by_key: dict[str, list[int]], results: list[Any],
                     stats: SweepStats, store: Any, bar: RunProgress, *_: Any) -> None:
    for i in todo:
        rows: list[dict[str, Any]] = []
        _record(i, run_chunk([tasks[i]])[0], tasks, by_key, results, stats, rows, None if store is None else store.run)
        stats.chunks += 1
        stats.chunk_size = 1
        if store is not None:
            store.append(rows)
        bar.advance(len(by_key[tasks[i].key]), "")


def _run_dask(tasks: list[Task], todo: list[int], by_key: dict[str, list[int]], results: list[Any],
              stats: SweepStats, store: Any, bar: RunProgress, scheduler: str | None, workers: int | None,
              retries: int, chunk_size: int | None, target: float) -> None:
    from distributed import as_completed

    run = None if store is None else store.run
    with _client(scheduler, workers) as client:
        nthreads = max(1, sum(client.nthreads().values()))
        max_inflight = 4 * nthreads  # enough queued work to hide the round trip of a finished chunk
        token = uuid.uuid4().hex[:12]
        queue = list(reversed(todo))  # pop() from the end = input order
        meta: dict[Any, list[int]] = {}
        per_task: float | None = None  # seconds per task, a moving average over finished chunks
        ac = as_completed([], loop=client.loop, with_results=False)

        def submit_next() -> None:
            if chunk_size is not None:
                size = chunk_size
            elif per_task is None:
                size = 1
            else:
                per = max(per_task, 1e-7)
                cap = max(1, math.ceil(len(queue) / (4 * nthreads)))
                size = max(1, min(math.ceil(target / per), cap, 10_000))
            idx = [queue.pop() for _ in range(min(size, len(queue)))]
            fut = client.submit(run_chunk, [tasks[i] for i in idx], key=f"pictl-sweep-chunk-{token}-{stats.chunks}",
                                retries=retries, pure=False)
            meta[fut] = idx
            stats.chunks += 1
            stats.chunk_size = max(stats.chunk_size, len(idx))
            ac.add(fut)

        for _ in range(max_inflight):
            if queue:
                submit_next()
        try:
            for fut in ac:
                idx = meta.pop(fut)
                rows: list[dict[str, Any]] = []
                try:
                    triples = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker after retries, a lost chunk
                    for i in idx:
                        res = _lost(tasks[i], exc)
                        for j in by_key[tasks[i].key]:
                            results[j] = res
                        stats.lost += 1
                    triples = None
                if triples is not None:
                    for i, tr in zip(idx, triples, strict=False):
                        _record(i, tr, tasks, by_key, results, stats, rows, run)
                    if triples:  # recent chunks weigh most: a slow first task (imports, a big solve) fades out
                        chunk_per = sum(tr[1] for tr in triples) / len(triples)
                        per_task = chunk_per if per_task is None else 0.5 * (per_task + chunk_per)
                fut.release()
                if store is not None and rows:
                    store.append(rows)
                bar.advance(sum(len(by_key[tasks[i].key]) for i in idx), f"{len(meta)} chunks running")
                while queue and len(meta) < max_inflight:
                    submit_next()
        finally:
            ac.clear()  # drop the iterator's pending trackers before the futures and the client go
            for f in list(meta):
                with contextlib.suppress(Exception):
                    f.cancel()
