"""Steady states of the filters on time-invariant systems, and constant-gain estimators.

Every filter of the package propagates a covariance that does not depend on the data (Huber's
``psi`` only touches the state), so on an LTI system the covariance recursion is an autonomous map
``P_k = Phi(A P_{k-1} A^T + Q)`` and its fixed point, if it exists, gives constant gains.
Derivations and existence conditions: ``papers/derivations/steady_state.md``.

* :func:`kalman_dare` -- the Kalman filter: a DARE (:func:`scipy.linalg.solve_discrete_are`).
* :func:`dre_dare` -- DRE with ``i_min = 1`` is a fading-memory Kalman filter: the inflated prior
  ``Pi = theta2^x P^-`` satisfies the DARE of ``(sqrt(theta2^x) A, C, theta2^x Q, theta2^v R)``
  (note, Section 2).
* :func:`steady_state` -- any estimator of the package (KF, ISE, DRE, DRISE in both forms, the
  Wasserstein and KL filters, their DRISE variants): the DARE where it applies, otherwise the
  fixed-point iteration of the estimator's own update kernel with the convergence test
  ``||P_k - P_{k-1}||_F <= tol * max(||P_k||_F, tiny)`` within ``max_iter`` steps
  (:class:`~drise_opt.errors.NumericalError` otherwise, naming the residual reached).

The result (:class:`SteadyStateSolution`) holds the stationary covariances, the linear gains read
off the kernel at the fixed point, the spectral radius of the stationary error dynamics
``(I - K C) A`` (unclipped), and for clipped filters the dynamics the saturated correction leaves
(:func:`drise_opt.filters.stability.saturated_error_dynamics`: ``(I - G M C) A`` for DRISE, ``A`` for
DRE and for ``clip_input=True``), and the observed geometric convergence rate of the recursion.

:class:`SteadyState` wraps an estimator into a constant-gain one (Kalman cost per step).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from .._validate import open_unit, positive_int
from ..errors import NumericalError, ParameterRangeError, RankConditionError
from ..linalg import symmetrize
from .common import StepMatrices
from .result import StepOutput

__all__ = [
    "SteadyStateSolution",
    "UnstableSteadyStateError",
    "kalman_dare",
    "dre_dare",
    "input_decoupled_pair",
    "steady_state",
    "fixed_point",
    "SS_TOL",
    "SS_MAX_ITER",
    "SCHUR_MARGIN",
    "SOLVERS",
]

#: Solvers of :func:`steady_state`.
SOLVERS = ("auto", "fixed-point")
#: Default convergence test of the fixed-point iteration: relative Frobenius step.
SS_TOL: float = 1e-13
#: Default convergence test for the per-step SDP filter (SDPRobustFilter): its solves are accurate to ~1e-9.
SDP_FIXED_POINT_TOL: float = 1e-8
#: Default step bound of the fixed-point iteration.
SS_MAX_ITER: int = 20_000
#: A spectral radius counts as Schur-stable when it is below ``1 - SCHUR_MARGIN``.
SCHUR_MARGIN: float = 1e-9


class UnstableSteadyStateError(NumericalError):
    """The stationary error dynamics of a constant-gain filter are not Schur stable."""


@dataclass(frozen=True)
class SteadyStateSolution:
    """Stationary quantities of a filter on an LTI system (see the module docstring).

    Attributes
    ----------
    method : str
        The estimator's ``method``.
    solver : str
        ``"dare"`` or ``"fixed-point"``.
    P : ndarray, shape (n, n)
        Stationary filtered covariance (what the recursion propagates).
    P_pred : ndarray, shape (n, n)
        Stationary prediction covariance ``A P A^T + Q``.
    gain : ndarray, shape (n, l)
        Linear gain of the unclipped update: ``x = x^- + K (y - C x^-)``.
    input_gain : ndarray, shape (p, l)
        ``d_hat = M (y - C x^-)`` (``p = 0`` without unknown input).
    Pd : ndarray, shape (p, p)
    error_dynamics : ndarray, shape (n, n)
        ``(I - K C) A``, the stationary error dynamics without clipping.
    spectral_radius : float
    saturated_dynamics : ndarray or None
        Clipped filters: the dynamics the saturated correction leaves; otherwise ``None``.
    saturated_radius : float
        Its spectral radius (NaN without clipping).
    iterations : int
        Fixed-point steps taken (0 for the DARE).
    rate : float
        Observed geometric rate of ``||P_k - P_{k-1}||`` of the time-varying recursion (NaN if too
        few steps to measure).
    residual : float
        Relative Frobenius residual ``||Phi(P) - P|| / ||P||`` at the returned ``P``.
    noise : (Sigma_w, Sigma_v) or None
        The stationary least-favourable noise covariances of a noise-centric filter solved by its
        stationary SDP (the update at the steady state uses them); ``None`` otherwise.
    """

    method: str
    solver: str
    P: np.ndarray
    P_pred: np.ndarray
    gain: np.ndarray
    input_gain: np.ndarray
    Pd: np.ndarray
    error_dynamics: np.ndarray
    spectral_radius: float
    saturated_dynamics: np.ndarray | None
    saturated_radius: float
    iterations: int
    rate: float
    residual: float
    noise: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def is_schur(self) -> bool:
        """Whether the unclipped stationary error dynamics are Schur stable (radius < 1 - margin)."""
        return self.spectral_radius < 1.0 - SCHUR_MARGIN

    @property
    def saturation_is_stable(self) -> bool:
        """Clipped filters: whether the saturated dynamics have radius <= 1 (True without clipping).

        A radius above 1 means that one outlier that saturates psi is never recovered from
        (``papers/derivations/clipped_drise_stability.md``).
        """
        return not (self.saturated_radius > 1.0 + SCHUR_MARGIN)


# ------------------------------------------------------------------------------------------------
def _radius(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0


def _pbh_check(A: np.ndarray, B: np.ndarray, *, what: str, strict_unit: bool) -> None:
    """PBH test: every eigenvalue of ``A`` with ``|lam| >= 1`` (``strict_unit``: ``|lam| = 1`` only)
    is controllable from ``B`` (``rank [A - lam I, B] = n``); raise :class:`RankConditionError`."""
    n = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(A)), float(np.linalg.norm(B)))
    for lam in np.linalg.eigvals(A):
        mod = abs(lam)
        if (strict_unit and abs(mod - 1.0) > 1e-9) or (not strict_unit and mod < 1.0 - 1e-12):
            continue
        sv = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        if sv[-1] <= 1e-9 * scale:
            raise RankConditionError(
                f"no stabilising stationary solution: {what} fails at the eigenvalue {lam:.6g} "
                f"(|lambda| = {mod:.6g}; PBH rank deficient, smallest singular value {sv[-1]:.3g})"
            )


def input_decoupled_pair(A: np.ndarray, C: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pair whose detectability an unbiased (ISE/DRISE-type) steady state needs.

    Every gain with ``(I - K C) G = 0`` is ``K = G F^+ + W U^T`` (``F = C G`` of rank ``p``, ``U`` an
    orthonormal basis of ``null(F^T)``), so the stationary error dynamics ``(I - K C) A`` are
    ``A_bar - W C_bar`` with ``A_bar = (I - G F^+ C) A`` and ``C_bar = U^T C A``
    (``papers/derivations/steady_state.md``, Section 2): a Schur unbiased gain exists iff
    ``(A_bar, C_bar)`` is detectable, a condition on the system alone. Its undetectable modes are
    the invariant zeros of ``(A, G, C)`` on or outside the unit circle (without ``l > p`` spare
    outputs, ``C_bar`` is empty and ``A_bar`` itself must be Schur).

    Parameters
    ----------
    A : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    G : ndarray, shape (n, p)
        Unknown-input matrix (``rank(C G) = p``).

    Returns
    -------
    (A_bar, C_bar) : ndarrays, shapes (n, n) and (l - p, n)
    """
    A, C, G = (np.asarray(M, dtype=float) for M in (A, C, G))
    F = C @ G
    if np.linalg.matrix_rank(F) < G.shape[1]:
        raise RankConditionError(f"rank(C G) must equal p = {G.shape[1]} for an unbiased steady state")
    Abar = (np.eye(A.shape[0]) - G @ np.linalg.pinv(F) @ C) @ A
    U = scipy.linalg.null_space(F.T)
    return Abar, U.T @ C @ A


