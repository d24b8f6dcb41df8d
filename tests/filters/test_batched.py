"""The batched engine: batched equals looped, per-trial parameters, missing rows and failures; the
compiled path equals the numpy path; memory options."""

from __future__ import annotations

import numpy as np
import pytest

import drise_opt as do
from drise_opt import (
    DRE,
    DRISE,
    ISE,
    Contamination,
    KalmanFilter,
    KLRobustKalmanFilter,
    LTVSystem,
    MomentSet,
    WassersteinKalmanFilter,
)
from drise_opt.errors import IndefiniteInnovationError, NumericalError, ParameterRangeError
from drise_opt.filters.compiled import CompiledSpec, run_compiled
from drise_opt.filters.native import native_available
from tests.helpers import random_spd, random_system

FIELDS = ("x", "P", "d", "Pd", "innovation", "normalized_innovation", "S_min_eig")
B, N = 5, 60


def _close(a, b, tol, what=""):
    """Equal to ``tol`` relative to the size of the numbers, NaN where NaN (missing rows, failures)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=f"{what}: NaN pattern")
    m = ~np.isnan(a)
    if m.any():
        scale = max(1.0, float(np.abs(b[m]).max()))
        assert float(np.abs(a[m] - b[m]).max()) <= tol * scale, what


def _equal_results(res, refs, tol, fields=FIELDS):
    for b, ref in enumerate(refs):
        for f in fields:
            _close(getattr(res, f)[b], getattr(ref, f), tol, f"trial {b}, {f}")
        np.testing.assert_array_equal(res.n_clipped[b], ref.n_clipped)
        np.testing.assert_array_equal(res.S_rank[b], ref.S_rank)
        assert int(res.failed_step[b]) == int(ref.failed_step)


@pytest.fixture(scope="module")
def setup():
    rng = np.random.default_rng(11)
    mats = random_system(rng, 4, 4, 2, 1)
    system = LTVSystem(**mats)
    Y = rng.standard_normal((B, N, 4)) * 2.0
    Y[1, 10:13, 0] = np.nan  # per-trial missing rows: one row
    Y[2, 20, :] = np.nan  # all rows
    Y[3, 30:32, 1:4] = np.nan  # three rows: rank(C_rows G) = 2 breaks for ISE/DRISE
    Y[0, 5, :2] = 40.0  # an outlier for the clipping
    U = rng.standard_normal((B, N, 1))
    x0 = rng.standard_normal((B, 4))
    P0 = np.stack([random_spd(rng, 4) for _ in range(B)])
    return system, Y, U, x0, P0


THETA_X = np.array([1.0, 1.05, 1.2, 1.02, 1.3])
THETA_V = np.array([1.0, 1.0, 1.1, 1.02, 1.0])
EPS = np.array([0.0, 0.05, 0.1, 0.02, 0.2])

ROBUST = [
    dict(),
    dict(whitening="range"),
    dict(whitening="cholesky"),
    dict(form="consistent"),
    dict(form="consistent", whitening="range"),
    dict(clip_input=True),
    dict(clip_input=True, whitening="range", form="consistent"),
]


def _drise(system, x0, P0, tx, tv, eps, **opts):
    return DRISE(system, x0, P0, MomentSet(theta2=tx), MomentSet(theta2=tv), Contamination(eps=eps), **opts)


@pytest.mark.parametrize("opts", ROBUST, ids=[str(o) or "default" for o in ROBUST])
def test_drise_batched_equals_looped(setup, opts):
    system, Y, U, x0, P0 = setup
    if opts.get("whitening") == "cholesky":
        tv = np.minimum(THETA_V, THETA_X - 0.01)  # S_k positive definite needs theta2x > theta2v
        tv = np.maximum(tv, 1.0)
        tx = np.maximum(THETA_X, tv + 0.01)
    else:
        tx, tv = THETA_X, THETA_V
    res = _drise(system, x0, P0, tx, tv, EPS, **opts).run(Y, U)
    assert res.batch_size == B and res.x.shape == (B, N, 4) and res.d.shape == (B, N, 2)
    refs = [
        _drise(system, x0[b], P0[b], float(tx[b]), float(tv[b]), float(EPS[b]), **opts).run(Y[b], U[b])
        for b in range(B)
    ]
    _equal_results(res, refs, 1e-12)


@pytest.mark.parametrize(
    "make",
    [
        lambda s, x0, P0, b: KalmanFilter(s, x0, P0),
        lambda s, x0, P0, b: ISE(s, x0, P0),
        lambda s, x0, P0, b: DRE(
            s,
            x0,
            P0,
            MomentSet(theta2=THETA_X if b is None else THETA_X[b]),
            contamination=Contamination(eps=EPS if b is None else EPS[b]),
        ),
        lambda s, x0, P0, b: DRE(
            s, x0, P0, MomentSet(theta2=1.1), contamination=Contamination(0.05), whitening="range"
        ),
        lambda s, x0, P0, b: WassersteinKalmanFilter(
            s, x0, P0, radius=np.array([0.0, 0.1, 0.2, 0.05, 0.3]) if b is None else [0.0, 0.1, 0.2, 0.05, 0.3][b]
        ),
        lambda s, x0, P0, b: KLRobustKalmanFilter(
            s, x0, P0, tolerance=np.array([0.0, 0.01, 0.1, 0.05, 0.2]) if b is None else [0.0, 0.01, 0.1, 0.05, 0.2][b]
        ),
    ],
    ids=["KF", "ISE", "DRE-per-trial", "DRE-range", "Wasserstein", "KL"],
)
def test_every_filter_batched_equals_looped(setup, make):
    system, Y, U, x0, P0 = setup
    res = make(system, x0, P0, None).run(Y, U)
    refs = [make(system, x0[b], P0[b], b).run(Y[b], U[b]) for b in range(B)]
    _equal_results(res, refs, 1e-12)


def test_one_record_for_a_parameter_grid(setup):
    """A 2-D Y with per-trial parameters evaluates the whole grid on the same data."""
    system, Y, U, x0, P0 = setup
    grid = np.array([1.0, 1.1, 1.2])
    res = DRE(system, x0[0], P0[0], MomentSet(theta2=grid), contamination=Contamination(0.05)).run(Y[0], U[0])
    assert res.x.shape == (3, N, 4)
    for b, t in enumerate(grid):
        ref = DRE(system, x0[0], P0[0], MomentSet(theta2=float(t)), contamination=Contamination(0.05)).run(Y[0], U[0])
        _close(res.x[b], ref.x, 1e-12)


def test_shared_covariance_is_computed_once_and_stored_once():
    rng = np.random.default_rng(3)
    system = LTVSystem(**random_system(rng, 3, 2, 1))
    Y = rng.standard_normal((50, 40, 2))
    res = DRISE(system, np.zeros(3), np.eye(3), MomentSet(theta2=1.1), contamination=Contamination(0.05)).run(Y)
    assert res.P.strides[0] == 0  # one covariance sequence for every trial (a broadcast view)
    ref = DRISE(system, np.zeros(3), np.eye(3), MomentSet(theta2=1.1), contamination=Contamination(0.05)).run(Y[7])
    _close(res.x[7], ref.x, 1e-12)
    _close(res.P[7], ref.P, 1e-12)
    Y[4, 3, 0] = np.nan  # a missing row in one trial: that trial's covariance differs from then on
    res2 = DRISE(system, np.zeros(3), np.eye(3), MomentSet(theta2=1.1), contamination=Contamination(0.05)).run(Y)
    assert res2.P.strides[0] != 0
    ref4 = DRISE(system, np.zeros(3), np.eye(3), MomentSet(theta2=1.1), contamination=Contamination(0.05)).run(Y[4])
    _close(res2.P[4], ref4.P, 1e-12)
    _close(res2.P[5], ref.P * 0 + res.P[5], 1e-12)


def test_a_failing_trial_does_not_stop_or_poison_the_others(setup):
    """Paper form with theta2x < theta2v has an indefinite S_k: those trials fail at step 1."""
    system, Y, U, x0, P0 = setup
    tx = np.array([1.1, 1.0, 1.1, 1.0, 1.2])
    tv = np.array([1.0, 1.3, 1.0, 1.2, 1.0])
    est = _drise(system, x0, P0, tx, tv, 0.05)
    res = est.run(Y, U)
    np.testing.assert_array_equal(res.failed_step, [-1, 1, -1, 1, -1])
    assert res.failed.tolist() == [False, True, False, True, False]
    assert "IndefiniteInnovationError" in res.failure[1] and "theta2^x = 1" in res.failure[1]
    assert np.isnan(res.x[1]).all() and np.isnan(res.P[3]).all()
    for b in (0, 2, 4):
        ref = _drise(system, x0[b], P0[b], float(tx[b]), float(tv[b]), 0.05).run(Y[b], U[b])
        _close(res.x[b], ref.x, 1e-12)
    with pytest.raises(IndefiniteInnovationError, match=r"at time step k = 1 \(trial 1\)"):
        est.run(Y, U, on_failure="raise")
    with pytest.raises(ParameterRangeError, match="on_failure must be one of"):
        est.run(Y, U, on_failure="ignore")


def test_divergence_is_reported_not_silent():
    """An unstable unobserved mode overflows: the step where x or P stops being finite is named."""
    system = LTVSystem(A=np.diag([0.5, 1.2]), C=[[1.0, 0.0]], Q=np.eye(2), R=np.eye(1))
    kf = KalmanFilter(system, np.zeros(2), np.eye(2))
    with pytest.raises(NumericalError, match=r"at time step k = \d+: .*not finite"):
        kf.run(np.zeros((2000, 1)))
    res = kf.run(np.zeros((2, 2000, 1)))
    assert np.all(res.failed_step > 1000) and "not finite" in res.failure[0]
    assert np.all(np.isfinite(res.P[0, : res.failed_step[0] - 1]))


def test_keep_stores_only_the_requested_fields(setup):
    system, Y, U, x0, P0 = setup
    est = _drise(system, x0, P0, THETA_X, THETA_V, EPS)
    res = est.run(Y, U, keep=("x", "d"))
    full = est.run(Y, U)
    assert res.P is None and res.innovation is None and res.x.shape == (B, N, 4)
    _close(res.x, full.x, 0.0)
    _close(res.d, full.d, 0.0)
    with pytest.raises(ParameterRangeError, match="keep must be"):
        est.run(Y, U, keep=("x", "gain"))
    with pytest.raises(ParameterRangeError, match="keep must be"):
        est.run(Y, U, keep="x")


def test_batched_step_equals_batched_run(setup):
    system, Y, U, x0, P0 = setup
    est = _drise(system, x0, P0, THETA_X, THETA_V, EPS)
    res = est.run(Y[:, :8], U[:, :8], on_failure="raise")
    for i in range(8):
        out = est.step(Y[:, i], U[:, i])
        _close(out.x, res.x[:, i], 0.0)
        _close(np.broadcast_to(out.P, res.P[:, i].shape), res.P[:, i], 0.0)
    assert est.k == 8 and est.x.shape == (B, 4)


def test_batch_sizes_must_agree(setup):
    system, Y, U, x0, P0 = setup
    with pytest.raises(do.DimensionError, match="different batch sizes"):
        DRE(system, x0[:3], P0[0], MomentSet(theta2=THETA_X))
    with pytest.raises(do.DimensionError, match="Y holds 5 trials but the estimator is batched over 3"):
        DRE(system, x0[:3], P0[0]).run(Y, U)
    with pytest.raises(do.DimensionError, match=r"x0 must have shape \(4,\) or \(B,\)"):
        DRE(system, np.zeros((2, 3)), P0[0])


# ------------------------------------------------------------------------------- compiled path
needs_compiler = pytest.mark.skipif(not native_available(), reason="no C compiler for the native path")

COMPILED = [
    ("KF", lambda s, x0, P0: KalmanFilter(s, x0, P0)),
    ("ISE", lambda s, x0, P0: ISE(s, x0, P0)),
    ("DRE", lambda s, x0, P0: DRE(s, x0, P0, MomentSet(theta2=THETA_X), contamination=Contamination(eps=EPS))),
    ("DRISE", lambda s, x0, P0: _drise(s, x0, P0, THETA_X, THETA_V, EPS)),
    (
        "DRISE-range-consistent",
        lambda s, x0, P0: _drise(s, x0, P0, THETA_X, THETA_V, EPS, whitening="range", form="consistent"),
    ),
    (
        "DRISE-cholesky-clip",
        lambda s, x0, P0: _drise(s, x0, P0, THETA_X + 0.05, THETA_V, EPS, whitening="cholesky", clip_input=True),
    ),
]


@needs_compiler
@pytest.mark.parametrize("name,make", COMPILED, ids=[c[0] for c in COMPILED])
def test_compiled_equals_numpy(setup, name, make):
    system, Y, U, x0, P0 = setup
    Yc = np.nan_to_num(Y, nan=0.3)  # the compiled path takes records without missing rows
    est = make(system, x0, P0)
    a = est.run(Yc, U, backend="numpy")
    b = est.run(Yc, U, backend="compiled")
    for f in FIELDS:
        _close(getattr(b, f), getattr(a, f), 1e-10, f)
    np.testing.assert_array_equal(a.n_clipped, b.n_clipped)
    np.testing.assert_array_equal(a.S_rank, b.S_rank)


@needs_compiler
def test_compiled_time_varying_system_with_known_input():
    rng = np.random.default_rng(5)
    T = 41
    mats = random_system(rng, 3, 3, 1, 2)
    A = np.stack([mats["A"] * (1 + 0.1 * np.sin(0.2 * k)) for k in range(T)])
    C = np.stack([mats["C"] + 0.05 * np.cos(0.3 * k) for k in range(T)])
    system = LTVSystem(A=A, C=C, Q=mats["Q"], R=mats["R"], B=mats["B"], G=mats["G"])
    Y = rng.standard_normal((4, T - 1, 3))
    U = rng.standard_normal((4, T - 1, 2))
    est = _drise(system, np.zeros(3), np.eye(3), np.array([1.0, 1.1, 1.2, 1.3]), 1.0, 0.05)
    a, b = est.run(Y, U, backend="numpy"), est.run(Y, U, backend="compiled")
    for f in FIELDS:
        _close(getattr(b, f), getattr(a, f), 1e-10, f)


@needs_compiler
def test_compiled_failures_are_redone_and_reported_by_the_numpy_path(setup):
    system, Y, U, x0, P0 = setup
    Yc = np.nan_to_num(Y, nan=0.3)
    est = _drise(system, x0, P0, np.array([1.1, 1.0, 1.1, 1.0, 1.2]), np.array([1.0, 1.3, 1.0, 1.2, 1.0]), 0.05)
    a, b = est.run(Yc, U, backend="numpy"), est.run(Yc, U, backend="compiled")
    np.testing.assert_array_equal(b.failed_step, a.failed_step)
    np.testing.assert_array_equal(b.failure, a.failure)
    _close(b.x, a.x, 1e-10)
    with pytest.raises(IndefiniteInnovationError, match=r"trial 1"):
        est.run(Yc, U, backend="compiled", on_failure="raise")


def test_casadi_evaluation_equals_numpy_without_a_compiler(setup):
    """The same compiled function evaluated by CasADi's virtual machine (the fallback)."""
    system, Y, U, x0, P0 = setup
    Yc = np.nan_to_num(Y, nan=0.3)[:2, :20]
    est = _drise(system, x0[:2], P0[:2], THETA_X[:2], THETA_V[:2], EPS[:2], whitening="range")
    ref = est.run(Yc, U[:2, :20], backend="numpy")
    spec = est.compiled_spec()
    out = run_compiled(
        spec,
        system.horizon(0, 20),
        x0[:2],
        P0[:2],
        Yc,
        U[:2, :20],
        est._theta(2),
        native=False,
        keep=("x", "P", "normalized_innovation"),
    )
    for f in ("x", "P", "normalized_innovation"):
        _close(out[f], getattr(ref, f), 1e-10, f)
    assert isinstance(spec, CompiledSpec) and not out["bad"].any()


