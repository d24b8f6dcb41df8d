"""Closed forms used as oracles: UMV gain, affine MSE, exact worst case of a fixed gain (Thm 1)."""

import numpy as np
import pytest

from drise_opt import MomentSet
from drise_opt.sdp import (
    affine_mse,
    effective_radius,
    kalman_gain,
    lmmse_gain,
    unbiased_gain,
    worst_case,
)

from .util import in_set, null_projector, random_data, random_member


def _nominal_mse(K, P, C, R):
    return affine_mse(K, C, P, R)


@pytest.mark.parametrize("n,l,p", [(4, 4, 2), (3, 2, 1), (3, 3, 3)])
def test_unbiased_gain_is_the_constrained_minimiser(n, l, p):
    rng = np.random.default_rng(10 + n + l + p)
    P, C, R, G = random_data(rng, n, l, p)
    K = unbiased_gain(P, C, R, G)
    np.testing.assert_allclose((np.eye(n) - K @ C) @ G, 0.0, atol=1e-10)
    K2, v2 = lmmse_gain(P, P @ C.T, C @ P @ C.T + R, G, C @ G)  # KKT system, second formulation
    np.testing.assert_allclose(K, K2, atol=1e-10)
    assert v2 == pytest.approx(_nominal_mse(K, P, C, R), rel=1e-10)
    Pi = null_projector(C @ G, l)
    base = _nominal_mse(K, P, C, R)
    for _ in range(50):
        D = rng.standard_normal((n, l)) @ Pi * 10.0 ** rng.uniform(-4, 0)
        assert _nominal_mse(K + D, P, C, R) >= base - 1e-12
    # the unconstrained Kalman gain is better but biased
    Kk = kalman_gain(P, C, R)
    assert _nominal_mse(Kk, P, C, R) <= base + 1e-12
    if p:
        assert np.abs((np.eye(n) - Kk @ C) @ G).max() > 1e-3


def test_affine_mse_matches_monte_carlo():
    rng = np.random.default_rng(1)
    n, l = 3, 2
    P, C, R, _ = random_data(rng, n, l)
    K = rng.standard_normal((n, l)) * 0.5
    Sx, Sv = 0.7 * P, 1.3 * R
    dx, dv = rng.standard_normal(n), rng.standard_normal(l)
    N = 400_000
    ex = rng.multivariate_normal(dx, Sx, size=N)  # x - x_bar
    v = rng.multivariate_normal(dv, Sv, size=N)
    err = ex - (ex @ C.T + v) @ K.T
    mc = float(np.mean(np.sum(err**2, axis=1)))
    exact = affine_mse(K, C, Sx + np.outer(dx, dx), Sv + np.outer(dv, dv), dx, dv)
    assert mc == pytest.approx(exact, rel=1e-2)
    # dropping the cross term would be visibly wrong here
    assert abs(affine_mse(K, C, Sx + np.outer(dx, dx), Sv + np.outer(dv, dv)) - exact) > 0.05 * exact


SETS = [
    (MomentSet(0.5, 1.3, 0.4), MomentSet(0.8, 1.1, 0.3)),
    (MomentSet(0.2, 1.2, 5.0), MomentSet(0.9, 1.5, 4.0)),  # theta3 > theta2: radius min(theta3, theta2)
    (MomentSet(1.0, 1.0, 0.5), MomentSet(1.0, 1.0, 0.5)),
]


@pytest.mark.parametrize("sx,sv", SETS)
def test_worst_case_of_a_fixed_gain_is_attained_and_never_exceeded(sx, sv):
    rng = np.random.default_rng(2)
    n, l = 3, 2
    P, C, R, _ = random_data(rng, n, l)
    for _ in range(5):
        K = rng.standard_normal((n, l))
        wc = worst_case(K, P, C, R, sx, sv)
        # the best response is a member of the sets and attains J(K)
        Mx, Mv = (
            wc.state_cov + np.outer(wc.state_shift, wc.state_shift),
            wc.noise_cov + np.outer(wc.noise_shift, wc.noise_shift),
        )
        assert in_set(Mx, wc.state_shift, P, sx) and in_set(Mv, wc.noise_shift, R, sv)
        att = affine_mse(K, C, Mx, Mv, wc.state_shift, wc.noise_shift)
        assert att == pytest.approx(wc.value, rel=1e-10)
        assert np.trace(wc.error_moment) == pytest.approx(wc.value, rel=1e-10)
        # brute force: random members never do better for the adversary
        for _ in range(300):
            Mx, dx = random_member(rng, P, sx)
            Mv, dv = random_member(rng, R, sv)
            assert affine_mse(K, C, Mx, Mv, dx, dv) <= wc.value * (1 + 1e-10)


def test_shift_radius_is_capped_by_theta2():
    ms = MomentSet(0.5, 1.2, 3.0)
    assert effective_radius(ms) == 1.2
    # a shift with delta^T P^-1 delta in (theta2, theta3] is not attainable: Sigma would be indefinite
    P = np.eye(2)
    delta = np.array([np.sqrt(2.0), 0.0])
    assert not in_set(ms.theta2 * P, delta, P, ms)
