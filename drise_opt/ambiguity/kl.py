"""Relative-entropy (KL) ambiguity set of one model increment (Levy & Nikoukhah, IEEE TAC 2013).

Derivations in ``papers/derivations/wasserstein_kl.md`` (sections K1-K4, "note K...").

At each step the true model increment may be any density whose relative entropy from the nominal
Gaussian one is at most the tolerance ``c`` (nats per step). The least-favourable model tilts the
nominal conditional density of the state, ``N(x^-, P)``, by ``exp(theta ||x - x^-||^2 / 2)``; its
covariance is

    V = (P^{-1} - theta I)^{-1} = P (I - theta P)^{-1},       0 <= theta < 1 / lambda_max(P),

and ``theta`` is the root of ``gamma(P, theta) = c`` with the divergence of ``N(0, V)`` from
``N(0, P)`` (note K2, eq. (K2.2)):

    gamma(P, theta) = 1/2 [ tr((I - theta P)^{-1} - I) + log det(I - theta P) ]
                    = 1/2 sum_i h(theta p_i),   h(u) = u / (1 - u) + log(1 - u),

``p_i`` the eigenvalues of ``P``. ``gamma`` increases from 0 (``theta = 0``) to ``+inf``
(``theta -> 1 / lambda_max``), so the root is unique; it is found by bisection.
"""

from __future__ import annotations

import math
from dataclasses import InitVar, dataclass
from typing import Any, NamedTuple

import numpy as np

from .._docs import fill_doc
from ..errors import DimensionError, NumericalError, ParameterRangeError
from ..linalg import check_symmetric_psd, symmetrize
from ._params import Param, ParamEquality, batch_size_of, check_range, real_param
from .protocol import AmbiguitySet, Moments, Nominal

__all__ = [
    "KLSet",
    "KLLeastFavourable",
    "tilt_divergence",
    "gaussian_kl",
    "risk_sensitivity",
    "tilted_covariance",
    "theta_from_eigenvalues",
]

#: How a tolerance may be given (see :class:`KLSet`).
CONVENTIONS = ("gaussian", "unhalved")
#: Bisection stops when the bracket of ``t = theta lambda_max`` is this small relative to ``t``.
BISECTION_RTOL: float = 4 * np.finfo(float).eps
#: Iteration cap of the bisection (each halves the bracket).
BISECTION_MAX_ITER: int = 400
#: Smallest ``1 - theta lambda_max(P)`` the tilt accepts. ``V = P (I - theta P)^{-1}`` has relative
#: error about ``eps / (1 - theta lambda_max)``; at a tolerance ``c`` the margin is about ``k / (2 c)``
#: (``k`` the multiplicity of ``lambda_max``), so tolerances up to about ``5e7`` are resolved, while
#: beyond ~``1e15`` the margin rounds away and ``V`` comes out negative definite or infinite.
TILT_MARGIN: float = 1e-8


