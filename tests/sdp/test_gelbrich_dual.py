"""The Gelbrich ball's min-max gain from the gain's side (sdp/gelbrich_dual.py), against independent answers.

The references: the worst-case SDP of a given gain (cvxpy, coupling form, mean shifts lifted),
the Gelbrich SDP (sqrt form: the max-min value), Frank-Wolfe run to its round-off floor (the other
side of the saddle), finite differences, and the definition of the saddle point itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drise_opt.ambiguity import WassersteinSet
from drise_opt.ambiguity.wasserstein import frank_wolfe, gelbrich_distance, joint_covariance
from drise_opt.errors import DimensionError, NotPositiveDefiniteError, ParameterRangeError
from drise_opt.sdp import GelbrichSDP, solve_minimax
from drise_opt.sdp.gelbrich_dual import _Dual, gelbrich_minimax, gelbrich_worst_case
from drise_opt.sdp.sets import SetsSDP
from tests.helpers import random_spd


def _nominal(seed: int, n: int = 3, l: int = 2):
    rng = np.random.default_rng(seed)
    P, R, C = random_spd(rng, n, 0.2, 2.0), random_spd(rng, l, 0.2, 1.0), rng.standard_normal((l, n))
    return P, C, R, joint_covariance(P, C, R)


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def test_gradient_and_hessian_match_finite_differences():
    _, _, _, N = _nominal(0)
    N = N * (N.shape[0] / np.trace(N))
    dual = _Dual(N, 3, 0.3**2)
    rng = np.random.default_rng(1)
    K = 0.3 * rng.standard_normal((3, 2))
    x0 = np.concatenate([K.ravel(), [1.5 * dual.lam_max(K)]])

    def split(x):
        return x[:-1].reshape(3, 2), x[-1]

    h = 1e-6
    E = np.eye(x0.size)
    num_g = np.array([(dual.value(*split(x0 + h * e)) - dual.value(*split(x0 - h * e))) / (2 * h) for e in E])
    num_H = np.array([(dual.gradient(*split(x0 + h * e)) - dual.gradient(*split(x0 - h * e))) / (2 * h) for e in E]).T
    assert rel(dual.gradient(*split(x0)), num_g) < 1e-7
    assert rel(dual.hessian(*split(x0)), num_H) < 1e-7


@pytest.mark.parametrize("seed,radius", [(2, 0.1), (3, 0.5), (4, 2.0)])
def test_the_dual_worst_case_of_a_gain_equals_the_worst_case_sdp(seed, radius):
    """The 1-D Lagrangian dual against the SDP over the lifted ball (mean shifts allowed)."""
    P, C, R, N = _nominal(seed)
    rng = np.random.default_rng(seed)
    sdp = SetsSDP(3, 2, joint_set=WassersteinSet(radius))
    for _ in range(2):
        K = 0.5 * rng.standard_normal((3, 2))
        value, Z = gelbrich_worst_case(K, N, 3, radius)
        ref = sdp.worst_case(K, P, C, R)
        assert abs(value - ref.value) <= 1e-7 * ref.value
        J = np.hstack([np.eye(3), -K])
        assert np.trace(J @ Z @ J.T) == pytest.approx(value, rel=1e-12)  # the member attains it
        assert gelbrich_distance(Z, N) == pytest.approx(radius, rel=1e-9)  # on the ball's boundary


@pytest.mark.parametrize("seed,radius", [(5, 0.05), (6, 0.3), (7, 1.0), (8, 3.0)])
def test_the_minimiser_is_a_saddle_point(seed, radius):
    P, C, R, N = _nominal(seed)
    mm = gelbrich_minimax(N, 3, radius)
    Z = mm.worst_cov
    # the gain is the Bayes gain of its own worst case, which lies on the boundary
    assert rel(mm.gain, np.linalg.solve(Z[3:, 3:], Z[3:, :3]).T) < 1e-11
    assert gelbrich_distance(Z, N) == pytest.approx(radius, rel=1e-9)
    assert mm.gradient_norm < 1e-10
    # no other gain has a smaller worst case (min-max), and the max-min value is the same (the
    # sqrt-form Gelbrich SDP, an interior-point solve: its value to ~1e-8)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        dK = 1e-3 * rng.standard_normal((3, 2))
        assert gelbrich_worst_case(mm.gain + dK, N, 3, radius)[0] > mm.value
    assert GelbrichSDP(3, 2).solve(N, radius).value == pytest.approx(mm.value, rel=1e-7)
    # Frank-Wolfe (max over covariances) to its floor: the other side of the saddle
    fw = frank_wolfe(N, 3, radius, tol=1e-13)
    assert fw.value == pytest.approx(mm.value, rel=1e-12)
    assert rel(mm.gain, fw.gain) < 1e-6 and rel(mm.error_moment, fw.posterior) < 1e-7


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 4), l=st.integers(1, 4), log_radius=st.floats(-2.5, 0.5))
def test_the_dual_and_frank_wolfe_meet_at_the_saddle(seed, n, l, log_radius):
    rng = np.random.default_rng(seed)
    P, R, C = random_spd(rng, n, 0.05, 3.0), random_spd(rng, l, 0.05, 3.0), rng.standard_normal((l, n))
    N = joint_covariance(P, C, R)
    radius = 10.0**log_radius * np.sqrt(np.trace(N))
    mm = gelbrich_minimax(N, n, radius)
    fw = frank_wolfe(N, n, radius, tol=1e-12)
    assert mm.value == pytest.approx(fw.value, rel=1e-10)
    assert mm.value >= fw.value * (1 - 1e-12)  # min-max >= max-min (both exact up to round-off)
    assert rel(mm.gain, fw.gain) < 1e-5


def test_solve_minimax_with_a_joint_ball_takes_the_dual_gain():
    P, C, R, N = _nominal(9)
    res = solve_minimax(P, C, R, joint_set=WassersteinSet(0.4))
    fw = frank_wolfe(N, 3, 0.4, tol=1e-13)
    assert res.gain_source == "gelbrich-dual"
    assert rel(res.gain, fw.gain) < 1e-7 and rel(res.posterior_cov, fw.posterior) < 1e-8
    assert res.minimax_value == pytest.approx(fw.value, rel=1e-12)
    assert np.allclose(res.worst_state_cov, fw.covariance[:3, :3], rtol=1e-7)
    # a subclass with its own description is not the Gelbrich ball: no dual there
    from dataclasses import dataclass

    @dataclass(frozen=True, eq=False)
    class Shrunk(WassersteinSet):
        def constraints(self, moments, nominal):
            return WassersteinSet(0.5 * float(self.radius)).constraints(moments, nominal)

    other = solve_minimax(P, C, R, joint_set=Shrunk(0.8))
    assert other.gain_source == "saddle"
    assert other.minimax_value == pytest.approx(res.minimax_value, rel=1e-6)


def test_bad_input_is_refused_naming_the_argument():
    _, _, _, N = _nominal(10)
    with pytest.raises(ParameterRangeError, match="radius"):
        gelbrich_minimax(N, 3, 0.0)
    with pytest.raises(DimensionError, match="K0"):
        gelbrich_minimax(N, 3, 0.3, K0=np.zeros((2, 3)))
    with pytest.raises(DimensionError, match="n must"):
        gelbrich_minimax(N, 5, 0.3)
    with pytest.raises(DimensionError, match="K must"):
        gelbrich_worst_case(np.zeros(3), N, 3, 0.3)
    singular = np.zeros((5, 5))
    singular[:4, :4] = np.eye(4)
    with pytest.raises(NotPositiveDefiniteError, match="Sigma_nom"):
        gelbrich_minimax(singular, 3, 0.3)
