"""The CasADi model behind :mod:`solvers.casadi_backend`: NLP functions with hand-derived derivatives.

The NLP (maximise ``K``, i.e. minimise ``f = -K``) has the decision variables

* ``theta``: the controller parameters, ``vec(C)`` (column-major) for a full ``C``;
* ``s``: the upper triangle of the stationary covariance ``Sigma`` (Eq. 12);
* ``o_k``, ``k = 2..tau_max``: the upper triangles of the tau-step conditional
  covariances ``Om_k = sum_{i<k} R^i D R^iT`` (Eq. 34), present when a ``PI(tau)``
  term with ``tau >= 2`` is posed (Eq. 36 needs ``ln det Om_tau``).

and the equality constraints, imposed on upper triangles only (``n (n + 1) / 2`` rows each)::

    Sigma - R Sigma R^T - D = 0                       (Eq. 13)
    Om_k  - R Om_{k-1} R^T - D = 0,  Om_1 = D          (Eq. 34, one step of the sum)

plus one row per budget (``Tr Sigma``, ``Tr(C Sigma C^T)``, ``Tr C^T C``). The objective is::

    K = a/2 ln det Sigma - sum_k w_k/2 ln det Om_k + w_sp Tr Sigma + w_mp Tr(C Sigma C^T) + w_wd Tr C^T C

with ``a = sum_k w_k`` (Eq. 16, 36; constants such as ``ln det D`` and ``Tr Sk`` dropped:
the backend recomputes the exact pictl value afterwards).

Why hand-derived derivatives: CasADi's AD on this graph is exact but slow to build
(an MX Hessian at n = 20 took ~2 s, an SX one ~10 s). The structure is simple enough to
write the gradient, the constraint Jacobian and the Hessian of the Lagrangian in matrix
form with Kronecker products (see :func:`_lagrangian_hessian`); they are checked
against CasADi's own AD in ``tests/solvers/test_casadi_backend.py``. Building the
model takes milliseconds. ``ln det`` and ``inv`` of the symmetric blocks are evaluated
by a small numeric callback (Cholesky): an iterate whose block is not positive definite
gets a NaN objective, which IPOPT treats as an evaluation error and answers by
shortening the step, so accepted iterates keep ``Sigma`` positive definite (and then
the Lyapunov equality with ``D > 0`` keeps ``R`` stable).

T, V, D and the objective weights are NLP *parameters*; budget limits enter as the
constraint bounds. One model therefore serves every loop of the same shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

__all__ = ["ModelSpec", "Model", "build_model", "BUDGET_KINDS", "TriIndex"]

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


class _SpdLogdetInverse(ca.Callback):
    """``S -> (ln det S, S^{-1})`` by Cholesky; NaN outputs when ``S`` is not positive definite."""

    def __init__(self, name: str, n: int) -> None:
        ca.Callback.__init__(self)
        self._n = n
        self.construct(name, {"enable_fd": False})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 2

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._n, self._n)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(1, 1) if i == 0 else ca.Sparsity.dense(self._n, self._n)

    # Reverse mode (CasADi's NLP factory asks for it; IPOPT itself uses the hand-written derivatives):
    # d ln det S = Tr(S^-1 dS), d S^-1 = -S^-1 dS S^-1.
    def has_reverse(self, nadj: int) -> bool:
        return nadj == 1

    def get_reverse(self, nadj: int, name: str, inames: list[str], onames: list[str], opts: dict) -> ca.Function:
        n = self._n
        S = ca.MX.sym("S", n, n)
        ld = ca.MX.sym("ld")
        Y = ca.MX.sym("Y", n, n)
        ld_bar = ca.MX.sym("ld_bar")
        Y_bar = ca.MX.sym("Y_bar", n, n)
        S_bar = ld_bar * Y - ca.mtimes(Y, ca.mtimes(Y_bar, Y))
        return ca.Function(name, [S, ld, Y, ld_bar, Y_bar], [S_bar], inames, onames, opts)

    def eval(self, arg: list[Any]) -> list[Any]:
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

    def theta_slice(self) -> slice:
        return slice(0, self.spec.n_theta)

    def block_slice(self, k: int) -> slice:
        """Slice of symmetric block ``k`` in ``x``: 0 is ``Sigma``, ``k >= 1`` is ``Om_{k+1}``."""
        start = self.spec.n_theta + k * self.tri.size
        return slice(start, start + self.tri.size)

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
    import time

    t0 = time.perf_counter()
    n, m, tau_max = spec.n, spec.m, spec.tau_max
    tri = TriIndex(n)
    nl = tri.size
    n_blocks = tau_max  # Sigma, Om_2 .. Om_tau_max
    n_x = spec.n_theta + n_blocks * nl
    nw = spec.n_weights
    x = ca.MX.sym("x", n_x)
    p = ca.MX.sym("p", 2 * n * n + n * m + nw)
    lam_f = ca.MX.sym("lam_f")
    n_eq = n_blocks * nl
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
        vecC = theta
        Jc = None
    else:
        vecC, Jc = pf[0](theta)
    C = ca.reshape(vecC, m, n)
    blocks_s = [x[spec.n_theta + k * nl : spec.n_theta + (k + 1) * nl] for k in range(n_blocks)]
    Bm = [_sym(tri, s) for s in blocks_s]  # Bm[0] = Sigma, Bm[k] = Om_{k+1}
    S = Bm[0]
    R = T + ca.mtimes(V, C)

    global _CALLBACKS
    _CALLBACKS += 1
    cb = _SpdLogdetInverse(f"spd_logdet_inv_{_CALLBACKS}", n)
    ld, inv = [], []
    for B in Bm:
        out = cb(B)
        ld.append(out[0])
        inv.append(out[1])

    CS = ca.mtimes(C, S)
    # ---- objective f = -K -------------------------------------------------
    K = 0.5 * a_sig * ld[0] + w_sp * ca.trace(S) + w_mp * ca.sum1(ca.sum2(CS * C)) + w_wd * ca.sumsqr(C)
    for k in range(1, n_blocks):
        K = K - 0.5 * w_pi[k] * ld[k]
    f = -K

    # ---- constraints ----------------------------------------------------------
    # equation 0: Sigma = R Sigma R^T + D; equation k >= 1: Om_{k+1} = R Om_k R^T + D with Om_1 = D
    eq_B = [S] + [D if k == 1 else Bm[k - 1] for k in range(1, n_blocks)]
    g_parts = []
    for k in range(n_blocks):
        RB = ca.mtimes(R, eq_B[k])
        g_parts.append(_triu_rows(tri, Bm[k] - ca.mtimes(RB, R.T) - D))
    budget_expr = {
        "state": ca.trace(S),
        "motor": ca.sum1(ca.sum2(CS * C)),
        "decay": ca.sumsqr(C),
    }
    for kind in spec.budgets:
        g_parts.append(budget_expr[kind])
    g = ca.vertcat(*g_parts)

    P = tri.P
    trP = ca.DM(P.T @ ca.vec(ca.DM.eye(n)))  # d Tr(S) / ds

    def s_grad(G: ca.MX) -> ca.MX:
        return ca.mtimes(P.T, ca.vec(G))

    # ---- gradient of f ------------------------------------------------------------
    dK_dC = 2.0 * w_mp * CS + 2.0 * w_wd * C
    dK_dS = 0.5 * a_sig * inv[0] + w_sp * ca.DM.eye(n) + w_mp * ca.mtimes(C.T, C)
    grad_parts_C = -ca.vec(dK_dC)
    grad_theta = grad_parts_C if Jc is None else ca.mtimes(Jc.T, grad_parts_C)
    grad_blocks = [-s_grad(dK_dS)] + [s_grad(0.5 * w_pi[k] * inv[k]) for k in range(1, n_blocks)]
    grad_f = ca.vertcat(grad_theta, *grad_blocks)

    # ---- constraint Jacobian --------------------------------------------------------
    RR_up = ca.mtimes(ca.kron(R, R)[tri.up, :], P)  # rows of vec(R dB R^T) on the upper triangle
    I_nl = ca.DM.eye(nl)
    zero_nl = ca.MX(nl, nl)
    jac_rows = []
    for k in range(n_blocks):
        Q = ca.kron(ca.mtimes(R, eq_B[k]), V)  # vec(V dC B R^T) = (R B kron V) vec(dC)
        JC = -(Q[tri.up, :] + Q[tri.up_t, :])
        row = [JC if Jc is None else ca.mtimes(JC, Jc)]
        for j in range(n_blocks):
            if j == k and k == 0:
                row.append(I_nl - RR_up)
            elif j == k:
                row.append(ca.MX(I_nl))
            elif k >= 2 and j == k - 1:
                row.append(-RR_up)
            else:
                row.append(zero_nl)
        jac_rows.append(ca.horzcat(*row))
    for kind in spec.budgets:
        if kind == "state":
            dC = ca.MX(1, m * n)
            dS = ca.MX(trP.T)
        elif kind == "motor":
            dC = ca.vec(2.0 * CS).T
            dS = s_grad(ca.mtimes(C.T, C)).T
        else:
            dC = ca.vec(2.0 * C).T
            dS = ca.MX(1, nl)
        row = [dC if Jc is None else ca.mtimes(dC, Jc), dS] + [ca.MX(1, nl)] * (n_blocks - 1)
        jac_rows.append(ca.horzcat(*row))
    jac_g = ca.vertcat(*jac_rows)

    # ---- Hessian of the Lagrangian lam_f f + lam_g . g -------------------------------------
    H = _lagrangian_hessian(
        tri, n, m, n_blocks, spec.budgets, lam_f, lam_g, C, S, R, V, eq_B, inv, a_sig, w_pi, w_mp, w_wd, Jc, pf, theta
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
    }
    ipopt = {"print_level": 0, "sb": "yes"}
    ipopt.update(dict(spec.ipopt))
    opts["ipopt"] = ipopt
    solver = ca.nlpsol("pictl_pi", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
    return Model(spec, solver, tri, n_x, n_g, n_eq, time.perf_counter() - t0, keep=[cb, pf])


def _lagrangian_hessian(
    tri: TriIndex,
    n: int,
    m: int,
    n_blocks: int,
    budgets: tuple[str, ...],
    lam_f: ca.MX,
    lam_g: ca.MX,
    C: ca.MX,
    S: ca.MX,
    R: ca.MX,
    V: ca.MX,
    eq_B: list[ca.MX],
    inv: list[ca.MX],
    a_sig: ca.MX,
    w_pi: list[ca.MX],
    w_mp: ca.MX,
    w_wd: ca.MX,
    Jc: ca.MX | None,
    pf: tuple[ca.Function, ca.Function] | None,
    theta: ca.MX,
) -> ca.MX:
    """Full symmetric Hessian of ``lam_f f + lam_g . g`` in matrix form.

    Notes
    -----
    With ``vec`` column-major and ``Q(C, B) = Tr(L R B R^T)``, ``R = T + V C``,
    ``L`` symmetric (the multipliers of an upper-triangle equality, see :func:`_lam_matrix`)::

        d^2 Q [dC, dB] = 2 Tr(L V dC B dC^T V^T) + 4 Tr(L V dC dB R^T)

    so ``H_CC = 2 (B kron V^T L V)`` and ``H_CB = 2 (I_n kron V^T L R) P`` (the columns of
    ``kron(I_n, .)`` index ``vec(dB^T) = vec(dB)``). Motor power ``Tr(C S C^T)`` is the
    same form with ``L = I_m``, ``V = I_m``, ``R = C``. ``ln det B`` has the Hessian
    ``-(B^{-1} kron B^{-1})``; the upper-triangle parameterisation maps every block by ``P``.
    For ``C = C(theta)``: ``H_tt = J^T H_CC J + sum_k (dL/dvecC)_k d^2 vecC_k / dtheta^2``.
    """
    nl = tri.size
    P = tri.P
    Im = ca.DM.eye(m)
    In = ca.DM.eye(n)
    mu = {}
    for i, kind in enumerate(budgets):
        mu.setdefault(kind, 0)
        mu[kind] = mu[kind] + lam_g[n_blocks * nl + i]
    mu_mp = mu.get("motor", 0)
    mu_wd = mu.get("decay", 0)

    coef_mp = -lam_f * w_mp + mu_mp  # coefficient of Tr(C S C^T) in the Lagrangian
    coef_wd = -lam_f * w_wd + mu_wd  # coefficient of Tr(C^T C)
    HCC = 2.0 * coef_mp * ca.kron(S, Im) + 2.0 * coef_wd * ca.DM.eye(m * n)
    HCB = [2.0 * coef_mp * ca.mtimes(ca.kron(In, C), P)] + [ca.MX(m * n, nl) for _ in range(n_blocks - 1)]
    gradC_L = ca.vec(2.0 * coef_mp * ca.mtimes(C, S) + 2.0 * coef_wd * C)
    for k in range(n_blocks):
        Lk = _lam_matrix(tri, lam_g[k * nl : (k + 1) * nl])
        VLV = ca.mtimes(V.T, ca.mtimes(Lk, V))
        VLR = ca.mtimes(V.T, ca.mtimes(Lk, R))
        HCC = HCC - 2.0 * ca.kron(eq_B[k], VLV)
        gradC_L = gradC_L - ca.vec(2.0 * ca.mtimes(VLR, eq_B[k]))
        # the B of equation k is Sigma (k = 0), D (k = 1, constant) or Om_k (block k - 1)
        if k == 0:
            HCB[0] = HCB[0] - 2.0 * ca.mtimes(ca.kron(In, VLR), P)
        elif k >= 2:
            HCB[k - 1] = HCB[k - 1] - 2.0 * ca.mtimes(ca.kron(In, VLR), P)
    HBB = []
    for k in range(n_blocks):
        coef = 0.5 * lam_f * a_sig if k == 0 else -0.5 * lam_f * w_pi[k]
        HBB.append(coef * ca.mtimes(P.T, ca.mtimes(ca.kron(inv[k], inv[k]), P)))

    if Jc is None or pf is None:
        Htt = HCC
        HtB = HCB
    else:
        Htt = ca.mtimes(Jc.T, ca.mtimes(HCC, Jc)) + pf[1](theta, gradC_L)
        HtB = [ca.mtimes(Jc.T, h) for h in HCB]
    rows = [ca.horzcat(Htt, *HtB)]
    for k in range(n_blocks):
        row = [HtB[k].T]
        for j in range(n_blocks):
            row.append(HBB[k] if j == k else ca.MX(nl, nl))
        rows.append(ca.horzcat(*row))
    return ca.vertcat(*rows)