def kalman_dare(A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stationary prediction and filtered covariances of the Kalman filter.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    Q : ndarray, shape (n, n), symmetric PSD
    R : ndarray, shape (l, l), symmetric positive definite

    Returns
    -------
    (P_pred, P) : ndarrays, shape (n, n)
        ``P_pred`` is the stabilising solution of ``X = A X A^T - A X C^T (C X C^T + R)^{-1} C X A^T
        + Q`` and ``P = P_pred - P_pred C^T (C P_pred C^T + R)^{-1} C P_pred``.

    Raises
    ------
    RankConditionError
        When ``(A, C)`` is not detectable or ``(A, Q^{1/2})`` has an uncontrollable mode on the unit
        circle (no stabilising solution; PBH tests).
    """
    A, C, Q, R = (np.asarray(M, dtype=float) for M in (A, C, Q, R))
    _pbh_check(A.T, C.T, what="detectability of (A, C)", strict_unit=False)
    lam, U = np.linalg.eigh(symmetrize(Q))
    _pbh_check(
        A,
        U * np.sqrt(np.clip(lam, 0.0, None)),
        what="stabilisability of (A, Q^{1/2}) on the unit circle",
        strict_unit=True,
    )
    try:
        X = symmetrize(scipy.linalg.solve_discrete_are(A.T, C.T, Q, R))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NumericalError(f"solve_discrete_are failed: {exc}") from None
    S = C @ X @ C.T + R
    P = symmetrize(X - X @ C.T @ np.linalg.solve(S, C @ X))
    return X, P


def dre_dare(
    A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray, theta2x: float = 1.0, theta2v: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Stationary covariances of DRE with ``i_min = 1`` (no contamination, or its covariance with
    ``i_min`` set to 1) as a DARE with scaled matrices (note, Section 2).

    With ``Pi_k = theta2^x P^-_k`` (Algorithm 1, line 11 without ``G``), line 15 with ``i_min = 1``
    is the Kalman posterior of the prior ``Pi_k`` and noise ``theta2^v R``, and the prediction gives
    ``Pi_{k+1} = (sqrt(theta2^x) A) P_k (sqrt(theta2^x) A)^T + theta2^x Q``: the Kalman filter of
    ``(sqrt(theta2^x) A, C, theta2^x Q, theta2^v R)``, a fading-memory filter.

    Parameters
    ----------
    A, C, Q, R
        As for :func:`kalman_dare`.
    theta2x, theta2v : float
        ``>= 1``: the moment-set bounds of the prior and of the noise.

    Returns
    -------
    (P_pred, P) : ndarrays, shape (n, n)
        The stationary nominal prediction covariance ``P^- = Pi / theta2^x`` and the filtered ``P``.

    Raises
    ------
    RankConditionError
        When ``(sqrt(theta2^x) A, C)`` is not detectable -- a mode of ``A`` that ``C`` does not see
        must satisfy ``|lambda| < 1 / sqrt(theta2^x)``, stricter than the Kalman filter's ``< 1`` --
        or ``(A, Q^{1/2})`` has an uncontrollable mode on the circle ``|lambda| = 1/sqrt(theta2^x)``.
    """
    for name, t in (("theta2x", theta2x), ("theta2v", theta2v)):
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating)) or not (1.0 <= t < math.inf):
            raise ParameterRangeError(f"{name} must be a finite float >= 1, got {t!r}")
    A = np.asarray(A, dtype=float)
    Pi, P = kalman_dare(math.sqrt(theta2x) * A, C, theta2x * np.asarray(Q, float), theta2v * np.asarray(R, float))
    return Pi / theta2x, P


