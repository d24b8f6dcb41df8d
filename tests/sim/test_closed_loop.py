"""Closed loop: time convention, common random numbers, protocol checks, result I/O."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest

from drise_opt.errors import DimensionError, ParameterRangeError
from drise_opt.experiments.metrics import loop_rmse
from drise_opt.sim import (
    ClosedLoopResult,
    EstimateOutput,
    KinematicPlant,
    MeasurementOnlyEstimator,
    NoiseRealisation,
    Outliers,
    PurePursuitPI,
    SingleTrackPlant,
    TruthEstimator,
    default_reference,
    simulate,
)

DT = 0.05
Q = np.diag([1e-4, 1e-4, 1e-6, 1e-5])
R = np.diag([0.1, 0.1, 0.01, 0.001])


@pytest.fixture(scope="module")
def ref():
    return default_reference()


def run(estimator, ref, plant=None, steps=200, **kw):
    plant = KinematicPlant() if plant is None else plant
    return simulate(
        plant, PurePursuitPI(dt=DT), estimator, reference=ref, x0=ref.initial_state(), steps=steps, dt=DT, **kw
    )


class Recorder:
    """Records its calls; returns x = y and d = [k, -k] for the k-th call, P = k I, Pd = I."""

    def __init__(self):
        self.calls = []

    def reset(self):
        self.calls = []

    def step(self, y, u):
        self.calls.append((np.array(y), np.array(u)))
        k = len(self.calls)
        return EstimateOutput(np.array(y), np.array([k, -k], dtype=float), k * np.eye(4), np.eye(2))


def test_time_convention_and_alignment(ref):
    est = Recorder()
    r = run(est, ref, steps=50, Rv=R, rng=3)
    assert len(est.calls) == 50  # k = 1 .. T
    for k, (y, u) in enumerate(est.calls, start=1):
        np.testing.assert_array_equal(y, r.y[k])
        np.testing.assert_array_equal(u, r.u[k - 1])  # the previous KNOWN control, without d
    np.testing.assert_array_equal(r.x_hat[1:], r.y[1:])
    np.testing.assert_array_equal(r.x_hat[0], r.x[0])  # default x_hat0: the true initial state
    np.testing.assert_array_equal(r.d_hat[:, 0], np.arange(1, 51))  # d_hat[i] from the call at i + 1
    assert math.isnan(r.p_trace[0])
    np.testing.assert_array_equal(r.p_trace[1:], 4.0 * np.arange(1, 51))
    np.testing.assert_array_equal(r.pd_trace, 2.0)
    assert r.x.shape == (51, 4) and r.u.shape == (50, 2) and r.x_plant.shape == (51, 4)
    np.testing.assert_allclose(r.t[-1], 50 * DT)


def test_estimator_is_reset_before_each_run(ref):
    est = Recorder()
    a = run(est, ref, steps=20, Rv=R, rng=3)
    b = run(est, ref, steps=20, Rv=R, rng=3)
    np.testing.assert_array_equal(a.d_hat, b.d_hat)
    c = run(est, ref, steps=20, Rv=R, rng=3, reset_estimator=False)
    np.testing.assert_array_equal(c.d_hat[:, 0], np.arange(21, 41))


def test_plant_sees_u_plus_d_and_process_noise(ref):
    plant = KinematicPlant()
    noise = NoiseRealisation.draw(60, rng=11, Qw=Q, Rv=R)
    r = run(MeasurementOnlyEstimator(), ref, plant=plant, steps=60, noise=noise)
    for k in range(60):
        expect = plant.step(r.x_plant[k], r.u[k] + r.d[k], DT) + noise.w[k]
        np.testing.assert_allclose(r.x_plant[k + 1], expect, atol=1e-12)
    np.testing.assert_allclose(r.y - r.x, noise.v + noise.outliers, atol=1e-12)


def test_same_seed_gives_identical_arrays(ref):
    kw = dict(plant=SingleTrackPlant(), steps=120, Qw=Q, Rv=R, rng=7, outliers=Outliers(0.05, (5.0, 5.0, 0.5, 1.0)))
    a = run(MeasurementOnlyEstimator(), ref, **kw).to_dict()
    b = run(MeasurementOnlyEstimator(), ref, **kw).to_dict()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    c = run(MeasurementOnlyEstimator(), ref, **{**kw, "rng": 8}).to_dict()
    assert not np.array_equal(a["y"], c["y"])


def test_different_estimators_see_identical_noise(ref):
    noise = NoiseRealisation.draw(300, rng=5, Qw=Q, Rv=R, outliers=Outliers(0.05, (3.0, 3.0, 0.3, 0.5)))
    plant = SingleTrackPlant()
    r1 = run(TruthEstimator(), ref, plant=plant, steps=300, noise=noise)
    r2 = run(MeasurementOnlyEstimator(), ref, plant=plant, steps=300, noise=noise)
    assert not np.allclose(r1.x, r2.x)  # different closed loops...
    np.testing.assert_array_equal(r1.d, r2.d)  # ...same unknown input,
    np.testing.assert_allclose(r1.y - r1.x, r2.y - r2.x, atol=1e-9)  # same measurement noise
    for r in (r1, r2):  # and the same process noise
        for k in (0, 100, 299):
            expect = plant.add_process_noise(plant.step(r.x_plant[k], r.u[k] + r.d[k], DT), noise.w[k])
            np.testing.assert_allclose(r.x_plant[k + 1], expect, atol=1e-9)


def test_measurement_only_rmse_is_the_noise_level(ref):
    r = run(MeasurementOnlyEstimator(), ref, steps=1000, Rv=R, rng=2)
    s = loop_rmse(r)
    assert s.state == pytest.approx(math.sqrt(np.trace(R)), rel=0.05)
    np.testing.assert_allclose(s.state_components, np.sqrt(np.diag(R)), rtol=0.1)
    assert math.isnan(s.input) and np.all(np.isnan(r.d_hat)) and np.all(np.isnan(r.p_trace))


def test_truth_estimator_has_zero_error(ref):
    r = run(TruthEstimator(), ref, steps=100, Qw=Q, Rv=R, rng=1)
    np.testing.assert_array_equal(r.x_hat, r.x)
    assert loop_rmse(r).state == 0.0


class Bare(NamedTuple):
    x: np.ndarray
    d: np.ndarray = np.zeros(0)  # p = 0: "no input estimate", as the package's filters return


class EchoEstimator:
    """Returns ``y[:n]`` as x (n = 4 is valid, anything else is not)."""

    def __init__(self, n=4):
        self.n = n

    def step(self, y, u):
        return Bare(np.array(y[: self.n]))


def test_empty_input_estimate_means_nan(ref):
    r = run(EchoEstimator(), ref, steps=10, Rv=R, rng=0)
    assert np.all(np.isnan(r.d_hat))


def test_bad_estimator_output_is_named(ref):
    with pytest.raises(DimensionError, match=r"\.x at time step 1 must have shape \(4,\), got \(3,\)"):
        run(EchoEstimator(3), ref, steps=5)


def test_bad_options(ref):
    noise = NoiseRealisation.draw(10, rng=0)
    with pytest.raises(ParameterRangeError, match="give either noise or Rv, rng, not both"):
        run(TruthEstimator(), ref, steps=10, noise=noise, Rv=R, rng=1)
    with pytest.raises(ParameterRangeError, match="noise was drawn for 10 steps, but steps = 20"):
        run(TruthEstimator(), ref, steps=20, noise=noise)
    with pytest.raises(ParameterRangeError, match=r"rng .* is required"):
        run(TruthEstimator(), ref, steps=10, Rv=R)
    with pytest.raises(ParameterRangeError, match="steps must be an integer >= 1, got 0"):
        run(TruthEstimator(), ref, steps=0)
    with pytest.raises(ParameterRangeError, match=r"controller.dt = 0.1 differs from dt = 0.05"):
        simulate(
            KinematicPlant(),
            PurePursuitPI(dt=0.1),
            TruthEstimator(),
            reference=ref,
            x0=ref.initial_state(),
            steps=5,
            dt=DT,
        )
    with pytest.raises(DimensionError, match=r"x_hat0 must have shape \(4,\), got \(2,\)"):
        run(TruthEstimator(), ref, steps=5, x_hat0=np.zeros(2))
    with pytest.raises(DimensionError, match=r"Rv must have shape \(4, 4\), got \(4,\)"):
        run(TruthEstimator(), ref, steps=5, Rv=np.diag(R), rng=0)
    with pytest.raises(TypeError, match="estimator must provide a method step"):
        run(object(), ref, steps=5)


def test_result_is_read_only_and_round_trips(ref, tmp_path):
    r = run(MeasurementOnlyEstimator(), ref, steps=30, Rv=R, rng=4)
    with pytest.raises(ValueError):
        r.x[0, 0] = 1.0
    path = tmp_path / "run.npz"
    r.save(path)
    back = ClosedLoopResult.load(path)
    assert back.dt == r.dt
    for name, value in r.to_dict().items():
        np.testing.assert_array_equal(getattr(back, name), value)
