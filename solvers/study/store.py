"""Durable sweep output: Parquet part files (one row per task) and a JSON summary, resumable by task hash.

Layout of ``DIR``::

    DIR/parts/part-<run>-<seq>.parquet   one file per flush, appended while the sweep runs
    DIR/parts/corrupt/                   unreadable parts moved aside by a rerun (their tasks recomputed)
    DIR/summary.json                     counts by kind, status and conclusion; timings (rewritten per run)
    DIR/.lock                            held (an OS file lock, ``fcntl.flock``) by the one sweep writing

Every row holds the task's hash ``key``, its ``kind``, its parameters (``n``, ``m``,
``backend``, ``objective``, ``rule``, ``options`` as JSON and one column per ``label``
entry, e.g. the grid point of a spec file), the outcome (``status``, ``message``,
``value``, ``bound``, ``gap``, ``conclusion``), the timings (``solve_time`` of the
solver, ``wall_time`` of the task on its worker), the worker, the controller ``C`` and
the whole result pickled (``result``), from which a rerun restores it instead of
computing it again. :func:`read_table` reads every part into one ``pyarrow.Table``
(``.to_pydict()``, or ``.to_pandas()`` where pandas is installed), one row per task key (the
last one written).

A second sweep on the same ``DIR`` while one runs is refused (:class:`StoreLockedError`);
an unreadable part (truncated, scrambled, empty) is moved to ``parts/corrupt/`` with a
:class:`CorruptPartWarning` when a sweep opens the store, and :func:`read_table` raises
:class:`CorruptStoreError` naming it rather than reading around it.

pyarrow is imported only when a store is opened.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import pickle
import time
import uuid
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pictl import InvalidParameterError, PictlError
from solvers._result import Result
from solvers.study.tasks import PIBatch, Task, TaskFailure

if TYPE_CHECKING:  # pragma: no cover
    import pyarrow as pa

__all__ = [
    "CorruptPartWarning", "CorruptStoreError", "Store", "StoreLockedError", "read_table", "result_row", "outcome",
    "summarize",
]


class StoreLockedError(InvalidParameterError):
    """Another sweep holds the store's lock (``pictl sweep`` exits 2)."""


class CorruptStoreError(PictlError):
    """A part file of the store cannot be read (the message names it)."""


class CorruptPartWarning(UserWarning):
    """Unreadable part files were moved aside; their tasks are computed again."""

#: Columns every row has (label columns that collide with them get a ``param_`` prefix).
CORE_COLUMNS: tuple[str, ...] = (
    "key", "index", "kind", "status", "message", "value", "bound", "gap", "conclusion", "certified", "stability",
    "n", "m", "backend", "objective", "rule", "constraints", "options", "solve_time", "wall_time",
    "worker", "C", "run", "finished_at", "result",
)


def _float(x: object) -> float | None:
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _matrix(C: object) -> list[list[float]] | None:
    if C is None:
        return None
    a = np.asarray(C, dtype=float)
    if a.ndim == 3:  # an ensemble: the first robot's controller
        a = a[0]
    if a.ndim != 2:
        return None
    return a.tolist()


def outcome(result: Any) -> dict[str, Any]:
    """status, message, value, bound, gap, conclusion, certified, stability, solve_time, C of one result."""
    if isinstance(result, Result):
        return {"status": result.status.value, "message": result.message, "value": _float(result.value),
                "bound": _float(result.bound), "solve_time": float(result.solve_time), "C": _matrix(result.C),
                "backend": result.backend}
    if isinstance(result, TaskFailure):
        return {"status": "failed", "message": result.message}
    if isinstance(result, PIBatch):
        vals = result.values[np.isfinite(result.values)]
        return {"status": "completed" if result.ok else "failed",
                "message": f"{vals.size} of {result.values.size} controllers stable (tau = {result.tau})",
                "value": _float(np.max(vals)) if vals.size else None}
    name = type(result).__name__
    if name == "CrossCheck":
        v, b = _float(result.rule_value), _float(result.optimum_value)
        point = result.point  # the rule's stationary point the verdict is about, else the iteration's end
        return {"status": "completed", "message": result.message, "value": v, "bound": b,
                "gap": None if v is None or b is None else b - v, "conclusion": result.conclusion,
                "certified": bool(result.optimum_certified),
                "stability": None if result.stability is None else str(result.stability),
                "C": _matrix(result.fixed_point.C if point is None else point.C)}
    if name == "Trajectory":
        pi = np.asarray(result.pi_final, dtype=float)
        return {"status": "completed" if result.ok else "diverged",
                "message": f"{result.steps_done} of {result.steps} steps, rule {result.rule}",
                "value": _float(np.nanmean(pi)) if pi.size else None, "solve_time": float(result.elapsed),
                "C": _matrix(result.final_C)}
    return {"status": "completed", "value": _float(result) if isinstance(result, (int, float, np.number)) else None}


