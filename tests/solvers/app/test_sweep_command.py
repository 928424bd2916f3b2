"""``pictl sweep``: exit codes, output directory, summary table, resume."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from solvers.app.cli import main

SPEC = """
title = "tiny"
kind = "solve"
[world]
n = 3
m = 1
seeds = 2
[objective]
state_power = [0.1, 0.2]
[solve]
backend = "cvxpy"
"""


def test_sweep_command_writes_store_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    args = ["sweep", str(spec), "--out", str(out), "--scheduler", "synchronous", "--quiet"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "state_power" in text and "4 computed, 0 restored" in text
    assert (out / "spec.toml").read_text() == SPEC
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tasks"] == 4 and summary["by_status"] == {"optimal": 4}
    assert main(args) == 0
    assert "0 computed, 4 restored" in capsys.readouterr().out


def test_sweep_command_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("kind = 'solve'\n[world]\nn = 0\n")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "b")]) == 2
    assert "bad.toml: [world] n: expected an integer >= 1, got 0" in capsys.readouterr().err
    failing = tmp_path / "failing.toml"
    failing.write_text(SPEC.replace('backend = "cvxpy"', 'backend = "cvxpy"\nno_such_option = 1'))
    assert main(["sweep", str(failing), "--out", str(tmp_path / "f"), "--scheduler", "synchronous", "--quiet"]) == 1

    import solvers.app.sweep_command as command

    def interrupted(*a: object, **k: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(command, "sweep", interrupted)
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "i"), "--quiet"]) == 130
    assert "rerun the same command to resume" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--workers", "2", "--scheduler", "tcp://x:1"]) == 2


def test_a_second_sweep_on_the_same_out_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # issue 17, item 9: two sweeps on one --out both computed everything
    from solvers.study.store import Store

    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    first = Store(out)  # a sweep holding the store
    try:
        assert main(["sweep", str(spec), "--out", str(out), "--scheduler", "synchronous", "--quiet"]) == 2
        assert f"out: {out} is in use by another sweep (pid " in capsys.readouterr().err
    finally:
        first.close()
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", "synchronous", "--quiet"]) == 0


def test_ctrl_c_on_a_local_cluster_sweep_prints_no_traceback_and_resumes(tmp_path: Path) -> None:
    # issue 17, item 10: a real SIGINT to `pictl sweep --workers 2` (a LocalCluster), sent once the
    # first part file is on disk (a state, not a clock); exit 130, no traceback, an exact resume
    import os
    import signal
    import subprocess
    import sys
    import time

    root = Path(__file__).resolve().parents[3]
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC.replace("seeds = 2", "seeds = 30"))  # 60 tasks: far more than the first flush holds
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "solvers.app.cli", "sweep", str(spec), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen([*cmd, "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 300  # a safety net for a hung child, not an assertion on speed
        while not list((out / "parts").glob("part-*.parquet")) and proc.poll() is None:
            assert time.monotonic() < deadline, "no part file was written"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.decode()
    assert proc.returncode == 130, text
    assert "Traceback" not in text and "Error" not in text, text
    assert "interrupted; finished tasks are kept in" in text
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", "synchronous", "--quiet"]) == 0
    resumed = json.loads((out / "summary.json").read_text())
    assert resumed["tasks"] == 60 and resumed["computed"] + resumed["reused"] == 60 and resumed["reused"] >= 1
    ref = tmp_path / "ref"
    assert main(["sweep", str(spec), "--out", str(ref), "--scheduler", "synchronous", "--quiet"]) == 0
    from solvers.study.store import read_table

    got = {k: v for k, v in zip(*read_table(out).select(["key", "value"]).to_pydict().values(), strict=True)}
    want = {k: v for k, v in zip(*read_table(ref).select(["key", "value"]).to_pydict().values(), strict=True)}
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-9)
