"""The one result type every backend returns: a status enum with a readable message."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pictl._display import cell, html_fields, repr_fields

__all__ = ["Status", "Result", "LocalOptimum"]

Array = NDArray[np.float64]


class Status(enum.StrEnum):
    """Outcome of a solve (a string enum: ``Status.OPTIMAL == "optimal"``)."""

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    LOCAL_OPTIMUM = "local_optimum"
    UNBOUNDED = "unbounded"
    INFEASIBLE = "infeasible"
    NOT_SUPPORTED = "not_supported"
    FAILED = "failed"
    #: The backend's packages are not installed (the command line's rows for such backends).
    NOT_AVAILABLE = "not_available"

    @property
    def ok(self) -> bool:
        """Whether a controller was found that the value refers to."""
        return self in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.LOCAL_OPTIMUM)


@dataclass(frozen=True)
class LocalOptimum:
    """One local optimum found by a multistart run."""

    value: float
    C: Array
    start: int


@dataclass(frozen=True)
class Result:
    """Outcome of :func:`solvers.maximize`.

    Attributes
    ----------
    status : Status
    message : str
        Readable explanation (why it failed, what was verified).
    value : float or None
        Exact pictl objective recomputed at ``C`` (never only the solver's number).
    C, R, Sigma : ndarray or None
        Controller, closed loop ``T + V C`` and stationary covariance.
    bound : float or None
        Certified upper bound on the objective, where the backend gives one.
    backend : str
    route : str
        What actually ran: ``"newton"``, ``"clarabel"``, ``"scs"``, ``"newton->clarabel"``
        (Newton could not certify, the conic fallback gave the answer), ``"lifted+clarabel"``
        (motor-power relaxation, optionally ``+ipopt`` or ``+scipy`` when a local polish gave
        the controller), ``"ipopt"`` (CasADi multistart), or ``"none"`` (decided without a solve).
    iterations : int or None
    solve_time : float
        Wall time in seconds.
    stats : dict
        The solver's raw statistics.
    local_optima : tuple of LocalOptimum
        Every local optimum found (multistart backends, on request).
    """

    status: Status
    message: str
    backend: str
    value: float | None = None
    route: str = "none"
    C: Array | None = None
    R: Array | None = None
    Sigma: Array | None = None
    bound: float | None = None
    iterations: int | None = None
    solve_time: float = 0.0
    stats: dict[str, Any] = field(default_factory=dict)
    local_optima: tuple[LocalOptimum, ...] = ()

    @property
    def ok(self) -> bool:
        """``status.ok``."""
        return self.status.ok

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (arrays as nested lists)."""

        def arr(x: Array | None) -> Any:
            return None if x is None else np.asarray(x).tolist()

        return {
            "status": self.status.value,
            "message": self.message,
            "backend": self.backend,
            "route": self.route,
            "value": self.value,
            "bound": self.bound,
            "C": arr(self.C),
            "R": arr(self.R),
            "Sigma": arr(self.Sigma),
            "iterations": self.iterations,
            "solve_time": self.solve_time,
            "local_optima": [{"value": o.value, "C": arr(o.C), "start": o.start} for o in self.local_optima],
        }

    def __str__(self) -> str:
        v = "-" if self.value is None else f"{self.value:.6g}"
        b = "-" if self.bound is None else f"{self.bound:.6g}"
        return f"[{self.backend}/{self.route}] {self.status.value}: value={v} bound={b} ({self.message})"

    def _fields(self) -> list[tuple[str, object]]:
        gap = None if self.value is None or self.bound is None else cell(self.bound - self.value, 2)
        return [("status", self.status), ("value", self.value), ("bound", self.bound), ("gap", gap),
                ("backend", self.backend), ("route", self.route), ("iterations", self.iterations),
                ("time (s)", round(self.solve_time, 4))]

    def __repr__(self) -> str:
        fields = [f for f in self._fields() if f[0] != "iterations" and (f[1] is not None or f[0] == "value")]
        text = repr_fields("Result", [("time_s" if k == "time (s)" else k, v) for k, v in fields])
        return text if self.ok else f"{text[:-1]}, message={self.message!r})"

    def _repr_html_(self) -> str:
        """Jupyter's view: status, value, bound, gap, backend, route, iterations, time, message."""
        shape = [("C shape", "x".join(map(str, np.shape(self.C))))] if self.C is not None else []
        return html_fields("Result", self._fields() + shape + [("message", self.message)])
