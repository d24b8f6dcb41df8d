"""DRISE with a Wasserstein or KL state set: Algorithm 1, Steps 1-3, then that set's robust update.

Line numbers are the typeset ones of Algorithm 1 (``papers/NOTES.md``, Section 1.3).

One mechanism for both sets, shared with ISE. After Steps 1-3 (lines 2-10) the post-input prior is
``(x*_k, P*_k)`` and the innovation ``s = y - C x*`` (line 13) is ``s = C e* + v`` with
``e* = x - x*`` and ``E[e* v^T] = -G M R`` (line 8 expanded, see :func:`~drise_opt.filters.ise.input_estimate`).
``s = (I - F M)(y - C x^-)`` lies in ``null(M)`` (``M (I - F M) = 0``, ``F = C G``), of dimension
``l - p``; with ``U`` (l, l-p) an orthonormal basis of ``null(M)`` we work with ``z = U^T s``
(``s = U z`` exactly). The nominal joint covariance of ``(e*, z)`` is, in closed form,

    Sigma_nom = [[P*,        L U],          L = P* C^T - G M R          (the gain numerator of
                 [U^T L^T,   U^T S U]],     S = (I - F M)(C P^- C^T + R)(I - F M)^T   lines 12-15),

positive definite when the ISE posterior is (``U^T S U`` is, by construction). Then

* **Wasserstein** (``state_set=WassersteinSet(rho)``): the least-favourable ``Sigma*`` of the
  Gelbrich ball of radius ``rho`` around ``Sigma_nom`` (:func:`~drise_opt.ambiguity.wasserstein.frank_wolfe`,
  the same solver as :class:`~drise_opt.WassersteinKalmanFilter`) and its Bayes estimator:
  ``x = x* + K*_z z``, ``P = Sigma*_ee - K*_z Sigma*_ze`` (lines 14-15 with the least-favourable
  moments). Its numerical reference is ``SDPRobustFilter(..., joint_set=WassersteinSet(rho))``.
* **KL** (``state_set=KLSet(c)``): the Levy-Nikoukhah least-favourable prior
  ``V* = (P*^{-1} - theta I)^{-1}`` with ``gamma(P*, theta) = c`` (:func:`~drise_opt.filters.kl.kl_prior`)
  replaces ``P*`` in ``Sigma_nom`` (the cross-covariance ``-G M R`` with the noise is kept; the
  joint stays PSD since ``V* >= P*``), then the Bayes estimator of that joint. This is the
  repository's KL filter, which inflates the *prior* (Levy & Nikoukhah's 2013 robust time update);
  it is **not** the one-step saddle point of a KL ball on the joint law of ``(x, y)`` (that has
  ISE's gain with a tilted posterior; ``papers/derivations/wasserstein_kl.md``, K5). Its numerical
  reference is ``SDPRobustFilter(..., prior_set=KLSet(c))``: ``V*`` as the SDP's largest-trace
  member of the KL ball around ``P*``, then the same update.

With ``rho = 0`` / ``c = 0`` the gain ``L U (U^T S U)^{-1} U^T = L S^+`` is ISE's; without ``G``
(``M = 0``, ``U = I``) ``Sigma_nom`` is the joint of ``(x, y)`` and the updates are those of
:func:`~drise_opt.filters.wasserstein_update` and :func:`~drise_opt.filters.kl_update` (the
estimator classes then use those kernels).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._docs import fill_doc
from .._validate import open_unit, positive_int
from ..ambiguity.wasserstein import FW_MAX_ITER, FW_TOL, frank_wolfe, nominal_solution
from ..linalg import RANK_RTOL, mT, mv, symmetrize
from .common import StepMatrices, chol_inv
from .engine import FilterKernel
from .ise import input_estimate, ise_update
from .kl import _kl_no_update, kl_prior
from .result import StepOutput
from .wasserstein import _wasserstein_no_update

__all__ = ["post_input_joint", "wasserstein_drise_update", "kl_drise_update"]


def _null_basis(M: np.ndarray) -> np.ndarray:
    """Orthonormal bases (.., l, l-p) of ``null(M)`` for ``M`` of shape (.., p, l) with rank p."""
    p = M.shape[-2]
    _, _, Vt = np.linalg.svd(M, full_matrices=True)
    return mT(Vt[..., p:, :])


def post_input_joint(x_pred: np.ndarray, P_pred: np.ndarray, y: np.ndarray, m: StepMatrices) -> tuple[Any, ...]:
    """Steps 2-3 and the nominal joint covariance of ``(e*, z)`` (module docstring).

    Returns
    -------
    ie : InputEstimate
        Algorithm 1, lines 4-10.
    U : ndarray, shape (.., l, l-p)
        Orthonormal basis of ``null(M)``, which holds ``s``.
    L_U : ndarray, shape (.., n, l-p)
        ``(P* C^T - G M R) U``, the nominal ``E[e* z^T]``.
    Szz : ndarray, shape (.., l-p, l-p)
        ``U^T S U``, the nominal ``E[z z^T]`` (positive definite).
    s : ndarray, shape (B, l)
        ``y - C x*`` (line 13).
    """
    C, R, G = m.C, m.R, m.G
    assert G is not None  # an unknown-input kernel: the estimator has p >= 1
    ie = input_estimate(x_pred, P_pred, y, C, R, G)  # lines 4-10
    U = _null_basis(ie.M)
    L = ie.P_star @ mT(C) - G @ ie.M @ R  # E[e* s^T] (lines 14-15)
    Pi = np.eye(C.shape[-2]) - C @ G @ ie.M
    S = Pi @ (C @ P_pred @ mT(C) + R) @ mT(Pi)  # line 12, PSD form (see drise_update)
    return ie, U, L @ U, symmetrize(mT(U) @ S @ U), y - mv(C, ie.x_star)


def _joint(Pe: np.ndarray, LU: np.ndarray, Szz: np.ndarray) -> np.ndarray:
    return symmetrize(np.block([[Pe, LU], [mT(LU), Szz]]))


def _finish(
    ie: Any, U: np.ndarray, s: np.ndarray, gain_z: np.ndarray, post: np.ndarray, Szz_lf: np.ndarray
) -> StepOutput:
    """``x = x* + K_z U^T s``, the output fields; ``nu`` whitens ``z`` by the least-favourable ``Sigma*_zz``."""
    z = mv(mT(U), s)
    x = ie.x_star + mv(gain_z, z)
    r = z.shape[-1]
    nu = np.full(s.shape, np.nan)
    nu[:, :r] = mv(chol_inv(Szz_lf, "the least-favourable innovation covariance Sigma*_zz"), z)
    return StepOutput(
        x=x,
        P=symmetrize(post),
        d=ie.d,
        Pd=ie.Pd,
        innovation=s,
        normalized_innovation=nu,
        S_rank=np.full(Szz_lf.shape[0], r),
        S_min_eig=np.linalg.eigvalsh(Szz_lf)[:, 0] if r else np.full(Szz_lf.shape[0], np.nan),
    )


def _at(a: np.ndarray, b: int) -> np.ndarray:
    return a[min(b, a.shape[0] - 1)]


def _param_at(v: Any, b: int) -> float:
    return float(v) if np.ndim(v) == 0 else float(np.ravel(v)[b])


def wasserstein_drise_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    radius: Any,
    tol: float = FW_TOL,
    max_iter: int = FW_MAX_ITER,
    rank_rtol: float = RANK_RTOL,
) -> StepOutput:
    """Algorithm 1, Steps 2-3, then the Wasserstein least-favourable update of ``(e*, z)`` (batched).

    Parameters
    ----------
    x_pred : ndarray, shape (B, n)
    P_pred : ndarray, shape (1 | B, n, n)
        The prediction ``x^-_k``, ``P^{x,-}_k`` (Step 1).
    y : ndarray, shape (B, l)
    m : StepMatrices
        ``C``, ``R`` and ``G`` of the step (``rank(C G) = p``).
    radius : float or ndarray of shape (B,)
        Gelbrich radius ``rho >= 0`` of the ball around the joint of ``(e*, z)``; all zero is
        exactly :func:`~drise_opt.filters.ise_update`.
    tol, max_iter
        Frank-Wolfe options (:func:`~drise_opt.ambiguity.wasserstein.frank_wolfe`).
    rank_rtol
        Used only by the ``rho = 0`` path (ISE's rank decision).

    Returns
    -------
    StepOutput
        ``normalized_innovation`` has ``l - p`` entries (``z`` whitened by ``Sigma*_zz``,
        Cholesky), NaN-padded; ``S_rank = l - p``; ``S_min_eig`` the smallest eigenvalue of
        ``Sigma*_zz``.
    """
    if np.all(np.asarray(radius) == 0.0):
        return ise_update(x_pred, P_pred, y, m, rank_rtol=rank_rtol)
    ie, U, LU, Szz, s = post_input_joint(x_pred, P_pred, y, m)
    n, r = x_pred.shape[-1], Szz.shape[-1]
    Bs = max(ie.P_star.shape[0], U.shape[0], np.size(radius) if np.ndim(radius) else 1)
    gains, post, Szz_lf = np.empty((Bs, n, r)), np.empty((Bs, n, n)), np.empty((Bs, r, r))
    Uf = np.broadcast_to(U, (Bs,) + U.shape[1:])
    if r == 0:  # l = p: s = 0, only the input is estimated; the ball around P* alone (note W5)
        post = _wasserstein_no_update(ie.x_star, ie.P_star, radius=radius)[1]
        return _finish(ie, Uf, s, gains, np.broadcast_to(post, (Bs, n, n)), Szz_lf)
    for b in range(Bs):
        Sn = _joint(_at(ie.P_star, b), _at(LU, b), _at(Szz, b))
        rb = _param_at(radius, b)
        lf = nominal_solution(Sn, n) if rb == 0.0 else frank_wolfe(Sn, n, rb, tol=tol, max_iter=max_iter)
        gains[b], post[b], Szz_lf[b] = lf.gain, lf.posterior, lf.covariance[n:, n:]
    return _finish(ie, Uf, s, gains, post, Szz_lf)


@fill_doc
def kl_drise_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    tolerance: Any,
    rank_rtol: float = RANK_RTOL,
) -> StepOutput:
    """Algorithm 1, Steps 2-3, then the Bayes update of ``(e*, z)`` with the KL-tilted ``V*`` for ``P*`` (batched).

    ``tolerance`` (``c >= 0``, float or (B,)) is the relative entropy of the Levy-Nikoukhah
    tilt of the post-input prior ``P*`` (module docstring: a prior inflation, not the one-step
    posterior saddle point); all zero is exactly :func:`~drise_opt.filters.ise_update`. The output
    fields are as for :func:`wasserstein_drise_update` (with the tilted ``Sigma_zz``).

    Parameters
    ----------
    {update_prior}
    {m_CRG}
    tolerance : float or ndarray of shape (B,)
        Relative-entropy tolerance ``c >= 0`` of the tilt of ``P*``.
    rank_rtol : float
        Relative tolerance of the rank decisions (as for :func:`~drise_opt.filters.ise_update`).
    """
    if np.all(np.asarray(tolerance) == 0.0):
        return ise_update(x_pred, P_pred, y, m, rank_rtol=rank_rtol)
    ie, U, LU, Szz, s = post_input_joint(x_pred, P_pred, y, m)
    _, V = kl_prior(ie.P_star, tolerance)  # V* >= P*; (Bp, n, n)
    dV = V - ie.P_star
    # the joint of (e*, z) with Cov(e*) = V*: E[e* z^T] = L U + (V* - P*) C^T U, E[z z^T] = Szz + U^T C (V* - P*) C^T U
    CU = mT(m.C) @ U
    LU_v = LU + dV @ CU
    Szz_v = symmetrize(Szz + mT(CU) @ dV @ CU)
    if Szz_v.shape[-1] == 0:  # l = p: s = 0 carries nothing beyond the input estimate
        Bs = max(V.shape[0], U.shape[0])
        return _finish(
            ie,
            np.broadcast_to(U, (Bs,) + U.shape[1:]),
            s,
            np.zeros((Bs, V.shape[-1], 0)),
            np.broadcast_to(V, (Bs,) + V.shape[1:]),
            np.zeros((Bs, 0, 0)),
        )
    Lc = np.linalg.cholesky(Szz_v)
    W = np.linalg.solve(Lc, mT(LU_v))  # Lc^{-1} E[z e*^T]
    gain_z = mT(np.linalg.solve(mT(Lc), W))
    post = V - mT(W) @ W
    Bs = max(post.shape[0], U.shape[0])
    return _finish(
        ie, np.broadcast_to(U, (Bs,) + U.shape[1:]), s, gain_z, post, np.broadcast_to(Szz_v, (Bs,) + Szz_v.shape[1:])
    )


def _drise_wasserstein_no_update(
    x_pred: np.ndarray, P_pred: np.ndarray, *, radius: Any, **_: Any
) -> tuple[np.ndarray, np.ndarray]:
    """No usable row: ``x^-`` and the largest-trace member of the Gelbrich ball around ``P^-``."""
    return _wasserstein_no_update(x_pred, P_pred, radius=radius)


def _drise_kl_no_update(
    x_pred: np.ndarray, P_pred: np.ndarray, *, tolerance: Any, **_: Any
) -> tuple[np.ndarray, np.ndarray]:
    """No usable row: ``x^-`` and the KL-tilted ``P^-``."""
    return _kl_no_update(x_pred, P_pred, tolerance=tolerance)


WASSERSTEIN_DRISE_KERNEL = FilterKernel(wasserstein_drise_update, _drise_wasserstein_no_update, uses_input=True)
KL_DRISE_KERNEL = FilterKernel(kl_drise_update, _drise_kl_no_update, uses_input=True)


def check_fw_options(tol: Any, max_iter: Any) -> None:
    """``tol`` in (0, 1) and ``max_iter`` a positive integer (the Frank-Wolfe options)."""
    open_unit("tol", tol)
    positive_int("max_iter", max_iter)
