"""The handlers of the ``pictl`` subcommands: each takes the parsed arguments and returns an exit code.

Exit codes: :data:`EXIT_OK` (0) success; :data:`EXIT_GOAL` (1) a solve or check that did
not reach its goal; :data:`EXIT_INPUT` (2) bad input. ``learn`` and ``reproduce`` import
matplotlib (through :mod:`solvers.app.figures`) only when they run.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

import pictl
from pictl import LinearLoop, Objective, PictlError
from pictl.learning.rules import frozen
from pictl.learning.simulation import simulate
from pictl.learning.trajectory import SimulationInterrupted
from pictl.learning.world_model import RecursiveLeastSquares
from pictl.loopfile import LoopSpec, build_rule, load_loop
from solvers import Conclusion, Result, Status, available, maximize
from solvers._registry import BACKENDS, choose
from solvers.app._report_types import CaseResult
from solvers.app.arguments import EXIT_GOAL, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_OK
from solvers.app.checks import cross_check
from solvers.app.formatting import num, text_table
from solvers.app.jsonio import emit_json
from solvers.app.tradeoff_command import format_comparison, lqr_comparison

__all__ = [
    "BACKEND_OPTIONS",
    "EXIT_GOAL",
    "EXIT_INPUT",
    "EXIT_OK",
    "choose_model",
    "cmd_check",
    "cmd_learn",
    "cmd_pi",
    "cmd_reproduce",
    "cmd_solve",
]


#: Options of ``pictl solve`` each backend takes (``--starts``/``--seed`` CasADi, ``--method``/``--solver`` cvxpy).
BACKEND_OPTIONS: dict[str, tuple[str, ...]] = {"casadi": ("starts", "seed"), "cvxpy": ("method", "solver")}


def cmd_pi(args: argparse.Namespace) -> int:
    """``pictl pi``: :func:`pictl.analyze` of the file's controller, and its objective's value."""
    spec = load_loop(args.file)
    if spec.C is None:
        raise PictlError(
            f"{spec.path}: [controller]: missing table; 'pictl pi' evaluates the file's controller C "
            f"(an {spec.loop.m} x {spec.loop.n} matrix; C = zeros gives the open loop)"
        )
    tau = args.tau if args.tau is not None else spec.tau
    C = spec.initial_controller()  # "<file>: [controller] C: closed loop R = T + V C is unstable ..."
    with spec.blame("[controller] C"):  # errors of the API on the file's C name the file and key
        a = pictl.analyze(spec.loop, C, tau)
        obj_val = None if spec.objective is None else spec.objective.value(spec.loop, C)
        budgets: list[dict[str, Any]] = [
            {"budget": repr(b), "value": b.value(spec.loop, C), "limit": b.limit} for b in spec.budgets
        ]
    out = {
        "file": str(spec.path),
        "n": spec.loop.n,
        "m": spec.loop.m,
        "tau": tau,
        "pi": a.pi,
        "dt": spec.loop.dt,
        "pi_rate": a.pi_rate,
        "state_entropy": a.state_entropy,
        "conditional_entropy": a.conditional_entropy,
        "spectral_radius": a.spectral_radius,
        "stability_margin": a.stability_margin,
        "objective": None if spec.objective is None else {"expression": repr(spec.objective), "value": obj_val},
        "budgets": budgets,
        "C": spec.C,
    }
    if args.json:
        emit_json(out, sys.stdout)
        return EXIT_OK
    rows = [
        (f"PI I(S_t+{tau}; S_t)", f"{a.pi:.6f} nats"),
        *([("PI rate", f"{a.pi_rate:.6f} nats/s (dt = {spec.loop.dt:g} s)")] if a.pi_rate is not None else []),
        ("state entropy H(S)", f"{a.state_entropy:.6f} nats"),
        (f"conditional H(S_t+{tau} | S_t)", f"{a.conditional_entropy:.6f} nats"),
        ("spectral radius of R", f"{a.spectral_radius:.6f}"),
        ("stability margin 1 - rho", f"{a.stability_margin:.6f}"),
    ]
    lines = [f"{spec.path}: {spec.loop!r}, tau = {tau}"] + [f"  {k:<28} {v}" for k, v in rows]
    if spec.objective is not None:
        lines.append(f"  objective {spec.objective!r} = {obj_val:.6f}")
    for b in budgets:
        ok = "ok" if b["value"] <= b["limit"] else "VIOLATED"
        lines.append(f"  budget {b['budget']}: value {b['value']:.6f} ({ok})")
    print("\n".join(lines))
    return EXIT_OK


def _solve_one(
    spec: LoopSpec, objective: Objective, backend: str, options: dict[str, Any]
) -> tuple[str, dict[str, Any], bool]:
    """Run one backend (``auto`` decided by :func:`solvers._registry.choose`) with the options it takes.

    A backend whose packages are not installed becomes a row with status ``not_available``.
    """
    if backend == "auto":
        backend = choose("auto", spec.loop, objective, tuple(spec.budgets), {})[0].name
    opts = {k: v for k, v in options.items() if v is not None and k in BACKEND_OPTIONS.get(backend, ())}
    if backend in BACKENDS and not available()[backend]:
        missing = ", ".join(BACKENDS[backend].packages)
        res = Result(Status.NOT_AVAILABLE, f"backend {backend!r} needs {missing}, which are not installed", backend)
        return backend, res.to_dict(), False
    try:
        res = maximize(spec.loop, objective, backend, constraints=spec.budgets, **opts)
    except ImportError as exc:
        res = Result(Status.NOT_AVAILABLE, f"backend module missing: {exc}", backend)
    return res.backend, res.to_dict(), bool(res.ok)


def cmd_solve(args: argparse.Namespace) -> int:
    """``pictl solve``: :func:`solvers.maximize` on the file's objective, one or all backends."""
    if args.backend in BACKEND_OPTIONS:  # a flag of the other backend would be ignored: refuse it
        for flag in ("starts", "method", "solver"):
            if getattr(args, flag) is not None and flag not in BACKEND_OPTIONS[args.backend]:
                owner = next(b for b, names in BACKEND_OPTIONS.items() if flag in names)
                raise PictlError(f"--{flag}: an option of the {owner} backend, not of --backend {args.backend}; "
                                 f"drop it or use --backend {owner} (or all)")
    spec = load_loop(args.file)
    if spec.objective is None:
        raise PictlError(f"{spec.path}: [objective]: missing table; 'pictl solve' needs an objective, e.g. "
                         "[objective] pi_tau = 1, state_power = 0.1")
    if args.backend == "all":
        # the backends over the full C (bnb branches over a parameterisation on a box, which a loop file lacks)
        names = [b for b, ok in available().items() if ok and b in BACKEND_OPTIONS]
    else:
        names = [args.backend]
    options = {"starts": args.starts, "seed": args.seed, "method": args.method, "solver": args.solver}
    table: dict[str, dict[str, Any]] = {}
    any_ok = False
    for b in names:
        key, d, ok = _solve_one(spec, spec.objective, b, options)
        table[key] = d
        any_ok |= ok
    comparison = lqr_comparison(spec, table) if args.compare == "lqr" else None
    if args.json:
        emit_json({"file": str(spec.path), "objective": repr(spec.objective),
                    "budgets": [repr(b) for b in spec.budgets], "backends": table,
                    **({"compare": comparison} if comparison is not None else {})}, sys.stdout)
        return EXIT_OK if any_ok else EXIT_GOAL
    print(
        f"{spec.path}: maximise {spec.objective!r}"
        + (f" s.t. {', '.join(map(repr, spec.budgets))}" if spec.budgets else "")
        + f" over C ({spec.loop.m} x {spec.loop.n})"
    )
    keys = list(table)
    rows = [
        ["status"] + [table[k]["status"] for k in keys],
        ["route"] + [str(table[k].get("route") or "-") for k in keys],
        ["value"] + [num(table[k].get("value")) for k in keys],
        ["bound"] + [num(table[k].get("bound")) for k in keys],
        ["iterations"] + [str(table[k].get("iterations") or "-") for k in keys],
        ["time (s)"] + [num(table[k].get("solve_time"), 3) for k in keys],
    ]
    print(text_table([""] + keys, rows))
    for k in keys:
        print(f"\n[{k}] {table[k].get('message', '')}")
        if table[k].get("C") is not None:
            print("C =\n" + np.array2string(np.asarray(table[k]["C"]), precision=6, suppress_small=True))
    if comparison is not None:
        print("\n" + format_comparison(comparison))
    return EXIT_OK if any_ok else EXIT_GOAL


