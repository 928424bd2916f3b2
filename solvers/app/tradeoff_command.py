"""``pictl tradeoff`` and the LQR comparison of ``pictl solve --compare lqr``.

``pictl tradeoff FILE --term state-power|motor-power --levels N --out DIR`` computes
:func:`solvers.tradeoff` for the file's loop and writes ``DIR/tradeoff.png`` (the curve with
the LQR point marked), ``DIR/tradeoff.json`` and ``DIR/tradeoff.csv``. The LQR weights are the
file's ``[lqr]`` table, else ``Q = I``, ``R = I``. Exit codes as for every ``pictl`` command:
0 success, 1 a point that found no controller, 2 bad input (message naming file and key).
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import pictl
from pictl import MotorPower, PictlError, StatePower
from pictl.loopfile import load_loop
from pictl.records import plain
from solvers.app.arguments import EXIT_GOAL, EXIT_OK, formatter, lead_time, positive_int, wrap
from solvers.app.formatting import text_table
from solvers.app.jsonio import emit_json
from solvers.tradeoff import MAX_LEVELS, tradeoff

if TYPE_CHECKING:  # pragma: no cover
    from pictl.loopfile import LoopSpec

__all__ = ["add_tradeoff_parser", "run_tradeoff", "lqr_comparison", "format_comparison", "controller_metrics"]

Array = NDArray[np.float64]

#: Automatic levels and their span when the flags are not given (the defaults of :func:`solvers.tradeoff`).
DEFAULT_LEVELS: int = inspect.signature(tradeoff).parameters["levels"].default
DEFAULT_SPAN: float = inspect.signature(tradeoff).parameters["span"].default

TERMS: dict[str, type[StatePower] | type[MotorPower]] = {"state-power": StatePower, "motor-power": MotorPower}


def add_tradeoff_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``pictl tradeoff`` on the ``add_subparsers()`` object of the ``pictl`` parser."""
    st = subparsers.add_parser(
        "tradeoff",
        help="PI-versus-power trade-off curve of the file's loop, with the LQR point",
        description=wrap(
            "Maximise PI(tau) subject to a budget on the state power Tr Sigma or the motor power E|a|^2 for a "
            "range of budgets (solvers.tradeoff): from just above the least feasible budget to a multiple of it "
            "(--span), or the budgets given with --budgets. State-power points are certified global optima "
            "(convex route); motor-power points come with the relaxation bound, drawn as a band. Writes "
            "DIR/tradeoff.png (with the LQR gain of the file's [lqr] weights, default Q = I, R = I, marked), "
            "DIR/tradeoff.json and DIR/tradeoff.csv. Exit code 1 when a point found no controller."
        ),
        epilog="example:\n  pictl tradeoff examples/loops/underactuated.toml --term motor-power --levels 8 --out curve",
        formatter_class=formatter,
    )
    st.add_argument("file", type=Path, help="loop file (TOML) with [loop] (and optionally [lqr])")
    st.add_argument("--term", choices=tuple(TERMS), default="state-power",
                    help="budgeted term (default state-power)")
    st.add_argument("--levels", type=positive_int, default=None,
                    help=f"number of automatic budgets (default {DEFAULT_LEVELS}, at most {MAX_LEVELS})")
    st.add_argument("--budgets", type=float, nargs="+", default=None, metavar="P",
                    help="explicit budgets instead of automatic levels (not with --levels or --span)")
    st.add_argument("--span", type=float, default=None,
                    help=f"upper end of the automatic levels, > 1 (default {DEFAULT_SPAN:g})")
    st.add_argument("--tau", type=lead_time, default=None, help="PI lead time (default: the file's pi_tau, else 1)")
    st.add_argument("--backend", choices=("auto", "casadi", "cvxpy"), default="auto", help="backend (default auto)")
    st.add_argument("--out", type=Path, default=None, help="output directory (default: tradeoff-<file stem>)")
    st.add_argument("--json", action="store_true", help="also print tradeoff.json on stdout")
    return st


def controller_metrics(spec: LoopSpec, C: Any, tau: int) -> dict[str, Any]:
    """PI(tau), its rate, state power, motor power, objective value and spectral radius at ``C``."""
    loop = spec.loop
    C = np.asarray(C, dtype=float)
    a = pictl.analyze(loop, C, tau)
    return {
        "pi": a.pi,
        "pi_rate": a.pi_rate,
        "state_power": StatePower().value(loop, C),
        "motor_power": MotorPower().value(loop, C),
        "objective": None if spec.objective is None else spec.objective.value(loop, C),
        "spectral_radius": a.spectral_radius,
        "C": C,
    }


