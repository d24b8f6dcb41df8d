"""Levy & Nikoukhah's relative-entropy robust (risk-sensitive) Kalman filter (IEEE TAC 2013).

Kalman prediction ``x^-, P^-``; the least-favourable prior covariance

    V = (P^-^{-1} - theta I)^{-1},   theta: gamma(P^-, theta) = c      (note K2-K3)

(:mod:`drise_opt.ambiguity.kl`); then the Kalman update with ``V`` in place of ``P^-``:
``S = C V C^T + R``, ``K = V C^T S^{-1}``, ``x = x^- + K s``, ``P = V - K S K^T``. This is the
paper's recursion in filtered form (their ``P_{t+1}`` is our next ``P^-``). An unknown input
``G`` is ignored (like DRE).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._docs import fill_doc
from ..ambiguity.kl import KLSet, theta_from_eigenvalues
from ..errors import NumericalError
from ..linalg import mT, symmetrize
from ..systems import LTVSystem
from .common import StepMatrices
from .engine import FilterKernel
from .estimators import Estimator
from .kf import kf_update
from .result import StepOutput

__all__ = ["kl_update", "kl_prior", "KLRobustKalmanFilter"]


def kl_prior(P_pred: np.ndarray, tolerance: Any) -> tuple[np.ndarray | float, np.ndarray]:
    """``(theta, V)`` for the nominal prior covariance(s) ``P^-`` and tolerance ``c``.

    ``P_pred`` has shape (n, n) or (Bp, n, n); ``tolerance`` is a float or per-trial (B,). ``c = 0``
    gives ``(0, P^-)``.
    """
    if np.all(np.asarray(tolerance) == 0.0):
        return 0.0, P_pred
    single = P_pred.ndim == 2
    P3 = P_pred[None] if single else P_pred
    if not np.all(np.isfinite(P3)):
        raise NumericalError(
            f"the predicted covariance P^- is not finite, so the least-favourable V = P^- (I - theta P^-)^(-1) "
            f"cannot be formed (tolerance c = {_describe(tolerance)}): the tilt inflates the covariance by "
            f"1 / (1 - theta lambda_max) every step, and without enough measurements it overflowed"
        )
    lam, U = np.linalg.eigh(symmetrize(P3))
    lam = np.clip(lam, 0.0, None)
    Bs = max(P3.shape[0], np.size(tolerance) if np.ndim(tolerance) else 1)
    theta = np.empty(Bs)
    for b in range(Bs):
        c = float(tolerance) if np.ndim(tolerance) == 0 else float(tolerance[b])
        theta[b], _ = theta_from_eigenvalues(lam[min(b, lam.shape[0] - 1)], c)
    scaled = lam / (1.0 - theta[:, None] * lam)
    V = symmetrize((U * scaled[:, None, :]) @ mT(U))
    if not np.all(np.isfinite(V)):
        b = int(np.flatnonzero(~np.all(np.isfinite(V), axis=(-1, -2)))[0])
        raise NumericalError(
            f"the least-favourable covariance V = P^- (I - theta P^-)^(-1) overflowed (largest eigenvalue of P^- "
            f"{float(lam[min(b, lam.shape[0] - 1), -1]):.3g}, tolerance c = {_describe(tolerance)}): the tilt "
            f"inflates the covariance by 1 / (1 - theta lambda_max) every step, and without enough measurements "
            f"it grows geometrically"
        )
    return (float(theta[0]), V[0]) if single and Bs == 1 else (theta, V)


def _describe(tolerance: Any) -> str:
    if np.size(tolerance) == 1:
        return f"{float(np.ravel(tolerance)[0]):.6g}"
    return f"per trial, max {float(np.max(tolerance)):.6g}"


@fill_doc
def kl_update(x_pred: np.ndarray, P_pred: np.ndarray, y: np.ndarray, m: StepMatrices, *, tolerance: Any) -> StepOutput:
    """KL-robust measurement update: :func:`~drise_opt.filters.kf_update` with the prior ``V``.

    Batched (the contract of :mod:`drise_opt.filters.common`); ``tolerance`` (``c >= 0``, nats per
    step) is a float or per-trial (B,). ``tolerance = 0`` is exactly the Kalman update.

    Parameters
    ----------
    {update_prior}
    {m_CR}
    tolerance : float or ndarray of shape (B,)
        Relative-entropy tolerance ``c >= 0``.
    """
    _, V = kl_prior(P_pred, tolerance)
    return kf_update(x_pred, V, y, m)


def _kl_no_update(x_pred: np.ndarray, P_pred: np.ndarray, *, tolerance: Any) -> tuple[np.ndarray, np.ndarray]:
    """No row observed: ``(x^-, V)``."""
    return x_pred, kl_prior(P_pred, tolerance)[1]


KL_KERNEL = FilterKernel(kl_update, _kl_no_update)


class KLRobustKalmanFilter(Estimator):
    """Relative-entropy robust Kalman filter (Levy & Nikoukhah 2013) on an :class:`~drise_opt.LTVSystem`.

    Parameters
    ----------
    system, x0, P0
        As for :class:`~drise_opt.KalmanFilter` (an unknown input G is ignored).
    tolerance : float, ndarray of shape (B,) or KLSet
        Relative-entropy tolerance ``c >= 0`` per step; ``0`` is the Kalman filter. Per-trial
        tolerances batch the estimator.

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt import LTVSystem
    >>> sys = LTVSystem(A=np.eye(1), C=np.eye(1), Q=np.eye(1), R=np.eye(1))
    >>> f = KLRobustKalmanFilter(sys, x0=np.zeros(1), P0=np.eye(1), tolerance=0.05)
    >>> out = f.step(np.array([2.0]))
    >>> bool(out.P[0, 0] > 2.0 / 3.0)      # more than the Kalman posterior variance
    True
    """

    method = "KLKF"

    def __init__(self, system: LTVSystem, x0: np.ndarray, P0: np.ndarray, tolerance: float | KLSet = 0.0) -> None:
        super().__init__(system, x0, P0)
        self.ambiguity_set = tolerance if isinstance(tolerance, KLSet) else KLSet(tolerance)
        self.tolerance = self.ambiguity_set.tolerance
        self._kernel, self._params = KL_KERNEL, {"tolerance": self.tolerance}
        self._finish_init()
