"""Steady states of the filters: DARE reductions, fixed points of the time-varying recursions,
stationary error dynamics, and the constant-gain estimators."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

import drise_opt as do
from drise_opt.errors import NumericalError, ParameterRangeError, RankConditionError
from drise_opt.filters.stability import clipped_stability
from drise_opt.filters.steady_state import dre_dare, fixed_point, kalman_dare, steady_state
from tests.helpers import random_spd

#: Step bound of the convergence tests: the time-varying run is compared with the steady state
#: after this many steps (the recursions here contract at rate <= 0.9 per step, see _system).
STEPS = 400
TOL = 1e-9


def _system(seed: int, n: int, l: int, p: int = 0, rho_max: float = 1.15):
    """A random stabilisable/detectable LTI system: A with spectral radius up to ``rho_max``
    (possibly unstable), C generic (l >= 1: detectable almost surely), Q and R SPD."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= rng.uniform(0.3, rho_max) / max(np.abs(np.linalg.eigvals(A)))
    mats = dict(A=A, C=rng.standard_normal((l, n)), Q=random_spd(rng, n, 0.05, 1.0), R=random_spd(rng, l, 0.05, 1.0))
    if p:
        mats["G"] = rng.standard_normal((n, p))
    return mats


def _reproducer(G: bool = True) -> do.LTVSystem:
    """The 2-state DRISE example of the reliability issue (papers/derivations/clipped_drise_stability.md)."""
    A = np.array([[-0.9, -0.8], [0.0, -0.5]])
    C = np.array([[-0.4, 0.5], [0.7, 0.7]])
    kw = dict(G=np.array([[-0.3], [0.4]])) if G else {}
    return do.LTVSystem(A=A, C=C, Q=0.1 * np.eye(2), R=0.1 * np.eye(2), **kw)


def _reproducer_drise() -> do.DRISE:
    """DRISE on the reliability example with the thetas and eps its spectral radius was measured at."""
    return do.DRISE(
        _reproducer(),
        np.zeros(2),
        np.eye(2),
        do.MomentSet(theta2=1.1),
        do.MomentSet(theta2=1.05),
        do.Contamination(eps=0.05),
    )


def _converged_P(est, steps: int = STEPS) -> np.ndarray:
    sys = est.system
    U = np.zeros((steps, sys.m)) if sys.has_known_input else None
    return est.run(np.zeros((steps, sys.l)), U, keep=("P",), backend="numpy").P[-1]


# ------------------------------------------------------------------------------------------------
# 1. the DARE reductions
@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 4),
    l=st.integers(1, 3),
    tx=st.floats(1.0, 1.3),
    tv=st.floats(1.0, 1.3),
)
def test_dre_with_i_min_one_is_the_dare_of_scaled_matrices(seed, n, l, tx, tv):
    mats = _system(seed, n, l, rho_max=0.85)  # |lambda| < 1/sqrt(1.3): every mode admissible
    system = do.LTVSystem(**mats)
    est = do.DRE(system, np.zeros(n), np.eye(n), do.MomentSet(theta2=tx), do.MomentSet(theta2=tv))
    ss = steady_state(est)
    assert ss.solver == "dare"
    # against scipy directly, on the fading-memory matrices (note, Section 2)
    Pi = scipy.linalg.solve_discrete_are(math.sqrt(tx) * mats["A"].T, mats["C"].T, tx * mats["Q"], tv * mats["R"])
    np.testing.assert_allclose(ss.P_pred, Pi / tx, rtol=1e-10, atol=1e-12)
    # and against the fixed point of DRE's own time-varying update (an independent route)
    fp = steady_state(est, solver="fixed-point")
    np.testing.assert_allclose(fp.P, ss.P, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fp.gain, ss.gain, rtol=1e-9, atol=1e-11)


