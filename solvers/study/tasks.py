"""Typed tasks of a study: what :func:`solvers.sweep` runs, one independent problem each.

Each task holds its inputs (a loop, an objective or a rule, options), runs in any
process that has pictl installed, and has a stable content hash :attr:`Task.key`
(SHA-256 of a canonical encoding of its inputs, independent of the process, the
Python hash seed and the ``label``), which keys the resume of an interrupted sweep.

- :class:`SolveTask`: :func:`solvers.maximize` (returns a :class:`solvers.Result`).
- :class:`CrossCheckTask`: :func:`solvers.crosscheck` of a learning rule (returns a :class:`solvers.CrossCheck`).
- :class:`PITask`: :func:`pictl.predictive_information` (Eq. 16, 36) over a batch of controllers.
- :class:`SimulateTask`: one :func:`pictl.learning.simulate` run (returns a ``Trajectory``).
- :class:`FunctionTask`: any importable function with arguments (landscapes, custom studies).

A task never raises on a failure of its problem: :func:`execute` returns a failed
result instead (a ``Result(status=FAILED)`` for solves, a :class:`TaskFailure` otherwise).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import numbers
import traceback
import types
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl import InvalidParameterError, LinearLoop, Objective, ShapeError, predictive_information
from pictl.checks import as_matrix, as_real_array, check_tau
from pictl.learning import simulate
from solvers._front import maximize
from solvers._result import Result, Status
from solvers.crosscheck import crosscheck

__all__ = [
    "Task",
    "SolveTask",
    "CrossCheckTask",
    "PITask",
    "PIBatch",
    "SimulateTask",
    "FunctionTask",
    "TaskFailure",
    "as_task",
    "execute",
    "task_hash",
]

Array = NDArray[np.float64]

#: Changing it invalidates every stored result (bump when a task's meaning changes).
_HASH_VERSION = "pictl-sweep-1"


# -- canonical encoding and hash -------------------------------------------------------------


def _canon(obj: Any, depth: int = 0) -> Any:
    """A JSON-ready, process-independent encoding of ``obj`` (for :func:`task_hash`)."""
    if depth > 40:
        raise InvalidParameterError("task inputs are nested too deeply to hash (more than 40 levels)")
    d = depth + 1
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, enum.Enum):
        return ["enum", type(obj).__qualname__, _canon(obj.value, d)]
    if isinstance(obj, numbers.Integral):
        return ["int", int(obj)]
    if isinstance(obj, numbers.Real):
        return ["float", float(obj).hex()]
    if isinstance(obj, numbers.Complex):
        return ["complex", complex(obj).real.hex(), complex(obj).imag.hex()]
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        if a.dtype == object:
            return ["objarray", list(a.shape), [_canon(x, d) for x in a.ravel()]]
        return ["ndarray", a.dtype.str, list(a.shape), hashlib.sha256(a.tobytes()).hexdigest()]
    if isinstance(obj, LinearLoop):  # by its matrices only (not by cached derived quantities)
        return ["LinearLoop", _canon(obj.T, d), _canon(obj.V, d), _canon(obj.sensor_noise, d),
                _canon(obj.motor_noise, d)]
    if isinstance(obj, (list, tuple)):
        return ["seq", [_canon(x, d) for x in obj]]
    if isinstance(obj, Mapping):
        return ["map", sorted(([str(k), _canon(v, d)] for k, v in obj.items()), key=lambda kv: kv[0])]
    if isinstance(obj, (set, frozenset)):
        return ["set", sorted(json.dumps(_canon(x, d), sort_keys=True) for x in obj)]
    if isinstance(obj, (types.BuiltinFunctionType, type)):
        return ["callable", getattr(obj, "__module__", None), obj.__qualname__]
    if isinstance(obj, types.FunctionType):  # by name and code
        code = obj.__code__
        return ["function", obj.__module__, obj.__qualname__, hashlib.sha256(code.co_code).hexdigest(),
                _canon([c for c in code.co_consts if isinstance(c, (int, float, str, bool, type(None)))], d)]
    name = f"{type(obj).__module__}.{type(obj).__qualname__}"
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return ["dataclass", name, [[f.name, _canon(getattr(obj, f.name), d)] for f in dataclasses.fields(obj)]]
    if hasattr(obj, "__dict__"):
        return ["object", name, _canon(vars(obj), d)]
    if hasattr(obj, "__slots__"):
        return ["object", name, [[s, _canon(getattr(obj, s, None), d)] for s in obj.__slots__]]
    raise InvalidParameterError(f"cannot hash a task input of type {name} (give numbers, arrays, pictl objects)")


def task_hash(kind: str, payload: Mapping[str, Any]) -> str:
    """Stable hex SHA-256 of a task ``kind`` and its inputs (32 hex digits).

    The same inputs give the same hash in every process and Python session
    (floats by their exact bits, arrays by dtype, shape and bytes).
    """
    text = json.dumps([_HASH_VERSION, kind, _canon(payload)], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


# -- results that are not solver Results ------------------------------------------------------


@dataclass(frozen=True)
class TaskFailure:
    """A task whose problem raised: the error, never a number.

    Attributes
    ----------
    kind : str
        Task kind (``"crosscheck"``, ``"pi"``, ...).
    error : str
        Exception type name.
    message : str
        ``"Type: text"`` of the exception.
    traceback : str
        Formatted traceback (from the worker).
    """

    kind: str
    error: str
    message: str
    traceback: str = ""

    @property
    def status(self) -> Status:
        """Always :attr:`Status.FAILED`."""
        return Status.FAILED

    @property
    def ok(self) -> bool:
        """Always False."""
        return False


@dataclass(frozen=True)
class PIBatch:
    """PI of one loop over a batch of controllers (:class:`PITask`).

    Attributes
    ----------
    values : ndarray, shape (K,)
        ``I(S_{t+tau}; S_t)`` in nats (Eq. 16, 36); NaN where ``T + V C`` is unstable.
    tau : int
    """

    values: Array
    tau: int

    @property
    def ok(self) -> bool:
        """At least one finite value."""
        return bool(np.any(np.isfinite(self.values)))


# -- the tasks ----------------------------------------------------------------------------------


def _frozen_options(options: Mapping[str, Any] | None, what: str) -> dict[str, Any]:
    if options is None:
        return {}
    if not isinstance(options, Mapping) or not all(isinstance(k, str) for k in options):
        raise InvalidParameterError(f"{what} must be a mapping of option names to values, got {options!r:.60}")
    return dict(options)


def _check_loop(loop: object, what: str) -> LinearLoop:
    if not isinstance(loop, LinearLoop):
        raise InvalidParameterError(f"{what}: loop must be a pictl.LinearLoop, got {type(loop).__name__}")
    return loop


class Task:
    """Base of the task kinds: ``kind``, ``label``, :attr:`key`, :meth:`run`, :meth:`failure`, :meth:`describe`."""

    kind: str = "task"
    label: Mapping[str, Any]

    def payload(self) -> dict[str, Any]:  # pragma: no cover - abstract
        """The inputs that determine the result (hashed into :attr:`key`)."""
        raise NotImplementedError

    @property
    def key(self) -> str:
        """Stable content hash of the task (kind and inputs, not the label)."""
        cached = self.__dict__.get("_key")
        if cached is None:
            cached = task_hash(self.kind, self.payload())
            object.__setattr__(self, "_key", cached)
        return cached

    def run(self) -> Any:  # pragma: no cover - abstract
        """Compute the result (may raise: :func:`execute` turns errors into failed results)."""
        raise NotImplementedError

    def failure(self, exc: BaseException, tb: str) -> Any:
        """The failed result for ``exc``."""
        return TaskFailure(self.kind, type(exc).__name__, f"{type(exc).__name__}: {exc}", tb)

    def describe(self) -> dict[str, Any]:
        """Readable parameters for the store (n, m, backend, objective, rule, options)."""
        return {}


@dataclass(frozen=True, eq=False)
class SolveTask(Task):
    """``solvers.maximize(loop, objective, backend, constraints=..., **options)``."""

    loop: LinearLoop
    objective: Objective
    backend: str = "auto"
    constraints: Sequence[Any] = ()
    options: Mapping[str, Any] = field(default_factory=dict)
    label: Mapping[str, Any] = field(default_factory=dict)
    kind = "solve"

    def __post_init__(self) -> None:
        _check_loop(self.loop, "SolveTask")
        if not isinstance(self.objective, Objective):
            raise InvalidParameterError(
                f"SolveTask: objective must be a pictl.Objective, got {type(self.objective).__name__}"
            )
        if isinstance(self.constraints, (str, bytes)) or not isinstance(self.constraints, Iterable):
            raise InvalidParameterError(f"SolveTask: constraints must be a sequence of pictl.Budget, got "
                                        f"{type(self.constraints).__name__}")
        object.__setattr__(self, "constraints", tuple(self.constraints))
        object.__setattr__(self, "options", _frozen_options(self.options, "SolveTask options"))

    def payload(self) -> dict[str, Any]:
        return {"loop": self.loop, "objective": self.objective, "backend": self.backend,
                "constraints": self.constraints, "options": self.options}

    def run(self) -> Result:

        return maximize(self.loop, self.objective, self.backend, constraints=self.constraints, **self.options)

    def failure(self, exc: BaseException, tb: str) -> Result:
        return Result(status=Status.FAILED, message=f"{type(exc).__name__}: {exc}", backend=str(self.backend),
                      stats={"traceback": tb})

    def describe(self) -> dict[str, Any]:
        return {"n": self.loop.n, "m": self.loop.m, "backend": str(self.backend), "objective": repr(self.objective),
                "constraints": ", ".join(map(repr, self.constraints)), "options": self.options}


@dataclass(frozen=True, eq=False)
class CrossCheckTask(Task):
    """``solvers.crosscheck(loop, rule, objective, **options)``: a rule's fixed point against the optimum."""

    loop: LinearLoop
    rule: Any
    objective: Objective | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    label: Mapping[str, Any] = field(default_factory=dict)
    kind = "crosscheck"

    def __post_init__(self) -> None:
        _check_loop(self.loop, "CrossCheckTask")
        object.__setattr__(self, "options", _frozen_options(self.options, "CrossCheckTask options"))

    def payload(self) -> dict[str, Any]:
        return {"loop": self.loop, "rule": self.rule, "objective": self.objective, "options": self.options}

    def run(self) -> Any:

        return crosscheck(self.loop, self.rule, self.objective, **self.options)

    def describe(self) -> dict[str, Any]:
        return {"n": self.loop.n, "m": self.loop.m, "rule": repr(self.rule),
                "objective": None if self.objective is None else repr(self.objective), "options": self.options}


