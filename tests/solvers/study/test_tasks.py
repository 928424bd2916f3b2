"""Task hashes are stable across processes; import solvers does not import dask or pyarrow; results pickle."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np

import pictl
import solvers
from pictl import learning
from solvers.study import CrossCheckTask, PITask, SolveTask, task_hash

ROOT = Path(__file__).resolve().parents[3]
OBJ = pictl.PI() - 0.1 * pictl.StatePower()

CHILD = """
import sys, pictl, solvers
from pictl import learning
from solvers.study import CrossCheckTask, SolveTask
loop = pictl.random_loop(3, 1, seed=7)
obj = pictl.PI() - 0.1 * pictl.StatePower()
print(SolveTask(loop, obj, "cvxpy").key, CrossCheckTask(loop, learning.eq29(eps=0.01, lam=0.002)).key)
print(sorted(m for m in sys.modules if m.startswith(("dask", "distributed", "pyarrow"))))
"""


def test_hash_is_stable_across_processes_and_import_is_light() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONHASHSEED": "123"}
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env, check=True).stdout
    keys, mods = out.strip().splitlines()
    loop = pictl.random_loop(3, 1, seed=7)
    here = f"{SolveTask(loop, OBJ, 'cvxpy').key} {CrossCheckTask(loop, learning.eq29(eps=0.01, lam=0.002)).key}"
    assert keys == here
    assert mods == "[]"


def test_hash_tells_inputs_apart_but_not_labels() -> None:
    loop = pictl.random_loop(3, 1, seed=7)
    base = SolveTask(loop, OBJ, "cvxpy")
    assert SolveTask(loop, OBJ, "cvxpy", label={"seed": 7}).key == base.key
    assert SolveTask(loop, pictl.PI() - 0.1000001 * pictl.StatePower(), "cvxpy").key != base.key
    assert SolveTask(loop, OBJ, "casadi").key != base.key
    assert SolveTask(loop, OBJ, "cvxpy", constraints=[pictl.StatePower() <= 2.0]).key != base.key
    assert SolveTask(pictl.random_loop(3, 1, seed=8), OBJ, "cvxpy").key != base.key
    assert PITask(loop, np.zeros((1, 3))).key != PITask(loop, np.zeros((1, 3)), tau=2).key
    assert task_hash("x", {"a": 1}) != task_hash("x", {"a": 1.0})  # ints and floats are different inputs


def test_results_and_tasks_pickle() -> None:
    loop = pictl.random_loop(3, 1, seed=7)
    t = SolveTask(loop, OBJ, "cvxpy")
    r = t.run()
    r2 = pickle.loads(pickle.dumps(r))
    assert r2.status is solvers.Status.OPTIMAL and r2.value == r.value
    assert pickle.loads(pickle.dumps(t)).key == t.key