def test_kalman_dare_is_scipy_and_the_kf_limit():
    mats = _system(3, 3, 2)
    P_pred, P = kalman_dare(mats["A"], mats["C"], mats["Q"], mats["R"])
    X = scipy.linalg.solve_discrete_are(mats["A"].T, mats["C"].T, mats["Q"], mats["R"])
    np.testing.assert_allclose(P_pred, X, rtol=1e-12)
    kf = do.KalmanFilter(do.LTVSystem(**mats), np.zeros(3), np.eye(3))
    np.testing.assert_allclose(_converged_P(kf), P, rtol=TOL, atol=1e-12)


def test_existence_conditions_of_the_dare():
    # a mode C does not see, |lambda| = 0.95: fine for the KF, not for DRE with theta2^x = 1.2
    # (needs |lambda| < 1/sqrt(1.2) = 0.913)
    A = np.diag([0.95, 0.5])
    C = np.array([[0.0, 1.0]])
    kalman_dare(A, C, np.eye(2), np.eye(1))
    with pytest.raises(RankConditionError, match="detectability"):
        dre_dare(A, C, np.eye(2), np.eye(1), theta2x=1.2)
    # an unstable unobserved mode: no stabilising solution for the KF either
    with pytest.raises(RankConditionError, match="detectability"):
        kalman_dare(np.diag([1.1, 0.5]), C, np.eye(2), np.eye(1))
    # a mode on the unit circle with no process noise
    with pytest.raises(RankConditionError, match="stabilisability"):
        kalman_dare(np.diag([1.0, 0.5]), np.eye(2), np.diag([0.0, 1.0]), np.eye(2))
    with pytest.raises(ParameterRangeError, match="theta2x"):
        dre_dare(A, C, np.eye(2), np.eye(1), theta2x=0.9)


# ------------------------------------------------------------------------------------------------
# 2. the time-varying recursions converge to the computed steady states
def _estimators(mats, seed):
    n = mats["A"].shape[0]
    x0, P0 = np.zeros(n), np.eye(n)
    rng = np.random.default_rng(seed)
    tx, tv = 1.0 + 0.2 * rng.random(), 1.0 + 0.1 * rng.random()
    tv = min(tv, tx)  # the paper form needs theta2^x >= theta2^v
    if "G" in mats:
        s = do.LTVSystem(**mats)
        return [
            do.ISE(s, x0, P0),
            do.DRISE(s, x0, P0, do.MomentSet(theta2=tx), do.MomentSet(theta2=tv), do.Contamination(eps=0.05)),
            do.DRISE(
                s,
                x0,
                P0,
                do.MomentSet(theta2=tv),
                do.MomentSet(theta2=tx),
                do.Contamination(eps=0.05),
                form="consistent",
            ),
            do.DRISE(s, x0, P0, do.KLSet(0.02)),
        ]
    s = do.LTVSystem(**mats)
    return [
        do.KalmanFilter(s, x0, P0),
        do.DRE(s, x0, P0, do.MomentSet(theta2=tx), do.MomentSet(theta2=tv), do.Contamination(eps=0.05)),
        do.KLRobustKalmanFilter(s, x0, P0, tolerance=0.02),
    ]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 4), l=st.integers(1, 3))
def test_time_varying_recursions_converge_to_the_steady_state(seed, n, l):
    mats = _system(seed, n, l, rho_max=0.9)
    for est in _estimators(mats, seed):
        try:
            ss = steady_state(est)
        except NumericalError:  # the KL tilt can have no stationary point for a large tolerance
            assert est.method == "KLKF"
            continue
        if ss.rate == ss.rate and ss.rate > 0.9:  # slower than the step bound covers: not this test's case
            continue
        P = _converged_P(est)
        np.testing.assert_allclose(P, ss.P, rtol=TOL, atol=TOL * np.abs(ss.P).max(), err_msg=est.method)
        assert ss.is_schur, est.method


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 4), p=st.integers(1, 2))
def test_unknown_input_recursions_converge(seed, n, p):
    mats = _system(seed, n, n, p=min(p, n - 1), rho_max=0.9)  # l = n: C invertible, strongly observable
    for est in _estimators(mats, seed):
        try:
            ss = steady_state(est)
        except NumericalError:  # the KL tilt can have no stationary point for a large tolerance
            assert est.method == "KL-DRISE"
            continue
        if ss.rate == ss.rate and ss.rate > 0.9:
            continue
        P = _converged_P(est)
        np.testing.assert_allclose(P, ss.P, rtol=TOL, atol=TOL * np.abs(ss.P).max(), err_msg=est.method)