# ------------------------------------------------------------------------------------------------
def _lti(estimator: Any) -> Any:
    system = getattr(estimator, "system", None)
    if system is None or not hasattr(estimator, "_kernel"):
        raise ParameterRangeError(
            f"steady_state needs an estimator of drise_opt.filters, got {type(estimator).__name__}"
        )
    if not system.is_time_invariant:
        raise ParameterRangeError("steady_state needs a time-invariant system (constant matrices)")
    return system.matrices_at(1)


def _scalar_params(params: dict[str, Any]) -> dict[str, Any]:
    for k, v in params.items():
        if isinstance(v, np.ndarray) and v.ndim == 1:
            raise ParameterRangeError(
                f"steady_state takes scalar parameters (got a per-trial {k!r}); solve each trial's "
                f"estimator separately (SteadyState does this for a batched estimator)"
            )
    return params


def _step_matrices(H: Any) -> StepMatrices:
    return StepMatrices(
        A=H.A[None],
        Q=H.Q[None],
        C=H.C[None],
        R=H.R[None],
        B=None if H.B is None else H.B[None],
        G=None if H.G is None else H.G[None],
    )


def _covariance_map(kernel: Any, params: dict[str, Any], H: Any, n: int, l: int) -> Callable[[np.ndarray], np.ndarray]:
    m = _step_matrices(H)
    x0, y0 = np.zeros((1, n)), np.zeros((1, l))

    def phi(P: np.ndarray) -> np.ndarray:
        Pp = symmetrize(H.A @ P @ H.A.T + H.Q)
        return np.asarray(kernel.update(x0, Pp[None], y0, m, **params).P)[0]

    return phi