def lqr_comparison(spec: LoopSpec, table: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """The LQR gain's PI, ``Tr Sigma`` and motor power beside each solved controller.

    Parameters
    ----------
    spec : LoopSpec
        The loop file (its ``[lqr]`` weights, default ``Q = I``, ``R = I``; its objective's tau).
    table : dict, optional
        ``{backend: Result.to_dict()}`` of ``pictl solve``; rows with a controller are compared.

    Returns
    -------
    dict
        ``{"tau", "Q", "R", "controllers": {"lqr": metrics, backend: metrics, ...}}``.
    """
    Q, R = spec.lqr if spec.lqr is not None else (np.eye(spec.loop.n), np.eye(spec.loop.m))
    try:
        C_lqr = pictl.lqr_controller(spec.loop, Q, R)
    except PictlError as exc:
        raise PictlError(f"{spec.path}: [lqr]: {exc}") from None
    rows = {"lqr": controller_metrics(spec, C_lqr, spec.tau)}
    for name, row in (table or {}).items():
        if row.get("C") is not None:
            try:
                rows[name] = controller_metrics(spec, row["C"], spec.tau)
            except PictlError:  # an unstable returned controller: nothing to compare
                continue
    return {"tau": spec.tau, "Q": Q, "R": R, "controllers": rows}


def format_comparison(comp: dict[str, Any]) -> str:
    """A text table of :func:`lqr_comparison`."""

    keys = list(comp["controllers"])
    rows_spec = [
        (f"PI({comp['tau']}) [nats]", "pi"),
        ("PI rate [nats/s]", "pi_rate"),
        ("Tr Sigma", "state_power"),
        ("motor power E|a|^2", "motor_power"),
        ("objective", "objective"),
        ("spectral radius", "spectral_radius"),
    ]
    rows = []
    for label, key in rows_spec:
        vals = [comp["controllers"][k][key] for k in keys]
        if all(v is None for v in vals):
            continue
        rows.append([label] + ["-" if v is None else f"{float(v):.6f}" for v in vals])
    q_is_i = np.allclose(comp["Q"], np.eye(len(comp["Q"])))
    r_is_i = np.allclose(comp["R"], np.eye(len(comp["R"])))
    title = "LQR (Q = I, R = I)" if q_is_i and r_is_i else "LQR (weights from [lqr])"
    return f"comparison with the {title}, C = -K of control.dlqr:\n" + text_table([""] + keys, rows)


def check_level_flags(args: argparse.Namespace) -> tuple[int | list[float], float]:
    """``(levels, span)`` for :func:`solvers.tradeoff` from ``--levels``, ``--budgets`` and ``--span``.

    Raises
    ------
    PictlError
        A flag out of range or two flags that contradict each other; the message names the flags.
    """
    if args.budgets is not None:
        given = [f for f, v in (("--levels", args.levels), ("--span", args.span)) if v is not None]
        if given:
            raise PictlError(f"--budgets and {' and '.join(given)}: give either explicit --budgets or automatic "
                             "levels (--levels, --span), not both")
        if any(not np.isfinite(b) or b <= 0 for b in args.budgets):
            raise PictlError(f"--budgets: every budget must be a finite number > 0, got {args.budgets}")
        if len(args.budgets) > MAX_LEVELS:
            raise PictlError(f"--budgets: at most {MAX_LEVELS} budgets (each is a solve), got {len(args.budgets)}")
        return [float(b) for b in args.budgets], DEFAULT_SPAN
    levels = DEFAULT_LEVELS if args.levels is None else args.levels
    if levels > MAX_LEVELS:
        raise PictlError(f"--levels: must be at most {MAX_LEVELS} (each level is a solve), got {levels}")
    span = DEFAULT_SPAN if args.span is None else args.span
    if not (np.isfinite(span) and span > 1.0):
        raise PictlError(f"--span: must be a finite number > 1 (the upper end is span times the least budget), "
                         f"got {span:g}")
    return levels, span


def run_tradeoff(args: argparse.Namespace) -> int:
    """``pictl tradeoff``: compute the curve, write PNG, JSON and CSV; exit code 0, 1 or 2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    levels, span = check_level_flags(args)
    spec = load_loop(args.file)
    term = TERMS[args.term]()
    tau = args.tau if args.tau is not None else spec.tau
    comp = lqr_comparison(spec)
    try:
        curve = tradeoff(spec.loop, term, levels, tau, args.backend, span=span,
                         include=[comp["controllers"]["lqr"]["C"]])  # automatic levels reach the LQR point
    except PictlError as exc:
        raise PictlError(f"{spec.path}: [loop]: {exc}") from None
    out = args.out if args.out is not None else Path(f"tradeoff-{Path(args.file).stem}")
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    curve.plot(ax, controllers={"LQR": comp["controllers"]["lqr"]["C"]})
    what = r"\mathrm{tr}\,\Sigma" if args.term == "state-power" else r"\mathbb{E}\,|a|^2"
    ax.set_title(f"{spec.title}: PI$_{{{tau}}}$ against ${what}$", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "tradeoff.png", dpi=120)
    plt.close(fig)
    doc = {"file": str(spec.path), "title": spec.title, **curve.to_dict(), "lqr": comp}
    with open(out / "tradeoff.json", "w", encoding="utf-8") as f:
        json.dump(plain(doc), f, indent=2, allow_nan=False)
        f.write("\n")
    curve.to_csv(out / "tradeoff.csv")
    if args.json:
        emit_json(doc, sys.stdout)
    else:
        lq = comp["controllers"]["lqr"]
        rows = [[f"{lv:.6g}", "-" if not np.isfinite(v) else f"{v:.6f}", "-" if not np.isfinite(b) else f"{b:.6f}",
                 "-" if not np.isfinite(p) else f"{p:.6f}", r.status.value]
                for lv, v, b, p, r in zip(curve.levels, curve.values, curve.bounds, curve.powers, curve.points,
                                          strict=True)]
        print(f"{spec.path}: max PI({tau}) s.t. {term!r} <= P, least feasible P = "
              + ("-" if curve.minimum is None else f"{curve.minimum:.6g}"))
        print(text_table(["budget P", "PI", "bound", "power used", "status"], rows))
        key = "state_power" if args.term == "state-power" else "motor_power"
        print(f"LQR gain: PI = {lq['pi']:.6f}, {term!r} = {lq[key]:.6f}")
        print(f"wrote {out / 'tradeoff.png'}, {out / 'tradeoff.json'}, {out / 'tradeoff.csv'}")
    if not curve.ok:
        bad = [f"P = {lv:.4g}: {r.status.value}" for lv, r in zip(curve.levels, curve.points, strict=True) if not r.ok]
        sys.stderr.write(f"pictl tradeoff: {len(bad)} point(s) found no controller ({'; '.join(bad)})\n")
        return EXIT_GOAL
    return EXIT_OK