def test_the_observed_rate_of_the_riccati_recursions_is_the_squared_radius():
    # the linearisation of the Riccati map at its fixed point is X -> Phi X Phi^T
    mats = _system(11, 3, 2, rho_max=0.9)
    kf = do.KalmanFilter(do.LTVSystem(**mats), np.zeros(3), 10 * np.eye(3))
    ss = steady_state(kf, solver="fixed-point")
    assert ss.rate == pytest.approx(ss.spectral_radius**2, rel=2e-2)
    ise = do.ISE(_reproducer(), np.zeros(2), np.eye(2))
    ss = steady_state(ise)
    assert ss.rate == pytest.approx(ss.spectral_radius**2, rel=2e-2)


def test_wasserstein_filters_have_steady_states():
    s0, s = _reproducer(G=False), _reproducer()
    for est in (
        do.WassersteinKalmanFilter(s0, np.zeros(2), np.eye(2), radius=0.2),
        do.DRISE(s, np.zeros(2), np.eye(2), do.WassersteinSet(0.1)),
    ):
        ss = steady_state(est)
        P = est.run(np.zeros((80, 2)), keep=("P",)).P[-1]
        np.testing.assert_allclose(P, ss.P, rtol=1e-7, atol=1e-9)  # Frank-Wolfe accuracy
        assert ss.is_schur


def test_fixed_point_reports_non_convergence():
    with pytest.raises(NumericalError, match="did not converge within max_iter = 50"):
        fixed_point(lambda P: 1.01 * P + np.eye(1), np.eye(1), max_iter=50)
    with pytest.raises(NumericalError, match="non-finite"):
        fixed_point(lambda P: P * np.inf, np.eye(1))
    with pytest.raises(ParameterRangeError, match="tol"):
        fixed_point(lambda P: P, np.eye(1), tol=0.0)
    # an unstable mode C does not see: the recursion grows without bound
    s = do.LTVSystem(A=np.diag([1.05, 0.5]), C=np.array([[0.0, 1.0]]), Q=np.eye(2), R=np.eye(1))
    with pytest.raises(NumericalError, match="did not converge"):
        steady_state(do.DRE(s, np.zeros(2), np.eye(2), contamination=do.Contamination(eps=0.05)), max_iter=500)
    with pytest.raises(RankConditionError):
        steady_state(do.KalmanFilter(s, np.zeros(2), np.eye(2)))


def test_steady_state_refuses_what_it_cannot_solve():
    s = _reproducer()
    with pytest.raises(ParameterRangeError, match="per-trial"):
        steady_state(do.DRISE(s, np.zeros(2), np.eye(2), do.MomentSet(theta2=[1.0, 1.1])))
    tv = do.LTVSystem(A=lambda k: np.eye(1) * 0.5, C=np.eye(1), Q=np.eye(1), R=np.eye(1))
    with pytest.raises(ParameterRangeError, match="time-invariant"):
        steady_state(do.KalmanFilter(tv, np.zeros(1), np.eye(1)))
    with pytest.raises(ParameterRangeError, match="solver"):
        steady_state(do.KalmanFilter(_reproducer(False), np.zeros(2), np.eye(2)), solver="newton")


