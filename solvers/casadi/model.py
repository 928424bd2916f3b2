"""The CasADi model behind :mod:`solvers.casadi.solve`: NLP functions with hand-derived derivatives.

The NLP (maximise ``K``, i.e. minimise ``f = -K``) has the decision variables

* ``theta``: the controller parameters, ``vec(C)`` (column-major) for a full ``C``;
* ``s``: the upper triangle of the stationary covariance ``Sigma`` (Eq. 12),

the Lyapunov equation (Eq. 13) as an equality on the upper triangle only
(``n (n + 1) / 2`` rows)::

    Sigma - R Sigma R^T - D = 0,        R = T + V C  (Eq. 10)

plus one row per budget (``Tr Sigma``, ``Tr(C Sigma C^T)``, ``Tr C^T C``), and the objective::

    K = a/2 ln det Sigma - sum_{tau >= 2} w_tau/2 ln det Om_tau(C)
        + w_sp Tr Sigma + w_mp Tr(C Sigma C^T) + w_wd Tr C^T C

with ``a = sum_tau w_tau`` (Eq. 16 and 36) and ``Om_tau = sum_{k < tau} R^k D R^kT``
(Eq. 34), an explicit function of ``C``. Constants such as ``ln det D`` and ``Tr Sk``
are dropped: the backend recomputes the exact pictl value afterwards.

``Om_tau`` is deliberately *not* an auxiliary variable: its log-determinant is minimised,
and a free ``Om`` tied to ``C`` only by an equality slid towards singular matrices at
infeasible iterates (IPOPT then aborted with invalid numbers). As an explicit function
``Om_tau(C) >= D`` holds at every iterate.

Why hand-derived derivatives: CasADi's AD on this graph is exact but slow to build (an
MX Hessian at n = 20 took ~2 s, an SX one ~10 s). The structure is simple enough to write
the gradient, the constraint Jacobian and the Hessian of the Lagrangian in matrix form
with Kronecker products (:func:`_lagrangian_hessian`, :func:`_om_terms`); they are
checked against CasADi's own AD in ``tests/solvers/test_casadi.py``. Building a
model takes milliseconds. ``ln det`` and ``inv`` are evaluated by a small numeric
callback (Cholesky): an iterate whose ``Sigma`` is not positive definite gets a NaN
objective, which IPOPT answers by shortening the step, so accepted iterates keep
``Sigma`` positive definite (and then the Lyapunov equality with ``D > 0`` keeps ``R``
stable).

T, V, D and the objective weights are NLP *parameters*; budget limits enter as the
constraint bounds. One model therefore serves every loop of the same shape.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from solvers.casadi.callback import DenseCallback

__all__ = ["BUDGET_KINDS", "Model", "ModelSpec", "TriIndex", "build_model"]

Array = NDArray[np.float64]

#: Budget kinds the model can impose: ``Tr Sigma``, ``Tr(C Sigma C^T)`` (motor power minus ``Tr Sk``), ``Tr C^T C``.
BUDGET_KINDS = ("state", "motor", "decay")


class TriIndex:
    """Index maps between a symmetric ``n x n`` matrix and its upper triangle (column-major order).

    Attributes
    ----------
    n, size : int
        Matrix order and ``n (n + 1) / 2``.
    up, up_t : list of int
        Column-major linear index of each upper entry ``(i, j)``, ``i <= j``, and of its mirror ``(j, i)``.
    diag : list of int
        Positions of the diagonal entries in the upper-triangle vector.
    P : casadi.DM, shape (n^2, size)
        ``vec(S) = P s`` for the symmetric ``S`` with upper triangle ``s``.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        pairs = [(i, j) for j in range(n) for i in range(j + 1)]
        self.size = len(pairs)
        self.up = [i + n * j for i, j in pairs]
        self.up_t = [j + n * i for i, j in pairs]
        self.diag = [k for k, (i, j) in enumerate(pairs) if i == j]
        rows, cols = [], []
        for k, (i, j) in enumerate(pairs):
            rows.append(i + n * j)
            cols.append(k)
            if i != j:
                rows.append(j + n * i)
                cols.append(k)
        self.P = ca.DM.triplet(rows, cols, ca.DM.ones(len(rows)), n * n, self.size)
        self.P_np = np.asarray(ca.DM(self.P))

    def pack(self, S: Array) -> Array:
        """Upper triangle of a symmetric matrix, in the model's order."""
        return np.asarray(S, dtype=float).reshape(-1, order="F")[self.up]

    def unpack(self, s: Array) -> Array:
        """The symmetric matrix with upper triangle ``s`` (exactly symmetric)."""
        return (self.P_np @ np.asarray(s, dtype=float)).reshape(self.n, self.n, order="F")