def cmd_learn(args: argparse.Namespace) -> int:
    """``pictl learn``: simulate the loop under the file's rule (see :mod:`pictl.learning`); exit 1 on divergence."""
    from solvers.app.figures import trajectory_figure  # lazy: matplotlib

    spec = load_loop(args.file)
    rule = build_rule(spec)
    loop = spec.loop
    C0 = spec.C if spec.C is not None else np.zeros((loop.m, loop.n))
    kind, why = choose_model(loop, args.model)
    out = Path(args.out) if args.out is not None else Path(f"learn-{Path(args.file).stem}")
    show = (not args.quiet) and sys.stderr.isatty()
    model: Any = kind
    with warnings.catch_warnings():  # the identifiability warning is printed below, once
        warnings.simplefilter("ignore", pictl.IdentifiabilityWarning)
        if kind == "rls" and args.warmup > 0:
            model = RecursiveLeastSquares(loop.n, loop.m, 0.999, 100.0, ensemble=args.ensemble)
            simulate(loop, frozen(), C0, args.warmup, ensemble=args.ensemble, seed=args.seed + 1, model=model,
                     progress=False)
        try:
            traj = simulate(loop, rule, C0, args.steps, ensemble=args.ensemble, seed=args.seed, model=model,
                            progress=show)
        except SimulationInterrupted as stop:  # keep what was recorded, marked as interrupted
            out.mkdir(parents=True, exist_ok=True)
            npz = stop.trajectory.save(out / "trajectory.npz")
            sys.stderr.write(f"pictl learn: interrupted after {stop.trajectory.steps_done} of {args.steps} steps; "
                             f"the record so far is in {npz} (meta: interrupted = true)\n")
            return EXIT_INTERRUPTED
    out.mkdir(parents=True, exist_ok=True)
    npz = traj.save(out / "trajectory.npz")
    png = trajectory_figure(traj, out / "learning.png",
                            f"{spec.title}: rule {rule!r}, {traj.ensemble} robot(s), seed {traj.seed}")
    pi0, pi1 = traj.pi[0], traj.pi[-1]
    print(f"{spec.path}: rule {rule!r} on {loop!r}")
    print(f"  model: {why}" + (f", warm-up {args.warmup} steps" if kind == "rls" and args.warmup > 0 else ""))
    print(f"  steps: {traj.steps_done} of {traj.steps} x {traj.ensemble} robot(s), {traj.elapsed:.2f} s")
    print(f"  PI: start {float(np.mean(pi0)):.6f} -> final {float(np.mean(pi1)):.6f} nats (mean over robots)")
    if kind == "rls":
        print(f"  model error: final {float(np.mean(traj.model_error[-1])):.3e} (relative, mean over robots)")
        if float(np.trace(loop.motor_noise)) == 0.0:
            print("  warning: without motor noise T and V are not identifiable online (a = C s exactly); the rule "
                  "sees a wrong model. Add motor_noise to [loop] or use --model true.")
    if traj.skipped:
        print(f"  skipped updates: {traj.skipped} (model outside the rule's domain)")
    print("  final C (robot 0) =\n" + np.array2string(traj.final_C[0], precision=6, suppress_small=True))
    print(f"  wrote {npz} and {png}")
    if traj.diverged is not None:
        sys.stderr.write(f"pictl learn: the run {traj.diverged}\n")
        return EXIT_GOAL
    return EXIT_OK


