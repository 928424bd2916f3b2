"""``pictl sweep SPEC.toml --out DIR [--scheduler ADDRESS | --workers N]``: a study from a spec file.

:func:`add_sweep_parser` registers the subcommand on the ``pictl`` parser,
:func:`run_sweep` runs it: :func:`solvers.study.spec.load_spec`, :func:`solvers.sweep`
with a progress bar, a copy of the spec and the Parquet store in ``DIR``, and a summary
table per grid point (seeds pooled). Exit codes: 0 every task ran, 1 some task failed,
2 bad input, 130 interrupted (what finished is kept in ``DIR``; rerun to resume).
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pictl import PictlError
from solvers.app.arguments import nonneg_int, positive_int, seconds
from solvers.crosscheck import Conclusion
from solvers.study.run import sweep
from solvers.study.spec import load_spec
from solvers.study.store import outcome

CONCLUSIONS = tuple(c.value for c in Conclusion)
#: Column headers of the conclusion counts (the table's caption spells them out).
SHORT = {"global optimum": "global", "local optimum": "local", "stationary but not optimal": "station",
         "not stationary": "not st.", "not converged": "no conv"}
#: Width of the summary table, and how many distinct failure reasons are printed.
WIDTH, REASONS = 100, 3

__all__ = ["add_sweep_parser", "failure_reasons", "run_sweep", "summary_rows"]

_HELP = """\
Run a study described by a spec file (TOML): a loop file or a random family of worlds, a kind
(solve, crosscheck, simulate), its objective or rule and options; every scalar key given as a list
is swept (Cartesian product). Tasks run on dask.distributed: a local cluster of --workers processes
(default: one per core) or the cluster at --scheduler. Results stream into DIR/parts/*.parquet (one
row per task) with DIR/summary.json; rerunning the same spec into the same DIR computes only the
tasks not yet there. Exit code 1 when a task failed, 130 when interrupted (rerun to resume)."""


def add_sweep_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to ``subparsers`` (from ``ArgumentParser.add_subparsers``)."""
    p = subparsers.add_parser(
        "sweep",
        help="run a study from a spec file on dask.distributed (resumable Parquet output)",
        description=_HELP,
        epilog="example:\n  pictl sweep examples/sweeps/eq29_vs_optimum.toml --out eq29-study --workers 2",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", type=Path, help="sweep spec file (TOML), see examples/sweeps/")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: sweep-<spec stem>)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of a running dask scheduler, e.g. tcp://10.0.0.5:8786")
    where.add_argument("--workers", type=positive_int, default=None,
                       help="worker processes of the local cluster (default: the core count)")
    p.add_argument("--retries", type=nonneg_int, default=3, help="retries of tasks whose worker died (default 3)")
    p.add_argument("--save-every", type=seconds, default=5.0, metavar="SECONDS",
                   help="seconds between part files written to the output directory (default 5)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _group_key(label: dict[str, Any], swept: Sequence[str]) -> tuple[Any, ...]:
    return tuple(label.get(k) for k in swept if k != "seed")


def summary_rows(spec: Any, results: Sequence[Any]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the summary table: one row per grid point with the seeds pooled."""
    swept = [k for k in spec.swept if k != "seed"]
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for task, res in zip(spec.tasks, results, strict=False):
        o = {"status": "not run"} if res is None else outcome(res)
        groups.setdefault(_group_key(task.label, spec.swept), []).append(o)

    def mean(xs: list[float | None]) -> str:
        v = [x for x in xs if x is not None]
        return "-" if not v else f"{sum(v) / len(v):.4g}"

    if spec.kind == "crosscheck":
        header = [*swept, "tasks", "failed", *(SHORT.get(c, c) for c in CONCLUSIONS), "K(fp)", "optimum", "gap"]
    elif spec.kind == "solve":
        header = [*swept, "tasks", "failed", "ok", "value", "bound"]
    else:
        header = [*swept, "tasks", "failed", "diverged", "final PI"]
    if spec.kind == "crosscheck":  # only the conclusions that occur, so that the table fits WIDTH columns
        seen = {o.get("conclusion") for os_ in groups.values() for o in os_}
        shown = [c for c in CONCLUSIONS if c in seen]
        header = [h for h in header if h not in {SHORT[c] for c in CONCLUSIONS if c not in seen}]
    rows = []
    for key, os_ in groups.items():
        failed = sum(o["status"] in ("failed", "not run") for o in os_)
        row = [str(k) for k in key] + [str(len(os_)), str(failed)]
        if spec.kind == "crosscheck":
            row += [str(sum(o.get("conclusion") == c for o in os_)) for c in shown]
            row += [mean([o.get("value") for o in os_]), mean([o.get("bound") for o in os_]),
                    mean([o.get("gap") for o in os_])]
        elif spec.kind == "solve":
            ok = sum(o["status"] in ("optimal", "optimal_inaccurate", "local_optimum") for o in os_)
            row += [str(ok), mean([o.get("value") for o in os_]), mean([o.get("bound") for o in os_])]
        else:
            row += [str(sum(o["status"] == "diverged" for o in os_)), mean([o.get("value") for o in os_])]
        rows.append(row)
    return header, rows


def failure_reasons(results: Sequence[Any], limit: int = REASONS) -> list[tuple[str, int]]:
    """The first ``limit`` distinct messages of failed results, with how many results gave each."""
    counts: dict[str, int] = {}
    for res in results:
        if res is None:
            continue
        o = outcome(res)
        if o["status"] == "failed":
            msg = " ".join(str(o.get("message") or "no message").split())
            counts[msg] = counts.get(msg, 0) + 1
    return list(counts.items())[:limit]


def _print_table(title: str, header: list[str], rows: list[list[str]], caption: str | None = None) -> None:
    """Title, the table (columns right-aligned, two spaces apart) and the caption folded to :data:`WIDTH`."""
    widths = [max(len(r[j]) for r in [header, *rows]) for j in range(len(header))]
    print(textwrap.fill(title, WIDTH))
    for r in [header, ["-" * w for w in widths], *rows]:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
    if caption:
        print(textwrap.fill(caption, WIDTH))


def run_sweep(args: argparse.Namespace) -> int:
    """Run ``pictl sweep`` with parsed ``args``; returns the exit code (0, 1, 2 or 130)."""
    try:
        spec = load_spec(args.spec)
    except PictlError as exc:
        sys.stderr.write(f"pictl sweep: error: {exc}\n")
        return 2
    out = args.out if args.out is not None else Path(f"sweep-{args.spec.stem}")
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "spec.toml").write_text(args.spec.read_text(encoding="utf-8"), encoding="utf-8")
    except OSError as exc:
        sys.stderr.write(f"pictl sweep: error: cannot write to {out} ({exc})\n")
        return 2
    where = args.scheduler or f"a local cluster of {args.workers or 'one worker per core'}"
    sys.stderr.write(f"{spec.path}: {spec.title}: {len(spec.tasks)} {spec.kind} tasks on {where}\n")
    try:
        results = sweep(spec.tasks, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet,
                        out=out, retries=args.retries, save_every=args.save_every)
    except KeyboardInterrupt:
        sys.stderr.write(f"pictl sweep: interrupted; finished tasks are kept in {out}: rerun the same command to "
                         "resume\n")
        return 130
    except PictlError as exc:
        sys.stderr.write(f"pictl sweep: error: {exc}\n")
        return 2
    except OSError as exc:  # e.g. no scheduler at the address
        sys.stderr.write(f"pictl sweep: error: {exc}\n")
        return 2
    st = results.stats
    header, rows = summary_rows(spec, results)
    caption = None
    if spec.kind == "crosscheck":
        named = ", ".join(f"{SHORT[c]} = {c}" for c in CONCLUSIONS if SHORT[c] in header)
        caption = f"fixed points: {named}; K(fp): the objective at the fixed point"
    _print_table(f"{spec.title} ({spec.kind}, {st.total} tasks)", header, rows, caption)
    print(f"{st.computed} computed, {st.reused} restored from {out}, {st.failed} failed, "
          f"{len(st.workers)} workers, {st.elapsed:.1f} s")
    print(f"rows in {out / 'parts'}, summary in {out / 'summary.json'}")
    reasons = failure_reasons(results)
    if reasons:
        print(f"failures, the first {len(reasons)} distinct reasons (every one: the rows' message column):")
        for msg, k in reasons:
            print(f"  {k} x {msg[:300]}")
    return 1 if st.failed else 0