def result_row(index: int, task: Task, result: Any, wall_time: float, worker: str, run: str) -> dict[str, Any]:
    """The store row of one finished task."""
    row: dict[str, Any] = {c: None for c in CORE_COLUMNS}
    desc = task.describe()
    row.update({k: desc.get(k) for k in ("n", "m", "backend", "objective", "rule", "constraints")})
    row["options"] = json.dumps(desc.get("options", {}), sort_keys=True, default=repr)
    row.update(outcome(result))
    row.update({"key": task.key, "index": index, "kind": task.kind, "wall_time": float(wall_time),
                "worker": worker, "run": run, "finished_at": time.time(),
                "result": pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL)})
    for k, v in dict(task.label).items():
        col = f"param_{k}" if k in CORE_COLUMNS else str(k)
        row[col] = v if isinstance(v, (bool, int, float, str)) or v is None else json.dumps(v, default=repr)
    return row


def _schema(rows: Sequence[Mapping[str, Any]]) -> pa.Schema:
    import pyarrow as pa

    core = {
        "key": pa.string(), "index": pa.int64(), "kind": pa.string(), "status": pa.string(), "message": pa.string(),
        "value": pa.float64(), "bound": pa.float64(), "gap": pa.float64(), "conclusion": pa.string(),
        "certified": pa.bool_(), "n": pa.int64(), "m": pa.int64(), "backend": pa.string(), "objective": pa.string(),
        "rule": pa.string(), "constraints": pa.string(), "options": pa.string(), "solve_time": pa.float64(),
        "wall_time": pa.float64(), "worker": pa.string(), "C": pa.list_(pa.list_(pa.float64())), "run": pa.string(),
        "finished_at": pa.float64(), "result": pa.binary(),
    }
    fields = [pa.field(k, t) for k, t in core.items()]
    extra: list[str] = []
    for r in rows:
        extra.extend(k for k in r if k not in core and k not in extra)
    for k in extra:
        vals = [r.get(k) for r in rows]
        kinds = {type(v) for v in vals if v is not None}
        if kinds <= {bool}:
            t = pa.bool_()
        elif kinds <= {int}:
            t = pa.int64()
        elif kinds <= {int, float}:
            t = pa.float64()
        else:
            t = pa.string()
        fields.append(pa.field(k, t if kinds else pa.string()))
    return pa.schema(fields)


def _coerce(rows: Sequence[Mapping[str, Any]], schema: pa.Schema) -> list[dict[str, Any]]:
    import pyarrow as pa

    out = []
    for r in rows:
        d = dict(r)
        for f in schema:
            v = d.get(f.name)
            if v is not None and f.type == pa.string() and not isinstance(v, str):
                d[f.name] = str(v)
            elif v is not None and f.type == pa.float64() and not isinstance(v, float):
                d[f.name] = float(v)
        out.append(d)
    return out


def _part_files(parts: Path) -> list[Path]:
    """The part files of a ``parts`` directory (other files there, e.g. notes, are not parts)."""
    return sorted(p for p in parts.glob("part-*.parquet") if p.is_file())


def _read_part(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    """One part file, or :class:`CorruptStoreError` naming it."""
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path, columns=None if columns is None else list(columns))
    except Exception as exc:  # noqa: BLE001 - ArrowInvalid, OSError, ...: a truncated, scrambled or empty file
        raise CorruptStoreError(f"{path}: not a readable Parquet part of the store ({type(exc).__name__}: "
                                f"{str(exc)[:200]}); rerun the sweep on this directory to move it aside and "
                                "recompute its tasks") from None


def _dedup(table: pa.Table) -> pa.Table:
    """One row per task key: the last written (parts are read in order of their names, run then sequence)."""
    keys = table.column("key").to_pylist()
    last = {k: i for i, k in enumerate(keys)}
    if len(last) == len(keys):
        return table
    return table.take(sorted(last.values()))


def read_table(out: str | os.PathLike[str]) -> pa.Table:
    """Every task stored in ``out`` (all part files) as one ``pyarrow.Table``; an empty table if none.

    One row per task key (the last one written). Files in ``parts/`` that are not named
    ``part-*.parquet`` are ignored.

    Raises
    ------
    CorruptStoreError
        A part file cannot be read (named in the message).
    """
    import pyarrow as pa

    tables = [_read_part(p) for p in _part_files(Path(out) / "parts")]
    if not tables:
        return _schema([]).empty_table()
    return _dedup(pa.concat_tables(tables, promote_options="permissive"))