@dataclass(frozen=True, eq=False)
class PITask(Task):
    """``pictl.predictive_information(T + V C, D, tau)`` for a batch of controllers ``C`` (K, m, n) or one (m, n)."""

    loop: LinearLoop
    C: Array
    tau: int = 1
    label: Mapping[str, Any] = field(default_factory=dict)
    kind = "pi"

    def __post_init__(self) -> None:
        _check_loop(self.loop, "PITask")
        C = as_real_array("PITask: C", self.C)
        if C.shape[-2:] != (self.loop.m, self.loop.n) or C.ndim not in (2, 3):
            raise ShapeError(f"PITask: C must have shape ({self.loop.m}, {self.loop.n}) or (k, {self.loop.m}, "
                             f"{self.loop.n}), got {C.shape}")
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "tau", check_tau(self.tau))

    def payload(self) -> dict[str, Any]:
        return {"loop": self.loop, "C": self.C, "tau": self.tau}

    def run(self) -> PIBatch:

        C = self.C[None] if self.C.ndim == 2 else self.C
        R = self.loop.T[None] + np.einsum("ij,kjl->kil", self.loop.V, C)
        vals = predictive_information(R, self.loop.noise_covariance, self.tau, on_unstable="nan")
        return PIBatch(np.atleast_1d(np.asarray(vals, dtype=float)), int(self.tau))

    def describe(self) -> dict[str, Any]:
        return {"n": self.loop.n, "m": self.loop.m, "options": {"tau": self.tau}}


