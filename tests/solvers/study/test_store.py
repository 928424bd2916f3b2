"""The sweep store (solvers/study/store.py) under faults: corrupt parts, stray files, a second writer.

Issue 17, items 8 and 9: a truncated, scrambled or empty part was skipped silently and left in
``parts/`` (then ``read_table`` raised an untyped ``ArrowInvalid``); two sweeps on one ``--out``
both computed everything and the store held every key twice.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import sweep_helpers

import solvers
from solvers.study import FunctionTask
from solvers.study.store import CorruptPartWarning, CorruptStoreError, Store, StoreLockedError, read_table


def _tasks(k: int) -> list[FunctionTask]:
    return [FunctionTask(sweep_helpers.slow_square, (i, 0.0)) for i in range(k)]


def _sweep(out: Path, tasks: list[FunctionTask]) -> solvers.study.SweepResults:
    return solvers.sweep(tasks, scheduler="synchronous", progress=False, out=out)


def _one_part(out: Path) -> Path:
    parts = sorted((out / "parts").glob("part-*.parquet"))
    assert len(parts) == 1
    return parts[0]


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _scramble(p: Path) -> None:
    b = bytearray(p.read_bytes())
    mid = len(b) // 2
    b[mid - 64 : mid + 64] = bytes(128)
    b[-12:-4] = b"garbage!"  # the footer length and magic: the file no longer parses
    p.write_bytes(bytes(b))


def _empty(p: Path) -> None:
    p.write_bytes(b"")


@pytest.mark.parametrize("damage", [_truncate, _scramble, _empty], ids=["truncated", "scrambled", "empty"])
def test_a_corrupt_part_is_named_moved_aside_and_recomputed(tmp_path: Path, damage: object) -> None:
    tasks = _tasks(5)
    _sweep(tmp_path, tasks)
    part = _one_part(tmp_path)
    damage(part)  # type: ignore[operator]
    with pytest.raises(CorruptStoreError, match=rf"^{part}: not a readable Parquet part of the store"):
        read_table(tmp_path)
    with pytest.warns(CorruptPartWarning, match=rf"1 unreadable part file\(s\) moved to .*corrupt.*{part.name}"):
        res = _sweep(tmp_path, tasks)
    assert res.stats.computed == 5 and res.stats.reused == 0
    assert list(res) == [0, 1, 4, 9, 16]
    assert (tmp_path / "parts" / "corrupt" / part.name).exists() and not part.exists()
    t = read_table(tmp_path)
    assert sorted(t.column("key").to_pylist()) == sorted(x.key for x in tasks)


def test_a_stray_file_in_parts_is_not_a_part(tmp_path: Path) -> None:
    tasks = _tasks(3)
    _sweep(tmp_path, tasks)
    (tmp_path / "parts" / "notes.txt").write_text("my notes\n", encoding="utf-8")
    assert read_table(tmp_path).num_rows == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to quarantine: no warning
        res = _sweep(tmp_path, tasks)
    assert res.stats.reused == 3 and res.stats.computed == 0
    assert (tmp_path / "parts" / "notes.txt").read_text(encoding="utf-8") == "my notes\n"


def test_a_second_writer_is_refused_while_the_first_holds_the_store(tmp_path: Path) -> None:
    first = Store(tmp_path)
    try:
        with pytest.raises(StoreLockedError, match=rf"^out: {tmp_path} is in use by another sweep \(pid \d+\)"):
            _sweep(tmp_path, _tasks(2))
    finally:
        first.close()
    res = _sweep(tmp_path, _tasks(2))  # released: the next sweep writes
    assert res.stats.computed == 2


def test_read_table_keeps_one_row_per_key(tmp_path: Path) -> None:
    tasks = _tasks(3)
    _sweep(tmp_path, tasks)
    part = _one_part(tmp_path)
    copy = part.with_name(part.name.replace("part-", "part-zz-"))  # a second writer's copy of every row
    copy.write_bytes(part.read_bytes())
    t = read_table(tmp_path)
    assert t.num_rows == 3
    assert sorted(t.column("key").to_pylist()) == sorted(x.key for x in tasks)
