"""The compiled path: a whole filter run as one CasADi function (``mapaccum`` over time, ``map``
over trials), optionally JIT-compiled to C.

The step is the numpy update of :mod:`drise_opt.filters` written once more as an SX expression
(:mod:`drise_opt.filters.sx_linalg` supplies Cholesky factors and a Jacobi eigendecomposition, so
every whitening is covered); the numpy kernels stay the readable reference and the tests check
that both agree (1e-10). What the compiled path covers:

* KF, ISE, DRE and DRISE (both forms, every whitening, ``clip_input``) on an
  :class:`~drise_opt.LTVSystem`, with per-trial ``x0``, ``P0``, ``theta2x``, ``theta2v``, ``K``,
  ``i_min``;
* records without missing rows (a NaN in ``Y``: the numpy path handles it);
* not the Wasserstein and KL filters (their least-favourable covariances are iterative solves)
  and not the extended filters (their closed loops are stepped).

Numerical failures cannot raise inside a compiled function: a step whose innovation matrix is
indefinite, or not positive definite where Cholesky whitening needs it, or whose estimate is
not finite, marks the trial, and the estimator re-runs the marked trials on the numpy path, which
reports them exactly as it always does. ``S_min_eig`` and ``S_rank`` come from the Jacobi
eigenvalues (so they agree with numpy's to rounding).

Because a compiled run is one CasADi expression of the parameters, it is differentiable:
:func:`run_function` returns it as a function of ``(x0, P0, Y, U, theta2x, theta2v, K, i_min)``
that :func:`drise_opt.filters.gradient.loss_gradient` differentiates with CasADi's AD.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ..errors import NumericalError
from ..linalg import NEG_RTOL
from . import sx_linalg as sl
from .ise import GAIN_RCOND

__all__ = ["CompiledSpec", "step_function", "run_function", "run_compiled", "OUTPUTS"]

#: Outputs of the compiled step, in order (``bad`` marks a step the numpy path must redo).
OUTPUTS = ("x", "P", "d", "Pd", "innovation", "normalized_innovation", "n_clipped", "S_rank", "S_min_eig", "bad")


@dataclass(frozen=True)
class CompiledSpec:
    """Everything that fixes the structure of the compiled step (the cache key)."""

    kind: str  #: "KF", "ISE", "DRE" or "DRISE"
    n: int
    l: int
    m: int
    p: int
    whitening: str = "symmetric"
    form: str = "paper"
    clip_input: bool = False
    rank_rtol: float = 1e-9


def _psd(S: ca.SX, rank_rtol: float, ref_diag: ca.SX, vectors: bool = True) -> dict[str, Any]:
    """The PSD factor of :func:`drise_opt.linalg.psd_factor` with ``ref_diag`` in SX (Jacobi
    eigenvalues): the rank decided on ``D^{-1/2} S D^{-1/2}`` (``D = diag(ref_diag)``), the kept
    eigenvalues the largest positive ones of ``S``. Without ``vectors`` only ``rank``, ``min_eig``
    and ``min_eig_unit``."""
    l = S.shape[0]
    Ss = sl.symmetrize(S)
    d = ca.fabs(ref_diag)
    dmax = ca.mmax(d) if l else ca.SX(0)
    floor = ca.if_else(dmax > 0, np.finfo(float).eps * dmax, 1.0)
    sq = ca.sqrt(ca.fmax(d, floor))
    Sn = Ss / (sq @ sq.T)
    lam_n, _ = sl.eigh(Sn, vectors=False)
    r = sum((lv > rank_rtol * l for lv in lam_n[1:]), lam_n[0] > rank_rtol * l) if l else ca.SX(0)
    lam, U = sl.eigh(Ss, vectors=vectors)
    keep = [ca.logic_and(i >= l - r, lv > 0) for i, lv in enumerate(lam)]
    rank = sum(keep[1:], keep[0]) if keep else ca.SX(0)
    base = dict(rank=rank, min_eig=lam[0] if l else ca.SX(np.inf), min_eig_unit=lam_n[0] if l else ca.SX(np.inf))
    if not vectors:
        return base
    assert U is not None  # eigh returns the vectors when asked for them
    safe = [ca.if_else(k, lv, 1.0) for k, lv in zip(keep, lam, strict=True)]
    inv = ca.vertcat(*[ca.if_else(k, 1.0 / sv, 0.0) for k, sv in zip(keep, safe, strict=True)])
    inv_sqrt = ca.vertcat(*[ca.if_else(k, 1.0 / ca.sqrt(sv), 0.0) for k, sv in zip(keep, safe, strict=True)])
    return dict(
        base,
        U=U,
        pinv=(U @ ca.diag(inv)) @ U.T,
        pinv_sqrt=(U @ ca.diag(inv_sqrt)) @ U.T,
        whitener=ca.diag(inv_sqrt) @ U.T,
    )


def _first_rows_of_range(v: ca.SX, rank: ca.SX, l: int) -> ca.SX:
    """SX version of :func:`drise_opt.linalg.first_rows_of_range` (range coordinates first, NaN after)."""
    out = []
    for j in range(l):
        val = ca.SX(0)
        for i in range(l):
            val = val + ca.if_else(i == l - rank + j, v[i], 0.0)
        out.append(ca.if_else(j < rank, val, np.nan))
    return ca.vertcat(*out)


def _huber(mu: ca.SX, K: ca.SX) -> tuple[ca.SX, ca.SX]:
    z = ca.fmin(ca.fmax(mu, -K), K)
    n = ca.sum1(ca.fabs(mu) > K) if mu.shape[0] else ca.SX(0)
    return z, n


def _robust(
    L: ca.SX, S: ca.SX, s: ca.SX, K: ca.SX, whitening: str, ref_diag: ca.SX, rank_rtol: float, l: int
) -> dict[str, Any]:
    """Algorithm 1, lines 14-15 (:func:`drise_opt.filters.robust.robust_correction`) in SX."""
    f = _psd(S, rank_rtol, ref_diag, vectors=whitening != "cholesky")
    bad = f["min_eig_unit"] < -NEG_RTOL * l
    if whitening == "symmetric":
        W = f["pinv_sqrt"]
        mu = W @ s
        z, nc = _huber(mu, K)
        dx = (L @ W) @ z
    elif whitening == "range":
        W = f["whitener"]
        z, nc = _huber(W @ s, K)
        dx = (L @ W.T) @ z
        mu = _first_rows_of_range(W @ s, f["rank"], l)
    else:  # cholesky: S must be positive definite; S^{-1} = Lc Lc^T from the Cholesky factor of S
        bad = ca.logic_or(bad, f["rank"] < l)
        Lc = _inverse_cholesky(S)
        mu = Lc.T @ s
        z, nc = _huber(mu, K)
        LLc = L @ Lc
        dx = LLc @ z
        return dict(dx=dx, LSpLt=LLc @ LLc.T, mu=mu, n_clipped=nc, rank=f["rank"], min_eig=f["min_eig"], bad=bad)
    return dict(dx=dx, LSpLt=L @ f["pinv"] @ L.T, mu=mu, n_clipped=nc, rank=f["rank"], min_eig=f["min_eig"], bad=bad)


def _inverse_cholesky(S: ca.SX) -> ca.SX:
    """:func:`drise_opt.linalg.inverse_cholesky` in SX: ``J L^{-T} J`` with ``J S J = L L^T``."""
    rev = list(range(S.shape[0] - 1, -1, -1))
    Sr = sl.symmetrize(S)[rev, rev]
    LiT = sl.tril_inv(sl.chol(Sr)).T
    return LiT[rev, rev]


def _input_estimate(xp: ca.SX, Pp: ca.SX, y: ca.SX, C: ca.SX, R: ca.SX, G: ca.SX, n: int) -> tuple[ca.SX, ...]:
    """Algorithm 1, Steps 2-3 (:func:`drise_opt.filters.ise.input_estimate`) in SX; the gain by QR of
    the whitened ``C G`` (:func:`drise_opt.filters.ise.input_gain`). The last output marks a step
    whose whitened ``C G`` is numerically rank deficient (the numpy path raises there)."""
    F = C @ G
    S_hat = C @ Pp @ C.T + R
    Li = sl.tril_inv(sl.chol(S_hat))
    LiF = Li @ F
    Qf, T = sl.thin_qr(LiF)
    p = F.shape[1]
    bad = ca.SX(0)
    for j in range(p):
        col = ca.norm_2(LiF[:, j])
        bad = ca.logic_or(bad, ca.logic_not(T[j, j] > GAIN_RCOND * ca.if_else(col > 0, col, 1.0)))
    Ti = sl.tril_inv(T.T).T
    M = Ti @ Qf.T @ Li
    Pd = sl.symmetrize(Ti @ Ti.T)
    d = M @ (y - C @ xp)
    GM = G @ M
    x_star = xp + G @ d
    I_GMC = ca.SX.eye(n) - GM @ C
    P_star = sl.symmetrize(I_GMC @ Pp @ I_GMC.T + GM @ R @ GM.T)
    return M, d, Pd, x_star, P_star, bad


def _update(
    spec: CompiledSpec,
    xp: ca.SX,
    Pp: ca.SX,
    y: ca.SX,
    C: ca.SX,
    R: ca.SX,
    G: ca.SX,
    tx: ca.SX,
    tv: ca.SX,
    K: ca.SX,
    i_min: ca.SX,
) -> dict[str, Any]:
    """The measurement update of ``spec.kind`` in SX; returns the fields of a StepOutput and ``bad``."""
    n, l = spec.n, spec.l
    nan_d = ca.SX(spec.p if spec.kind in ("ISE", "DRISE") else 0, 1)
    if spec.kind == "KF":
        s = y - C @ xp
        PCt = Pp @ C.T
        Li = sl.tril_inv(sl.chol(C @ PCt + R))
        PCtLi = PCt @ Li.T
        nu = Li @ s
        return dict(
            x=xp + PCtLi @ nu,
            P=sl.symmetrize(Pp - PCtLi @ PCtLi.T),
            d=nan_d,
            Pd=ca.SX(0, 0),
            innovation=s,
            normalized_innovation=nu,
            n_clipped=ca.SX(0),
            S_rank=ca.SX(l),
            S_min_eig=ca.SX(np.nan),
            bad=ca.SX(0),
        )
    if spec.kind == "ISE":
        M, d, Pd, x_star, P_star, bad_gain = _input_estimate(xp, Pp, y, C, R, G, n)
        GMR = G @ M @ R
        Lg = P_star @ C.T - GMR
        Pi = ca.SX.eye(l) - C @ G @ M
        S_hat = C @ Pp @ C.T + R
        f = _psd(Pi @ S_hat @ Pi.T, spec.rank_rtol, ca.diag(S_hat))
        Kg = Lg @ f["pinv"]
        s = y - C @ x_star
        I_KC = ca.SX.eye(n) - Kg @ C
        cross = I_KC @ GMR @ Kg.T
        P = I_KC @ P_star @ I_KC.T + Kg @ R @ Kg.T + cross + cross.T
        nu = _first_rows_of_range(f["whitener"] @ s, f["rank"], l)
        return dict(
            x=x_star + Kg @ s,
            P=sl.symmetrize(P),
            d=d,
            Pd=Pd,
            innovation=s,
            normalized_innovation=nu,
            n_clipped=ca.SX(0),
            S_rank=f["rank"],
            S_min_eig=f["min_eig"],
            bad=bad_gain,
        )
    if spec.kind == "DRE":
        Sx, Sv = tx * Pp, tv * R
        L = Sx @ C.T
        CSxCt = C @ L
        s = y - C @ xp
        rc = _robust(L, CSxCt + Sv, s, K, spec.whitening, ca.diag(CSxCt + Sv), spec.rank_rtol, l)
        return dict(
            x=xp + rc["dx"],
            P=sl.symmetrize(Sx - i_min * rc["LSpLt"]),
            d=nan_d,
            Pd=ca.SX(0, 0),
            innovation=s,
            normalized_innovation=rc["mu"],
            n_clipped=rc["n_clipped"],
            S_rank=rc["rank"],
            S_min_eig=rc["min_eig"],
            bad=rc["bad"],
        )
    # DRISE (Algorithm 1, Steps 2-4)
    if spec.form == "consistent":
        P_nom, R_nom, tx_, tv_ = tx * Pp, tv * R, ca.SX(1.0), ca.SX(1.0)
    else:
        P_nom, R_nom, tx_, tv_ = Pp, R, tx, tv
    n_clip_input = ca.SX(0)
    if spec.clip_input:
        Lc = sl.chol(C @ P_nom @ C.T + R_nom)
        z, n_clip_input = _huber(sl.tril_inv(Lc) @ (y - C @ xp), K)
        y = C @ xp + Lc @ z
    M, d, Pd, x_star, P_star, bad_gain = _input_estimate(xp, P_nom, y, C, R_nom, G, n)
    Sx, Sv = tx_ * P_star, tv_ * R_nom
    L = Sx @ C.T - G @ (M @ Sv)
    FM = C @ G @ M
    Pi = ca.SX.eye(l) - FM
    CPC = C @ P_nom @ C.T
    S = tx_ * (Pi @ CPC @ Pi.T) + tv_ * (Pi @ R_nom @ Pi.T) + (tx_ - tv_) * (FM @ R_nom @ FM.T)
    s = y - C @ x_star
    rc = _robust(L, S, s, K, spec.whitening, ca.diag(tx_ * CPC + tv_ * R_nom), spec.rank_rtol, l)
    return dict(
        x=x_star + rc["dx"],
        P=sl.symmetrize(Sx - i_min * rc["LSpLt"]),
        d=d,
        Pd=Pd,
        innovation=s,
        normalized_innovation=rc["mu"],
        n_clipped=rc["n_clipped"] + n_clip_input,
        S_rank=rc["rank"],
        S_min_eig=rc["min_eig"],
        bad=ca.logic_or(rc["bad"], bad_gain),
    )


@lru_cache(maxsize=32)
def step_function(spec: CompiledSpec) -> ca.Function:
    """One filter step ``(x, P, y, u, A, B, G, Q, C, R, theta) -> outputs`` as an SX Function.

    ``P`` travels as its column-major vector (n*n); ``theta = [theta2x, theta2v, K, i_min]``.
    The outputs are :data:`OUTPUTS` (matrices as column-major vectors).
    """
    n, l, m, p = spec.n, spec.l, spec.m, spec.p
    x = ca.SX.sym("x", n)
    Pv = ca.SX.sym("P", n * n)
    y = ca.SX.sym("y", l)
    u = ca.SX.sym("u", m)
    A = ca.SX.sym("A", n, n)
    Bm = ca.SX.sym("B", n, m)
    G = ca.SX.sym("G", n, p)
    Q = ca.SX.sym("Q", n, n)
    C = ca.SX.sym("C", l, n)
    R = ca.SX.sym("R", l, l)
    th = ca.SX.sym("theta", 4)
    P = ca.reshape(Pv, n, n)
    xp = A @ x + (Bm @ u if m else 0)  # Algorithm 1, lines 2-3
    Pp = sl.symmetrize(A @ P @ A.T + Q)
    o = _update(spec, xp, Pp, y, C, R, G, th[0], th[1], th[2], th[3])
    finite = ca.logic_and(ca.sum1(_isnan(o["x"])) == 0, ca.sum1(_isnan(ca.vec(o["P"]))) == 0)
    bad = ca.logic_or(o["bad"], ca.logic_not(finite))
    outs = [
        ca.densify(ca.SX(v))
        for v in (
            o["x"],
            ca.vec(o["P"]),
            o["d"],
            ca.vec(o["Pd"]),
            o["innovation"],
            o["normalized_innovation"],
            o["n_clipped"],
            o["S_rank"],
            o["S_min_eig"],
            bad,
        )
    ]
    return ca.Function(
        f"{spec.kind.lower()}_step",
        [x, Pv, y, u, A, Bm, G, Q, C, R, th],
        outs,
        ["x_in", "P_in", "y", "u", "A", "B", "G", "Q", "C", "R", "theta"],
        list(OUTPUTS),
    )


def _isnan(v: ca.SX) -> ca.SX:
    """1 where an entry is NaN or +-inf (``v - v`` is NaN exactly then), else 0."""
    return ca.logic_not((v - v) == 0)


@lru_cache(maxsize=32)
def run_function(spec: CompiledSpec, N: int) -> ca.Function:
    """A whole run of N steps for one trial (``mapaccum`` of :func:`step_function`).

    Inputs ``(x0, P0, Y, U, A, B, G, Q, C, R, theta)`` with ``Y`` of shape (l, N) and the
    per-step matrices as their column-major vectors, one column per step (a single column is used
    for every step); outputs as :func:`step_function`, one column per step.
    """
    flat = _flat_step(spec, step_function(spec))
    return flat.mapaccum(f"{spec.kind.lower()}_run", N, 2, {})  # x and P are carried over time


def _flat_step(spec: CompiledSpec, f: ca.Function) -> ca.Function:
    """The step with the matrices as vectors (what ``mapaccum`` maps over time)."""
    n, l, m, p = spec.n, spec.l, spec.m, spec.p
    syms = [
        ca.SX.sym(nm, k)
        for nm, k in (
            ("x", n),
            ("P", n * n),
            ("y", l),
            ("u", m),
            ("A", n * n),
            ("B", n * m),
            ("G", n * p),
            ("Q", n * n),
            ("C", l * n),
            ("R", l * l),
            ("theta", 4),
        )
    ]
    x, Pv, y, u, A, Bm, G, Q, C, R, th = syms
    outs = f(
        x,
        Pv,
        y,
        u,
        ca.reshape(A, n, n),
        ca.reshape(Bm, n, m),
        ca.reshape(G, n, p),
        ca.reshape(Q, n, n),
        ca.reshape(C, l, n),
        ca.reshape(R, l, l),
        th,
    )
    return ca.Function(f"{spec.kind.lower()}_flat", syms, list(outs))


def matrix_rows(stack: np.ndarray | None, shape: tuple[int, int], N: int) -> np.ndarray:
    """Per-step matrices (N, a, b) -> (N, a*b) column-major vectors; one row when constant."""
    size = shape[0] * shape[1]
    if stack is None or size == 0 or stack.shape[0] == 0:
        return np.zeros((1, size))
    if stack.strides[0] == 0 or N == 1:  # a broadcast constant
        return np.reshape(np.swapaxes(stack[:1], -1, -2), (1, size))
    return np.reshape(np.swapaxes(stack, -1, -2), (stack.shape[0], size))


def horizon_rows(H: Any, n: int, l: int, m: int, p: int, N: int) -> list[np.ndarray]:
    """:func:`matrix_rows` of ``A, B, G, Q, C, R`` of a system horizon ``H``, the compiled step's order.

    Parameters
    ----------
    H : Horizon
        Per-step matrices (:meth:`drise_opt.LTVSystem.horizon`).
    n, l, m, p : int
        State, output, control and unknown-input dimensions (``B``, ``G`` are skipped when 0).
    N : int
        Number of steps.
    """
    return [
        matrix_rows(H.A, (n, n), N),
        matrix_rows(H.B if m else None, (n, m), N),
        matrix_rows(H.G if p else None, (n, p), N),
        matrix_rows(H.Q, (n, n), N),
        matrix_rows(H.C, (l, n), N),
        matrix_rows(H.R, (l, l), N),
    ]


_SIZES = {
    "x": "n",
    "P": "nn",
    "d": "p",
    "Pd": "pp",
    "innovation": "l",
    "normalized_innovation": "l",
    "n_clipped": "",
    "S_rank": "",
    "S_min_eig": "",
    "bad": "",
}


def run_compiled(
    spec: CompiledSpec,
    H: Any,
    x0: np.ndarray,
    P0: np.ndarray,
    Y: np.ndarray,
    U: np.ndarray | None,
    theta: np.ndarray,
    *,
    native: bool,
    keep: Sequence[str],
) -> dict[str, np.ndarray]:
    """Evaluate a batch on the compiled path.

    ``x0`` (B, n), ``P0`` (1|B, n, n), ``Y`` (B, N, l) without NaN, ``U`` (B, N, m) or None,
    ``theta`` (1|B, 4) = ``[theta2x, theta2v, K, i_min]``; ``native`` runs the C loop of
    :mod:`drise_opt.filters.native`, otherwise CasADi evaluates the ``mapaccum``/``map``
    function. Returns the kept fields with the shapes of an EstimationResult and ``bad`` (B, N):
    the steps the numpy path must redo.
    """
    B, N, l = Y.shape
    n, m, p = spec.n, spec.m, spec.p
    mats = horizon_rows(H, n, l, m, p, N)
    P0r = np.reshape(np.swapaxes(P0, -1, -2), (P0.shape[0], n * n))
    wanted = [name in keep or name == "bad" for name in OUTPUTS]
    raw = None
    if native:
        from .native import native_step

        try:
            lib = native_step(repr(spec), step_function(spec))
        except (NumericalError, OSError) as err:  # no usable compiler or cache: CasADi evaluates it
            warnings.warn(
                f"the native filter path is unavailable ({err}); using CasADi's evaluation",
                RuntimeWarning,
                stacklevel=3,
            )
        else:
            raw = lib.run(x0, P0r, Y, U if m else None, mats, theta, wanted)
    if raw is None:
        F = run_function(spec, N)
        if B > 1:
            F = F.map(B)
        Ucols = np.zeros((m, 1)) if U is None or not m else np.reshape(U, (B * N, m)).T
        # per-trial parameters as one column per (trial, step): a (4, B) argument would be read by
        # CasADi as a horizontally repeated per-step input, not split over the trials
        th = theta.T if theta.shape[0] == 1 else np.repeat(theta, N, axis=0).T
        res = F(x0.T, P0r.T, np.reshape(Y, (B * N, l)).T, Ucols, *(M.T for M in mats), th)
        raw = [np.asarray(v).T.reshape(B, N, -1) if w else None for v, w in zip(res, wanted, strict=True)]
    out: dict[str, np.ndarray] = {}
    for name, a in zip(OUTPUTS, raw, strict=True):
        if a is None:
            continue
        kind = _SIZES[name]
        if kind in ("nn", "pp"):
            k = n if kind == "nn" else p
            a = np.swapaxes(a.reshape(B, N, k, k), -1, -2)
        elif kind == "":
            a = a.reshape(B, N)
        if name in ("n_clipped", "S_rank"):
            a = np.rint(a).astype(int)
        elif name == "bad":
            a = a > 0.5
        out[name] = a
    return out
