"""The ``pictl`` command: PI of a loop file, optimal controllers, learning runs, checks, the report.

Exit codes: 0 success; 1 a solve or check that did not reach its goal (no backend found an
optimum, the rule diverged, the fixed point is not an optimum); 2 bad input (the message is
printed on stderr, without a traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import pictl
from pictl import AllocationError, PictlError
from solvers._options import choices_of
from solvers.app._report_types import CASE_TITLES
from solvers.app.arguments import EXIT_GOAL, EXIT_INPUT, EXIT_OK, lead_time, nonneg_int, seconds
from solvers.app.arguments import formatter as _formatter
from solvers.app.arguments import positive_int as _positive_int
from solvers.app.arguments import wrap as _wrap
from solvers.app.commands import cmd_check, cmd_learn, cmd_pi, cmd_reproduce, cmd_solve
from solvers.app.sweep_command import add_sweep_parser, run_sweep
from solvers.app.tradeoff_command import add_tradeoff_parser, run_tradeoff
from solvers.convex.options import ConvexOptions

__all__ = ["EXIT_GOAL", "EXIT_INPUT", "EXIT_OK", "build_parser", "main"]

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


#: What to make smaller when a command's request does not fit in memory (its own flags or spec keys).
MEMORY_KNOBS = {
    "pi": "a smaller loop in the file",
    "solve": "a smaller --starts",
    "learn": "a smaller --ensemble or --steps",
    "check": "a smaller loop in the file",
    "reproduce": "fewer cases",
    "sweep": "a smaller grid in the spec ([world] seeds, the swept lists) or smaller [simulate] ensemble/steps",
    "tradeoff": "fewer --levels or --budgets",
}


def _memory_advice(command: str, detail: str) -> str:
    return (f"pictl {command}: error: the request does not fit in memory ({detail}); "
            f"use {MEMORY_KNOBS.get(command, 'a smaller request')}\n")


class _UsageError(Exception):
    """argparse found bad arguments (reported with exit code 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{self.prog}: error: {message}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``pictl`` with its subcommands (pi, solve, learn, check, reproduce, sweep, tradeoff)."""
    cases = tuple(CASE_TITLES)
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
    sp.add_argument("--tau", type=lead_time, default=None, help="lead time (default: the file's pi_tau, else 1)")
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
    ss.add_argument("--method", choices=choices_of(ConvexOptions, "method"), default=None,
                    help="cvxpy route: auto (default: the certified route chosen by size, with fallbacks), "
                    "cspace (L-BFGS-B over C, certified by the Lagrange dual), newton (barrier Newton on the "
                    "lifted log-det program) or conic (cvxpy + the conic solver)")
    ss.add_argument("--solver", choices=choices_of(ConvexOptions, "solver"), default=None,
                    help="conic solver of the cvxpy backend (default clarabel)")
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
        epilog="example:\n  pictl learn examples/loops/oscillator.toml --steps 5000 --ensemble 8 --seed 3 "
        "--out runs/osc",
        formatter_class=_formatter,
    )
    sl.add_argument("file", type=Path, help="loop file (TOML) with [loop] and [rule]")
    sl.add_argument("--steps", type=nonneg_int, default=2000, help="learning steps (default 2000)")
    sl.add_argument("--ensemble", type=_positive_int, default=1, help="independent robots run at once (default 1)")
    sl.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    sl.add_argument("--out", type=Path, default=None, help="output directory (default: learn-<file stem>)")
    sl.add_argument("--model", choices=("auto", "rls", "true"), default="auto",
                    help="world model: rls = learned online, true = given; auto = rls when the loop has motor "
                    "noise (T, V identifiable), else true")
    sl.add_argument("--warmup", type=nonneg_int, default=2000,
                    help="steps of model learning with C frozen before the rule starts (rls only, default 2000)")
    sl.add_argument("--quiet", action="store_true", help="no progress bar")

    sc = sub.add_parser(
        "check",
        help="where can the rule settle, does it get there, is that the optimum (both backends)",
        description=_wrap(
            "Check the file's [rule] against its paired objective (the file's [objective] if given): the "
        "rule's domain, a short run of its mean iteration, both backends, and the rule's stationary points "
        "found directly, each with its class for the objective, its stability under the rule (attracting, "
        "saddle, repelling), residual, unstable directions and leading eigenvalues. Exit code 0 when the rule "
        "settles at an optimum, 1 otherwise."
        ),
        epilog="example:\n  pictl check examples/loops/underactuated.toml --json",
        formatter_class=_formatter,
    )
    sc.add_argument("file", type=Path, help="loop file (TOML) with [loop] and [rule]")
    sc.add_argument("--json", action="store_true", help="print the table as JSON")
    sc.add_argument("--time-limit", type=seconds, default=60.0,
                    help="seconds for the whole check (default 60); at the limit it reports what it knows")

    sr = sub.add_parser(
        "reproduce",
        help="reproduce the paper's case studies and write a report",
        description=_wrap(
            "Recompute the paper's cases and write DIR/report.md with one PNG per case and a table per "
        "case putting the paper's printed value beside the computed one, every difference explained. "
        "Cases: " + ", ".join(cases) + " (all by default). With --json the results are printed to stdout "
        "(and the report is written only if --out is given)."
        ),
        epilog="examples:\n  pictl reproduce --out report\n  pictl reproduce magic-circle multistep --json",
        formatter_class=_formatter,
    )
    sr.add_argument("cases", nargs="*", metavar="CASE", help="cases to run: " + ", ".join(cases))
    sr.add_argument("--out", type=Path, default=None, help="report directory (default: report, unless --json)")
    sr.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    sr.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    add_sweep_parser(sub)
    add_tradeoff_parser(sub)
    return p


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
        "sweep": run_sweep,
        "tradeoff": run_tradeoff,
    }[args.command]
    try:
        return handler(args)
    except AllocationError as exc:  # a count checked before numpy tried to allocate it
        sys.stderr.write(_memory_advice(args.command, str(exc)))
        return EXIT_INPUT
    except PictlError as exc:
        sys.stderr.write(f"pictl {args.command}: error: {exc}\n")
        return EXIT_INPUT
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:
        sys.stderr.write(f"pictl {args.command}: error: {exc}\n")
        return EXIT_INPUT
    except MemoryError as exc:  # e.g. --ensemble far beyond the machine: a bad count, not a crash
        detail = " ".join(str(exc).split()) or "out of memory"
        sys.stderr.write(_memory_advice(args.command, detail))
        return EXIT_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("pictl: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
