"""Wasserstein (Gelbrich) ambiguity set and the Wasserstein robust Kalman filter.

Oracles: scipy.linalg.sqrtm for the Gelbrich distance, brute force over the ball, the SDP against
Frank-Wolfe (two formulations), the Kalman filter at radius 0, an SDP of the linear oracle.
"""

import math

import numpy as np
import pytest
from scipy.linalg import sqrtm

import drise_opt as do
from drise_opt import KalmanFilter, LTVSystem
from drise_opt.ambiguity.wasserstein import (
    WassersteinSet,
    frank_wolfe,
    gelbrich_distance,
    gelbrich_linear_oracle,
    joint_covariance,
)
from drise_opt.errors import (
    DimensionError,
    NotPositiveDefiniteError,
    NumericalError,
    ParameterRangeError,
    SolverFailure,
)
from drise_opt.filters.wasserstein import WassersteinKalmanFilter, wasserstein_update
from drise_opt.sdp import GelbrichSDP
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


# ------------------------------------------------------------------ independent oracles
def gelbrich2_sqrtm(S, Sn):
    """Squared Gelbrich distance with scipy's sqrtm (independent of the package's eigh version)."""
    h = np.real(sqrtm(Sn))
    return float(np.trace(S + Sn) - 2.0 * np.trace(np.real(sqrtm(h @ S @ h))))


def mmse_inv(S, n):
    """tr(S_xx - S_xy S_yy^{-1} S_yx) with an explicit inverse."""
    return float(np.trace(S[:n, :n] - S[:n, n:] @ np.linalg.inv(S[n:, n:]) @ S[n:, :n]))


def random_joint(rng, n, l, lo=0.1, hi=2.0):
    P, R = random_spd(rng, n, lo, hi), random_spd(rng, l, lo, hi)
    C = rng.standard_normal((l, n))
    return joint_covariance(P, C, R), P, C, R


CASES = [(1, 1, 0.3), (2, 1, 0.05), (2, 2, 1.0), (3, 2, 0.4), (4, 4, 0.2)]


# ------------------------------------------------------------------ the set
@pytest.mark.parametrize(
    "bad,msg",
    [
        (-0.1, "radius must satisfy radius >= 0, got -0.1"),
        (math.nan, "radius must be a real number"),
        (math.inf, "radius must be finite"),
        (True, "radius must be a real number"),
        ("0.1", "radius must be a real number"),
    ],
)
def test_set_rejects_bad_radius(bad, msg):
    with pytest.raises(ParameterRangeError, match=msg):
        WassersteinSet(bad)


def test_set_basics():
    assert WassersteinSet().is_nominal and not WassersteinSet(0.1).is_nominal
    assert WassersteinSet(1).radius == 1.0 and isinstance(WassersteinSet(1).radius, float)


def test_gelbrich_distance_matches_sqrtm():
    rng = np.random.default_rng(0)
    for d in (1, 3, 6):
        A, B = random_spd(rng, d), random_spd(rng, d)
        assert gelbrich_distance(A, B) ** 2 == pytest.approx(gelbrich2_sqrtm(A, B), rel=1e-9, abs=1e-12)
        assert gelbrich_distance(A, B) == pytest.approx(gelbrich_distance(B, A), rel=1e-9)
    assert gelbrich_distance(A, A) < 1e-7


# ------------------------------------------------------------------ the least-favourable covariance
@pytest.mark.parametrize("n,l,radius", CASES)
def test_frank_wolfe_worst_case_is_on_the_ball_boundary(n, l, radius):
    rng = np.random.default_rng(10 * n + l)
    Sn, *_ = random_joint(rng, n, l)
    lf = WassersteinSet(radius).least_favourable(Sn, n)
    g2 = gelbrich2_sqrtm(lf.covariance, Sn)
    assert g2 <= radius**2 * (1 + 1e-9) + 1e-12  # inside the ball ...
    assert g2 == pytest.approx(radius**2, rel=1e-7)  # ... and the constraint is active
    assert lf.value == pytest.approx(mmse_inv(lf.covariance, n), rel=1e-10)
    assert lf.value > mmse_inv(Sn, n)
    assert lf.status == "converged" and lf.residual <= 1e-6
    assert lf.multiplier > 1.0  # gamma > lambda_max(grad) >= 1 (note W2.2)
    np.testing.assert_allclose(lf.covariance, lf.covariance.T, atol=0)
    assert np.linalg.eigvalsh(lf.covariance)[0] > 0


