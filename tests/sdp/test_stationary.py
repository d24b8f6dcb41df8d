"""Noise-centric sets: the per-step and the stationary SDPs against closed forms, the ISE, and
the long-run limit of the per-step filter."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import drise_opt as do
from drise_opt.ambiguity import NoiseCentricSet, WassersteinSet
from drise_opt.ambiguity.wasserstein import gelbrich_distance
from drise_opt.errors import AmbiguitySetError, DimensionError, ParameterRangeError
from drise_opt.filters import NoiseCentricFilter, SteadyState, steady_state
from drise_opt.sdp.stationary import NoiseCentricSDP, unbiased_posterior
from tests.helpers import random_spd

A2 = np.array([[-0.9, -0.8], [0.0, -0.5]])
C2 = np.array([[-0.4, 0.5], [0.7, 0.7]])
G2 = np.array([[-0.3], [0.4]])
Q2 = R2 = 0.1 * np.eye(2)
MOMENT = NoiseCentricSet(do.MomentSet(theta2=1.3), do.MomentSet(theta2=1.15))
BALLS = NoiseCentricSet(WassersteinSet(0.1), WassersteinSet(0.1))
LONG = 150  # steps of the long runs (the recursions here contract at rate <= 0.3 per step)


def _random(seed: int, n: int = 3, l: int = 3, p: int = 1):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.8 / max(abs(np.linalg.eigvals(A)))
    return (
        A,
        rng.standard_normal((l, n)),
        random_spd(rng, n, 0.05, 0.5),
        random_spd(rng, l, 0.05, 0.5),
        rng.standard_normal((n, p)),
    )


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("with_G", [False, True])
def test_moment_sets_the_sdps_find_the_loewner_largest_pair(with_G):
    A, C, Q, R, G = _random(1)
    G = G if with_G else None
    sdp = NoiseCentricSDP(A, C, Q, R, MOMENT, G, closed_form=False)
    st = sdp.stationary()
    assert st.status == "optimal"
    assert st.sdp_value == pytest.approx(st.value, rel=1e-6)
    closed = NoiseCentricSDP(A, C, Q, R, MOMENT, G).stationary()  # (1.3 Q, 1.15 R), no SDP
    np.testing.assert_allclose(st.gain, closed.gain, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(st.P, closed.P, rtol=1e-6, atol=1e-9)
    if G is None:  # with G, process noise along range(G) acts like the unknown input: not unique
        np.testing.assert_allclose(st.Sigma_w, 1.3 * Q, atol=1e-6 * np.abs(Q).max())
    np.testing.assert_allclose(st.Sigma_v, 1.15 * R, atol=1e-6 * np.abs(R).max())
    if G is None:  # the stationary prior is the DARE of the inflated noise (scipy)
        X = scipy.linalg.solve_discrete_are(A.T, C.T, 1.3 * Q, 1.15 * R)
        np.testing.assert_allclose(st.P_pred, X, rtol=1e-6)
    else:  # the ISE's steady state on the inflated system
        ise = do.ISE(do.LTVSystem(A=A, C=C, Q=1.3 * Q, R=1.15 * R, G=G), np.zeros(3), np.eye(3))
        np.testing.assert_allclose(st.P, steady_state(ise).P, rtol=1e-6, atol=1e-9)
    one = sdp.step(A @ np.eye(3) @ A.T)
    ref = NoiseCentricSDP(A, C, Q, R, MOMENT, G).step(A @ np.eye(3) @ A.T)
    np.testing.assert_allclose(one.P, ref.P, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(one.gain, ref.gain, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(one.Sigma_v, 1.15 * R, atol=1e-6 * np.abs(R).max())


def test_nominal_sets_reproduce_the_ise_step_and_steady_state():
    A, C, Q, R, G = _random(2)
    sdp = NoiseCentricSDP(A, C, Q, R, NoiseCentricSet(), G, closed_form=False)
    P = random_spd(np.random.default_rng(3), 3)
    one = sdp.step(A @ P @ A.T)
    ise = do.ISE(do.LTVSystem(A=A, C=C, Q=Q, R=R, G=G), np.zeros(3), P)
    out = ise.step(np.zeros(3))
    np.testing.assert_allclose(one.P, out.P, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(one.gain @ C @ G, G, atol=1e-9)  # unbiased
    st = sdp.stationary()
    np.testing.assert_allclose(st.P, steady_state(ise).P, rtol=1e-7, atol=1e-10)


def test_unbiased_posterior_is_the_constrained_minimum():
    A, C, Q, R, G = _random(4)
    P = random_spd(np.random.default_rng(5), 3)
    K, Post = unbiased_posterior(P, C, R, G)
    np.testing.assert_allclose(K, do.sdp.unbiased_gain(P, C, R, G), rtol=1e-9, atol=1e-12)
    # any other unbiased gain K + W N^T (N^T F = 0) is no better in the Loewner order
    N = scipy.linalg.null_space((C @ G).T)
    rng = np.random.default_rng(6)
    for _ in range(5):
        K2 = K + rng.standard_normal((3, N.shape[1])) @ N.T
        I2 = np.eye(3) - K2 @ C
        E2 = I2 @ P @ I2.T + K2 @ R @ K2.T
        assert np.linalg.eigvalsh(E2 - Post)[0] > -1e-12


# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("G", [None, G2])
def test_the_stationary_sdp_gain_is_the_long_run_limit_for_moment_sets(G):
    kw = {} if G is None else dict(G=G)
    s = do.LTVSystem(A=A2, C=C2, Q=Q2, R=R2, **kw)
    f = NoiseCentricFilter(s, np.zeros(2), np.eye(2), MOMENT, closed_form=False)  # SDPs at every step
    res = f.run(np.zeros((LONG, 2)), keep=("P",))
    last = NoiseCentricSDP(A2, C2, Q2, R2, MOMENT, G, closed_form=False).step(A2 @ res.P[-2] @ A2.T)
    st = steady_state(f)
    assert st.solver == "stationary-sdp"
    assert _rel(last.gain, st.gain) < 1e-6
    assert _rel(res.P[-1], st.P) < 1e-6


@pytest.mark.parametrize("G", [None, G2])
def test_gelbrich_balls_the_per_step_limit_is_not_the_stationary_sdp(G):
    """Jang, Hakobyan & Yang state that the per-step recursion converges to the stationary SDP's
    solution; for these Gelbrich balls it converges elsewhere (a certificate below)."""
    kw = {} if G is None else dict(G=G)
    s = do.LTVSystem(A=A2, C=C2, Q=Q2, R=R2, **kw)
    f = NoiseCentricFilter(s, np.zeros(2), np.eye(2), BALLS)
    sdp = NoiseCentricSDP(A2, C2, Q2, R2, BALLS, G)
    res = f.run(np.zeros((60, 2)), keep=("P",))
    limit = steady_state(f, solver="fixed-point", max_iter=200)  # the per-step recursion's fixed point
    assert _rel(res.P[-1], limit.P) < 1e-6
    last = sdp.step(A2 @ res.P[-2] @ A2.T)
    assert _rel(last.gain, limit.gain) < 1e-6
    st = sdp.stationary()
    # the stationary SDP maximises over all stationary pairs: its value is at least the limit's
    assert st.value >= np.trace(limit.P) - 1e-9
    # certificate that the stationary solution X* is not a fixed point of the per-step recursion:
    # one step from X* reaches a larger trace than X* itself with a pair inside the balls
    one = sdp.step(A2 @ st.P @ A2.T)
    assert one.value > st.value + 1e-5
    for Sig, N in ((one.Sigma_w, Q2), (one.Sigma_v, R2)):
        assert gelbrich_distance(Sig, N) <= 0.1 + 1e-6
    assert _rel(limit.gain, st.gain) > 1e-3


def test_gelbrich_least_favourable_noise_is_on_the_boundary():
    st = NoiseCentricSDP(A2, C2, Q2, R2, BALLS).stationary()
    assert gelbrich_distance(st.Sigma_w, Q2) == pytest.approx(0.1, rel=1e-5)
    assert gelbrich_distance(st.Sigma_v, R2) == pytest.approx(0.1, rel=1e-5)
    assert np.trace(st.P) > np.trace(NoiseCentricSDP(A2, C2, Q2, R2, NoiseCentricSet()).stationary().P)


def test_constant_gain_noise_centric_filters():
    for G in (None, G2):
        kw = {} if G is None else dict(G=G)
        s = do.LTVSystem(A=A2, C=C2, Q=Q2, R=R2, **kw)
        f = NoiseCentricFilter(s, np.zeros(2), np.eye(2), BALLS)
        cg = SteadyState(f)  # the stationary SDP's gain
        sol = cg.solutions[0]
        assert sol.is_schur and sol.residual < 1e-12 and sol.noise is not None
        np.testing.assert_allclose(sol.gain, NoiseCentricSDP(A2, C2, Q2, R2, BALLS, G).stationary().gain, rtol=1e-6)
        Y = np.random.default_rng(0).standard_normal((50, 2))
        res = cg.run(Y)
        H = s.matrices_at(1)
        x = np.zeros(2)
        for i in range(50):  # x_{i+1} = (I - K C) A x_i + K y_{i+1}
            x = (np.eye(2) - sol.gain @ H.C) @ H.A @ x + sol.gain @ Y[i]
        np.testing.assert_allclose(res.x[-1], x, atol=1e-12)
        if G is not None:
            assert res.d.shape == (50, 1)
        # the per-step recursion's limit as the constant gain instead
        lim = SteadyState(f, solver="fixed-point", max_iter=200)
        tv = f.run(Y)
        np.testing.assert_allclose(lim.run(Y).x[30:], tv.x[30:], atol=1e-6)


def test_noise_centric_refuses_bad_input():
    with pytest.raises(AmbiguitySetError):
        NoiseCentricSet(process="big")
    with pytest.raises(ParameterRangeError, match="scalar"):
        NoiseCentricSet(do.MomentSet(theta2=[1.0, 1.2]))
    with pytest.raises(ParameterRangeError, match="NoiseCentricSet"):
        NoiseCentricSDP(A2, C2, Q2, R2, WassersteinSet(0.1))
    with pytest.raises(DimensionError, match="C must have shape"):
        NoiseCentricSDP(A2, C2[:, :1], Q2, R2, BALLS)
    with pytest.raises(ParameterRangeError, match="rank"):
        NoiseCentricSDP(A2, np.array([[1.0, 0.0], [0.0, 0.0]]), Q2, R2, BALLS, G=np.array([[0.0], [1.0]]))
    s = do.LTVSystem(A=A2, C=C2, Q=Q2, R=R2)
    with pytest.raises(ParameterRangeError, match="NoiseCentricSet"):
        NoiseCentricFilter(s, np.zeros(2), np.eye(2), do.MomentSet())


def test_the_stationary_gain_is_minimax_against_stationary_noise():
    """Saddle point: the stationary SDP's gain has its worst stationary MSE over the balls at the
    least-favourable pair, and no other gain (nominal Kalman, the per-step limit) does better there."""
    import cvxpy as cp

    from drise_opt.ambiguity.protocol import Moments, Nominal

    sdp = NoiseCentricSDP(A2, C2, Q2, R2, BALLS)
    st = sdp.stationary()

    def worst(K):
        F = np.eye(2) - K @ C2
        Wt = scipy.linalg.solve_discrete_lyapunov((F @ A2).T, np.eye(2))
        total = 0.0
        for L, N in ((F.T @ Wt @ F, Q2), (K.T @ Wt @ K, R2)):
            S = cp.Variable((2, 2), symmetric=True)
            prob = cp.Problem(
                cp.Maximize(cp.trace(L @ S)),
                [S >> 0] + WassersteinSet(0.1).constraints(Moments(S), Nominal(N / 0.1, 0.1)),
            )
            prob.solve(solver="CLARABEL")
            total += prob.value * 0.1
        return total

    assert worst(st.gain) == pytest.approx(st.value, rel=1e-6)
    P = st.P
    for _ in range(40):
        P = sdp.step(A2 @ P @ A2.T).P
    limit_gain = sdp.step(A2 @ P @ A2.T).gain
    kf_gain = NoiseCentricSDP(A2, C2, Q2, R2, NoiseCentricSet()).stationary().gain
    assert worst(limit_gain) > st.value * (1 + 1e-5) and worst(kf_gain) > st.value * (1 + 1e-5)


# ------------------------------------------------------------------------------------------------
# Why the per-step limit and the stationary SDP differ for Gelbrich balls (papers/steady_state/README.md)
def _weights(A, C, gain):
    """Gradients of the one-step posterior trace (F^T F, K^T K) and of the stationary one
    (F^T W F, K^T W K), W = sum_k ((F A)^k)^T (F A)^k, F = I - K C, at a gain."""
    F = np.eye(A.shape[0]) - gain @ C
    W = scipy.linalg.solve_discrete_lyapunov((F @ A).T, np.eye(A.shape[0]))
    return (F.T @ F, gain.T @ gain), (F.T @ W @ F, gain.T @ W @ gain)


def _oracle_pair(weights, Q, R, rw, rv):
    from drise_opt.ambiguity.wasserstein import gelbrich_linear_oracle

    return gelbrich_linear_oracle(weights[0], Q, rw)[0], gelbrich_linear_oracle(weights[1], R, rv)[0]


def test_convergence_radii_scale_like_the_covariances_and_refuse_bad_input():
    from drise_opt.errors import RankConditionError
    from drise_opt.sdp.stationary import convergence_radii

    base = convergence_radii(A2, C2, Q2, R2)
    assert 0 < base.phi < base.phi_max and base.horizon == 8
    for c in (0.01, 7.0):  # Q, R -> c Q, c R: phi -> phi / c, every radius -> sqrt(c) radius
        s = convergence_radii(A2, C2, c * Q2, c * R2)
        assert s.phi == pytest.approx(base.phi / c, rel=1e-8)
        for name in ("theta_w", "theta_v", "theta_x"):
            assert getattr(s, name) == pytest.approx(np.sqrt(c) * getattr(base, name), rel=1e-6)
    with pytest.raises(ParameterRangeError, match="Q must be positive definite"):
        convergence_radii(A2, C2, np.diag([0.1, 0.0]), R2)
    with pytest.raises(RankConditionError, match="observable"):
        convergence_radii(np.diag([0.5, 0.9]), np.array([[1.0, 0.0]]), Q2, np.eye(1))
    with pytest.raises(DimensionError, match="R must have shape"):
        convergence_radii(A2, C2, Q2, np.eye(3))


def test_their_lower_spectral_bounds_on_the_noise_never_bind():
    """The authors' SDPs also ask Sigma_w >= lambda_min(Q) I, Sigma_v >= lambda_min(R) I; the
    Gelbrich maximiser of a PSD weight satisfies it anyway (D N D >= lambda_min(N) D^2, D >= I)."""
    Q = np.array([[0.2, 0.05], [0.05, 0.03]])
    sdp = NoiseCentricSDP(A2, C2, Q, R2, BALLS)
    prob, X, Sw, Sv = sdp._problem(None)
    prob.solve(solver="CLARABEL")
    free = prob.value
    c = sdp.scale
    import cvxpy as cp

    extra = cp.Problem(
        prob.objective,
        prob.constraints
        + [
            Sw >> float(np.linalg.eigvalsh(Q)[0]) / c * np.eye(2),
            Sv >> float(np.linalg.eigvalsh(R2)[0]) / c * np.eye(2),
        ],
    )
    extra.solve(solver="CLARABEL")
    assert extra.value == pytest.approx(free, rel=1e-7)


def test_first_order_conditions_tell_the_two_solutions_apart():
    """The stationary SDP's pair is the Gelbrich maximiser of the *stationary* weights, the per-step
    limit's pair that of the *one-step* weights; the two weightings give pairs ~5 % apart."""
    sdp = NoiseCentricSDP(A2, C2, Q2, R2, BALLS)
    st = sdp.stationary()
    one, stat = _weights(A2, C2, st.gain)
    for w, target, tol in ((stat, (st.Sigma_w, st.Sigma_v), 2e-5), (one, (st.Sigma_w, st.Sigma_v), None)):
        pair = _oracle_pair(w, Q2, R2, 0.1, 0.1)
        gap = max(_rel(pair[0], target[0]), _rel(pair[1], target[1]))
        assert gap < tol if tol else gap > 1e-2
    P = st.P
    for _ in range(60):
        last = sdp.step(A2 @ P @ A2.T)
        P = last.P
    one, stat = _weights(A2, C2, last.gain)
    pair = _oracle_pair(one, Q2, R2, 0.1, 0.1)
    assert max(_rel(pair[0], last.Sigma_w), _rel(pair[1], last.Sigma_v)) < 2e-5
    pair = _oracle_pair(stat, Q2, R2, 0.1, 0.1)
    assert max(_rel(pair[0], last.Sigma_w), _rel(pair[1], last.Sigma_v)) > 1e-2


