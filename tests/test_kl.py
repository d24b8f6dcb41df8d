"""Relative-entropy (KL) ambiguity set and Levy & Nikoukhah's robust Kalman filter.

Oracles: the general Gaussian KL formula with explicit inverses, numerical quadrature of the
divergence and of the tilted density's variance in one dimension, explicit inverses for
``V = (P^{-1} - theta I)^{-1}``, the Kalman filter at tolerance 0.
"""

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import norm

import drise_opt as do
from drise_opt import LTVSystem
from drise_opt.ambiguity.kl import (
    KLSet,
    gaussian_kl,
    risk_sensitivity,
    tilt_divergence,
    tilted_covariance,
)
from drise_opt.errors import DimensionError, NotPSDError, ParameterRangeError
from drise_opt.filters.kl import KLRobustKalmanFilter, kl_prior, kl_update
from tests.helpers import (
    assert_runs_close,
    assert_settles_symmetric_pd,
    assert_traces_grow,
    random_spd,
    seeded_record,
    seeded_system,
    simulate,
    single,
)


def kl_explicit(V, P):
    """KL(N(0, V) || N(0, P)) with explicit inverses and determinants (independent of the eigen form)."""
    M = np.linalg.inv(P) @ V
    return 0.5 * float(np.trace(M) - P.shape[0] - math.log(np.linalg.det(M)))


# ------------------------------------------------------------------ the set
@pytest.mark.parametrize(
    "bad,msg",
    [
        (-1e-3, "tolerance must satisfy tolerance >= 0, got -0.001"),
        (math.nan, "tolerance must be a real number"),
        (math.inf, "tolerance must be finite"),
        (False, "tolerance must be a real number"),
        (None, "tolerance must be a real number"),
    ],
)
def test_set_rejects_bad_tolerance(bad, msg):
    with pytest.raises(ParameterRangeError, match=msg):
        KLSet(bad)


def test_set_basics():
    assert KLSet().is_nominal and not KLSet(0.1).is_nominal
    lf = KLSet(0.0).least_favourable(np.eye(2))
    assert lf.theta == 0.0 and lf.divergence == 0.0
    np.testing.assert_array_equal(lf.covariance, np.eye(2))


# ------------------------------------------------------------------ theta and V
@pytest.mark.parametrize("n", [1, 2, 5])
@pytest.mark.parametrize("c", [1e-8, 1e-4, 1e-2, 0.3, 3.0, 50.0])
def test_theta_solves_the_divergence_equation(n, c):
    rng = np.random.default_rng(n)
    P = random_spd(rng, n, 0.01, 5.0)
    lf = KLSet(c).least_favourable(P)
    assert 0.0 < lf.theta < 1.0 / np.linalg.eigvalsh(P)[-1]
    assert abs(kl_explicit(lf.covariance, P) - c) <= 1e-8 * max(c, 1e-6)  # independent formula
    assert abs(tilt_divergence(P, lf.theta) - c) <= 1e-12 * max(c, 1.0)
    assert lf.divergence == pytest.approx(c, rel=1e-12)
    V = lf.covariance
    np.testing.assert_allclose(V, np.linalg.inv(np.linalg.inv(P) - lf.theta * np.eye(n)), rtol=1e-9)
    np.testing.assert_array_equal(V, V.T)
    assert np.linalg.eigvalsh(V)[0] > 0  # PSD (here definite)
    assert np.linalg.eigvalsh(V - P)[0] >= -1e-14 * np.abs(V).max()  # V >= P