@pytest.mark.parametrize("n,l,radius", CASES[:4])
def test_no_feasible_covariance_has_a_larger_mmse(n, l, radius):
    """Brute force: random members of the ball (far and near the optimum) never beat Sigma*."""
    rng = np.random.default_rng(100 + 10 * n + l)
    Sn, *_ = random_joint(rng, n, l)
    lf = WassersteinSet(radius).least_favourable(Sn, n)
    best = lf.value
    d = n + l
    worst_seen = -np.inf
    for _ in range(60):  # global: shrink random covariances towards Sigma_nom (G^2 is convex)
        S = random_spd(rng, d, 0.01, 3.0) * rng.uniform(0.2, 3.0)
        g2 = gelbrich2_sqrtm(S, Sn)
        t = min(1.0, rng.uniform(0.0, 1.0) * radius**2 / g2)
        St = Sn + t * (S - Sn)
        assert gelbrich2_sqrtm(St, Sn) <= radius**2 * (1 + 1e-9)
        worst_seen = max(worst_seen, mmse_inv(St, n))
    for eps in (1e-1, 1e-2, 1e-3):  # local: perturb Sigma* and pull it back into the ball
        for _ in range(10):
            E = rng.standard_normal((d, d))
            S = lf.covariance + eps * np.abs(lf.covariance).max() * (E + E.T)
            if np.linalg.eigvalsh(S)[0] <= 0:
                continue
            lo, hi = 0.0, 1.0  # largest t with Sn + t (S - Sn) in the ball
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if gelbrich2_sqrtm(Sn + mid * (S - Sn), Sn) <= radius**2 else (lo, mid)
            worst_seen = max(worst_seen, mmse_inv(Sn + lo * (S - Sn), n))
    assert worst_seen <= best * (1 + 1e-9)


def test_linear_oracle_is_the_maximiser():
    """The closed-form oracle against random members and against an SDP of the linear problem."""
    import cvxpy as cp

    rng = np.random.default_rng(3)
    d, rho = 4, 0.7
    Sn = random_spd(rng, d)
    B = rng.standard_normal((2, d))
    D = B.T @ B
    L, gamma = gelbrich_linear_oracle(D, Sn, rho)
    assert gamma > np.linalg.eigvalsh(D)[-1]
    assert gelbrich2_sqrtm(L, Sn) == pytest.approx(rho**2, rel=1e-9)
    for _ in range(50):
        S = random_spd(rng, d, 0.01, 3.0)
        S = Sn + min(1.0, rho**2 / gelbrich2_sqrtm(S, Sn)) * (S - Sn)
        assert np.sum(D * S) <= np.sum(D * L) * (1 + 1e-12)
    S = cp.Variable((d, d), symmetric=True)
    X = cp.Variable((d, d))
    prob = cp.Problem(
        cp.Maximize(cp.trace(D @ S)),
        [cp.bmat([[S, X], [X.T, Sn]]) >> 0, cp.trace(S) - 2 * cp.trace(X) <= rho**2 - np.trace(Sn)],
    )
    prob.solve(solver="CLARABEL")
    assert prob.value == pytest.approx(np.sum(D * L), rel=1e-6)


def test_mean_shifts_do_not_help_the_adversary():
    """For K*, moving budget s from the covariance to the mean changes the MSE by
    v(rho^2 - s) + lambda_max(D*) s - v(rho^2) < 0 (note W2.2)."""
    rng = np.random.default_rng(4)
    n, l, rho = 2, 2, 0.6
    Sn, *_ = random_joint(rng, n, l)
    lf = WassersteinSet(rho).least_favourable(Sn, n)
    J = np.hstack([np.eye(n), -lf.gain])
    D = J.T @ J
    lmax = np.linalg.eigvalsh(D)[-1]

    def v(b):
        return np.sum(D * gelbrich_linear_oracle(D, Sn, math.sqrt(b))[0])

    assert v(rho**2) == pytest.approx(lf.value, rel=1e-7)
    for s in np.linspace(0.05, 0.95, 7) * rho**2:
        assert v(rho**2 - s) + lmax * s < lf.value