# ------------------------------------------------------------------------------------------------
# 3. the stationary error dynamics
def test_stationary_error_dynamics_flag_the_reliability_example():
    est = _reproducer_drise()
    ss = steady_state(est)
    assert ss.is_schur  # without clipping the stationary filter is stable ...
    assert ss.saturated_radius == pytest.approx(clipped_stability(est).spectral_radius, rel=1e-10)
    assert ss.saturated_radius == pytest.approx(1.0690, abs=1e-4) and not ss.saturation_is_stable
    # the gain read off the kernel: (I - K C) A is the error map of one unclipped step
    H = est.system.matrices_at(1)
    np.testing.assert_allclose(ss.error_dynamics, (np.eye(2) - ss.gain @ H.C) @ H.A, rtol=1e-12)
    # DRE: a saturated correction leaves A itself
    dre = do.DRE(_reproducer(False), np.zeros(2), np.eye(2), contamination=do.Contamination(eps=0.05))
    sd = steady_state(dre)
    np.testing.assert_allclose(sd.saturated_dynamics, H.A)
    assert sd.saturated_radius == pytest.approx(0.9)
    assert math.isnan(steady_state(do.ISE(_reproducer(), np.zeros(2), np.eye(2))).saturated_radius)


def test_gains_are_the_kalman_gain_and_the_unbiased_gain():
    mats = _system(5, 3, 3, p=1, rho_max=0.9)
    ss = steady_state(
        do.KalmanFilter(do.LTVSystem(**{k: v for k, v in mats.items() if k != "G"}), np.zeros(3), np.eye(3))
    )
    C, R = mats["C"], mats["R"]
    Kk = ss.P_pred @ C.T @ np.linalg.inv(C @ ss.P_pred @ C.T + R)
    np.testing.assert_allclose(ss.gain, Kk, rtol=1e-10)
    si = steady_state(do.ISE(do.LTVSystem(**mats), np.zeros(3), np.eye(3)))
    np.testing.assert_allclose(si.gain @ C @ mats["G"], mats["G"], atol=1e-10)  # unbiased: (I - K C) G = 0
    np.testing.assert_allclose(si.input_gain @ C @ mats["G"], np.eye(1), atol=1e-10)


# ------------------------------------------------------------------------------------------------
# 4. constant-gain estimators
from drise_opt.filters.constant_gain import SteadyState, SteadyStateStabilityWarning  # noqa: E402
from drise_opt.filters.steady_state import UnstableSteadyStateError  # noqa: E402

TRANSIENT = 300


def _stable_examples():
    """(estimator, record) pairs on a system whose clipped dynamics are stable, with outliers."""
    mats = _system(7, 3, 3, p=1, rho_max=0.9)
    rng = np.random.default_rng(0)
    s, s0 = do.LTVSystem(**mats), do.LTVSystem(**{k: v for k, v in mats.items() if k != "G"})
    x0, P0 = np.zeros(3), 5 * np.eye(3)
    sx, sv, c = do.MomentSet(theta2=1.1), do.MomentSet(theta2=1.05), do.Contamination(eps=0.05)
    Y = rng.standard_normal((800, 3))
    Y[rng.random(800) < 0.05] += 20.0  # outliers: clipping happens
    ests = [
        do.KalmanFilter(s0, x0, P0),
        do.ISE(s, x0, P0),
        do.DRE(s0, x0, P0, sx, sv, c),
        do.DRE(s0, x0, P0, sx, sv, c, whitening="cholesky"),
        do.DRISE(s, x0, P0, sx, sv, c),
        do.DRISE(s, x0, P0, sx, sv, c, whitening="range"),
        do.DRISE(s, x0, P0, sv, sx, c, form="consistent"),
        do.DRISE(s, x0, P0, sx, sv, c, clip_input=True),
        do.KLRobustKalmanFilter(s0, x0, P0, tolerance=0.02),
        do.DRISE(s, x0, P0, do.KLSet(0.02)),
    ]
    return ests, Y