def fixed_point(
    phi: Any,
    P0: np.ndarray,
    *,
    tol: float = SS_TOL,
    max_iter: int = SS_MAX_ITER,
    what: str = "the covariance recursion",
) -> tuple[np.ndarray, int, float, float]:
    """Iterate ``P_k = phi(P_{k-1})`` from ``P0`` until ``||P_k - P_{k-1}||_F <= tol ||P_k||_F``.

    Parameters
    ----------
    phi : callable
        ``(n, n) -> (n, n)``.
    P0 : ndarray, shape (n, n)
    tol : float
        Relative step of the convergence test, in (0, 1).
    max_iter : int
        Step bound.
    what : str
        Named in the error message.

    Returns
    -------
    (P, iterations, rate, residual)
        ``rate`` is the median ratio of successive steps while they are between ``1e-3`` and
        ``1e-10`` of ``||P||`` (NaN when fewer than 3 such steps).

    Raises
    ------
    NumericalError
        No convergence within ``max_iter`` steps (the last relative step and rate are named), or a
        non-finite iterate.
    """
    tol = open_unit("tol", tol)
    max_iter = positive_int("max_iter", max_iter)
    P = symmetrize(np.asarray(P0, dtype=float))
    steps: list[float] = []
    rel = math.inf
    for k in range(1, int(max_iter) + 1):
        Pn = symmetrize(phi(P))
        if not np.all(np.isfinite(Pn)):
            raise NumericalError(f"{what} diverged: a non-finite covariance at iteration {k}")
        nrm = max(float(np.linalg.norm(Pn)), np.finfo(float).tiny)
        rel = float(np.linalg.norm(Pn - P)) / nrm
        steps.append(rel)
        P = Pn
        if rel <= tol:
            return P, k, _rate(steps), rel
    raise NumericalError(
        f"{what} did not converge within max_iter = {max_iter} steps: last relative step {rel:.3g} "
        f"> tol = {tol:g} (observed rate {_rate(steps):.6g}; a rate near 1 means no stable stationary "
        f"solution or a very slow one)"
    )


def _rate(steps: list[float]) -> float:
    s = np.asarray(steps)
    idx = np.flatnonzero((s[:-1] < 1e-3) & (s[:-1] > 1e-10) & (s[1:] > 0))
    if idx.size < 3:
        return math.nan
    return float(np.median(s[idx + 1] / s[idx]))


def _probe(kernel: Any, params: dict[str, Any], H: Any, P_pred: np.ndarray, n: int, l: int) -> StepOutput:
    """The update at the stationary prior for ``x^- = 0`` and ``y = e_j`` (one probe per row)."""
    m = _step_matrices(H)
    return kernel.update(np.zeros((l, n)), P_pred[None], np.eye(l), m, **params)


