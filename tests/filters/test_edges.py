"""Input edges of the estimators: mis-read inputs are refused or honoured, never silently changed."""

import numpy as np
import pytest

from drise_opt import DRISE, Contamination, KalmanFilter, LTVSystem, MomentSet
from drise_opt.errors import DimensionError, ParameterRangeError, ResultFileError
from drise_opt.filters import EstimationResult, ExtendedDRISE, ExtendedKalmanFilter
from drise_opt.models import kinematic_bicycle
from tests.helpers import random_system


@pytest.fixture(scope="module")
def kf():
    rng = np.random.default_rng(2)
    system = LTVSystem(**random_system(rng, 2, 2))
    return KalmanFilter(system, np.zeros(2), np.eye(2)), rng.standard_normal((30, 2))


def test_masked_entries_and_none_are_missing_rows(kf):
    est, Y = kf
    nan = Y.copy()
    nan[5:9, 0] = np.nan
    masked = np.ma.array(np.where(np.isnan(nan), 1e3, Y), mask=np.isnan(nan))
    ref = est.run(nan)
    np.testing.assert_array_equal(est.run(masked).x, ref.x)  # the masked 1e3 values are not used
    obj = nan.astype(object)
    obj[np.isnan(nan)] = None
    np.testing.assert_array_equal(est.run(obj).x, ref.x)


@pytest.mark.parametrize(
    "bad,match",
    [
        (lambda Y: Y + 1j, "Y must be real, got complex"),
        (lambda Y: Y.astype(str), "Y must contain real numbers"),
        (lambda Y: [list(r) for r in Y[:-1]] + [[1.0]], "Y must be a rectangular array"),
    ],
)
def test_complex_string_and_ragged_measurements_are_refused(kf, bad, match):
    est, Y = kf
    with pytest.raises(DimensionError, match=match):
        est.run(bad(Y))


def test_state_and_input_edges(kf):
    est, Y = kf
    system = est.system
    with pytest.raises(DimensionError, match="x0 must be real"):
        KalmanFilter(system, np.zeros(2) + 1j, np.eye(2))
    with pytest.raises(DimensionError, match="P0 is a masked array"):
        KalmanFilter(system, np.zeros(2), np.ma.array(np.eye(2)))
    with pytest.raises(ParameterRangeError, match=r"rank_rtol must be a real number in \(0, 1\), got None"):
        DRISE(LTVSystem(**random_system(np.random.default_rng(0), 3, 3, 1)), np.zeros(3), np.eye(3), rank_rtol=None)
    # numpy scalars are real numbers
    s3 = LTVSystem(**random_system(np.random.default_rng(0), 3, 3, 1))
    a = DRISE(
        s3, np.zeros(3), np.eye(3), MomentSet(theta2=np.float32(1.25)), contamination=Contamination(np.float64(0.05))
    )
    b = DRISE(s3, np.zeros(3), np.eye(3), MomentSet(theta2=1.25), contamination=Contamination(0.05))
    np.testing.assert_array_equal(a.run(np.ones((5, 3))).x, b.run(np.ones((5, 3))).x)
    assert MomentSet(theta2=np.int64(2)).theta2 == 2.0


def test_extended_filters_check_their_inputs():
    model = kinematic_bicycle(dt=0.05)
    Q, R = 1e-3 * np.eye(4), 0.1 * np.eye(4)
    with pytest.raises(DimensionError, match="x0 contains NaN or inf"):
        ExtendedKalmanFilter(model, Q, R, np.array([0, 0, np.nan, 5.0]), np.eye(4))
    est = ExtendedKalmanFilter(model, Q, R, np.array([0, 0, 0, 5.0]), np.eye(4))
    Y, U = np.zeros((3, 4)), np.zeros((3, 2))
    Y[1, 0] = np.inf
    with pytest.raises(DimensionError, match="Y contains inf"):
        est.run(Y, U)
    U[2, 1] = np.nan
    with pytest.raises(DimensionError, match="U contains NaN or inf"):
        est.run(np.zeros((3, 4)), U)
    with pytest.raises(TypeError, match="clip_input must be a bool"):
        ExtendedDRISE(model, Q, R, np.zeros(4), np.eye(4), clip_input="no")


def test_load_refuses_what_is_not_a_saved_result(kf, tmp_path):
    est, Y = kf
    res = est.run(Y)
    good = tmp_path / "r.npz"
    res.save(good)
    back = EstimationResult.load(good)
    np.testing.assert_array_equal(back.x, res.x)
    assert back.batch_size is None and int(back.failed_step) == -1
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(ResultFileError, match="no 'method' or no result field"):
        EstimationResult.load(foreign)
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ResultFileError, match="not a readable saved EstimationResult"):
        EstimationResult.load(truncated)
    bad = tmp_path / "bad.npz"
    d = {k: v for k, v in res.to_dict().items() if v is not None}
    d["x"], d["P"] = np.zeros((5, 7)), np.zeros((20, 2, 2))
    np.savez(bad, **{k: np.asarray(v) for k, v in d.items()})
    with pytest.raises(ResultFileError, match="inconsistent result"):
        EstimationResult.load(bad)
    batched = est.run(np.stack([Y, Y]))
    batched.save(tmp_path / "b.npz")
    bb = EstimationResult.load(tmp_path / "b.npz")
    assert bb.batch_size == 2 and bb.trial(1).x.shape == res.x.shape


def test_degenerate_dimensions_and_eps_near_one_are_refused():
    with pytest.raises(DimensionError, match="G has no columns"):
        LTVSystem(A=np.eye(2), C=np.eye(2), Q=np.eye(2), R=np.eye(2), G=np.zeros((2, 0)))
    with pytest.raises(DimensionError, match="at least one state and one measurement"):
        LTVSystem(A=np.zeros((0, 0)), C=np.zeros((1, 0)), Q=np.zeros((0, 0)), R=np.eye(1))
    with pytest.raises(DimensionError, match="at least one state and one measurement"):
        LTVSystem(A=np.eye(1), C=np.zeros((0, 1)), Q=np.eye(1), R=np.zeros((0, 0)))
    with pytest.raises(ParameterRangeError, match="too close to 1"):
        Contamination(eps=1 - 1e-13)
