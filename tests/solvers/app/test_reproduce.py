"""``pictl reproduce``: the cases' numbers against the library, the report and its figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pictl
from pictl import cases
from solvers.app import reproduce
from solvers.app._report_paper import multistep_maxima
from solvers.app.cli import main

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def core_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[reproduce.CaseResult]]:
    out = tmp_path_factory.mktemp("report")
    results = reproduce.run_cases(["oscillator", "resonance", "magic-circle", "multistep"], out)
    reproduce.write_report(results, out, 0.0)
    return out, results


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return json.loads(captured.out)


def test_magic_circle_json_matches_library(capsys: pytest.CaptureFixture[str]) -> None:
    data = _json(capsys, ["reproduce", "magic-circle", "--json"])
    rows = data["magic_circle"]
    assert [r["omega"] for r in rows] == [0.5, 1.0]
    for r in rows:
        for key in ("omega", "phi_star", "pi_star", "eig_M", "eig_P", "paper_phi_star"):
            assert key in r
        o = cases.magic_circle_optimum(r["omega"], 0.2, 0.1)
        assert r["phi_star"] == pytest.approx(o.phi_star, abs=1e-9)
        assert r["pi_star"] == pytest.approx(o.pi_star, abs=1e-12)
        assert r["eig_M"] == pytest.approx(list(o.eig_M), abs=1e-12)
        assert r["eig_P"] == pytest.approx(list(o.eig_P), abs=1e-9)
        assert len(r["eig_M"]) == 2 and len(r["eig_P"]) == 2
    assert rows[0]["paper_phi_star"] == 0.52 and rows[1]["paper_phi_star"] == 1.15
    assert rows[0]["phi_star"] == pytest.approx(-0.52, abs=0.005)
    assert rows[0]["eig_P"] == pytest.approx([0.87, 0.49], abs=0.005)
    assert rows[1]["phi_star"] == pytest.approx(-1.09, abs=0.005)
    assert rows[1]["eig_P"] == pytest.approx([0.46, 0.89], abs=0.005)
    sweep = data["magic_circle_sweep"]
    omegas = [p["omega"] for p in sweep["points"]]
    assert min(omegas) > -np.pi / 3 and max(omegas) < np.pi / 3 and 0.0 not in omegas
    devs = [p["frequency_deviation"] for p in sweep["points"]]
    assert sweep["max_deviation"] == pytest.approx(max(devs)) and max(devs) < 0.05
    p = sweep["points"][3]
    assert p["frequency_deviation"] == pytest.approx(
        cases.magic_circle_optimum(p["omega"]).frequency_deviation, abs=1e-8
    )


def test_multistep_json_maxima(capsys: pytest.CaptureFixture[str]) -> None:
    data = _json(capsys, ["reproduce", "multistep", "--json"])
    ms = data["multistep"]
    assert [e["tau"] for e in ms] == [1, 2, 3, 4]
    counts = {e["tau"]: (sum(x["global"] for x in e["maxima"]), sum(not x["global"] for x in e["maxima"])) for e in ms}
    assert counts == {1: (1, 0), 2: (2, 0), 3: (2, 1), 4: (2, 2)}  # the Fig. 2 caption for tau = 3, 4
    for e in ms:
        for x in e["maxima"]:
            assert set(x) >= {"phi", "pi", "global"}
            assert 0.0 < x["phi"] < np.pi
            # located to 1e-4 in phi: no higher value on a fine grid within +-2e-3 of it
            fine = np.linspace(x["phi"] - 2e-3, x["phi"] + 2e-3, 4001)
            vals = cases.random_world_landscape(fine, 0.8, 0.05, e["tau"])
            assert abs(fine[int(np.argmax(vals))] - x["phi"]) < 1e-4
            assert x["pi"] == pytest.approx(
                float(cases.random_world_landscape(x["phi"], 0.8, 0.05, e["tau"])), abs=1e-14
            )
    globals_ = [min(x["phi"] for x in e["maxima"] if x["global"]) for e in ms]
    assert globals_ == sorted(globals_, reverse=True)  # frequency of the global maxima decreases with tau
    assert ms[0]["maxima"][0]["phi"] == pytest.approx(np.pi / 2, abs=1e-6)
    # the global maxima are certified by branch and bound (backend bnb); every maximum has its basin
    for e in ms:
        assert e["certified"] and 0.0 <= e["gap"] <= e["tol"] * max(1.0, abs(e["bound"]))
        assert all(x["basin"] is not None and x["certified"] == x["global"] for x in e["maxima"])
        assert all(x["certified_local"] and x["basin_bound"] >= x["pi"] - 1e-12 for x in e["maxima"])


def test_multistep_maxima_function_is_symmetric() -> None:
    mx = multistep_maxima(3, 0.8, 0.05)
    phis = sorted(x["phi"] for x in mx)
    assert phis[0] + phis[-1] == pytest.approx(np.pi, abs=1e-6)


def test_core_cases_json_keys(core_report: tuple[Path, list[reproduce.CaseResult]]) -> None:
    _, results = core_report
    payload = reproduce.results_json(results)
    for key in ("oscillator", "resonance", "magic_circle", "magic_circle_sweep", "multistep", "comparisons"):
        assert key in payload
    json.dumps(payload, allow_nan=False)
    for row in payload["oscillator"]:
        assert [m["phi"] for m in row["maxima"]] == pytest.approx([np.pi / 2, 3 * np.pi / 2], abs=1e-5)
        assert [m["phi"] for m in row["minima"]] == pytest.approx([0.0, np.pi], abs=1e-5)
    for r in payload["resonance"]["runs"]:
        assert r["phi_star"] == pytest.approx(r["omega"], abs=1e-6)
        assert r["pi_star"] == pytest.approx(-np.log(1 - r["mu_star"]), abs=1e-10)
        assert r["paper_pi_star"] == pytest.approx(r["pi_star"] / 2)


def test_every_difference_is_explained(core_report: tuple[Path, list[reproduce.CaseResult]]) -> None:
    _, results = core_report
    flagged = {(r.name, c.quantity) for r in results for c in r.comparisons if not c.agrees}
    for r in results:
        assert r.skipped is None and r.comparisons
        for c in r.comparisons:
            if not c.agrees:
                assert len(c.note) > 20, c
    names = {q for _, q in flagged}
    assert any("phi* at omega = 0.5" in q for q in names)  # the sign convention of Sec 4.3
    assert any("Eq. 26" in q for q in names)  # per-dimension PI
    assert any("omega = 1.0" in q for q in names)


def test_report_and_figures_written(core_report: tuple[Path, list[reproduce.CaseResult]]) -> None:
    out, results = core_report
    text = (out / "report.md").read_text()
    for r in results:
        assert r.title in text
        assert r.figure is not None and r.figure.exists()
        data = r.figure.read_bytes()
        assert data.startswith(PNG) and len(data) > 20_000
        assert f"]({r.figure.name})" in text
    assert "## Errata" in text and "0.508176" in text and "1.579126" in text
    assert "**DIFFERS**" in text
    # the tables are valid markdown: every row has as many cells as the header
    for line in text.splitlines():
        if line.startswith("| ") and "quantity" not in line and "---" not in line and "case |" not in line:
            cells = [c for c in line.replace("\\|", "").split("|")[1:-1]]
            assert len(cells) in (5, 6), line


def test_unknown_case_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "nonsense", "--json"]) == 2
    err = capsys.readouterr().err
    assert "nonsense" in err and "magic-circle" in err and "Traceback" not in err


def test_errata_counterexample_is_live() -> None:
    R = np.array([[0.5, 0.8], [0.0, 0.3]])
    assert pictl.predictive_information(R, np.eye(2)) == pytest.approx(0.508176, abs=1e-6)


def test_learning_json_matches_library(capsys: pytest.CaptureFixture[str]) -> None:

    data = _json(capsys, ["reproduce", "learning", "--json"])
    got = data["learning"]
    rec = pictl.paper.sec6_learning(n=2, eps=0.01, lam=0.002, seed=0)
    assert got["gamma"] == pytest.approx(1 - 0.002 / 0.01)
    assert got["pi_final"] == pytest.approx(rec.pi_final, abs=1e-12)
    assert got["pi_predicted"] == pytest.approx(np.log(5.0), abs=1e-12)  # (n/2) ln(eps/lam), n = 2
    assert got["pi_final"] == pytest.approx(got["pi_predicted"], abs=1e-8)
    assert got["paper_pi"] == pytest.approx(0.5 * np.log(5.0))
    assert got["rrt_eigenvalues"] == pytest.approx([0.8, 0.8], abs=1e-8)
    sweep = {r["m"]: r for r in data["learning_sweep"]}
    assert sweep[0.5]["phi_final"] == pytest.approx(np.pi / 2, abs=1e-3)
    assert sweep[0.0]["phi_final"] == pytest.approx(sweep[0.0]["phi_start"], abs=1e-9)
    paths = data["learning_resonance"]["paths"]
    omega = data["learning_resonance"]["omega"]
    assert paths["fixed_gain"]["phi_final"] == pytest.approx(omega, abs=1e-6)
    assert paths["weight_decay"]["phi_final"] == pytest.approx(omega, abs=1e-6)
    assert paths["state_power"]["phi_final"] < omega - 0.1
    assert paths["weight_decay_small"]["reason"] == "diverged"
    flagged = [c for c in data["comparisons"]["learning"] if c["verdict"] == "differs"]
    assert len(flagged) == 1 and "per dimension" in flagged[0]["note"]


def test_crosscheck_case_and_figures(tmp_path: Path) -> None:
    results = reproduce.run_cases(["learning", "crosscheck"], tmp_path)
    for r in results:
        assert r.skipped is None, r.skipped
        assert r.figure is not None and r.figure.read_bytes().startswith(PNG)
    verdicts = {row["label"]: row["verdict"] for row in results[1].data["crosscheck"]}
    full, under, wd = verdicts.values()
    assert full in ("global optimum", "local optimum") and under == "not stationary" and wd == "local optimum"
    row = results[1].data["crosscheck"][1]
    assert row["optimum_value"] > row["rule_value"] + 0.05 and row["optimum_certified"]


def test_lqr_case_puts_the_lqr_gain_beside_the_pi_optimum(tmp_path: Path) -> None:
    (r,) = reproduce.run_cases(["lqr"], tmp_path)
    assert r.skipped is None and len(r.comparisons) == 10 and r.n_differences == 0
    assert r.figure is not None and r.figure.read_bytes().startswith(PNG)
    rows = {e["loop"]: e for e in r.data["lqr"]}
    under = rows["Sec 6 under-actuated loop n = 3, m = 1"]
    assert under["lqr"]["pi"] == pytest.approx(0.60345, abs=1e-5)
    assert under["lqr"]["state_power"] == pytest.approx(4.65505, abs=1e-5)
    state, motor = under["state_budget"], under["motor_budget"]
    assert state["certified"] and state["optimum"]["pi"] == pytest.approx(0.6059, abs=1e-4)
    assert motor["optimum"]["pi"] == pytest.approx(1.5242, abs=1e-4)
    joint = rows["continuous-time damped joint (README), dt = 0.1 s"]
    assert joint["state_budget"]["optimum"]["pi"] > joint["lqr"]["pi"] + 0.19
    t0 = rows["Sec 4.1 random world T = 0, D = diag(0.5, 1.5) + motor noise"]
    assert t0["C_lqr"] == [[0.0, 0.0], [0.0, 0.0]] and "only feasible controller" in r.comparisons[0].note


@pytest.mark.parametrize("seed", [-1, "x", 1.5])
def test_bad_seed_is_invalid_parameter(seed) -> None:

    with pytest.raises(pictl.InvalidParameterError, match="seed"):
        reproduce.run_cases(["multistep"], None, seed=seed)
