"""Persistence-gated ISE (drise_opt.filters.memory): reductions, batching, missing rows, errors, behaviour."""

import numpy as np
import pytest

import drise_opt as do
from drise_opt import DRE, DRISE, ISE, Contamination, LTVSystem, MomentSet
from drise_opt.errors import ArgumentTypeError, DimensionError, ParameterRangeError
from drise_opt.experiments.linear import P0, X0, LinearScenario, linear_target, simulate_linear
from drise_opt.experiments.protocol import rmse, run_rng
from drise_opt.filters.common import StepMatrices
from drise_opt.filters.memory import PersistenceISE, gate_coordinates


def _reliability_example() -> LTVSystem:
    A = np.array([[-0.9, -0.8], [0.0, -0.5]])
    C = np.array([[-0.4, 0.5], [0.7, 0.7]])
    G = np.array([[-0.3], [0.4]])
    return LTVSystem(A=A, C=C, Q=0.1 * np.eye(2), R=0.1 * np.eye(2), G=G)


def _demo(R: int, seed: int, **kw):
    sc = LinearScenario(**kw)
    sims = [simulate_linear(sc, run_rng(seed, r)) for r in range(R)]
    X, Y, D = (np.stack(a) for a in zip(*sims, strict=True))
    return linear_target(sc), X, Y, D


# -- reductions ---------------------------------------------------------------------------------------
def test_window_one_is_ise_on_data_with_outliers():
    """window = 1 releases every exceedance at once: nothing is clipped, the estimate is ISE's."""
    system, X, Y, D = _demo(4, 3, outlier_prob=0.1, outlier_size=30.0)
    ise = ISE(system, X0, P0).run(Y)
    pg = PersistenceISE(system, X0, P0, Contamination(eps=0.05), window=1).run(Y)
    assert np.all(pg.n_clipped == 0)
    for f in ("x", "P", "d", "Pd"):
        np.testing.assert_allclose(getattr(pg, f), getattr(ise, f), rtol=1e-10, atol=1e-10)