@dataclass(frozen=True, eq=False)
class KLSet(ParamEquality, AmbiguitySet):
    """Relative-entropy ball of one model increment (Levy & Nikoukhah 2013).

    Parameters
    ----------
    tolerance : float
        ``c >= 0`` (finite), the largest relative entropy (nats) of the true model increment
        from the nominal one at each step. ``tolerance = 0`` is the nominal model: the filter is
        the Kalman filter.
    convention : {"gaussian", "unhalved"}
        How ``tolerance`` is to be read (not stored: :attr:`tolerance` is always ``c``).
        ``"gaussian"`` (default): ``c`` bounds the Gaussian relative entropy *with* its factor
        1/2, ``1/2 [tr(P^{-1} V) - n - ln det(P^{-1} V)] <= c`` (note K2, eq. (K2.2)).
        ``"unhalved"``: the number given bounds the bracket *without* the 1/2, as reference codes
        that drop the factor do (the issue reports this of Zorzi's KL code); it is halved, so
        ``KLSet(2 c, convention="unhalved") == KLSet(c)``. Always say which one a number uses.

    Notes
    -----
    Conventions (the factor 1/2): with the 1/2 (ours) the tolerance is a relative entropy in nats,
    in the closed form and in :meth:`constraints` (what the SDPs see) alike; a code whose tolerance
    ``c'`` bounds the unhalved bracket ``tr(P^{-1} V) - n - ln det(P^{-1} V)`` (Zorzi's KL reference
    code, as the issue found by running it) has ``c' = 2 c`` for the same ball. Checked by
    ``tests/test_ambiguity_conventions.py`` and ``tests/test_kl.py`` (the SDP's largest-trace member
    has KL ``= c`` with the 1/2).

    Which saddle (``papers/derivations/wasserstein_kl.md``, K5): the filters built on this set
    (:class:`~drise_opt.KLRobustKalmanFilter`, KL-DRISE) tilt the *prior*, Levy & Nikoukhah's
    (2013) robust time update; a KL ball on the joint law of ``(x_k, y_k)`` instead has the
    nominal Kalman gain as its min-max gain and a tilted posterior (measured with the SDP).

    As an :class:`~drise_opt.ambiguity.AmbiguitySet` the set is the Gaussian relative-entropy
    ball ``KL(N(m + delta, Sigma) || N(m, N)) <= c`` around whichever nominal it is given (a mean
    ball included). Its :meth:`least_favourable_cov` is the tilt ``N (I - theta N)^{-1}`` (the
    largest-trace member, Levy & Nikoukhah's least-favourable prior, note K1) or, for a joint
    nominal of ``(x, y)``, the same tilt of the posterior covariance with the measurement's law
    unchanged (the static saddle point of Levy & Nikoukhah 2004).

    Examples
    --------
    >>> import numpy as np
    >>> lf = KLSet(0.1).least_favourable(np.diag([1.0, 2.0]))
    >>> bool(abs(tilt_divergence(np.diag([1.0, 2.0]), lf.theta) - 0.1) < 1e-12)
    True
    >>> bool(np.all(np.diag(lf.covariance) > [1.0, 2.0]))     # V = P (I - theta P)^{-1} > P
    True
    """

    tolerance: Param = 0.0
    convention: InitVar[str] = "gaussian"

    #: The Gaussian relative entropy charges a mean shift ``delta^T N^{-1} delta / 2``.
    has_mean_ball = True

    def __post_init__(self, convention: str) -> None:
        if convention not in CONVENTIONS:
            raise ParameterRangeError(f"convention must be one of {CONVENTIONS}, got {convention!r}")
        c = real_param("tolerance", self.tolerance)
        check_range("tolerance", c, np.asarray(c) >= 0.0, "satisfy tolerance >= 0")
        if convention == "unhalved":
            c = c / 2.0
            if isinstance(c, np.ndarray):
                c.setflags(write=False)
        object.__setattr__(self, "tolerance", c)

    def _values(self) -> tuple[Any, ...]:
        return (self.tolerance if np.ndim(self.tolerance) == 0 else tuple(np.asarray(self.tolerance).tolist()),)

    def _scalar(self) -> float:
        if self.batch_size is not None:
            raise ParameterRangeError(
                "a KLSet with per-trial tolerances describes one ball per trial; give the SDP one trial's set at a time"
            )
        return float(self.tolerance)

    @fill_doc
    def constraints(self, moments: Moments, nominal: Nominal) -> list[Any]:
        """``1/2 [tr(N^{-1} (Sigma + D)) - d + ln det N - ln det Sigma] <= c`` (needs ``N`` definite).

        ``D`` is the lifted shift moment (the mean term ``delta^T N^{-1} delta``); unit-free.

        Parameters
        ----------
        {member_moments}
        """
        import cvxpy as cp

        c = self._scalar()
        Ni = nominal.inv
        M = moments.cov if moments.shift is None else moments.cov + moments.shift
        d = nominal.d
        return [cp.trace(Ni @ M) - cp.log_det(moments.cov) <= 2.0 * c + d - nominal.logdet]

    @fill_doc
    def least_favourable_cov(self, nominal: np.ndarray, n: int | None = None) -> np.ndarray:
        """The tilt ``N (I - theta N)^{-1}`` (``n=None``) or, for a joint nominal, the posterior tilt.

        With ``n``: ``K0 = N_xy N_yy^{-1}``, ``P = N_xx - K0 N_yx`` and ``V = P (I - theta P)^{-1}``
        with ``gamma(P, theta) = c``; the member is ``N`` with ``N_xx`` replaced by
        ``N_xx + V - P`` (same gain, same law of ``y``). It satisfies the optimality condition
        ``[I, -K0]^T [I, -K0] = theta (N^{-1} - Sigma^{-1})`` of the concave max-min problem.

        Parameters
        ----------
        {least_favourable}
        """
        c = self._scalar()
        N = _check_cov("nominal", nominal)
        if n is None:
            return self.least_favourable(N).covariance
        Syy = N[n:, n:]
        K0 = np.linalg.solve(Syy, N[n:, :n]).T
        P = symmetrize(N[:n, :n] - K0 @ N[n:, :n])
        V = KLSet(c).least_favourable(P).covariance
        out = N.copy()
        out[:n, :n] = N[:n, :n] + V - P
        return symmetrize(out)

    @property
    def batch_size(self) -> int | None:
        """Number of trials when ``tolerance`` is a per-trial array, else ``None``."""
        return batch_size_of(self.tolerance)

    def _scalar_tolerance(self) -> float:
        if self.batch_size is not None:
            raise ParameterRangeError(
                "a KLSet with per-trial tolerances describes one ball per trial; give it one trial's set at a time"
            )
        return float(self.tolerance)

    @property
    def is_nominal(self) -> bool:
        """True when the ball holds only the nominal model (``tolerance = 0``)."""
        return bool(np.all(np.asarray(self.tolerance) == 0.0))

    def least_favourable(self, P: np.ndarray) -> KLLeastFavourable:
        """Risk-sensitivity parameter and least-favourable covariance for the nominal ``P``.

        Parameters
        ----------
        P : ndarray, shape (n, n)
            Nominal (predicted) error covariance, symmetric PSD.
        """
        P = _check_cov("P", P)
        theta, iterations = risk_sensitivity(P, self._scalar_tolerance())
        V = tilted_covariance(P, theta)
        return KLLeastFavourable(theta, V, tilt_divergence(P, theta), iterations)


