"""The noise-centric robust filter: least-favourable noise covariances by SDP at every step.

After Jang, Hakobyan & Yang ("Distributionally robust Kalman filter", 2025), extended here to
unknown inputs. With :class:`~drise_opt.ambiguity.NoiseCentricSet` ``sets`` (a set around ``Q``
and one around ``R``), step ``k`` solves :meth:`drise_opt.sdp.stationary.NoiseCentricSDP.step` for
``A P_{k-1} A^T`` and updates with the minimum-variance gain of the least-favourable pair
``(Sigma_w*, Sigma_v*)``:

    P^-* = A P_{k-1} A^T + Sigma_w*,   x = x^- + K (y - C x^-),   P = (I - K C) P^-* (I - K C)^T + K Sigma_v* K^T,

``K`` unbiased (``(I - K C) G = 0``) when the system has an unknown input, and then ``d``, ``P^d``
are Algorithm 1's Steps 2-3 (lines 3-6) on the least-favourable prior and noise.

The engine's prediction gives ``A P A^T + Q``; the update takes ``A P A^T`` back as ``P^- - Q``.
With moment sets the pair is the Loewner-largest ``(theta2^w Q, theta2^v R)`` (no SDP). Missing
rows: the problem of the observed rows; none observed: ``x^-`` and ``A P A^T`` plus the
largest-trace member of the process set.

:func:`~drise_opt.filters.steady_state.steady_state` of this filter is the *stationary SDP*
(:meth:`~drise_opt.sdp.stationary.NoiseCentricSDP.stationary`); ``solver="fixed-point"`` iterates
the per-step problem instead. The two agree for moment sets (and scalar Gelbrich balls) and differ
for Gelbrich balls on matrices, also inside the papers' convergence bounds: the per-step adversary
maximises one step's trace, the stationary one the stationary trace (``papers/steady_state/README.md``;
``papers/derivations/steady_state.md``, Section 5).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..ambiguity.noise import NoiseCentricSet
from ..errors import ParameterRangeError
from ..linalg import symmetrize
from ..systems import LTVSystem
from .common import StepMatrices
from .engine import FilterKernel
from .estimators import Estimator
from .result import StepOutput
from .sdp_robust import gain_output

__all__ = ["NoiseCentricFilter", "noise_centric_update"]


def noise_centric_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    sets: NoiseCentricSet,
    solver: str = "CLARABEL",
    closed_form: bool = True,
    fixed: tuple[np.ndarray, np.ndarray] | None = None,
) -> StepOutput:
    """Noise-centric robust update (batched; one SDP per distinct covariance).

    Parameters
    ----------
    x_pred : ndarray, shape (B, n)
    P_pred : ndarray, shape (1 | B, n, n)
        The engine's ``A P A^T + Q``.
    y : ndarray, shape (B, l)
    m : StepMatrices
    sets : NoiseCentricSet
    solver : str
        cvxpy solver of the SDP.
    closed_form : bool
        Moment sets: use their Loewner-largest pair (default) or solve the SDP anyway.
    fixed : (Sigma_w, Sigma_v), optional
        Use these noise covariances instead of solving for them (the stationary ones, for a
        constant-gain filter's diagnostics).
    """
    from ..sdp.stationary import NoiseCentricSDP, unbiased_posterior

    n, l = x_pred.shape[-1], y.shape[-1]
    C, R, Q, A, G = m.C, m.R, m.Q, m.A, m.G
    Bs = max(P_pred.shape[0], C.shape[0])
    gains, post = np.empty((Bs, n, l)), np.empty((Bs, n, n))
    priors, noises = np.empty((Bs, n, n)), np.empty((Bs, l, l))
    for b in range(Bs):
        Pb, Cb, Rb, Qb, Ab = (a[min(b, a.shape[0] - 1)] for a in (P_pred, C, R, Q, A))
        Gb = None if G is None else G[min(b, G.shape[0] - 1)]
        propagated = symmetrize(Pb - Qb)
        if fixed is not None:
            Sw, Sv = fixed
            priors[b] = symmetrize(propagated + Sw)
            noises[b] = Sv
            gains[b], post[b] = unbiased_posterior(priors[b], Cb, Sv, Gb)
        else:
            sol = NoiseCentricSDP(Ab, Cb, Qb, Rb, sets, Gb, solver=solver, closed_form=closed_form).step(propagated)
            gains[b], post[b], priors[b], noises[b] = sol.gain, sol.P, sol.P_pred, sol.Sigma_v
    # Steps 2-3 on the least-favourable model
    what = "the least-favourable innovation covariance C P^-* C^T + Sigma_v*"
    return gain_output(x_pred, y, C, G, gains, post, priors, noises, what)


class NoiseCentricFilter(Estimator):
    """Noise-centric distributionally robust filter (module docstring).

    Parameters
    ----------
    system, x0, P0
        As for :class:`~drise_opt.KalmanFilter`; with an unknown input ``G`` the gains are
        unbiased and ``d`` is estimated (Algorithm 1, Steps 2-3 on the least-favourable model).
    sets : NoiseCentricSet
        The sets around ``Q`` and ``R`` (scalar parameters).
    solver : str
        cvxpy solver of the per-step SDPs.
    closed_form : bool
        Moment sets: use their Loewner-largest pair (default) or solve the SDPs anyway.

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt import LTVSystem, KalmanFilter, MomentSet
    >>> from drise_opt.ambiguity import NoiseCentricSet
    >>> sys = LTVSystem(A=np.eye(1), C=np.eye(1), Q=np.eye(1), R=np.eye(1))
    >>> f = NoiseCentricFilter(sys, np.zeros(1), np.eye(1), NoiseCentricSet(MomentSet(theta2=2.0)))
    >>> round(float(f.step(np.array([1.0])).P[0, 0]), 6)          # prior 1 + 2, posterior 3/4
    0.75
    """

    method = "NCF"
    #: Convergence test of ``steady_state(..., solver="fixed-point")``: the per-step SDPs are
    #: accurate to about 1e-9 relative, so a tighter test would not be met.
    fixed_point_tol = 1e-8

    def __init__(
        self,
        system: LTVSystem,
        x0: np.ndarray,
        P0: np.ndarray,
        sets: NoiseCentricSet = NoiseCentricSet(),
        *,
        solver: str = "CLARABEL",
        closed_form: bool = True,
    ) -> None:
        super().__init__(system, x0, P0)
        if not isinstance(sets, NoiseCentricSet):
            raise ParameterRangeError(f"sets must be a NoiseCentricSet, got {type(sets).__name__}")
        from ..sdp.runner import check_solver

        self.sets = sets
        Qfun = system

        def no_update(
            x_pred: np.ndarray, P_pred: np.ndarray, *, sets: NoiseCentricSet, fixed: Any = None, **_: Any
        ) -> tuple[np.ndarray, np.ndarray]:
            Q = Qfun.matrices_at(1).Q if Qfun.is_time_invariant else None
            if Q is None:
                raise ParameterRangeError("a step without measurements needs a time-invariant Q here")
            Sw = fixed[0] if fixed is not None else sets.largest_trace_process(Q)
            return x_pred, symmetrize(P_pred - Q + Sw)

        kernel = FilterKernel(noise_centric_update, no_update, uses_input=system.has_unknown_input)
        self._kernel = kernel
        self._params = dict(sets=sets, solver=check_solver("solver", solver), closed_form=bool(closed_form))
        self._finish_init()

    @property
    def p(self) -> int:
        """Dimension of the unknown input (0 without ``G``)."""
        return self.system.p if self.system.has_unknown_input else 0

    def _steady_state(self, H: Any) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], str]:
        """The stationary SDP (hook of :func:`~drise_opt.filters.steady_state.steady_state`)."""
        from ..sdp.stationary import NoiseCentricSDP

        sol = NoiseCentricSDP(
            H.A, H.C, H.Q, H.R, self.sets, H.G, solver=self._params["solver"], closed_form=self._params["closed_form"]
        ).stationary()
        return sol.P, (sol.Sigma_w, sol.Sigma_v), "stationary-sdp"
