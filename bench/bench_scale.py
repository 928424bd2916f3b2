"""Benchmark of the controller-space routes of issue 9: optima at n = 100-200.

Baseline, measured in the same run for every problem: scipy L-BFGS-B over the entries of C
on pictl's own ``objective.value_and_gradient`` from C = 0 (scipy's default memory,
``gtol = 1e-9``, ``ftol = 1e-15``); it finds a local optimum and certifies nothing.

Routes (all figures are ratios against that baseline):

* certified: ``solvers.convex.local_dual.certified_optimum``, the cvxpy backend's
  ``cspace+dual`` route (trust-region Newton-CG over C on exact Hessian-vector products, then
  the Lagrange dual certificate; status ``optimal`` needs ``bound - value <= 1e-6 (1 + |value|)``);
* casadi-C: ``solvers.casadi.over_c.solve_cspace`` (IPOPT over C, pictl's exact gradient
  through casadi Callbacks, limited-memory Hessian), one start, tau = 1 and 2; casadi-C+ the
  same with ``presolve=True`` (Newton-CG over C first, IPOPT from its end point: the CasADi backend's
  ``ipopt-cspace`` route, on which the targets are judged); and the failed starts over 3
  multistarts at tau = 2 and 3 (pure IPOPT for reference, and the backend's route);
* in the scaling sweep also the lifted routes of today (``solvers.maximize`` with the cvxpy
  backend's Newton route and the lifted CasADi backend) while they are still fast.

Targets (issue 20, tightened from issue 9's 2x): certified optimum for n = 100 (m = 5, 50) and
n = 200 (m = 10, 100) in at most 0.5x the baseline time (goal 0.25x) with value >= the
baseline's; CasADi one start at n = 100, m in {5, 50}, tau in {1, 2} within 1.0x of the
baseline, value >= the baseline's; fewer than 5 % failed starts over tau = 2 and 3
multistarts; ``--only big``: the certified optimum at n = 500, m = 50 beside the baseline
(reported, no target). "Value >= baseline" is judged
with a tolerance of 1e-9 (1 + |value|) (both are local solves stopped by tolerances).

One BLAS thread (``threadpoolctl.threadpool_limits(1)``). ``--quick``: small sizes only.
Exits with status 1 if a target is missed (full run only).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize as so
from threadpoolctl import threadpool_limits

import pictl
import solvers
from solvers._newton_cg import preferred_method
from solvers.casadi.over_c import solve_cspace
from solvers.convex.local_dual import WarmStart, certified_optimum

LAM = 0.1
SEED = 2012
RADIUS = 0.8
VALUE_TOL = 1e-9
#: Issue 20: certified optimum in at most this fraction of the baseline's time (goal 0.25x) ...
CERTIFIED_TARGET = 0.5
#: ... and the CasADi backend's route over C (one start) within the baseline's time.
CASADI_TARGET = 1.0
#: ``--no-pure-ipopt``: the table shows only the backend's CasADi route (IPOPT after the presolve).
SKIP_PURE_IPOPT = False
PRESOLVE_NAME = {"newton-cg": "Newton-CG", "lbfgs": "L-BFGS-B", "lbfgs+newton-cg": "L-BFGS-B + Newton-CG"}


def make_loop(n: int, m: int) -> pictl.LinearLoop:
    """Random stable world, random V, anisotropic D (pictl.random_loop)."""
    return pictl.random_loop(n, m, seed=SEED, spectral_radius=RADIUS)


def baseline(loop: pictl.LinearLoop, obj: pictl.Objective) -> tuple[float, float]:
    """(seconds, value) of plain scipy L-BFGS-B over C from C = 0."""
    m, n = loop.m, loop.n
    big = 1e10

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        try:
            v, g = obj.value_and_gradient(loop, x.reshape(m, n))
        except pictl.PictlError:
            return big, np.zeros_like(x)
        return -v, -g.ravel()

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = so.minimize(fun, np.zeros(m * n), jac=True, method="L-BFGS-B",
                          options={"maxiter": 20000, "maxfun": 80000, "gtol": 1e-9, "ftol": 1e-15})
    return time.perf_counter() - t0, float(obj.value(loop, res.x.reshape(m, n)))


def timed(f: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def ok_value(v: float | None, ref: float) -> bool:
    return v is not None and v >= ref - VALUE_TOL * (1.0 + abs(ref))


def table(cases: list[tuple[int, int]], casadi_n: set[int], failed: list[str]) -> None:
    print("scale: table (PI(tau) - 0.1 StatePower(), random loops, seed 2012, rho(T) = 0.8)", flush=True)
    print(f"scale: {'n':>4} {'m':>4} {'tau':>3}  {'route':<10} {'status':<22} {'gap':>9} {'time':>8} "
          f"{'ratio':>6} {'value - baseline':>17}", flush=True)
    base: dict[tuple[int, int, int], tuple[float, float]] = {}

    def base_row(n: int, m: int, tau: int) -> tuple[float, float]:
        obj = pictl.PI(tau) - LAM * pictl.StatePower()
        tb, vb = baseline(make_loop(n, m), obj)
        base[n, m, tau] = (tb, vb)
        print(f"scale: {n:>4} {m:>4} {tau:>3}  {'baseline':<10} {'L-BFGS-B (no bound)':<22} {'-':>9} "
              f"{tb:>7.2f}s {1.0:>6.2f} {0.0:>17.1e}  value {vb:.10f}", flush=True)
        return tb, vb

    # certified route first (tau = 1), all sizes
    for n, m in cases:
        loop = make_loop(n, m)
        obj = pictl.PI() - LAM * pictl.StatePower()
        tb, vb = base_row(n, m, 1)
        tc, out = timed(lambda lp=loop, ob=obj: certified_optimum(lp, ob))
        gap = "-" if out.gap is None else f"{out.gap:.1e}"
        dv = (out.value - vb) if out.value is not None else float("nan")
        good = out.status is solvers.Status.OPTIMAL and tc <= CERTIFIED_TARGET * tb and ok_value(out.value, vb)
        print(f"scale: {n:>4} {m:>4} {1:>3}  {'certified':<10} {out.status.value:<22} {gap:>9} "
              f"{tc:>7.2f}s {tc / tb:>6.2f} {dv:>17.1e}  rounds {out.rounds}, local "
              f"{out.timings['local']:.2f}s, certify {out.timings['certify']:.2f}s "
              f"[{'ok' if good else 'MISSED'}]", flush=True)
        if not good:
            failed.append(f"certified n={n} m={m}")
    # CasADi over C, one start, tau = 1 and 2
    for n, m in cases:
        if n not in casadi_n:
            continue
        loop = make_loop(n, m)
        for tau in (1, 2):
            obj = pictl.PI(tau) - LAM * pictl.StatePower()
            tb, vb = base[n, m, tau] if (n, m, tau) in base else base_row(n, m, tau)
            for label, pre in (("casadi-C", False), ("casadi-C+", True))[1 if SKIP_PURE_IPOPT else 0:]:
                tk, ko = timed(lambda lp=loop, ob=obj, pr=pre: solve_cspace(lp, ob, presolve=pr))
                st = ko.starts[0]
                dv = (ko.value - vb) if ko.value is not None else float("nan")
                good = ko.success and tk <= CASADI_TARGET * tb and ok_value(ko.value, vb)
                # the target is judged on the route the backend runs (presolved); pure IPOPT is shown for reference
                verdict = ("ok" if good else "MISSED") if pre else (f"info: within {CASADI_TARGET:g}x" if good
                                                                    else f"info: over {CASADI_TARGET:g}x")
                after = f" after {PRESOLVE_NAME[preferred_method(obj)]} presolve" if pre else ""
                print(f"scale: {n:>4} {m:>4} {tau:>3}  {label:<10} {st.return_status[:22]:<22} {'-':>9} "
                      f"{tk:>7.2f}s {tk / tb:>6.2f} {dv:>17.1e}  {st.iterations} IPOPT iterations"
                      f"{after} [{verdict}]", flush=True)
                if pre and not good:
                    failed.append(f"{label} n={n} m={m} tau={tau}")


def multistart_failures(cases: list[tuple[int, int]], failed: list[str]) -> None:
    """Failed starts over tau = 2 and 3 multistarts: pure IPOPT over C, and the backend's route (presolved)."""
    for presolve in (True,) if SKIP_PURE_IPOPT else (False, True):
        total = bad = 0
        statuses: dict[str, int] = {}
        for n, m in cases:
            for tau in (2, 3):
                obj = pictl.PI(tau) - LAM * pictl.StatePower()
                ko = solve_cspace(make_loop(n, m), obj, starts=3, seed=7, presolve=presolve)
                total += len(ko.starts)
                bad += ko.failed_starts
                for s in ko.starts:
                    statuses[s.return_status] = statuses.get(s.return_status, 0) + 1
        frac = bad / max(total, 1)
        good = frac < 0.05
        what = "casadi backend route (L-BFGS-B + Newton-CG presolve, IPOPT)" if presolve else "pure IPOPT over C"
        print(f"scale: {what}, tau = 2 and 3, 3 starts on {cases}: {bad}/{total} failed starts "
              f"({100 * frac:.0f} %, target < 5 %), statuses {statuses} "
              f"[{('ok' if good else 'MISSED') if presolve else 'info: the target is judged on the backend route'}]",
              flush=True)
        if presolve and not good:  # the target is judged on the route the backend runs
            failed.append("casadi multistart failures")