def test_robust_gain_minimises_the_worst_case_mse():
    """Saddle point: J(K) = max over the ball of tr(J_K Sigma J_K^T) is smallest at K*."""
    rng = np.random.default_rng(5)
    n, l, rho = 2, 2, 0.5
    Sn, *_ = random_joint(rng, n, l)
    lf = WassersteinSet(rho).least_favourable(Sn, n)

    def worst(K):
        J = np.hstack([np.eye(n), -K])
        D = J.T @ J
        return np.sum(D * gelbrich_linear_oracle(D, Sn, rho)[0])

    assert worst(lf.gain) == pytest.approx(lf.value, rel=1e-8)
    nominal_gain = Sn[:n, n:] @ np.linalg.inv(Sn[n:, n:])
    assert worst(nominal_gain) > lf.value
    for _ in range(20):
        E = rng.standard_normal((n, l))
        assert worst(lf.gain + 1e-3 * E) >= lf.value * (1 - 1e-12)


# ------------------------------------------------------------------ the SDP
@pytest.mark.parametrize("form", ["sqrt", "coupling"])
def test_sdp_is_dpp(form):
    prob = GelbrichSDP(3, 2, form=form)
    assert prob.is_dpp() and prob.problem.is_dcp()
    assert {p.name() for p in prob.problem.parameters()} >= {"radius2_minus_tr_Sigma_nom"}


@pytest.mark.parametrize("form", ["sqrt", "coupling"])
def test_sdp_agrees_with_frank_wolfe(form):
    """Two formulations: values to 1e-6; matrices to 1e-4 (interior-point accuracy, note W3.3)."""
    rng = np.random.default_rng(7)
    for n, l, radius in CASES:
        Sn, *_ = random_joint(rng, n, l)
        fw = frank_wolfe(Sn, n, radius)
        sdp = GelbrichSDP(n, l, form=form).solve(Sn, radius)
        assert sdp.status == "optimal" and sdp.solver == "CLARABEL"
        assert sdp.value == pytest.approx(fw.value, rel=1e-6)
        for a, b in ((sdp.covariance, fw.covariance), (sdp.gain, fw.gain), (sdp.posterior, fw.posterior)):
            assert np.linalg.norm(a - b) <= 1e-4 * max(1.0, np.linalg.norm(b))
        assert gelbrich2_sqrtm(sdp.covariance, Sn) <= radius**2 * (1 + 1e-5)


def test_sdp_resolve_with_new_data_and_sizes():
    rng = np.random.default_rng(8)
    prob = GelbrichSDP(2, 2)
    for _ in range(3):
        Sn, *_ = random_joint(rng, 2, 2)
        assert prob.solve(Sn, 0.3).value == pytest.approx(frank_wolfe(Sn, 2, 0.3).value, rel=1e-6)
    assert prob.for_size(2, 2) is prob
    sib = prob.for_size(2, 1)
    assert (sib.n, sib.l, sib.form) == (2, 1, "sqrt") and prob.for_size(2, 1) is sib


@pytest.mark.filterwarnings("ignore:Matrix is singular")  # scipy's sqrtm of the singular Sigma_nom (the oracle)
def test_singular_nominal_covariance():
    """P singular: the coupling SDP is exact; the sqrt SDP and Frank-Wolfe refuse with a message."""
    rng = np.random.default_rng(9)
    P = np.diag([1.0, 0.0])
    C, R = rng.standard_normal((1, 2)), np.array([[0.5]])
    Sn = joint_covariance(P, C, R)
    lf = GelbrichSDP(2, 1, form="coupling").solve(Sn, 0.3)
    assert gelbrich2_sqrtm(lf.covariance, Sn) <= 0.09 * (1 + 1e-5)
    assert lf.value > mmse_inv(Sn, 2) + 0.01
    with pytest.raises(NotPositiveDefiniteError, match='use form="coupling"'):
        GelbrichSDP(2, 1, form="sqrt").solve(Sn, 0.3)
    with pytest.raises(NumericalError, match="positive definite nominal joint covariance"):
        frank_wolfe(Sn, 2, 0.3)


