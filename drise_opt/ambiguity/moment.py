"""Moment-based ambiguity set of the paper's Section 3 (Wang, Wu & Lim 2021)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._docs import fill_doc
from ._params import Param, ParamEquality, batch_size_of, check_range, real_param
from .protocol import AmbiguitySet, Moments, Nominal

__all__ = ["MomentSet"]


@dataclass(frozen=True, eq=False)
class MomentSet(ParamEquality, AmbiguitySet):
    """Moment-based ambiguity set around a nominal ``N(c_bar, P)``.

    The set holds every ``N(c, Sigma)`` with

    * ``(c - c_bar)^T P^{-1} (c - c_bar) <= theta3``                  (mean ellipsoid),
    * ``theta1 P <= Sigma + (c - c_bar)(c - c_bar)^T <= theta2 P``      (second moment bounds),

    as written for ``F_x`` and ``F_v`` in the paper's Section 3. It implements the
    :class:`~drise_opt.ambiguity.AmbiguitySet` protocol: :meth:`constraints` (the lifted
    description of the derivation note, Section 5) and :meth:`least_favourable_cov`
    (``theta2 N``, the Loewner-largest second moment, note Theorem 3).

    Parameters
    ----------
    theta1 : float or 1-D array
        Lower second-moment bound, ``0 <= theta1 <= 1``.
    theta2 : float or 1-D array
        Upper second-moment bound, ``theta2 >= 1`` (finite). The closed-form filters use
        ``Sigma = theta2 P`` (Algorithm 1, line 11).
    theta3 : float or 1-D array
        Radius of the mean ellipsoid, ``theta3 >= 0`` (finite).

    Notes
    -----
    A parameter given as a 1-D array holds one value per trial of a batch (see
    :attr:`batch_size`): the filters then evaluate every trial with its own value in one call.

    Examples
    --------
    >>> MomentSet(theta2=1.05).is_nominal
    False
    >>> MomentSet().is_nominal
    True
    >>> MomentSet(theta2=[1.0, 1.05, 1.1]).batch_size
    3
    """

    theta1: Param = 1.0
    theta2: Param = 1.0
    theta3: Param = 0.0

    def __post_init__(self) -> None:
        for name in ("theta1", "theta2", "theta3"):
            object.__setattr__(self, name, real_param(name, getattr(self, name)))
        t1, t2, t3 = np.asarray(self.theta1), np.asarray(self.theta2), np.asarray(self.theta3)
        check_range("theta1", self.theta1, (0.0 <= t1) & (t1 <= 1.0), "satisfy 0 <= theta1 <= 1")
        check_range("theta2", self.theta2, t2 >= 1.0, "satisfy theta2 >= 1")
        check_range("theta3", self.theta3, t3 >= 0.0, "satisfy theta3 >= 0")
        batch_size_of(self.theta1, self.theta2, self.theta3, names=("theta1", "theta2", "theta3"))

    @property
    def batch_size(self) -> int | None:
        """Number of trials when a parameter is per-trial (a 1-D array), else ``None``."""
        return batch_size_of(self.theta1, self.theta2, self.theta3)

    @property
    def is_nominal(self) -> bool:
        """True when the set holds only the nominal distribution (theta1 = theta2 = 1, theta3 = 0)."""
        return bool(
            np.all(np.asarray(self.theta1) == 1.0)
            and np.all(np.asarray(self.theta2) == 1.0)
            and np.all(np.asarray(self.theta3) == 0.0)
        )

    @property
    def has_mean_ball(self) -> bool:  # type: ignore[override]
        """True when members may shift their mean (``theta3 > 0``)."""
        return bool(np.any(np.asarray(self.theta3) > 0.0))

    def _scalars(self) -> tuple[float, float, float]:
        if self.batch_size is not None:
            from ..errors import ParameterRangeError

            raise ParameterRangeError(
                "a MomentSet with per-trial (1-D) parameters describes one set per trial; give "
                "the SDP one trial's set at a time"
            )
        return float(self.theta1), float(self.theta2), float(self.theta3)

    @fill_doc
    def constraints(self, moments: Moments, nominal: Nominal) -> list[Any]:
        """``theta1 N <= Sigma + D <= theta2 N``, ``D = N^{1/2} U N^{1/2}``, ``U >= 0``, ``tr U <= theta3``.

        ``D`` is the lifted shift moment (``delta delta^T`` relaxed; derivation note, eq. (5.4));
        without a shift (``moments.shift is None``) the bounds apply to ``Sigma``. Unit-free:
        ``nominal.scale`` is not needed.

        Parameters
        ----------
        {member_moments}
        """
        import cvxpy as cp

        t1, t2, t3 = self._scalars()
        N = nominal.matrix
        M = moments.cov
        cons = []
        if moments.shift is not None:
            U = cp.Variable(N.shape, PSD=True)
            cons += [moments.shift == nominal.sqrt @ U @ nominal.sqrt, cp.trace(U) <= t3]
            M = M + moments.shift
        cons.append(M << t2 * N)
        if t1 > 0.0:
            cons.append(M >> t1 * N)
        return cons

    @fill_doc
    def least_favourable_cov(self, nominal: np.ndarray, n: int | None = None) -> np.ndarray:
        """``theta2 N``: the Loewner-largest member, least favourable for every criterion here.

        Parameters
        ----------
        {least_favourable}
        """
        _, t2, _ = self._scalars()
        return t2 * np.asarray(nominal, dtype=float)
