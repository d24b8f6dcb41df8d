"""KKT polish of the largest-trace member of a KL ball: Newton on the optimality conditions.

:func:`~drise_opt.sdp.sets.largest_trace_member` solves ``max tr Sigma`` over the members of a set
around ``N`` by an SDP. For the Gaussian relative-entropy ball (:class:`~drise_opt.ambiguity.KLSet`,
with the factor 1/2) the constraint goes through cvxpy's ``log_det`` (exponential cones), and an
interior-point solve gives the optimal matrix only to ~1e-6 - 1e-5, although its value is
accurate to ~1e-10 (a flat optimum: a value error ``e`` allows a matrix error ``sqrt(e)``). This
module polishes that answer by Newton's method on the problem's KKT system, written from the
divergence itself:

    g(Sigma) = tr(N^{-1} Sigma) - ln det Sigma + ln det N - d - 2 c <= 0,
    I - mu (N^{-1} - Sigma^{-1}) = 0,    g(Sigma) = 0,    mu > 0,

in the ``d (d + 1) / 2 + 1`` unknowns ``(Sigma, mu)`` (the constraint is active: ``tr`` grows
with ``Sigma``). The problem is convex with a unique maximiser, so a KKT point with
``Sigma > 0``, ``mu > 0`` is it. Nothing of the closed form it checks (Levy-Nikoukhah's tilt
``(N^{-1} - theta I)^{-1}`` with ``theta`` from the scalar divergence equation,
:func:`~drise_opt.filters.kl.kl_prior`) is assumed or shared: the unknown is the whole matrix,
started at the SDP's answer, and the polished value must equal the SDP's optimum.
"""

from __future__ import annotations

import numpy as np

from ..errors import NumericalError
from ..linalg import symmetrize

__all__ = ["kl_largest_trace_kkt"]


def _basis(d: int) -> list[np.ndarray]:
    out = []
    for i in range(d):
        for j in range(i, d):
            E = np.zeros((d, d))
            E[i, j] = E[j, i] = 1.0
            out.append(E)
    return out


def kl_largest_trace_kkt(
    N: np.ndarray, tolerance: float, Sigma0: np.ndarray, *, max_iter: int = 30, rtol: float = 1e-14
) -> np.ndarray:
    """Newton on the KKT system of ``max tr Sigma`` over the KL ball around ``N`` (module docstring).

    Parameters
    ----------
    N : ndarray, shape (d, d)
        Nominal covariance (positive definite).
    tolerance : float
        ``c > 0`` (nats, with the factor 1/2).
    Sigma0 : ndarray, shape (d, d)
        Starting point (the SDP's answer; positive definite).
    max_iter : int
        Newton iteration cap.
    rtol : float
        Stop when the KKT residual is below ``rtol`` (relative to ``max(1, mu)``).

    Returns
    -------
    ndarray, shape (d, d)
        The largest-trace member.

    Raises
    ------
    NumericalError
        No convergence, or the KKT point found has ``Sigma`` not positive definite or ``mu <= 0``.
    """
    N = symmetrize(np.asarray(N, dtype=float))
    d = N.shape[0]
    Ni = symmetrize(np.linalg.inv(N))
    rhs = d + 2.0 * float(tolerance) - float(np.linalg.slogdet(N)[1])
    S = symmetrize(np.asarray(Sigma0, dtype=float))
    basis = _basis(d)
    iu = np.triu_indices(d)

    def residual(S: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
        Si = symmetrize(np.linalg.inv(S))
        R1 = np.eye(d) - mu * (Ni - Si)
        g = float(np.sum(Ni * S)) - float(np.linalg.slogdet(S)[1]) - rhs
        return np.concatenate([R1[iu], [g]]), Si

    A = Ni - symmetrize(np.linalg.inv(S))
    mu = float(np.trace(A)) / float(np.sum(A * A))  # least-squares multiplier of I = mu A
    if not (np.isfinite(mu) and mu > 0.0):
        raise NumericalError(
            f"KL largest-trace member: Sigma0 gives no positive multiplier (mu = {mu:.3g}); it must be "
            "near the maximiser (the SDP's answer), on the far side of the nominal"
        )
    r, Si = residual(S, mu)
    norm = float(np.linalg.norm(r))
    for _ in range(max_iter):
        if norm <= rtol * max(1.0, abs(mu)):
            break
        Jac = np.empty((r.size, len(basis) + 1))
        for k, E in enumerate(basis):
            dR1 = -mu * (Si @ E @ Si)  # d(S^{-1}) = -S^{-1} dS S^{-1}
            Jac[:, k] = np.concatenate([dR1[iu], [float(np.sum((Ni - Si) * E))]])
        Jac[:, -1] = np.concatenate([-(Ni - Si)[iu], [0.0]])
        step = np.linalg.solve(Jac, -r)
        dS = np.zeros((d, d))
        dS[iu] = step[:-1]
        dS = dS + np.triu(dS, 1).T
        t = 1.0
        while t > 1e-6:  # keep Sigma definite and decrease the residual
            S_new, mu_new = S + t * dS, mu + t * step[-1]
            if np.linalg.eigvalsh(S_new)[0] > 0.0:
                r_new, Si_new = residual(S_new, mu_new)
                if float(np.linalg.norm(r_new)) < norm:
                    break
            t *= 0.5
        else:
            break  # the round-off floor
        S, mu, r, Si = S_new, mu_new, r_new, Si_new
        norm = float(np.linalg.norm(r))
    if not norm <= 1e-9 * max(1.0, abs(mu)) or not mu > 0.0 or not np.linalg.eigvalsh(S)[0] > 0.0:
        raise NumericalError(
            f"KL largest-trace member: the KKT polish stopped at residual {norm:.3g} (multiplier "
            f"{mu:.3g}); the SDP's answer is not near a KKT point"
        )
    return symmetrize(S)
