"""Immutable result of the one-step min-max / max-min SDPs."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

__all__ = ["MinimaxResult"]


@dataclass(frozen=True)
class MinimaxResult:
    """Min-max and max-min solution of the one-step estimation problem (paper Section 3).

    Shapes: ``n`` states, ``l`` measurements. All values are in the caller's units. See
    ``papers/derivations/minimax_sdp.md`` for what is exact and what is a bound.

    Attributes
    ----------
    gain : ndarray, shape (n, l)
        Min-max gain ``K``: the estimate is ``x_bar + K (y - C x_bar)``; with ``G`` it satisfies
        ``(I - K C) G = 0``.
    minimax_value : float
        ``min_K max_{F_x x F_v} tr E[(x - x_hat)(x - x_hat)^T]`` over affine (unbiased) gains,
        reported as the exact worst-case MSE ``J(gain)`` of the returned gain (note Theorem 1),
        i.e. a certified upper bound that matches ``sdp_value`` to solver accuracy. Exact for the
        paper's Gaussian, independent sets (no relaxation gap; note Theorem 2).
    maxmin_value : float
        ``max_{F_x x F_v} min_phi tr E[...]``: the least-favourable member's minimum MSE, the
        minimum over all (with ``G``: all affine unbiased) estimators. Equals the Kalman / UMV
        value at ``theta2^x P``, ``theta2^v R`` (note Theorem 3).
    gap : float
        ``minimax_value - maxmin_value >= 0``; zero unless both ``theta3`` are positive.
    worst_state_cov, worst_noise_cov : ndarray, shape (n, n) and (l, l)
        Covariances of the adversary's best response to ``gain`` (a member of the sets that
        attains ``minimax_value``): ``theta2 * nominal - delta delta^T``.
    worst_state_shift, worst_noise_shift : ndarray, shape (n,) and (l,)
        Mean shifts ``c_x - x_bar`` and ``c_v`` of that best response (zeros when the MSE does
        not depend on them; the sign pair ``(delta_x, delta_v) -> (-delta_x, -delta_v)`` is
        equally bad).
    posterior_cov : ndarray, shape (n, n)
        Worst-case error second moment ``E[(x - x_hat)(x - x_hat)^T]`` of ``gain`` under that
        best response; its trace is ``minimax_value`` (it is the error covariance when the
        shifts vanish).
    status : str
        cvxpy status (always ``"optimal"``; failures raise ``SolverFailure``, and so does a
        result that fails its consistency checks, with status ``"inconsistent"``; see
        ``MinimaxProblem.check_rtol``).
    solve_time : float
        Wall time in seconds of the solver calls: ``cvxpy.Problem.solve`` (its overhead
        included) on a first solve, the parameter map plus Clarabel on a direct re-solve.
    maxmin_gain : ndarray, shape (n, l)
        Minimum-MSE (unbiased) gain of the least-favourable member (Kalman / UMV at theta2).
    maxmin_state_cov, maxmin_noise_cov : ndarray
        Least-favourable covariances found by the max-min SDP (``theta2 * nominal``).
    lifted_maxmin_value : float
        ``min_K`` of the MSE under the saddle-point moment of the lifted (convex) set, read from
        the solution of the min-max SDP (solved in its saddle-point form); equals
        ``minimax_value`` by Sion's theorem.
    solver : str
        Solver(s) used, ``"CLARABEL"`` or e.g. ``"minimax=CLARABEL, maxmin=SCS"``.
    sdp_value : float
        Optimal value reported by the min-max SDP.
    gain_source : str
        Moment sets: ``"primal"`` (the SDP's own gain, the multiplier of its Schur LMI) or
        ``"dual"`` (the minimum-MSE gain of the saddle-point moment); both are projected onto
        ``K C G = G`` and the one with the lower exact worst-case MSE is returned (note Section 6).
        Other sets: ``"saddle"`` (from the saddle-point SDP), or ``"gelbrich-dual"`` for a joint
        :class:`~drise_opt.ambiguity.WassersteinSet`, whose gain is then polished by Newton's
        method on the Gelbrich dual (:mod:`drise_opt.sdp.gelbrich_dual`; ``worst_*`` and
        ``posterior_cov`` are that dual's worst case, certified by the worst-case SDP).
    """

    gain: np.ndarray
    minimax_value: float
    maxmin_value: float
    gap: float
    worst_state_cov: np.ndarray
    worst_noise_cov: np.ndarray
    worst_state_shift: np.ndarray
    worst_noise_shift: np.ndarray
    posterior_cov: np.ndarray
    status: str
    solve_time: float
    maxmin_gain: np.ndarray
    maxmin_state_cov: np.ndarray
    maxmin_noise_cov: np.ndarray
    lifted_maxmin_value: float
    solver: str
    sdp_value: float
    gain_source: str

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                a = np.array(v, dtype=float)
                a.setflags(write=False)
                object.__setattr__(self, f.name, a)

    def to_dict(self) -> dict[str, object]:
        """Plain dict of the fields (arrays copied)."""
        out: dict[str, object] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.copy() if isinstance(v, np.ndarray) else v
        return out
