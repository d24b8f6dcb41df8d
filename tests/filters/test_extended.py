"""Extended filters: exact reduction to the linear filters on a linear model; the bicycle."""

import numpy as np
import pytest

from drise_opt import DRE, DRISE, ISE, Contamination, KalmanFilter, LTVSystem, MomentSet
from drise_opt.errors import DimensionError, ParameterRangeError, RankConditionError
from drise_opt.filters import ExtendedDRE, ExtendedDRISE, ExtendedISE, ExtendedKalmanFilter
from drise_opt.models import kinematic_bicycle
from tests.helpers import linear_casadi_model, random_system, simulate


@pytest.fixture(scope="module")
def linear():
    """A random linear system and the same system as a CasadiModel (Euler with Ac = (A - I)/dt)."""
    rng = np.random.default_rng(31)
    mats = random_system(rng, n=4, l=3, p=2, m=1)
    model = linear_casadi_model(mats, dt=0.1)
    system = LTVSystem(**mats)
    _, Y, U, _ = simulate(system, 60, rng, d_fn=lambda i: np.array([np.sign(np.sin(0.2 * i)), 1.0]))
    return mats, model, system, Y, U


@pytest.mark.parametrize("lin_at", ["zero", "previous"])
@pytest.mark.parametrize(
    "ext,lin,kw",
    [
        (ExtendedKalmanFilter, KalmanFilter, {}),
        (ExtendedISE, ISE, {}),
        (ExtendedDRE, DRE, dict(state_set=MomentSet(theta2=1.2), contamination=Contamination(0.1))),
        (
            ExtendedDRISE,
            DRISE,
            dict(state_set=MomentSet(theta2=1.2), noise_set=MomentSet(theta2=1.1), contamination=Contamination(0.1)),
        ),
        (ExtendedDRISE, DRISE, dict(noise_set=MomentSet(theta2=1.3), form="consistent", whitening="range")),
    ],
)
def test_extended_equals_linear_on_a_linear_model(linear, ext, lin, kw, lin_at):
    mats, model, system, Y, U = linear
    x0, P0 = np.ones(4), np.eye(4)
    a = lin(system, x0, P0, **kw).run(Y, U)
    if ext.uses_input:
        kw = dict(kw, input_linearization=lin_at)
    b = ext(model, mats["Q"], mats["R"], x0, P0, **kw).run(Y, U)
    np.testing.assert_allclose(b.x, a.x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.P, a.P, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.d, a.d, rtol=1e-9, atol=1e-9)
    # step-by-step equals run
    est = ext(model, mats["Q"], mats["R"], x0, P0, **kw)
    for i in range(5):
        np.testing.assert_array_equal(est.step(Y[i], U[i]).x, b.x[i])


def _drive(model, N, rng, d_fn, R):
    """Open-loop drive of the kinematic bicycle with a gentle known input and an unknown input."""
    x = np.array([0.0, 0.0, 0.3, 8.0])
    X, Y, U, D = [], [], [], []
    for k in range(N):
        u = np.array([0.05 * np.sin(0.02 * k), 0.2 * np.cos(0.01 * k)])
        d = d_fn(k)
        x = model.discrete(x, u, d)
        X.append(x), U.append(u), D.append(d)
        Y.append(x + rng.multivariate_normal(np.zeros(4), R))
    return np.array(X), np.array(Y), np.array(U), np.array(D)


def test_extended_ise_tracks_the_unknown_input_on_the_bicycle():
    rng = np.random.default_rng(5)
    model = kinematic_bicycle(dt=0.05)
    R = np.diag([0.1, 0.1, 0.01, 0.001])
    Q = 1e-6 * np.eye(4)
    d_fn = lambda k: np.sign(np.sin(0.005 * k)) * np.array([0.05, 1.0])  # noqa: E731
    X, Y, U, D = _drive(model, 600, rng, d_fn, R)
    x0, P0 = X[0], np.diag([0.1, 0.1, 0.01, 0.01])
    ise = ExtendedISE(model, Q, R, x0, P0, angle_outputs=[2]).run(Y, U)
    ekf = ExtendedKalmanFilter(model, Q, R, x0, P0, angle_outputs=[2]).run(Y, U)
    e_ise = np.sqrt(np.mean(np.sum((ise.x - X) ** 2, axis=1)))
    e_ekf = np.sqrt(np.mean(np.sum((ekf.x - X) ** 2, axis=1)))
    assert e_ise < 0.5 * e_ekf  # the EKF with tiny Q cannot follow the unknown input
    # the acceleration part of d is estimated without bias (averaged over the run)
    err_a = ise.d[100:, 1] - D[100:, 1]
    assert abs(err_a.mean()) < 4 * err_a.std() / np.sqrt(err_a.size) + 0.05


