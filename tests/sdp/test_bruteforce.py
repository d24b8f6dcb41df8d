"""Brute force around the min-max solution with mean shifts (theta3 > 0 for both x and v).

* no random member of F_x x F_v gives the min-max gain an MSE above ``minimax_value``;
* the reported worst case is a member and attains it;
* no random gain (global draws, local perturbations of the SDP gain, a derivative-free local
  optimiser), respecting (I - K C) G = 0 when G is given, has a smaller worst-case MSE;
* Sion: the lifted max-min (dual saddle point) equals the min-max; the gap to the paper's
  max-min is positive.
"""

import numpy as np
import pytest
from scipy.optimize import minimize

from drise_opt import MomentSet
from drise_opt.sdp import (
    MinimaxProblem,
    affine_mse,
    kalman_gain,
    unbiased_gain,
    worst_case_mse,
)

from .util import in_set, null_projector, random_data, random_member

CASES = [
    (3, 2, 0, MomentSet(0.5, 1.3, 0.4), MomentSet(0.8, 1.1, 0.3)),
    (4, 4, 2, MomentSet(0.5, 1.3, 0.4), MomentSet(0.8, 1.1, 0.3)),
    (4, 3, 1, MomentSet(0.2, 1.2, 5.0), MomentSet(0.9, 1.5, 4.0)),  # theta3 > theta2
    (2, 2, 0, MomentSet(1.0, 1.0, 1.0), MomentSet(1.0, 1.0, 1.0)),  # mean-only ambiguity
]


@pytest.fixture(scope="module", params=range(len(CASES)), ids=lambda i: "nlp={}{}{}".format(*CASES[i][:3]))
def solved(request):
    n, l, p, sx, sv = CASES[request.param]
    rng = np.random.default_rng(1000 + request.param)
    P, C, R, G = random_data(rng, n, l, p)
    res = MinimaxProblem(n, l, p, sx, sv).solve(P, C, R, G)
    return {"n": n, "l": l, "p": p, "sx": sx, "sv": sv, "P": P, "C": C, "R": R, "G": G, "res": res, "rng": rng}


def test_random_members_never_exceed_minimax_value(solved):
    s = solved
    res, rng = s["res"], s["rng"]
    worst = -np.inf
    for _ in range(2000):
        Mx, dx = random_member(rng, s["P"], s["sx"])
        Mv, dv = random_member(rng, s["R"], s["sv"])
        worst = max(worst, affine_mse(res.gain, s["C"], Mx, Mv, dx, dv))
    assert worst <= res.minimax_value * (1 + 1e-9)


def test_reported_worst_case_is_a_member_and_attains_the_value(solved):
    s = solved
    res = s["res"]
    dx, dv = res.worst_state_shift, res.worst_noise_shift
    Mx = res.worst_state_cov + np.outer(dx, dx)
    Mv = res.worst_noise_cov + np.outer(dv, dv)
    assert in_set(Mx, dx, s["P"], s["sx"], tol=1e-9)
    assert in_set(Mv, dv, s["R"], s["sv"], tol=1e-9)
    assert affine_mse(res.gain, s["C"], Mx, Mv, dx, dv) == pytest.approx(res.minimax_value, rel=1e-10)
    assert np.trace(res.posterior_cov) == pytest.approx(res.minimax_value, rel=1e-10)
    assert res.sdp_value == pytest.approx(res.minimax_value, rel=1e-7)
    assert np.linalg.norm(dx) > 0 and np.linalg.norm(dv) > 0


def _J(K, s):
    return worst_case_mse(K, s["P"], s["C"], s["R"], s["sx"], s["sv"])


def test_no_gain_beats_the_minimax_value(solved):
    s = solved
    res, rng, n, l = s["res"], s["rng"], s["n"], s["l"]
    F = None if s["G"] is None else s["C"] @ s["G"]
    Pi = null_projector(F, l)
    K = res.gain
    if F is not None:
        np.testing.assert_allclose(K @ F, s["G"], atol=1e-7)
    best = res.minimax_value
    lower = best * (1 - 1e-9)
    for eps in (1e-1, 1e-2, 1e-3, 1e-4):  # local perturbations that keep K F = G
        for _ in range(100):
            assert _J(K + eps * rng.standard_normal((n, l)) @ Pi, s) >= lower
    K0 = np.zeros((n, l)) if F is None else s["G"] @ np.linalg.pinv(F)
    for _ in range(300):  # global draws in the feasible affine set
        assert _J(K0 + rng.standard_normal((n, l)) @ Pi * rng.uniform(0.1, 2), s) >= lower
    # the closed-form gains that ignore the shifts are strictly worse when both means shift
    Kt = (
        kalman_gain(s["sx"].theta2 * s["P"], s["C"], s["sv"].theta2 * s["R"])
        if F is None
        else unbiased_gain(s["sx"].theta2 * s["P"], s["C"], s["sv"].theta2 * s["R"], s["G"])
    )
    assert _J(Kt, s) > best * (1 + 1e-6)


def test_local_optimiser_finds_the_same_minimum(solved):
    s = solved
    res, rng, n, l = s["res"], s["rng"], s["n"], s["l"]
    F = None if s["G"] is None else s["C"] @ s["G"]
    # parametrise K = K0 + Z N^T with N an orthonormal basis of null(F^T)
    if F is None:
        K0, N = np.zeros((n, l)), np.eye(l)
    else:
        K0 = s["G"] @ np.linalg.pinv(F)
        U, _, _ = np.linalg.svd(F)
        N = U[:, F.shape[1] :]
    q = N.shape[1]

    def fun(z):
        return _J(K0 + z.reshape(n, q) @ N.T, s)

    best = np.inf
    for _ in range(2):  # J is non-smooth where the top singular value is multiple: restart
        start = (res.gain - K0) @ N + 0.3 * rng.standard_normal((n, q))
        out = minimize(fun, start.ravel(), method="Powell", options={"xtol": 1e-10, "ftol": 1e-13, "maxfev": 20000})
        out = minimize(fun, out.x, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-13, "maxfev": 20000})
        best = min(best, out.fun)
        assert out.fun >= res.minimax_value * (1 - 1e-9)
    assert best <= res.minimax_value * (1 + 1e-3)


def test_sion_and_gap(solved):
    res = solved["res"]
    assert res.lifted_maxmin_value == pytest.approx(res.minimax_value, rel=1e-7)
    assert res.gap == pytest.approx(res.minimax_value - res.maxmin_value)
    assert res.gap > 1e-4 * res.minimax_value