def choose_model(loop: LinearLoop, requested: str) -> tuple[str, str]:
    """Which world model a ``learn`` run uses, and why.

    ``auto`` learns ``T`` and ``V`` online (recursive least squares) when the loop has motor
    noise, which excites the motors so that ``T`` and ``V`` are identifiable; without it only
    ``R = T + V C`` can be identified, so the true model is used.
    """
    if requested == "rls":
        return "rls", "world model learned online (recursive least squares)"
    if requested == "true":
        return "true", "true T, V, D given to the rule"
    if float(np.trace(loop.motor_noise)) > 0.0:
        return "rls", "world model learned online (recursive least squares; motor noise makes T, V identifiable)"
    return "true", "true T, V, D given to the rule (no motor noise: T and V are not identifiable online)"


def cmd_check(args: argparse.Namespace) -> int:
    """``pictl check``: the cross-check table of the rule's fixed point; exit 0 when it is an optimum."""
    spec = load_loop(args.file)
    rule = build_rule(spec)
    loop = spec.loop
    objective = spec.objective if spec.objective is not None else rule.paired_objective(loop)
    if objective is None:
        raise PictlError(f"{spec.path}: [objective]: missing table; rule {rule!r} has no paired objective, "
                         "so the file must give one to check against")
    rep = cross_check(loop, rule, objective, spec.C, time_limit=args.time_limit)  # no C: the check picks a start
    notes = []
    paired = rule.paired_objective(loop)
    if spec.objective is not None and paired is not None and repr(paired) != repr(spec.objective):
        notes.append(f"note: the file's objective differs from the rule's paired objective {paired!r}")
    if spec.budgets:
        notes.append("note: the budgets of [objective] are not part of a rule's fixed point and were not used "
                     "(pictl solve uses them)")
    if args.json:
        emit_json({"file": str(spec.path), **rep, "notes": notes}, sys.stdout)
    else:
        print(f"{spec.path}: cross-check of {rule!r} on {loop!r}")
        print(text_table(["quantity", "value"], rep["rows"]))
        print(rep["message"])
        for n in notes:
            print(n)
    return EXIT_OK if Conclusion(rep["verdict"]).good else EXIT_GOAL


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``pictl reproduce``: run the cases, write the report, optionally print JSON."""
    from solvers.app.reproduce import results_json, run_cases, write_report  # lazy: matplotlib

    out = args.out if args.out is not None else (None if args.json else Path("report"))
    t0 = time.perf_counter()

    def progress(i: int, total: int, r: CaseResult) -> None:
        state = f"not run ({r.skipped})" if r.skipped else f"{len(r.comparisons)} rows, {r.n_differences} differ"
        sys.stderr.write(f"[{i}/{total}] {r.name}: {state}, {r.seconds:.1f} s\n")
        sys.stderr.flush()

    results = run_cases(args.cases, out, seed=args.seed, on_case=progress)
    elapsed = time.perf_counter() - t0
    if out is not None:
        cmd = "pictl reproduce" + "".join(f" {c}" for c in args.cases) + f" --out {out}"
        path = write_report(results, out, elapsed, cmd)
        sys.stderr.write(f"report written to {path} ({elapsed:.1f} s)\n")
    if args.json:
        emit_json(results_json(results), sys.stdout)
    skipped = [r for r in results if r.skipped]
    return EXIT_GOAL if skipped else EXIT_OK