class KLLeastFavourable(NamedTuple):
    """Output of :meth:`KLSet.least_favourable`."""

    theta: float  #: risk-sensitivity parameter, ``0 <= theta < 1 / lambda_max(P)``
    covariance: np.ndarray  #: (n, n) ``V = (P^{-1} - theta I)^{-1}``
    divergence: float  #: ``gamma(P, theta)`` (equals the tolerance to round-off when P != 0)
    iterations: int  #: bisection iterations


def _check_cov(name: str, P: np.ndarray) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise DimensionError(f"{name} must be a square 2-D array of shape (n, n), got shape {P.shape}")
    check_symmetric_psd(name, P)
    return symmetrize(P)


def _h(u: np.ndarray) -> np.ndarray:
    """``u / (1 - u) + log(1 - u)`` for ``0 <= u < 1``, accurate for small ``u``.

    When every ``u < 1e-2`` the series ``sum_{k >= 2} (1 - 1/k) u^k`` (to ``u^9``, relative error
    below ``1e-16``) avoids the cancellation of the two terms; otherwise the direct formula is used
    for all entries (its absolute error ``~eps u`` on small entries is negligible next to the
    largest one, ``>= 5e-5``).
    """
    u = np.asarray(u, dtype=float)
    if u.size and u.max() >= 1e-2:
        return u / (1.0 - u) + np.log1p(-u)
    acc = np.zeros_like(u)
    for k in range(9, 1, -1):
        acc = (acc + (1.0 - 1.0 / k)) * u
    return acc * u


def _divergence_eig(p: np.ndarray, theta: float) -> float:
    return 0.5 * float(np.sum(_h(theta * p)))


def tilt_divergence(P: np.ndarray, theta: float) -> float:
    """``gamma(P, theta)``: relative entropy of ``N(0, P (I - theta P)^{-1})`` from ``N(0, P)`` (eq. (K2.2)).

    Parameters
    ----------
    P : ndarray, shape (n, n)
        Symmetric PSD.
    theta : float
        ``0 <= theta < 1 / lambda_max(P)``.
    """
    p = np.clip(np.linalg.eigvalsh(symmetrize(np.asarray(P, dtype=float))), 0.0, None)
    if theta < 0.0 or (p.size and theta * p[-1] >= 1.0):
        raise ParameterRangeError(
            f"theta must satisfy 0 <= theta < 1 / lambda_max(P) = "
            f"{1.0 / p[-1] if p[-1] > 0 else math.inf:.6g}, got {theta}"
        )
    return _divergence_eig(p, theta)


