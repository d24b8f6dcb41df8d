"""Input and state estimation (ISE): Gillijns & De Moor (2007) / Yong, Zhu & Frazzoli (2016).

Line numbers are Algorithm 1's typeset ones (``papers/NOTES.md``, section 1.3).

Algorithm 1, Steps 1-3 (prediction, unknown-input estimation, time update), then the unbiased
minimum-variance measurement update with gain ``K = (P* C^T - G M R) S^+`` where
``S = C P* C^T - C G M R - R M^T G^T C^T + R`` (the paper's ``R~*_k``), which is singular with rank
``l - p``; the pseudo-inverse uses the documented rank tolerance (``drise_opt.linalg.RANK_RTOL``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._docs import fill_doc
from ..errors import NumericalError
from ..linalg import RANK_RTOL, first_rows_of_range, full_column_rank, mT, mv, psd_factor, symmetrize
from .common import StepMatrices, chol_inv
from .result import StepOutput

__all__ = ["InputEstimate", "input_estimate", "input_gain", "ise_update", "full_column_rank", "GAIN_RCOND"]

#: The input-estimation gain is refused (:class:`~drise_opt.errors.NumericalError`) when the whitened
#: ``R~^{1/2} C G``, columns scaled to unit length, is this close to rank loss (its QR factor's
#: smallest diagonal entry, relative): ``M`` would then have fewer than about three correct digits.
GAIN_RCOND: float = 1e-13


class InputEstimate(NamedTuple):
    """Output of Steps 2-3 of Algorithm 1 (batched: leading axis B, or 1 when shared)."""

    M: np.ndarray  #: (.., p, l) input-estimation gain M_k (line 5)
    d: np.ndarray  #: (B, p) d_hat_{k-1} (line 6)
    Pd: np.ndarray  #: (.., p, p) P^d_{k-1} (line 7)
    x_star: np.ndarray  #: (B, n) x*_k (line 9)
    P_star: np.ndarray  #: (.., n, n) P^{x*}_k (line 10)


def input_estimate(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    G: np.ndarray,
) -> InputEstimate:
    """Unknown-input estimation and time update (Algorithm 1, Steps 2-3, lines 4-10).

    ``R~ = (C P^- C^T + R)^{-1}`` (line 4), ``M = (F^T R~ F)^{-1} F^T R~`` with ``F = C G``
    (line 5, by QR: :func:`input_gain`), ``d = M (y - C x^-)`` (line 6), ``P^d = (F^T R~ F)^{-1}`` (line 7),
    ``x* = x^- + G d`` (line 9) and ``P* = (I - G M C) P^- (I - G M C)^T + G M R M^T G^T``, which
    equals line 10 with ``P^{xd} = -P A^T C^T M^T`` (line 8) expanded (checked in the tests) and
    is PSD by construction. Works on single matrices and on stacks.

    Parameters
    ----------
    x_pred : ndarray, shape ([B,] n)
    P_pred : ndarray, shape ([Bp,] n, n)
        Prediction ``x^-_k``, ``P^{x,-}_k``.
    y : ndarray, shape ([B,] l)
        Measurement ``y_k``.
    C, R, G : ndarray
        ``C_k`` (l, n), ``R_k`` (l, l) and ``G_{k-1}`` (n, p), optionally stacked.

    Returns
    -------
    InputEstimate
        ``M``, ``d``, ``Pd``, ``x_star``, ``P_star``.
    """
    F = C @ G
    S_hat = C @ P_pred @ mT(C) + R  # = R~^{-1}, positive definite since R is
    Li = chol_inv(S_hat, "C P^- C^T + R (the inverse of R~_k, line 4)")  # R~ = Li^T Li
    M, Pd = input_gain(Li, F)  # Step 2 (typeset lines 5 and 7)
    d = mv(M, y - mv(C, x_pred))
    GM = G @ M
    x_star = x_pred + mv(G, d)
    I_GMC = np.eye(P_pred.shape[-1]) - GM @ C
    P_star = I_GMC @ P_pred @ mT(I_GMC) + GM @ R @ mT(GM)
    return InputEstimate(M, d, Pd, x_star, symmetrize(P_star))


def input_gain(Li: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M = (F^T R~ F)^{-1} F^T R~`` and ``P^d = (F^T R~ F)^{-1}`` (Algorithm 1, Step 2, typeset lines 5
    and 7) from
    a QR factorisation, without forming ``F^T R~ F``.

    With ``R~ = Li^T Li`` and the thin QR ``Li F = Q T``: ``F^T R~ F = T^T T``, so
    ``M = T^{-1} Q^T Li`` and ``P^d = T^{-1} T^{-T}``. The normal matrix ``F^T R~ F`` has the
    *square* of the condition number of ``Li F``; the QR route loses only ``cond(Li F)`` digits
    (``cond(C G) ~ 1e9`` stays accurate to ~1e-7, where inverting the normal matrix fails).

    Parameters
    ----------
    Li : ndarray, shape (..., l, l)
        ``L^{-1}`` for the lower Cholesky factor ``L`` of ``R~^{-1} = C P^- C^T + R``.
    F : ndarray, shape (..., l, p)
        ``C_k G_{k-1}`` (rank p, checked before the run by :func:`drise_opt.linalg.input_rank`).

    Raises
    ------
    NumericalError
        When the whitened ``Li F`` is numerically rank deficient (relative smallest diagonal of its
        QR factor, columns scaled to unit length, at most :data:`GAIN_RCOND`).
    """
    LiF = Li @ F
    if not np.all(np.isfinite(LiF)):
        raise NumericalError(
            "the whitened R~^(1/2) C_k G_(k-1) of the input-estimation gain M_k (Algorithm 1, Step 2) is not "
            "finite: the error covariance overflowed (is the system strongly detectable?)"
        )
    Qf, T = np.linalg.qr(LiF)  # thin: Qf (.., l, p), T (.., p, p) upper triangular
    diag = np.abs(np.diagonal(T, axis1=-2, axis2=-1))
    cols = np.sqrt(np.sum(LiF * LiF, axis=-2))
    rc = np.min(diag / np.where(cols > 0.0, cols, 1.0), axis=-1, initial=np.inf)
    if np.any(~(rc > GAIN_RCOND)):
        i = int(np.flatnonzero(np.ravel(~(rc > GAIN_RCOND)))[0])
        raise NumericalError(
            f"the input-estimation gain M_k (Algorithm 1, Step 2) is numerically singular: the whitened "
            f"R~^(1/2) C_k G_(k-1) is rank deficient to working precision (relative smallest diagonal of its "
            f"QR factor {float(np.ravel(rc)[i]):.3g} <= {GAIN_RCOND:g}), although C_k G_(k-1) passed the rank "
            f"test: the measurement noise or prior covariance is nearly singular along C G"
        )
    Ti = np.linalg.inv(T)  # triangular: the partial pivoting of LU does not swap rows
    M = Ti @ mT(Qf) @ Li
    Pd = symmetrize(Ti @ mT(Ti))
    return M, Pd