def _lock(out: Path) -> Any:
    """Take the store's exclusive lock (``DIR/.lock``, ``fcntl.flock``) or raise :class:`StoreLockedError`."""
    fh = open(out / ".lock", "a+", encoding="utf-8")  # noqa: SIM115 - held until Store.close
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        holder = fh.read().strip()
        fh.close()
        raise StoreLockedError(
            f"out: {out} is in use by another sweep ({holder or 'pid unknown'}); wait for it to finish "
            "or write to another directory"
        ) from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()}")
    fh.flush()
    return fh


class Store:
    """The output directory of one sweep: appends rows as tasks finish, restores finished ones.

    Parameters
    ----------
    out : path
        Directory (created if missing).
    flush_rows, flush_seconds : int, float
        A part file is written when this many rows are buffered or this long after the last write.
    """

    def __init__(self, out: str | os.PathLike[str], *, flush_rows: int = 2000, flush_seconds: float = 5.0) -> None:
        import pyarrow  # noqa: F401  - fail early, before any task runs

        self.out = Path(out)
        self.parts = self.out / "parts"
        self.parts.mkdir(parents=True, exist_ok=True)
        self._lock = _lock(self.out)
        self.quarantined = self._quarantine()
        self.run = f"{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{uuid.uuid4().hex[:6]}"
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self._buffer: list[dict[str, Any]] = []
        self._seq = 0
        self._last = time.monotonic()
        self.rows_written = 0

    def finished(self, keys: Iterable[str]) -> dict[str, Any]:
        """Results already stored for ``keys`` (key -> unpickled result; unreadable rows are left out)."""
        import pyarrow.parquet as pq

        wanted = set(keys)
        found: dict[str, Any] = {}
        for p in _part_files(self.parts):
            try:
                t = pq.read_table(p, columns=["key", "result"])
            except Exception:  # noqa: BLE001 - quarantined when the store opened; a race: its tasks rerun
                continue
            for k, blob in zip(t.column("key").to_pylist(), t.column("result").to_pylist(), strict=False):
                if k in wanted and k not in found and blob is not None:
                    try:
                        found[k] = pickle.loads(blob)
                    except Exception:  # noqa: BLE001 - e.g. written by another version: recompute
                        continue
        return found

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        """Buffer rows; write a part file when the buffer is large or old enough."""
        self._buffer.extend(rows)
        if len(self._buffer) >= self.flush_rows or time.monotonic() - self._last >= self.flush_seconds:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one part file (atomically: a temporary name, then a rename)."""
        self._last = time.monotonic()
        if not self._buffer:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows, self._buffer = self._buffer, []
        schema = _schema(rows)
        table = pa.Table.from_pylist(_coerce(rows, schema), schema=schema)
        path = self.parts / f"part-{self.run}-{self._seq:05d}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        self._seq += 1
        self.rows_written += len(rows)

    def _quarantine(self) -> list[Path]:
        """Move unreadable part files to ``parts/corrupt/`` (warning with their names); their tasks rerun."""
        bad: list[Path] = []
        for p in _part_files(self.parts):
            try:
                _read_part(p, ["key"])
            except CorruptStoreError:
                dest = self.parts / "corrupt"
                dest.mkdir(exist_ok=True)
                target = dest / p.name
                os.replace(p, target)
                bad.append(target)
        if bad:
            warnings.warn(CorruptPartWarning(
                f"{len(bad)} unreadable part file(s) moved to {self.parts / 'corrupt'} and their tasks computed again: "
                + ", ".join(p.name for p in bad)), stacklevel=3)
        return bad

    def close(self) -> None:
        """Release the store's lock (idempotent)."""
        if self._lock is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    def write_summary(self, summary: Mapping[str, Any]) -> Path:
        """Write ``summary.json`` (atomically)."""
        path = self.out / "summary.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(summary, indent=2, sort_keys=True, default=repr) + "\n", encoding="utf-8")
        os.replace(tmp, path)
        return path


def summarize(kinds: Sequence[str], results: Sequence[Any], extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Counts by kind, status and conclusion, and value statistics, of a sweep's results (``None`` = not run)."""
    by_status: dict[str, int] = {}
    by_kind: dict[str, int] = {}
    by_conclusion: dict[str, int] = {}
    values: list[float] = []
    for kind, res in zip(kinds, results, strict=False):
        by_kind[kind] = by_kind.get(kind, 0) + 1
        if res is None:
            by_status["not run"] = by_status.get("not run", 0) + 1
            continue
        o = outcome(res)
        by_status[o["status"]] = by_status.get(o["status"], 0) + 1
        if o.get("conclusion"):
            by_conclusion[o["conclusion"]] = by_conclusion.get(o["conclusion"], 0) + 1
        if o.get("value") is not None:
            values.append(o["value"])
    v = np.asarray(values, dtype=float)
    out: dict[str, Any] = {
        "tasks": len(results), "by_kind": by_kind, "by_status": by_status, "by_conclusion": by_conclusion,
        "value": None if not v.size else {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())},
    }
    out.update(extra or {})
    return out