class _SpdLogdetInverse(DenseCallback):
    """``S -> (ln det S, S^{-1})`` by Cholesky; NaN outputs when ``S`` is not positive definite."""

    def __init__(self, name: str, n: int) -> None:
        self._n = n
        super().__init__(name, [(n, n)], [(1, 1), (n, n)])

    # Reverse mode (CasADi's NLP factory asks for it; IPOPT itself uses the hand-written derivatives):
    # d ln det S = Tr(S^-1 dS), d S^-1 = -S^-1 dS S^-1.
    def has_reverse(self, nadj: int) -> bool:
        return nadj == 1

    def get_reverse(
        self, nadj: int, name: str, inames: Sequence[str], onames: Sequence[str], opts: Mapping[str, Any]
    ) -> ca.Function:
        n = self._n
        S = ca.MX.sym("S", n, n)
        ld = ca.MX.sym("ld")
        Y = ca.MX.sym("Y", n, n)
        ld_bar = ca.MX.sym("ld_bar")
        Y_bar = ca.MX.sym("Y_bar", n, n)
        S_bar = ld_bar * Y - ca.mtimes(Y, ca.mtimes(Y_bar, Y))
        return ca.Function(name, [S, ld, Y, ld_bar, Y_bar], [S_bar], list(inames), list(onames), dict(opts))

    def eval(self, arg: Sequence[Any]) -> list[Any]:
        S = np.asarray(arg[0], dtype=float)
        S = 0.5 * (S + S.T)
        # Not positive definite: ln det is NaN (IPOPT rejects the trial point and shortens the
        # step) but the inverse is reported as 0, because IPOPT's feasibility restoration
        # evaluates the Hessian with objective factor 0 at such points and 0 * NaN = NaN
        # would abort it ("Invalid_Number_Detected").
        bad = [ca.DM(np.nan), ca.DM.zeros(self._n, self._n)]
        if not np.all(np.isfinite(S)):
            return bad
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return bad
        d = np.diag(L)
        if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
            return bad
        Linv = np.linalg.inv(L)  # triangular, small: inv is accurate enough and keeps one code path
        Sinv = Linv.T @ Linv
        return [ca.DM(2.0 * float(np.sum(np.log(d)))), ca.DM(0.5 * (Sinv + Sinv.T))]


@dataclass(frozen=True)
class ModelSpec:
    """Everything that fixes the structure of the NLP (the cache key).

    Attributes
    ----------
    n, m : int
        Loop shape.
    param_key : tuple
        ``("full",)`` or an identifier of the controller parameterisation.
    n_theta : int
        Number of controller parameters.
    tau_max : int
        Largest PI lead time posed (1 if only one-step PI).
    budgets : tuple of str
        Budget kinds, in constraint order (entries of :data:`BUDGET_KINDS`).
    ipopt : tuple of (str, object)
        IPOPT options (sorted), which are fixed when the solver is built.
    """

    n: int
    m: int
    param_key: tuple[Any, ...]
    n_theta: int
    tau_max: int
    budgets: tuple[str, ...]
    ipopt: tuple[tuple[str, Any], ...]

    @property
    def n_weights(self) -> int:
        """Weight vector layout: ``w_1 .. w_tau_max`` (PI terms), ``w_sp``, ``w_mp``, ``w_wd``."""
        return self.tau_max + 3


