"""Sweep spec files: a TOML description of a study, expanded into :mod:`solvers.study.tasks`.

A spec names the world (a loop file, or a random family drawn with
:func:`pictl.random_loop`), what to do with it (``kind``), and the grid: **any scalar
key given as a list is swept**, all lists together as a Cartesian product::

    title = "Eq. 29 against the certified optimum"
    kind = "crosscheck"                 # "solve", "crosscheck" or "simulate"

    [world]                             # a random family ...
    n = 3
    m = 1
    spectral_radius = [0.3, 0.6, 0.9]   # swept
    noise = "isotropic"                 # or "anisotropic"
    motor_noise = 0.0
    seeds = 20                          # seeds 0..19 (or a list of seeds, or seed = ...)
    # file = "../loops/underactuated.toml"   ... or a loop file (relative to this spec)

    [objective]                         # K = PI(tau) - weights * penalties (Eq. 16, 28, 36), as in loop files
    pi_tau = 1
    state_power = 0.1

    [rule]                              # crosscheck and simulate: a learning rule (Sec 6)
    name = "eq29"
    eps = 0.01
    lam = 0.002

    [crosscheck]                        # options of the kind: solvers.crosscheck(...)
    backends = ["cvxpy"]
    max_steps = 60000

``[solve]`` takes ``backend`` and the options of :func:`solvers.maximize`; ``[simulate]``
those of :func:`pictl.learning.simulate` (``steps``, ``ensemble``, ``seed``, ``model``, ...),
started from ``C = 0``. With ``[world] file``, the file's ``[objective]`` (and budgets) and
``[rule]`` are used where the spec has none. Each task's ``label`` holds the world's
parameters and the swept values, which become columns of the Parquet store.

Every problem is a :class:`pictl.LoopFileError` naming the file and the key.
"""

from __future__ import annotations

import inspect
import itertools
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pictl import (
    PI,
    LinearLoop,
    LoopFileError,
    MotorPower,
    Objective,
    PictlError,
    StatePower,
    WeightDecay,
    load_loop,
    random_loop,
)
from pictl.checks import describe, is_number
from pictl.learning import SimulationOptions, make_rule, simulate
from pictl.loopfile import build_rule
from solvers._registry import choose
from solvers.study.tasks import CrossCheckTask, SimulateTask, SolveTask, Task

__all__ = ["SweepSpec", "load_spec", "loads_spec", "KINDS", "MAX_POINTS"]

#: What a spec can ask for.
KINDS: tuple[str, ...] = ("solve", "crosscheck", "simulate")
#: Largest grid a spec may expand to.
MAX_POINTS = 1_000_000

