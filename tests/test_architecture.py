"""The layering that ARCHITECTURE.md promises, checked on the source tree so it cannot rot.

- ``pictl`` never imports ``solvers``;
- no module-level import cycle among project modules;
- the application package ``solvers.app`` is imported by nothing outside it;
- ``import pictl`` and ``import solvers`` load no heavy optional package;
- at most a handful of function-local imports of project modules, and no module over 600 lines.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pictl", "solvers")
HEAVY = ("casadi", "cvxpy", "clarabel", "matplotlib", "rich", "dask", "distributed", "pyarrow", "control")
MAX_LOCAL_IMPORTS = 8
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


MODULES = _modules()


def _resolve(module: str, level: int, current: str, is_pkg: bool) -> str:
    if level == 0:
        return module
    base = current.split(".") if is_pkg else current.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join([*base, module] if module else base)


def _targets(node: ast.Import | ast.ImportFrom, current: str) -> Iterator[str]:
    """Project modules that this import statement loads (the modules themselves, not parents)."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            if alias.name.split(".")[0] in PACKAGES:
                yield alias.name
        return
    is_pkg = MODULES.get(current, Path()).name == "__init__.py"
    base = _resolve(node.module or "", node.level, current, is_pkg)
    if base.split(".")[0] not in PACKAGES:
        return
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        yield sub if sub in MODULES else base


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _module_level_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    stack: list[ast.stmt] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If) and not _is_type_checking(node):
            stack.extend(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            stack.extend(node.body + node.orelse + node.finalbody)
            for h in node.handlers:
                stack.extend(h.body)


def _local_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import | ast.ImportFrom):
                    yield node


def _trees() -> dict[str, ast.Module]:
    return {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}


TREES = _trees()


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {name: set() for name in MODULES}
    for name, tree in TREES.items():
        for node in _module_level_imports(tree):
            graph[name].update(t for t in _targets(node, name) if t in MODULES and t != name)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_pictl_never_imports_solvers() -> None:
    offenders = []
    for name, tree in TREES.items():
        if not name.startswith("pictl"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                if any(m.split(".")[0] == "solvers" for m in mods):
                    offenders.append(f"{name}:{node.lineno}")
    assert offenders == []


def test_no_module_level_import_cycles() -> None:
    assert _cycles(_graph()) == []


def test_app_package_is_imported_by_nothing_else() -> None:
    offenders = []
    for name, tree in TREES.items():
        if name == "solvers.app" or name.startswith("solvers.app."):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                if any(t == "solvers.app" or t.startswith("solvers.app.") for t in _targets(node, name)):
                    offenders.append(f"{name}:{node.lineno}")
    assert "solvers.app" in MODULES
    assert offenders == []


def test_a_backend_never_imports_another_backend() -> None:
    # issue 18, item 4: shared routes live beside the backends (solvers/_local.py, ...), so a
    # backend works whether or not the others are installed
    backends = ("solvers.casadi", "solvers.convex", "solvers.bnb")
    offenders = []
    for name, tree in TREES.items():
        own = next((b for b in backends if name == b or name.startswith(b + ".")), None)
        if own is None:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                for t in _targets(node, name):
                    if any(t == b or t.startswith(b + ".") for b in backends if b != own):
                        offenders.append(f"{name}:{node.lineno} imports {t}")
    assert offenders == []


def test_nothing_outside_pictl_imports_a_private_pictl_module() -> None:
    # issue 18, item 5: the checks, displays and axes helpers other packages use are public
    # (pictl.checks, pictl.display); tests aside, pictl._* is pictl's own
    offenders = []
    files = [p for d in ("solvers", "examples", "bench", "docs") for p in sorted((ROOT / d).rglob("*.py"))]
    for path in files:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
                if node.module == "pictl":  # from pictl import _errors
                    names += [f"pictl.{a.name}" for a in node.names]
            for name in names:
                parts = name.split(".")
                if parts[0] == "pictl" and any(part.startswith("_") for part in parts[1:]):
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {name}")
    assert offenders == []


def test_few_function_local_project_imports() -> None:
    found = [
        f"{name}:{node.lineno}"
        for name, tree in TREES.items()
        for node in _local_imports(tree)
        if any(True for _ in _targets(node, name))
    ]
    assert len(found) <= MAX_LOCAL_IMPORTS, found


def test_no_module_over_600_lines() -> None:
    long = {name: n for name, path in MODULES.items() if (n := len(path.read_text().splitlines())) > MAX_LINES}
    assert long == {}


@pytest.mark.parametrize("package", ["pictl", "solvers"])
def test_import_loads_no_heavy_package(package: str) -> None:
    code = (
        f"import sys, {package}\n"
        f"heavy = {HEAVY!r}\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout


def test_backend_and_app_modules_load_no_heavy_package_at_import() -> None:
    # The backends load casadi/cvxpy only when a solve runs; the command line only when a command needs them.
    code = (
        "import sys, solvers.casadi, solvers.convex, solvers.app.cli\n"
        f"heavy = {HEAVY!r}\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.parametrize("modules", ["pictl", "pictl, solvers, solvers.app.cli"])
def test_import_loads_no_scipy_stats_optimize_or_special(modules: str) -> None:
    # scipy.stats alone took seconds of `pictl --help` on a busy machine (issue 19); scipy.optimize
    # (the solvers' routes) and scipy.special (the estimator's quantiles) load where they are used
    code = (f"import sys, {modules}\n"
            "print(sorted(m for m in ('scipy.stats', 'scipy.optimize', 'scipy.special') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout


def test_import_pictl_defers_scipy_linalg_until_first_use() -> None:
    # issue 19, item 7: scipy.linalg (and numpy.testing, f2py and importlib.metadata under it) was
    # half of `pictl --help`; the core loads it lazily (lazy_loader) and the first use loads it
    code = ("import sys, pictl, solvers, solvers.app.cli\n"
            "print('scipy.linalg._fblas' in sys.modules)\n"
            "loop = pictl.random_loop(4, 2, seed=0, spectral_radius=0.5)\n"
            "pictl.PI().value(loop, loop.V.T * 0.0)\n"
            "print('scipy.linalg._fblas' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, check=True,
                         cwd=ROOT)
    assert out.stdout.split() == ["False", "True"], out.stdout + out.stderr


def test_no_merge_or_editor_leftovers_are_tracked() -> None:
    files = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT).stdout.split()
    if not files:  # not a git checkout (an unpacked sdist): nothing to check
        return
    left = [f for f in files if f.endswith((".orig", ".rej", "~"))]
    assert not left, f"merge or editor leftovers tracked: {left}"


def test_every_error_class_is_exported() -> None:
    import pictl
    from pictl import _errors

    classes = {n for n, v in vars(_errors).items() if isinstance(v, type) and issubclass(v, Exception)}
    assert classes <= set(pictl.__all__), sorted(classes - set(pictl.__all__))
    assert all(getattr(pictl, n) is getattr(_errors, n) for n in classes)