@dataclass
class Model:
    """A built NLP: the IPOPT solver plus the layout needed to fill it."""

    spec: ModelSpec
    solver: ca.Function
    tri: TriIndex
    n_x: int
    n_g: int
    n_eq: int
    build_time: float
    keep: list[Any] = field(default_factory=list)  # callbacks must outlive the functions

    def pack_params(self, T: Array, V: Array, D: Array, weights: Array) -> Array:
        """The NLP parameter vector ``[vec T, vec V, vec D, weights]`` (column-major)."""
        return np.concatenate(
            [
                np.asarray(T, float).reshape(-1, order="F"),
                np.asarray(V, float).reshape(-1, order="F"),
                np.asarray(D, float).reshape(-1, order="F"),
                np.asarray(weights, float),
            ]
        )


_CALLBACKS = 0


def _sym(tri: TriIndex, s: ca.MX) -> ca.MX:
    return ca.reshape(ca.mtimes(tri.P, s), tri.n, tri.n)


def _triu_rows(tri: TriIndex, G: ca.MX) -> ca.MX:
    return ca.vec(G)[tri.up]


def _lam_matrix(tri: TriIndex, lam: ca.MX) -> ca.MX:
    """Symmetric ``L`` with ``lam . triu(G) = Tr(L G)`` for symmetric ``G``."""
    n = tri.n
    half = ca.DM.ones(tri.size) * 0.5
    half[tri.diag] = 1.0
    U = ca.reshape(ca.mtimes(tri.P, lam * half), n, n)
    return U


def _param_functions(spec: ModelSpec, cexpr: Any) -> tuple[ca.Function, ca.Function] | None:
    """SX maps ``theta -> (vec C, d vec C / d theta)`` and ``(theta, g) -> d^2 (g . vec C) / d theta^2``."""
    if cexpr is None:
        return None
    theta = ca.SX.sym("theta", spec.n_theta)
    C = cexpr(theta)
    if C.shape != (spec.m, spec.n):
        raise ValueError(f"parameterisation gives a {C.shape} matrix, the loop needs ({spec.m}, {spec.n})")
    vc = ca.vec(C)
    J = ca.jacobian(vc, theta)
    gsym = ca.SX.sym("g", spec.m * spec.n)
    H = ca.hessian(ca.dot(gsym, vc), theta)[0]
    return ca.Function("cmap", [theta], [vc, J]), ca.Function("chess", [theta, gsym], [H])


