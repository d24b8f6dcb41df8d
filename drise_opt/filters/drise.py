"""Distributionally robust input and state estimation (DRISE), the paper's Algorithm 1.

Line numbers are Algorithm 1's typeset ones (``papers/NOTES.md``, section 1.3).

``form="paper"`` is Algorithm 1 exactly, with line 12's ``S_k`` ending in ``+ Sigma^v_k`` (the
running text's ``+ Sigma^x_k`` is a typo). Writing ``F = C G``, the innovation after input
estimation is ``s = (I - F M)(y - C x^-)`` and

    S_k = theta2^x W + theta2^v Z + (theta2^x - theta2^v) F M R M^T F^T,

with ``W, Z`` PSD and projected by ``I - F M`` (rank ``l - p``). Hence ``S_k`` is singular
(rank ``l - p``) when ``theta2^x = theta2^v``, positive definite when ``theta2^x > theta2^v``, and
indefinite when ``theta2^x < theta2^v``: then Step 4 is undefined and
:class:`~drise_opt.errors.IndefiniteInnovationError` is raised.

``form="consistent"`` inflates ``P^-`` by ``theta2^x`` and ``R`` by ``theta2^v`` *before* input
estimation (Steps 2-3 run on the inflated nominal model) and then applies Step 4 with
``Sigma^x = P*`` and ``Sigma^v = theta2^v R``; ``S_k`` is then the innovation covariance of the
inflated model, PSD for every theta.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._docs import fill_doc
from ..linalg import RANK_RTOL, mT, mv, symmetrize
from .common import StepMatrices, chol, col
from .ise import input_estimate
from .result import StepOutput
from .robust import huber_clip, robust_correction

__all__ = ["FORMS", "drise_update"]

FORMS = ("paper", "consistent")


@fill_doc
def drise_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    theta2x: Any = 1.0,
    theta2v: Any = 1.0,
    K: Any = np.inf,
    i_min: Any = 1.0,
    whitening: str = "symmetric",
    form: str = "paper",
    rank_rtol: float = RANK_RTOL,
    clip_input: bool = False,
) -> StepOutput:
    """Algorithm 1, Steps 2-4, from the prediction ``(x^-_k, P^{x,-}_k)`` (batched).

    ``theta2x, theta2v, K, i_min`` are floats or per-trial arrays of shape (B,).

    ``clip_input=True`` is an extension, not in the paper: Step 2 uses the clipped innovation
    ``S_hat^{1/2} psi(S_hat^{-1/2} (y - C x^-))`` (``S_hat = C P^- C^T + R``, Cholesky factors)
    instead of the raw one, so that outliers along ``F = C G`` do not pass into ``d_hat`` and
    ``x*``; Step 4 then works on that innovation. With ``K = inf`` it is Algorithm 1.

    Parameters
    ----------
    {update_prior}
    {m_CRG}
    {dre_radii}
    rank_rtol : float
        Relative tolerance of the rank decision on ``S_k``.
    form : {"paper", "consistent"}
        Algorithm 1 exactly, or the inflation of ``P^-`` and ``R`` before line 4 (module docstring).
    clip_input : bool
        Also clip the innovation of Step 2 (the extension above).
    """
    C, R, G = m.C, m.R, m.G
    tx_c, tv_c = col(theta2x), col(theta2v)
    if form == "consistent":
        P_nom, R_nom, tx, tv = tx_c * P_pred, tv_c * R, 1.0, 1.0
    else:
        P_nom, R_nom, tx, tv = P_pred, R, tx_c, tv_c
    n_clip_input: Any = 0
    if clip_input and np.any(np.isfinite(K)):
        Lc = chol(C @ P_nom @ mT(C) + R_nom, "C P^- C^T + R (the whitening of clip_input=True)")
        r = y - mv(C, x_pred)
        z, n_clip_input = huber_clip(mv(np.linalg.inv(Lc), r), K)
        y = mv(C, x_pred) + mv(Lc, z)
    assert G is not None  # an unknown-input kernel: the estimator has p >= 1
    ie = input_estimate(x_pred, P_nom, y, C, R_nom, G)  # lines 4-10
    Sx = tx * ie.P_star  # line 11
    Sv = tv * R_nom
    L = Sx @ mT(C) - G @ (ie.M @ Sv)  # Sigma^x C^T - G M Sigma^v (lines 14-15)
    # Line 12, S = C Sx C^T - C G M Sv - Sv M^T G^T C^T + Sv, evaluated in the algebraically equal
    # form  tx W + tv Z + (tx - tv) F M R M^T F^T  (module docstring): the literal sum cancels to
    # rank l - p and its round-off would otherwise decide the rank.
    FM = C @ G @ ie.M
    Pi = np.eye(FM.shape[-1]) - FM  # I - F M, a projector of rank l - p
    CPC = C @ P_nom @ mT(C)
    S = tx * (Pi @ CPC @ mT(Pi)) + tv * (Pi @ R_nom @ mT(Pi))
    if np.any(np.asarray(tx) != np.asarray(tv)):
        S = S + (tx - tv) * (FM @ R_nom @ mT(FM))
    s = y - mv(C, ie.x_star)  # line 13
    scale = np.trace(tx * CPC, axis1=-2, axis2=-1) + np.trace(tv * R_nom, axis1=-2, axis2=-1)

    def hint(i: int) -> str:
        t2x, t2v = _at(theta2x, i), _at(theta2v, i)
        return f"; with form={form!r}, theta2^x = {t2x:g} and theta2^v = {t2v:g} " + (
            "S_k is indefinite whenever theta2^x < theta2^v: use form='consistent' (or theta2^x >= theta2^v)"
            if form == "paper"
            else "this indicates numerical trouble (S_k should be PSD in the consistent form)"
        )

    ref = np.diagonal(tx * CPC + tv * R_nom, axis1=-2, axis2=-1)  # the diagonal of S's ingredients
    rc = robust_correction(L, S, s, K, whitening, scale=scale, rank_rtol=rank_rtol, indefinite_hint=hint, ref_diag=ref)
    x = ie.x_star + rc.dx  # line 14
    P = symmetrize(Sx - col(i_min) * rc.L_Sp_Lt)  # line 15
    return StepOutput(
        x=x,
        P=P,
        d=ie.d,
        Pd=ie.Pd,
        innovation=s,
        normalized_innovation=rc.mu,
        n_clipped=rc.n_clipped + n_clip_input,
        S_rank=rc.rank,
        S_min_eig=rc.min_eig,
    )


def _at(v: Any, i: int) -> float:
    return float(v) if np.ndim(v) == 0 else float(np.ravel(v)[min(i, np.size(v) - 1)])
