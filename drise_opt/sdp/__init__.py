"""Numerical one-step min-max estimation as SDPs (paper Sections 3-4, Algorithm 1 Step 4).

Any ambiguity sets implementing :class:`drise_opt.ambiguity.AmbiguitySet` are accepted, in any
combination (:mod:`drise_opt.sdp.sets`); the moment sets keep their DPP problems below.

The min-max SDP (inner maximisation dualised, gain through a Schur complement) and the max-min
SDP (least-favourable member, minimum MSE as a Schur complement) for the moment-based ambiguity
sets ``F_x``, ``F_v`` with general ``theta1, theta2, theta3`` and an optional unknown-input
direction ``G``. Derivations: ``papers/derivations/minimax_sdp.md``.

Main entry points: :func:`solve_minimax` (one shot) and :class:`MinimaxProblem` (built once with
cvxpy Parameters, re-solved with new data).
"""

from .closed_form import (
    affine_error_moment,
    affine_mse,
    kalman_gain,
    lmmse_gain,
    unbiased_gain,
    worst_case_mse,
)
from .data import effective_radius, prepare_data
from .gelbrich import GelbrichSDP, cached_sdp, least_favourable_sdp
from .gelbrich_dual import GelbrichMinimax, gelbrich_minimax, gelbrich_worst_case
from .problem import MinimaxProblem, solve_minimax, worst_case
from .result import MinimaxResult
from .sets import largest_trace_member
from .stationary import NoiseCentricSDP, NoiseCentricSolution, unbiased_posterior

__all__ = [
    "GelbrichMinimax",
    "GelbrichSDP",
    "gelbrich_minimax",
    "gelbrich_worst_case",
    "cached_sdp",
    "least_favourable_sdp",
    "MinimaxProblem",
    "MinimaxResult",
    "NoiseCentricSDP",
    "NoiseCentricSolution",
    "unbiased_posterior",
    "affine_error_moment",
    "affine_mse",
    "effective_radius",
    "kalman_gain",
    "largest_trace_member",
    "lmmse_gain",
    "prepare_data",
    "solve_minimax",
    "unbiased_gain",
    "worst_case",
    "worst_case_mse",
]