@fill_doc
def ise_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    rank_rtol: float = RANK_RTOL,
) -> StepOutput:
    """Steps 2-3 of Algorithm 1 and the minimum-variance measurement update (batched).

    The gain is ``K = (P* C^T - G M R) S^+`` and the covariance is the general expression for any
    gain, accounting for ``E[e* v^T] = -G M R``:
    ``P = (I - K C) P* (I - K C)^T + K R K^T + (I - K C) G M R K^T + K R M^T G^T (I - K C)^T``.
    The normalised innovation is in range coordinates (length ``rank(S)``, NaN-padded).

    Parameters
    ----------
    {update_prior}
    {m_CRG}
    rank_rtol : float
        Relative tolerance of the rank decision on ``S`` (rank ``l - p`` in exact arithmetic).
    """
    C, R, G = m.C, m.R, m.G
    assert G is not None  # an unknown-input kernel: the estimator has p >= 1
    ie = input_estimate(x_pred, P_pred, y, C, R, G)
    GMR = G @ ie.M @ R
    Lg = ie.P_star @ mT(C) - GMR  # cross-covariance E[e* s^T]
    # R~*_k = C P* C^T - C G M R - R M^T G^T C^T + R is the covariance of the innovation
    # s = (I - F M)(y - C x^-); computed as (I - F M) (C P^- C^T + R) (I - F M)^T, which is PSD
    # by construction (the literal sum cancels to rank l - p).
    Pi = np.eye(C.shape[-2]) - C @ G @ ie.M
    S_hat = C @ P_pred @ mT(C) + R
    S = Pi @ S_hat @ mT(Pi)
    fac = psd_factor(S, rank_rtol=rank_rtol, ref_diag=np.diagonal(S_hat, axis1=-2, axis2=-1))  # unit-free rank
    Kg = Lg @ fac.pinv()
    s = y - mv(C, ie.x_star)
    x = ie.x_star + mv(Kg, s)
    I_KC = np.eye(x.shape[-1]) - Kg @ C
    cross = I_KC @ GMR @ mT(Kg)
    P = I_KC @ ie.P_star @ mT(I_KC) + Kg @ R @ mT(Kg) + cross + mT(cross)
    nu = first_rows_of_range(mv(fac.whitener(), s), np.asarray(fac.rank))
    return StepOutput(
        x=x,
        P=symmetrize(P),
        d=ie.d,
        Pd=ie.Pd,
        innovation=s,
        normalized_innovation=nu,
        S_rank=fac.rank,
        S_min_eig=fac.min_eig,
    )
