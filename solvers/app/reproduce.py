"""Reproduce the paper's case studies and write the report (``pictl reproduce``).

Cases (command-line names):

============  ===========================================================
oscillator    Sec 4.1, random world ``R = c U(phi)``: maxima at pi/2
resonance     Sec 4.2, ``R = c U(phi) + w U(omega)``: maximum at phi = omega (Eq. 26)
magic-circle  Sec 4.3, ``R = c U(phi) + w M(omega)``: phi*, eigenvalues of M and P
multistep     Sec 5 / Fig. 2, PI over tau = 1..4 steps (Eq. 36)
learning      Sec 4.2.2, 6: frequency sweep, resonance learning, Eq. 29 fixed point
crosscheck    rule fixed points against the optimisation backends
============  ===========================================================

:func:`run_cases` computes them (writing one PNG per case when given a directory),
:func:`results_json` gives the ``--json`` payload and :func:`write_report` writes
``DIR/report.md``. Everything is seeded.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pictl import InvalidParameterError
from pictl.checks import check_int
from pictl.records import plain
from solvers.app._report_learning import crosscheck_case, learning_case
from solvers.app._report_lqr import lqr_case
from solvers.app._report_md import render_report
from solvers.app._report_paper import magic_circle_case, multistep_case, oscillator_case, resonance_case
from solvers.app._report_types import CASE_TITLES, CaseContext, CaseResult

__all__ = ["CASES", "CaseUnavailable", "run_cases", "results_json", "write_report", "reproduce"]


class CaseUnavailable(RuntimeError):
    """A case needs a module that is not installed or not written yet."""


#: name -> (title, function) in report order.
_FUNCTIONS: dict[str, Callable[[CaseContext], CaseResult]] = {
    "oscillator": oscillator_case,
    "resonance": resonance_case,
    "magic-circle": magic_circle_case,
    "multistep": multistep_case,
    "learning": learning_case,
    "crosscheck": crosscheck_case,
    "lqr": lqr_case,
}
CASES: dict[str, tuple[str, Callable[[CaseContext], CaseResult]]] = {
    name: (title, _FUNCTIONS[name]) for name, title in CASE_TITLES.items()
}


def _check_names(names: Sequence[str] | None) -> list[str]:
    if not names:
        return list(CASES)
    out: list[str] = []
    for n in names:
        if n not in CASES:
            raise InvalidParameterError(f"unknown case {n!r}; choose from {', '.join(CASES)}")
        if n not in out:
            out.append(n)
    return out


def run_cases(
    names: Sequence[str] | None = None,
    out: str | Path | None = None,
    *,
    seed: int = 0,
    on_case: Callable[[int, int, CaseResult], None] | None = None,
) -> list[CaseResult]:
    """Run the named cases (all by default), in report order given by ``names``.

    Parameters
    ----------
    names : sequence of str, optional
        Case names from :data:`CASES`.
    out : path, optional
        Directory for the figures; None computes only.
    seed : int
        Seed of every random draw.
    on_case : callable, optional
        Called as ``on_case(i, total, result)`` after each case (progress reporting).

    Returns
    -------
    list of CaseResult
        A case whose module is missing comes back with ``skipped`` set, not as an exception.
    """
    todo = _check_names(names)
    ctx = CaseContext(None if out is None else Path(out), check_int("seed", seed, 0))
    results: list[CaseResult] = []
    for i, name in enumerate(todo, 1):
        title, fn = CASES[name]
        t0 = time.perf_counter()
        try:
            res = fn(ctx)
        except (CaseUnavailable, ImportError) as exc:
            res = CaseResult(name, title, skipped=str(exc) or type(exc).__name__)
        res.seconds = time.perf_counter() - t0
        results.append(res)
        if on_case is not None:
            on_case(i, len(todo), res)
    return results


def results_json(results: Sequence[CaseResult]) -> dict[str, Any]:
    """The ``pictl reproduce --json`` payload: every case's data, its table, and what was skipped."""
    payload: dict[str, Any] = {}
    for r in results:
        payload.update(r.data)
    payload["comparisons"] = {r.name: [c.to_dict() for c in r.comparisons] for r in results if not r.skipped}
    payload["skipped"] = {r.name: r.skipped for r in results if r.skipped}
    return plain(payload)


def write_report(
    results: Sequence[CaseResult], out: str | Path, seconds: float, command: str = "pictl reproduce"
) -> Path:
    """Write ``out/report.md`` (the figures are already in ``out``) and return its path."""
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    path = outp / "report.md"
    path.write_text(render_report(results, outp, seconds, command), encoding="utf-8")
    return path


def reproduce(names: Sequence[str] | None = None, out: str | Path = "report", *, seed: int = 0) -> Path:
    """Run the cases and write the report; the one-call form of ``pictl reproduce --out DIR``."""
    t0 = time.perf_counter()
    results = run_cases(names, out, seed=seed)
    return write_report(results, out, time.perf_counter() - t0)
