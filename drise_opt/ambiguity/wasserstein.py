"""Wasserstein (Gelbrich) ambiguity set of the joint Gaussian of ``(x, y)``, one filter step.

After Shafieezadeh-Abadeh, Nguyen, Kuhn & Mohajerin Esfahani, "Wasserstein distributionally robust
Kalman filtering" (NeurIPS 2018); derivations in ``papers/derivations/wasserstein_kl.md``
(sections W1-W5, cited below as "note W...").

The nominal model of one step is ``z = (x, y) ~ N(mu, Sigma_nom)`` with

    Sigma_nom = [[P, P C^T], [C P, C P C^T + R]]                       (P = P^-, the prior)

and the ambiguity set holds every Gaussian ``N(mu', Sigma)`` whose 2-Wasserstein distance to it is
at most ``radius``: ``||mu' - mu||^2 + G(Sigma, Sigma_nom)^2 <= radius^2`` with the Gelbrich
distance

    G(Sigma, Sigma_nom)^2 = tr(Sigma + Sigma_nom - 2 (Sigma_nom^{1/2} Sigma Sigma_nom^{1/2})^{1/2}).

The least-favourable member keeps the nominal mean (note W2) and its covariance solves

    maximise  mmse(Sigma) = tr(Sigma_xx - Sigma_xy Sigma_yy^{-1} Sigma_yx)
    s.t.      G(Sigma, Sigma_nom)^2 <= radius^2,                               (note W2, eq. (W2.3))

a concave maximisation. Two independent solvers exist:

* :func:`frank_wolfe` (here) - the Frank-Wolfe method of the NeurIPS paper with its closed-form
  linear oracle :func:`gelbrich_linear_oracle` (note W4); pure numpy, 1-12 ms for ``n = l = 4``
  when ``radius <= 0.6 sqrt(tr Sigma_nom)`` (slower for larger balls), and the default of the filter;
* :class:`drise_opt.sdp.GelbrichSDP` - the problem as an SDP (cvxpy), in :mod:`drise_opt.sdp.gelbrich`
  with every other cvxpy problem (the layering: ``ambiguity`` imports neither ``sdp`` nor ``filters``).

This module holds the set, its closed forms and the numpy algorithm only; cvxpy is imported only
when :meth:`WassersteinSet.constraints` is asked for.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from .._docs import fill_doc
from .._validate import open_unit, positive_int
from ..errors import (
    DimensionError,
    NumericalError,
    ParameterRangeError,
)
from ..linalg import check_symmetric_psd, psd_sqrt, symmetrize, symmetrize_expr
from ._params import Param, ParamEquality, batch_size_of, check_range, real_param
from .protocol import AmbiguitySet, Moments, Nominal

__all__ = [
    "WassersteinSet",
    "LeastFavourable",
    "SDP_FORMS",
    "ALGORITHMS",
    "FW_TOL",
    "FW_MAX_ITER",
    "joint_covariance",
    "mmse",
    "bayes_posterior",
    "gelbrich_distance",
    "gelbrich_linear_oracle",
    "frank_wolfe",
    "nominal_solution",
]

#: Forms of the Gelbrich SDP (note W3 and W3.2).
SDP_FORMS = ("sqrt", "coupling")
#: Algorithms for the least-favourable covariance offered by the Wasserstein filter (``"sdp"`` is
#: :class:`drise_opt.sdp.GelbrichSDP`; :meth:`WassersteinSet.least_favourable` runs Frank-Wolfe only).
ALGORITHMS = ("frank-wolfe", "sdp")
#: Default Frank-Wolfe stopping tolerance on ``||L - Sigma||_F / ||Sigma||_F`` (note W4.4).
FW_TOL: float = 1e-10
#: Default Frank-Wolfe iteration cap.
FW_MAX_ITER: int = 2000
#: A Frank-Wolfe run that stops on the round-off floor is accepted when its residual is below this.
FW_ACCEPT: float = 1e-6
#: Smallest eigenvalue of ``Sigma_nom`` (relative to its largest) for which it counts as definite.
DEFINITE_RTOL: float = 1e-12


@dataclass(frozen=True, eq=False)
class WassersteinSet(ParamEquality, AmbiguitySet):
    """2-Wasserstein ball of Gaussians around the nominal joint Gaussian of ``(x, y)``.

    Parameters
    ----------
    radius : float
        Radius ``rho >= 0`` (finite), in the units of the state and the measurement (a distance,
        not a squared distance). ``radius = 0`` is the nominal model: the filter is the Kalman
        filter.

    Notes
    -----
    The same set is a joint ball on ``(x, y)`` (``joint_set=`` of
    :func:`~drise_opt.sdp.solve_minimax`, and :class:`~drise_opt.WassersteinKalmanFilter`), or a
    ball on the state or on the noise alone (``state_set=`` / ``noise_set=``): it is a ball
    around whichever nominal it is given (:class:`~drise_opt.ambiguity.AmbiguitySet` protocol).
    The ball holds the mean too (``has_mean_ball``): ``||delta||^2 + G(Sigma, N)^2 <= radius^2``.

    Examples
    --------
    >>> import numpy as np
    >>> W = WassersteinSet(0.5)
    >>> Sn = joint_covariance(np.eye(1), np.eye(1), np.eye(1))      # [[1, 1], [1, 2]]
    >>> lf = W.least_favourable(Sn, n=1)
    >>> round(mmse(Sn, 1), 6), round(lf.value, 6)                     # nominal 1/2, worst case more
    (0.5, 1.583238)
    >>> bool(abs(lf.distance - 0.5) < 1e-7)                           # the ball's boundary
    True
    """

    radius: Param = 0.0

    def __post_init__(self) -> None:
        r = real_param("radius", self.radius)
        check_range("radius", r, np.asarray(r) >= 0.0, "satisfy radius >= 0")
        object.__setattr__(self, "radius", r)

    @property
    def batch_size(self) -> int | None:
        """Number of trials when ``radius`` is a per-trial array, else ``None``."""
        return batch_size_of(self.radius)

    @property
    def is_nominal(self) -> bool:
        """True when the ball holds only the nominal distribution (``radius = 0``)."""
        return bool(np.all(np.asarray(self.radius) == 0.0))

    #: The 2-Wasserstein ball bounds the mean shift and the covariance together.
    has_mean_ball = True

    def _scalar_radius(self) -> float:
        if self.batch_size is not None:
            raise ParameterRangeError(
                "a WassersteinSet with per-trial radii describes one ball per trial; give the SDP "
                "one trial's set at a time"
            )
        return float(self.radius)

    @fill_doc
    def constraints(self, moments: Moments, nominal: Nominal) -> list[Any]:
        """``||delta||^2 + G(Sigma, N)^2 <= radius^2`` in the coupling form (note W3.2).

        ``G(Sigma, N)^2 = min tr(Sigma + N - 2 X)`` over ``[[Sigma, X], [X^T, N]] >= 0`` (exact for
        every PSD ``N``); the mean term is ``tr D`` (``D`` the lifted shift moment). The radius is
        a distance in the caller's units: here ``radius^2 / nominal.scale``.

        Parameters
        ----------
        {member_moments}
        """
        import cvxpy as cp

        r = self._scalar_radius()
        N = nominal.matrix
        X = cp.Variable(N.shape)
        S = moments.cov
        coupling = cp.bmat([[S, X], [X.T, N]])
        lhs = cp.trace(S) - 2.0 * cp.trace(X) + float(np.trace(N))
        if moments.shift is not None:
            lhs = lhs + cp.trace(moments.shift)
        return [symmetrize_expr(coupling) >> 0, lhs <= r * r / nominal.scale]

    @fill_doc
    def least_favourable_cov(self, nominal: np.ndarray, n: int | None = None) -> np.ndarray | None:
        """``n=None``: ``(1 + radius / sqrt(tr N))^2 N``, the largest-trace member (note W5);
        ``n``: the joint ball's least-favourable covariance by Frank-Wolfe (note W4).

        Parameters
        ----------
        {least_favourable}
        """
        r = self._scalar_radius()
        N = np.asarray(nominal, dtype=float)
        if n is None:
            tr = float(np.trace(N))
            if tr <= 0.0:
                return N.copy() if r == 0.0 else None
            return (1.0 + r / math.sqrt(tr)) ** 2 * N
        return self.least_favourable(N, n).covariance

    def least_favourable(
        self,
        Sigma_nom: np.ndarray,
        n: int,
        *,
        algorithm: str = "frank-wolfe",
        **options: Any,
    ) -> LeastFavourable:
        """Least-favourable joint covariance in the ball around ``Sigma_nom`` (Frank-Wolfe, note W4).

        Parameters
        ----------
        Sigma_nom : ndarray, shape (n + l, n + l)
            Nominal joint covariance of ``(x, y)`` (symmetric PSD, ``Sigma_yy`` definite).
        n : int
            Dimension of ``x`` (the first ``n`` coordinates).
        algorithm : {"frank-wolfe"}
            The numpy algorithm of this module. The SDP lives with the other cvxpy problems:
            :func:`drise_opt.sdp.least_favourable_sdp` / :class:`drise_opt.sdp.GelbrichSDP`.
        **options
            ``tol``, ``max_iter`` for Frank-Wolfe.
        """
        if algorithm != "frank-wolfe":
            raise ParameterRangeError(
                f"algorithm must be one of ('frank-wolfe',) here, got {algorithm!r}; the SDP is "
                f"drise_opt.sdp.least_favourable_sdp(Sigma_nom, n, radius)"
            )
        Sigma_nom = _check_joint("Sigma_nom", Sigma_nom, n)
        r = self._scalar_radius()
        if r == 0.0:
            return nominal_solution(Sigma_nom, n)
        return frank_wolfe(Sigma_nom, n, r, **options)


@dataclass(frozen=True)
class LeastFavourable:
    """Least-favourable covariance of a Gelbrich ball and the Bayes estimator it induces.

    Attributes
    ----------
    covariance : ndarray, shape (d, d)
        Least-favourable joint covariance ``Sigma*`` of ``(x, y)``, ``d = n + l``.
    gain : ndarray, shape (n, l)
        ``K* = Sigma*_xy (Sigma*_yy)^{-1}``: the robust estimate is ``x^- + K* (y - C x^-)``.
    posterior : ndarray, shape (n, n)
        ``Sigma*_xx - K* Sigma*_yx``, the error covariance of ``K*`` under ``Sigma*``.
    value : float
        ``mmse(Sigma*) = tr(posterior)``, the worst-case MSE of ``K*`` over the ball.
    distance : float
        ``G(Sigma*, Sigma_nom)`` (equals ``radius`` up to the solver's accuracy).
    radius : float
    algorithm : str
        ``"frank-wolfe"``, ``"sdp-sqrt"``, ``"sdp-coupling"`` or ``"nominal"`` (radius 0).
    iterations : int
        Frank-Wolfe iterations (SDP: solver iterations of the last attempt; nominal: 0).
    residual : float
        Frank-Wolfe: ``||L - Sigma*||_F / ||Sigma*||_F`` with ``L`` the last oracle answer
        (0 at the exact optimum); NaN for the SDP.
    gap : float
        Frank-Wolfe duality gap ``<grad, L - Sigma*>`` (an upper bound on the value's
        suboptimality, scaled units); NaN for the SDP.
    multiplier : float
        Frank-Wolfe: the oracle's multiplier ``gamma`` of the Gelbrich constraint at the last
        iterate (``> lambda_max(grad)``, note W2.2); NaN for the SDP.
    status : str
        ``"converged"`` (Frank-Wolfe), the cvxpy status (``"optimal"``) or ``"nominal"``.
    solver : str
        ``"numpy"`` or the cvxpy solver used.
    tolerance : float
        Frank-Wolfe tolerance, or the Clarabel tolerance of the accepted SDP attempt.
    solve_time : float
        Wall time in seconds.
    """

    covariance: np.ndarray
    gain: np.ndarray
    posterior: np.ndarray
    value: float
    distance: float
    radius: float
    algorithm: str
    iterations: int
    residual: float
    gap: float
    multiplier: float
    status: str
    solver: str
    tolerance: float
    solve_time: float


# ---------------------------------------------------------------------------------------------
# small kernels
# ---------------------------------------------------------------------------------------------
def joint_covariance(P: np.ndarray, C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Nominal joint covariance ``[[P, P C^T], [C P, C P C^T + R]]`` of ``(x, y)``, shape (n+l, n+l).

    Parameters
    ----------
    P, C, R : ndarray
        Prior covariance (n, n), measurement matrix (l, n), noise covariance (l, l).
    """
    PCt = P @ C.T
    return symmetrize(np.block([[P, PCt], [PCt.T, C @ PCt + R]]))


def bayes_posterior(Sigma: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gain ``Sigma_xy Sigma_yy^{-1}`` (n, l) and error covariance ``Sigma_xx - K Sigma_yx`` (n, n)."""
    Syy = Sigma[n:, n:]
    Sxy = Sigma[:n, n:]
    try:
        L = np.linalg.cholesky(symmetrize(Syy))
    except np.linalg.LinAlgError:
        raise NumericalError(
            "the measurement block Sigma_yy of the joint covariance is not positive definite"
        ) from None
    W = np.linalg.solve(L, Sxy.T)  # L^{-1} Sigma_yx
    K = np.linalg.solve(L.T, W).T
    post = Sigma[:n, :n] - W.T @ W
    return K, symmetrize(post)


def bayes_fields(Sigma: np.ndarray, n: int) -> dict[str, Any]:
    """The :class:`LeastFavourable` fields fixed by ``Sigma*``: ``covariance, gain, posterior, value``.

    Parameters
    ----------
    Sigma : ndarray, shape (n + l, n + l)
        The least-favourable joint covariance (stored as given, not copied).
    n : int
        Dimension of ``x``.
    """
    K, post = bayes_posterior(Sigma, n)
    return {"covariance": Sigma, "gain": K, "posterior": post, "value": float(np.trace(post))}


def mmse(Sigma: np.ndarray, n: int) -> float:
    """``tr(Sigma_xx - Sigma_xy Sigma_yy^{-1} Sigma_yx)``: the minimum MSE of ``x`` given ``y``."""
    return float(np.trace(bayes_posterior(Sigma, n)[1]))


def gelbrich_distance(Sigma: np.ndarray, Sigma_nom: np.ndarray) -> float:
    """Gelbrich distance ``sqrt(tr(Sigma + Sigma_nom - 2 (Sigma_nom^{1/2} Sigma Sigma_nom^{1/2})^{1/2}))``.

    It is the 2-Wasserstein distance of two Gaussians with these covariances and equal means
    (symmetric PSD square roots by eigendecomposition; a round-off negative square is reported as 0).

    Parameters
    ----------
    Sigma, Sigma_nom : ndarray, shape (d, d)
        The two covariances (symmetric PSD).

    Examples
    --------
    >>> import numpy as np
    >>> round(gelbrich_distance(4.0 * np.eye(2), np.eye(2)), 12)   # sqrt(2 (2 - 1)^2)
    1.414213562373
    """
    h = psd_sqrt(Sigma_nom)
    cross = psd_sqrt(h @ Sigma @ h)
    g2 = float(np.trace(Sigma) + np.trace(Sigma_nom) - 2.0 * np.trace(cross))
    return math.sqrt(max(g2, 0.0))


def _check_joint(name: str, Sigma_nom: np.ndarray, n: int) -> np.ndarray:
    S = np.asarray(Sigma_nom, dtype=float)
    if S.ndim != 2 or S.shape[0] != S.shape[1]:
        raise DimensionError(f"{name} must be a square 2-D array of shape (n + l, n + l), got shape {S.shape}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TypeError(f"n must be an int, got {type(n).__name__}")
    d = S.shape[0]
    if not 1 <= n < d:
        raise DimensionError(f"n must satisfy 1 <= n < {d} (the size of {name}), got n = {n}")
    check_symmetric_psd(name, S)
    check_symmetric_psd(f"{name}[n:, n:] (the measurement block)", S[n:, n:], definite=True)
    return symmetrize(S)


def nominal_solution(Sigma_nom: np.ndarray, n: int) -> LeastFavourable:
    """The radius-0 answer: ``Sigma* = Sigma_nom`` and its Bayes (Kalman) gain."""
    return LeastFavourable(
        **bayes_fields(Sigma_nom.copy(), n),
        distance=0.0,
        radius=0.0,
        algorithm="nominal",
        iterations=0,
        residual=0.0,
        gap=0.0,
        multiplier=math.nan,
        status="nominal",
        solver="numpy",
        tolerance=0.0,
        solve_time=0.0,
    )


def _is_definite(S: np.ndarray) -> bool:
    lam = np.linalg.eigvalsh(S)
    return bool(lam[0] > DEFINITE_RTOL * max(lam[-1], np.finfo(float).tiny))


# ---------------------------------------------------------------------------------------------
# Frank-Wolfe (note W4)
# ---------------------------------------------------------------------------------------------
def gelbrich_linear_oracle(D: np.ndarray, Sigma_nom: np.ndarray, radius: float) -> tuple[np.ndarray, float]:
    """Maximiser of ``<D, S>`` over ``{S >= 0 : G(S, Sigma_nom) <= radius}`` (note W4.2).

    For symmetric PSD ``D != 0``, positive definite ``Sigma_nom`` and ``radius > 0`` the maximiser
    is ``L = gamma^2 (gamma I - D)^{-1} Sigma_nom (gamma I - D)^{-1}``, where ``gamma >
    lambda_max(D)`` is the unique root of

        sum_i s_i (lambda_i / (gamma - lambda_i))^2 = radius^2,     s_i = v_i^T Sigma_nom v_i,

    with ``D = sum_i lambda_i v_i v_i^T`` (eq. (W4.3)); ``G(L, Sigma_nom) = radius``.

    Returns
    -------
    L : ndarray, shape (d, d)
    gamma : float
        The multiplier of the Gelbrich constraint.
    """
    lam, V = np.linalg.eigh(symmetrize(D))
    lmax = float(lam[-1])
    if not lmax > 0.0:
        raise NumericalError(f"the oracle needs a nonzero PSD direction D, got lambda_max = {lmax:.3g}")
    s = np.sum(V * (Sigma_nom @ V), axis=0)  # diag(V^T Sigma_nom V)
    r2 = radius * radius

    def phi(t: float) -> float:  # sum_i s_i (lam_i / (lmax + t - lam_i))^2 - radius^2, decreasing in t
        return float(np.sum(s * (lam / (lmax + t - lam)) ** 2)) - r2

    # phi(t) >= s_max lmax^2 / t^2 - r2 and <= tr(Sigma_nom) lmax^2 / t^2 - r2: a bracket
    t_lo = lmax * math.sqrt(max(float(s[-1]), 0.0)) / radius
    t_hi = lmax * math.sqrt(float(np.sum(s))) / radius
    if not t_lo > 0.0:
        raise NumericalError(
            "the Gelbrich oracle needs a positive definite nominal covariance (v_max^T Sigma_nom v_max = "
            f"{float(s[-1]):.3g}); use algorithm='sdp' with sdp_form='coupling'"
        )
    # Newton on u(t) = (sum_i s_i lam_i^2 / (t + a_i)^2)^{-1/2} = 1 / radius, a_i = lmax - lam_i:
    # u is a power mean of order -2 of the affine functions t + a_i, hence concave and increasing,
    # so Newton from t_lo (u(t_lo) <= 1 / radius) increases monotonically to the root (note W4.2).
    a = lmax - lam
    w = s * lam * lam
    t = t_lo
    for _ in range(100):
        q = 1.0 / (t + a)
        F = float(np.sum(w * q * q))
        dF = -2.0 * float(np.sum(w * q * q * q))
        u = F**-0.5
        du = -0.5 * F**-1.5 * dF
        step = (1.0 / radius - u) / du
        if not step > 0.0:  # at the root (or past it by round-off)
            break
        t = min(t + step, t_hi)
        if step <= 4 * np.finfo(float).eps * t:
            break
    else:  # pragma: no cover - quadratic convergence makes this unreachable in practice
        t = brentq(phi, t_lo * (1 - 1e-12), t_hi * (1 + 1e-12), xtol=1e-300, rtol=4 * np.finfo(float).eps)
    gamma = lmax + t
    W = (V * (gamma / (gamma - lam))) @ V.T  # gamma (gamma I - D)^{-1}
    return symmetrize(W @ Sigma_nom @ W), gamma


def _gain(S: np.ndarray, n: int) -> np.ndarray:
    """``S_xy S_yy^{-1}`` (``S_yy`` is positive definite along the iteration, note W4.3)."""
    return np.linalg.solve(S[n:, n:], S[n:, :n]).T


def _gradient(S: np.ndarray, n: int) -> np.ndarray:
    """Gradient ``[I, -K]^T [I, -K]`` of ``mmse`` at ``S`` (note W4.1)."""
    K = _gain(S, n)
    J = np.hstack([np.eye(n), -K])
    return J.T @ J


def _line_search(S: np.ndarray, Delta: np.ndarray, n: int, slope0: float) -> tuple[float, int]:
    """Exact step ``argmax_{a in [0, 1]} f(a)``, ``f(a) = mmse(S + a Delta)`` (concave), and evaluations.

    ``f'(a) = tr(Delta_xx) - 2 tr(K_a Delta_yx) + tr(K_a Delta_yy K_a^T)`` and
    ``f''(a) = -2 tr(M_a S_yy(a)^{-1} M_a^T)``, ``M_a = Delta_xy - K_a Delta_yy`` (note W4.3):
    safeguarded Newton on ``f' = 0`` inside the bracket kept by the sign of ``f'``.
    """
    Dxx, Dxy, Dyy = Delta[:n, :n], Delta[:n, n:], Delta[n:, n:]
    tr_xx = float(np.trace(Dxx))

    def derivatives(a: float) -> tuple[float, float]:
        T = S + a * Delta
        Syy = T[n:, n:]
        K = np.linalg.solve(Syy, T[n:, :n]).T
        M = Dxy - K @ Dyy
        f1 = tr_xx - 2.0 * float(np.sum(K * Dxy)) + float(np.sum((K @ Dyy) * K))
        f2 = -2.0 * float(np.sum(np.linalg.solve(Syy, M.T).T * M))
        return f1, f2

    f1, f2 = derivatives(1.0)
    if f1 >= 0.0:
        return 1.0, 1
    lo, hi = 0.0, 1.0  # f'(lo) > 0 > f'(hi)
    a = 1.0
    for k in range(2, 100):
        step = -f1 / f2 if f2 < 0.0 else -math.inf
        a_new = a + step
        if not (lo < a_new < hi):
            a_new = 0.5 * (lo + hi)
        if abs(a_new - a) <= 1e-14:
            return a_new, k
        a = a_new
        f1, f2 = derivatives(a)
        if f1 > 0.0:
            lo = a
        elif f1 < 0.0:
            hi = a
        else:
            return a, k
    return a, 100


def frank_wolfe(
    Sigma_nom: np.ndarray,
    n: int,
    radius: float,
    *,
    tol: float = FW_TOL,
    max_iter: int = FW_MAX_ITER,
) -> LeastFavourable:
    """Least-favourable covariance by the Frank-Wolfe method with exact line search (note W4).

    Starts at ``Sigma_nom``; each iteration takes the oracle answer ``L`` for the gradient at the
    iterate and moves to the best point of the segment. The convergence is linear; the iterations
    needed grow with ``radius / sqrt(tr Sigma_nom)`` (measured, note W4.4: median 7 below 0.1, about
    30-70 up to 1, hundreds above 1, and some runs beyond 3 exceed 2000 - use the SDP there).
    Stops when ``||L - Sigma||_F <= tol ||Sigma||_F`` (at the optimum ``L = Sigma*``, note W4.4)
    or when the ascent slope
    ``<grad, L - Sigma>`` is no longer positive in floating point (then the residual must be
    below ``1e-6``, else :class:`NumericalError`).

    Parameters
    ----------
    Sigma_nom : ndarray, shape (d, d)
        Positive definite nominal joint covariance.
    n : int
        Dimension of ``x``.
    radius : float
        ``> 0``.
    tol : float
        Stopping tolerance in ``(0, 1)``.
    max_iter : int

    Raises
    ------
    NumericalError
        ``Sigma_nom`` is singular, or no convergence within ``max_iter`` iterations.
    """
    t0 = time.perf_counter()
    tol = open_unit("tol", tol)
    max_iter = positive_int("max_iter", max_iter)
    if not radius > 0.0:
        raise ParameterRangeError(f"radius must be > 0 for the Frank-Wolfe method, got {radius}")
    d = Sigma_nom.shape[0]
    if not _is_definite(Sigma_nom):
        raise NumericalError(
            "the Frank-Wolfe method needs a positive definite nominal joint covariance (is P^- singular?); "
            "use algorithm='sdp' with sdp_form='coupling'"
        )
    c = float(np.trace(Sigma_nom)) / d  # work in units where tr(Sigma_nom) = d
    Sn = Sigma_nom / c
    rho = radius / math.sqrt(c)
    S = Sn.copy()
    residual = gap = gamma = math.nan
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - the count is reported after the loop
        D = _gradient(S, n)
        L, gamma = gelbrich_linear_oracle(D, Sn, rho)
        Delta = L - S
        residual = float(np.linalg.norm(Delta) / np.linalg.norm(S))
        gap = float(np.sum(D * Delta))
        if residual <= tol:
            converged = True
            break
        if gap <= 0.0:  # no ascent left in floating point: the round-off floor
            converged = residual <= FW_ACCEPT
            break
        a, _ = _line_search(S, Delta, n, gap)
        S = symmetrize(S + a * Delta)
    if not converged:
        raise NumericalError(
            f"Frank-Wolfe did not converge in {it} iterations (residual {residual:.3g}, gap {gap:.3g}, "
            f"tol {tol:g}; radius / sqrt(tr Sigma_nom) = {radius / math.sqrt(c * d):.3g}, and Frank-Wolfe "
            "slows down when this exceeds about 1); use algorithm='sdp'"
        )
    Sigma = S * c
    return LeastFavourable(
        **bayes_fields(Sigma, n),
        distance=gelbrich_distance(Sigma, Sigma_nom),
        radius=float(radius),
        algorithm="frank-wolfe",
        iterations=it,
        residual=residual,
        gap=gap * c,
        multiplier=gamma,
        status="converged",
        solver="numpy",
        tolerance=tol,
        solve_time=time.perf_counter() - t0,
    )