def steady_state(
    estimator: Any,
    *,
    solver: str = "auto",
    tol: float | None = None,
    max_iter: int = SS_MAX_ITER,
    P0: np.ndarray | None = None,
) -> SteadyStateSolution:
    """The stationary covariance, gains and error dynamics of ``estimator`` on its LTI system.

    Parameters
    ----------
    estimator : Estimator
        Any linear-system estimator of :mod:`drise_opt.filters` with scalar parameters.
    solver : {"auto", "fixed-point"}
        ``"auto"``: the DARE for the Kalman filter and for DRE with ``i_min = 1``, the fixed-point
        iteration otherwise; ``"fixed-point"``: always the iteration (a second, independent route).
    tol, max_iter
        Convergence test and step bound of the fixed-point iteration (see :func:`fixed_point`).
        Default ``tol``: :data:`SS_TOL`, ``100 x`` the Frank-Wolfe tolerance for the Wasserstein
        filters (their update is only that accurate), or the estimator's ``fixed_point_tol``
        attribute when it has one (the SDP-based filters).
    P0 : ndarray, shape (n, n), optional
        Start of the iteration (default: the estimator's ``P0``).

    Returns
    -------
    SteadyStateSolution

    Raises
    ------
    ParameterRangeError
        A time-varying system or per-trial parameters.
    RankConditionError
        The DARE's existence conditions fail (KF, DRE with ``i_min = 1``), or, with an unknown
        input, the input-decoupled pair is not detectable (:func:`input_decoupled_pair`: no
        unbiased gain stabilises the error; checked before any iteration).
    NumericalError
        The fixed-point iteration does not converge.
    """
    H = _lti(estimator)
    params = _scalar_params(dict(estimator._params))
    kernel = estimator._kernel
    n, l = H.C.shape[1], H.C.shape[0]
    from .estimators import DRE_KERNEL, KF_KERNEL

    if solver not in SOLVERS:
        raise ParameterRangeError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if estimator.p and H.G is not None:  # a priori: an unbiased gain must be able to stabilise
        Abar, Cbar = input_decoupled_pair(H.A, H.C, H.G)
        _pbh_check(
            Abar.T,
            Cbar.T,
            what="detectability of the input-decoupled pair ((I - G F^+ C) A, U^T C A)",
            strict_unit=False,
        )
    iters, rate = 0, math.nan
    auto = solver == "auto"
    hook = getattr(estimator, "_steady_state", None)
    noise = None
    if auto and hook is not None:  # an estimator with its own stationary problem (the noise-centric SDP)
        P, noise, solver = hook(H)
        P_pred = symmetrize(H.A @ P @ H.A.T + H.Q)
        params = dict(params, fixed=noise)
    elif auto and kernel is KF_KERNEL:
        P_pred, P = kalman_dare(H.A, H.C, H.Q, H.R)
        solver = "dare"
    elif auto and kernel is DRE_KERNEL and float(params.get("i_min", 1.0)) == 1.0:
        P_pred, P = dre_dare(H.A, H.C, H.Q, H.R, float(params.get("theta2x", 1.0)), float(params.get("theta2v", 1.0)))
        solver = "dare"
    else:
        phi = _covariance_map(kernel, params, H, n, l)
        if tol is None:
            tol = getattr(estimator, "fixed_point_tol", None) or (
                max(SS_TOL, 100.0 * float(params["tol"]))
                if "tol" in params
                else SDP_FIXED_POINT_TOL
                if estimator.method == "SDP"
                else SS_TOL
            )
        start = estimator._P0b[0] if P0 is None else np.asarray(P0, dtype=float)
        P, iters, rate, _ = fixed_point(
            phi, start, tol=tol, max_iter=max_iter, what=f"the covariance recursion of {estimator.method}"
        )
        P_pred = symmetrize(H.A @ P @ H.A.T + H.Q)
        solver = "fixed-point"
    phi = _covariance_map(kernel, params, H, n, l)
    residual = float(np.linalg.norm(phi(P) - P)) / max(float(np.linalg.norm(P)), np.finfo(float).tiny)
    lin = dict(params)
    if "K" in lin:
        lin["K"] = np.inf
    out = _probe(kernel, lin, H, P_pred, n, l)
    K = np.asarray(out.x).T.copy()
    p = estimator.p
    M = np.asarray(out.d).T.copy() if p else np.zeros((0, l))
    Pd = np.asarray(out.Pd)[0] if p else np.zeros((0, 0))
    Phi = (np.eye(n) - K @ H.C) @ H.A
    sat, sat_r = _saturated(estimator, params, H, P_pred)
    return SteadyStateSolution(
        method=estimator.method,
        solver=solver,
        P=P,
        P_pred=P_pred,
        gain=K,
        input_gain=M,
        Pd=Pd,
        error_dynamics=Phi,
        spectral_radius=_radius(Phi),
        saturated_dynamics=sat,
        saturated_radius=sat_r,
        iterations=iters,
        rate=rate,
        residual=residual,
        noise=noise,
    )


def _saturated(estimator: Any, params: dict[str, Any], H: Any, P_pred: np.ndarray) -> tuple[np.ndarray | None, float]:
    """The dynamics left when psi saturates (clipped DRE/DRISE only)."""
    K = params.get("K", np.inf)
    if not np.isfinite(K):
        return None, math.nan
    if H.G is None or params.get("clip_input", False) or "form" not in params:
        return H.A.copy(), _radius(H.A)  # DRE, clip_input: every correction is bounded
    from .stability import saturated_dynamics_of

    sd = saturated_dynamics_of(P_pred, H, params)
    return sd.matrix, sd.spectral_radius
