"""Wasserstein distributionally robust Kalman filter (Shafieezadeh-Abadeh et al., NeurIPS 2018).

Kalman prediction, then the robust update: the least-favourable joint covariance ``Sigma*`` of
``(x, y)`` in the Gelbrich ball of radius ``rho`` around ``Sigma_nom = [[P^-, P^- C^T], [C P^-,
C P^- C^T + R]]`` (:mod:`drise_opt.ambiguity.wasserstein`), and its Bayes estimator

    x = x^- + K* (y - C x^-),   K* = Sigma*_xy (Sigma*_yy)^{-1},   P = Sigma*_xx - K* Sigma*_yx,

the minimax affine estimator over the ball (a saddle point, note W2 of
``papers/derivations/wasserstein_kl.md``). ``P`` is the least-favourable posterior covariance
and is propagated by the next prediction. An unknown input ``G`` is ignored (like DRE).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validate import open_unit, positive_int
from ..ambiguity.wasserstein import (
    ALGORITHMS,
    FW_MAX_ITER,
    FW_TOL,
    SDP_FORMS,
    WassersteinSet,
    frank_wolfe,
    joint_covariance,
    nominal_solution,
)
from ..errors import NumericalError, ParameterRangeError
from ..linalg import mv, symmetrize
from ..sdp.gelbrich import GelbrichSDP, cached_sdp
from ..systems import LTVSystem
from .common import StepMatrices, chol_inv, col
from .engine import FilterKernel
from .estimators import Estimator
from .kf import kf_update
from .result import StepOutput

__all__ = ["wasserstein_update", "WassersteinKalmanFilter"]


def wasserstein_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    radius: Any,
    algorithm: str = "frank-wolfe",
    sdp: GelbrichSDP | None = None,
    sdp_form: str = "sqrt",
    tol: float = FW_TOL,
    max_iter: int = FW_MAX_ITER,
) -> StepOutput:
    """Wasserstein robust measurement update (batched; the contract of :mod:`drise_opt.filters.common`).

    Parameters
    ----------
    x_pred : ndarray, shape (B, n)
    P_pred : ndarray, shape (1 | B, n, n)
        Nominal prior ``x^-``, ``P^-``.
    y : ndarray, shape (B, l)
    m : StepMatrices
        ``C`` and ``R`` of the step.
    radius : float or ndarray of shape (B,)
        Wasserstein radius ``rho >= 0``; ``0`` is exactly :func:`~drise_opt.filters.kf_update`.
    algorithm : {"frank-wolfe", "sdp"}
        Solver of the least-favourable covariance (one solve per distinct ``(P^-, rho)``: once per
        step when both are shared by the batch).
    sdp : GelbrichSDP, optional
        Built problem to use for ``algorithm="sdp"`` (a sibling of the right size is built once
        when rows are missing); default: a cached one of form ``sdp_form``.
    sdp_form : {"sqrt", "coupling"}
    tol, max_iter
        Frank-Wolfe options.

    Returns
    -------
    StepOutput
        ``x``, ``P`` as above; the normalised innovation is whitened with the least-favourable
        ``Sigma*_yy`` (Cholesky); ``S_min_eig`` is its smallest eigenvalue; ``S_rank`` the number
        of observed rows.
    """
    if np.all(np.asarray(radius) == 0.0):  # exactly the Kalman update; S_min_eig of Sigma_yy = C P^- C^T + R
        out = kf_update(x_pred, P_pred, y, m)
        Syy = m.C @ P_pred @ np.swapaxes(m.C, -1, -2) + m.R
        return out._replace(S_min_eig=np.linalg.eigvalsh(symmetrize(Syy))[:, 0])
    n, l = x_pred.shape[-1], y.shape[-1]
    C, R = m.C, m.R
    Bs = max(P_pred.shape[0], C.shape[0], R.shape[0], np.size(radius) if np.ndim(radius) else 1)
    gains = np.empty((Bs, n, l))
    post = np.empty((Bs, n, n))
    Syy = np.empty((Bs, l, l))
    for b in range(Bs):
        Pb, Cb, Rb = P_pred[min(b, P_pred.shape[0] - 1)], C[min(b, C.shape[0] - 1)], R[min(b, R.shape[0] - 1)]
        rb = float(radius) if np.ndim(radius) == 0 else float(radius[b])
        Sn = joint_covariance(Pb, Cb, Rb)
        if rb == 0.0:
            lf = nominal_solution(Sn, n)
        elif algorithm == "frank-wolfe":
            lf = frank_wolfe(Sn, n, rb, tol=tol, max_iter=max_iter)
        elif algorithm == "sdp":
            prob = sdp.for_size(n, l) if sdp is not None else cached_sdp(n, l, sdp_form)
            lf = prob.solve(Sn, rb)
        else:  # validated at the boundary; kept for direct kernel users
            raise ParameterRangeError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
        gains[b], post[b], Syy[b] = lf.gain, lf.posterior, lf.covariance[n:, n:]
    s = y - mv(C, x_pred)
    Li = chol_inv(Syy, "the least-favourable innovation covariance Sigma*_yy")
    x = x_pred + mv(gains, s)
    min_eig = np.linalg.eigvalsh(symmetrize(Syy))[:, 0]
    return StepOutput(
        x=x, P=post, innovation=s, normalized_innovation=mv(Li, s), S_rank=np.full(Bs, l), S_min_eig=min_eig
    )


def _wasserstein_no_update(
    x_pred: np.ndarray, P_pred: np.ndarray, *, radius: Any, **_: Any
) -> tuple[np.ndarray, np.ndarray]:
    """No row observed: ``x^-`` and ``(1 + rho / sqrt(tr P^-))^2 P^-``, the largest-trace member of
    the ball around ``P^-`` (note W5)."""
    trP = np.trace(P_pred, axis1=-2, axis2=-1)
    if np.any(trP <= 0.0) and np.any(np.asarray(radius) > 0.0):
        raise NumericalError(
            "no measurement and P^- = 0: the Gelbrich ball around a zero covariance has no unique largest-trace member"
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(trP > 0.0, (1.0 + np.reshape(radius, (-1,)) / np.sqrt(np.where(trP > 0, trP, 1.0))) ** 2, 1.0)
    return x_pred, symmetrize(col(f) * P_pred)


WASSERSTEIN_KERNEL = FilterKernel(wasserstein_update, _wasserstein_no_update)


def wasserstein_options(
    radius: float | WassersteinSet, algorithm: str, sdp_form: str, tol: float, max_iter: int
) -> tuple[WassersteinSet, dict[str, Any]]:
    """Validate the options of :class:`WassersteinKalmanFilter`; returns the set and the kernel options."""
    ws = radius if isinstance(radius, WassersteinSet) else WassersteinSet(radius)
    if algorithm not in ALGORITHMS:
        raise ParameterRangeError(f"algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    if sdp_form not in SDP_FORMS:
        raise ParameterRangeError(f"sdp_form must be one of {SDP_FORMS}, got {sdp_form!r}")
    return ws, dict(
        algorithm=algorithm, sdp_form=sdp_form, tol=open_unit("tol", tol), max_iter=positive_int("max_iter", max_iter)
    )


class WassersteinKalmanFilter(Estimator):
    """Wasserstein distributionally robust Kalman filter on an :class:`~drise_opt.LTVSystem`.

    Parameters
    ----------
    system, x0, P0
        As for :class:`~drise_opt.KalmanFilter` (an unknown input G is ignored).
    radius : float, ndarray of shape (B,) or WassersteinSet
        Radius ``rho >= 0`` of the 2-Wasserstein ball around the nominal joint Gaussian of
        ``(x_k, y_k)`` given the past, at every step; ``0`` is the Kalman filter. Per-trial radii
        batch the estimator.
    algorithm : {"frank-wolfe", "sdp"}
        How the least-favourable covariance is computed. Frank-Wolfe: numpy, 1-12 ms per step at
        ``n = l = 4`` for ``radius <= 0.6 sqrt(tr Sigma_nom)`` (its iterations grow with the radius;
        above ``~sqrt(tr Sigma_nom)`` prefer the SDP), accurate to ~1e-8. SDP: cvxpy + Clarabel,
        15-30 ms per step whatever the radius, matrices to ~1e-5.
    sdp_form : {"sqrt", "coupling"}
        Form of the SDP (``"coupling"`` also handles a singular ``P^-``).
    solver, fallback, solver_opts
        cvxpy settings of the SDP (see :class:`~drise_opt.sdp.GelbrichSDP`).
    tol, max_iter
        Frank-Wolfe stopping tolerance and iteration cap.

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt import LTVSystem, KalmanFilter
    >>> sys = LTVSystem(A=np.eye(1), C=np.eye(1), Q=np.eye(1), R=np.eye(1))
    >>> wkf = WassersteinKalmanFilter(sys, x0=np.zeros(1), P0=np.eye(1), radius=0.0)
    >>> kf = KalmanFilter(sys, np.zeros(1), np.eye(1))
    >>> float(wkf.step(np.array([2.0])).x[0]) == float(kf.step(np.array([2.0])).x[0])
    True
    >>> out = WassersteinKalmanFilter(sys, np.zeros(1), np.eye(1), radius=0.3).step(np.array([2.0]))
    >>> bool(out.P[0, 0] > 2.0 / 3.0)      # more than the Kalman posterior variance P^- R / (P^- + R)
    True
    """

    method = "WKF"

    def __init__(
        self,
        system: LTVSystem,
        x0: np.ndarray,
        P0: np.ndarray,
        radius: float | WassersteinSet = 0.0,
        *,
        algorithm: str = "frank-wolfe",
        sdp_form: str = "sqrt",
        solver: str = "CLARABEL",
        fallback: str | None = None,
        solver_opts: dict[str, Any] | None = None,
        tol: float = FW_TOL,
        max_iter: int = FW_MAX_ITER,
    ) -> None:
        super().__init__(system, x0, P0)
        self.ambiguity_set, opts = wasserstein_options(radius, algorithm, sdp_form, tol, max_iter)
        self.radius = self.ambiguity_set.radius
        self.algorithm, self.sdp_form = algorithm, sdp_form
        self.sdp: GelbrichSDP | None = None
        if algorithm == "sdp" and not self.ambiguity_set.is_nominal:
            self.sdp = GelbrichSDP(
                system.n, system.l, form=sdp_form, solver=solver, fallback=fallback, solver_opts=solver_opts
            )
        self._kernel = WASSERSTEIN_KERNEL
        self._params = dict(radius=self.radius, sdp=self.sdp, **opts)
        self._finish_init()
