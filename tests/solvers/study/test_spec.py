"""Sweep spec files: grid expansion and errors naming the file and the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pictl
from pictl import LoopFileError
from solvers.study import CrossCheckTask, SimulateTask, SolveTask
from solvers.study.spec import load_spec, loads_spec

ROOT = Path(__file__).resolve().parents[3]
SOLVE3 = "kind = 'solve'\n[world]\nn = 3\nm = 1\nseeds = 2\n"

RANDOM = """
kind = "solve"
[world]
n = 3
m = [1, 2]
spectral_radius = [0.3, 0.6, 0.9]
noise = "isotropic"
seeds = 2
[objective]
state_power = [0.1, 0.2]
[solve]
backend = "cvxpy"
"""


def test_lists_are_swept_as_a_cartesian_product_in_file_order() -> None:
    spec = loads_spec(RANDOM, "s.toml")
    assert spec.kind == "solve" and spec.swept == ("m", "spectral_radius", "seed", "state_power")
    assert len(spec.tasks) == 2 * 3 * 2 * 2
    t = spec.tasks[5]  # m = 1, rho = 0.6, seed = 0, state_power = 0.2 (last key fastest)
    assert isinstance(t, SolveTask) and t.backend == "cvxpy"
    assert t.label == {"n": 3, "m": 1, "spectral_radius": 0.6, "noise": "isotropic", "seed": 0, "state_power": 0.2}
    want = pictl.random_loop(3, 1, seed=0, spectral_radius=0.6, noise="isotropic")
    np.testing.assert_array_equal(t.loop.T, want.T)
    np.testing.assert_array_equal(t.loop.V, want.V)
    assert repr(t.objective) == repr(pictl.PI() - 0.2 * pictl.StatePower())
    assert len({x.key for x in spec.tasks}) == len(spec.tasks)
    assert loads_spec(RANDOM, "s.toml").tasks[5].key == t.key  # stable across parses


def test_loop_file_world_takes_the_file_rule_and_objective() -> None:
    spec = load_spec(ROOT / "examples" / "sweeps" / "eq29_vs_optimum.toml")
    assert spec.kind == "crosscheck" and len(spec.tasks) == 20
    assert all(isinstance(t, CrossCheckTask) for t in spec.tasks)
    text = 'kind = "crosscheck"\n[world]\nfile = "../loops/underactuated.toml"\n[crosscheck]\nbackends = ["cvxpy"]\n'
    spec = loads_spec(text, ROOT / "examples" / "sweeps" / "x.toml")
    (t,) = spec.tasks
    assert t.rule.name == "eq29" and t.options == {"backends": ("cvxpy",)}
    assert repr(t.objective) == repr(pictl.PI() - 0.1 * pictl.StatePower())
    sim = loads_spec('kind = "simulate"\n[world]\nn = 2\nm = 2\nseeds = [4, 5]\n[rule]\nname = "eq29"\neps = 0.01\n'
                     'lam = [0.001, 0.002]\n[simulate]\nsteps = 100\nmodel = "true"\n', "sim.toml")
    assert [type(t) for t in sim.tasks] == [SimulateTask] * 4 and sim.tasks[1].label["lam"] == 0.002


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (SOLVE3 + "", r"s\.toml: \[objective\]: missing table"),
        ("kind = 'fit'\n", r"s\.toml: kind: expected one of solve, crosscheck, simulate, got the string 'fit'"),
        ("[world]\nn = 3\n", r"s\.toml: kind: missing key"),
        ("kind = 'solve'\n[objective]\n", r"\[world\]: missing table"),
        ("kind = 'solve'\n[world]\nn = 'x'\nm = 1\nseeds = 2\n[objective]\n",
         r"\[world\] n: expected an integer >= 1, got the string 'x'"),
        (SOLVE3 + "spectral_radius = [0.5, -1]\n[objective]\n",
         r"\[world\] spectral_radius: expected a number >= 0, got -1"),
        ("kind = 'solve'\n[world]\nn = 3\nm = 1\nseeds = []\n[objective]\n", r"\[world\] seeds: an empty list"),
        (SOLVE3 + "[objective]\nstate_power = [[0.1]]\n",
         r"\[objective\] state_power: expected a scalar or a list of scalars"),
        (SOLVE3 + "colour = 1\n[objective]\n", r"\[world\] colour: unknown key"),
        ("kind = 'solve'\n[world]\nn = 3\nm = 1\n[objective]\n", r"\[world\] seeds: missing key"),
        ("kind = 'solve'\n[world]\nfile = 'a.toml'\nn = 3\n[objective]\n", r"\[world\] n: not used with file"),
        (SOLVE3 + "[objective]\n[crosscheck]\n", r"\[crosscheck\]: table not used"),
        ("kind = 'crosscheck'\n[world]\nn = 3\nm = 1\nseeds = 2\n", r"\[rule\]: missing table"),
        ("kind = 'crosscheck'\n[world]\nn = 3\nm = 1\nseeds = 2\n[rule]\nname = 'eq29'\neps = 0.01\n",
         r"s\.toml: \[rule\]: .*lam"),
        ("kind = 'solve'\n[world]\nfile = 'missing.toml'\n[objective]\n",
         r"\[world\] file: .*missing\.toml: cannot read"),
        (SOLVE3 + "noise = 'pink'\n[objective]\n",
         r"\[world\] noise: expected one of 'anisotropic', 'isotropic', got the string 'pink'"),
        ("kind = 'solve'\n[world]\nn = 3\nm = 1\nseeds = 1001\n[objective]\nstate_power = " + str(list(range(1, 1001)))
         + "\n", r"grid: 1001000 grid points"),
        ("kind = 'solve'\n[world\n", r"s\.toml: not valid TOML"),
    ],
)
def test_spec_errors_name_the_file_and_the_key(text: str, match: str) -> None:
    with pytest.raises(LoopFileError, match=match):
        loads_spec(text, "s.toml")


def test_unreadable_spec_file(tmp_path: Path) -> None:
    with pytest.raises(LoopFileError, match=r"nope\.toml: cannot read the spec file"):
        load_spec(tmp_path / "nope.toml")
