"""Validation and numpy preprocessing of the one-step min-max data (P, C, R, G).

Everything that cvxpy must not compute itself (products of two data matrices would break DPP)
is computed here: a factor ``L_P`` of ``P`` (``P = L_P L_P^T``), ``C L_P``, a Cholesky factor
``L_R`` of ``R``, ``F = C G`` and the effective shift radii of the two moment sets. The data
are put into balanced units first (per state, measurement and unknown-input component; see
:class:`SdpData`): each is an exact change of units, so the SDPs solve the caller's problem, but
their data no longer depend on the units the caller chose (``C`` in km or mm, ``R`` of 1e-12
or 1e12), which keeps them well conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..ambiguity.moment import MomentSet
from ..errors import (
    DimensionError,
    NotPositiveDefiniteError,
    NotPSDError,
    RankConditionError,
    SymmetryError,
)
from ..linalg import check_shape, check_symmetric_psd, psd_sqrt, symmetrize

if TYPE_CHECKING:
    from typing_extensions import TypeIs

__all__ = ["RANK_TOL", "SdpData", "check_moment_set", "effective_radius", "is_moment_set", "prepare_data"]

#: Relative tolerance on the singular values of ``C G`` for the rank condition rank(C G) = p.
RANK_TOL: float = 1e-9


@dataclass(frozen=True)
class SdpData:
    """Validated data of one min-max problem, in balanced units (what the SDPs see).

    The caller's data are put into balanced units by diagonal changes of units, each an exact
    equivalence of the estimation problem (derivation note, Section 7, "Balancing"):

    * measurements ``y_b = y / tau`` with ``tau_j = sqrt(R_jj)``: ``C -> C / tau``,
      ``R -> R / (tau tau^T)`` (unit diagonal);
    * states ``x_b = x / sigma`` with ``sigma_i = sqrt(P_ii)`` (a component with ``P_ii = 0`` gets
      the root mean of the positive ``P_ii``): ``P`` gets a unit diagonal, ``C -> C sigma``,
      ``G -> G / sigma``; the MSE in the caller's units is ``sum_i sigma_i^2 E_ii``, i.e. the
      weighted trace ``scale * sum_i weights_i E_ii`` of the balanced error moment ``E``;
    * unknown inputs ``d_b = d * nu``: the columns of ``G`` (and ``F = C G``) are divided by
      ``nu_k``, the norm of the whitened column ``L_R^{-1} F_k`` (the constraint
      ``(I - K C) G = 0`` does not change).

    A gain ``K_b`` in balanced units is ``K = sigma K_b / tau`` in the caller's
    (:meth:`caller_gain`); covariances map as ``sigma S sigma^T`` and ``tau S tau^T``.

    Attributes
    ----------
    P : ndarray, shape (n, n)
        Balanced prior covariance (unit diagonal where ``P_ii > 0``).
    C : ndarray, shape (l, n)
        Balanced measurement matrix ``C sigma / tau``.
    R : ndarray, shape (l, l)
        Balanced noise covariance (unit diagonal).
    G : ndarray, shape (n, p)
        Balanced unknown-input direction (``p = 0`` when absent).
    L_P : ndarray, shape (n, n)
        Factor with ``L_P L_P^T = P`` (balanced): the symmetric square root ``P^{1/2}`` (unique
        and continuous in ``P``, unlike an eigenvector factor ``U diag(sqrt(lam))``, whose column
        signs can flip under a rounding-level change of ``P`` and change the solver's path).
    CL : ndarray, shape (l, n)
        ``C @ L_P`` (balanced).
    L_R : ndarray, shape (l, l)
        Lower Cholesky factor of the balanced ``R``.
    F : ndarray, shape (l, p)
        ``C @ G`` (balanced).
    scale : float
        Value unit: the caller's MSE is ``scale`` times the weighted balanced one
        (``mean(sigma^2)``, i.e. ``tr P / n`` when every ``P_ii > 0``).
    weights : ndarray, shape (n,)
        ``sigma^2 / scale`` (mean 1): the objective weights of the state components.
    state_units, meas_units, input_units : ndarray, shapes (n,), (l,), (p,)
        ``sigma``, ``tau`` and ``nu``.
    caller : tuple of ndarray
        ``(P, C, R, G)`` as given (``G`` of shape (n, 0) when absent).
    """

    P: np.ndarray
    C: np.ndarray
    R: np.ndarray
    G: np.ndarray
    L_P: np.ndarray
    CL: np.ndarray
    L_R: np.ndarray
    F: np.ndarray
    scale: float
    weights: np.ndarray
    state_units: np.ndarray
    meas_units: np.ndarray
    input_units: np.ndarray
    caller: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

    @property
    def n(self) -> int:
        return self.P.shape[0]

    @property
    def l(self) -> int:  # noqa: E743 - the paper's measurement dimension
        return self.R.shape[0]

    @property
    def p(self) -> int:
        return self.G.shape[1]

    def caller_gain(self, K: np.ndarray) -> np.ndarray:
        """A balanced gain ``K_b`` in the caller's units, ``sigma K_b / tau``."""
        return (self.state_units[:, None] * K) / self.meas_units[None, :]

    def caller_state_cov(self, S: np.ndarray) -> np.ndarray:
        """A balanced state covariance in the caller's units, ``sigma S sigma^T``."""
        s = self.state_units
        return s[:, None] * S * s[None, :]

    def caller_noise_cov(self, S: np.ndarray) -> np.ndarray:
        """A balanced noise covariance in the caller's units, ``tau S tau^T``."""
        t = self.meas_units
        return t[:, None] * S * t[None, :]

    def caller_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """Factors ``(L_P, L_R)`` of the caller's ``P`` and ``R`` (``L_R`` lower triangular)."""
        return self.state_units[:, None] * self.L_P, self.meas_units[:, None] * self.L_R

    def weighted_trace(self, E: np.ndarray) -> float:
        """The caller's MSE ``scale * sum_i weights_i E_ii`` of a balanced error moment ``E``."""
        return self.scale * float(np.dot(self.weights, np.diag(E)))


def effective_radius(ms: MomentSet) -> float:
    """Radius ``r = min(theta3, theta2)`` of the attainable mean shifts of a moment set.

    A member ``N(c, Sigma)`` has ``(c - c_bar)(c - c_bar)^T <= Sigma + (c - c_bar)(c - c_bar)^T
    <= theta2 P``, hence ``(c - c_bar)^T P^+ (c - c_bar) <= theta2`` on top of the ellipsoid
    bound ``theta3`` (derivation note, Section 2). Only ``r`` matters for the worst case.

    Parameters
    ----------
    ms : MomentSet
        A set with scalar parameters.
    """
    return float(min(ms.theta3, ms.theta2))


def is_moment_set(s: object) -> TypeIs[MomentSet]:
    """True when ``s`` is described by :class:`~drise_opt.MomentSet` itself (the closed forms and
    the DPP problems apply): a ``MomentSet`` or a subclass that passes
    :func:`~drise_opt.ambiguity.protocol.check_set` without redefining ``constraints``."""
    if not isinstance(s, MomentSet):
        return False
    return next(c for c in type(s).__mro__ if "constraints" in c.__dict__) is MomentSet


def check_moment_set(name: str, ms: object) -> MomentSet:
    """Return ``ms`` if it is described as a :class:`~drise_opt.MomentSet`; else raise
    :class:`~drise_opt.errors.AmbiguitySetError` (a ``TypeError``) naming ``name``."""
    from ..ambiguity.protocol import check_set
    from ..errors import AmbiguitySetError

    check_set(name, ms)
    if not is_moment_set(ms):
        raise AmbiguitySetError(f"{name} must be a drise_opt.MomentSet here, got {type(ms).__name__}")
    return ms


def _as_matrix(name: str, X: object) -> np.ndarray:
    A = np.asarray(X, dtype=float)
    if A.ndim != 2:
        raise DimensionError(f"{name} must be a 2-D array, got {A.ndim}-D with shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise DimensionError(f"{name} contains NaN or inf")
    return A


def prepare_data(
    P: object,
    C: object,
    R: object,
    G: object | None = None,
    *,
    n: int | None = None,
    l: int | None = None,
    p: int | None = None,
    balance: bool = True,
) -> SdpData:
    """Validate ``(P, C, R, G)`` and compute the DPP parameters of the SDPs.

    Parameters
    ----------
    P : array_like, shape (n, n)
        Nominal prior covariance, symmetric positive semidefinite.
    C : array_like, shape (l, n)
        Measurement matrix.
    R : array_like, shape (l, l)
        Nominal measurement-noise covariance, symmetric positive definite.
    G : array_like, shape (n, p), optional
        Unknown-input direction; ``rank(C G) = p`` is required (Assumption 2). ``None`` or an
        ``(n, 0)`` array means no unknown input.
    n, l, p : int, optional
        Expected dimensions (those of a built problem); inferred from the data when omitted.
    balance : bool
        Put the data into balanced units (see :class:`SdpData`); ``False`` uses one scalar unit
        ``sqrt((tr P + tr R) / (n + l))`` for states and measurements (the former scaling, for
        comparisons; weights are then all 1).

    Returns
    -------
    SdpData

    Raises
    ------
    DimensionError
        A shape does not match (the message names the argument, expected and actual shape).
    SymmetryError, NotPSDError, NotPositiveDefiniteError
        ``P`` is not symmetric PSD or ``R`` is not symmetric positive definite.
    RankConditionError
        ``rank(C @ G) < p``.
    """
    P = _as_matrix("P", P)
    C = _as_matrix("C", C)
    R = _as_matrix("R", R)
    n = P.shape[0] if n is None else n
    l = R.shape[0] if l is None else l
    check_shape("P", P, (n, n))
    check_shape("R", R, (l, l))
    check_shape("C", C, (l, n))
    if G is None:
        G = np.zeros((n, 0))
    G = np.asarray(G, dtype=float)
    if G.ndim == 1:
        raise DimensionError(f"G must be a 2-D array of shape (n, p), got 1-D with shape {G.shape}")
    G = _as_matrix("G", G)
    p = G.shape[1] if p is None else p
    check_shape("G", G, (n, p))
    if p > l:
        raise RankConditionError(f"rank(C @ G) = p needs p <= l, got p = {p} > l = {l}")
    dP, dR = np.diag(P), np.diag(R)
    if np.any(dP < 0.0):
        i = int(np.argmax(dP < 0.0))
        raise NotPSDError(f"P must be positive semidefinite, got diagonal entry P[{i}, {i}] = {dP[i]:.3g}")
    if np.any(dR <= 0.0):
        j = int(np.argmax(dR <= 0.0))
        raise NotPositiveDefiniteError(f"R must be positive definite, got diagonal entry R[{j}, {j}] = {dR[j]:.3g}")
    # symmetry and definiteness are checked on the matrices scaled to unit diagonal
    # (X_ij / sqrt(X_ii X_jj)), which do not depend on the caller's units: an eigenvalue test on
    # P or R themselves would reject a valid R of entries 1e-6 and 1e6 as "not definite"
    pos = dP > 0.0
    rp = np.sqrt(np.where(pos, dP, 1.0))
    for name, X, r, definite in (("P", P, rp, False), ("R", R, np.sqrt(dR), True)):
        try:
            check_symmetric_psd(name, X / np.outer(r, r), definite=definite)
        except (SymmetryError, NotPSDError) as exc:
            raise type(exc)(
                f"{exc} (checked on {name} scaled to unit diagonal, {name}_ij / sqrt({name}_ii {name}_jj))"
            ) from None

    F = C @ G
    if p:
        sv = np.linalg.svd(F, compute_uv=False)
        if sv[-1] <= RANK_TOL * max(sv[0], np.finfo(float).tiny):
            rank = int(np.count_nonzero(sv > RANK_TOL * max(sv[0], np.finfo(float).tiny)))
            raise RankConditionError(
                f"C @ G must have full column rank p = {p} (Assumption 2), got rank {rank} "
                f"(singular values {np.array2string(sv, precision=3)})"
            )

    P, R = symmetrize(P), symmetrize(R)
    dP = np.diag(P).copy()
    positive = dP > 0.0
    if balance:
        fill = float(np.sqrt(np.mean(dP[positive]))) if positive.any() else 1.0
        sigma = np.where(positive, np.sqrt(np.where(positive, dP, 1.0)), fill)
        tau = np.sqrt(np.diag(R))
    else:  # one scalar unit for everything (the balancing is off; kept for comparisons)
        unit = float(np.sqrt((np.trace(P) + np.trace(R)) / (n + l)))
        sigma, tau = np.full(n, unit), np.full(l, unit)
    Pb = P / np.outer(sigma, sigma)
    Rb = R / np.outer(tau, tau)
    Cb = (C / tau[:, None]) * sigma[None, :]
    # with one scalar unit, G is left as it is (the constraint K C G = G does not change)
    Gb = G / sigma[:, None] if balance else G.copy()
    L_P = psd_sqrt(Pb)
    L_R = np.linalg.cholesky(Rb)
    Fb = Cb @ Gb
    if p and balance:
        nu = np.linalg.norm(np.linalg.solve(L_R, Fb), axis=0)
        Gb, Fb = Gb / nu, Fb / nu
    else:
        nu = np.ones(p)
    sq = sigma**2
    scale = float(np.mean(sq))
    return SdpData(
        P=Pb,
        C=Cb,
        R=Rb,
        G=Gb,
        L_P=L_P,
        CL=Cb @ L_P,
        L_R=L_R,
        F=Fb,
        scale=scale,
        weights=sq / scale,
        state_units=sigma,
        meas_units=tau,
        input_units=nu,
        caller=(P, C.copy(), R, G.copy()),
    )
