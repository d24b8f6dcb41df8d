"""The Kalman filter update (the paper's "KF" baseline)."""

from __future__ import annotations

import numpy as np

from .._docs import fill_doc
from ..linalg import mT, mv, symmetrize
from .common import StepMatrices, chol_inv
from .result import StepOutput

__all__ = ["kf_update"]


@fill_doc
def kf_update(x_pred: np.ndarray, P_pred: np.ndarray, y: np.ndarray, m: StepMatrices) -> StepOutput:
    """Kalman measurement update (batched; see :mod:`drise_opt.filters.common` for the contract).

    ``S = C P^- C^T + R``, ``K = P^- C^T S^{-1}``, ``x = x^- + K s``, ``P = P^- - K S K^T``. The
    normalised innovation is ``L_S^{-1} s`` with ``S = L_S L_S^T`` (Cholesky). ``S_min_eig`` is not
    computed (NaN): S is positive definite because R is.

    Parameters
    ----------
    {update_prior}
    {m_CR}
    """
    C, R = m.C, m.R
    s = y - mv(C, x_pred)
    PCt = P_pred @ mT(C)
    S = C @ PCt + R
    Li = chol_inv(S, "the innovation covariance C P^- C^T + R")  # S^{-1} = Li^T Li
    PCtLi = PCt @ mT(Li)
    nu = mv(Li, s)
    x = x_pred + mv(PCtLi, nu)  # K s with K = P^- C^T S^{-1}
    P = symmetrize(P_pred - PCtLi @ mT(PCtLi))  # P^- - K S K^T
    return StepOutput(x=x, P=P, innovation=s, normalized_innovation=nu, S_rank=np.full(S.shape[0], S.shape[-1]))