#: Cold and warm solves of each re-solve are timed this many times, interleaved, and the medians
#: compared (one run of 0.1-0.5 s swung the sum's ratio 0.54-0.71x on this shared machine).
WARM_REPEATS = 3


def warm_sweep(n: int, m: int, lams: list[float]) -> None:
    """Issue 20, item 3: a penalty sweep and a perturbed world, each re-solved from the previous optimum.

    Each re-solve also runs once more from its own (cold) optimum: the fixed cost of a certified
    solve (start check, the gradient there, end check, certificate), the least any warm start
    could take, printed as the floor of the ratio. The baseline of the other targets (scipy
    L-BFGS-B from C = 0, :func:`baseline`) is timed once on each re-solve, for reference.
    """
    loop = make_loop(n, m)
    t_cold = t_warm = t_floor = t_base = 0.0
    it_cold = it_warm = 0
    prev = None
    worlds = [loop] * len(lams) + [pictl.LinearLoop(loop.T * (1 + 0.01 * k), loop.V, loop.noise_covariance)
                                   for k in (1, 2)]
    for lam, lp in zip([*lams, lams[-1], lams[-1]], worlds, strict=True):
        obj = pictl.PI() - lam * pictl.StatePower()
        cold_times, warm_times = [], []
        for _ in range(WARM_REPEATS if prev is not None else 1):
            tc, cold = timed(lambda lp=lp, ob=obj: certified_optimum(lp, ob))
            tw, warm = timed(lambda lp=lp, ob=obj, pv=prev: certified_optimum(lp, ob, warm=pv))
            cold_times.append(tc)
            warm_times.append(tw)
        tc, tw = float(np.median(cold_times)), float(np.median(warm_times))
        own = WarmStart(cold.C, ()) if prev is not None and cold.C is not None else None
        floor_times = [timed(lambda lp=lp, ob=obj, at=own: certified_optimum(lp, ob, warm=at))[0]
                       for _ in range(WARM_REPEATS)] if own is not None else [0.0]
        tf = float(np.median(floor_times))
        assert cold.value is not None and warm.value is not None
        if abs(cold.value - warm.value) > 1e-7 * (1 + abs(cold.value)) or warm.status is not solvers.Status.OPTIMAL:
            print(f"scale:   warm start lam = {lam:g}: {warm.status.value}, value {warm.value} vs cold {cold.value}",
                  flush=True)
        if prev is not None:  # a re-solve (the first point has no previous optimum: both runs are cold)
            t_cold += tc
            t_warm += tw
            t_floor += tf
            t_base += baseline(lp, obj)[0]
            it_cold += cold.local.iterations if cold.local else 0
            it_warm += warm.local.iterations if warm.local else 0
            print(f"scale:   re-solve lam = {lam:g}{'' if lp is loop else ', perturbed world'}: cold {tc:.3f}s, "
                  f"warm {tw:.3f}s ({tw / tc:.2f}x), from its own optimum {tf:.3f}s ({tf / tc:.2f}x)", flush=True)
        prev = warm.warm
    print(f"scale: warm starts, n = {n}, m = {m}: sweep lam in {lams} then T x 1.01, 1.02, the {len(worlds) - 1} "
          f"re-solves (medians of {WARM_REPEATS}): cold {t_cold:.2f}s ({it_cold} local iterations), "
          f"warm {t_warm:.2f}s ({it_warm}): "
          f"{t_warm / t_cold:.2f}x of cold (target <= 1/3); from each re-solve's own optimum {t_floor:.3f}s "
          f"({t_floor / t_cold:.2f}x, the fixed cost)", flush=True)
    print(f"scale: warm starts against the baseline of the other targets (scipy L-BFGS-B on pictl's exact "
          f"gradient from C = 0, one run each): baseline {t_base:.2f}s, cold {t_cold / t_base:.2f}x, "
          f"warm {t_warm / t_base:.2f}x [info]", flush=True)