def test_no_contamination_is_ise_for_any_window():
    system, X, Y, D = _demo(2, 4, outlier_prob=0.05)
    ise = ISE(system, X0, P0).run(Y)
    for w in (2, 5, None):
        pg = PersistenceISE(system, X0, P0, Contamination(eps=0.0), window=w).run(Y)
        np.testing.assert_allclose(pg.x, ise.x, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(pg.d, ise.d, rtol=1e-10, atol=1e-10)


def _no_input_system() -> LTVSystem:
    sc = LinearScenario()
    s = linear_target(sc)
    H = s.horizon(0, 1)
    return LTVSystem(A=H.A[0], C=H.C[0], Q=H.Q[0], R=H.R[0])


@pytest.mark.parametrize("thetas", [(1.0, 1.0), (1.1, 1.05)])
def test_without_input_and_never_releasing_it_is_dre(thetas):
    """p = 0, window = None, Huber covariance: DRE with Cholesky whitening, on any data."""
    system = _no_input_system()
    _, X, Y, _ = _demo(3, 5, outlier_prob=0.05, d_amplitude=(0.0, 0.0))
    sx, sv, c = MomentSet(theta2=thetas[0]), MomentSet(theta2=thetas[1]), Contamination(eps=0.05)
    dre = DRE(system, X0, P0, sx, sv, c, whitening="cholesky").run(Y)
    pg = PersistenceISE(system, X0, P0, c, window=None, state_set=sx, noise_set=sv, huber_covariance=True).run(Y)
    assert pg.n_clipped.sum() > 0  # the comparison is not vacuous
    np.testing.assert_allclose(pg.x, dre.x, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(pg.P, dre.P, rtol=1e-10, atol=1e-12)


def test_without_input_it_is_dre_until_a_run_of_window_exceedances():
    """p = 0, finite window: equal to DRE up to the first step that completes a run of w exceedances."""
    system = _no_input_system()
    _, X, Y, _ = _demo(1, 6, outlier_prob=0.0, d_amplitude=(0.0, 0.0), steps=200)
    Y = Y[0].copy()
    Y[120:126, 2] += 5.0  # a persistent offset of 25 sigma on v_x from row 120: a run
    c = Contamination(eps=0.05)
    dre = DRE(system, X0, P0, MomentSet(), MomentSet(), c, whitening="cholesky").run(Y)
    pg = PersistenceISE(system, X0, P0, c, window=3, huber_covariance=True).run(Y)
    np.testing.assert_allclose(pg.x[:122], dre.x[:122], rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(pg.x[122] - dre.x[122])) > 0.1  # released at the third step of the run


def test_the_gate_coordinates_are_white_and_split_the_input_directions():
    rng = np.random.default_rng(0)
    n, l, p = 4, 3, 1
    A0 = rng.standard_normal((n, n))
    P = A0 @ A0.T + np.eye(n)
    C, G, R = rng.standard_normal((l, n)), rng.standard_normal((n, p)), np.diag([0.5, 1.0, 2.0])
    m = StepMatrices(A=np.eye(n)[None], Q=np.eye(n)[None], C=C[None], R=R[None], G=G[None])
    T, Ti, TF = gate_coordinates(P[None], m, 1.2, 1.1)
    S = 1.2 * C @ P @ C.T + 1.1 * R
    np.testing.assert_allclose(T[0] @ S @ T[0].T, np.eye(l), atol=1e-12)  # unit covariance
    np.testing.assert_allclose(Ti[0] @ T[0], np.eye(l), atol=1e-12)
    TFG = T[0] @ C @ G
    np.testing.assert_allclose(TFG[p:], 0.0, atol=1e-12)  # only the first p coordinates see the input
    np.testing.assert_allclose(TFG[:p], TF[0], atol=1e-12)
    # the first p coordinates are T_F times the consistent-form input estimate M r (line 6)
    r = rng.standard_normal(l)
    Si = np.linalg.inv(S)
    F = C @ G
    M = np.linalg.solve(F.T @ Si @ F, F.T @ Si)
    np.testing.assert_allclose((T[0] @ r)[:p], TF[0] @ (M @ r), atol=1e-12)


# -- interface ----------------------------------------------------------------------------------------
def test_batch_equals_single_trials_and_step_equals_run():
    system, X, Y, D = _demo(5, 7, outlier_prob=0.05, d_amplitude=(5.0, 10.0), steps=150)
    est = PersistenceISE(system, X0, P0)
    batch = est.run(Y)
    for b in range(Y.shape[0]):
        one = est.run(Y[b])
        np.testing.assert_allclose(batch.x[b], one.x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch.d[b], one.d, rtol=1e-12, atol=1e-12)
    stepper = PersistenceISE(system, X0, P0)
    xs = np.array([stepper.step(y).x for y in Y[0]])
    np.testing.assert_allclose(xs, batch.x[0], rtol=1e-12, atol=1e-12)


def test_missing_rows():
    system, X, Y, D = _demo(3, 8, outlier_prob=0.05, steps=120)
    Y = Y.copy()
    Y[0, 10, 1] = np.nan  # one row of one trial
    Y[1, 30:33, :] = np.nan  # every row: prediction only
    Y[2, 50, 0] = np.nan
    est = PersistenceISE(system, X0, P0)
    res = est.run(Y)
    assert np.all(res.failed_step == -1) and np.all(np.isfinite(res.x))
    A = system.horizon(0, 1).A[0]
    np.testing.assert_allclose(res.x[1, 30:33], (A @ res.x[1, 29:32].T).T, rtol=1e-12, atol=1e-12)  # predictions
    # rows without any gap before the first missing step equal the run without the gap
    clean = est.run(np.where(np.isnan(Y), 0.0, Y))
    np.testing.assert_allclose(res.x[0, :10], clean.x[0, :10], rtol=1e-12, atol=1e-12)
    # each trial alone gives the same as in the batch (per-trial memory, per-trial covariances)
    for b in range(3):
        np.testing.assert_allclose(est.run(Y[b]).x, res.x[b], rtol=1e-12, atol=1e-12)
    assert np.all(np.isnan(res.d[1, 30:33]))  # no input estimate without a measurement


def test_bad_parameters_are_typed_errors():
    system = _reliability_example()
    for w in (0, -1, 2.5, True, "3"):
        with pytest.raises(ParameterRangeError, match="window"):
            PersistenceISE(system, np.zeros(2), np.eye(2), window=w)
    with pytest.raises(ArgumentTypeError, match="contamination"):
        PersistenceISE(system, np.zeros(2), np.eye(2), contamination=0.05)
    with pytest.raises(ArgumentTypeError, match="refilter"):
        PersistenceISE(system, np.zeros(2), np.eye(2), refilter=1)
    with pytest.raises(ParameterRangeError, match=r"contamination\.K must be a scalar"):
        PersistenceISE(system, np.zeros(2), np.eye(2), contamination=Contamination(eps=[0.05, 0.1]))
    with pytest.raises(ArgumentTypeError, match="confirm"):
        PersistenceISE(system, np.zeros(2), np.eye(2), confirm="yes")
    for v in (0.0, -1.0, True, "3"):
        with pytest.raises(ParameterRangeError, match="consistency"):
            PersistenceISE(system, np.zeros(2), np.eye(2), consistency=v)
    for v in (0, 2.5, True):
        with pytest.raises(ParameterRangeError, match="hold"):
            PersistenceISE(system, np.zeros(2), np.eye(2), hold=v)
    with pytest.raises(ParameterRangeError, match="rank_rtol"):
        PersistenceISE(system, np.zeros(2), np.eye(2), rank_rtol=2.0)
    with pytest.raises(DimensionError, match="Y"):
        PersistenceISE(system, np.zeros(2), np.eye(2)).run(np.zeros((5, 3)))
    with pytest.raises(ParameterRangeError, match="compiled"):
        PersistenceISE(system, np.zeros(2), np.eye(2)).run(np.zeros((5, 2)), backend="compiled")


def test_exported_and_registered():
    from drise_opt.experiments.estimators import ESTIMATORS, INPUT_ESTIMATORS, linear_estimators

    assert do.PersistenceISE is PersistenceISE
    assert "PG-ISE" in ESTIMATORS and "PG-ISE" in INPUT_ESTIMATORS
    est = linear_estimators(LinearScenario(), ("PG-ISE",))["PG-ISE"](linear_target(), X0, P0)
    assert isinstance(est, PersistenceISE) and est.method == "PG-ISE"


# -- behaviour ----------------------------------------------------------------------------------------
def test_one_outlier_on_the_reliability_example_does_not_diverge():
    """Paper DRISE with clipping diverges at rate 1.069 after this outlier; the gate releases instead."""
    system = _reliability_example()
    Y = np.zeros((1000, 2))
    Y[20] = [30.0, -30.0]
    for w in (1, 2, 3, 5):
        res = PersistenceISE(
            system,
            np.zeros(2),
            np.eye(2),
            Contamination(eps=0.05),
            window=w,
            state_set=MomentSet(theta2=1.1),
            noise_set=MomentSet(theta2=1.05),
        ).run(Y)
        assert np.all(np.isfinite(res.x))
        assert np.linalg.norm(res.x[-1]) < 1e-6
        assert np.max(np.linalg.norm(res.x, axis=1)) < 100.0
    drise = DRISE(
        system, np.zeros(2), np.eye(2), MomentSet(theta2=1.1), MomentSet(theta2=1.05), Contamination(eps=0.05)
    ).run(Y)
    assert np.linalg.norm(drise.x[-1]) > 1e20  # the reference does diverge on these data


def test_random_outliers_on_the_reliability_example_never_diverge():
    system = _reliability_example()
    rng = np.random.default_rng(11)
    B, N = 40, 600
    Y = 0.3 * rng.standard_normal((B, N, 2))
    hit = rng.random((B, N, 2)) < 0.05
    Y = Y + hit * rng.choice([-30.0, 30.0], size=(B, N, 2))
    res = PersistenceISE(system, np.zeros(2), np.eye(2), window=3).run(Y)
    assert np.all(res.failed_step == -1)
    assert np.max(np.abs(res.x)) < 200.0


def _rmse_table(R, seed, **kw):
    system, X, Y, D = _demo(R, seed, **kw)
    sets = (MomentSet(theta2=1.05), MomentSet(), Contamination(eps=0.05))
    out = {}
    for name, est in (
        ("ISE", ISE(system, X0, P0)),
        ("DRISE", DRISE(system, X0, P0, *sets)),
        ("PG-ISE", PersistenceISE(system, X0, P0)),
    ):
        res = est.run(Y, keep=("x", "d"))
        out[name] = (rmse(res.x - X), rmse(res.d - D))
    return out


def test_tracks_a_persistent_input_step_like_ise():
    """A persistent input step (one switch of the demo's input at k = 200), no outliers, 30 runs: RMSE(x)
    within 5 % of ISE's (measured: 0.304 vs 0.324, 6 % better; RMSE(d) 3.27 vs 4.01) and RMSE(d) no worse."""
    t = _rmse_table(30, 21, outlier_prob=0.0, d_frequency=np.pi / 200)
    ise_x, pg_x = t["ISE"][0].mean(), t["PG-ISE"][0].mean()
    assert pg_x < 1.05 * ise_x
    assert t["PG-ISE"][1].mean() < 1.0 * t["ISE"][1].mean()


def test_beats_ise_and_drise_clearly_with_isolated_outliers():
    """The demo (square-wave input) with 5 % outliers of 15 sigma, 30 runs: RMSE(x) at most 70 % of
    ISE's and DRISE's (measured: 0.55 vs 1.13 and 1.03), RMSE(d) at most 50 % (4.0 vs 13.9), and
    paired per run it is better in at least 90 % of the runs (measured 29 of 30: in one run two outliers of
    one sign on consecutive steps are taken for an input change and let through)."""
    t = _rmse_table(30, 22, outlier_prob=0.05)
    pg = t["PG-ISE"]
    for ref in ("ISE", "DRISE"):
        assert pg[0].mean() < 0.7 * t[ref][0].mean()
        assert pg[1].mean() < 0.5 * t[ref][1].mean()
        assert np.mean(pg[0] < t[ref][0]) >= 0.9


def _fading_input_data(seed: int, N: int = 300, fade: tuple[int, int] = (100, 200), s_low: float = 1e-3):
    """The demo with its first input column scaled by ``s_low`` on ``fade``: the input direction is almost
    unobservable there (as ``d_beta`` is for a car at rest, whose column of G is proportional to v)."""
    H = linear_target().horizon(0, 1)
    A, G0, Q, R = H.A[0], H.G[0], H.Q[0], H.R[0]
    s = np.ones(N + 1)
    s[fade[0] : fade[1]] = s_low
    Gs = np.stack([G0 * np.array([sk, 1.0]) for sk in s])
    system = LTVSystem(A=A, C=np.eye(4), Q=Q, R=R, G=Gs)
    rng = np.random.default_rng(seed)
    d = np.array([2.0, 4.0])
    x, X, Y = X0.copy(), [], []
    for k in range(N):
        x = A @ x + Gs[k] @ d + rng.multivariate_normal(np.zeros(4), Q)
        X.append(x)
        Y.append(x + rng.multivariate_normal(np.zeros(4), R))
    return system, np.array(X), np.array(Y)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_weakly_observable_input_direction_does_not_corrupt_the_centre(seed):
    """The vehicle derailment, reduced: while an input direction is almost unobservable its one-step estimates
    are huge; the centre must weight them by their information (T_F^T T_F), or, once the direction is
    observable again, T_F d_c is a gate offset of thousands of sigma and clipping towards it throws the state
    away (the former centre, a plain average of d_hat: maximum state error 14 and 26 on seeds 0 and 1, ISE 0.8)."""
    system, X, Y = _fading_input_data(seed)
    ise = ISE(system, X0, P0).run(Y)
    pg = PersistenceISE(system, X0, P0).run(Y)
    assert np.abs(pg.x - X).max() < 1.5 * np.abs(ise.x - X).max()
    assert rmse(pg.x - X) < 1.05 * rmse(ise.x - X)


def test_the_vehicle_runs_that_derailed_stay_on_the_road():
    """Vehicle, input (0.2 rad, 4 m/s^2), 5 % outliers of 10 sigma, seed 0: runs 4 and 9 left the road with the
    former centre (RMSE(x) 31 and 135, ISE 0.98 and 1.04). The car stops there (d_a = -4 m/s^2 beats the
    controller's 3 m/s^2), and at rest d_beta is unobservable (mechanism: the test above)."""
    from drise_opt.experiments import VehicleExperiment, run

    cfg = VehicleExperiment(methods=("ISE", "PG-ISE"), d_amplitude=(0.2, 4.0), outlier_prob=0.05)
    out = run(cfg, runs=[4, 9], seed=0)
    t = out.runs.pivot(index="run", columns="method", values="rmse_x")
    assert not out.runs.failed.any()
    assert np.all(t["PG-ISE"] < t["ISE"])  # measured 0.58 and 0.60 vs 0.98 and 1.04


def test_the_centre_is_a_discounted_weighted_least_squares_estimate():
    """centre_update / centre_estimate against a direct weighted least squares (lstsq on stacked rows) for
    d_c, and against a Monte Carlo of that estimator for its covariance V; a restart drops the past."""
    from drise_opt.filters.memory import CENTRE_WEIGHT, centre_estimate, centre_update, centre_width

    rng = np.random.default_rng(5)
    p, steps, lam, restart = 2, 12, CENTRE_WEIGHT, 4
    TFs = [np.triu(rng.standard_normal((p, p))) + 2.0 * np.eye(p) for _ in range(steps)]
    TFs[7] = TFs[7] * np.array([[1e-9], [1.0]])  # a step that carries no information on the first direction
    d_true = np.array([0.7, -1.3])
    M = 4000
    C = np.stack([np.stack([T @ d_true for T in TFs])] * M) + rng.standard_normal((M, steps, p))
    centre = np.zeros((M, centre_width(p)))
    for t in range(steps):
        centre = centre_update(centre, p, TFs[t][None], C[:, t], lam, np.full(M, t == restart), np.ones(M, bool))
    d_c, V = centre_estimate(centre, p)
    w = np.array(
        [0.0 if t < restart else (1.0 if t == restart else lam) * (1 - lam) ** (steps - 1 - t) for t in range(steps)]
    )
    rows = np.concatenate([np.sqrt(w[t]) * TFs[t] for t in range(steps)])
    for j in range(3):
        rhs = np.concatenate([np.sqrt(w[t]) * C[j, t] for t in range(steps)])
        np.testing.assert_allclose(d_c[j], np.linalg.lstsq(rows, rhs, rcond=None)[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(V[0], np.cov(d_c.T), rtol=0.1, atol=0.01)  # V is the estimator's covariance


def test_an_outlier_burst_along_the_input_is_not_taken_for_an_input_change():
    """Three equal outliers of 10 sigma on v_x (rows 150-152), no input, window 3: the plain run-length rule releases
    them as an input change (max state error 1.8-2.5 in rows 148-170); the confirmation (the branch that
    accepted the run sees the input back at its old level) keeps them clipped (0.9-1.6; mean 0.59x)."""
    sc = LinearScenario(d_amplitude=(0.0, 0.0), outlier_prob=0.0, steps=300)
    _, X, Y, _ = _demo(5, 1, d_amplitude=(0.0, 0.0), outlier_prob=0.0, steps=300)
    Y = Y.copy()
    Y[:, 150:153, 2] += 10.0 * np.sqrt(sc.r_vel)
    system = linear_target(sc)
    err = {}
    for conf in (False, True):
        x = PersistenceISE(system, X0, P0, window=3, confirm=conf).run(Y).x
        err[conf] = np.abs(x[:, 148:170] - X[:, 148:170]).max(axis=(1, 2))
    assert np.all(err[True] < err[False]) and err[True].mean() < 0.7 * err[False].mean()


def test_dense_large_outliers_with_a_small_input_are_no_longer_let_through():
    """The losing regime of the first version: input (0.05, 1), 10 % outliers of 30 sigma, 40 runs. Its plain
    run-length rule (window=3, confirm=False) is 3.0x DRISE (clip d) in RMSE(x) (measured 1.22 vs 0.41); the
    default (window 4, confirmation) at most 1.35x (measured on 100 runs: 1.14x; window 3: 1.78x)."""
    from drise_opt.experiments.estimators import linear_estimators

    sc = LinearScenario(d_amplitude=(0.05, 1.0), outlier_prob=0.1, outlier_size=30.0)
    system, X, Y, D = _demo(40, 0, d_amplitude=(0.05, 1.0), outlier_prob=0.1, outlier_size=30.0)
    clip = linear_estimators(sc, ("DRISE (clip d)",))["DRISE (clip d)"](system, X0, P0).run(Y, keep=("x", "d"))
    ref = rmse(clip.x - X).mean()
    plain = rmse(PersistenceISE(system, X0, P0, window=3, confirm=False).run(Y, keep=("x", "d")).x - X).mean()
    new = rmse(PersistenceISE(system, X0, P0).run(Y, keep=("x", "d")).x - X).mean()
    assert plain > 2.0 * ref
    assert new < 1.35 * ref


def test_extended_equals_linear_on_a_linear_model():
    """ExtendedPersistenceISE on a linear CasadiModel is PersistenceISE (outliers added, so the gate acts)."""
    import casadi as ca

    from drise_opt.filters import ExtendedPersistenceISE
    from drise_opt.models import CasadiModel
    from tests.helpers import random_system, simulate

    rng = np.random.default_rng(31)
    n, l, p, m = 4, 3, 2, 1
    mats = random_system(rng, n, l, p, m)
    dt = 0.1
    x, u, d = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("d", p)
    Ac = (mats["A"] - np.eye(n)) / dt
    f = ca.mtimes(ca.DM(Ac), x) + ca.mtimes(ca.DM(mats["B"] / dt), u) + ca.mtimes(ca.DM(mats["G"] / dt), d)
    model = CasadiModel(x, u, d, f, h=ca.mtimes(ca.DM(mats["C"]), x), dt=dt, method="euler")
    system = LTVSystem(**mats)
    _, Y, U, _ = simulate(system, 80, rng, d_fn=lambda i: np.array([3.0 * np.sign(np.sin(0.1 * i)), 1.0]))
    Y = Y + (rng.random(Y.shape) < 0.05) * 20.0
    a = PersistenceISE(system, np.ones(4), np.eye(4)).run(Y, U)
    b = ExtendedPersistenceISE(model, mats["Q"], mats["R"], np.ones(4), np.eye(4)).run(Y, U)
    assert a.n_clipped.sum() > 0
    np.testing.assert_allclose(b.x, a.x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.d, a.d, rtol=1e-9, atol=1e-9)


def test_vehicle_experiment_accepts_it():
    from drise_opt.experiments import VehicleExperiment, run

    out = run(VehicleExperiment(methods=("ISE", "PG-ISE"), steps=200, outlier_prob=0.05), runs=2, seed=0)
    rows = out.runs[out.runs.method == "PG-ISE"]
    assert len(rows) == 2 and not rows.failed.any() and np.all(np.isfinite(rows.rmse_x))


@pytest.mark.parametrize("with_input", [True, False])
def test_the_closed_form_it_runs_is_the_min_max_update(with_input):
    """The update the gate feeds is DRISE's consistent form with K = inf (DRE's without G): checked against
    the min-max SDP along a run. verify_run runs the estimator's kernel with the plain prediction, so the
    gated estimator (eps = 0.05) is checked the same way: the gate acts on the measurement before it."""
    from drise_opt.verify import verify_run

    system = linear_target() if with_input else _no_input_system()
    _, X, Y, _ = _demo(1, 9, outlier_prob=0.0, steps=30)
    sx, sv = MomentSet(theta2=1.1), MomentSet(theta2=1.05)
    for eps in (0.0, 0.05):
        est = PersistenceISE(system, X0, P0, Contamination(eps=eps), state_set=sx, noise_set=sv)
        ver = verify_run(system, X0, P0, Y[0], method=est, state_set=sx, noise_set=sv, form="consistent", every=10)
        assert ver.ok, ver.failures()


# -- the reductions on random systems (hypothesis) -------------------------------------------------
from hypothesis import given, settings  # noqa: E402

from tests.helpers import random_spd, simulate, systems  # noqa: E402


def _with_outliers(Y, rng, scale=20.0):
    return Y + (rng.random(Y.shape) < 0.1) * rng.choice([-scale, scale], size=Y.shape)


@settings(max_examples=30, deadline=None)
@given(systems(with_input=True))
def test_window_one_is_ise_on_random_systems(sys_seed):
    system, seed = sys_seed
    rng = np.random.default_rng(seed + 2)
    X, Y, U, D = simulate(system, 30, rng, d_fn=lambda i: 3.0 * np.sign(np.sin(0.3 * i)) * np.ones(system.p))
    Y = _with_outliers(Y, rng)
    x0, P0 = np.zeros(system.n), random_spd(rng, system.n)
    a = ISE(system, x0, P0).run(Y, U)
    b = PersistenceISE(system, x0, P0, window=1).run(Y, U)
    trP = np.trace(a.P, axis1=1, axis2=2)  # as in test_reductions: before a diverging ISE amplifies rounding
    k = max(int(np.argmax(np.append(trP > 1e3 * trP[0], True))), 1)
    np.testing.assert_allclose(b.x[:k], a.x[:k], atol=1e-10 * (1 + np.abs(a.x[:k]).max()), rtol=0)
    np.testing.assert_allclose(b.d[:k], a.d[:k], atol=1e-10 * (1 + np.abs(a.d[:k]).max()), rtol=0)


@settings(max_examples=30, deadline=None)
@given(systems(with_input=False))
def test_never_releasing_without_input_is_dre_on_random_systems(sys_seed):
    system, seed = sys_seed
    rng = np.random.default_rng(seed + 3)
    X, Y, U, _ = simulate(system, 30, rng)
    Y = _with_outliers(Y, rng)
    x0, P0 = np.zeros(system.n), random_spd(rng, system.n)
    sx, sv, c = MomentSet(theta2=1.2), MomentSet(theta2=1.1), Contamination(eps=0.1)
    a = DRE(system, x0, P0, sx, sv, c, whitening="cholesky").run(Y, U)
    b = PersistenceISE(system, x0, P0, c, window=None, state_set=sx, noise_set=sv, huber_covariance=True).run(Y, U)
    np.testing.assert_allclose(b.x, a.x, atol=1e-9 * (1 + np.abs(a.x).max()), rtol=0)
    np.testing.assert_allclose(b.P, a.P, atol=1e-9 * (1 + np.abs(a.P).max()), rtol=0)


def test_a_trial_whose_covariance_overflowed_fails_alone():
    """A non-finite prediction of one trial is that trial's recorded NumericalError; the other goes on."""
    est = PersistenceISE(linear_target(), np.zeros((2, 4)), np.stack([P0, P0]))
    pred = est._predictor(1)
    P = np.stack([P0, np.full((4, 4), np.nan)])
    *_, invalid = pred(np.zeros((2, 4)), P, None, 0, 100.0 * np.ones((2, 4)), None)
    assert set(invalid) == {1} and "not finite" in str(invalid[1])
    system, X, Y, D = _demo(2, 12, outlier_prob=0.05, steps=50)
    Y = Y.copy()
    Y[1, 20, 0] = 1e308  # overflows trial 1 only
    res = est.run(Y)
    assert res.failed_step[0] == -1 and res.failed_step[1] > 0 and "NumericalError" in res.failure[1]
    with pytest.raises(do.NumericalError):
        PersistenceISE(linear_target(), X0, P0).run(Y[1])