_TOP = {"title", "description", "kind", "world", "objective", "rule", *KINDS}
_LIST_VALUED = {("crosscheck", "backends")}  # keys whose value is itself a list (swept only as a list of lists)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed spec file.

    Attributes
    ----------
    path : Path
    title : str
    kind : str
        One of :data:`KINDS`.
    swept : tuple of str
        Label names of the swept keys, in file order.
    tasks : tuple of Task
        One task per grid point, in the order of the Cartesian product (last key fastest).
    """

    path: Path
    title: str
    kind: str
    swept: tuple[str, ...]
    tasks: tuple[Task, ...]


# -- value checks: each returns the checked value or raises _Bad -----------------------------


class _Bad(Exception):
    """A value check failed (turned into a LoopFileError naming file and key)."""


def _int(lo: int | None) -> Callable[[object], int]:
    def check(x: object) -> int:
        if not is_number(x) or not np.isfinite(float(x)) or not float(x).is_integer():  # type: ignore[arg-type]
            raise _Bad(f"expected an integer{'' if lo is None else f' >= {lo}'}, got {describe(x)}")
        v = int(x)  # type: ignore[call-overload]
        if lo is not None and v < lo:
            raise _Bad(f"expected an integer >= {lo}, got {v}")
        return v

    return check


def _real(lo: float | None, strict: bool = False) -> Callable[[object], float]:
    def check(x: object) -> float:
        what = "a number" if lo is None else f"a number {'>' if strict else '>='} {lo:g}"
        if not is_number(x) or not np.isfinite(float(x)):  # type: ignore[arg-type]
            raise _Bad(f"expected {what}, got {describe(x)}")
        v = float(x)  # type: ignore[arg-type]
        if lo is not None and (v < lo or (strict and v == lo)):
            raise _Bad(f"expected {what}, got {v:g}")
        return v

    return check


def _choice(*options: str) -> Callable[[object], str]:
    def check(x: object) -> str:
        if isinstance(x, str) and x in options:
            return x
        raise _Bad(f"expected one of {', '.join(map(repr, options))}, got {describe(x)}")

    return check


def _string(x: object) -> str:
    if isinstance(x, str):
        return x
    raise _Bad(f"expected a string, got {describe(x)}")


def _boolean(x: object) -> bool:
    if isinstance(x, bool):
        return x
    raise _Bad(f"expected true or false, got {describe(x)}")


def _scalar(x: object) -> Any:
    if isinstance(x, (bool, str)) or is_number(x):
        return x
    raise _Bad(f"expected a number, string or boolean, got {describe(x)}")


def _strings(x: object) -> tuple[str, ...]:
    if isinstance(x, list) and x and all(isinstance(v, str) for v in x):
        return tuple(x)
    raise _Bad(f"expected a non-empty list of strings, got {describe(x)}")


def _backends(x: object) -> tuple[str, ...]:
    names = _strings(x)
    for b in names:
        if b not in ("casadi", "cvxpy"):
            raise _Bad(f"expected a list naming 'casadi' and/or 'cvxpy', got {b!r}")
    return names


_SCHEMA: dict[str, dict[str, Callable[[object], Any]]] = {
    "world": {
        "file": _string, "n": _int(1), "m": _int(1), "spectral_radius": _real(0.0),
        "noise": _choice("anisotropic", "isotropic"), "motor_noise": _real(0.0), "seed": _int(0), "seeds": _int(1),
    },
    "objective": {
        "pi_tau": _int(1), "state_power": _real(0.0), "motor_power": _real(0.0), "weight_decay": _real(0.0),
        "state_power_budget": _real(0.0, strict=True), "motor_power_budget": _real(0.0, strict=True),
    },
    "rule": {"name": _choice("eq27", "eq29", "eq30", "eq31", "eq32", "gradient", "frozen"), "eps": _real(0.0, True),
             "lam": _real(0.0)},
    "solve": {"backend": _choice("auto", "casadi", "cvxpy"), "starts": _int(1), "seed": _int(None)},
    "crosscheck": {"backends": _backends, "starts": _int(1), "seed": _int(None), "tol": _real(0.0, True),
                   "fixed_point_tol": _real(0.0, True), "max_steps": _int(1), "time_limit": _real(0.0, True),
                   "random_starts": _int(0)},
    "simulate": {"steps": _int(0), "ensemble": _int(1), "seed": _int(None), "model": _choice("rls", "true"),
                 "forgetting": _real(0.0, True), "saturate": _boolean, "record_every": _int(1),
                 "check_every": _int(1), "warmup": _int(0), "model_delta": _real(0.0, True)},
}
#: The keyword defaults of :func:`pictl.learning.simulate`, which a ``[simulate]`` table overrides.
_SIMULATE_DEFAULTS = {k: p.default for k, p in inspect.signature(simulate).parameters.items()
                      if p.default is not inspect.Parameter.empty}
_OPEN = {"solve"}  # sections whose unknown scalar keys pass through as options (the backend checks them)


class _Reader:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.checked: set[tuple[str, tuple[tuple[str, str], ...]]] = set()

    def fail(self, where: str, what: str) -> LoopFileError:
        return LoopFileError(f"{self.path}: {where}: {what}")

    def check(self, section: str, key: str, value: object) -> Any:
        at = f"[{section}] {key}"
        check = _SCHEMA[section].get(key)
        if check is None:
            if section not in _OPEN:
                raise self.fail(at, f"unknown key; expected one of {', '.join(_SCHEMA[section])}")
            check = _scalar
        try:
            return check(value)
        except _Bad as exc:
            raise self.fail(at, str(exc)) from None

    def axes(self, data: Mapping[str, Any]) -> list[tuple[str, str, list[Any]]]:
        """(section, key, values) of every key, in file order; scalars are axes of length one."""
        out: list[tuple[str, str, list[Any]]] = []
        for section in ("world", "objective", "rule", *KINDS):
            tab = data.get(section)
            if tab is None:
                continue
            if not isinstance(tab, Mapping):
                raise self.fail(f"[{section}]", f"expected a table, got {describe(tab)}")
            for key, value in tab.items():
                at = f"[{section}] {key}"
                listy = (section, key) in _LIST_VALUED
                if isinstance(value, list) and (not listy or (value and all(isinstance(v, list) for v in value))):
                    if not value:
                        raise self.fail(at, "an empty list sweeps nothing; give a value or a non-empty list")
                    if key == "seeds" and section == "world":
                        vals = [self.check(section, "seed", v) for v in value]
                        out.append((section, "seed", vals))
                        continue
                    for v in value:
                        if isinstance(v, (list, Mapping)) and not listy:
                            raise self.fail(at, f"expected a scalar or a list of scalars to sweep, got {describe(v)} "
                                            "inside the list")
                    out.append((section, key, [self.check(section, key, v) for v in value]))
                elif isinstance(value, Mapping):
                    raise self.fail(at, f"expected a scalar or a list of scalars to sweep, got {describe(value)}")
                elif key == "seeds" and section == "world":
                    out.append((section, "seed", list(range(self.check(section, key, value)))))
                else:
                    out.append((section, key, [self.check(section, key, value)]))
        return out

    def parse(self, data: Mapping[str, Any]) -> SweepSpec:
        for key in data:
            if key not in _TOP:
                raise self.fail(key, f"unknown key or table; expected one of {', '.join(sorted(_TOP))}")
        title = data.get("title", self.path.stem)
        if not isinstance(title, str):
            raise self.fail("title", f"expected a string, got {describe(title)}")
        kind = data.get("kind")
        if kind is None:
            raise self.fail("kind", f"missing key; expected one of {', '.join(KINDS)}")
        if not isinstance(kind, str) or kind not in KINDS:
            raise self.fail("kind", f"expected one of {', '.join(KINDS)}, got {describe(kind)}")
        for other in KINDS:
            if other != kind and other in data:
                raise self.fail(f"[{other}]", f"table not used by kind = {kind!r}; rename it [{kind}] or remove it")
        if "world" not in data:
            raise self.fail("[world]", "missing table; give a loop file (file = ...) or a random family (n, m, seeds)")
        axes = self.axes(data)
        world_keys = {k for s, k, _ in axes if s == "world"}
        if "seeds" in data["world"] and "seed" in data["world"]:
            raise self.fail("[world] seeds", "give either seeds (a count or a list) or seed, not both")
        if "file" in world_keys:
            extra = sorted(world_keys - {"file"})
            if extra:
                raise self.fail(f"[world] {extra[0]}", "not used with file = ...: the loop file defines the world")
        else:
            for req in ("n", "m"):
                if req not in world_keys:
                    raise self.fail(f"[world] {req}", "missing key; a random family needs n and m (or give file = ...)")
            if "seed" not in world_keys:
                raise self.fail("[world] seeds", "missing key; give seeds = N (seeds 0..N-1) or a list of seeds")
        if kind in ("crosscheck", "simulate") and "rule" not in data and "file" not in world_keys:
            raise self.fail("[rule]", f"missing table; kind = {kind!r} needs a learning rule, e.g. [rule] name = "
                            "\"eq29\", eps = 0.01, lam = 0.002")
        if kind == "solve" and "objective" not in data and "file" not in world_keys:
            raise self.fail("[objective]", "missing table; kind = 'solve' needs an objective, e.g. [objective] "
                            "pi_tau = 1, state_power = 0.1")
        if "rule" in data and "name" not in data["rule"]:
            raise self.fail("[rule] name",
                            "missing key; expected one of eq27, eq29, eq30, eq31, eq32, gradient, frozen")
        if kind == "simulate" and "steps" not in data.get("simulate", {}):
            raise self.fail("[simulate] steps", "missing key; the number of learning steps")
        size = 1
        for _, _, vals in axes:
            size *= len(vals)
        if size > MAX_POINTS:
            raise self.fail("grid", f"{size} grid points; at most {MAX_POINTS} (split the study into several specs)")
        names = self.label_names(axes)
        swept = tuple(names[(s, k)] for s, k, v in axes if len(v) > 1)
        loops: dict[tuple[Any, ...], tuple[LinearLoop, Any]] = {}
        tasks = []
        for combo in itertools.product(*(vals for _, _, vals in axes)):
            point: dict[str, dict[str, Any]] = {}
            label: dict[str, Any] = {}
            for (s, k, vals), v in zip(axes, combo, strict=False):
                point.setdefault(s, {})[k] = v
                if s == "world" or len(vals) > 1:
                    label[names[(s, k)]] = v
            tasks.append(self.task(kind, point, label, loops))
        return SweepSpec(self.path, title, kind, swept, tuple(tasks))

    @staticmethod
    def label_names(axes: list[tuple[str, str, list[Any]]]) -> dict[tuple[str, str], str]:
        world = {k for s, k, _ in axes if s == "world"}
        others = [k for s, k, v in axes if s != "world" and len(v) > 1]
        out = {}
        for s, k, _ in axes:
            clash = s != "world" and (k in world or others.count(k) > 1)
            out[(s, k)] = f"{s}_{k}" if clash else k
        return out

    def world(
        self, w: Mapping[str, Any], loops: dict[tuple[Any, ...], tuple[LinearLoop, Any]]
    ) -> tuple[LinearLoop, Any]:
        key = tuple(sorted(w.items()))
        if key in loops:
            return loops[key]
        if "file" in w:

            f = Path(w["file"])
            f = f if f.is_absolute() else self.path.parent / f
            try:
                spec = load_loop(f)
            except LoopFileError as exc:
                raise self.fail("[world] file", str(exc)) from None
            loops[key] = (spec.loop, spec)
        else:

            try:
                loop = random_loop(w["n"], w["m"], seed=w["seed"], spectral_radius=w.get("spectral_radius", 0.8),
                                   noise=w.get("noise", "anisotropic"), motor_noise=w.get("motor_noise", 0.0))
            except PictlError as exc:
                raise self.fail("[world]", str(exc)) from None
            loops[key] = (loop, None)
        return loops[key]

    def objective(self, tab: Mapping[str, Any]) -> tuple[Objective, tuple[Any, ...]]:
        """K = PI(tau) - sp StatePower - mp MotorPower - wd WeightDecay, with budgets (as in loop files)."""
        obj: Objective = PI(int(tab.get("pi_tau", 1)))
        terms = (("state_power", StatePower()), ("motor_power", MotorPower()), ("weight_decay", WeightDecay()))
        for key, term in terms:
            if tab.get(key):
                obj = obj - float(tab[key]) * term
        budgets = tuple(term <= float(tab[key]) for key, term in
                        (("state_power_budget", StatePower()), ("motor_power_budget", MotorPower())) if key in tab)
        return obj, budgets

    def task(self, kind: str, point: Mapping[str, dict[str, Any]], label: dict[str, Any],
             loops: dict[tuple[Any, ...], tuple[LinearLoop, Any]]) -> Task:
        loop, file_spec = self.world(point["world"], loops)
        if "objective" in point:
            obj, budgets = self.objective(point["objective"])
            given: Objective | None = obj
        elif file_spec is not None and file_spec.objective is not None:
            obj, budgets, given = file_spec.objective, tuple(file_spec.budgets), file_spec.objective
        else:
            obj, budgets, given = None, (), None
        opts = dict(point.get(kind, {}))
        if kind == "solve":
            if obj is None:
                raise self.fail("[objective]", "missing table; the loop file has no [objective] either")
            backend = opts.pop("backend", "auto")
            self.check_solve_options(loop, obj, budgets, backend, opts)
            return SolveTask(loop, obj, backend, budgets, opts, label)
        rule = self.rule(point, file_spec, obj)
        if kind == "crosscheck":
            if "backends" in opts:
                opts["backends"] = tuple(opts["backends"])
            return CrossCheckTask(loop, rule, given, opts, label)
        steps = opts.pop("steps")
        self.check_simulate_options(loop, steps, opts)
        return SimulateTask(loop, rule, np.zeros((loop.m, loop.n)), steps, opts, label)

    def check_solve_options(self, loop: LinearLoop, obj: Objective, budgets: tuple[Any, ...], backend: str,
                            opts: Mapping[str, Any]) -> None:
        """The ``[solve]`` options as :func:`solvers.maximize` will read them, checked before any task runs."""
        key = (backend, tuple(sorted((k, repr(v)) for k, v in opts.items())))
        if key in self.checked:  # the backend's option check does not depend on the world
            return
        try:
            choose(backend, loop, obj, tuple(budgets), opts)
        except PictlError as exc:
            names = [k for k in opts if f"{k!r}" in str(exc)]
            at = f"[solve] {names[0]}" if names else "[solve]"
            raise self.fail(at, str(exc)) from None
        self.checked.add(key)

    def check_simulate_options(self, loop: LinearLoop, steps: int, opts: Mapping[str, Any]) -> None:
        """The ``[simulate]`` options checked together as :func:`pictl.learning.simulate` will (sizes included)."""
        args = {**_SIMULATE_DEFAULTS, **opts}
        try:
            SimulationOptions.check(loop, steps, args["ensemble"], args["seed"], args["model"], args["forgetting"],
                                    args["saturate"], args["record_every"], False, args["check_every"],
                                    args["model_delta"], args["warmup"])
        except PictlError as exc:
            names = [k for k in ("steps", *opts) if k in str(exc)]
            raise self.fail(f"[simulate] {names[0]}" if names else "[simulate]", str(exc)) from None

    def rule(self, point: Mapping[str, dict[str, Any]], file_spec: Any, obj: Objective | None) -> Any:

        if "rule" not in point:

            if file_spec is None or file_spec.rule is None:
                raise self.fail("[rule]", "missing table; the loop file has no [rule] either")
            return build_rule(file_spec)
        tab = dict(point["rule"])
        if tab["name"] == "gradient":
            if obj is None:
                raise self.fail("[rule] name", "rule 'gradient' ascends the [objective], which is missing")
            tab["objective"] = obj
        try:
            return make_rule(tab)
        except PictlError as exc:
            raise self.fail("[rule]", str(exc)) from None


def loads_spec(text: str, source: str | os.PathLike[str] = "<string>") -> SweepSpec:
    """Parse the TOML text of a spec; ``source`` names it in errors and anchors relative loop files."""
    src = Path(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LoopFileError(f"{src}: not valid TOML: {exc}") from None
    return _Reader(src).parse(data)


def load_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read a sweep spec file (see the module docstring).

    Raises
    ------
    LoopFileError
        Unreadable file, bad TOML, unknown or missing keys, bad values; the message names
        the file and the key.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise LoopFileError(f"{p}: cannot read the spec file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise LoopFileError(f"{p}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    return loads_spec(text, p)
