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
