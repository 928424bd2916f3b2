"""The markdown of ``DIR/report.md``: summary, one section per case, errata."""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import pictl
from solvers.app._report_types import CaseResult
from solvers.app.formatting import md_cell

__all__ = ["errata_items", "render_report"]

PAPER = (
    "N. Ay, H. Bernigau, R. Der, M. Prokopenko, *Information driven self-organization: the dynamical "
    "system approach to autonomous robot behavior*, Theory in Biosciences 131 (2012)"
)


def errata_items() -> list[str]:
    """The errata of the paper, each with the number that shows it, computed now."""
    R = np.array([[0.5, 0.8], [0.0, 0.3]])
    exact = float(pictl.predictive_information(R, np.eye(2)))
    eq20 = float(pictl.isotropic_pi(R))
    o5 = pictl.cases.magic_circle_optimum(0.5, 0.2, 0.1)
    o1 = pictl.cases.magic_circle_optimum(1.0, 0.2, 0.1)
    arg_m = float(np.arctan2(o1.eig_M[1], o1.eig_M[0]))
    printed_dev = abs(float(np.arctan2(0.90, 0.43)) - arg_m) / arg_m
    return [
        "**Eq. 19/20 hold only for normal R** (R R^T = R^T R), not for every R under isotropic noise. "
        f"Counterexample R = [[0.5, 0.8], [0, 0.3]], D = I: exact PI {exact:.6f} nats, Eq. 20 gives {eq20:.6f}. "
        "Eq. 27 and 29 are gradients of Eq. 20, so the paper's rules ascend the exact PI only where R is normal "
        "(see `pictl check` and the cross-check section). The same holds for Tr Sigma in Appendix 8.2.",
        "**Eq. 26 is per dimension.** In 2-D, I - R R^T = (1 - mu) I gives I = -1/2 ln det((1 - mu) I) = "
        "-ln(1 - mu); the paper prints -1/2 ln(1 - mu).",
        "**Sec 6.1 stationary PI is per dimension.** At the fixed point R R^T = gamma I of Eq. 29, "
        "I = -(n/2) ln(1 - gamma) = (n/2) ln(eps/lambda); the paper prints 1/2 ln(eps/lambda).",
        "**Sec 4.3 sign of phi\\*.** M(omega) rotates the other way from U(omega), so with the paper's own "
        f"definitions of U and M the PI maximum is at phi\\* = {o5.phi_star:.2f} for omega = 0.5 (printed +0.52); "
        f"the eigenvalues of P agree ({o5.eig_P[0]:.2f} ± {o5.eig_P[1]:.2f}i, printed 0.87 ± 0.49i).",
        f"**Sec 4.3, omega = 1.** The printed phi = 1.15 (-1.15 here) is not the maximum: the maximum is at "
        f"phi = {o1.phi_star:.2f} with P eigenvalues {o1.eig_P[0]:.2f} ± {o1.eig_P[1]:.2f}i. The printed "
        f"0.43 ± 0.90i is P at phi = -1.15 and would be a {printed_dev:.1%} frequency deviation, against the "
        f"paper's own bound of 5 %; the computed deviation is {o1.frequency_deviation:.1%}.",
        "**Sec 5, local maxima 'for tau > 1'.** At tau = 2 there is none in 0 < phi < pi (Fig. 2's caption "
        "lists local maxima only for tau = 3, 4, which agrees with the computation).",
        "**Entropy constant (Eq. 15, 35).** The Gaussian entropy is 1/2 ln det Sigma + (n/2) ln(2 pi e); the "
        "paper prints (n/2) ln 2 pi e^2. The constant cancels in every PI value.",
        "**Sec 6.3, weight decay.** K = I - lambda Tr(C^T C) has no global maximum for any lambda: a finite C "
        "can bring the spectral radius of R to 1, where I diverges while Tr(C^T C) stays finite (for T = w U(omega), "
        "C = c U(omega) with c -> 1 - w). The fixed point of Eq. 32 for large lambda is a local maximum "
        "(see the cross-check section); 'the resonance can be reestablished' holds locally.",
        "**Trace approximation (Sec 3.2.5)** I ~ 1/2 Tr(R R^T) is a small-R expansion, valid for strongly "
        "damped R only (not an error, a range of validity).",
    ]


def _case_section(r: CaseResult, out: Path) -> list[str]:
    lines = [f"## {r.title}", ""]
    if r.skipped:
        lines += [f"**Not run:** {r.skipped}", ""]
        return lines
    if r.summary:
        lines += [r.summary, ""]
    if r.figure is not None:
        rel = Path(r.figure).name if Path(r.figure).parent == out else str(r.figure)
        lines += [f"![{r.name}]({rel})", ""]
    if r.comparisons:
        lines += [
            "| quantity | paper (printed) | computed | verdict | explanation / how checked |",
            "|---|---|---|---|---|",
        ]
        for c in r.comparisons:
            verdict = "agrees" if c.agrees else "**DIFFERS**"
            lines.append(
                f"| {md_cell(c.quantity)} | {md_cell(c.paper)} | {md_cell(c.computed)} | {verdict} "
                f"| {md_cell(c.note)} |"
            )
        lines.append("")
    lines += [f"_Computed in {r.seconds:.1f} s._", ""]
    return lines


def render_report(results: Sequence[CaseResult], out: Path, seconds: float, command: str) -> str:
    """The full markdown text of the report.

    Parameters
    ----------
    results : sequence of CaseResult
    out : Path
        The report directory (figure links are relative to it).
    seconds : float
        Total wall time.
    command : str
        The command line that produced it.
    """
    now = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    lines = [
        "# pictl reproduction report",
        "",
        f"Paper: {PAPER}.",
        "",
        f"Written by `{command}` (pictl {pictl.__version__}) on {now} in {seconds:.1f} s. Every number is "
        "computed exactly (stationary covariance from the discrete Lyapunov equation, Eq. 13), never from "
        "a closed form that may not hold. Information is in nats, angles in rad. Rows marked **DIFFERS** "
        "are differences from the printed paper, each with its explanation; the errata are collected at the end.",
        "",
        "## Summary",
        "",
        "| case | section | rows | agree | differ | time (s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        if r.skipped:
            lines.append(f"| {r.name} | {md_cell(r.title)} | - | - | - | not run: {md_cell(r.skipped)} |")
        else:
            n = len(r.comparisons)
            lines.append(
                f"| [{r.name}](#{_anchor(r.title)}) | {md_cell(r.title)} | {n} | {n - r.n_differences} | "
                f"{r.n_differences} | {r.seconds:.1f} |"
            )
    lines.append("")
    for r in results:
        lines += _case_section(r, out)
    lines += [
        "## Errata",
        "",
        "Differences between the printed paper and the exact results (the numbers are computed when the report "
        "is written):",
        "",
    ]
    lines += [f"{i}. {e}" for i, e in enumerate(errata_items(), 1)]
    names = " ".join(r.name for r in results)
    lines += [
        "",
        "## Reproduce",
        "",
        "```sh",
        f"pictl reproduce {names} --out {out}",
        f"pictl reproduce {names} --json   # the numbers as JSON on stdout",
        "```",
        "",
    ]
    return "\n".join(lines)


def _anchor(title: str) -> str:
    keep = "".join(ch for ch in title.lower() if ch.isalnum() or ch in " -")
    return keep.strip().replace(" ", "-")