def test_constant_gain_run_equals_the_time_varying_run_once_converged():
    ests, Y = _stable_examples()
    for est in ests:
        ss = SteadyState(est)
        tv, cg = est.run(Y, backend="numpy"), ss.run(Y)
        for f in ("x", "d", "P", "Pd", "innovation", "normalized_innovation"):
            a, b = getattr(tv, f)[TRANSIENT:], getattr(cg, f)[TRANSIENT:]
            if a.size == 0:
                continue
            np.testing.assert_allclose(
                b, a, rtol=0, atol=1e-9 * max(1.0, np.nanmax(np.abs(a))), err_msg=f"{est.method} {f}"
            )
        np.testing.assert_array_equal(cg.n_clipped[TRANSIENT:], tv.n_clipped[TRANSIENT:])
        if est.method in ("DRE", "DRISE"):
            assert cg.n_clipped.sum() > 0  # the clipped path was exercised
        # the dedicated loop equals the shared engine running the constant-gain kernel
        eng = ss.run(Y, backend="numpy")
        for f in ("x", "d", "P", "innovation", "n_clipped"):
            np.testing.assert_allclose(getattr(cg, f), getattr(eng, f), rtol=0, atol=1e-11, err_msg=f"{est.method} {f}")


def test_constant_gain_with_a_known_input_and_step():
    rng = np.random.default_rng(4)
    mats = _system(9, 2, 2, p=1, rho_max=0.9)
    mats["B"] = rng.standard_normal((2, 1))
    s = do.LTVSystem(**mats)
    est = do.DRISE(s, np.zeros(2), np.eye(2), do.MomentSet(theta2=1.1), contamination=do.Contamination(eps=0.1))
    ss = SteadyState(est)
    Y, U = rng.standard_normal((400, 2)), rng.standard_normal((400, 1))
    a, b = est.run(Y, U, backend="numpy"), ss.run(Y, U)
    np.testing.assert_allclose(b.x[TRANSIENT:], a.x[TRANSIENT:], atol=1e-9)
    for i in range(5):  # step() goes through the shared engine with the same constant kernel
        out = ss.step(Y[i], U[i])
        np.testing.assert_allclose(out.x, b.x[i], atol=1e-12)
        np.testing.assert_allclose(out.P, ss.solutions[0].P)


def test_constant_gain_batches_like_every_estimator():
    ests, Y = _stable_examples()
    rng = np.random.default_rng(2)
    Yb = Y[None] + 0.1 * rng.standard_normal((5, *Y.shape))
    for est in ests[:5]:
        ss = SteadyState(est)
        res = ss.run(Yb)
        assert res.x.shape == (5, 800, 3) and np.all(res.failed_step == -1)
        for b in range(5):
            np.testing.assert_allclose(res.x[b], ss.run(Yb[b]).x, atol=1e-12)
    # per-trial parameters: one stationary solve per trial, each trial's gains its own
    mats = _system(7, 3, 3, p=1, rho_max=0.9)
    s = do.LTVSystem(**mats)
    thetas = np.array([1.0, 1.05, 1.2])
    batched = SteadyState(
        do.DRISE(s, np.zeros(3), np.eye(3), do.MomentSet(theta2=thetas), contamination=do.Contamination(eps=0.05))
    )
    assert len(batched.solutions) == 3
    res = batched.run(Y)
    eng = batched.run(Y, backend="numpy")
    for b, t in enumerate(thetas):
        one = SteadyState(
            do.DRISE(s, np.zeros(3), np.eye(3), do.MomentSet(theta2=float(t)), contamination=do.Contamination(eps=0.05))
        )
        np.testing.assert_allclose(res.x[b], one.run(Y).x, atol=1e-12)
        np.testing.assert_allclose(eng.x[b], one.run(Y).x, atol=1e-11)


def test_missing_rows_use_the_wrapped_filters_update_for_that_step():
    ests, Y = _stable_examples()
    Y = Y[:60].copy()
    Y[30, 1] = np.nan
    for est in (ests[0], ests[2], ests[4]):
        ss = SteadyState(est)
        res = ss.run(Y)
        prev = copy_with_state(est, res.x[29], ss.solutions[0].P)
        out = prev.step(Y[30])
        np.testing.assert_allclose(res.x[30], out.x, atol=1e-12)
        np.testing.assert_allclose(res.P[30], out.P, atol=1e-12)
        np.testing.assert_allclose(res.P[31], ss.solutions[0].P)  # back to the stationary covariance
    # a fully missing step is the wrapped filter's no-update (the prediction)
    Y2 = Y.copy()
    Y2[10] = np.nan
    res = SteadyState(ests[0]).run(Y2)
    H = ests[0].system.matrices_at(1)
    np.testing.assert_allclose(res.x[10], H.A @ res.x[9], atol=1e-12)


