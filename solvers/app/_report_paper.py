"""Reproduction cases that need only the numpy core: Sec 4.1, 4.2, 4.3 and Sec 5 (Fig. 2).

Each function takes a :class:`CaseContext` and returns a :class:`CaseResult` whose
``data`` is the JSON payload and whose ``comparisons`` put the paper's printed value
beside the computed one. All values are exact (Lyapunov route of
:func:`pictl.predictive_information`), maxima refined by bounded Brent search.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

import pictl
import solvers
from pictl import cases
from solvers.app import figures
from solvers.app._report_types import CaseContext, CaseResult, Comparison
from solvers.app.formatting import fmt, fmt_pm

__all__ = [
    "oscillator_case",
    "resonance_case",
    "magic_circle_case",
    "multistep_case",
    "multistep_certificate",
    "multistep_maxima",
    "MAGIC_OMEGAS",
    "MULTISTEP",
]

#: Sec 4.1 grid of noise asymmetries m and damping factors c.
OSC_M = (0.05, 0.3, 0.6)
OSC_C = (0.3, 0.6, 0.9)
#: Sec 4.2 resonance: controller strength, world strength, world frequencies.
RES_C, RES_W = 0.5, 0.4
RES_OMEGAS = (0.3, 0.8, 1.5, 2.5)
#: Sec 4.3: the paper's c, w and its two printed frequencies with their printed values.
MAGIC_C, MAGIC_W = 0.2, 0.1
MAGIC_OMEGAS = (0.5, 1.0)
MAGIC_PAPER: dict[float, dict[str, Any]] = {
    0.5: {"phi_star": 0.52, "eig_M": (0.875, 0.48), "eig_P": (0.87, 0.49)},
    1.0: {"phi_star": 1.15, "eig_M": (0.5, 0.87), "eig_P": (0.43, 0.90)},
}
MAGIC_SWEEP_POINTS = 48
#: Sec 5 / Fig. 2: c, m, the lead times and the grid over [0, pi].
MULTISTEP: dict[str, Any] = {"c": 0.8, "m": 0.05, "taus": (1, 2, 3, 4), "grid": 2001, "bnb_tol": 1e-7}
#: Two maxima whose PI differ by less than this (relative) are both global.
GLOBAL_RTOL = 1e-9


def _maxima(x: np.ndarray, y: np.ndarray, f: Callable[[float], float]) -> list[tuple[float, float]]:
    return cases.landscape_maxima(x, y, f, xtol=1e-10)


# -- Sec 4.1 --------------------------------------------------------------------------------


def oscillator_case(ctx: CaseContext) -> CaseResult:
    """Sec 4.1 random world: ``R = c U(phi)``, ``D = diag(1 - m, 1 + m)`` (Eq. 22-24)."""
    phi_ext = np.linspace(-np.pi / 4, 7 * np.pi / 4, 2001)  # 0, pi/2, pi, 3pi/2 are interior
    phi_fig = np.linspace(0.0, np.pi, 721)
    rows: list[dict[str, Any]] = []
    closed_err = 0.0
    det_err = 0.0
    monotone = True
    cs = np.linspace(0.05, 0.95, 91)
    for m in OSC_M:
        for c in OSC_C:
            def f(p: float, c: float = c, m: float = m) -> float:
                return float(cases.random_world_landscape(p, c, m))

            y = cases.random_world_landscape(phi_ext, c, m)
            maxima = _maxima(phi_ext, y, f)
            def neg_f(p: float, f: Callable[[float], float] = f) -> float:
                return -f(p)

            minima = [(p, -v) for p, v in _maxima(phi_ext, -y, neg_f)]
            closed = np.asarray(cases.random_world_pi(c, phi_ext, m).total)
            closed_err = max(closed_err, float(np.max(np.abs(closed - y))))
            Sig = pictl.stationary_covariance(c * pictl.rotation(phi_ext), cases.oscillator_noise(m))
            det_err = max(
                det_err,
                float(np.max(np.abs(np.linalg.det(Sig) / cases.random_world_det_sigma(c, phi_ext, m) - 1.0))),
            )
            rows.append(
                {
                    "m": m,
                    "c": c,
                    "maxima": [{"phi": p, "pi": v} for p, v in maxima],
                    "minima": [{"phi": p, "pi": v} for p, v in minima],
                    "phi": phi_fig,
                    "landscape": cases.random_world_landscape(phi_fig, c, m),
                }
            )
        for phi in (0.3, np.pi / 2, 1.0):
            vals = np.array([float(cases.random_world_landscape(phi, c_, m)) for c_ in cs])
            monotone &= bool(np.all(np.diff(vals) > 0))
    max_dev = max(
        abs(mx["phi"] - t) for r in rows for mx, t in zip(r["maxima"], (np.pi / 2, 3 * np.pi / 2), strict=False)
    )
    min_dev = max(abs(mn["phi"] - t) for r in rows for mn, t in zip(r["minima"], (0.0, np.pi), strict=False))
    n_ok = all(len(r["maxima"]) == 2 and len(r["minima"]) == 2 for r in rows)
    comps = [
        Comparison(
            "maxima of PI over phi (Sec 4.1, Eq. 23)",
            "phi = pi/2, 3pi/2 (period-4 oscillation) for any m, c",
            f"phi = pi/2, 3pi/2 within {max_dev:.1e} rad for all {len(rows)} (m, c)",
            n_ok and max_dev < 1e-4,
            f"m in {list(OSC_M)}, c in {list(OSC_C)}; exact PI on a 2001-point grid over [-pi/4, 7pi/4], "
            "Brent refinement",
        ),
        Comparison(
            "minima of PI over phi",
            "phi = 0, pi for any m, c",
            f"phi = 0, pi within {min_dev:.1e} rad for all {len(rows)} (m, c)",
            n_ok and min_dev < 1e-4,
        ),
        Comparison(
            "closed form of |Sigma_s| (Sec 4.1)",
            "(1 - m^2/(1 + 4 c_phi^2)) / (c^2 - 1)^2",
            f"matches the Lyapunov solution, max relative error {det_err:.1e}",
            det_err < 1e-10,
        ),
        Comparison(
            "decomposition I = I_iso + 1/2 ln(|D*|/|D|) (Eq. 23, 24)",
            "exact",
            f"matches the exact PI, max error {closed_err:.1e} nats",
            closed_err < 1e-10,
        ),
        Comparison(
            "PI as a function of c (Sec 4.1)",
            "monotonically increasing in c^2",
            "increasing on c in [0.05, 0.95] at phi = 0.3, pi/2, 1.0 for every m" if monotone else "not monotone",
            monotone,
        ),
    ]
    path = ctx.figure_path("oscillator.png")
    if path is not None:
        figures.oscillator_figure(rows, OSC_C, OSC_M, path)
    data = {
        "oscillator": [
            {"m": r["m"], "c": r["c"], "maxima": r["maxima"], "minima": r["minima"]} for r in rows
        ]
    }
    summary = (
        "Purely random world (T = 0), controller C = c U(phi), noise D = diag(1 - m, 1 + m). "
        "The PI is the exact Eq. 16 value from the stationary covariance; Eq. 23/24 and the printed "
        "determinant are checked against it."
    )
    return CaseResult("oscillator", "Sec 4.1 Controlling a random world", data, comps, summary, path)


# -- Sec 4.2 --------------------------------------------------------------------------------


def resonance_case(ctx: CaseContext) -> CaseResult:
    """Sec 4.2.1 resonance: ``R = c U(phi) + w U(omega)``, ``D = I`` (Eq. 25, 26)."""
    phi = np.linspace(-np.pi, np.pi, 2001)
    runs = []
    eq25_err = 0.0
    eq26_err = 0.0
    for omega in RES_OMEGAS:
        R = RES_C * pictl.rotation(phi) + RES_W * pictl.rotation(omega)
        exact = np.asarray(pictl.predictive_information(R, np.eye(2)))
        closed = np.asarray(cases.resonance_pi(RES_C, phi, RES_W, omega))
        eq26_err = max(eq26_err, float(np.max(np.abs(exact - closed))))
        mu = np.asarray(cases.resonance_mu(RES_C, phi, RES_W, omega))
        RRt = R @ np.swapaxes(R, -1, -2)
        eq25_err = max(eq25_err, float(np.max(np.abs(np.eye(2) - RRt - (1 - mu)[:, None, None] * np.eye(2)))))
        f = lambda p, om=omega: float(  # noqa: E731
            pictl.predictive_information(RES_C * pictl.rotation(p) + RES_W * pictl.rotation(om), np.eye(2))
        )
        mx = _maxima(phi, exact, f)
        p_star, v_star = max(mx, key=lambda t: t[1])
        mu_star = float(cases.resonance_mu(RES_C, p_star, RES_W, omega))
        runs.append(
            {
                "omega": omega,
                "phi_star": p_star,
                "pi_star": v_star,
                "mu_star": mu_star,
                "paper_pi_star": -0.5 * np.log(1 - mu_star),
                "phi": phi,
                "landscape": exact,
            }
        )
    dev = max(abs(r["phi_star"] - r["omega"]) for r in runs)
    r0 = runs[1]
    comps = [
        Comparison(
            "maximum of PI over phi (Sec 4.2.1)",
            "at phi = omega (resonance)",
            f"|phi* - omega| <= {dev:.1e} rad for omega = {', '.join(str(o) for o in RES_OMEGAS)}",
            dev < 1e-4,
            f"c = {RES_C}, w = {RES_W}, D = I",
        ),
        Comparison(
            "I - R R^T (Eq. 25)",
            "(1 - mu) I",
            f"max entry error {eq25_err:.1e}",
            eq25_err < 1e-12,
        ),
        Comparison(
            f"PI at resonance, omega = {r0['omega']} (Eq. 26)",
            f"-1/2 ln(1 - mu) = {fmt(r0['paper_pi_star'])} nats",
            f"{fmt(r0['pi_star'])} nats = -ln(1 - mu), mu = {fmt(r0['mu_star'])}",
            False,
            "Eq. 26 prints the value per dimension: with I - R R^T = (1 - mu) I in 2-D, Eq. 20 gives "
            f"-1/2 ln (1 - mu)^2 = -ln(1 - mu). The exact PI equals -ln(1 - mu) to {eq26_err:.1e} nats.",
        ),
    ]
    path = ctx.figure_path("resonance.png")
    if path is not None:
        figures.resonance_figure(runs, RES_C, RES_W, path)
    data = {
        "resonance": {
            "c": RES_C,
            "w": RES_W,
            "runs": [
                {k: r[k] for k in ("omega", "phi_star", "pi_star", "mu_star", "paper_pi_star")} for r in runs
            ],
        }
    }
    summary = (
        f"World T = w U(omega), controller C = c U(phi) with c = {RES_C}, w = {RES_W}, isotropic noise D = I. "
        "Exact PI over phi for several world frequencies omega."
    )
    return CaseResult("resonance", "Sec 4.2 Resonance", data, comps, summary, path)


# -- Sec 4.3 --------------------------------------------------------------------------------


def _magic_point(omega: float) -> dict[str, Any]:
    o = cases.magic_circle_optimum(omega, MAGIC_C, MAGIC_W)
    return {
        "omega": o.omega,
        "phi_star": o.phi_star,
        "pi_star": o.pi_star,
        "eig_M": list(o.eig_M),
        "eig_P": list(o.eig_P),
        "frequency_deviation": o.frequency_deviation,
    }


def magic_circle_case(ctx: CaseContext) -> CaseResult:
    """Sec 4.3 magic circle: ``R = c U(phi) + w M(omega)``, ``D = I``, c = 0.2, w = 0.1."""
    points = []
    for omega in MAGIC_OMEGAS:
        p = _magic_point(omega)
        paper = MAGIC_PAPER[omega]
        p["paper_phi_star"] = paper["phi_star"]
        p["paper_eig_M"] = list(paper["eig_M"])
        p["paper_eig_P"] = list(paper["eig_P"])
        p["pi_at_paper_phi"] = float(cases.magic_circle_pi(-paper["phi_star"], MAGIC_C, MAGIC_W, omega))
        P = cases.normalized_operator(
            MAGIC_C * pictl.rotation(-paper["phi_star"]) + MAGIC_W * cases.magic_circle(omega)
        )
        ev = np.linalg.eigvals(P)
        k = int(np.argmax(ev.imag))
        p["eig_P_at_paper_phi"] = [float(ev[k].real), float(abs(ev[k].imag))]
        points.append(p)
    omegas = np.linspace(-np.pi / 3, np.pi / 3, MAGIC_SWEEP_POINTS + 2)[1:-1]  # open interval, 0 excluded
    sweep = [_magic_point(float(o)) for o in omegas]
    devs = np.array([s["frequency_deviation"] for s in sweep])
    kmax = int(np.argmax(devs))
    sweep_data = {
        "c": MAGIC_C,
        "w": MAGIC_W,
        "points": [{k: s[k] for k in ("omega", "phi_star", "pi_star", "frequency_deviation")} for s in sweep],
        "max_deviation": float(devs[kmax]),
        "omega_at_max_deviation": float(omegas[kmax]),
        "paper_max_deviation": 0.05,
    }
    p5, p1 = points
    arg_m1 = float(np.arctan2(p1["eig_M"][1], p1["eig_M"][0]))
    paper_dev1 = abs(float(np.arctan2(0.90, 0.43)) - arg_m1) / arg_m1
    sign_note = (
        "Sign convention: M(omega) rotates the other way from U (its eigenvector rotation matches U(-omega)), "
        "so with the paper's own U and M the maximum sits at phi ~ -omega; the eigenvalues agree."
    )
    comps = [
        Comparison(
            "phi* at omega = 0.5",
            "0.52",
            fmt(p5["phi_star"]),
            False,
            sign_note + f" |phi*| = {abs(p5['phi_star']):.2f} agrees with the printed 0.52.",
        ),
        Comparison("eigenvalues of M(0.5)", "0.875 ± 0.48i", fmt_pm(*p5["eig_M"]), True),
        Comparison("eigenvalues of P = R/sqrt(det R) at phi*, omega = 0.5", "0.87 ± 0.49i", fmt_pm(*p5["eig_P"]), True),
        Comparison(
            "phi* at omega = 1.0",
            "1.15",
            fmt(p1["phi_star"]),
            False,
            sign_note
            + f" The magnitude also differs: at phi = -1.15 the PI is {p1['pi_at_paper_phi']:.6f} nats, "
            f"{p1['pi_star'] - p1['pi_at_paper_phi']:.1e} below the maximum {p1['pi_star']:.6f} at "
            f"phi = {p1['phi_star']:.4f}; the landscape is flat there, so a coarse search lands off the maximum.",
        ),
        Comparison("eigenvalues of M(1.0)", "0.5 ± 0.87i", fmt_pm(*p1["eig_M"]), True),
        Comparison(
            "eigenvalues of P at phi*, omega = 1.0",
            "0.43 ± 0.90i",
            fmt_pm(*p1["eig_P"]),
            False,
            "The printed pair is P at the printed phi: at phi = -1.15 P has eigenvalues "
            f"{fmt_pm(*p1['eig_P_at_paper_phi'])} (the paper's numbers); at the true maximum they are "
            f"{fmt_pm(*p1['eig_P'])}. The printed pair would be a {paper_dev1:.1%} frequency deviation, against "
            f"the paper's own '< 5 percent'; ours is {p1['frequency_deviation']:.1%}.",
        ),
        Comparison(
            "frequency deviation |arg eig P - arg eig M| / arg eig M over -pi/3 < omega < pi/3",
            "less than 5 percent",
            f"at most {devs[kmax]:.2%} (at omega = {omegas[kmax]:+.3f}), {len(sweep)} frequencies",
            bool(devs[kmax] < 0.05),
        ),
    ]
    path = ctx.figure_path("magic_circle.png")
    if path is not None:
        figures.magic_circle_figure(points, sweep, MAGIC_C, MAGIC_W, path)
    data = {"magic_circle": points, "magic_circle_sweep": sweep_data}
    summary = (
        f"World T = w M(omega) (the magic-circle oscillator), controller C = c U(phi), c = {MAGIC_C}, w = {MAGIC_W}, "
        "D = I. phi* maximises the exact PI over phi in [-pi, pi] (grid, then Brent); P = R / sqrt(det R)."
    )
    return CaseResult("magic-circle", "Sec 4.3 The magic circle world", data, comps, summary, path)


# -- Sec 5 / Fig. 2 ---------------------------------------------------------------------------


def multistep_maxima(tau: int, c: float, m: float, grid: int = 2001) -> list[dict[str, Any]]:
    """Local maxima of ``I_tau`` over ``phi in [0, pi]`` for ``R = c U(phi)``, flagged global or not.

    Grid maxima are refined by bounded Brent search (tolerance 1e-10 rad); maxima whose PI is
    within a relative ``1e-9`` of the largest are all global (the landscape is symmetric under
    ``phi -> pi - phi``).
    """
    phi = np.linspace(0.0, np.pi, grid)
    y = cases.random_world_landscape(phi, c, m, tau)
    mx = _maxima(phi, y, lambda p: float(cases.random_world_landscape(p, c, m, tau)))
    top = max(v for _, v in mx)
    return [{"phi": p, "pi": v, "global": bool(v >= top - GLOBAL_RTOL * abs(top))} for p, v in mx]


def multistep_certificate(tau: int, c: float, m: float) -> dict[str, Any]:
    """The global maximum of ``I_tau`` over ``phi in [0, pi]`` certified by branch and bound (backend ``bnb``).

    The landscape is symmetric under ``phi -> pi - phi`` (``R -> -S R S`` with ``S = diag(1, -1)``
    and ``S D S = D``), so the search runs on ``[0, pi/2]`` and its maxima are mirrored. Returns
    ``certified``, ``bound``, ``value``, ``gap``, ``boxes`` and the local maxima of its grid scan with
    their basins (``bnb_maxima``: a basin is the phi interval of the grid starts that ascend to the
    maximum and their count on the 201-point grid of ``[0, pi/2]``, mirrored).
    """
    D = cases.oscillator_noise(m)
    loop = pictl.LinearLoop(np.zeros((2, 2)), np.eye(2), D)
    r = solvers.maximize(loop, pictl.PI(tau), "bnb", parameterization=pictl.Rotation(),
                         box={"c": (c, c), "phi": (0.0, np.pi / 2)}, tol=float(MULTISTEP["bnb_tol"]))
    maxima = []
    for x in r.stats.get("maxima", []):
        p, (a, b) = x["theta"][1], (x["basin"]["lo"][1], x["basin"]["hi"][1])
        if abs(p - np.pi / 2) < 1e-6:  # on the axis: the basin is symmetric
            mirrored = [(p, a, np.pi - a)]
        else:
            mirrored = [(p, a, b), (np.pi - p, np.pi - b, np.pi - a)]
        for q, lo, hi in mirrored:
            maxima.append({"phi": q, "pi": x["value"], "certified_global": x["certified_global"],
                           "certified_local": x["certified_local"], "basin_bound": x["basin_bound"],
                           "basin": {"count": x["basin"]["count"], "phi": [lo, hi]}})
    return {"certified": bool(r.certified), "bound": r.bound, "value": r.value, "gap": r.stats.get("gap"),
            "boxes": r.iterations, "tol": float(MULTISTEP["bnb_tol"]),
            "bnb_maxima": sorted(maxima, key=lambda x: x["phi"])}


def _basins(entry: dict[str, Any]) -> None:
    """Mark each Brent maximum ``certified`` (a global one within the certified bound) and
    ``certified_local`` (the maximum of its basin's interval, by branch and bound there), with its basin."""
    tol = entry["tol"] * max(1.0, abs(entry["bound"] or 0.0))
    for x in entry["maxima"]:
        near = [b for b in entry["bnb_maxima"] if abs(b["phi"] - x["phi"]) < 1e-4]
        x["basin"] = near[0]["basin"] if near else None
        x["certified"] = bool(entry["certified"] and x["global"] and entry["bound"] - x["pi"] <= tol)
        x["certified_local"] = bool(near and near[0]["certified_local"])
        x["basin_bound"] = near[0]["basin_bound"] if near else None


def multistep_case(ctx: CaseContext) -> CaseResult:
    """Sec 5 and Fig. 2: PI over tau steps (Eq. 36) of the random world, c = 0.8, m = 0.05."""
    c, m, taus = MULTISTEP["c"], MULTISTEP["m"], MULTISTEP["taus"]
    phi = np.linspace(0.0, np.pi, int(MULTISTEP["grid"]))
    entries = []
    curves = {}
    for tau in taus:
        curves[tau] = cases.random_world_landscape(phi, c, m, tau)
        entries.append({"tau": tau, "maxima": multistep_maxima(tau, c, m, int(MULTISTEP["grid"])),
                        **multistep_certificate(tau, c, m)})
        _basins(entries[-1])
    decreasing = bool(all(np.all(curves[t + 1] < curves[t]) for t in taus[:-1]))

    def count(tau: int, glob: bool) -> int:
        return sum(1 for e in entries if e["tau"] == tau for x in e["maxima"] if x["global"] == glob)

    def first_global(tau: int) -> float:
        return min(x["phi"] for e in entries if e["tau"] == tau for x in e["maxima"] if x["global"])

    def local_gap(tau: int) -> tuple[float, float]:
        """Gap between the global and the highest local maximum, absolute and relative to the range."""
        ms = [x for e in entries if e["tau"] == tau for x in e["maxima"]]
        top = max(x["pi"] for x in ms)
        lo = [x["pi"] for x in ms if not x["global"]]
        span = float(np.max(curves[tau]) - np.min(curves[tau]))
        return (top - max(lo), (top - max(lo)) / span) if lo else (0.0, 0.0)

    g = [first_global(t) for t in taus]
    freq_down = bool(all(g[i + 1] < g[i] for i in range(len(g) - 1)))
    tau1 = entries[0]["maxima"]
    gap3, gap4 = local_gap(3), local_gap(4)
    comps = [
        Comparison(
            "tau = 1: maxima in 0 < phi < pi (Sec 4.1, Fig. 2 caption)",
            "one maximum at pi/2",
            f"{len(tau1)} maximum at phi = {tau1[0]['phi']:.6f}",
            len(tau1) == 1 and abs(tau1[0]["phi"] - np.pi / 2) < 1e-4,
        ),
        Comparison(
            "tau = 2: maxima (Sec 5 text)",
            "low-frequency global maxima, plus local maxima at high frequency 'for tau > 1'",
            f"{count(2, True)} global (phi = {', '.join(f'{x:.4f}' for x in _phis(entries, 2, True))}), "
            f"{count(2, False)} local",
            count(2, False) > 0,
            "At tau = 2 there is no local maximum in 0 < phi < pi: phi = pi/2 is a minimum. The Fig. 2 caption, "
            "which lists local maxima only for tau = 3 and 4, agrees with this; the sentence in Sec 5 does not "
            "hold for tau = 2. The landscape is symmetric under phi -> pi - phi, so maxima come in mirror pairs.",
        ),
        Comparison(
            "tau = 3: maxima (Fig. 2 caption)",
            "two global maxima and one local maximum",
            f"{count(3, True)} global (phi = {', '.join(f'{x:.4f}' for x in _phis(entries, 3, True))}), "
            f"{count(3, False)} local (phi = {', '.join(f'{x:.4f}' for x in _phis(entries, 3, False))})",
            count(3, True) == 2 and count(3, False) == 1,
        ),
        Comparison(
            "tau = 4: maxima (Fig. 2 caption)",
            "two global maxima and two local maxima",
            f"{count(4, True)} global (phi = {', '.join(f'{x:.4f}' for x in _phis(entries, 4, True))}), "
            f"{count(4, False)} local (phi = {', '.join(f'{x:.4f}' for x in _phis(entries, 4, False))})",
            count(4, True) == 2 and count(4, False) == 2,
        ),
        Comparison(
            "frequency of the global maxima vs tau (Sec 5, caption)",
            "decreases with increasing tau",
            "phi of the lower global maximum: " + ", ".join(f"{x:.4f}" for x in g) + f" for tau = {list(taus)}",
            freq_down,
        ),
        Comparison(
            "height of the local maxima (Sec 5)",
            "'a much lower value of the PI' than the global maxima (tau > 1)",
            f"lower by {gap3[0]:.1e} nats at tau = 3 and {gap4[0]:.1e} nats at tau = 4, i.e. "
            f"{gap3[1]:.0%} and {gap4[1]:.0%} of the landscape's range",
            gap3[1] > 0.5 and gap4[1] > 0.5,
            "Much lower relative to the landscape's variation, which is what Fig. 2 shows; in absolute terms the "
            f"whole landscape varies by only {_span(curves[3]):.2%} (tau = 3) and {_span(curves[4]):.2%} (tau = 4) "
            f"of its mean, because the noise asymmetry m = {m} is small.",
        ),
        Comparison(
            "PI vs lead time (Sec 5)",
            "decays with increasing tau",
            "I_1 > I_2 > I_3 > I_4 at every phi of the grid" if decreasing else "not monotone",
            decreasing,
        ),
    ]
    certified = all(e["certified"] for e in entries)
    local = [x for e in entries for x in e["maxima"]]
    n_local = sum(x["certified_local"] for x in local)
    comps.append(Comparison(
        "global maxima certified (branch and bound, backend bnb)",
        "the global maxima of Fig. 2 are global",
        "certified for tau = " + ", ".join(f"{e['tau']} (bound {e['bound']:.10f}, gap {e['gap']:.1e}, "
                                           f"{e['boxes']} boxes)" for e in entries)
        + f"; {n_local} of {len(local)} maxima certified on their basins",
        certified and n_local == len(local),
        "A rigorous upper bound on every box of phi (Stein supersolutions and a second-order Taylor enclosure, "
        "docs/math.md Sec 11) meets the best exact value within tol * max(1, |bound|), tol = "
        f"{MULTISTEP['bnb_tol']:g}. Every local maximum is certified the same way as the maximum of its basin "
        "(the phi interval of the grid starts that ascend to it) by a branch and bound on that interval.",
    ))
    path = ctx.figure_path("multistep.png")
    if path is not None:
        figures.multistep_figure(phi, curves, entries, c, m, path)
    data = {"multistep": entries, "multistep_params": {"c": c, "m": m}}
    summary = (
        f"Random world R = c U(phi), D = diag(1 - m, 1 + m) with c = {c}, m = {m}: the exact tau-step PI "
        "(Eq. 36) over phi in [0, pi]. Maxima from a 2001-point grid refined by Brent search to 1e-10 rad; "
        "the global maxima are certified by branch and bound (backend bnb), and each local maximum as the maximum "
        "of its basin, listed with the basin."
    )
    return CaseResult("multistep", "Sec 5 PI over several time steps (Fig. 2)", data, comps, summary, path)


def _span(y: np.ndarray) -> float:
    """Range of a landscape relative to its mean."""
    return float((np.max(y) - np.min(y)) / np.mean(y))


def _phis(entries: list[dict[str, Any]], tau: int, glob: bool) -> list[float]:
    return [x["phi"] for e in entries if e["tau"] == tau for x in e["maxima"] if x["global"] == glob]
