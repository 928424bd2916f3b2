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
    import solvers.app.sweep_command as command

    def never(*a: object, **k: object) -> None:
        raise AssertionError("the sweep started")

    failing = tmp_path / "failing.toml"
    failing.write_text(SPEC.replace('backend = "cvxpy"', 'backend = "cvxpy"\nno_such_option = 1'))
    with monkeypatch.context() as m:  # an unknown [solve] option is bad input, found before any worker starts
        m.setattr(command, "sweep", never)
        assert main(["sweep", str(failing), "--out", str(tmp_path / "f"), "--scheduler", "synchronous",
                     "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "failing.toml: [solve] no_such_option: unknown option(s) 'no_such_option' for the cvxpy backend" in err
    assert not (tmp_path / "f").exists()

    def interrupted(*a: object, **k: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(command, "sweep", interrupted)
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "i"), "--quiet"]) == 130
    assert "rerun the same command to resume" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--workers", "2", "--scheduler", "tcp://x:1"]) == 2


_CROSSCHECK = "kind = 'crosscheck'\n[world]\nn = 2\nm = 1\nseeds = 1\n[rule]\nname = 'eq29'\n[crosscheck]\n"
_SIMULATE = ("kind = 'simulate'\n[world]\nn = 3\nm = 1\nseeds = 1\n[rule]\nname = 'eq29'\neps = 0.01\nlam = 0.002\n"
             "[simulate]\nsteps = 100\n")


@pytest.mark.parametrize(("text", "message"), [
    (SPEC.replace('backend = "cvxpy"', 'backend = "auto"\nmaxiter = 5'), "[solve] maxiter: unknown option(s)"),
    (SPEC.replace('backend = "cvxpy"', 'method = "simplex"'), "[solve] method: "),
    (_CROSSCHECK + "backends = ['cvxpy', 'gurobi']\n",
     "[crosscheck] backends: expected a list naming 'casadi' and/or 'cvxpy', got 'gurobi'"),
    (_SIMULATE + "ensemble = 1000000000000\n",
     "[simulate] ensemble: simulate (ensemble x (n + m)^2) would need an array of 1.6e+13"),
], ids=["unknown-solve-option", "bad-solve-value", "crosscheck-backend", "oversized-simulation"])
def test_spec_options_are_checked_before_the_cluster_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, text: str, message: str,
) -> None:
    import solvers.app.sweep_command as command

    def never(*a: object, **k: object) -> None:
        raise AssertionError("the sweep started")

    monkeypatch.setattr(command, "sweep", never)
    spec = tmp_path / "opt.toml"
    spec.write_text(text)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert f"opt.toml: {message}" in capsys.readouterr().err


def test_summary_prints_distinct_failure_reasons_and_fits_100_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    import math

    import solvers
    import solvers.app.sweep_command as command
    from solvers.study import FunctionTask

    def failing(tasks: object, **kw: object) -> object:  # the spec's four tasks, each failing on the worker
        fns = [FunctionTask(math.sqrt, (-1.0,)), FunctionTask(int, ("x",)), FunctionTask(math.sqrt, (-2.0,)),
               FunctionTask(math.sqrt, (-3.0,))]
        return solvers.sweep(fns, scheduler="synchronous", progress=False)

    monkeypatch.setattr(command, "sweep", failing)
    monkeypatch.chdir(tmp_path)  # short paths in the output
    Path("tiny.toml").write_text(SPEC)
    assert main(["sweep", "tiny.toml", "--out", "o", "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "4 failed" in out and "failures, the first 2 distinct reasons" in out
    assert "  3 x ValueError: math domain error" in out
    assert "  1 x ValueError: invalid literal for int() with base 10: 'x'" in out
    assert max(len(line) for line in out.splitlines()) <= 100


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
    # a part file after every finished chunk (--save-every), so the signal lands mid-sweep on any machine
    cmd = [sys.executable, "-m", "solvers.app.cli", "sweep", str(spec), "--out", str(out), "--workers", "2",
           "--save-every", "0.001"]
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
