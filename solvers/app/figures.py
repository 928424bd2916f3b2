"""Figures of the reproduction report and of ``pictl learn`` (matplotlib, Agg, no display).

Figures are drawn on :class:`matplotlib.figure.Figure` objects directly, never through
``pyplot``, so no GUI backend is touched and no global figure state leaks into a user's
session. Every function writes one PNG and returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from pictl import cases, plot_landscape
from pictl.display import log_time_axis

if TYPE_CHECKING:  # pragma: no cover
    from pictl.learning import Trajectory

__all__ = [
    "STYLE",
    "oscillator_figure",
    "resonance_figure",
    "magic_circle_figure",
    "multistep_figure",
    "learning_figure",
    "table_figure",
    "trajectory_figure",
]

#: rc settings of every figure: sizes chosen to stay readable at the written size.
STYLE: Any = {  # matplotlib types rc keys as literals; this is a plain rc dict
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.6,
    "savefig.dpi": 110,
}
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
PI_LABEL = "PI  I(S$_{t+1}$; S$_t$)  (nats)"


def _pi_ticks(ax: Axes, lo: float, hi: float) -> None:
    """Ticks at multiples of pi/4 between ``lo`` and ``hi`` with pi labels."""
    names = {0: "0", 1: "π/4", 2: "π/2", 3: "3π/4", 4: "π", 5: "5π/4", 6: "3π/2", 7: "7π/4", 8: "2π"}
    ks = [k for k in range(-8, 9) if lo - 1e-9 <= k * np.pi / 4 <= hi + 1e-9]
    ax.set_xticks([k * np.pi / 4 for k in ks])
    ax.set_xticklabels([("−" + names[-k]) if k < 0 else names[k] for k in ks])


def _save(fig: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    return path


def oscillator_figure(rows: Sequence[Mapping[str, Any]], cs: Sequence[float], ms: Sequence[float], path: Path) -> Path:
    """Sec 4.1: PI over phi, one panel per c, one curve per m, maxima marked."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(12, 3.8), layout="constrained")
        axes = fig.subplots(1, len(cs))
        for ax, c in zip(np.atleast_1d(axes), cs, strict=False):
            for k, m in enumerate(ms):
                r = next(r for r in rows if r["c"] == c and r["m"] == m)
                ax.plot(r["phi"], r["landscape"], color=_COLORS[k], label=f"m = {m}")
                for mx in r["maxima"]:
                    if 0 <= mx["phi"] <= np.pi:
                        ax.plot(mx["phi"], mx["pi"], "v", color=_COLORS[k], ms=8, mec="black", mew=0.6)
            ax.axvline(np.pi / 2, color="gray", ls=":", lw=1)
            _pi_ticks(ax, 0, np.pi)
            ax.set_xlabel("controller angle φ (rad)")
            ax.set_title(f"c = {c}")
        first = np.atleast_1d(axes)[0]
        first.set_ylabel(PI_LABEL)
        first.plot([], [], "v", color="gray", mec="black", mew=0.6, label="maximum of PI")
        first.plot([], [], ":", color="gray", lw=1, label="φ = π/2")
        handles, labels = first.get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=len(labels))
        fig.suptitle("Sec 4.1 random world R = c U(φ), D = diag(1 − m, 1 + m): maxima at φ = π/2 (period 4)")
        return _save(fig, path)