@dataclass(frozen=True, eq=False)
class SimulateTask(Task):
    """One ``pictl.learning.simulate(loop, rule, C0, steps, **options)`` run (progress bar off)."""

    loop: LinearLoop
    rule: Any
    C0: Any
    steps: int
    options: Mapping[str, Any] = field(default_factory=dict)
    label: Mapping[str, Any] = field(default_factory=dict)
    kind = "simulate"

    def __post_init__(self) -> None:
        _check_loop(self.loop, "SimulateTask")
        object.__setattr__(self, "C0", as_matrix("SimulateTask: C0", self.C0, self.loop.m, self.loop.n))
        object.__setattr__(self, "options", _frozen_options(self.options, "SimulateTask options"))

    def payload(self) -> dict[str, Any]:
        return {"loop": self.loop, "rule": self.rule, "C0": self.C0, "steps": self.steps, "options": self.options}

    def run(self) -> Any:

        opts = {**self.options, "progress": False}
        return simulate(self.loop, self.rule, self.C0, self.steps, **opts)

    def describe(self) -> dict[str, Any]:
        return {"n": self.loop.n, "m": self.loop.m, "rule": repr(self.rule), "options": {"steps": self.steps,
                                                                                         **self.options}}


@dataclass(frozen=True, eq=False)
class FunctionTask(Task):
    """``fn(*args, **kwargs)`` for an importable (module-level) function ``fn``."""

    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    label: Mapping[str, Any] = field(default_factory=dict)
    kind = "function"

    def __post_init__(self) -> None:
        if not callable(self.fn):
            raise InvalidParameterError(f"FunctionTask: fn must be callable, got {type(self.fn).__name__}")
        object.__setattr__(self, "args", tuple(self.args))
        object.__setattr__(self, "kwargs", _frozen_options(self.kwargs, "FunctionTask kwargs"))

    def payload(self) -> dict[str, Any]:
        return {"fn": self.fn, "args": self.args, "kwargs": self.kwargs}

    def run(self) -> Any:
        return self.fn(*self.args, **self.kwargs)

    def describe(self) -> dict[str, Any]:
        return {"options": {"fn": f"{getattr(self.fn, '__module__', '?')}.{getattr(self.fn, '__qualname__', '?')}"}}


def as_task(problem: object, index: int = 0) -> Task:
    """A :class:`Task` from a task object or a ``(loop, objective)`` pair (a :class:`SolveTask`, backend auto)."""
    if isinstance(problem, Task):
        return problem
    if isinstance(problem, tuple) and len(problem) == 2:
        return SolveTask(problem[0], problem[1])
    raise InvalidParameterError(
        f"problems[{index}] must be a (loop, objective) pair or a solvers.study task "
        f"(SolveTask, CrossCheckTask, PITask, SimulateTask, FunctionTask), got {type(problem).__name__}"
    )


def execute(task: Task) -> Any:
    """``task.run()``, with any ``Exception`` turned into the task's failed result."""
    try:
        return task.run()
    except Exception as exc:  # noqa: BLE001 - a failed task must not abort the batch
        return task.failure(exc, traceback.format_exc(limit=20))
