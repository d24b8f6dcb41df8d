"""The ambiguity-set protocol in the SDP layer: any sets, in any combination (issue 10).

Every check compares with something computed independently: the moment sets' DPP problems and
closed forms (Theorems 1-3), a second cvxpy formulation written here, the closed-form least
favourable members (Frank-Wolfe, the KL tilt), or an algebraic reduction.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import pytest

from drise_opt import MomentSet
from drise_opt.ambiguity import AmbiguitySet, KLSet, WassersteinSet, check_set
from drise_opt.ambiguity.wasserstein import gelbrich_linear_oracle, joint_covariance, mmse
from drise_opt.errors import AmbiguitySetError, ParameterRangeError
from drise_opt.sdp import MinimaxProblem, closed_form, solve_minimax, worst_case
from drise_opt.sdp.sets import SetsSDP

from .util import random_data


def rel(a, b):
    return abs(a - b) / abs(b)


class SameMoment(MomentSet):
    """Described by MomentSet's own constraints, but routed through the generic SDPs."""

    def constraints(self, moments, nominal):
        return super().constraints(moments, nominal)


@dataclass(frozen=True)
class SpectralTrace(AmbiguitySet):
    """A set defined here, not in the library: ``Sigma <= a N`` and ``tr Sigma <= b tr N``."""

    a: float = 2.0
    b: float = 1.3

    def constraints(self, moments, nominal):
        S, N = moments.cov, nominal.matrix
        return [S << self.a * N, cp.trace(S) <= self.b * float(np.trace(N))]


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("p", [0, 1])
def test_generic_sdps_reproduce_the_moment_problems(seed, p):
    """The protocol's description of MomentSet, solved by the generic SDPs, gives the DPP path's
    gain and values and Theorem 1's worst case (both means shifting: the gap is positive)."""
    rng = np.random.default_rng(seed)
    P, C, R, G = random_data(rng, 3, 2, p)
    sx = MomentSet(theta1=0.8, theta2=1.4, theta3=0.6)
    sv = MomentSet(theta2=1.1, theta3=0.4)
    ref = solve_minimax(P, C, R, G=G, state_set=sx, noise_set=sv)
    gen = solve_minimax(P, C, R, G=G, state_set=SameMoment(0.8, 1.4, 0.6), noise_set=SameMoment(1.0, 1.1, 0.4))
    assert gen.gain_source == "saddle" and ref.gain_source != "saddle"
    assert rel(gen.minimax_value, ref.minimax_value) < 1e-7
    assert rel(gen.maxmin_value, ref.maxmin_value) < 1e-7
    assert gen.gap > 1e-3 * gen.minimax_value and rel(gen.gap, ref.gap) < 1e-5
    # with both means shifting J is not smooth at the optimum and an interior-point solve fixes
    # the gain only to ~sqrt(tol) (derivation note, Section 6): compare the gains' worst cases
    assert np.max(np.abs(gen.gain - ref.gain)) < 1e-4 * np.max(np.abs(ref.gain))
    J = closed_form.worst_case_mse
    assert rel(J(gen.gain, P, C, R, sx, sv), J(ref.gain, P, C, R, sx, sv)) < 1e-6  # CHECK_RTOL
    wc_sdp = SetsSDP(3, 2, state_set=SameMoment(0.8, 1.4, 0.6), noise_set=SameMoment(1.0, 1.1, 0.4)).worst_case(
        gen.gain, P, C, R
    )
    assert rel(wc_sdp.value, closed_form.worst_case(gen.gain, P, C, R, sx, sv).value) < 1e-6


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("radius", [0.2, 0.8])
def test_moment_state_and_gelbrich_noise_is_a_saddle_point(seed, radius):
    """Moment set on the state, Gelbrich ball on the noise: the max-min value of a second
    formulation written here (Sigma_x = theta2 P by Loewner monotonicity, the Gelbrich ball in
    its square-root form, the minimum MSE as a bound on the posterior), and worst_case of the
    returned gain equals it."""
    rng = np.random.default_rng(10 + seed)
    n, l = 3, 2
    P, C, R, _ = random_data(rng, n, l)
    t2 = 1.25
    res = solve_minimax(P, C, R, state_set=MomentSet(theta2=t2), noise_set=WassersteinSet(radius))

    Sx = t2 * P
    lam, U = np.linalg.eigh(R)
    Rh = (U * np.sqrt(lam)) @ U.T
    Sv = cp.Variable((l, l), symmetric=True)
    W = cp.Variable((l, l), symmetric=True)
    Pi = cp.Variable((n, n), symmetric=True)
    HSH = Rh @ Sv @ Rh
    cons = [
        Sv >> 0,
        cp.bmat([[0.5 * (HSH + HSH.T), W], [W, np.eye(l)]]) >> 0,
        cp.trace(Sv) - 2 * cp.trace(W) + np.trace(R) <= radius**2,
    ]
    blk = cp.bmat([[Sx - Pi, Sx @ C.T], [C @ Sx, C @ Sx @ C.T + Sv]])
    cons.append(0.5 * (blk + blk.T) >> 0)
    indep = cp.Problem(cp.Maximize(cp.trace(Pi)), cons)
    indep.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    assert rel(res.maxmin_value, indep.value) < 1e-6
    assert rel(res.minimax_value, indep.value) < 1e-6  # saddle: J(K) = max-min
    assert abs(res.gap) < 1e-6 * res.minimax_value

    # worst case of the gain, independently: theta2 P for the state (the MSE is Loewner-increasing
    # in Sigma_x and the set has no mean ball) and the Gelbrich linear oracle for K^T K on the
    # noise (its multiplier exceeds lambda_max(K^T K), so the mean shift does not pay)
    K = res.gain
    A = np.eye(n) - K @ C
    L, gamma = gelbrich_linear_oracle(K.T @ K, R, radius)
    assert gamma > np.linalg.eigvalsh(K.T @ K)[-1]
    J = t2 * np.trace(A @ P @ A.T) + np.sum((K.T @ K) * L)
    assert rel(worst_case(K, P, C, R, MomentSet(theta2=t2), WassersteinSet(radius)).value, J) < 1e-7
    # and a gain that is not min-max optimal is refuted
    Kkf = closed_form.kalman_gain(P, C, R)
    assert worst_case(Kkf, P, C, R, MomentSet(theta2=t2), WassersteinSet(radius)).value > res.minimax_value * (1 + 1e-4)


