"""DRISE numerics: the structure of S_k, the paper form's failure mode, long-run PSD-ness."""

import numpy as np
import pytest

from drise_opt import DRE, DRISE, ISE, Contamination, KalmanFilter, LTVSystem, MomentSet
from drise_opt.errors import IndefiniteInnovationError, NumericalError
from drise_opt.filters import drise_update, input_estimate
from drise_opt.filters.common import predict
from tests.helpers import random_spd, random_system, simulate, single, step_matrices


@pytest.fixture
def setup():
    rng = np.random.default_rng(21)
    mats = random_system(rng, 4, 4, 2, 1)
    system = LTVSystem(**mats)
    _, Y, U, D = simulate(system, 80, rng, d_fn=lambda i: np.array([np.sign(np.sin(0.1 * i)), 2.0]))
    return system, mats, Y, U, rng


def test_step3_compact_form_equals_algorithm_line10(setup):
    system, mats, Y, U, rng = setup
    A, Q, C, R, G = mats["A"], mats["Q"], mats["C"], mats["R"], mats["G"]
    P = random_spd(rng, 4)
    x = rng.standard_normal(4)
    x_pred, P_pred = (v[0] for v in predict(x[None], P[None], step_matrices(C, R, A=A, Q=Q)))
    ie = input_estimate(x_pred, P_pred, Y[0], C, R, G)
    M, Pd = ie.M, ie.Pd
    Pxd = -P @ A.T @ C.T @ M.T  # line 8
    line10 = A @ P @ A.T + Q + G @ Pd @ G.T + A @ Pxd @ G.T + G @ Pxd.T @ A.T - G @ M @ C @ Q - Q @ C.T @ M.T @ G.T
    np.testing.assert_allclose(ie.P_star, line10, rtol=1e-10, atol=1e-12)
    # lines 4-7 literally
    Rt = np.linalg.inv(C @ P_pred @ C.T + R)
    F = C @ G
    M_lit = np.linalg.inv(F.T @ Rt @ F) @ F.T @ Rt
    np.testing.assert_allclose(M, M_lit, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Pd, np.linalg.inv(F.T @ Rt @ F), rtol=1e-10)


@pytest.mark.parametrize("t2x,t2v", [(1.0, 1.0), (1.3, 1.0), (1.1, 1.05), (1.0, 1.2)])
def test_S_matches_line12_and_has_documented_rank(setup, t2x, t2v):
    """The stable evaluation of S_k equals line 12 literally; its rank/definiteness follow theta."""
    system, mats, Y, U, rng = setup
    C, R, G = mats["C"], mats["R"], mats["G"]
    P_pred = random_spd(rng, 4)
    x_pred = rng.standard_normal(4)
    ie = input_estimate(x_pred, P_pred, Y[0], C, R, G)
    Sx, Sv = t2x * ie.P_star, t2v * R
    S_lit = C @ Sx @ C.T - C @ G @ ie.M @ Sv - Sv @ ie.M.T @ G.T @ C.T + Sv
    lam = np.linalg.eigvalsh(S_lit)
    l, p = 4, 2
    if t2x == t2v:
        assert np.sum(np.abs(lam) < 1e-9 * lam.max()) == p
    elif t2x > t2v:
        assert lam.min() > 0
    else:
        assert lam.min() < -1e-6 * lam.max()
        with pytest.raises(IndefiniteInnovationError, match="form='consistent'"):
            single(drise_update, x_pred, P_pred, Y[0], C, R, G, theta2x=t2x, theta2v=t2v)
        return
    out = single(drise_update, x_pred, P_pred, Y[0], C, R, G, theta2x=t2x, theta2v=t2v)
    assert out.S_rank == (l - p if t2x == t2v else l)
    # x update with the literal S (pseudo-inverse) gives the same estimate
    L = Sx @ C.T - G @ ie.M @ Sv
    x_lit = ie.x_star + L @ np.linalg.pinv(S_lit, rcond=1e-9, hermitian=True) @ (Y[0] - C @ ie.x_star)
    np.testing.assert_allclose(out.x, x_lit, rtol=1e-8, atol=1e-10)


def test_paper_form_raises_for_theta2x_below_theta2v(setup):
    system, mats, Y, U, rng = setup
    est = DRISE(system, np.zeros(4), np.eye(4), MomentSet(theta2=1.0), MomentSet(theta2=1.5))
    with pytest.raises(IndefiniteInnovationError) as ei:
        est.run(Y, U)
    msg = str(ei.value)
    assert "theta2^x = 1" in msg and "theta2^v = 1.5" in msg and "consistent" in msg
    assert isinstance(ei.value, ValueError) and isinstance(ei.value, ArithmeticError)


def test_consistent_form_runs_for_any_theta(setup):
    system, mats, Y, U, rng = setup
    res = DRISE(system, np.zeros(4), np.eye(4), MomentSet(theta2=1.0), MomentSet(theta2=1.5), form="consistent").run(
        Y, U
    )
    assert np.all(np.isfinite(res.x))
    assert np.all(res.S_min_eig > -1e-8 * np.abs(res.S_min_eig).max() - 1e-12)


def test_whitenings_agree_without_clipping_and_differ_with_it(setup):
    system, mats, Y, U, rng = setup
    kw = dict(state_set=MomentSet(theta2=1.2), noise_set=MomentSet(theta2=1.05))
    base = {
        w: DRISE(system, np.zeros(4), np.eye(4), whitening=w, **kw).run(Y, U)
        for w in ("symmetric", "cholesky", "range")
    }
    for w in ("cholesky", "range"):
        np.testing.assert_allclose(base[w].x, base["symmetric"].x, rtol=1e-9, atol=1e-9)
    Yo = Y.copy()
    Yo[10] += 25.0  # an outlier makes psi clip
    c = Contamination(0.1)
    clipped = {
        w: DRISE(system, np.zeros(4), np.eye(4), contamination=c, whitening=w, **kw).run(Yo, U)
        for w in ("symmetric", "cholesky", "range")
    }
    assert all(r.n_clipped[10] > 0 for r in clipped.values())
    assert np.abs(clipped["cholesky"].x[10] - clipped["symmetric"].x[10]).max() > 1e-6