def budget(n: int, m: int, tn: int, tm: int, levels: int) -> None:
    """One state-power budget at scale: the multiplier route against the augmented Lagrangian it replaced.

    ``P`` is ``Tr Sigma`` at the certified optimum of ``PI() - 0.15 StatePower()``, so the budget's
    optimum is known (strong duality): ``v_pen + 0.15 P`` with multiplier 0.15. The CasADi route
    over C (one start) is timed with and without its presolve on the same budget. Then a trade-off
    curve (``solvers.tradeoff``, cvxpy backend) with and without warm starts.
    """
    loop = make_loop(n, m)
    tp, pen = timed(lambda: certified_optimum(loop, pictl.PI() - 0.15 * pictl.StatePower()))
    assert pen.C is not None and pen.value is not None
    P = float(pictl.StatePower().value(loop, pen.C))
    exact = pen.value + 0.15 * P
    cons = [pictl.StatePower() <= P]
    tn_, new = timed(lambda: certified_optimum(loop, pictl.PI(), cons))
    to, old = timed(lambda: certified_optimum(loop, pictl.PI(), cons, budget_method="auglag"))  # the route before
    for name, t, out in (("multiplier route", tn_, new), ("augmented Lagrangian", to, old)):
        dv = float("nan") if out.value is None else out.value - exact
        print(f"scale: budget n = {n}, m = {m}: {name} {t:.2f}s ({out.status.value}, value - exact {dv:.1e})",
              flush=True)
    print(f"scale: budget n = {n}, m = {m}: multiplier route / augmented Lagrangian {tn_ / to:.2f}x; "
          f"the penalised solve alone {tp:.2f}s", flush=True)
    # the CasADi backend's route over C, one start: presolved (IPOPT then warm) against IPOPT alone
    t_ca = {}
    for pre in (True, False):
        t, ko = timed(lambda p=pre: solve_cspace(loop, pictl.PI(), cons, presolve=p))
        t_ca[pre] = t
        dv = float("nan") if ko.value is None else ko.value - exact
        print(f"scale: budget n = {n}, m = {m}: ipopt-cspace {'presolved' if pre else 'IPOPT alone'} {t:.2f}s "
              f"({[st.return_status for st in ko.starts]}, {[st.iterations for st in ko.starts]} IPOPT iterations, "
              f"value - exact {dv:.1e})", flush=True)
    print(f"scale: budget n = {n}, m = {m}: ipopt-cspace presolved / IPOPT alone {t_ca[True] / t_ca[False]:.2f}x",
          flush=True)
    tloop = make_loop(tn, tm)
    times = {}
    for warm in (False, True):
        t, tr = timed(lambda w=warm: solvers.tradeoff(tloop, pictl.StatePower(), levels=levels, backend="cvxpy",
                                                       warm_start=w))
        times[warm] = t
        print(f"scale: tradeoff n = {tn}, m = {tm}, {levels} levels, warm_start={warm}: {t:.2f}s, statuses "
              f"{sorted({p.status.value for p in tr.points})}, routes {sorted({p.route for p in tr.points})}",
              flush=True)
    print(f"scale: tradeoff warm / cold {times[True] / times[False]:.2f}x", flush=True)