@pytest.mark.parametrize("joint", [WassersteinSet(0.6), KLSet(0.15)])
def test_joint_sets_match_their_closed_forms(joint):
    """A joint (x, y) set: the SDP's least-favourable member is Frank-Wolfe's (Wasserstein) or
    the posterior tilt (KL), the gain is its Bayes gain, and there is no gap."""
    rng = np.random.default_rng(3)
    n, l = 3, 2
    P, C, R, _ = random_data(rng, n, l)
    res = solve_minimax(P, C, R, joint_set=joint)
    Sn = joint_covariance(P, C, R)
    lf = joint.least_favourable_cov(Sn, n)
    assert rel(res.maxmin_value, mmse(lf, n)) < 1e-7
    assert rel(res.minimax_value, mmse(lf, n)) < 1e-7
    K_lf = lf[:n, n:] @ np.linalg.inv(lf[n:, n:])
    assert np.max(np.abs(res.gain - K_lf)) < 1e-4 * np.max(np.abs(K_lf))
    if isinstance(joint, KLSet):  # Levy & Nikoukhah: the minimax gain is the nominal Bayes gain
        assert np.allclose(K_lf, closed_form.kalman_gain(P, C, R), atol=1e-12)


def test_user_defined_set_reduces_and_certifies():
    """A set written in this test works in solve_minimax: with b >= a it is the moment set
    theta2 = a (reduction to Theorem 3), with b < a its saddle point is certified."""
    rng = np.random.default_rng(7)
    P, C, R, G = random_data(rng, 3, 2, 1)
    loose = solve_minimax(P, C, R, G=G, state_set=SpectralTrace(a=1.5, b=10.0))
    moment = solve_minimax(P, C, R, G=G, state_set=MomentSet(theta2=1.5))
    assert rel(loose.minimax_value, moment.minimax_value) < 1e-7
    assert np.max(np.abs(loose.gain - moment.gain)) < 1e-5 * np.max(np.abs(moment.gain))
    tight = solve_minimax(P, C, R, G=G, state_set=SpectralTrace(a=1.5, b=1.1), noise_set=KLSet(0.05))
    assert abs(tight.gap) < 1e-6 * tight.minimax_value
    assert np.allclose((np.eye(3) - tight.gain @ C) @ G, 0.0, atol=1e-9)
    assert rel(tight.minimax_value, worst_case(tight.gain, P, C, R, SpectralTrace(1.5, 1.1), KLSet(0.05)).value) < 1e-7


def test_objects_outside_the_protocol_are_refused():
    @dataclass(frozen=True)
    class Tightened(MomentSet):  # an extra constraint the SDP would not see
        trace_bound: float = 1.0

    class Patched(MomentSet):
        def least_favourable_cov(self, nominal, n=None):
            return 0.5 * nominal

    class DuckSet:  # has the method, but is not an AmbiguitySet
        has_mean_ball = False

        def constraints(self, moments, nominal):
            return []

    rng = np.random.default_rng(0)
    P, C, R, _ = random_data(rng, 3, 2)
    for bad in (Tightened(theta2=1.2, trace_bound=0.5), Patched(theta2=1.2)):
        with pytest.raises(AmbiguitySetError, match=r"state_set: .* without defining its own constraints"):
            solve_minimax(P, C, R, state_set=bad)
        with pytest.raises(AmbiguitySetError, match="noise_set"):
            MinimaxProblem(3, 2).solve(P, C, R, noise_set=bad)
        with pytest.raises(AmbiguitySetError):
            worst_case(np.zeros((3, 2)), P, C, R, bad, MomentSet())
    with pytest.raises(AmbiguitySetError, match="AmbiguitySet"):
        solve_minimax(P, C, R, state_set=DuckSet())
    with pytest.raises(ParameterRangeError, match="joint_set"):
        solve_minimax(P, C, R, state_set=MomentSet(theta2=1.1), joint_set=WassersteinSet(0.1))
    with pytest.raises(ParameterRangeError, match="one trial"):
        solve_minimax(P, C, R, state_set=WassersteinSet([0.1, 0.2]))

    class Plain(MomentSet):  # no change at all: accepted and described as a MomentSet
        pass

    assert check_set("state_set", Plain(theta2=1.1)) == Plain(theta2=1.1)
    assert (
        rel(
            solve_minimax(P, C, R, state_set=Plain(theta2=1.1)).minimax_value,
            solve_minimax(P, C, R, state_set=MomentSet(theta2=1.1)).minimax_value,
        )
        < 1e-12
    )
