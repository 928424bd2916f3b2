"""The ``pictl`` command through its entry point ``main(argv)`` (fast) and once through a subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import pictl
import solvers
import solvers.app.commands
from pictl.loopfile import load_loop
from solvers.app.cli import main
from solvers.app.commands import BACKEND_OPTIONS

ROOT = Path(__file__).resolve().parents[3]
PNG = b"\x89PNG\r\n\x1a\n"

SMALL = """\
title = "small test loop"
[loop]
T = [[0.2, -0.1], [0.1, 0.2]]
V = [[1.0, 0.0], [0.0, 1.0]]
sensor_noise = [[1.0, 0.0], [0.0, 1.0]]
[controller]
C = [[0.1, 0.0], [0.0, 0.1]]
[objective]
pi_tau = 1
state_power = 0.1
[rule]
name = "eq29"
eps = 0.01
lam = 0.002
"""


@pytest.fixture
def small(tmp_path: Path) -> Path:
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


def run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# -- help ------------------------------------------------------------------------------------


def test_help_describes_everything(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, ["--help"])
    assert code == 0
    for word in ("pi", "solve", "learn", "check", "reproduce", "examples:", "exit codes", "[loop]"):
        assert word in out


@pytest.mark.parametrize("cmd", ["pi", "solve", "learn", "check", "reproduce"])
def test_subcommand_help_has_an_example(capsys: pytest.CaptureFixture[str], cmd: str) -> None:
    code, out, _ = run(capsys, [cmd, "--help"])
    assert code == 0
    assert "example" in out and f"pictl {cmd}" in out


def test_no_command_prints_help_and_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, [])
    assert code == 2 and "usage" in out


# -- pi --------------------------------------------------------------------------------------


def test_pi_json_matches_analyze(capsys: pytest.CaptureFixture[str], small: Path) -> None:
    code, out, err = run(capsys, ["pi", str(small), "--json"])
    assert code == 0, err
    d = json.loads(out)
    spec = load_loop(small)
    a = pictl.analyze(spec.loop, spec.C, 1)
    assert d["pi"] == pytest.approx(a.pi, rel=1e-12)
    assert d["state_entropy"] == pytest.approx(a.state_entropy, rel=1e-12)
    assert d["conditional_entropy"] == pytest.approx(a.conditional_entropy, rel=1e-12)
    assert d["stability_margin"] == pytest.approx(1 - a.spectral_radius, rel=1e-12)
    assert d["objective"]["value"] == pytest.approx((pictl.PI() - 0.1 * pictl.StatePower()).value(spec.loop, spec.C))
    assert (d["n"], d["m"], d["tau"]) == (2, 2, 1)


def test_pi_text_and_tau(capsys: pytest.CaptureFixture[str], small: Path) -> None:
    code, out, _ = run(capsys, ["pi", str(small), "--tau", "3"])
    assert code == 0
    spec = load_loop(small)
    want = pictl.analyze(spec.loop, spec.C, 3).pi
    assert "tau = 3" in out and f"{want:.6f} nats" in out
    assert "stability margin" in out


# -- solve -----------------------------------------------------------------------------------


def _have(backend: str) -> bool:
    try:
        solvers._registry.get_backend(backend)
        return True
    except Exception:
        return False


@pytest.mark.skipif(not (_have("cvxpy") and _have("casadi")), reason="backends not installed")
def test_solve_all_json_side_by_side(capsys: pytest.CaptureFixture[str], small: Path) -> None:
    code, out, err = run(capsys, ["solve", str(small), "--backend", "all", "--starts", "2", "--seed", "1", "--json"])
    assert code == 0, err
    d = json.loads(out)
    assert set(d["backends"]) == {"cvxpy", "casadi"}
    for b in d["backends"].values():
        assert {"status", "value", "bound", "C"} <= set(b)
    spec = load_loop(small)
    direct = solvers.maximize(spec.loop, spec.objective, "cvxpy")
    assert d["backends"]["cvxpy"]["value"] == pytest.approx(direct.value, rel=1e-6)
    # full actuation, D = I: optimum of PI - lam Tr Sigma is n/2 ln(1/(2 lam)) - n/2 (Sigma = I/(2 lam))
    assert d["backends"]["cvxpy"]["value"] == pytest.approx(np.log(5.0) - 1.0, abs=1e-5)
    assert d["backends"]["casadi"]["value"] == pytest.approx(np.log(5.0) - 1.0, abs=1e-5)
    code, out, _ = run(capsys, ["solve", str(small), "--backend", "all"])
    assert code == 0 and "cvxpy" in out and "casadi" in out and "status" in out


@pytest.mark.skipif(not _have("cvxpy"), reason="cvxpy backend not installed")
def test_solve_unbounded_exits_1(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "nopenalty.toml"
    p.write_text(SMALL.replace("state_power = 0.1\n", ""))
    code, out, _ = run(capsys, ["solve", str(p), "--backend", "cvxpy", "--json"])
    assert code == 1
    assert json.loads(out)["backends"]["cvxpy"]["status"] == "unbounded"


# -- learn -----------------------------------------------------------------------------------


def test_learn_writes_trajectory_and_plot(capsys: pytest.CaptureFixture[str], small: Path, tmp_path: Path) -> None:
    out_dir = tmp_path / "run"
    code, out, err = run(capsys, ["learn", str(small), "--steps", "400", "--ensemble", "2", "--seed", "3",
                                  "--out", str(out_dir)])
    assert code == 0, err
    with np.load(out_dir / "trajectory.npz") as z:
        assert {"times", "C", "pi", "model_error"} <= set(z.files)
        assert z["C"].shape[1:] == (2, 2, 2) and int(z["times"][-1]) == 400
        pi_final = float(np.mean(z["pi"][-1]))
    assert (out_dir / "learning.png").read_bytes().startswith(PNG)
    assert f"final {pi_final:.6f} nats" in out


def test_learn_interrupted_keeps_the_record_and_exits_130(
    capsys: pytest.CaptureFixture[str], small: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import dataclasses

    import solvers.app.commands as commands
    from pictl.learning import SimulationInterrupted

    real = commands.simulate

    def ctrl_c_at_the_end(*args: object, **kwargs: object) -> object:
        traj = real(*args, **kwargs)
        if getattr(args[1], "name", "") != "frozen":  # the learning run itself, not the warm-up
            raise SimulationInterrupted(dataclasses.replace(traj, interrupted=True))
        return traj

    monkeypatch.setattr(commands, "simulate", ctrl_c_at_the_end)
    out_dir = tmp_path / "run"
    code, _, err = run(capsys, ["learn", str(small), "--steps", "300", "--out", str(out_dir)])
    assert code == 130
    assert "interrupted after 300 of 300 steps" in err
    again = pictl.learning.Trajectory.load(out_dir / "trajectory.npz")
    assert again.interrupted and again.steps_done == 300


def test_learn_divergence_exits_1(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "eq27.toml"  # Eq. 27 has no penalty: the PI grows until the loop goes unstable
    p.write_text(SMALL.split("[rule]")[0] + '[rule]\nname = "eq27"\neps = 0.5\n')
    code, _, err = run(capsys, ["learn", str(p), "--steps", "2000", "--out", str(tmp_path / "o"), "--model", "true"])
    assert code == 1 and "diverged" in err


# -- check -----------------------------------------------------------------------------------


@pytest.mark.skipif(not (_have("cvxpy") and _have("casadi")), reason="backends not installed")
def test_check_full_actuation_is_global_optimum(capsys: pytest.CaptureFixture[str], small: Path) -> None:
    code, out, err = run(capsys, ["check", str(small), "--json"])
    assert code == 0, err
    d = json.loads(out)
    assert d["verdict"] == "global optimum"
    assert {"rows", "rule_value", "optimum_value", "gradient_norm", "sigma_distance", "backends"} <= set(d)
    assert set(d["backends"]) == {"casadi", "cvxpy"}
    spec = load_loop(small)
    from pictl.loopfile import build_rule

    direct = solvers.crosscheck(spec.loop, build_rule(spec), spec.objective, C0=spec.C)
    assert d["rule_value"] == pytest.approx(direct.rule_value, rel=1e-9)
    assert d["optimum_value"] == pytest.approx(direct.optimum_value, rel=1e-6)
    assert d["rule_value"] == pytest.approx(np.log(5.0) - 1.0, abs=1e-6)


@pytest.mark.skipif(not (_have("cvxpy") and _have("casadi")), reason="backends not installed")
def test_check_underactuated_is_not_stationary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, ["check", str(ROOT / "examples" / "loops" / "underactuated.toml")])
    assert code == 1, err
    assert "not stationary" in out.lower()
    # every stationary point with its class, stability, residual, unstable directions and eigenvalues
    assert "stationary points" in out and "point 0 <-" in out
    assert "attracting (rate 0.954619; 0 unstable" in out and "saddle (rate 1.01982; 2 unstable" in out
    assert "leading eigenvalues 0.95461859" in out


def test_check_json_carries_the_stationary_points(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, ["check", str(ROOT / "examples" / "loops" / "underactuated.toml"), "--json"])
    assert code == 1, err
    d = json.loads(out)
    pts = d["stationary_points"]
    assert d["stability"] == "attracting" and d["primary"] == 0
    assert pts[0]["stability"] == "attracting" and pts[0]["objective_class"] == "not stationary"
    assert pts[0]["rate"] == pytest.approx(0.9546185876936557, rel=1e-9)
    assert pts[0]["residual"] < 1e-10 and pts[0]["unstable_directions"] == 0
    assert any(p["stability"] == "saddle" and p["unstable_directions"] == 2 for p in pts)
    assert d["stationary_search"]["complete"] is True


@pytest.mark.parametrize("value", ["0", "-1", "inf", "soon"])
def test_check_time_limit_is_a_positive_number_of_seconds(capsys: pytest.CaptureFixture[str], value: str) -> None:
    code, _, err = run(capsys, ["check", str(ROOT / "examples" / "loops" / "underactuated.toml"),
                                "--time-limit", value])
    assert code == 2 and "--time-limit" in err and "seconds" in err


# -- bad input -------------------------------------------------------------------------------

BAD_FILES = {
    "missing_loop": ("[controller]\nC = [[1.0]]\n", "[loop]"),
    "wrong_shape": (SMALL.replace("C = [[0.1, 0.0], [0.0, 0.1]]", "C = [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]"),
                    "[controller] C"),
    "non_number": (SMALL.replace("state_power = 0.1", 'state_power = "high"'), "[objective] state_power"),
    "bad_toml": (SMALL.replace("[rule]", "[rule"), "not valid TOML"),
    "unknown_key": (SMALL.replace("lam = 0.002", "lam = 0.002\ngamma = 0.8"), "[rule] gamma"),
    "bad_rule_value": (SMALL.replace("lam = 0.002", "lam = 0.02"), "[rule]"),
}


# every command on every bad file, except the rule's own values, which only learn and check read
BAD_CASES = [(cmd, case) for case in sorted(BAD_FILES) for cmd in ("pi", "solve", "learn", "check")
             if not (case == "bad_rule_value" and cmd in ("pi", "solve"))]


@pytest.mark.parametrize("cmd, case", BAD_CASES)
def test_bad_files_exit_2_naming_the_key(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, cmd: str, case: str
) -> None:
    text, key = BAD_FILES[case]
    p = tmp_path / f"{case}.toml"
    p.write_text(text)
    extra = ["--out", str(tmp_path / "o")] if cmd == "learn" else []
    code, out, err = run(capsys, [cmd, str(p), *extra])
    assert code == 2, (out, err)
    assert key in err and str(p) in err
    assert "Traceback" not in err and out == ""


@pytest.mark.parametrize("cmd", ["pi", "solve", "learn", "check"])
def test_missing_file_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path, cmd: str) -> None:
    code, _, err = run(capsys, [cmd, str(tmp_path / "nope.toml")])
    assert code == 2 and "nope.toml" in err and "cannot read" in err


@pytest.mark.parametrize(
    "cmd, drop, key",
    [("pi", "[controller]", "[controller]"), ("solve", "[objective]", "[objective]"),
     ("learn", "[rule]", "[rule]"), ("check", "[rule]", "[rule]")],
)
def test_missing_table_for_the_command(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, cmd: str, drop: str, key: str
) -> None:
    parts = SMALL.split("\n[")
    kept = [parts[0]] + ["[" + q for q in parts[1:] if not ("[" + q).startswith(drop)]
    p = tmp_path / "partial.toml"
    p.write_text("\n".join(kept))
    code, _, err = run(capsys, [cmd, str(p), *(["--out", str(tmp_path / "o")] if cmd == "learn" else [])])
    assert code == 2 and key in err and "missing" in err


def test_unstable_controller_is_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "unstable.toml"
    p.write_text(SMALL.replace("C = [[0.1, 0.0], [0.0, 0.1]]", "C = [[1.5, 0.0], [0.0, 1.5]]"))
    for cmd in (["pi", str(p)], ["learn", str(p), "--out", str(tmp_path / "o")]):
        code, _, err = run(capsys, cmd)
        assert code == 2 and "unstable" in err.lower() and "Traceback" not in err


@pytest.mark.parametrize(
    "argv",
    [["solve", "x.toml", "--backend", "gurobi"], ["pi", "x.toml", "--tau", "0"], ["learn", "x.toml", "--steps", "-1"],
     ["learn", "x.toml", "--ensemble", "0"], ["reproduce", "--seed", "abc"], ["frobnicate"]],
)
def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    code, _, err = run(capsys, argv)
    assert code == 2 and "error" in err and "Traceback" not in err


# -- reproduce -------------------------------------------------------------------------------


def test_reproduce_writes_report_and_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "rep"
    code, stdout, err = run(capsys, ["reproduce", "resonance", "multistep", "--out", str(out), "--json"])
    assert code == 0, err
    d = json.loads(stdout)
    assert "resonance" in d and "multistep" in d and d["skipped"] == {}
    assert (out / "report.md").exists()
    for png in ("resonance.png", "multistep.png"):
        assert (out / png).read_bytes().startswith(PNG)
    assert "[1/2] resonance" in err and "report written" in err


def test_reproduce_json_alone_writes_nothing(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, stdout, _ = run(capsys, ["reproduce", "resonance", "--json"])
    assert code == 0 and "resonance" in json.loads(stdout)
    assert list(tmp_path.iterdir()) == []


# -- through a real process ------------------------------------------------------------------


def test_subprocess_entry_point(small: Path) -> None:
    """The console script declared in pyproject.toml, run the way the installed ``pictl`` runs it."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    target = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["pictl"]
    assert target == "solvers.app.cli:main"
    module, func = target.split(":")
    cmd = [sys.executable, "-c", f"import sys; from {module} import {func}; sys.exit({func}())"]
    res = subprocess.run([*cmd, "pi", str(small), "--json"], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["pi"] > 0
    bad = subprocess.run([*cmd, "pi", str(small.with_name("absent.toml"))], capture_output=True, text=True,
                         env=env, timeout=120)
    assert bad.returncode == 2 and "absent.toml" in bad.stderr and "Traceback" not in bad.stderr


def test_learn_online_model_on_the_example(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = ROOT / "examples" / "loops" / "oscillator.toml"  # has motor noise: the model is learned online
    code, out, err = run(capsys, ["learn", str(path), "--steps", "300", "--ensemble", "2", "--warmup", "1000",
                                  "--out", str(tmp_path)])
    assert code == 0, err
    assert "recursive least squares" in out and "model error: final" in out
    with np.load(tmp_path / "trajectory.npz") as z:
        assert float(np.max(z["model_error"])) > 0  # a learned model has an error


def test_ensemble_beyond_memory_is_bad_input_not_a_traceback(
    capsys: pytest.CaptureFixture[str], small: Path, tmp_path: Path
) -> None:
    code, _, err = run(capsys, ["learn", str(small), "--steps", "1", "--ensemble", str(10**14), "--quiet",
                                "--out", str(tmp_path / "out")])
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "pictl learn: error: the request does not fit in memory" in err and "--ensemble" in err


def test_memory_advice_names_the_knobs_of_the_command_that_ran(monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    import solvers.app.cli as cli

    def too_big(args: object) -> int:
        raise MemoryError("Unable to allocate 8 TiB")

    monkeypatch.setattr(cli, "run_sweep", too_big)
    monkeypatch.setattr(cli, "run_tradeoff", too_big)
    assert main(["sweep", "spec.toml"]) == 2
    err = capsys.readouterr().err
    assert err == ("pictl sweep: error: the request does not fit in memory (Unable to allocate 8 TiB); use a smaller "
                   "grid in the spec ([world] seeds, the swept lists) or smaller [simulate] ensemble/steps\n")
    assert main(["tradeoff", "loop.toml"]) == 2
    assert "use fewer --levels or --budgets" in capsys.readouterr().err


def test_reproduce_negative_seed_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, ["reproduce", "multistep", "--seed", "-1", "--json"])
    assert code == 2 and err.count("\n") == 1 and "seed must be an integer >= 0" in err


def test_what_the_cli_forwards_is_an_option_of_that_backend() -> None:
    for name, fields in BACKEND_OPTIONS.items():
        assert set(fields) <= set(solvers.BACKENDS[name].Options.__dataclass_fields__)


def test_solve_method_and_solver_reach_the_cvxpy_backend(capsys: pytest.CaptureFixture[str], small: Path) -> None:
    runs = {}
    for extra in ([], ["--method", "conic"], ["--method", "conic", "--solver", "scs"]):
        code, out, err = run(capsys, ["solve", str(small), "--backend", "cvxpy", "--json", *extra])
        assert code == 0, err
        runs[" ".join(extra)] = json.loads(out)["backends"]["cvxpy"]
    assert [r["route"] for r in runs.values()] == ["newton", "clarabel", "scs"]
    assert runs["--method conic"]["value"] == pytest.approx(runs[""]["value"], abs=1e-6)
    code, out, _ = run(capsys, ["solve", str(small), "--method", "conic"])  # auto picks cvxpy here
    assert code == 0 and "clarabel" in out and "route" in out
    code, _, err = run(capsys, ["solve", str(small), "--method", "simplex"])
    assert code == 2 and "--method" in err


@pytest.mark.parametrize(("flags", "message"), [
    (["--backend", "cvxpy", "--starts", "3"], "pictl solve: error: --starts: an option of the casadi backend, not of "
                                              "--backend cvxpy; drop it or use --backend casadi (or all)\n"),
    (["--backend", "casadi", "--method", "newton"], "pictl solve: error: --method: an option of the cvxpy backend"),
    (["--backend", "casadi", "--solver", "scs"], "pictl solve: error: --solver: an option of the cvxpy backend"),
])
def test_solve_refuses_a_flag_the_chosen_backend_would_ignore(capsys: pytest.CaptureFixture[str], small: Path,
                                                              flags: list[str], message: str) -> None:
    code, out, err = run(capsys, ["solve", str(small), *flags])
    assert code == 2 and out == "" and err.startswith(message)


def test_solve_reports_a_backend_that_is_not_installed(
    capsys: pytest.CaptureFixture[str], small: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(solvers.app.commands, "available", lambda: {"casadi": False, "cvxpy": True})
    code, out, _ = run(capsys, ["solve", str(small), "--backend", "casadi", "--json"])
    row = json.loads(out)["backends"]["casadi"]
    assert code == 1 and row["status"] == solvers.Status.NOT_AVAILABLE == "not_available"
    assert "casadi" in row["message"] and row["value"] is None