def test_divergence_formula_against_quadrature():
    """1-D: gamma(p, theta) is the KL of N(0, p / (1 - theta p)) from N(0, p), by numerical integration;
    and the tilted density exp(theta x^2 / 2) N(0, p) has variance p / (1 - theta p)."""
    for p, theta in [(1.0, 0.3), (0.2, 2.0), (4.0, 0.2)]:
        v = float(tilted_covariance(np.array([[p]]), theta)[0, 0])

        def f(x, v=v, p=p):
            sv, sp = math.sqrt(v), math.sqrt(p)
            return norm.pdf(x, scale=sv) * (norm.logpdf(x, scale=sv) - norm.logpdf(x, scale=sp))

        kl, _ = integrate.quad(f, -np.inf, np.inf, epsabs=1e-13, epsrel=1e-12)
        assert tilt_divergence(np.array([[p]]), theta) == pytest.approx(kl, rel=1e-9)

        def w(x, k, th=theta, p=p):
            return x**k * math.exp(0.5 * th * x * x + norm.logpdf(x, scale=math.sqrt(p)))  # log space

        m0 = integrate.quad(w, -np.inf, np.inf, args=(0,))[0]
        m2 = integrate.quad(w, -np.inf, np.inf, args=(2,))[0]
        assert m2 / m0 == pytest.approx(v, rel=1e-9)


def test_theta_and_V_increase_with_the_tolerance():
    rng = np.random.default_rng(3)
    P = random_spd(rng, 3)
    prev_theta, prev_V = 0.0, P
    for c in [1e-4, 1e-3, 1e-2, 0.1, 1.0]:
        lf = KLSet(c).least_favourable(P)
        assert lf.theta > prev_theta
        assert np.linalg.eigvalsh(lf.covariance - prev_V)[0] > 0
        prev_theta, prev_V = lf.theta, lf.covariance


def test_singular_and_zero_P():
    P = np.diag([2.0, 0.0])
    theta, _ = risk_sensitivity(P, 0.1)
    V = tilted_covariance(P, theta)
    assert V[1, 1] == 0.0 and V[0, 1] == 0.0 and V[0, 0] > 2.0
    assert kl_explicit(V[:1, :1], P[:1, :1]) == pytest.approx(0.1, rel=1e-9)  # only the support counts
    assert risk_sensitivity(np.zeros((2, 2)), 0.1) == (0.0, 0)


def test_gaussian_kl_helper_matches():
    rng = np.random.default_rng(4)
    P, V = random_spd(rng, 3), random_spd(rng, 3)
    assert gaussian_kl(V, P) == pytest.approx(kl_explicit(V, P), rel=1e-10)


@pytest.mark.parametrize(
    "call,exc,msg",
    [
        (lambda: risk_sensitivity(np.ones((2, 3)), 0.1), DimensionError, r"P must be a square 2-D array"),
        (lambda: KLSet(0.1).least_favourable(np.ones(3)), DimensionError, r"shape \(3,\)"),
        (lambda: KLSet(0.1).least_favourable(np.diag([1.0, -1.0])), NotPSDError, "positive semidefinite"),
        (lambda: risk_sensitivity(np.eye(2), -0.5), ParameterRangeError, "tolerance must satisfy"),
        (
            lambda: tilt_divergence(np.eye(2), 1.0),
            ParameterRangeError,
            r"theta must satisfy 0 <= theta < 1 / lambda_max",
        ),
        (lambda: tilted_covariance(np.eye(2), -0.1), ParameterRangeError, "theta must satisfy"),
    ],
)
def test_bad_input_raises(call, exc, msg):
    with pytest.raises(exc, match=msg):
        call()


# ------------------------------------------------------------------ the filter
@pytest.mark.parametrize("n,l", [(1, 1), (3, 2), (4, 4), (2, 3)])
def test_tolerance_zero_is_the_kalman_filter(n, l):
    system = seeded_system(n * 5 + l, n, l)
    Y, U, x0, P0 = seeded_record(system, 60, seed=1)
    kf = do.KalmanFilter(system, x0, P0).run(Y, U)
    res = KLRobustKalmanFilter(system, x0, P0, tolerance=0.0).run(Y, U)
    assert_runs_close(res, kf, 1e-8)
    assert res.method == "KLKF"
    small = KLRobustKalmanFilter(system, x0, P0, tolerance=1e-14).run(Y, U)  # continuity
    np.testing.assert_allclose(small.P, kf.P, atol=1e-5 * (1 + np.abs(kf.P).max()), rtol=0)


