"""What the layout of solvers/ establishes (issue 8), checked on the source so it cannot rot."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

SOLVERS = Path(__file__).resolve().parents[2] / "solvers"


def _modules() -> dict[str, ast.Module]:
    out = {}
    for path in sorted(SOLVERS.rglob("*.py")):
        name = ".".join(path.relative_to(SOLVERS.parent).with_suffix("").parts).removesuffix(".__init__")
        out[name] = ast.parse(path.read_text(encoding="utf-8"))
    return out


def _imported(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        return [node.module]
    return []


def test_nothing_outside_the_app_imports_it() -> None:
    for name, tree in _modules().items():
        if name.startswith("solvers.app"):
            continue
        for node in ast.walk(tree):
            for mod in _imported(node):
                assert not mod.startswith("solvers.app"), f"{name} imports {mod}"


def test_function_local_imports_of_project_modules_are_few_and_lazy() -> None:
    local = []
    for name, tree in _modules().items():
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    local += [(name, m) for m in _imported(node) if m.split(".")[0] in ("pictl", "solvers")]
    # casadi backend -> its solve module (casadi); pictl learn/reproduce -> figures (matplotlib)
    assert sorted(local) == [
        ("solvers.app.commands", "solvers.app.figures"),
        ("solvers.app.commands", "solvers.app.reproduce"),
        ("solvers.casadi.backend", "solvers.casadi.solve"),
    ]


def test_no_module_over_600_lines() -> None:
    for path in SOLVERS.rglob("*.py"):
        assert len(path.read_text(encoding="utf-8").splitlines()) <= 600, path


def test_imports_stay_light() -> None:
    code = (
        "import sys, json, solvers, solvers.casadi, solvers.convex, solvers.app.cli; "
        "print(json.dumps(sorted(m for m in ('casadi', 'cvxpy', 'matplotlib', 'rich', 'dask') if m in sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert json.loads(out) == []
