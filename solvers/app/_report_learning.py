"""The reproduction cases built on :mod:`pictl.learning`: ``learning`` and ``crosscheck``."""

from __future__ import annotations

from typing import Any

import numpy as np

import pictl
import solvers
from pictl import LinearLoop, paper
from pictl import learning as L
from solvers import Conclusion
from solvers.app import figures
from solvers.app._report_types import CaseContext, CaseResult, Comparison
from solvers.app.checks import report_of
from solvers.app.formatting import fmt, md_cell

__all__ = ["crosscheck_case", "crosscheck_loops", "learning_case"]


# -- reproduce: the learning case ----------------------------------------------------------


def learning_case(ctx: CaseContext) -> CaseResult:
    """Sec 4.1/4.2.2 frequency sweep, Sec 4.2.1/6.3 resonance learning, Sec 6.1 fixed point of Eq. 29.

    Runs the deterministic (mean) learning dynamics with the true world model
    (:mod:`pictl.learning.experiments`), so every number is exact and reproducible.
    """
    sweep = paper.sec41_frequency_sweep(m=0.5)
    sweep0 = paper.sec41_frequency_sweep(m=0.0)
    res = paper.sec63_resonance()
    s6 = paper.sec6_learning(n=2, eps=0.01, lam=0.002, seed=ctx.seed)
    P = res.paths
    om = res.omega

    # the Sec 6.1 path itself, re-run on the same loop (V = I, so T = R - C)
    loop6 = pictl.LinearLoop(s6.R - s6.C, np.eye(s6.n), s6.sigma2 * np.eye(s6.n))
    path6 = L.expected_path(L.eq29(s6.eps, s6.lam), loop6, np.zeros((s6.n, s6.n)), s6.steps)
    R6 = path6.C + loop6.T
    rrt6 = np.linalg.eigvalsh(R6 @ np.swapaxes(R6, -1, -2))
    defect6 = np.linalg.norm(np.swapaxes(R6, -1, -2) @ R6 / s6.gamma - np.eye(s6.n), axis=(-2, -1))
    paper_pi = 0.5 * float(np.log(s6.eps / s6.lam))

    def between(p: Any) -> bool:
        return bool(min(res.phi0, om) + 1e-3 < p.phi_final < max(res.phi0, om) - 1e-3)

    comps = [
        Comparison(
            "frequency sweep, m = 0.5 (Sec 4.1, 4.2.2)",
            "gradient ascent drives phi to the period-4 oscillation pi/2 while c grows",
            f"phi {sweep.phi[0]:.2f} -> {sweep.phi_final:.6f} in {int(sweep.times[-1])} steps ({sweep.reason}); "
            f"c {sweep.c[0]:.2f} -> {sweep.c_final:.4f}",
            abs(sweep.phi_final - np.pi / 2) < 1e-3 and sweep.c_final > sweep.c[0],
            f"exact gradient ascent on (c, phi) of PI - {sweep.lam:g} Tr Sigma, eps = {sweep.eps:g}; the penalty "
            "bounds c at c^2 = 1 - 2 lam (the paper's 'damping term').",
        ),
        Comparison(
            "frequency sweep, isotropic noise m = 0 (Sec 4.2.2)",
            "no dependence of the PI on the frequency: no sweep",
            f"phi stays at {sweep0.phi_final:.6f} (start {sweep0.phi[0]:.2f})",
            abs(sweep0.phi_final - sweep0.phi[0]) < 1e-9,
        ),
        Comparison(
            f"resonance, c fixed (Sec 4.2.1), omega = {om:g}",
            "phi converges to omega",
            f"phi -> {P['fixed_gain'].phi_final:.6f} ({P['fixed_gain'].reason})",
            abs(P["fixed_gain"].phi_final - om) < 1e-6,
        ),
        Comparison(
            "resonance with the state-power penalty, Eq. 28/29 (Sec 6.3)",
            "phi approaches omega but stops before reaching it",
            f"phi {res.phi0:.2f} -> {P['state_power'].phi_final:.4f} ({P['state_power'].reason}), omega = {om:g}",
            between(P["state_power"]) and P["state_power"].converged,
        ),
        Comparison(
            "resonance with weight decay, Eq. 32, large lambda (Sec 6.3)",
            "drives phi to omega",
            f"phi -> {P['weight_decay'].phi_final:.6f} ({P['weight_decay'].reason})",
            abs(P["weight_decay"].phi_final - om) < 1e-6,
        ),
        Comparison(
            "resonance with weight decay, small lambda (Sec 6.3)",
            "the logarithmic singularity wins and the learning diverges",
            f"{P['weight_decay_small'].reason} after {int(P['weight_decay_small'].times[-1])} steps",
            P["weight_decay_small"].reason == "diverged",
            P["weight_decay_small"].message,
        ),
        Comparison(
            "resonance with normalisation of C after each step (Sec 6.3)",
            "an alternative to the penalty terms",
            f"phi -> {P['normalized'].phi_final:.6f} ({P['normalized'].reason})",
            abs(P["normalized"].phi_final - om) < 1e-6,
            "Eq. 30 (mean update) followed by rescaling C to a fixed Frobenius norm.",
        ),
        Comparison(
            "fixed point of Eq. 29, V = I, D = sigma^2 I (Sec 6.1)",
            f"R R^T = gamma I, gamma = 1 - lam/eps = {s6.gamma:g}",
            f"eigenvalues of R R^T: {', '.join(f'{x:.8f}' for x in s6.rrt_eigenvalues)} after {s6.steps} steps",
            bool(np.allclose(s6.rrt_eigenvalues, s6.gamma, atol=1e-8)) and s6.converged,
        ),
        Comparison(
            "R at the fixed point (Sec 6.1)",
            "sqrt(gamma) times an orthogonal matrix",
            f"|R^T R / gamma - I| = {s6.orthogonality_defect:.1e}",
            s6.orthogonality_defect < 1e-8,
        ),
        Comparison(
            f"PI at the fixed point, n = {s6.n}, eps = {s6.eps:g}, lam = {s6.lam:g} (Sec 6.1)",
            f"1/2 ln(eps/lam) = {fmt(paper_pi)} nats",
            f"{fmt(s6.pi_final)} nats = (n/2) ln(eps/lam) = {fmt(s6.pi_predicted)}",
            False,
            "The paper prints the value per dimension: at R R^T = gamma I, I = -(n/2) ln(1 - gamma) = "
            f"(n/2) ln(eps/lam); exact PI and prediction agree to {abs(s6.pi_final - s6.pi_predicted):.1e} nats.",
        ),
        Comparison(
            "Eq. 29 fixed point vs its exact objective PI - lam/(2 eps sigma^2) Tr Sigma",
            "Eq. 29 is gradient ascent on Eq. 28",
            f"{'stationary' if s6.verdict.stationary else 'NOT stationary'} (relative gradient "
            f"{s6.verdict.relative_gradient:.1e}), Hessian: {s6.verdict.kind}"
            + (f" with {s6.verdict.flat_directions} flat directions" if s6.verdict.flat_directions else ""),
            bool(s6.verdict.stationary),
            "Flat directions are the orthogonal invariance of the PI (Sec 6.3): R can rotate freely at the optimum. "
            "Full actuation with isotropic noise keeps R normal, where Eq. 20 is exact (erratum 1).",
        ),
        Comparison(
            "stability of the Eq. 29 fixed point under the rule (Sec 6.1)",
            "the paper shows it is reached from C = 0",
            f"{s6.stability or 'not found'}: rate {s6.rate:.8g} = 1 - 2 eps gamma/(1 - gamma)^2 = "
            f"{1 - 2 * s6.eps * s6.gamma / (1 - s6.gamma) ** 2:.8g}, {s6.neutral_directions} neutral directions",
            s6.stability == "attracting",
            "From pictl.learning.stationary_points: the eigenvalues of the mean map I + dF/dC at the fixed point. "
            "The n(n-1)/2 neutral directions are the rotations of R = sqrt(gamma) O, along which the fixed point "
            "moves freely; every other direction contracts at the rate shown.",
        ),
    ]

    path = ctx.figure_path("learning.png")
    if path is not None:
        t_sw = int(sweep.times[-1])
        t_res = max(int(p.times[-1]) for p in P.values())

        def ext(times: Any, y: Any, reason: str, t_end: int) -> tuple[Any, Any]:
            """A converged run stays at its fixed point: continue it flat to the panel's end."""
            times, y = np.asarray(times), np.asarray(y)
            if reason != "converged" or int(times[-1]) >= t_end:
                return times, y
            return np.append(times, t_end), np.append(y, y[-1])

        def sw(r: Any, q: str, label: str, style: str = "-") -> dict[str, Any]:
            t, y = ext(r.times, getattr(r, q), r.reason, t_sw)
            return {"t": t, "y": y, "label": label, "style": style}

        m0 = f"m = 0 (isotropic; fixed point at t = {int(sweep0.times[-1])})"
        sweep_col = {
            "title": "Sec 4.1/4.2.2 frequency sweep (T = 0)",
            "panels": [
                {
                    "ylabel": "controller angle φ (rad)",
                    "series": [sw(sweep, "phi", "m = 0.5"), sw(sweep0, "phi", m0, "--")],
                    "hlines": [{"y": np.pi / 2, "label": "π/2 (period 4)"}],
                    "legend_loc": "lower right",
                },
                {
                    "ylabel": "controller strength c",
                    "series": [sw(sweep, "c", "m = 0.5"), sw(sweep0, "c", "m = 0", "--")],
                    "legend_loc": "lower right",
                },
                {
                    "ylabel": "PI (nats)",
                    "series": [sw(sweep, "pi", "m = 0.5"), sw(sweep0, "pi", "m = 0", "--")],
                    "legend_loc": "lower right",
                },
            ],
        }
        labels = {"fixed_gain": "c fixed", "state_power": "Eq. 29 (state power)", "weight_decay": "Eq. 32, large λ",
                  "weight_decay_small": "Eq. 32, small λ (diverges)", "normalized": "Eq. 30 + normalisation"}
        ser = {
            q: [
                dict(
                    zip(("t", "y"), ext(P[k].times, getattr(P[k], q), P[k].reason, t_res), strict=False),
                    label=labels[k],
                    end_marker=P[k].reason == "diverged",
                    style="--" if k == "fixed_gain" else "-",
                )
                for k in labels
            ]
            for q in ("phi", "c", "pi")
        }
        res_col = {
            "title": f"Sec 4.2.1/6.3 resonance, T = {res.w:g} U(ω), ω = {om:g}",
            "panels": [
                {"ylabel": "controller angle φ (rad)", "series": ser["phi"],
                 "hlines": [{"y": om, "label": "ω (resonance)"}], "legend": False},
                {"ylabel": "controller strength c", "series": ser["c"], "legend": False},
                {"ylabel": "PI (nats)", "series": ser["pi"], "legend_loc": "upper right"},
            ],
        }
        s6_col = {
            "title": f"Sec 6.1 Eq. 29, V = I, n = {s6.n} (ε = {s6.eps:g}, λ = {s6.lam:g})",
            "panels": [
                {"ylabel": "eigenvalues of R Rᵀ", "series": [{"t": path6.times, "y": rrt6, "label": "eig R Rᵀ"}],
                 "hlines": [{"y": s6.gamma, "label": "γ = 1 − λ/ε"}]},
                {"ylabel": "|Rᵀ R/γ − I| (1)", "series": [
                    {"t": path6.times, "y": np.maximum(defect6, 1e-16), "label": "orthogonality defect"}], "log": True},
                {"ylabel": "PI (nats)", "series": [{"t": path6.times, "y": path6.pi, "label": "exact PI"}],
                 "hlines": [{"y": s6.pi_predicted, "label": "(n/2) ln(ε/λ)"},
                            {"y": paper_pi, "label": "paper: ½ ln(ε/λ)", "style": ":", "color": "gray"}],
                 "legend_loc": "lower right"},
            ],
        }
        figures.learning_figure([sweep_col, res_col, s6_col], path,
                                "Learning curves: the mean learning dynamics with the true world model")

    data = {
        "learning": {
            "n": s6.n,
            "eps": s6.eps,
            "lam": s6.lam,
            "gamma": s6.gamma,
            "pi_final": s6.pi_final,
            "pi_predicted": s6.pi_predicted,
            "paper_pi": paper_pi,
            "rrt_eigenvalues": s6.rrt_eigenvalues,
            "orthogonality_defect": s6.orthogonality_defect,
            "converged": s6.converged,
            "steps": s6.steps,
            "stationary": s6.verdict.stationary,
            "stability": s6.stability,
            "rate": s6.rate,
            "neutral_directions": s6.neutral_directions,
        },
        "learning_sweep": [
            {"m": r.m, "lam": r.lam, "eps": r.eps, "phi_start": float(r.phi[0]), "phi_final": r.phi_final,
             "c_final": r.c_final, "steps": int(r.times[-1]), "reason": r.reason}
            for r in (sweep, sweep0)
        ],
        "learning_resonance": {
            "w": res.w,
            "omega": om,
            "phi0": res.phi0,
            "paths": {k: {"rule": p.rule, "phi_final": p.phi_final, "c_final": float(p.c[-1]),
                          "pi_final": float(p.pi[-1]), "steps": int(p.times[-1]), "reason": p.reason}
                      for k, p in P.items()},
        },
    }
    summary = (
        "The learning experiments run the rules' mean (expected) update with the true world model "
        "(pictl.learning.experiments), so the curves are exact and seeded. The online version, with the "
        "world model learned by recursive least squares, is `pictl learn`."
    )
    return CaseResult("learning", "Sec 4.2.2 and 6 Learning rules", data, comps, summary, path)