def _om_terms(
    n: int,
    m: int,
    R: ca.MX,
    V: ca.MX,
    D: ca.MX,
    w_pi: list[ca.MX],
    cb: _SpdLogdetInverse,
) -> tuple[ca.MX, ca.MX, ca.MX]:
    """``F = sum_{tau >= 2} w_tau / 2 ln det Om_tau(C)`` with its gradient and Hessian in ``vec C``.

    Notes
    -----
    Forward recursion ``X_1 = D``, ``X_{k+1} = D + R X_k R^T`` (Eq. 34), ``X_tau = Om_tau``,
    with Jacobians ``J_k = d vec X_k / d vec C``::

        J_1 = 0,  J_{k+1} = A_k + Pi A_k + (R kron R) J_k,  A_k = (R X_k) kron V

    (``Pi`` permutes ``vec M`` to ``vec M^T``). For ``phi = ln det X_tau``, ``W = X_tau^{-1}``
    and the adjoints ``W_tau = W``, ``W_k = R^T W_{k+1} R``::

        d phi / d C = sum_{k<tau} 2 V^T W_{k+1} R X_k
        d^2 phi     = -J_tau^T (W kron W) J_tau
                      + sum_{k<tau} [ 2 (I_n kron G_k) J_k + (.)^T + 2 (X_k kron V^T W_{k+1} V) ],
                      G_k = V^T W_{k+1} R.
    """
    tau_max = len(w_pi)
    mn = m * n
    F = ca.MX(0)
    grad = ca.MX(mn, 1)
    H = ca.MX(mn, mn)
    if tau_max < 2:
        return F, grad, H
    perm = [0] * (n * n)  # perm[i + n j] = j + n i
    for j in range(n):
        for i in range(n):
            perm[i + n * j] = j + n * i
    RR = ca.kron(R, R)
    In = ca.DM.eye(n)
    X = [D]
    J: list[ca.MX | None] = [None]  # J_1 = 0
    for _ in range(1, tau_max):
        Xk, Jk = X[-1], J[-1]
        RX = ca.mtimes(R, Xk)
        A = ca.kron(RX, V)
        Jn = A + A[perm, :]
        if Jk is not None:
            Jn = Jn + ca.mtimes(RR, Jk)
        X.append(D + ca.mtimes(RX, R.T))
        J.append(Jn)
    for tau in range(2, tau_max + 1):
        w = 0.5 * w_pi[tau - 1]
        out = cb(X[tau - 1])
        ld, W = out[0], out[1]
        F = F + w * ld
        Jt = J[tau - 1]  # J_tau, not None for tau >= 2
        Hp = -ca.mtimes(Jt.T, ca.mtimes(ca.kron(W, W), Jt)) if Jt is not None else ca.MX(mn, mn)
        gp = ca.MX(mn, 1)
        Wk = W  # W_{k+1} for k = tau - 1
        for k in range(tau - 1, 0, -1):  # k = tau-1 .. 1 (1-based, X[k-1] is X_k)
            Xk = X[k - 1]
            G = ca.mtimes(V.T, ca.mtimes(Wk, R))
            gp = gp + ca.vec(2.0 * ca.mtimes(G, Xk))
            Hp = Hp + 2.0 * ca.kron(Xk, ca.mtimes(V.T, ca.mtimes(Wk, V)))
            Jk = J[k - 1]
            if Jk is not None:
                Ak = 2.0 * ca.mtimes(ca.kron(In, G), Jk)
                Hp = Hp + Ak + Ak.T
            Wk = ca.mtimes(R.T, ca.mtimes(Wk, R))
        grad = grad + w * gp
        H = H + w * Hp
    return F, grad, H