def test_solver_failure_carries_the_status():
    rng = np.random.default_rng(10)
    Sn, *_ = random_joint(rng, 2, 2)
    prob = GelbrichSDP(2, 2, solver_opts={"max_iter": 1})
    with pytest.raises(SolverFailure, match="Gelbrich SDP") as err:
        prob.solve(Sn, 0.5)
    assert err.value.status != "optimal" and err.value.solver == "CLARABEL"


@pytest.mark.parametrize(
    "call,exc,msg",
    [
        (lambda: WassersteinSet(0.1).least_favourable(np.eye(3)[:2], 1), DimensionError, r"square 2-D array"),
        (lambda: WassersteinSet(0.1).least_favourable(np.eye(3), 3), DimensionError, r"1 <= n < 3"),
        (
            lambda: WassersteinSet(0.1).least_favourable(np.eye(3), 1, algorithm="newton"),
            ParameterRangeError,
            r"algorithm must be one of \('frank-wolfe',\) here, got 'newton'; the SDP is drise_opt.sdp",
        ),
        (lambda: GelbrichSDP(2, 2).solve(np.eye(3), 0.1), DimensionError, r"1 <= n < 3|shape \(4, 4\)"),
        (lambda: GelbrichSDP(2, 2, form="polar"), ParameterRangeError, r"form must be one of"),
        (lambda: GelbrichSDP(2, 2).solve(np.eye(4), -1.0), ParameterRangeError, r"radius >= 0"),
        (lambda: frank_wolfe(np.eye(2), 1, 0.1, tol=0.0), ParameterRangeError, r"tol must be in \(0, 1\)"),
    ],
)
def test_bad_input_raises(call, exc, msg):
    with pytest.raises(exc, match=msg):
        call()


# ------------------------------------------------------------------ the filter
@pytest.mark.parametrize("n,l", [(1, 1), (3, 2), (4, 4), (2, 3)])
def test_radius_zero_is_the_kalman_filter(n, l):
    system = seeded_system(n * 7 + l, n, l)
    Y, U, x0, P0 = seeded_record(system, 40, seed=1)
    kf = do.KalmanFilter(system, x0, P0).run(Y, U)
    for algorithm in ("frank-wolfe", "sdp"):
        w = WassersteinKalmanFilter(system, x0, P0, radius=0.0, algorithm=algorithm).run(Y, U)
        assert_runs_close(w, kf, 1e-8)
        assert w.method == "WKF"
    # and a tiny radius is close to it (continuity, not a special case)
    w = WassersteinKalmanFilter(system, x0, P0, radius=1e-7).run(Y[:5], None if U is None else U[:5])
    np.testing.assert_allclose(w.P, kf.P[:5], atol=1e-5 * (1 + np.abs(kf.P).max()), rtol=0)


def test_one_step_worst_case_grows_with_the_radius():
    """Nested balls: the worst-case MMSE of one step is increasing in the radius (a theorem)."""
    rng = np.random.default_rng(11)
    Sn, *_ = random_joint(rng, 3, 2)
    values = [WassersteinSet(r).least_favourable(Sn, 3).value for r in (0.0, 0.01, 0.1, 0.5, 1.0)]
    assert np.all(np.diff(values) > 0)


def test_traces_exceed_the_kalman_filter_and_grow_with_the_radius():
    """Along a run this is observed (25 random systems, radii up to 2), not proved (note W5)."""
    assert_traces_grow(
        lambda s, x0, P0, r: WassersteinKalmanFilter(s, x0, P0, radius=r),
        [0.0, 0.02, 0.1, 0.3],
        [(2, 1), (3, 2), (2, 2)],
        steps=30,
        seed0=40,
        what="radius",
    )


