"""The min-max gain of a joint Gelbrich (2-Wasserstein) ball from the gain's side, by Newton's method.

A second, independent formulation of the one-step problem of a Wasserstein ball around the nominal
joint covariance ``N`` of ``(x, y)`` (``papers/derivations/wasserstein_kl.md``, note U.2): instead of
the least-favourable covariance (Frank-Wolfe, :func:`~drise_opt.ambiguity.wasserstein.frank_wolfe`,
or the Gelbrich SDP, whose matrices an interior-point method gives only to ~1e-5), the *gain* is
the unknown. For a gain ``K`` the error is ``J z`` with ``J = [I, -K]``, ``D = J^T J``, and the
worst case of its MSE over the ball (mean shifts included) is, by Lagrangian duality of the
Gelbrich constraint (note U.2),

    J(K) = min_{gamma > lambda_max(D)}  f(K, gamma),
    f(K, gamma) = gamma (rho^2 - tr N) + gamma^2 tr((gamma I - D)^{-1} N),

attained by the member ``Z = gamma^2 (gamma I - D)^{-1} N (gamma I - D)^{-1}`` (mean unchanged).
``f`` is jointly convex in ``(K, gamma)`` (a supremum over members of functions convex in ``K``
and affine in ``gamma``) and smooth on its domain, so the min-max gain is the minimiser of ``f``
over ``(K, gamma)``: a smooth convex problem in ``n l + 1`` unknowns, solved here by damped Newton
with the analytic gradient and Hessian to the round-off level (the gradient in ``K`` is
``2 (K Z_yy - Z_xy)``: it vanishes where ``K`` is the Bayes gain of its own worst case, i.e. at
the saddle point; the one in ``gamma`` where ``Z`` lies on the ball's boundary).

Why this is accurate where the SDP is not: the gain is a variable of a problem whose Hessian in
``K`` is of order one, so Newton's method determines it to about machine precision times the
Hessian's condition number; the SDP determines the *value* to ~1e-10, and its optimal matrices,
where the value is flat in them (along the ball's boundary), only to about the square root of
that. Why it is independent of the closed form it checks: Wasserstein-DRISE and the Wasserstein
filter maximise over covariances (Frank-Wolfe) and take the Bayes gain of the maximiser; this
minimises over gains, and neither code nor iterate is shared. Their agreement is the saddle-point
property, and :meth:`~drise_opt.sdp.MinimaxProblem.solve` also requires the minimum ``f*`` to
equal the saddle-point SDP's optimum and the worst-case SDP's value of the gain found
(``check_rtol``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._docs import fill_doc
from ..errors import DimensionError, NumericalError, ParameterRangeError
from ..linalg import check_symmetric_psd, symmetrize

__all__ = ["GelbrichMinimax", "gelbrich_minimax", "gelbrich_worst_case"]


@dataclass(frozen=True)
class GelbrichMinimax:
    """Min-max gain of a joint Gelbrich ball and its worst case (caller's units).

    Attributes
    ----------
    gain : ndarray, shape (n, l)
        The min-max gain ``K``: the estimate is ``x_bar + K (y - C x_bar)``.
    value : float
        ``f(K, gamma) = J(K)``, the worst-case MSE of ``gain`` (the min-max value).
    multiplier : float
        ``gamma``, the multiplier of the Gelbrich constraint (scaled units, ``tr N = n + l``).
    worst_cov : ndarray, shape (n + l, n + l)
        The member attaining ``J(K)``: ``Z = gamma^2 (gamma I - D)^{-1} N (gamma I - D)^{-1}``.
    error_moment : ndarray, shape (n, n)
        ``J Z J^T``, the worst-case error covariance of ``gain`` (its trace is ``value``).
    iterations : int
        Newton iterations.
    gradient_norm : float
        Norm of the gradient of ``f`` at the returned point (scaled units).
    """

    gain: np.ndarray
    value: float
    multiplier: float
    worst_cov: np.ndarray
    error_moment: np.ndarray
    iterations: int
    gradient_norm: float


def _check(Sigma_nom: np.ndarray, n: int, radius: float) -> tuple[np.ndarray, float]:
    S = np.asarray(Sigma_nom, dtype=float)
    if S.ndim != 2 or S.shape[0] != S.shape[1]:
        raise DimensionError(f"Sigma_nom must be a square 2-D array, got shape {S.shape}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n < S.shape[0]:
        raise DimensionError(f"n must be an int with 1 <= n < {S.shape[0]} (the size of Sigma_nom), got {n!r}")
    check_symmetric_psd("Sigma_nom", S, definite=True)
    r = float(radius)
    if not (math.isfinite(r) and r > 0.0):
        raise ParameterRangeError(f"radius must be a finite number > 0, got {radius!r}")
    return symmetrize(S), r


class _Dual:
    """``f``, its gradient and Hessian in units where ``tr N = d`` (module docstring)."""

    def __init__(self, N: np.ndarray, n: int, rho2: float) -> None:
        self.N, self.n, self.d = N, n, N.shape[0]
        self.b = rho2 - float(np.trace(N))

    def lam_max(self, K: np.ndarray) -> float:
        """``lambda_max(D) = 1 + sigma_max(K)^2``."""
        return 1.0 + float(np.linalg.norm(K, 2)) ** 2 if K.size else 1.0

    def parts(self, K: np.ndarray, gamma: float):
        n, d = self.n, self.d
        J = np.hstack([np.eye(n), -K])
        D = J.T @ J
        W = np.linalg.inv(gamma * np.eye(d) - D)
        W = symmetrize(W)
        WN = W @ self.N
        Z = symmetrize(gamma * gamma * WN @ W)
        f = gamma * self.b + gamma * gamma * float(np.trace(WN))
        return J, W, WN, Z, f

    def value(self, K: np.ndarray, gamma: float) -> float:
        if not gamma > self.lam_max(K):
            return math.inf
        return self.parts(K, gamma)[4]

    def gradient(self, K, gamma, parts=None):
        n = self.n
        _, W, WN, Z, _ = parts if parts is not None else self.parts(K, gamma)
        gK = 2.0 * (K @ Z[n:, n:] - Z[:n, n:])
        gg = self.b + 2.0 * gamma * float(np.trace(WN)) - gamma * gamma * float(np.sum(WN * W.T))
        return np.concatenate([gK.ravel(), [gg]])

    def hessian(self, K, gamma, parts=None) -> np.ndarray:
        """Columns are directional derivatives of the gradient (basis directions of ``(K, gamma)``)."""
        n, d = self.n, self.d
        l = d - n
        J, W, WN, Z, _ = parts if parts is not None else self.parts(K, gamma)
        N = self.N
        m = n * l + 1
        H = np.empty((m, m))
        for j in range(m):
            dK = np.zeros((n, l))
            dg = 0.0
            if j < n * l:
                dK.flat[j] = 1.0
            else:
                dg = 1.0
            dJ = np.hstack([np.zeros((n, n)), -dK])
            dD = dJ.T @ J + J.T @ dJ
            dW = W @ (dD - dg * np.eye(d)) @ W
            dWNW = dW @ N @ W
            dZ = 2.0 * gamma * dg * (WN @ W) + gamma * gamma * (dWNW + dWNW.T)
            dgK = 2.0 * (dK @ Z[n:, n:] + K @ dZ[n:, n:] - dZ[:n, n:])
            dgg = (
                2.0 * dg * float(np.trace(WN))
                + 2.0 * gamma * float(np.sum(dW * N))
                - 2.0 * gamma * dg * float(np.sum(WN * W.T))
                - 2.0 * gamma * gamma * float(np.trace(dWNW))
            )
            H[:, j] = np.concatenate([dgK.ravel(), [dgg]])
        return symmetrize(H)

    def best_gamma(self, K: np.ndarray) -> float:
        """``argmin_gamma f(K, gamma)`` (convex in ``gamma``; bisection on the sign of the derivative)."""
        lo = self.lam_max(K)

        def slope(g: float) -> float:
            return float(self.gradient(K, g)[-1])

        hi = 2.0 * lo
        while slope(hi) < 0.0:
            hi = lo + 2.0 * (hi - lo)
            if hi > 1e12 * lo:
                raise NumericalError("the Gelbrich dual has no minimiser in gamma (is the radius 0?)")
        a, b = lo, hi
        for _ in range(200):
            mid = 0.5 * (a + b)
            if mid in (a, b):
                break
            if slope(mid) < 0.0:
                a = mid
            else:
                b = mid
        return b


@fill_doc
def gelbrich_worst_case(K: np.ndarray, Sigma_nom: np.ndarray, n: int, radius: float) -> tuple[float, np.ndarray]:
    """Worst-case MSE of the gain ``K`` over the Gelbrich ball around ``Sigma_nom``, and its member.

    By the one-dimensional Lagrangian dual of the module docstring (``min`` over ``gamma``).

    Parameters
    ----------
    K : ndarray, shape (n, l)
        The gain (estimate ``x_bar + K (y - C x_bar)``).
    {gelbrich_ball}

    Returns
    -------
    value : float
        ``J(K)``.
    worst_cov : ndarray, shape (n + l, n + l)
        The member attaining it (caller's units).
    """
    N, r = _check(Sigma_nom, n, radius)
    K = np.asarray(K, dtype=float)
    if K.shape != (n, N.shape[0] - n):
        raise DimensionError(f"K must have shape {(n, N.shape[0] - n)}, got {K.shape}")
    c = float(np.trace(N)) / N.shape[0]
    dual = _Dual(N / c, n, r * r / c)
    g = dual.best_gamma(K)
    _, _, _, Z, f = dual.parts(K, g)
    return f * c, Z * c


@fill_doc
def gelbrich_minimax(
    Sigma_nom: np.ndarray,
    n: int,
    radius: float,
    *,
    K0: np.ndarray | None = None,
    tol: float = 1e-13,
    max_iter: int = 60,
) -> GelbrichMinimax:
    """Min-max gain of the joint Gelbrich ball by damped Newton on ``f(K, gamma)`` (module docstring).

    Parameters
    ----------
    {gelbrich_ball}
    K0 : ndarray, shape (n, l), optional
        Starting gain (e.g. an SDP's); default the nominal (Kalman) gain.
    tol : float
        Stop when the Newton decrement ``sqrt(g^T H^{-1} g)`` is below ``tol`` (scaled units:
        ``tr N = n + l``) or no step decreases ``f`` any more.
    max_iter : int
        Newton iteration cap.

    Returns
    -------
    GelbrichMinimax

    Raises
    ------
    NumericalError
        The Hessian is not positive definite or Newton did not converge in ``max_iter`` steps (the
        message gives the gradient norm reached).
    """
    N, r = _check(Sigma_nom, n, radius)
    d = N.shape[0]
    l = d - n
    c = float(np.trace(N)) / d  # the problem is homogeneous: solve where tr N = d
    dual = _Dual(N / c, n, r * r / c)
    Nn = dual.N
    K = np.linalg.solve(Nn[n:, n:], Nn[n:, :n]).T if K0 is None else np.array(K0, dtype=float)
    if K.shape != (n, l):
        raise DimensionError(f"K0 must have shape {(n, l)}, got {K.shape}")
    gamma = dual.best_gamma(K)
    parts = dual.parts(K, gamma)
    f = parts[4]
    grad = dual.gradient(K, gamma, parts)
    it = 0
    for it in range(1, max_iter + 1):
        H = dual.hessian(K, gamma, parts)
        try:
            L = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            raise NumericalError(
                f"Gelbrich dual: the Hessian of f(K, gamma) is not positive definite at Newton step {it} "
                f"(smallest eigenvalue {np.linalg.eigvalsh(H)[0]:.3g})"
            ) from None
        step = -np.linalg.solve(L.T, np.linalg.solve(L, grad))
        decrement = math.sqrt(max(-float(grad @ step), 0.0))
        if decrement <= tol:
            break
        # near the minimiser (decrement^2 below round-off of f) a full step is taken unchecked
        local = decrement * decrement <= 1e-10 * max(abs(f), 1.0)
        t = 1.0
        while True:  # backtracking inside the domain gamma > lambda_max(D)
            Kt = K + t * step[:-1].reshape(n, l)
            gt = gamma + t * step[-1]
            ft = dual.value(Kt, gt)
            if ft <= f + 0.25 * t * float(grad @ step) or (local and math.isfinite(ft)):
                break
            t *= 0.5
            if t < 1e-12:
                break
        if t < 1e-12:
            raise NumericalError(f"Gelbrich dual: no Newton step decreases f at step {it} (decrement {decrement:.3g})")
        if local and float(np.linalg.norm(dual.gradient(Kt, gt))) >= float(np.linalg.norm(grad)):
            break  # the round-off floor of the gradient
        K, gamma = Kt, gt
        parts = dual.parts(K, gamma)
        f = parts[4]
        grad = dual.gradient(K, gamma, parts)
    else:
        raise NumericalError(
            f"Gelbrich dual: Newton did not converge in {max_iter} steps (gradient norm "
            f"{float(np.linalg.norm(grad)):.3g})"
        )
    J, _, _, Z, f = parts
    return GelbrichMinimax(
        gain=K,
        value=f * c,
        multiplier=gamma,
        worst_cov=Z * c,
        error_moment=symmetrize(J @ Z @ J.T) * c,
        iterations=it,
        gradient_norm=float(np.linalg.norm(grad)),
    )
