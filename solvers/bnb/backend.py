"""The branch-and-bound backend object: certified global maxima over at most 3 parameters.

Route ``"bnb"``: best-first branch and bound on a box of ``theta`` (``C = C(theta)``) with a
rigorous upper bound on every box (:mod:`solvers.bnb.enclosure`, valid up to double-precision
rounding, guarded by residual checks), for ``sum_tau w_tau PI(tau) - lam StatePower()`` with
``w_tau, lam >= 0``. The local maxima and their basins come from a grid scan with bounded
refinement (:mod:`solvers.bnb.maxima`), each certified as the maximum of its basin's box by the
same branch and bound there (``certify_local``); that the grid found every one is not proven.
Never chosen by ``backend="auto"``.
"""

from __future__ import annotations

from pictl import Budget, LinearLoop, Objective
from solvers._result import Result
from solvers.bnb.options import BnbOptions

__all__ = ["BNB", "BnbBackend", "objective_weights"]


def objective_weights(objective: Objective) -> tuple[dict[int, float], float] | str:
    """``({tau: w_tau}, lam)`` of ``sum w_tau PI(tau) - lam StatePower()``, or why it is not of that form.

    Read from :meth:`pictl.Objective.weights` (the one reader of an objective's weights).
    """
    wts = objective.weights()
    others = [name for name, w in (("MotorPower()", wts.motor), ("WeightDecay()", wts.decay)) if w != 0.0]
    others += [repr(t) for t in wts.unknown]
    if others:
        return f"the bnb backend bounds only sum_tau w_tau PI(tau) - lam StatePower(); {others[0]} is not one of them"
    weights = dict(wts.pi)
    bad = [t for t, w in weights.items() if w < 0.0]
    if bad:
        return f"the bnb backend needs PI weights >= 0; PI(tau={bad[0]}) has weight {weights[bad[0]]:g}"
    if wts.lam < 0.0:
        return f"the bnb backend needs lam >= 0 in - lam StatePower(), got lam = {wts.lam:g}"
    return weights, wts.lam


class BnbBackend:
    """Branch and bound over a box of at most 3 parameters (:mod:`solvers.bnb`)."""

    name = "bnb"
    packages: tuple[str, ...] = ("scipy",)
    Options = BnbOptions

    def can_pose(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: BnbOptions
    ) -> str | None:
        """None for ``sum w_tau PI(tau) - lam StatePower()`` (``w_tau, lam >= 0``) without budgets, over a
        ``parameterization`` of at most 3 parameters on a ``box``; else the reason."""
        if constraints:
            return "the bnb backend takes no budgets (constraints)"
        if options.parameterization is None:
            return ("the bnb backend branches over a parameterisation C = C(theta) of at most 3 parameters on a "
                    "box; give parameterization= and box= (it cannot pose a problem over the full C)")
        if not options.box:
            return "the bnb backend needs box= {parameter: (lo, hi)}"
        w = objective_weights(objective)
        return w if isinstance(w, str) else None

    def solve(
        self, loop: LinearLoop, objective: Objective, constraints: tuple[Budget, ...], options: BnbOptions
    ) -> Result:
        """See :func:`solvers.bnb.solve.solve` (imported here: the search loads scipy.optimize)."""
        from solvers.bnb.solve import solve

        return solve(self, loop, objective, constraints, options)


#: The registered instance.
BNB = BnbBackend()