def copy_with_state(est, x, P):
    import copy

    e = copy.copy(est)
    e._init_state(est.system.n, x, P)
    e.reset()
    return e


def test_failures_are_recorded_per_trial_or_raised():
    # the reliability example diverges after one outlier; the constant-gain filter (built anyway)
    # overflows, which is a failure of that trial
    est = _reproducer_drise()
    ss = SteadyState(est, stability="ignore")
    Y = np.zeros((2, 12_000, 2))
    Y[0, 20] = [30.0, -30.0]
    res = ss.run(Y)
    eng = ss.run(Y, backend="numpy")
    assert res.failed_step[1] == -1 and res.failed_step[0] > 10_000
    # the same overflow, give or take the steps an intermediate product reaches inf earlier
    assert abs(int(res.failed_step[0]) - int(eng.failed_step[0])) <= 3 and "diverged" in res.failure[0]
    assert np.all(np.isnan(res.x[0, res.failed_step[0] - 1 :])) and np.all(np.isfinite(res.x[1]))
    with pytest.raises(NumericalError, match=r"time step k = \d+: the estimate diverged"):
        ss.run(Y[0])


def test_the_stability_check_flags_the_reliability_example():
    est = _reproducer_drise()
    with pytest.raises(UnstableSteadyStateError, match=r"spectral radius 1\.0689"):
        SteadyState(est)
    with pytest.warns(SteadyStateStabilityWarning, match="saturated"):
        SteadyState(est, stability="warn")
    SteadyState(est, stability="ignore")
    # without clipping the same filter is stable
    SteadyState(do.DRISE(_reproducer(), np.zeros(2), np.eye(2), do.MomentSet(theta2=1.1), do.MomentSet(theta2=1.05)))
    with pytest.raises(ParameterRangeError, match="stability"):
        SteadyState(est, stability="maybe")
    # a not-Schur linear filter: the closed-loop of a KF cannot be unstable, so fake one by
    # a stationary solution whose error dynamics have radius 1 (an undamped, unobserved mode)
    s = do.LTVSystem(A=np.diag([1.0, 0.5]), C=np.array([[0.0, 1.0]]), Q=np.eye(2), R=np.eye(1))
    with pytest.raises(RankConditionError):
        SteadyState(do.KalmanFilter(s, np.zeros(2), np.eye(2)))


def test_the_stability_check_passes_on_the_vehicle_at_cruise():
    from drise_opt.experiments.vehicle import VehicleExperiment
    from drise_opt.models import kinematic_bicycle

    cfg = VehicleExperiment()
    model = kinematic_bicycle(dt=cfg.dt)
    for psi in (0.0, 0.7):
        x = np.array([0.0, 0.0, psi, 10.0])  # the reference's cruise speed on the straights
        J = model.jacobians(x, np.zeros(2), np.zeros(2))
        s = do.LTVSystem(A=J.A, C=model.output_jacobian(x), Q=cfg.Q, R=cfg.R, G=J.G)
        sets = (do.MomentSet(theta2=cfg.theta2x), do.MomentSet(theta2=cfg.theta2v), do.Contamination(eps=cfg.eps))
        for kw in (dict(form="paper"), dict(form="consistent")):
            ss = SteadyState(do.DRISE(s, np.zeros(4), cfg.R, *sets, **kw))  # does not raise
            sol = ss.solutions[0]
            assert sol.is_schur and sol.spectral_radius < 0.2
            assert sol.saturated_radius < 1.0  # marginal: the positions integrate (1 - 8e-7)
        ss = SteadyState(do.ISE(s, np.zeros(4), cfg.R))
        assert ss.solutions[0].is_schur