def gaussian_kl(V: np.ndarray, P: np.ndarray) -> float:
    """``KL(N(0, V) || N(0, P)) = 1/2 [tr(P^{-1} V) - n + log det P - log det V]`` (both definite).

    The general Gaussian formula (used as an independent check of :func:`tilt_divergence`).
    """
    n = P.shape[0]
    sP, ldP = np.linalg.slogdet(P)
    sV, ldV = np.linalg.slogdet(V)
    if sP <= 0 or sV <= 0:
        raise ParameterRangeError("gaussian_kl needs positive definite V and P")
    return 0.5 * float(np.trace(np.linalg.solve(P, V)) - n + ldP - ldV)


def risk_sensitivity(P: np.ndarray, tolerance: float) -> tuple[float, int]:
    """Root ``theta`` of ``gamma(P, theta) = tolerance`` by bisection, and the iterations used.

    Bisection on ``t = theta lambda_max(P)`` in ``[0, 1)`` (``gamma`` is increasing in ``t`` and
    infinite at 1) until the bracket is below ``4 eps t``. ``tolerance = 0`` or ``P = 0`` gives
    ``theta = 0`` (for ``P = 0`` the nominal is a point mass and the only model at finite
    relative entropy from it is itself).

    Examples
    --------
    >>> import numpy as np
    >>> theta, _ = risk_sensitivity(np.eye(1), 0.5 * (1.0 - math.log(2.0)))   # h(1/2) / 2
    >>> round(theta, 12)
    0.5
    """
    P = _check_cov("P", P)
    c = KLSet(tolerance)._scalar_tolerance()
    return theta_from_eigenvalues(np.linalg.eigvalsh(P), c)


def theta_from_eigenvalues(p: np.ndarray, tolerance: float) -> tuple[float, int]:
    """:func:`risk_sensitivity` from the eigenvalues ``p`` of ``P`` (no validation; negatives read as 0).

    Parameters
    ----------
    p : ndarray, shape (n,)
        Eigenvalues of the nominal covariance.
    tolerance : float
        ``c >= 0``.

    Raises
    ------
    NumericalError
        When ``1 - theta lambda_max`` is below :data:`TILT_MARGIN` (a tolerance too large to resolve).
    """
    p = np.clip(np.asarray(p, dtype=float), 0.0, None)
    c = float(tolerance)
    if c == 0.0 or p.size == 0 or p.max() == 0.0:
        return 0.0, 0
    pmax = float(p.max())
    q = p / pmax
    lo, hi = 0.0, 1.0  # gamma(lo) < c <= gamma(hi) = inf
    it = 0
    for it in range(1, BISECTION_MAX_ITER + 1):  # noqa: B007 - the count is returned after the loop
        mid = 0.5 * (lo + hi)
        if _divergence_eig(q, mid) < c:
            lo = mid
        else:
            hi = mid
        if hi - lo <= BISECTION_RTOL * hi:
            break
    t = 0.5 * (lo + hi)
    if not 1.0 - t >= TILT_MARGIN:
        raise NumericalError(
            f"tolerance c = {c:.6g} is too large for double precision: the least-favourable tilt needs "
            f"1 - theta lambda_max(P) = {1.0 - t:.3g} (about 1 / (2 c)), below the resolvable {TILT_MARGIN:g}, "
            f"so V = P (I - theta P)^(-1) cannot be computed (it would come out negative definite or infinite); "
            f"tolerances up to about {0.5 / TILT_MARGIN:.0e} nats are resolved"
        )
    return t / pmax, it


def tilted_covariance(P: np.ndarray, theta: float) -> np.ndarray:
    """``V = (P^{-1} - theta I)^{-1} = P (I - theta P)^{-1}`` (eigendecomposition; singular ``P`` allowed)."""
    lam, U = np.linalg.eigh(symmetrize(np.asarray(P, dtype=float)))
    lam = np.clip(lam, 0.0, None)
    if theta < 0.0 or (lam.size and theta * lam[-1] >= 1.0):
        raise ParameterRangeError(f"theta must satisfy 0 <= theta < 1 / lambda_max(P), got {theta}")
    return symmetrize((U * (lam / (1.0 - theta * lam))) @ U.T)