def test_cholesky_whitening_refuses_singular_S(setup):
    system, mats, Y, U, rng = setup
    est = DRISE(system, np.zeros(4), np.eye(4), whitening="cholesky")  # theta2x = theta2v: rank l - p
    with pytest.raises(NumericalError, match="rank 2 < 4"):
        est.run(Y, U)


def test_range_whitening_has_unit_variance_coordinates(setup):
    """Under the nominal model the range-whitened innovation has identity covariance (l - p dims)."""
    rng = np.random.default_rng(3)
    mats = random_system(rng, 3, 3, 1)
    system = LTVSystem(**mats)
    _, Y, _, _ = simulate(system, 4000, rng, d_fn=lambda i: np.array([5.0 * np.sin(0.01 * i)]))
    res = DRISE(system, np.zeros(3), np.eye(3), whitening="range").run(Y)
    mu = res.normalized_innovation[500:, :2]
    assert np.all(np.isnan(res.normalized_innovation[:, 2]))
    cov = np.cov(mu.T)
    np.testing.assert_allclose(cov, np.eye(2), atol=0.08)


@pytest.mark.parametrize(
    "make",
    [
        lambda s: KalmanFilter(s, np.zeros(4), np.eye(4)),
        lambda s: ISE(s, np.zeros(4), np.eye(4)),
        lambda s: DRE(s, np.zeros(4), np.eye(4), MomentSet(theta2=1.1), MomentSet(theta2=1.05), Contamination(0.05)),
        lambda s: DRISE(s, np.zeros(4), np.eye(4), MomentSet(theta2=1.1), MomentSet(theta2=1.05), Contamination(0.05)),
        lambda s: DRISE(
            s,
            np.zeros(4),
            np.eye(4),
            MomentSet(theta2=1.0),
            MomentSet(theta2=1.3),
            Contamination(0.1),
            form="consistent",
            whitening="range",
        ),
    ],
    ids=["KF", "ISE", "DRE", "DRISE", "DRISE-consistent"],
)
def test_covariances_stay_symmetric_psd_over_20000_steps(make):
    rng = np.random.default_rng(99)
    mats = random_system(rng, 4, 4, 2, 0)
    mats["Q"] = random_spd(rng, 4, 1e-4, 1.0)  # a poorly conditioned process noise
    system = LTVSystem(**mats)
    N = 20_000
    _, Y, _, _ = simulate(system, N, rng, d_fn=lambda i: np.array([np.sign(np.sin(0.005 * i)), 10.0]))
    res = make(system).run(Y)
    P = res.P
    assert np.all(np.isfinite(P))
    assert np.array_equal(P, np.swapaxes(P, 1, 2))
    lam = np.linalg.eigvalsh(P)
    assert lam.min() >= -1e-12 * lam.max()
    if res.Pd.shape[1]:
        assert np.linalg.eigvalsh(res.Pd).min() > 0


def test_diverging_covariance_is_reported_as_numerical_error_with_time_step():
    """p = l = 2 < n = 3 here has an unstable invariant zero (not strongly detectable), so the
    ISE covariance diverges; the failure is a NumericalError naming the step, not a LinAlgError."""
    rng = np.random.default_rng(2)
    mats = random_system(rng, 3, 2, 2, 0)
    system = LTVSystem(**mats)
    _, Y, _, _ = simulate(system, 60, np.random.default_rng(3), d_fn=lambda i: np.ones(2))
    with pytest.raises(NumericalError, match=r"at time step k = \d+: .*not positive definite"):
        ISE(system, np.zeros(3), np.eye(3)).run(Y)


def test_clip_input_is_algorithm_1_without_clipping_and_protects_d_hat(setup):
    system, mats, Y, U, rng = setup
    kw = dict(state_set=MomentSet(theta2=1.1), noise_set=MomentSet(theta2=1.0))
    a = DRISE(system, np.zeros(4), np.eye(4), **kw).run(Y, U)
    b = DRISE(system, np.zeros(4), np.eye(4), clip_input=True, **kw).run(Y, U)  # K = inf: no clipping
    np.testing.assert_array_equal(a.x, b.x)
    # an outlier along C G reaches d_hat in Algorithm 1, much less with clip_input
    _, Y2, U2, D = simulate(system, 80, np.random.default_rng(5), d_fn=lambda i: np.array([1.0, -1.0]))
    Yo = Y2.copy()
    F = mats["C"] @ mats["G"]
    Yo[40] += 30.0 * F[:, 0] / np.linalg.norm(F[:, 0])
    c = Contamination(0.05)
    paper = DRISE(system, np.zeros(4), np.eye(4), contamination=c, **kw).run(Yo, U2)
    clipped = DRISE(system, np.zeros(4), np.eye(4), contamination=c, clip_input=True, **kw).run(Yo, U2)
    err_paper = np.abs(paper.d[40] - D[40]).max()
    err_clip = np.abs(clipped.d[40] - D[40]).max()
    assert err_clip < 0.3 * err_paper
    assert clipped.n_clipped[40] > paper.n_clipped[40]
    with pytest.raises(TypeError, match="clip_input must be a bool"):
        DRISE(system, np.zeros(4), np.eye(4), clip_input="yes")