def test_update_is_the_kalman_update_with_V():
    rng = np.random.default_rng(2)
    P, R = random_spd(rng, 3), random_spd(rng, 2)
    C, x, y = rng.standard_normal((2, 3)), rng.standard_normal(3), rng.standard_normal(2)
    _, V = kl_prior(P, 0.05)
    out = single(kl_update, x, P, y, C, R, tolerance=0.05)
    S = C @ V @ C.T + R
    K = V @ C.T @ np.linalg.inv(S)
    np.testing.assert_allclose(out.x, x + K @ (y - C @ x), rtol=1e-12)
    np.testing.assert_allclose(out.P, V - K @ S @ K.T, rtol=1e-10, atol=1e-14)
    one_step = LTVSystem(A=np.eye(3), C=C, Q=np.zeros((3, 3)), R=R)  # the prediction is (x, P) itself
    miss = KLRobustKalmanFilter(one_step, x, P, tolerance=0.05).step(np.full(2, np.nan))  # no row: (x^-, V)
    np.testing.assert_array_equal(miss.x, x)
    np.testing.assert_allclose(miss.P, V, rtol=1e-14)


def test_one_step_posterior_grows_with_the_tolerance():
    """For a fixed prior, V is Loewner-increasing in c and so is the Kalman posterior from V (a theorem)."""
    rng = np.random.default_rng(6)
    P, R = random_spd(rng, 3), random_spd(rng, 1)
    C, x, y = rng.standard_normal((1, 3)), np.zeros(3), np.ones(1)
    prev = single(kl_update, x, P, y, C, R, tolerance=0.0).P
    for c in [1e-4, 1e-2, 0.5, 5.0, 50.0]:
        cur = single(kl_update, x, P, y, C, R, tolerance=c).P
        assert np.linalg.eigvalsh(cur - prev)[0] > -1e-12
        prev = cur


def test_covariances_dominate_the_kalman_filter_in_loewner_order():
    """V(P) >= P and the monotone Riccati map give P_KL,k >= P_KF,k at every step (a theorem, note K3)."""
    for seed, (n, l) in enumerate([(4, 1), (3, 2)]):
        system = seeded_system(20 + seed, n, l)
        Y, U, x0, P0 = seeded_record(system, 40, seed, random_mean=False)
        kf = do.KalmanFilter(system, x0, P0).run(Y, U).P
        for c in (1e-3, 0.5, 5.0):
            P = KLRobustKalmanFilter(system, x0, P0, tolerance=c).run(Y, U).P
            assert np.linalg.eigvalsh(P - kf).min() > -1e-12 * np.abs(kf).max()


def test_traces_exceed_the_kalman_filter_and_grow_with_the_tolerance():
    """Along a run this is observed, not proved: P -> V(P, c) is not Loewner-monotone in P (theta falls
    as P grows), and with c = 5 we found a counterexample at step 2 (note K3)."""
    assert_traces_grow(
        lambda s, x0, P0, c: KLRobustKalmanFilter(s, x0, P0, tolerance=c),
        [0.0, 1e-3, 1e-2, 0.1, 1.0],
        [(2, 1), (3, 2), (4, 4)],
        steps=80,
        seed0=30,
        what="tolerance",
    )


def test_covariance_stays_symmetric_psd_over_3000_steps():
    system = seeded_system(40, 3, 2)
    _, Y, U, _ = simulate(system, 3000, np.random.default_rng(5))
    res = KLRobustKalmanFilter(system, np.zeros(3), np.eye(3), tolerance=0.1).run(Y, U)
    assert_settles_symmetric_pd(res, 1e-8)


def test_filter_options_are_validated():
    system = seeded_system(50, 2, 1)
    with pytest.raises(ParameterRangeError, match="tolerance must satisfy tolerance >= 0"):
        KLRobustKalmanFilter(system, np.zeros(2), np.eye(2), tolerance=-1.0)
    with pytest.raises(DimensionError, match=r"P0 must have shape \(2, 2\), got \(3, 3\)"):
        KLRobustKalmanFilter(system, np.zeros(2), np.eye(3), tolerance=0.1)
    f = KLRobustKalmanFilter(system, np.zeros(2), np.eye(2), tolerance=KLSet(0.2))
    assert f.tolerance == 0.2 and f.ambiguity_set == KLSet(0.2)
    with pytest.raises(DimensionError, match=r"Y must have shape \(3, 1\), got \(3, 2\)"):
        f.run(np.zeros((3, 2)))