def test_steady_state_refuses_bad_arguments():
    ests, Y = _stable_examples()
    ss = SteadyState(ests[0])
    with pytest.raises(ParameterRangeError, match="backend"):
        ss.run(Y, backend="compiled")
    with pytest.raises(TypeError, match="estimator"):
        SteadyState("KF")
    with pytest.raises(ParameterRangeError, match="keep"):
        ss.run(Y, keep=("z",))


def test_the_benchmark_runs_in_its_quick_configuration():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_steady_state.py"
    spec = importlib.util.spec_from_file_location("bench_steady_state", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = mod.main(["--quick"])
    assert "filterpy KalmanFilter" in text and "SteadyState(DRISE)" in text and "ratio to filterpy" in text


def test_the_per_step_sdp_filter_has_the_dre_steady_state():
    # the min-max SDP at every step (moment sets) is DRE with i_min = 1 (sdp_robust's docstring):
    # its fixed point, iterated through SDPs, is the DARE of the scaled matrices
    s = _reproducer(G=False)
    sdp = do.SDPRobustFilter(
        s, np.zeros(2), np.eye(2), state_set=do.MomentSet(theta2=1.2), noise_set=do.MomentSet(theta2=1.1)
    )
    ss = steady_state(sdp)
    ref = steady_state(do.DRE(s, np.zeros(2), np.eye(2), do.MomentSet(theta2=1.2), do.MomentSet(theta2=1.1)))
    np.testing.assert_allclose(ss.P, ref.P, rtol=1e-6)
    np.testing.assert_allclose(ss.gain, ref.gain, rtol=1e-6)


def test_extended_filters_are_refused():
    from drise_opt.models import kinematic_bicycle

    model = kinematic_bicycle(dt=0.05)
    from drise_opt.filters import ExtendedKalmanFilter

    ekf = ExtendedKalmanFilter(model, np.eye(4), np.eye(4), np.zeros(4), np.eye(4))
    with pytest.raises((TypeError, ParameterRangeError)):
        SteadyState(ekf)
    with pytest.raises(ParameterRangeError):
        steady_state(ekf)


def test_an_unstable_invariant_zero_is_refused_a_priori():
    """(A, G, C) with an invariant zero at 1.5 (A itself stable, l = p): no unbiased gain can
    stabilise the error, and steady_state says so before iterating (it used to iterate into an
    overflow and fail with a message about M_k)."""
    from drise_opt.filters.steady_state import input_decoupled_pair

    A = np.array([[0.5, 0.0], [-1.0, 0.5]])
    C, G = np.array([[1.0, 1.0]]), np.array([[1.0], [0.0]])
    Abar, Cbar = input_decoupled_pair(A, C, G)
    assert Cbar.shape == (0, 2)
    np.testing.assert_allclose(sorted(np.abs(np.linalg.eigvals(Abar))), [0.0, 1.5], atol=1e-12)
    s = do.LTVSystem(A=A, C=C, Q=0.1 * np.eye(2), R=0.1 * np.eye(1), G=G)
    for f in (do.ISE(s, np.zeros(2), np.eye(2)), do.DRISE(s, np.zeros(2), np.eye(2))):
        with pytest.raises(RankConditionError, match="input-decoupled pair"):
            steady_state(f)
    # with a spare output that sees the zero's direction the pair is detectable, and the steady
    # state exists with error dynamics A_bar - W C_bar Schur
    C2 = np.array([[1.0, 1.0], [0.0, 1.0]])
    s2 = do.LTVSystem(A=A, C=C2, Q=0.1 * np.eye(2), R=0.1 * np.eye(2), G=G)
    sol = steady_state(do.ISE(s2, np.zeros(2), np.eye(2)))
    assert sol.is_schur
    np.testing.assert_allclose(sol.gain @ C2 @ G, G, atol=1e-12)