def test_sdp_and_frank_wolfe_filters_agree_along_a_run():
    system = seeded_system(50, 2, 1)
    _, Y, U, _ = simulate(system, 15, np.random.default_rng(2))
    x0, P0 = np.zeros(2), np.eye(2)
    a = WassersteinKalmanFilter(system, x0, P0, radius=0.2).run(Y, U)
    b = WassersteinKalmanFilter(system, x0, P0, radius=0.2, algorithm="sdp").run(Y, U)
    c = WassersteinKalmanFilter(system, x0, P0, radius=0.2, algorithm="sdp", sdp_form="coupling").run(Y, U)
    for r in (b, c):
        np.testing.assert_allclose(r.P, a.P, atol=2e-4 * np.abs(a.P).max(), rtol=0)
        np.testing.assert_allclose(r.x, a.x, atol=2e-4 * (1 + np.abs(a.x).max()), rtol=0)
    assert np.all(a.S_rank == 1) and np.all(a.S_min_eig > 0)


def test_covariance_stays_symmetric_psd_over_2000_steps():
    system = seeded_system(60, 2, 1)
    _, Y, U, _ = simulate(system, 2000, np.random.default_rng(3))
    res = WassersteinKalmanFilter(system, np.zeros(2), np.eye(2), radius=0.1).run(Y, U)
    assert_settles_symmetric_pd(res, 1e-6)  # the last 500 covariances agree (time-invariant system)


def test_missing_rows():
    rng = np.random.default_rng(4)
    n, l, rho = 3, 3, 0.2
    P, R = random_spd(rng, n), random_spd(rng, l)
    C, x, y = rng.standard_normal((l, n)), rng.standard_normal(n), rng.standard_normal(l)
    one_step = LTVSystem(A=np.eye(n), C=C, Q=np.zeros((n, n)), R=R)  # the prediction is (x, P) itself
    out = WassersteinKalmanFilter(one_step, x, P, radius=rho).step(np.full(l, np.nan))
    np.testing.assert_array_equal(out.x, x)
    np.testing.assert_allclose(out.P, (1 + rho / math.sqrt(np.trace(P))) ** 2 * P, rtol=1e-14)
    assert gelbrich_distance(out.P, P) == pytest.approx(rho, rel=1e-7) and out.S_rank == 0
    y_miss = y.copy()
    y_miss[1] = np.nan
    keep = [0, 2]
    a = WassersteinKalmanFilter(one_step, x, P, radius=rho).step(y_miss)
    b = single(wasserstein_update, x, P, y[keep], C[keep], R[np.ix_(keep, keep)], radius=rho)
    # two Frank-Wolfe runs (tol 1e-10 on the residual) on data equal up to the last bits (the engine
    # forms the selected rows itself) agree to the method's accuracy, not bit for bit (2e-8 seen)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-7)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-7)
    assert np.isnan(a.innovation[1]) and a.S_rank == 2
    assert KalmanFilter(one_step, x, P).step(y_miss).S_rank == 2


def test_filter_options_are_validated():
    system = seeded_system(70, 2, 1)
    x0, P0 = np.zeros(2), np.eye(2)
    cases = [
        (dict(radius=-1.0), ParameterRangeError, "radius must satisfy radius >= 0"),
        (dict(radius=0.1, algorithm="ipm"), ParameterRangeError, "algorithm must be one of"),
        (dict(radius=0.1, sdp_form="x"), ParameterRangeError, "sdp_form must be one of"),
        (dict(radius=0.1, tol=2.0), ParameterRangeError, r"tol must be in \(0, 1\)"),
        (dict(radius=0.1, max_iter=0), ParameterRangeError, "max_iter must be an integer >= 1"),
    ]
    for kw, exc, msg in cases:
        with pytest.raises(exc, match=msg):
            WassersteinKalmanFilter(system, x0, P0, **kw)
    with pytest.raises(DimensionError, match=r"x0 must have shape \(2,\), got \(3,\)"):
        WassersteinKalmanFilter(system, np.zeros(3), P0, radius=0.1)
    f = WassersteinKalmanFilter(system, x0, P0, radius=WassersteinSet(0.1))
    assert f.radius == 0.1 and f.ambiguity_set == WassersteinSet(0.1)
    with pytest.raises(DimensionError, match=r"y must have shape \(1,\), got \(2,\)"):
        f.step(np.zeros(2))