def test_the_stationary_sdp_equals_its_first_order_fixed_point_without_an_sdp():
    """A second formulation of the stationary problem: iterate pair -> Gelbrich maximiser of the
    stationary weights at the DARE solution of the pair (scipy), no SDP involved."""
    Sw, Sv = Q2, R2
    for _ in range(300):
        Pp = scipy.linalg.solve_discrete_are(A2.T, C2.T, Sw, Sv)
        K, _ = unbiased_posterior(Pp, C2, Sv)
        new = _oracle_pair(_weights(A2, C2, K)[1], Q2, R2, 0.1, 0.1)
        done = max(_rel(new[0], Sw), _rel(new[1], Sv)) < 1e-14
        Sw, Sv = new
        if done:
            break
    K, P = unbiased_posterior(scipy.linalg.solve_discrete_are(A2.T, C2.T, Sw, Sv), C2, Sv)
    st = NoiseCentricSDP(A2, C2, Q2, R2, BALLS).stationary()
    assert np.trace(P) == pytest.approx(st.value, rel=1e-8)
    assert _rel(K, st.gain) < 1e-5


def _one_step_limit(A, C, Q, R, rw, rv, iters=20_000):
    """The per-step recursion's fixed point without an SDP: iterate the one-step first-order
    condition (pair = Gelbrich maximiser of F^T F, K^T K at the current gain) with the posterior."""
    P, Sw, Sv = Q, Q, R
    for _ in range(iters):
        K, Pn = unbiased_posterior(A @ P @ A.T + Sw, C, Sv)
        Sw, Sv = _oracle_pair(_weights(A, C, K)[0], Q, R, rw, rv)
        done = _rel(Pn, P) < 1e-15
        P = Pn
        if done:
            break
    return unbiased_posterior(A @ P @ A.T + Sw, C, Sv)