def resonance_figure(runs: Sequence[Mapping[str, Any]], c: float, w: float, path: Path) -> Path:
    """Sec 4.2: PI over phi for several world frequencies omega, phi = omega marked."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(8, 4.5), layout="constrained")
        ax = fig.subplots()
        for k, r in enumerate(runs):
            col = _COLORS[k % len(_COLORS)]
            ax.plot(r["phi"], r["landscape"], color=col, label=f"ω = {r['omega']}")
            ax.axvline(r["omega"], color=col, ls="--", lw=1)
            ax.plot(r["phi_star"], r["pi_star"], "*", color=col, ms=13, mec="black", mew=0.6)
        ax.plot([], [], "k--", lw=1, label="φ = ω (dashed)")
        ax.plot([], [], "*", color="gray", ms=12, mec="black", mew=0.6, label="maximum of PI")
        _pi_ticks(ax, -np.pi, np.pi)
        ax.set_xlabel("controller angle φ (rad)")
        ax.set_ylabel(PI_LABEL)
        ax.set_title(f"Sec 4.2 resonance: R = c U(φ) + w U(ω), c = {c}, w = {w}, D = I")
        ax.set_ylim(top=1.12 * max(float(r["pi_star"]) for r in runs))
        ax.legend(loc="upper left", ncol=2)
        return _save(fig, path)


def _eig_panel(ax: Axes, sweep: Sequence[Mapping[str, Any]], points: Sequence[Mapping[str, Any]],
               window: tuple[float, float, float, float] | None) -> None:
    t = np.linspace(0, np.pi / 2, 400)
    ax.plot(np.cos(t), np.sin(t), color="lightgray", lw=1, label="unit circle")
    eM = np.array([s["eig_M"] for s in sweep])
    eP = np.array([s["eig_P"] for s in sweep])
    ax.plot(eM[:, 0], eM[:, 1], ".", color=_COLORS[0], ms=5, label="eig M(ω), sweep")
    ax.plot(eP[:, 0], eP[:, 1], "x", color=_COLORS[1], ms=4, label="eig P at φ*, sweep")
    for p in points:
        ax.plot(*p["eig_M"], "o", color=_COLORS[0], ms=11, mfc="none", mew=1.8)
        ax.plot(*p["eig_P"], "s", color=_COLORS[1], ms=11, mfc="none", mew=1.8)
        ax.plot(*p["paper_eig_P"], "^", color="black", ms=9, mfc="none", mew=1.4)
    if window is None:
        ax.set_xlim(0.0, 1.05)
        ax.set_ylim(0.0, 1.05)
        for p in points:
            ax.annotate(f"ω = {p['omega']}", p["eig_M"], xytext=(-62, -4), textcoords="offset points", fontsize=9,
                        arrowprops={"arrowstyle": "-", "color": "gray"})
    else:
        ax.set_xlim(window[0], window[1])
        ax.set_ylim(window[2], window[3])
    ax.set_aspect("equal")
    ax.set_xlabel("Re λ")
    ax.set_ylabel("Im λ (upper eigenvalue)")


def magic_circle_figure(
    points: Sequence[Mapping[str, Any]],
    sweep: Sequence[Mapping[str, Any]],
    c: float,
    w: float,
    path: Path,
) -> Path:
    """Sec 4.3: eigenvalues of M and P in the complex plane (with zooms), frequency deviation, PI over phi."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(14, 8.6), layout="constrained")
        top, bottom = fig.subfigures(2, 1, height_ratios=[1.1, 1])  # type: ignore[misc]  # an array of two
        axs = top.subplots(1, 3)
        _eig_panel(axs[0], sweep, points, None)
        axs[0].set_title("eigenvalues over −π/3 < ω < π/3")
        for ax, p in zip(axs[1:], points, strict=False):
            pts = np.array([p["eig_M"], p["eig_P"], p["paper_eig_P"]])
            (x0, y0), h = pts.mean(axis=0), 0.5 * float(np.ptp(pts, axis=0).max()) + 0.025
            _eig_panel(ax, sweep, [p], (x0 - h, x0 + h, y0 - h, y0 + h))
            ax.set_title(f"zoom at ω = {p['omega']}")
        axs[0].plot([], [], "o", color=_COLORS[0], mfc="none", mew=1.8, label="eig M(ω), ω = 0.5, 1")
        axs[0].plot([], [], "s", color=_COLORS[1], mfc="none", mew=1.8, label="eig P at φ*, ω = 0.5, 1")
        axs[0].plot([], [], "^", color="black", mfc="none", mew=1.4, label="eig P printed in the paper")
        handles, labels = axs[0].get_legend_handles_labels()
        top.legend(handles, labels, loc="outside right center", fontsize=9)

        ax1, ax2 = bottom.subplots(1, 2)
        om = np.array([s["omega"] for s in sweep])
        dev = np.array([s["frequency_deviation"] for s in sweep])
        ax1.plot(om, 100 * dev, "o-", color=_COLORS[2], ms=3, label="computed")
        ax1.axhline(5.0, color="black", ls="--", lw=1, label="paper: < 5 %")
        ax1.set_xlabel("world frequency ω (rad)")
        ax1.set_ylabel("relative frequency deviation (%)")
        ax1.set_title(r"$|\arg\lambda_P - \arg\lambda_M|\,/\,\arg\lambda_M$ at the PI maximum")
        ax1.set_ylim(0, 7)
        ax1.legend(loc="upper center", ncol=2)

        phi = np.linspace(-np.pi, np.pi, 1201)
        for k, p in enumerate(points):
            col = _COLORS[3 + k]
            y = cases.magic_circle_pi(phi, c, w, p["omega"])
            ax2.plot(phi, y, color=col, label=f"ω = {p['omega']}")
            ax2.plot(p["phi_star"], p["pi_star"], "*", color=col, ms=14, mec="black", mew=0.6)
            ax2.axvline(p["paper_phi_star"], color=col, ls=":", lw=1.4)
            ax2.axvline(-p["paper_phi_star"], color=col, ls="-.", lw=1.0)
        ax2.plot([], [], "*", color="gray", ms=12, mec="black", mew=0.6, label="computed maximum φ*")
        ax2.plot([], [], ":", color="gray", lw=1.4, label="paper's printed φ* (+0.52, +1.15)")
        ax2.plot([], [], "-.", color="gray", lw=1.0, label="mirrored (−0.52, −1.15)")
        _pi_ticks(ax2, -np.pi, np.pi)
        ax2.set_xlabel("controller angle φ (rad)")
        ax2.set_ylabel(PI_LABEL)
        ax2.set_title("PI over φ: the maximum sits at φ ≈ −ω with the paper's U and M")
        ax2.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)  # beside the curves, not on them
        fig.suptitle(f"Sec 4.3 magic circle: R = c U(φ) + w M(ω), c = {c}, w = {w}, D = I; P = R/√det R")
        return _save(fig, path)