def big(n: int, m: int) -> None:
    """The certified optimum at n = 500, m = 50 and the baseline's time (issue 20, reported)."""
    loop = make_loop(n, m)
    obj = pictl.PI() - LAM * pictl.StatePower()
    tc, out = timed(lambda: certified_optimum(loop, obj))
    tb, vb = baseline(loop, obj)
    dv = (out.value - vb) if out.value is not None else float("nan")
    print(f"scale: n = {n}, m = {m}: certified {tc:.1f}s ({out.status.value}, gap {out.gap:.1e}, "
          f"local {out.timings['local']:.1f}s, certify {out.timings['certify']:.1f}s); baseline L-BFGS-B "
          f"{tb:.1f}s; ratio {tc / tb:.2f}; value - baseline {dv:.1e}", flush=True)


def fit(ns: list[int], ts: list[float]) -> float:
    """Least-squares slope of log t against log n (points with n >= 20 when there are >= 2 of them)."""
    pts = [(n, t) for n, t in zip(ns, ts, strict=True) if n >= 20 and t > 0]
    if len(pts) < 2:
        pts = [(n, t) for n, t in zip(ns, ts, strict=True) if t > 0]
    if len(pts) < 2:
        return float("nan")
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def sweep(ns: list[int], lifted_max: int, casadi_max: int, lifted_casadi_max: int) -> None:
    print("scale: sweep, m = max(2, n // 10) (the under-actuated case), PI() - 0.1 StatePower()", flush=True)
    routes: dict[str, tuple[list[int], list[float]]] = {}

    def add(name: str, n: int, t: float) -> None:
        routes.setdefault(name, ([], []))
        routes[name][0].append(n)
        routes[name][1].append(t)

    obj = pictl.PI() - LAM * pictl.StatePower()
    for n in ns:
        m = max(2, n // 10)
        loop = make_loop(n, m)
        tb, _ = baseline(loop, obj)
        add("baseline L-BFGS-B", n, tb)
        tc, out = timed(lambda lp=loop: certified_optimum(lp, obj))
        add("certified (C space)", n, tc)
        line = (f"scale: n = {n:>3}, m = {m:>2}: baseline {tb:.3f}s; certified {tc:.3f}s "
                f"({tc / tb:.2f}x, {out.status.value})")
        if n <= casadi_max:
            tk, _ = timed(lambda lp=loop: solve_cspace(lp, obj, presolve=True))
            add("casadi-C+ (backend route)", n, tk)
            line += f"; casadi-C {tk:.3f}s ({tk / tb:.2f}x)"
        if n <= lifted_max:
            tl, rl = timed(lambda lp=loop: solvers.maximize(lp, obj, "cvxpy", method="newton"))
            add("lifted cvxpy Newton", n, tl)
            line += f"; lifted cvxpy {tl:.3f}s ({tl / tb:.2f}x, {rl.status.value})"
        if n <= lifted_casadi_max:
            tlc, rlc = timed(lambda lp=loop: solvers.maximize(lp, obj, "casadi", starts=1, method="lifted"))
            add("lifted casadi", n, tlc)
            line += f"; lifted casadi {tlc:.3f}s ({tlc / tb:.2f}x, {rlc.status.value})"
        print(line, flush=True)
    print("scale: fitted log-log exponents (time ~ n^k, points with n >= 20):", flush=True)
    for name, (nn, tt) in routes.items():
        print(f"scale:   {name:<26} k = {fit(nn, tt):.2f} over n = {nn[0]}..{nn[-1]}", flush=True)
    scaling_figure(routes, Path(__file__).with_name("scaling.png"))


def scaling_figure(routes: dict[str, tuple[list[int], list[float]]], path: Path) -> None:
    """Time against n, log-log, one line per route with its fitted exponent (for BENCHMARKS.md)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for name, (nn, tt) in routes.items():
        ax.loglog(nn, tt, "o-", label=f"{name} (k = {fit(nn, tt):.2f})")
    ax.set_xlabel("n (sensors), m = max(2, n // 10) motors")
    ax.set_ylabel("seconds (one BLAS thread)")
    ax.set_title("PI() - 0.1 StatePower(): time to the optimum", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"scale: wrote {path}", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes only (a few minutes)")
    ap.add_argument("--only", choices=("table", "multistart", "sweep", "warm", "big", "budget"),
                    help="run one part")
    ap.add_argument("--no-pure-ipopt", action="store_true",
                    help="skip the pure-IPOPT reference rows of the table and the multistart "
                         "(informational; minutes each at m = 50)")
    args = ap.parse_args(argv)
    global SKIP_PURE_IPOPT
    SKIP_PURE_IPOPT = bool(args.no_pure_ipopt)
    failed: list[str] = []
    if args.only is not None:
        with threadpool_limits(limits=1, user_api="blas"):
            small = args.quick
            if args.only == "table":
                table([(30, 3), (30, 15)] if small else [(100, 5), (100, 50), (200, 10), (200, 100)],
                      {30} if small else {100}, failed)
            elif args.only == "multistart":
                multistart_failures([(20, 2), (20, 10)] if small else [(100, 5), (100, 50)], failed)
            elif args.only == "big":
                big(500, 50)
            elif args.only == "budget":
                budget(*((50, 10, 50, 10, 4) if small else (100, 10, 50, 10, 6)))
            elif args.only == "sweep":
                sweep([10, 20, 30, 40] if small else [10, 20, 30, 50, 100, 150, 200], lifted_max=30,
                      casadi_max=40 if small else 100, lifted_casadi_max=20)
            else:
                warm_sweep(20 if small else 50, 2 if small else 5, [0.1, 0.12, 0.15, 0.2])
        print(f"scale: MISSED: {', '.join(failed)}" if failed else "scale: done", flush=True)
        return 1 if failed else 0
    with threadpool_limits(limits=1, user_api="blas"):
        if args.quick:
            table([(30, 3), (30, 15)], {30}, failed)
            multistart_failures([(20, 2), (20, 10)], failed)
            sweep([10, 20, 30, 40], lifted_max=30, casadi_max=40, lifted_casadi_max=20)
            warm_sweep(20, 2, [0.1, 0.12, 0.15, 0.2])
            print("scale: quick run: targets refer to the full run", flush=True)
            return 0
        table([(100, 5), (100, 50), (200, 10), (200, 100)], {100}, failed)
        multistart_failures([(100, 5), (100, 50)], failed)
        sweep([10, 20, 30, 50, 100, 150, 200], lifted_max=30, casadi_max=100, lifted_casadi_max=20)
        warm_sweep(50, 5, [0.1, 0.12, 0.15, 0.2])
        budget(100, 10, 50, 10, 6)
    if failed:
        print(f"scale: MISSED: {', '.join(failed)}", flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