def test_inside_the_papers_radius_bounds_the_limit_still_differs():
    """At the noise-centric radius bounds of the papers (their sufficient condition for the
    convergence of the per-step iteration holds) the iteration converges -- to a point that is not
    the stationary SDP's solution. Certificates: at X*, moving the pair towards the one-step
    maximiser increases one step's posterior trace at first order; the per-step limit (found without
    an SDP, and a fixed point of the per-step SDP) has a gain 0.8 % away."""
    from drise_opt.sdp.stationary import convergence_radii

    b = convergence_radii(A2, C2, Q2, R2)
    sets = NoiseCentricSet(WassersteinSet(b.theta_w), WassersteinSet(b.theta_v))
    sdp = NoiseCentricSDP(A2, C2, Q2, R2, sets)
    st = sdp.stationary()
    one, _ = _weights(A2, C2, st.gain)
    best = _oracle_pair(one, Q2, R2, b.theta_w, b.theta_v)
    ascent = sum(float(np.sum(w * (m - s))) for w, m, s in zip(one, best, (st.Sigma_w, st.Sigma_v), strict=True))
    moved = sum(float(np.sum(w * (s - N))) for w, s, N in zip(one, (st.Sigma_w, st.Sigma_v), (Q2, R2), strict=True))
    assert ascent > 2e-3 * moved and ascent > 1e-6  # 0.56 % of the adversary's own gain; SDP accuracy ~1e-10
    K, P = _one_step_limit(A2, C2, Q2, R2, b.theta_w, b.theta_v)
    again = sdp.step(A2 @ P @ A2.T)  # the per-step SDP keeps it where it is
    assert _rel(again.P, P) < 1e-6 and _rel(again.gain, K) < 1e-5
    assert _rel(K, st.gain) > 5e-3
    assert np.trace(P) < st.value


