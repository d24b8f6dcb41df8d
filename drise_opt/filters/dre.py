"""Distributionally robust estimator (DRE) of Wang & Ye (2022), the paper's "DRE" baseline.

Kalman prediction, then the robust update (the paper's Section 4 without unknown input; Wang &
Ye's recursive filter): ``Sigma_x = theta2^x P^-``, ``Sigma_v = theta2^v R``,
``S = C Sigma_x C^T + Sigma_v``, ``x = x^- + Sigma_x C^T S^{-1/2} psi(S^{-1/2} s)``,
``P = Sigma_x - Sigma_x C^T S^{-1} C Sigma_x i_min``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._docs import fill_doc
from ..linalg import RANK_RTOL, mT, mv, symmetrize
from .common import StepMatrices, col
from .result import StepOutput
from .robust import robust_correction

__all__ = ["dre_update"]


@fill_doc
def dre_update(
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
    rank_rtol: float = RANK_RTOL,
) -> StepOutput:
    """DRE measurement update (Algorithm 1, Step 4 without the unknown-input terms), batched.

    ``theta2x, theta2v, K, i_min`` are floats or per-trial arrays of shape (B,).

    Parameters
    ----------
    {update_prior}
    {m_CR}
    {dre_radii}
    rank_rtol : float
        Relative tolerance of the rank decision on ``S_k``.
    """
    C, R = m.C, m.R
    Sx = col(theta2x) * P_pred  # line 11
    Sv = col(theta2v) * R
    L = Sx @ mT(C)
    CSxCt = C @ L
    S = CSxCt + Sv  # line 12 with G = 0
    s = y - mv(C, x_pred)  # line 13
    scale = np.trace(CSxCt, axis1=-2, axis2=-1) + np.trace(Sv, axis1=-2, axis2=-1)
    rc = robust_correction(L, S, s, K, whitening, scale=scale, rank_rtol=rank_rtol)
    x = x_pred + rc.dx  # line 14
    P = symmetrize(Sx - col(i_min) * rc.L_Sp_Lt)  # line 15
    return StepOutput(
        x=x,
        P=P,
        innovation=s,
        normalized_innovation=rc.mu,
        n_clipped=rc.n_clipped,
        S_rank=rc.rank,
        S_min_eig=rc.min_eig,
    )