def multistep_figure(
    phi: np.ndarray,
    curves: Mapping[int, np.ndarray],
    entries: Sequence[Mapping[str, Any]],
    c: float,
    m: float,
    path: Path,
) -> Path:
    """Fig. 2: tau-step PI over phi, one panel per tau (:func:`pictl.plot_landscape`), maxima marked."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(11, 7), layout="constrained")
        axes = fig.subplots(2, 2).ravel()
        for ax, e in zip(axes, entries, strict=False):
            tau = e["tau"]
            maxima = [(x["phi"], x["pi"], bool(x["global"])) for x in e["maxima"]]
            plot_landscape(c, m, tau, ax, grid=len(phi), maxima=maxima, color=_COLORS[0])
            for x in e["maxima"]:
                ax.annotate(f"{x['phi']:.3f}", (x["phi"], x["pi"]), xytext=(0, -19), textcoords="offset points",
                            ha="center", fontsize=8)
            lo, hi = float(np.min(curves[tau])), float(np.max(curves[tau]))
            ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.15 * (hi - lo))
            _pi_ticks(ax, 0, np.pi)
            ax.set_title(f"τ = {tau}")
        handles, labels = [], []
        for ax in axes:  # one legend for the figure, below the panels: out of the curves' way
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                if lab not in labels and not lab.startswith("$"):
                    handles.append(h)
                    labels.append(lab)
        fig.legend(handles, labels, loc="outside lower center", ncol=len(labels))
        fig.suptitle(f"Fig. 2: PI over τ steps, R = c U(φ), c = {c}, m = {m} (labels: φ of each maximum, rad)")
        return _save(fig, path)


def learning_figure(columns: Sequence[Mapping[str, Any]], path: Path, title: str) -> Path:
    """Learning curves: one column per experiment, one row per quantity.

    Parameters
    ----------
    columns : sequence of mappings
        Each has ``title`` and ``panels``, a list of mappings with ``ylabel``, ``series``
        (mappings with ``t``, ``y``, ``label`` and optional ``style``), optional ``hlines``
        (mappings with ``y`` and ``label``) and optional ``log`` (log y axis).
    path : Path
    title : str
    """
    with matplotlib.rc_context(STYLE):
        nrow = max(len(c["panels"]) for c in columns)
        fig = Figure(figsize=(5.2 * len(columns), 3.0 * nrow + 0.6), layout="constrained")
        axes = fig.subplots(nrow, len(columns), squeeze=False)
        for j, col in enumerate(columns):
            for i, panel in enumerate(col["panels"]):
                ax = axes[i, j]
                for k, ser in enumerate(panel["series"]):
                    t = np.asarray(ser["t"])
                    y = np.asarray(ser["y"], dtype=float)
                    color = ser.get("color", _COLORS[k % len(_COLORS)])
                    if y.ndim == 2:
                        for q in range(y.shape[1]):
                            ax.plot(t, y[:, q], color=color, ls=ser.get("style", "-"),
                                    label=ser["label"] if q == 0 else None)
                    else:
                        ax.plot(t, y, color=color, ls=ser.get("style", "-"), label=ser["label"])
                    if ser.get("end_marker"):
                        ax.plot(t[-1], (y[-1] if y.ndim == 1 else y[-1, 0]), "X", color=color, ms=9, mec="black")
                for h in panel.get("hlines", ()):
                    ax.axhline(h["y"], color=h.get("color", "black"), ls=h.get("style", "--"), lw=1.1, label=h["label"])
                if panel.get("log"):
                    ax.set_yscale("log")
                if panel.get("log_time", True):  # learning curves settle early: a log time axis
                    log_time_axis(ax, np.concatenate([np.asarray(ser["t"], dtype=float) for ser in panel["series"]]))
                ax.set_ylabel(panel["ylabel"])
                if panel.get("legend", True):
                    ax.legend(loc=panel.get("legend_loc", "best"), fontsize=8)
                if i == len(col["panels"]) - 1:
                    ax.set_xlabel("learning step t")
            axes[0, j].set_title(col["title"])
        fig.suptitle(title)
        return _save(fig, path)


def table_figure(headers: Sequence[str], rows: Sequence[Sequence[str]], path: Path, title: str,
                 highlight: Sequence[bool] | None = None) -> Path:
    """A table rendered as a figure (the cross-check table); ``highlight`` marks rows in red."""
    with matplotlib.rc_context(STYLE):
        chars = [max(len(str(h)), *(len(str(r[j])) for r in rows)) for j, h in enumerate(headers)]
        width = max(6.0, 0.085 * sum(chars) + 0.25 * len(headers))
        fig = Figure(figsize=(width, 0.7 + 0.36 * (len(rows) + 1)), layout="constrained")
        ax = fig.subplots()
        ax.axis("off")
        tab = ax.table(cellText=[list(r) for r in rows], colLabels=list(headers), loc="center", cellLoc="center")
        tab.auto_set_font_size(False)
        tab.set_fontsize(9)
        tab.scale(1.0, 1.5)
        for (i, _), cell in tab.get_celld().items():
            if i == 0:
                cell.set_facecolor("#dde6f0")
                cell.set_text_props(weight="bold")
            elif highlight is not None and highlight[i - 1]:
                cell.set_facecolor("#fbe3e3")
        tab.auto_set_column_width(list(range(len(headers))))
        ax.set_title(title)
        return _save(fig, path)


def trajectory_figure(traj: Trajectory, path: Path, title: str) -> Path:
    """``pictl learn``: entries of C (robot 0), PI and world-model error against the learning step.

    Each panel is :meth:`pictl.learning.Trajectory.plot` (a logarithmic time axis: the curves
    settle early); the model-error panel says so when the rule was given the true model.
    """
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(14, 4.0), layout="constrained")
        ax0, ax1, ax2 = fig.subplots(1, 3)
        traj.plot("C", ax0)
        m, n = traj.final_C.shape[-2:]
        if m * n <= 8:
            ax0.legend(loc="best", fontsize=8, ncol=2)
        ax0.set_title("controller C" + (" (robot 0)" if traj.ensemble > 1 else ""))
        traj.plot("pi", ax1, color=_COLORS[1])
        if traj.ensemble > 1:
            ax1.legend(loc="best", fontsize=8)
        ax1.set_title("predictive information")
        traj.plot("model_error", ax2, color=_COLORS[2])
        if traj.ensemble > 1 and ax2.lines:
            ax2.legend(loc="best", fontsize=8)
        ax2.set_title("world-model error")
        fig.suptitle(title)
        return _save(fig, path)


def crosscheck_figure(checks: Sequence[tuple[str, Any]], path: Path) -> None:
    """One panel per cross-check (``(label, solvers.CrossCheck)``), each drawn by ``CrossCheck.plot``."""
    fig = Figure(figsize=(5.2 * len(checks), 4.8), layout="constrained")
    axes = fig.subplots(1, len(checks), squeeze=False)[0]
    for ax, (label, cc) in zip(axes, checks, strict=True):
        cc.plot(ax=ax)
        ax.set_title(f"{label}\n{cc.rule}: {cc.conclusion}", fontsize=9)
    fig.savefig(path, dpi=110)
