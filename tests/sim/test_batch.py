"""The batched simulator's parts against their scalar oracles: per-trial failure recording, the plant,
the controller (the batched closed loop and the Monte Carlo over it: tests/experiments/test_vehicle_run.py)."""

from __future__ import annotations

import numpy as np
import pytest

from drise_opt import DRISE, LTVSystem
from drise_opt.ambiguity import MomentSet
from drise_opt.errors import ParameterRangeError
from drise_opt.sim.batch_control import BatchControllerState, pure_pursuit_pi_batch
from drise_opt.sim.batch_plant import BatchPlant
from drise_opt.sim.controllers import ControllerState, PurePursuitPI
from drise_opt.sim.plants import SingleTrackPlant
from drise_opt.sim.reference import default_reference, figure_eight


# -- Estimator.step(on_failure="record") ---------------------------------------------------------
def _drise_two_trials(theta2v):
    sys = LTVSystem(A=np.eye(2), C=np.eye(2), Q=0.1 * np.eye(2), R=np.eye(2), G=np.array([[1.0], [0.0]]))
    return DRISE(
        sys,
        np.zeros((2, 2)),
        np.eye(2),
        MomentSet(theta2=np.array([1.02, 1.02])),
        MomentSet(theta2=np.asarray(theta2v)),
        form="paper",
    )


def test_step_record_isolates_and_skips_a_failed_trial():
    # trial 1: theta2^x < theta2^v makes S indefinite in the paper's form -> a numerical failure
    est = _drise_two_trials([1.02, 3.0])
    ok = _drise_two_trials([1.02, 1.02])
    rng = np.random.default_rng(0)
    for k in range(4):
        y = rng.standard_normal((2, 2))
        out = est.step(y, on_failure="record")
        ref = ok.step(y)
        np.testing.assert_allclose(out.x[0], ref.x[0], rtol=0, atol=1e-14)
        assert np.all(np.isnan(out.x[1]))
    assert est.failed_step.tolist() == [-1, 1]
    assert est.failure[0] == "" and "Indefinite" in est.failure[1]
    est.reset()
    assert est.failed_step.tolist() == [-1, -1]
    with pytest.raises(ArithmeticError, match="trial 1"):
        est.step(np.zeros((2, 2)))
    with pytest.raises(ParameterRangeError, match="on_failure"):
        est.step(np.zeros((2, 2)), on_failure="ignore")


# -- plant -----------------------------------------------------------------------------------------
def test_batch_plant_equals_scalar_casadi_plant_and_tracks_solve_ivp():
    bp = BatchPlant(jit=False)
    cas, ivp = SingleTrackPlant(method="casadi", rk4_substeps=4), SingleTrackPlant()
    starts = np.array([[0.0, 0.0, 0.0, 10.0], [5.0, 1.0, 0.3, 3.0], [0.0, 0.0, 0.0, 1.5]])
    X = bp.reset(starts)
    xs = [ivp.reset(s) for s in starts]
    xc = [cas.reset(s) for s in starts]
    for k in range(300):  # includes braking to a stop while steering (low-speed substeps, v >= 0 clamp)
        U = np.column_stack([0.08 * np.sin(0.05 * k + np.arange(3)), 0.5 * np.cos(0.03 * k) - np.array([0, 0, 2.0])])
        X, failed = bp.step(X, U, 0.05)
        assert (failed == "").all()
        for j in range(3):
            xc[j] = cas.step(xc[j], U[j], 0.05)
            xs[j] = ivp.step(xs[j], U[j], 0.05)
    np.testing.assert_allclose(X, np.array(xc), rtol=0, atol=1e-12)
    assert X[2, 3] == 0.0  # stopped, not reversing
    # accuracy against the scalar solve_ivp plant (RK45, rtol 1e-6) over the whole run
    assert np.max(np.hypot(*(X[:, :2] - np.array(xs)[:, :2]).T)) < 1e-4


def test_batch_plant_spin_guard_is_per_vehicle():
    bp = BatchPlant(jit=False, max_yaw_rate=1.0)
    X = bp.reset(np.array([[0.0, 0.0, 0.0, 10.0]] * 2))
    X[1, 5] = 5.0  # vehicle 1 already yawing beyond the guard
    Xn, failed = bp.step(X, np.zeros((2, 2)), 0.05)
    assert failed[0] == "" and "spun out" in failed[1]
    np.testing.assert_allclose(Xn[0], bp.step(X[:1], np.zeros((1, 2)), 0.05)[0][0], rtol=0, atol=0)


# -- controller ------------------------------------------------------------------------------------
@pytest.mark.parametrize("ref", [default_reference(), figure_eight()], ids=["rectangle", "figure8"])
def test_batched_controller_matches_scalar(ref):
    rng = np.random.default_rng(1)
    c = PurePursuitPI(dt=0.05)
    L = 200
    k = rng.integers(0, ref.n, L)
    X = np.column_stack(
        [
            ref.x[k] + rng.normal(0, 2, L),
            ref.y[k] + rng.normal(0, 2, L),
            ref.heading[k] + rng.normal(0, 0.3, L),
            rng.uniform(0, 15, L),
        ]
    )
    hint = np.where(rng.random(L) < 0.3, -1, (k + rng.integers(-20, 20, L)) % ref.n)
    st = BatchControllerState(hint, rng.normal(0, 1, L), rng.normal(0, 3, L))
    U, new = pure_pursuit_pi_batch(X, ref, st, c)
    for j in range(L):
        u, s1 = c(
            X[j], ref, ControllerState(None if hint[j] < 0 else int(hint[j]), st.integral[j], st.lateral_integral[j])
        )
        np.testing.assert_allclose(U[j], u, rtol=0, atol=1e-12)
        assert s1.index == new.index[j]
        assert abs(s1.integral - new.integral[j]) < 1e-12 and abs(s1.lateral_integral - new.lateral_integral[j]) < 1e-12