def build_model(spec: ModelSpec, cexpr: Any = None) -> Model:
    """Build the NLP functions and the IPOPT solver for ``spec``.

    Parameters
    ----------
    spec : ModelSpec
    cexpr : callable, optional
        ``theta (casadi.SX) -> C (casadi.SX, m x n)`` for a parameterised controller;
        ``None`` for a full ``C`` (``theta = vec C``, column-major).

    Returns
    -------
    Model
    """
    t0 = time.perf_counter()
    n, m, tau_max = spec.n, spec.m, spec.tau_max
    tri = TriIndex(n)
    nl = tri.size
    n_x = spec.n_theta + nl
    x = ca.MX.sym("x", n_x)
    p = ca.MX.sym("p", 2 * n * n + n * m + spec.n_weights)
    lam_f = ca.MX.sym("lam_f")
    n_eq = nl
    n_g = n_eq + len(spec.budgets)
    lam_g = ca.MX.sym("lam_g", n_g)

    T = ca.reshape(p[0 : n * n], n, n)
    V = ca.reshape(p[n * n : n * n + n * m], n, m)
    D = ca.reshape(p[n * n + n * m : 2 * n * n + n * m], n, n)
    w = p[2 * n * n + n * m :]
    w_pi = [w[k] for k in range(tau_max)]  # weight of PI(tau = k + 1)
    w_sp, w_mp, w_wd = w[tau_max], w[tau_max + 1], w[tau_max + 2]
    a_sig = ca.sum1(w[0:tau_max])

    theta = x[0 : spec.n_theta]
    pf = _param_functions(spec, cexpr)
    if pf is None:
        vecC, Jc = theta, None
    else:
        vecC, Jc = pf[0](theta)
    C = ca.reshape(vecC, m, n)
    s = x[spec.n_theta :]
    S = _sym(tri, s)
    R = T + ca.mtimes(V, C)

    global _CALLBACKS
    _CALLBACKS += 1
    cb = _SpdLogdetInverse(f"spd_logdet_inv_{_CALLBACKS}", n)
    ld_S, S_inv = cb(S)
    F_om, g_om, H_om = _om_terms(n, m, R, V, D, w_pi, cb)

    CS = ca.mtimes(C, S)
    motor = ca.sum1(ca.sum2(CS * C))
    # ---- objective f = -K -------------------------------------------------------------
    f = -(0.5 * a_sig * ld_S + w_sp * ca.trace(S) + w_mp * motor + w_wd * ca.sumsqr(C)) + F_om

    # ---- constraints: Lyapunov equation (upper triangle), budgets ------------------------
    RS = ca.mtimes(R, S)
    budget_expr = {"state": ca.trace(S), "motor": motor, "decay": ca.sumsqr(C)}
    g = ca.vertcat(_triu_rows(tri, S - ca.mtimes(RS, R.T) - D), *[budget_expr[k] for k in spec.budgets])

    P = tri.P

    def s_grad(G: ca.MX) -> ca.MX:
        return ca.mtimes(P.T, ca.vec(G))

    def chain(JC: ca.MX) -> ca.MX:
        return JC if Jc is None else ca.mtimes(JC, Jc)

    # ---- gradient of f -------------------------------------------------------------------
    grad_C = -ca.vec(2.0 * w_mp * CS + 2.0 * w_wd * C) + g_om
    grad_S = -(0.5 * a_sig * S_inv + w_sp * ca.DM.eye(n) + w_mp * ca.mtimes(C.T, C))
    grad_theta = grad_C if Jc is None else ca.mtimes(Jc.T, grad_C)
    grad_f = ca.vertcat(grad_theta, s_grad(grad_S))

    # ---- constraint Jacobian -------------------------------------------------------------
    # d(S - R S R^T) = dS - (V dC S R^T + its transpose) - R dS R^T,
    # vec(V dC S R^T) = (R S kron V) vec dC; the transpose's upper rows are the mirrored rows.
    Q = ca.kron(RS, V)
    rows = [ca.horzcat(chain(-(Q[tri.up, :] + Q[tri.up_t, :])), ca.DM.eye(nl) - ca.mtimes(ca.kron(R, R)[tri.up, :], P))]
    trP = ca.DM(P.T @ ca.vec(ca.DM.eye(n)))
    for kind in spec.budgets:
        if kind == "state":
            rows.append(ca.horzcat(ca.MX(1, spec.n_theta), ca.MX(trP.T)))
        elif kind == "motor":
            rows.append(ca.horzcat(chain(ca.vec(2.0 * CS).T), s_grad(ca.mtimes(C.T, C)).T))
        else:
            rows.append(ca.horzcat(chain(ca.vec(2.0 * C).T), ca.MX(1, nl)))
    jac_g = ca.vertcat(*rows)

    # ---- Hessian of the Lagrangian lam_f f + lam_g . g -------------------------------------------
    H = _lagrangian_hessian(
        tri, n, m, spec.budgets, lam_f, lam_g, C, S, R, V, S_inv, a_sig, w_mp, w_wd, H_om, g_om, Jc, pf, theta
    )

    opts: dict[str, Any] = {
        "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad_f], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [x, p], [g, jac_g], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function(
            "nlp_hess_l", [x, p, lam_f, lam_g], [ca.triu(H)], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        ),
        "calc_lam_p": False,
        "calc_lam_x": False,
        "show_eval_warnings": False,
        "print_time": False,
        "error_on_fail": False,
        "ipopt": dict(spec.ipopt),
    }
    solver = ca.nlpsol("pictl_pi", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
    return Model(spec, solver, tri, n_x, n_g, n_eq, time.perf_counter() - t0, keep=[cb, pf])


def _lagrangian_hessian(
    tri: TriIndex,
    n: int,
    m: int,
    budgets: tuple[str, ...],
    lam_f: ca.MX,
    lam_g: ca.MX,
    C: ca.MX,
    S: ca.MX,
    R: ca.MX,
    V: ca.MX,
    S_inv: ca.MX,
    a_sig: ca.MX,
    w_mp: ca.MX,
    w_wd: ca.MX,
    H_om: ca.MX,
    g_om: ca.MX,
    Jc: ca.MX | None,
    pf: tuple[ca.Function, ca.Function] | None,
    theta: ca.MX,
) -> ca.MX:
    """Full symmetric Hessian of ``lam_f f + lam_g . g`` in matrix form.

    Notes
    -----
    With ``vec`` column-major and ``Q(C, S) = Tr(L R S R^T)``, ``R = T + V C``, ``L``
    symmetric (the multipliers of the upper-triangle equality, :func:`_lam_matrix`)::

        d^2 Q [dC, dS] = 2 Tr(L V dC S dC^T V^T) + 4 Tr(L V dC dS R^T)

    so ``H_CC = 2 (S kron V^T L V)`` and ``H_CS = 2 (I_n kron V^T L R) P`` (the columns of
    ``kron(I_n, .)`` index ``vec(dS^T) = vec(dS)``). Motor power ``Tr(C S C^T)`` is the same
    form with ``L = I_m``, ``V = I_m``, ``R = C``. ``ln det S`` has the Hessian
    ``-(S^{-1} kron S^{-1})``, mapped to the upper triangle by ``P``. For ``C = C(theta)``:
    ``H_tt = J^T H_CC J + sum_k (dL/dvecC)_k d^2 vecC_k / dtheta^2``.
    """
    nl = tri.size
    P = tri.P
    mu_mp: ca.MX | float = 0.0
    mu_wd: ca.MX | float = 0.0
    for i, kind in enumerate(budgets):
        if kind == "motor":
            mu_mp = mu_mp + lam_g[nl + i]
        elif kind == "decay":
            mu_wd = mu_wd + lam_g[nl + i]
    coef_mp = -lam_f * w_mp + mu_mp  # coefficient of Tr(C S C^T) in the Lagrangian
    coef_wd = -lam_f * w_wd + mu_wd  # coefficient of Tr(C^T C)
    L = _lam_matrix(tri, lam_g[0:nl])
    VLV = ca.mtimes(V.T, ca.mtimes(L, V))
    VLR = ca.mtimes(V.T, ca.mtimes(L, R))
    In = ca.DM.eye(n)
    HCC = 2.0 * coef_mp * ca.kron(S, ca.DM.eye(m)) + 2.0 * coef_wd * ca.DM.eye(m * n) - 2.0 * ca.kron(S, VLV)
    HCC = HCC + lam_f * H_om
    HCS = ca.mtimes(ca.kron(In, 2.0 * coef_mp * C - 2.0 * VLR), P)
    HSS = 0.5 * lam_f * a_sig * ca.mtimes(P.T, ca.mtimes(ca.kron(S_inv, S_inv), P))
    if Jc is None or pf is None:
        Htt, HtS = HCC, HCS
    else:
        gradC_L = ca.vec(2.0 * coef_mp * ca.mtimes(C, S) + 2.0 * coef_wd * C - 2.0 * ca.mtimes(VLR, S)) + lam_f * g_om
        Htt = ca.mtimes(Jc.T, ca.mtimes(HCC, Jc)) + pf[1](theta, gradC_L)
        HtS = ca.mtimes(Jc.T, HCS)
    return ca.vertcat(ca.horzcat(Htt, HtS), ca.horzcat(HtS.T, HSS))