def test_angle_innovation_is_wrapped():
    model = kinematic_bicycle(dt=0.05)
    R = np.diag([0.1, 0.1, 0.01, 0.001])
    x0 = np.array([0.0, 0.0, np.pi - 0.01, 5.0])
    est = ExtendedKalmanFilter(model, 1e-4 * np.eye(4), R, x0, 0.01 * np.eye(4), angle_outputs=[2])
    x_next = model.discrete(x0, np.zeros(2), np.zeros(2))
    y = x_next.copy()
    y[2] = x_next[2] - 2 * np.pi  # the same heading, measured on the other branch
    out = est.step(y, np.zeros(2))
    assert abs(out.innovation[2]) < 1e-9


def test_rank_condition_fails_at_standstill():
    model = kinematic_bicycle(dt=0.05)
    est = ExtendedISE(model, 1e-3 * np.eye(4), np.eye(4), np.zeros(4), np.eye(4))
    with pytest.raises(RankConditionError, match="time step k = 1"):
        est.step(np.zeros(4), np.zeros(2))


def test_extended_bad_input():
    model = kinematic_bicycle(dt=0.05)
    with pytest.raises(DimensionError, match=r"Q must have shape \(4, 4\)"):
        ExtendedKalmanFilter(model, np.eye(3), np.eye(4), np.zeros(4), np.eye(4))
    with pytest.raises(DimensionError, match="angle_outputs"):
        ExtendedKalmanFilter(model, np.eye(4), np.eye(4), np.zeros(4), np.eye(4), angle_outputs=[7])
    est = ExtendedKalmanFilter(model, np.eye(4), np.eye(4), np.zeros(4), np.eye(4))
    with pytest.raises(DimensionError, match="U is required"):
        est.run(np.zeros((3, 4)))
    with pytest.raises(ParameterRangeError, match="input_linearization must be"):
        ExtendedISE(model, np.eye(4), np.eye(4), np.zeros(4), np.eye(4), input_linearization="last")
    with pytest.raises(TypeError, match="model must provide"):
        ExtendedKalmanFilter(object(), np.eye(4), np.eye(4), np.zeros(4), np.eye(4))


@pytest.mark.parametrize(
    "ext,kw",
    [
        (ExtendedKalmanFilter, {}),
        (ExtendedISE, dict(input_linearization="previous")),
        (ExtendedDRE, dict(state_set=MomentSet(theta2=np.array([1.0, 1.1, 1.3])), contamination=Contamination(0.1))),
        (
            ExtendedDRISE,
            dict(
                state_set=MomentSet(theta2=np.array([1.05, 1.1, 1.3])),
                noise_set=MomentSet(theta2=1.05),
                contamination=Contamination(eps=np.array([0.0, 0.05, 0.1])),
                whitening="range",
            ),
        ),
    ],
)
def test_extended_batched_equals_looped_on_the_bicycle(ext, kw):
    """Three vehicles with their own data, x0 and (per-trial) parameters, one call (Function.map)."""
    model = kinematic_bicycle(dt=0.05)
    rng = np.random.default_rng(8)
    Q, R = np.diag([1e-3, 1e-3, 1e-4, 1e-3]), np.diag([0.1, 0.1, 0.01, 0.01])
    Ys, Us, x0s = [], [], []
    for b in range(3):
        X, Y, U, _ = _drive(model, 40, rng, lambda i, b=b: np.array([0.02, 0.3 * b]), R)
        Ys.append(Y), Us.append(U), x0s.append(X[0])
    Y, U, x0 = np.stack(Ys), np.stack(Us), np.stack(x0s)
    Y[1, 7, 2] = np.nan  # a missing heading in one vehicle
    res = ext(model, Q, R, x0, np.eye(4), **kw).run(Y, U)
    assert res.x.shape == (3, 40, 4) and not res.failed.any()
    for b in range(3):
        kwb = {
            k: (v if not hasattr(v, "batch_size") or v.batch_size is None else _trial_set(v, b)) for k, v in kw.items()
        }
        ref = ext(model, Q, R, x0[b], np.eye(4), **kwb).run(Y[b], U[b])
        for f in ("x", "P", "d", "innovation"):
            a, r = getattr(res, f)[b], getattr(ref, f)
            np.testing.assert_array_equal(np.isnan(a), np.isnan(r))
            np.testing.assert_allclose(np.nan_to_num(a), np.nan_to_num(r), rtol=1e-12, atol=1e-12)


def _trial_set(s, b):
    """The scalar set of trial ``b`` of a per-trial MomentSet or Contamination."""
    if isinstance(s, MomentSet):
        return MomentSet(theta2=float(np.asarray(s.theta2)[b]) if np.ndim(s.theta2) else s.theta2)
    return Contamination(eps=float(np.asarray(s.eps)[b]))