def test_compiled_backend_refuses_what_it_does_not_cover(setup):
    system, Y, U, x0, P0 = setup
    with pytest.raises(ParameterRangeError, match="missing rows"):
        KalmanFilter(system, x0, P0).run(Y, U, backend="compiled")
    with pytest.raises(ParameterRangeError, match="does not cover WassersteinKalmanFilter"):
        WassersteinKalmanFilter(system, x0, P0, radius=0.1).run(np.nan_to_num(Y), U, backend="compiled")
    with pytest.raises(ParameterRangeError, match="backend must be one of"):
        KalmanFilter(system, x0, P0).run(Y, U, backend="jax")


# ------------------------------------------------------------------------ property: random systems
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from tests.helpers import systems  # noqa: E402


@settings(max_examples=15)
@given(
    systems(),
    st.integers(2, 4),
    st.sampled_from(["symmetric", "range"]),
    st.sampled_from(["paper", "consistent"]),
    st.booleans(),
)
def test_property_batched_equals_looped_on_random_systems(sys_seed, Bn, whitening, form, clip):
    """Random dimensions, per-trial thetas/eps, per-trial missing rows; paper-form trials with
    theta2x < theta2v fail alone (recorded), the others equal their own loop."""
    system, seed = sys_seed
    rng = np.random.default_rng(seed)
    n, l, m = system.n, system.l, system.m
    T = 12
    Y = 2.0 * rng.standard_normal((Bn, T, l))
    Y[rng.random((Bn, T, l)) < 0.1] = np.nan
    U = rng.standard_normal((Bn, T, m)) if m else None
    tx = 1.0 + 0.3 * rng.random(Bn)
    tv = 1.0 + 0.3 * rng.random(Bn)
    eps = 0.2 * rng.random(Bn)
    opts = dict(whitening=whitening, form=form, clip_input=clip)
    res = _drise(system, np.zeros(n), np.eye(n), tx, tv, eps, **opts).run(Y, U)
    for b in range(Bn):
        ref = _drise(system, np.zeros(n), np.eye(n), float(tx[b]), float(tv[b]), float(eps[b]), **opts).run(
            Y[b], None if U is None else U[b], on_failure="record"
        )
        assert int(res.failed_step[b]) == int(ref.failed_step)
        for f in ("x", "P", "d"):
            _close(getattr(res, f)[b], getattr(ref, f), 1e-12, f)


def test_compiled_backend_falls_back_without_a_compiler(setup, monkeypatch, tmp_path):
    """No compiler: the same function is evaluated by CasADi; an unusable build warns and falls back."""
    import drise_opt.filters.native as native

    system, Y, U, x0, P0 = setup
    Yc = np.nan_to_num(Y, nan=0.3)[:2, :15]
    est = _drise(system, x0[:2], P0[:2], THETA_X[:2], THETA_V[:2], EPS[:2])
    ref = est.run(Yc, U[:2, :15], backend="numpy")
    monkeypatch.setattr(native, "native_available", lambda: False)
    _close(est.run(Yc, U[:2, :15], backend="compiled").x, ref.x, 1e-10)
    monkeypatch.setattr(native, "native_available", lambda: True)
    monkeypatch.setattr(native, "_compiler", lambda: None)
    monkeypatch.setattr(native, "_LIBS", {})
    with pytest.warns(RuntimeWarning, match="native filter path is unavailable"):
        out = est.run(Yc, U[:2, :15], backend="compiled")
    _close(out.x, ref.x, 1e-10)