# -- reproduce: the cross-check case --------------------------------------------------------


def crosscheck_loops() -> list[tuple[str, LinearLoop, Any, np.ndarray]]:
    """The cross-check problems: (label, loop, rule, C0)."""
    full = pictl.LinearLoop(np.array([[0.2, -0.1], [0.1, 0.2]]), np.eye(2), np.eye(2))
    res = pictl.LinearLoop(0.5 * pictl.rotation(1.0), np.eye(2), np.eye(2))
    return [
        ("full actuation, n = m = 2, D = I", full, L.eq29(0.01, 0.002), np.zeros((2, 2))),
        ("under-actuated, n = 3, m = 1, D = I", paper.under_actuated_loop(), L.eq29(0.01, 0.002), np.zeros((1, 3))),
        ("resonance T = 0.5 U(1), weight decay", res, L.eq32(0.01, 0.1), 0.1 * pictl.rotation(0.0)),
    ]


def crosscheck_case(ctx: CaseContext) -> CaseResult:
    """Rule fixed points against the optimisation backends (the toolbox's fixed-point verification)."""
    reports, checks = [], []
    for label, loop, rule, C0 in crosscheck_loops():
        cc = solvers.crosscheck(loop, rule, rule.paired_objective(loop), C0=C0, starts=4, seed=0)
        checks.append((label, cc))
        rep = report_of(cc)
        rep["label"] = label
        rep["rule"] = repr(rule)
        reports.append(rep)

    def backend_val(rep: dict[str, Any], name: str) -> str:
        b = rep["backends"].get(name)
        if b is None:
            return "-"
        return f"{b['value']:.6f}" if b.get("value") is not None else b["status"]

    headers = ["loop", "rule", "K at its stationary point", "CasADi best", "cvxpy optimum", "|grad K|", "Σ distance",
               "stability under the rule", "verdict"]
    rows = [
        [
            r["label"],
            r["rule"],
            f"{r['rule_value']:.6f}",
            backend_val(r, "casadi"),
            backend_val(r, "cvxpy"),
            f"{r['gradient_norm']:.2e}",
            "-" if r["sigma_distance"] is None else f"{r['sigma_distance']:.2e}",
            r["stability"] or "-",
            r["verdict"],
        ]
        for r in reports
    ]
    full, under, wd = reports
    comps = [
        Comparison(
            "Eq. 29 fixed point, full actuation (Sec 6.1)",
            "Eq. 29 is gradient ascent on K = I - lambda Tr Sigma (Eq. 28)",
            f"{full['verdict']}: K = {full['rule_value']:.6f}, optimum {full['optimum_value']:.6f}",
            Conclusion(full["verdict"]).good,
            "Paired exact objective PI - lam/(2 eps sigma^2) Tr Sigma (docs/math.md).",
        ),
        Comparison(
            "Eq. 29 fixed point, under-actuated (n = 3, m = 1)",
            "(implied) the rule maximises Eq. 28 for isotropic noise, for any V",
            f"{under['verdict']}: |grad K| = {under['gradient_norm']:.3f}, K = {under['rule_value']:.6f} "
            f"below the optimum {under['optimum_value']:.6f}"
            if under["optimum_value"] is not None
            else under["verdict"],
            Conclusion(under["verdict"]).good,
            "Eq. 29 is the gradient of Eq. 20, which is exact only for normal R (erratum 1). With one motor the "
            "fixed point has a non-normal R, so the rule converges to a point that is not even stationary for "
            "the exact objective.",
        ),
        Comparison(
            "Eq. 32 fixed point, resonance world (Sec 6.3)",
            "weight decay drives phi to omega, a maximum of K = I - lambda Tr(C^T C)",
            f"{wd['verdict']}: K = {wd['rule_value']:.6f} (stationary, Hessian: {wd['hessian']}); "
            f"CasADi: {backend_val(wd, 'casadi')}; cvxpy: {backend_val(wd, 'cvxpy')}",
            Conclusion(wd["verdict"]).good,
            "The fixed point is a local maximum only: K is unbounded above, because a finite C can push "
            "the spectral radius of R = T + C to 1, where the PI diverges while Tr(C^T C) stays finite (the "
            "'logarithmic singularity' of Sec 6.3). cvxpy's convex route cannot pose weight decay.",
        ),
    ]
    path = ctx.figure_path("crosscheck.png")
    if path is not None:
        figures.crosscheck_figure(checks, path)
    data = {"crosscheck": [{k: r[k] for k in ("label", "rule", "objective", "verdict", "message", "rule_value",
                                               "optimum_value", "optimum_certified", "gradient_norm", "hessian",
                                               "sigma_distance", "rrt_distance", "backends", "stability",
                                               "stationary_points")}
                           for r in reports]}
    summary = (
        "solvers.crosscheck finds each rule's stationary points directly (pictl.learning.stationary_points: "
        "Newton inside the rule's domain, from a short run of its mean iteration, the optimum's controller and "
        "seeded starts), classifies each by its stability under the rule (the eigenvalues of the mean map "
        "I + dF/dC) and by the exact paired objective (gradient and Hessian, pictl.learning.judge), which it "
        "maximises with cvxpy (certified global optimum where the convex route applies) and CasADi + IPOPT. "
        "The distance is measured on Sigma, since the PI is invariant under orthogonal changes of C. The figure "
        "draws each rule's path: the exact objective along the mean iteration, the optimum and the stationary "
        "points (CrossCheck.plot).\n\n| "
        + " | ".join(md_cell(h) for h in headers)
        + " |\n|"
        + "---|" * len(headers)
        + "\n"
        + "\n".join("| " + " | ".join(md_cell(c) for c in row) + " |" for row in rows)
    )
    return CaseResult("crosscheck", "Cross-check of learning-rule fixed points", data, comps, summary, path)
