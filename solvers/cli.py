"""The ``pictl`` command: PI of a loop file, optimal controllers, learning runs, checks, the report.

Exit codes: 0 success; 1 a solve or check that did not reach its goal (no backend found an
optimum, the rule diverged, the fixed point is not an optimum); 2 bad input (the message is
printed on stderr, without a traceback).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TextIO

from pictl import PictlError
from pictl._errors import AllocationError

if TYPE_CHECKING:  # pragma: no cover
    from pictl.loopfile import LoopSpec
    from solvers._report_types import CaseResult

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_GOAL", "EXIT_INPUT"]

EXIT_OK, EXIT_GOAL, EXIT_INPUT = 0, 1, 2

_DESCRIPTION = """\
pictl: predictive information (PI) of linear sensorimotor loops
(Ay, Bernigau, Der, Prokopenko 2012).

A loop file (TOML) describes the world s' = T s + V a + rho, the controller a = C s + kappa,
an objective K = PI(tau) - weights * penalties (with optional budgets) and a learning rule:

  [loop]
  T = [[0.0, 0.1], [-0.1, 0.0]]
  V = [[1.0, 0.0], [0.0, 1.0]]
  sensor_noise = [[1.0, 0.0], [0.0, 1.0]]
  [controller]
  C = [[0.5, 0.0], [0.0, 0.5]]
  [objective]
  pi_tau = 1
  state_power = 0.1
  [rule]
  name = "eq29"
  eps = 0.01
  lam = 0.002
"""

_EPILOG = """\
examples:
  pictl pi examples/loops/oscillator.toml
  pictl solve examples/loops/underactuated.toml --backend all
  pictl learn examples/loops/oscillator.toml --steps 2000 --out learn-out
  pictl check examples/loops/underactuated.toml
  pictl tradeoff examples/loops/underactuated.toml --term state-power --levels 8 --out curve
  pictl reproduce --out report

exit codes: 0 success, 1 a solve/check that did not reach its goal, 2 bad input.
"""


class _UsageError(Exception):
    """argparse found bad arguments (reported with exit code 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{self.prog}: error: {message}")


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=30, width=100)


