"""Closed forms that the SDPs are checked against (derivation note, Sections 1-3).

Nothing here calls a solver: Kalman and unbiased minimum-variance gains, the mean-square error of
an affine estimator for given moments, and the exact worst-case MSE of a fixed gain over the
moment sets (with the adversary's best response).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..ambiguity.moment import MomentSet
from ..errors import DimensionError
from ..linalg import psd_sqrt, symmetrize
from .data import effective_radius

__all__ = [
    "WorstCase",
    "affine_error_moment",
    "affine_mse",
    "kalman_gain",
    "lmmse_gain",
    "unbiased_gain",
    "worst_case",
    "worst_case_mse",
]


def kalman_gain(P: np.ndarray, C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Kalman gain ``K = P C^T (C P C^T + R)^{-1}``.

    Parameters
    ----------
    P : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    R : ndarray, shape (l, l)

    Returns
    -------
    ndarray, shape (n, l)
    """
    S = C @ P @ C.T + R
    return np.linalg.solve(S, C @ P).T


def unbiased_gain(P: np.ndarray, C: np.ndarray, R: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Unbiased minimum-variance gain (Kitanidis 1987; Gillijns & De Moor 2007).

    Minimises ``tr((I - K C) P (I - K C)^T + K R K^T)`` subject to ``(I - K C) G = 0``
    (derivation note, Section 1.2, eq. (1.3))::

        S = C P C^T + R,  F = C G,
        K = P C^T S^{-1} + (G - P C^T S^{-1} F) (F^T S^{-1} F)^{-1} F^T S^{-1}.

    Parameters
    ----------
    P : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    R : ndarray, shape (l, l)
    G : ndarray, shape (n, p)

    Returns
    -------
    ndarray, shape (n, l)
    """
    S = C @ P @ C.T + R
    F = C @ G
    PCt_Si = np.linalg.solve(S, C @ P).T  # P C^T S^{-1}
    Si_F = np.linalg.solve(S, F)  # S^{-1} F
    W = F.T @ Si_F  # F^T S^{-1} F
    return PCt_Si + (G - PCt_Si @ F) @ np.linalg.solve(W, Si_F.T)


def lmmse_gain(
    Mxx: np.ndarray,
    Mxy: np.ndarray,
    Myy: np.ndarray,
    G: np.ndarray | None = None,
    F: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Minimise ``tr(Mxx - K Myx - Mxy K^T + K Myy K^T)`` over ``K`` (optionally with ``K F = G``).

    ``Mxx, Mxy, Myy`` are the second moments of an error-free pair ``(u, w)``; the objective is
    ``E||u - K w||^2``. The KKT system ``[K, mu] [[Myy, F], [F^T, 0]] = [Mxy, G]`` is solved in
    the least-squares sense, so a singular ``Myy`` is allowed.

    Parameters
    ----------
    Mxx : ndarray, shape (n, n)
    Mxy : ndarray, shape (n, l)
    Myy : ndarray, shape (l, l)
    G : ndarray, shape (n, p), optional
    F : ndarray, shape (l, p), optional

    Returns
    -------
    K : ndarray, shape (n, l)
    value : float
        The minimum.
    """
    l = Mxy.shape[1]
    if G is None or G.shape[1] == 0:
        K = np.linalg.lstsq(symmetrize(Myy), Mxy.T, rcond=None)[0].T
    else:
        if F is None:
            raise DimensionError("lmmse_gain: the constraint K F = G needs F (shape (l, p)) with G")
        p = G.shape[1]
        kkt = np.block([[symmetrize(Myy), F], [F.T, np.zeros((p, p))]])
        rhs = np.hstack([Mxy, G])
        K = np.linalg.lstsq(kkt, rhs.T, rcond=None)[0].T[:, :l]
    value = float(np.trace(Mxx) - 2.0 * np.trace(K @ Mxy.T) + np.trace(K @ Myy @ K.T))
    return K, value


def affine_error_moment(
    K: np.ndarray,
    C: np.ndarray,
    Mx: np.ndarray,
    Mv: np.ndarray,
    dx: np.ndarray | None = None,
    dv: np.ndarray | None = None,
) -> np.ndarray:
    """Error second moment ``E[(x - x_hat)(x - x_hat)^T]`` of ``x_hat = x_bar + K (y - C x_bar)``.

    With ``A = I - K C`` the error is ``A (x - x_bar) - K v``; for independent ``x`` and ``v``
    its second moment is ``A Mx A^T + K Mv K^T - A dx dv^T K^T - K dv dx^T A^T``
    (derivation note, eq. (1.2)).

    Parameters
    ----------
    K : ndarray, shape (n, l)
    C : ndarray, shape (l, n)
    Mx : ndarray, shape (n, n)
        ``E[(x - x_bar)(x - x_bar)^T] = Sigma_x + dx dx^T``.
    Mv : ndarray, shape (l, l)
        ``E[v v^T] = Sigma_v + dv dv^T``.
    dx : ndarray, shape (n,), optional
        Mean shift of ``x`` (``c_x - x_bar``); zero when omitted.
    dv : ndarray, shape (l,), optional
        Mean of ``v``; zero when omitted.

    Returns
    -------
    ndarray, shape (n, n)
    """
    n = Mx.shape[0]
    A = np.eye(n) - K @ C
    E = A @ Mx @ A.T + K @ Mv @ K.T
    if dx is not None and dv is not None:
        cross = A @ np.outer(dx, dv) @ K.T
        E = E - cross - cross.T
    return symmetrize(E)


def affine_mse(K, C, Mx, Mv, dx=None, dv=None) -> float:
    """Trace of :func:`affine_error_moment` (same arguments).

    Parameters
    ----------
    K, C, Mx, Mv, dx, dv
        As for :func:`affine_error_moment`.
    """
    return float(np.trace(affine_error_moment(K, C, Mx, Mv, dx, dv)))


class WorstCase(NamedTuple):
    """Worst case over ``F_x x F_v`` of a fixed affine gain (derivation note, Theorem 1)."""

    value: float  #: worst-case MSE ``J(K)``
    state_shift: np.ndarray  #: shape (n,), ``c_x - x_bar``
    noise_shift: np.ndarray  #: shape (l,), ``c_v``
    state_cov: np.ndarray  #: shape (n, n), ``theta2^x P - dx dx^T``
    noise_cov: np.ndarray  #: shape (l, l), ``theta2^v R - dv dv^T``
    error_moment: np.ndarray  #: shape (n, n), ``E[(x - x_hat)(x - x_hat)^T]``


def worst_case(
    K: np.ndarray,
    P: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    state_set: MomentSet,
    noise_set: MomentSet,
    *,
    L_P: np.ndarray | None = None,
    L_R: np.ndarray | None = None,
) -> WorstCase:
    """Exact worst-case MSE of the gain ``K`` over the Gaussian, independent moment sets.

    ``J(K) = theta2^x ||(I-KC) L_P||_F^2 + theta2^v ||K L_R||_F^2
    + 2 sqrt(r_x r_v) ||L_P^T (I-KC)^T K L_R||_2`` with ``r = min(theta3, theta2)``
    (derivation note, Theorem 1). The maximiser has ``Sigma + delta delta^T = theta2 * nominal``
    and shifts ``delta_x = sqrt(r_x) L_P u``, ``delta_v = sqrt(r_v) L_R w`` along the top
    singular pair ``(u, w)`` of ``-L_P^T (I-KC)^T K L_R``; the shifts are returned as zeros when
    the MSE does not depend on them (``r_x r_v = 0`` or a zero singular value).

    Parameters
    ----------
    K : ndarray, shape (n, l)
    P : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    R : ndarray, shape (l, l)
    state_set, noise_set : MomentSet
    L_P, L_R : ndarray, optional
        Factors with ``L L^T = P`` (``R``); computed when omitted.

    Returns
    -------
    WorstCase
    """
    n = P.shape[0]
    L_P = psd_sqrt(P, factor=True) if L_P is None else L_P
    L_R = psd_sqrt(R, factor=True) if L_R is None else L_R
    t2x, t2v = state_set.theta2, noise_set.theta2
    rx, rv = effective_radius(state_set), effective_radius(noise_set)
    Phi_x = (np.eye(n) - K @ C) @ L_P
    Phi_v = -K @ L_R
    Q = Phi_x.T @ Phi_v
    U, sv, Vt = np.linalg.svd(Q)
    s = np.sqrt(rx * rv)
    sigma = float(sv[0]) if sv.size else 0.0
    base = t2x * float(np.sum(Phi_x**2)) + t2v * float(np.sum(Phi_v**2))
    value = base + 2.0 * s * sigma
    if s > 0.0 and sigma > 1e-14 * base:
        dx = np.sqrt(rx) * (L_P @ U[:, 0])
        dv = np.sqrt(rv) * (L_R @ Vt[0])
    else:
        dx = np.zeros(n)
        dv = np.zeros(R.shape[0])
    Mx, Mv = t2x * P, t2v * R
    E = affine_error_moment(K, C, Mx, Mv, dx, dv)
    return WorstCase(
        value=value,
        state_shift=dx,
        noise_shift=dv,
        state_cov=symmetrize(Mx - np.outer(dx, dx)),
        noise_cov=symmetrize(Mv - np.outer(dv, dv)),
        error_moment=E,
    )


def worst_case_mse(
    K: np.ndarray,
    P: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    state_set: MomentSet,
    noise_set: MomentSet,
    *,
    L_P: np.ndarray | None = None,
    L_R: np.ndarray | None = None,
) -> float:
    """``J(K)`` of :func:`worst_case` only (no best response), same arguments.

    Uses ``||(I-KC) L_P||_F^2 = tr((I-KC) P (I-KC)^T)`` and the spectral norm of the
    (factor-independent) cross matrix ``L_P^T (I-KC)^T K L_R`` (any factors with
    ``L L^T = P``, ``R``; computed when omitted).

    Parameters
    ----------
    K, P, C, R, state_set, noise_set, L_P, L_R
        As for :func:`worst_case`.
    """
    n = P.shape[0]
    A = np.eye(n) - K @ C
    base = float(state_set.theta2) * float(np.sum(A * (A @ P))) + float(noise_set.theta2) * float(np.sum(K * (K @ R)))
    s = np.sqrt(effective_radius(state_set) * effective_radius(noise_set))
    if s == 0.0:
        return base
    L_P = psd_sqrt(P, factor=True) if L_P is None else L_P
    L_R = psd_sqrt(R, factor=True) if L_R is None else L_R
    Q = L_P.T @ A.T @ K @ L_R
    return base + 2.0 * s * float(np.linalg.svd(Q, compute_uv=False)[0])