# ------------------------------------------------------------------------------------------------
# the KL one-step saddle over the joint (x, y) Gaussian ball, solved numerically (sdp/, log_det)
def _kl_case(seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((3, 3))
    P = A @ A.T + 0.5 * np.eye(3)
    return P, rng.standard_normal((2, 3)), np.diag(rng.uniform(0.2, 0.6, 2))


@pytest.mark.parametrize("seed,c", [(0, 0.05), (1, 0.2)])
def test_kl_joint_saddle_is_the_nominal_gain_with_a_tilted_posterior(seed, c):
    """The SDP's max-min over {KL(N(0, S) || N(0, N)) <= c} on the joint of (x, y) equals the
    static Levy-Nikoukhah saddle (KLSet.least_favourable_cov(N, n)): the Kalman gain of the nominal
    and the tilt of the nominal posterior. The prior-tilt update of KLRobustKalmanFilter is not it."""
    from drise_opt.ambiguity.wasserstein import bayes_posterior, joint_covariance
    from drise_opt.filters.kl import kl_prior
    from drise_opt.sdp import solve_minimax

    P, C, R = _kl_case(seed)
    res = solve_minimax(P, C, R, joint_set=KLSet(c))
    N = joint_covariance(P, C, R)
    K0, post0 = bayes_posterior(N, 3)
    K1, post1 = bayes_posterior(KLSet(c).least_favourable_cov(N, 3), 3)
    assert np.abs(K1 - K0).max() < 1e-12  # the closed form keeps the gain
    assert np.abs(res.gain - K0).max() < 1e-5 * np.abs(K0).max()
    assert np.abs(res.posterior_cov - post1).max() < 1e-5 * np.abs(post1).max()  # SDP matrices: ~2e-6
    assert abs(res.gap) < 1e-7 * res.minimax_value  # a saddle point
    assert np.abs(res.maxmin_state_cov - KLSet(c).least_favourable_cov(N, 3)[:3, :3]).max() < 1e-4
    _, V = kl_prior(P, c)  # our filter: tilt the prior, then the Kalman update
    Kf = V @ C.T @ np.linalg.inv(C @ V @ C.T + R)
    assert np.abs(Kf - K0).max() > 1e-2 * np.abs(K0).max()


def test_the_sdp_description_of_klset_has_the_gaussian_half():
    """KLSet.constraints (what the SDPs see) and the closed form use the same tolerance: the
    largest-trace member found by the SDP is the tilt with KL = c *with* the 1/2 (a description
    without it would give KL = 2c), and the "unhalved" reading of 2c is the same set."""
    from drise_opt.sdp.sets import largest_trace_member

    P = np.diag([1.0, 2.0, 0.5])
    c = 0.2
    V = largest_trace_member(KLSet(c), P)
    Vu = largest_trace_member(KLSet(2 * c, convention="unhalved"), P)
    lam = np.linalg.eigvals(np.linalg.solve(P, V)).real
    half_kl = 0.5 * float(np.sum(lam - 1.0 - np.log(lam)))  # 1/2 [tr(P^-1 V) - n - ln det(P^-1 V)]
    assert abs(half_kl - c) < 1e-6
    np.testing.assert_allclose(V, KLSet(c).least_favourable(P).covariance, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(Vu, V, rtol=1e-6, atol=1e-12)


# ------------------------------------------------------------------ edges (issue 11, item 7)
@pytest.mark.parametrize("c", [1e14, 1e16, 1e300])
def test_a_tolerance_too_large_to_resolve_is_a_numerical_error_naming_it(c):
    """At c >= ~1e15, 1 - theta lambda_max rounds away: V came out negative definite (P too)."""
    from drise_opt.errors import NumericalError

    with pytest.raises(NumericalError, match=r"tolerance c = .* is too large for double precision"):
        KLSet(c).least_favourable(np.diag([1.0, 2.0]))
    s = LTVSystem(A=0.9 * np.eye(3), C=np.ones((1, 3)), Q=np.eye(3), R=np.eye(1))
    with pytest.raises(NumericalError, match=r"at time step k = 1: tolerance c = .* too large"):
        KLRobustKalmanFilter(s, np.zeros(3), np.eye(3), tolerance=c).run(np.ones((5, 1)))
    res = KLRobustKalmanFilter(s, np.zeros(3), np.eye(3), tolerance=np.array([0.1, c])).run(np.ones((5, 1)))
    assert list(res.failed_step) == [-1, 1] and "too large" in res.failure[1]
    assert np.all(np.linalg.eigvalsh(res.trial(0).P)[:, 0] > 0)


def test_a_large_but_resolved_tolerance_gives_a_correct_tilt():
    """c = 1e6: 1 - theta lambda_max ~ 5e-7 is resolved; V against the explicit-inverse divergence."""
    P = np.diag([1.0, 2.0, 0.5])
    lf = KLSet(1e6).least_favourable(P)
    assert abs(kl_explicit(lf.covariance, P) - 1e6) < 1e-6 * 1e6
    assert np.all(np.linalg.eigvalsh(lf.covariance) > 0)
    # every state measured, so V stays bounded: P against the information form (V^-1 + C^T R^-1 C)^-1
    R = np.diag([0.5, 1.0, 2.0])
    s = LTVSystem(A=0.9 * np.eye(3), C=np.eye(3), Q=0.1 * np.eye(3), R=R)
    r = KLRobustKalmanFilter(s, np.zeros(3), np.eye(3), tolerance=1e6).run(np.ones((50, 1)) @ np.ones((1, 3)))
    assert np.all(np.linalg.eigvalsh(r.P)[:, 0] > 0)
    P_prev = np.eye(3)
    for k in range(50):
        V = KLSet(1e6).least_favourable(0.81 * P_prev + 0.1 * np.eye(3)).covariance
        P_ref = np.linalg.inv(np.linalg.inv(V) + np.linalg.inv(R))
        np.testing.assert_allclose(r.P[k], P_ref, rtol=1e-8, atol=1e-12)
        P_prev = r.P[k]


def test_without_measurements_the_overflow_is_a_numerical_error_naming_the_step():
    """The tilt inflates P by 1 / (1 - theta lambda_max) each step: with no measurement it overflows
    (P was inf); the error names the step and the reason, and a batch records it per trial."""
    from drise_opt.errors import NumericalError

    s = LTVSystem(A=np.eye(2), C=np.eye(2)[:1], Q=np.eye(2), R=np.eye(1))
    with pytest.raises(NumericalError, match=r"at time step k = \d+: the least-favourable covariance .* overflowed"):
        KLRobustKalmanFilter(s, np.zeros(2), np.eye(2), tolerance=0.1).run(np.full((3000, 1), np.nan))
    res = KLRobustKalmanFilter(s, np.zeros(2), np.eye(2), tolerance=np.array([0.1, 0.0])).run(
        np.full((3000, 1), np.nan)
    )
    assert res.failed_step[0] > 100 and res.failed_step[1] == -1
    assert "tolerance c = 0.1" in res.failure[0] and "without enough measurements" in res.failure[0]
    assert np.all(np.isfinite(res.trial(1).P))
    step = res.failed_step[0]
    assert np.all(np.isfinite(res.P[0, : step - 1])) and np.all(np.isnan(res.P[0, step - 1 :]))


def test_kl_drise_with_a_tolerance_too_large_names_it_and_the_step():
    from drise_opt.errors import NumericalError

    s = LTVSystem(A=0.9 * np.eye(3), C=np.eye(3), Q=np.eye(3), R=np.eye(3), G=np.array([[1.0], [0.0], [0.0]]))
    with pytest.raises(NumericalError, match=r"at time step k = 1: tolerance c = 1e\+16 is too large"):
        do.DRISE(s, np.zeros(3), np.eye(3), state_set=KLSet(1e16)).run(np.ones((4, 3)))