def _wrap(text: str) -> str:
    import textwrap

    return textwrap.fill(" ".join(text.split()), width=96, break_on_hyphens=False)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``pictl`` with its five subcommands."""
    from solvers.reproduce import CASES

    import pictl

    p = _Parser(prog="pictl", description=_DESCRIPTION, epilog=_EPILOG, formatter_class=_formatter)
    p.add_argument("-V", "--version", action="version", version=f"pictl {pictl.__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    sp = sub.add_parser(
        "pi",
        help="PI, entropies and stability margin of the file's controller",
        description=_wrap(
            "PI I(S_{t+tau}; S_t) (Eq. 16, 36), state and conditional entropies (Eq. 15, 35) and the "
        "stability margin 1 - rho(R) of the loop under the file's [controller]; also the value of the "
        "file's [objective], if any."
        ),
        epilog="example:\n  pictl pi examples/loops/oscillator.toml --tau 2 --json",
        formatter_class=_formatter,
    )
    sp.add_argument("file", type=Path, help="loop file (TOML) with [loop] and [controller]")
    sp.add_argument("--tau", type=_positive_int, default=None, help="lead time (default: the file's pi_tau, else 1)")
    sp.add_argument("--json", action="store_true", help="print the results as JSON")

    ss = sub.add_parser(
        "solve",
        help="optimal controller for the file's objective, per backend",
        description=_wrap(
            "Maximise the file's [objective] (with its budgets) over the controller C: CasADi + IPOPT "
        "(exact local optima, multistart) and cvxpy (certified global optimum of the one-step PI with a "
        "state-power term). 'all' runs every installed backend and prints them side by side. Exit code 1 "
        "when no backend reaches an optimum."
        ),
        epilog="example:\n  pictl solve examples/loops/underactuated.toml --backend all --starts 4 --seed 1",
        formatter_class=_formatter,
    )
    ss.add_argument("file", type=Path, help="loop file (TOML) with [loop] and [objective]")
    ss.add_argument("--backend", choices=("auto", "casadi", "cvxpy", "all"), default="auto",
                    help="backend (default: auto = cvxpy where it can pose the problem, else casadi)")
    ss.add_argument("--starts", type=_positive_int, default=None, help="multistart count (casadi)")
    ss.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    ss.add_argument("--json", action="store_true", help='print {"backends": {name: {status, value, bound, C}}}')
    ss.add_argument("--compare", choices=("lqr",), default=None,
                    help="also show PI, Tr Sigma and motor power at the LQR gain (the file's [lqr], else Q = R = I)")

    sl = sub.add_parser(
        "learn",
        help="run the file's learning rule on the simulated loop",
        description=_wrap(
            "Simulate the loop with the controller following the file's [rule] (Sec 6) while the world "
        "model is learned online, with a progress bar. Writes trajectory.npz and learning.png (C, PI and "
        "model error over time) to --out. Exit code 1 when the run diverges."
        ),
        epilog="example:\n  pictl learn examples/loops/oscillator.toml --steps 5000 --ensemble 8 --seed 3 --out runs/osc",
        formatter_class=_formatter,
    )
    sl.add_argument("file", type=Path, help="loop file (TOML) with [loop] and [rule]")
    sl.add_argument("--steps", type=_nonneg_int, default=2000, help="learning steps (default 2000)")
    sl.add_argument("--ensemble", type=_positive_int, default=1, help="independent robots run at once (default 1)")
    sl.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    sl.add_argument("--out", type=Path, default=None, help="output directory (default: learn-<file stem>)")
    sl.add_argument("--model", choices=("auto", "rls", "true"), default="auto",
                    help="world model: rls = learned online, true = given; auto = rls when the loop has motor "
                    "noise (T, V identifiable), else true")
    sl.add_argument("--warmup", type=_nonneg_int, default=2000,
                    help="steps of model learning with C frozen before the rule starts (rls only, default 2000)")
    sl.add_argument("--quiet", action="store_true", help="no progress bar")

    sc = sub.add_parser(
        "check",
        help="cross-check the rule's fixed point against both backends",
        description=_wrap(
            "Run the file's [rule] to its fixed point, solve its paired objective (the file's "
        "[objective] if given) with both backends and print the table: value at the fixed point, CasADi "
        "best, cvxpy optimum or bound, gradient norm, distance to the optimum on Sigma, and the verdict. "
        "Exit code 0 when the fixed point is an optimum, 1 otherwise."
        ),
        epilog="example:\n  pictl check examples/loops/underactuated.toml --json",
        formatter_class=_formatter,
    )
    sc.add_argument("file", type=Path, help="loop file (TOML) with [loop] and [rule]")
    sc.add_argument("--json", action="store_true", help="print the table as JSON")

    sr = sub.add_parser(
        "reproduce",
        help="reproduce the paper's case studies and write a report",
        description=_wrap(
            "Recompute the paper's cases and write DIR/report.md with one PNG per case and a table per "
        "case putting the paper's printed value beside the computed one, every difference explained. "
        "Cases: " + ", ".join(CASES) + " (all by default). With --json the results are printed to stdout "
        "(and the report is written only if --out is given)."
        ),
        epilog="examples:\n  pictl reproduce --out report\n  pictl reproduce magic-circle multistep --json",
        formatter_class=_formatter,
    )
    sr.add_argument("cases", nargs="*", metavar="CASE", help="cases to run: " + ", ".join(CASES))
    sr.add_argument("--out", type=Path, default=None, help="report directory (default: report, unless --json)")
    sr.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    sr.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")

    from solvers.tradeoff_cli import add_tradeoff_parser

    add_tradeoff_parser(sub)
    return p


def _emit_json(obj: Any, stream: TextIO) -> None:
    from solvers._report_types import jsonable

    json.dump(jsonable(obj), stream, indent=2, allow_nan=False)
    stream.write("\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pictl`` command.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 success, 1 goal not reached, 2 bad input.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except _UsageError as exc:
        sys.stderr.write(f"{exc}\n")
        return EXIT_INPUT
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help(sys.stdout)
        return EXIT_INPUT
    handler = {
        "pi": cmd_pi,
        "solve": cmd_solve,
        "learn": cmd_learn,
        "check": cmd_check,
        "reproduce": cmd_reproduce,
        "tradeoff": cmd_tradeoff,
    }[args.command]
    try:
        return handler(args)
    except AllocationError as exc:  # a count checked before numpy tried to allocate it
        sys.stderr.write(f"pictl {args.command}: error: the request does not fit in memory ({exc}); "
                         "use a smaller --ensemble, --steps or --starts\n")
        return EXIT_INPUT
    except PictlError as exc:
        sys.stderr.write(f"pictl {args.command}: error: {exc}\n")
        return EXIT_INPUT
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:
        sys.stderr.write(f"pictl {args.command}: error: {exc}\n")
        return EXIT_INPUT
    except MemoryError as exc:  # e.g. --ensemble far beyond the machine: a bad count, not a crash
        detail = " ".join(str(exc).split()) or "out of memory"
        sys.stderr.write(f"pictl {args.command}: error: the request does not fit in memory ({detail}); "
                         "use a smaller --ensemble, --steps or --starts\n")
        return EXIT_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("pictl: interrupted\n")
        return 130


# -- commands -------------------------------------------------------------------------------


def _load(path: Path) -> LoopSpec:
    from pictl.loopfile import load_loop

    return load_loop(path)


def cmd_pi(args: argparse.Namespace) -> int:
    """``pictl pi``: :func:`pictl.analyze` of the file's controller, and its objective's value."""
    import pictl

    spec = _load(args.file)
    if spec.C is None:
        raise PictlError(
            f"{spec.path}: [controller]: missing table; 'pictl pi' evaluates the file's controller C "
            f"(an {spec.loop.m} x {spec.loop.n} matrix; C = zeros gives the open loop)"
        )
    tau = args.tau if args.tau is not None else spec.tau
    a = pictl.analyze(spec.loop, spec.C, tau)
    obj_val = None if spec.objective is None else spec.objective.value(spec.loop, spec.C)
    budgets = [{"budget": repr(b), "value": b.value(spec.loop, spec.C), "limit": b.limit} for b in spec.budgets]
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
        _emit_json(out, sys.stdout)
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


#: Options of ``pictl solve`` each backend takes (cvxpy's convex route has no starts).
BACKEND_OPTIONS: dict[str, tuple[str, ...]] = {"casadi": ("starts", "seed"), "cvxpy": ()}


def _options_for(backend: str, spec: LoopSpec, options: dict[str, Any]) -> dict[str, Any]:
    """The options ``backend`` accepts; for ``auto`` those of the backend :func:`solvers.maximize` will pick."""
    from solvers._registry import backend_module

    if backend == "auto":
        cv = backend_module("cvxpy")
        backend = "cvxpy" if cv.can_pose(spec.loop, spec.objective, spec.budgets) is None else "casadi"
    return {k: v for k, v in options.items() if v is not None and k in BACKEND_OPTIONS.get(backend, ())}


def _solve_one(spec: LoopSpec, backend: str, options: dict[str, Any]) -> tuple[str, dict[str, Any], bool]:
    """Run one backend; a backend module that is missing becomes a 'not_available' row."""
    import solvers

    try:
        opts = _options_for(backend, spec, options)
        res = solvers.maximize(spec.loop, spec.objective, backend, constraints=spec.budgets, **opts)
    except ImportError as exc:
        return backend, {"status": "not_available", "value": None, "bound": None, "C": None,
                         "message": f"backend module missing: {exc}"}, False
    return res.backend, res.to_dict(), bool(res.ok)


def _num(x: object, digits: int = 6) -> str:
    return "-" if x is None else f"{float(x):.{digits}f}"  # type: ignore[arg-type]


def cmd_solve(args: argparse.Namespace) -> int:
    """``pictl solve``: :func:`solvers.maximize` on the file's objective, one or all backends."""
    import numpy as np

    import solvers
    from solvers._report_types import text_table

    spec = _load(args.file)
    if spec.objective is None:
        raise PictlError(f"{spec.path}: [objective]: missing table; 'pictl solve' needs an objective, e.g. "
                         "[objective] pi_tau = 1, state_power = 0.1")
    if args.backend == "all":
        names = [b for b, ok in solvers.available().items() if ok]
    else:
        names = [args.backend]
    options = {"starts": args.starts, "seed": args.seed}
    table: dict[str, dict[str, Any]] = {}
    any_ok = False
    for b in names:
        key, d, ok = _solve_one(spec, b, options)
        table[key] = d
        any_ok |= ok
    comparison = None
    if args.compare == "lqr":
        from solvers.tradeoff_cli import format_comparison, lqr_comparison

        comparison = lqr_comparison(spec, table)
    if args.json:
        _emit_json({"file": str(spec.path), "objective": repr(spec.objective),
                    "budgets": [repr(b) for b in spec.budgets], "backends": table,
                    **({"compare": comparison} if comparison is not None else {})}, sys.stdout)
        return EXIT_OK if any_ok else EXIT_GOAL
    print(f"{spec.path}: maximise {spec.objective!r}" + (f" s.t. {', '.join(map(repr, spec.budgets))}" if spec.budgets else "")
          + f" over C ({spec.loop.m} x {spec.loop.n})")
    keys = list(table)
    rows = [
        ["status"] + [table[k]["status"] for k in keys],
        ["value"] + [_num(table[k].get("value")) for k in keys],
        ["bound"] + [_num(table[k].get("bound")) for k in keys],
        ["iterations"] + [str(table[k].get("iterations") or "-") for k in keys],
        ["time (s)"] + [_num(table[k].get("solve_time"), 3) for k in keys],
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
    """``pictl learn``: simulate the loop under the file's rule (see :mod:`pictl.learning`)."""
    from solvers._report_learning import run_learn_command

    return run_learn_command(args)


def cmd_check(args: argparse.Namespace) -> int:
    """``pictl check``: the cross-check table of the rule's fixed point."""
    from solvers._report_learning import run_check_command

    return run_check_command(args)


def cmd_tradeoff(args: argparse.Namespace) -> int:
    """``pictl tradeoff``: see :mod:`solvers.tradeoff_cli`."""
    from solvers.tradeoff_cli import run_tradeoff

    return run_tradeoff(args)


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``pictl reproduce``: run the cases, write the report, optionally print JSON."""
    from solvers.reproduce import results_json, run_cases, write_report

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
        _emit_json(results_json(results), sys.stdout)
    skipped = [r for r in results if r.skipped]
    return EXIT_GOAL if skipped else EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