@pytest.mark.parametrize("case", ["one output, measurement ball", "scalar system, both balls"])
def test_the_limit_is_the_stationary_sdp_when_the_balls_have_a_largest_member(case):
    """Where the least-favourable member does not depend on the weighting -- a Gelbrich ball on a
    scalar covariance is an interval with a largest member -- the per-step SDP filter's long run
    ends at the stationary SDP's gain (1e-6 rel), inside the papers' bounds (first case) and far
    outside them (second case: radius 0.3 on both)."""
    from drise_opt.sdp.stationary import convergence_radii

    if case.startswith("one"):
        A, C, Q, R = A2, C2[:1], Q2, 0.1 * np.eye(1)
        b = convergence_radii(A, C, Q, R)
        sets = NoiseCentricSet(do.MomentSet(), WassersteinSet(b.theta_v))
    else:
        A, C, Q, R = np.array([[0.95]]), np.array([[1.0]]), np.array([[0.1]]), np.array([[0.2]])
        sets = NoiseCentricSet(WassersteinSet(0.3), WassersteinSet(0.3))
        assert 0.3 > convergence_radii(A, C, Q, R).theta_w
    n, l = A.shape[0], C.shape[0]
    f = NoiseCentricFilter(do.LTVSystem(A=A, C=C, Q=Q, R=R), np.zeros(n), np.eye(n), sets)
    res = f.run(np.zeros((LONG, l)), keep=("P",))
    last = NoiseCentricSDP(A, C, Q, R, sets).step(A @ res.P[-2] @ A.T)
    st = NoiseCentricSDP(A, C, Q, R, sets).stationary()
    assert _rel(last.gain, st.gain) < 1e-6
    assert _rel(res.P[-1], st.P) < 1e-6


