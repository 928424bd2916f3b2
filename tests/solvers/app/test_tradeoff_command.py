"""``pictl tradeoff`` and ``pictl solve --compare lqr`` through the entry point ``main(argv)``."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import pictl
import solvers
from pictl.loopfile import load_loop
from solvers.app.cli import main

LOOP_FILE = """\
title = "arm joint"
[loop]
T = [[0.9, 0.2], [0.0, 0.5]]
V = [[0.0], [1.0]]
sensor_noise = 0.1
motor_noise = [[0.05]]
dt = 0.02
[objective]
pi_tau = 1
state_power = 0.5
"""


@pytest.fixture
def loopfile(tmp_path: Path) -> Path:
    p = tmp_path / "arm.toml"
    p.write_text(LOOP_FILE)
    return p


def run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("term", ["state-power", "motor-power"])
def test_tradeoff_writes_png_json_csv(capsys: pytest.CaptureFixture[str], loopfile: Path, tmp_path: Path,
                                      term: str) -> None:
    import matplotlib.image as mpimg

    out = tmp_path / "curve"
    code, text, err = run(capsys, ["tradeoff", str(loopfile), "--term", term, "--levels", "4", "--out", str(out)])
    assert code == 0, err
    assert "LQR gain" in text and "tradeoff.png" in text
    img = mpimg.imread(out / "tradeoff.png")
    assert img.shape[0] == round(4.2 * 120) and img.shape[1] == round(6.4 * 120)  # figsize x dpi
    assert img[..., :3].std() > 0.05  # something is drawn
    doc = json.loads((out / "tradeoff.json").read_text())
    spec = load_loop(loopfile)
    pterm = pictl.StatePower() if term == "state-power" else pictl.MotorPower()
    curve = solvers.tradeoff(spec.loop, pterm, levels=4)
    np.testing.assert_allclose(doc["levels"], curve.levels, rtol=1e-12)
    np.testing.assert_allclose([p["pi"] for p in doc["points"]], curve.values, rtol=1e-8)
    assert all(p["status"] == "optimal" for p in doc["points"]) and doc["dt"] == 0.02
    C_lqr = pictl.lqr_controller(spec.loop)
    lqr = doc["lqr"]["controllers"]["lqr"]
    np.testing.assert_allclose(lqr["C"], C_lqr, rtol=1e-12)
    assert lqr["pi"] == pytest.approx(pictl.analyze(spec.loop, C_lqr).pi, rel=1e-12)
    assert lqr["pi_rate"] == pytest.approx(lqr["pi"] / 0.02, rel=1e-12)
    with open(out / "tradeoff.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    np.testing.assert_allclose([float(r["pi"]) for r in rows], curve.values, rtol=1e-8)
    np.testing.assert_allclose([float(r["level"]) for r in rows], curve.levels, rtol=1e-12)
    assert [r["status"] for r in rows] == ["optimal"] * 4


def test_tradeoff_explicit_budgets_json_and_lqr_weights(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "w.toml"
    p.write_text(LOOP_FILE + "[lqr]\nQ = [[10.0, 0.0], [0.0, 1.0]]\nR = 0.1\n")
    code, text, err = run(capsys, ["tradeoff", str(p), "--budgets", "1.0", "2.0", "--out", str(tmp_path / "o"),
                                   "--json"])
    assert code == 0, err
    doc = json.loads(text)
    assert doc["levels"] == [1.0, 2.0]
    spec = load_loop(p)
    np.testing.assert_allclose(doc["lqr"]["controllers"]["lqr"]["C"],
                               pictl.lqr_controller(spec.loop, np.diag([10.0, 1.0]), [[0.1]]), rtol=1e-12)


def test_solve_compare_lqr(capsys: pytest.CaptureFixture[str], loopfile: Path) -> None:
    code, text, err = run(capsys, ["solve", str(loopfile), "--compare", "lqr", "--json"])
    assert code == 0, err
    doc = json.loads(text)
    rows = doc["compare"]["controllers"]
    assert set(rows) == {"lqr", "cvxpy"}
    spec = load_loop(loopfile)
    C_lqr = pictl.lqr_controller(spec.loop)
    assert rows["lqr"]["state_power"] == pytest.approx(pictl.StatePower().value(spec.loop, C_lqr), rel=1e-12)
    assert rows["lqr"]["motor_power"] == pytest.approx(pictl.MotorPower().value(spec.loop, C_lqr), rel=1e-12)
    # the PI-optimal controller beats the LQR gain on the file's objective
    assert rows["cvxpy"]["objective"] >= rows["lqr"]["objective"]
    assert rows["cvxpy"]["objective"] == pytest.approx(doc["backends"]["cvxpy"]["value"], rel=1e-10)
    code, text, _ = run(capsys, ["solve", str(loopfile), "--compare", "lqr"])
    assert code == 0 and "comparison with the LQR (Q = I, R = I)" in text and "motor power E|a|^2" in text
    assert "PI rate [nats/s]" in text


def test_pi_reports_rate(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text(LOOP_FILE + "[controller]\nC = [[0.0, -0.2]]\n")
    code, text, _ = run(capsys, ["pi", str(p), "--json"])
    doc = json.loads(text)
    assert code == 0 and doc["dt"] == 0.02 and doc["pi_rate"] == pytest.approx(doc["pi"] / 0.02)
    code, text, _ = run(capsys, ["pi", str(p)])
    assert "nats/s (dt = 0.02 s)" in text


@pytest.mark.parametrize(
    ("extra", "args", "needle"),
    [
        ("[lqr]\nR = 0.0\n", [], "[lqr] R"),
        ("[lqr]\nQ = [[1.0]]\n", [], "[lqr] Q"),
        ("", ["--budgets", "-1"], "--budgets"),
        ("", ["--span", "0.5"], "span"),
    ],
)
def test_bad_input_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path, extra: str, args: list[str],
                           needle: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(LOOP_FILE + extra)
    code, _, err = run(capsys, ["tradeoff", str(p), "--out", str(tmp_path / "o"), *args])
    assert code == 2 and needle in err
    if extra:
        assert str(p) in err


def test_bad_dt_in_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "dt.toml"
    p.write_text(LOOP_FILE.replace("dt = 0.02", "dt = -1"))
    code, _, err = run(capsys, ["tradeoff", str(p)])
    assert code == 2 and "[loop] dt" in err and str(p) in err


def test_unstabilisable_loop_exits_2_naming_the_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "u.toml"
    p.write_text("[loop]\nT = [[1.5, 0.0], [0.0, 0.4]]\nV = [[0.0], [1.0]]\nsensor_noise = 1.0\n")
    code, _, err = run(capsys, ["tradeoff", str(p), "--out", str(tmp_path / "o")])
    assert code == 2 and str(p) in err and "not stabilisable" in err


def test_failed_point_exits_1(capsys: pytest.CaptureFixture[str], loopfile: Path, tmp_path: Path) -> None:
    # a budget below the least feasible one: that point is infeasible, the command says so
    code, _, err = run(capsys, ["tradeoff", str(loopfile), "--budgets", "0.01", "1.0", "--out", str(tmp_path / "o")])
    assert code == 1 and "found no controller" in err
    assert (tmp_path / "o" / "tradeoff.json").exists()


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, ["tradeoff", "--help"])
    assert code == 0 and "pictl tradeoff" in out and "--term" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--levels", "5000"], "pictl tradeoff: error: --levels: must be at most 1000 (each level is a solve), "
                               "got 5000"),
        (["--span", "0"], "pictl tradeoff: error: --span: must be a finite number > 1"),
        (["--levels", "3", "--budgets", "5"], "pictl tradeoff: error: --budgets and --levels: give either explicit "
                                              "--budgets or automatic levels (--levels, --span), not both"),
        (["--budgets", "5", "--span", "3"], "pictl tradeoff: error: --budgets and --span: give either"),
    ],
)
def test_flags_are_blamed_as_flags_and_conflicts_refused(capsys: pytest.CaptureFixture[str], loopfile: Path,
                                                         tmp_path: Path, args: list[str], message: str) -> None:
    code, _, err = run(capsys, ["tradeoff", str(loopfile), "--out", str(tmp_path / "o"), *args])
    assert code == 2 and err.startswith(message) and str(loopfile) not in err and "[loop]" not in err
    assert not (tmp_path / "o").exists()
