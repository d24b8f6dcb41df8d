"""Noise-centric ambiguity: sets on the process- and measurement-noise covariances.

After Jang, Hakobyan & Yang ("Distributionally robust Kalman filter", 2025): instead of a ball
around the predicted state (which may contain priors the dynamics cannot produce), the adversary
picks the process-noise covariance ``Sigma_w`` in a set around ``Q`` and the measurement-noise
covariance ``Sigma_v`` in a set around ``R``; the prior is then what the dynamics make of them,

    P^-_k = A P_{k-1} A^T + Sigma_w,        y_k = C x_k + v_k,  Cov v_k = Sigma_v.

Each of the two sets is any :class:`~drise_opt.ambiguity.AmbiguitySet` (a moment set ``Sigma <=
theta2 N``, a Wasserstein ball, whose covariance part is the Gelbrich ball
``G(Sigma, N) <= radius``, or a user's set); the noise means are known (zero), so a set's mean ball
is not used: :meth:`NoiseCentricSet.constraints` describes the members by their covariance alone.
The optimisation problems (per step and stationary) are in :mod:`drise_opt.sdp.stationary`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ParameterRangeError
from .moment import MomentSet
from .protocol import AmbiguitySet, Moments, Nominal, check_set

__all__ = ["NoiseCentricSet"]


@dataclass(frozen=True)
class NoiseCentricSet:
    """Independent ambiguity sets on ``Cov w`` (around ``Q``) and ``Cov v`` (around ``R``).

    Parameters
    ----------
    process : AmbiguitySet
        Set of process-noise covariances around the nominal ``Q`` (default: ``Q`` only).
    measurement : AmbiguitySet
        Set of measurement-noise covariances around the nominal ``R`` (default: ``R`` only).

    Notes
    -----
    Both must have scalar parameters (one set, not one per trial).

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt.ambiguity import MomentSet, WassersteinSet
    >>> s = NoiseCentricSet(MomentSet(theta2=1.2), MomentSet(theta2=1.1))
    >>> [M.tolist() for M in s.loewner_largest(np.eye(1), np.eye(1))]
    [[[1.2]], [[1.1]]]
    >>> NoiseCentricSet(WassersteinSet(0.1)).loewner_largest(np.eye(1), np.eye(1)) is None
    True
    """

    process: AmbiguitySet = field(default_factory=MomentSet)
    measurement: AmbiguitySet = field(default_factory=MomentSet)

    def __post_init__(self) -> None:
        for name in ("process", "measurement"):
            s = check_set(name, getattr(self, name))
            if s.batch_size is not None:
                raise ParameterRangeError(
                    f"{name} must have scalar parameters (a NoiseCentricSet is one pair of sets; build one per trial)"
                )

    @property
    def is_nominal(self) -> bool:
        """True when both sets hold only their nominal covariance."""
        return bool(self.process.is_nominal and self.measurement.is_nominal)

    def constraints(self, Sw: Any, Sv: Any, Nw: Nominal, Nv: Nominal) -> list[Any]:
        """The two sets as cvxpy constraints on the covariances ``Sw``, ``Sv`` (mean-free members).

        Parameters
        ----------
        Sw, Sv : cvxpy expressions, shapes (n, n) and (l, l)
            Process- and measurement-noise covariances, in the units of ``Nw`` and ``Nv``.
        Nw, Nv : Nominal
            ``Q`` and ``R`` (scaled, with their scale).
        """
        return list(self.process.constraints(Moments(Sw), Nw)) + list(self.measurement.constraints(Moments(Sv), Nv))

    def loewner_largest(self, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The Loewner-largest members ``(theta2^w Q, theta2^v R)`` when both sets are moment sets.

        The filtered and the predicted covariances are monotone in ``(Sigma_w, Sigma_v)``, so such a
        pair is least favourable at every step and in the stationary problem (note, Section 4). Other
        sets (a Gelbrich ball has no largest member) give ``None``: the SDPs answer.

        Parameters
        ----------
        Q, R : ndarray
            Nominal process- and measurement-noise covariances.
        """
        if type(self.process) is MomentSet and type(self.measurement) is MomentSet:
            return (
                self.process.least_favourable_cov(np.asarray(Q, float)),
                self.measurement.least_favourable_cov(np.asarray(R, float)),
            )
        return None

    def largest_trace_process(self, Q: np.ndarray) -> np.ndarray:
        """The member of the process set of largest trace, from the set's closed form.

        It is the prediction's worst case when no measurement is used.

        Parameters
        ----------
        Q : ndarray, shape (n, n)
            Nominal process-noise covariance.
        """
        V = self.process.least_favourable_cov(np.asarray(Q, float))
        if V is None:
            raise ParameterRangeError(
                f"{type(self.process).__name__} has no closed-form largest-trace member (needed for a step "
                f"without measurements)"
            )
        return np.asarray(V, dtype=float)