def test_an_ill_conditioned_em_nominal_is_solved_and_checked():
    """The EM estimate of experiment 61 of Jang, Hakobyan & Yang's regret study (their seeds;
    eigenvalues 1e-4 .. 1.07): Clarabel stopped ``optimal_inaccurate`` at every tolerance down to
    1e-8 and SCS too, so the stationary SDP raised; the ladder's last tolerance, 1e-7 (about MOSEK's
    default), solves it, and the answer is checked against the SDP-free first-order fixed point."""
    A = np.array([[1.0, 0.2, 0.0, 0.0], [0.0, 0.2, 0.2, 0.0], [0.0, 0.0, 0.2, 0.2], [0.0, 0.0, 0.0, -1.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    Q = np.array(
        [
            [0.0038573898440799077, -0.04167569495888383, 0.011437539654859786, -0.044641953264060785],
            [-0.04167569495888383, 0.5219574670278314, -0.14620512657570142, 0.5002009133053053],
            [0.011437539654859786, -0.14620512657570142, 0.04125223684903378, -0.1379304161081923],
            [-0.044641953264060785, 0.5002009133053053, -0.1379304161081923, 0.5336818032106884],
        ]
    )
    R = np.array([[0.00010357819442375738, 2.124050101436169e-05], [2.124050101436169e-05, 0.00022608562585242295]])
    sets = NoiseCentricSet(WassersteinSet(0.01), WassersteinSet(0.01))
    st = NoiseCentricSDP(A, C, Q, R, sets).stationary()
    assert st.status == "optimal" and st.tolerance == 1e-7
    for Sig, N in ((st.Sigma_w, Q), (st.Sigma_v, R)):
        assert gelbrich_distance(Sig, N) <= 0.01 * (1 + 1e-5)
    Sw, Sv = Q, R  # the stationary first-order fixed point (test above), no SDP
    for _ in range(2000):
        K, _ = unbiased_posterior(scipy.linalg.solve_discrete_are(A.T, C.T, Sw, Sv), C, Sv)
        new = _oracle_pair(_weights(A, C, K)[1], Q, R, 0.01, 0.01)
        done = max(_rel(new[0], Sw), _rel(new[1], Sv)) < 1e-13
        Sw, Sv = new
        if done:
            break
    K, P = unbiased_posterior(scipy.linalg.solve_discrete_are(A.T, C.T, Sw, Sv), C, Sv)
    assert st.value == pytest.approx(np.trace(P), rel=1e-6)
    assert _rel(st.gain, K) < 1e-4
