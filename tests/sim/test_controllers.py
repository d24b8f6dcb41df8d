"""Pure pursuit + PI: exact values on simple geometry, closed-loop tracking with a perfect estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drise_opt.errors import DimensionError, ParameterRangeError
from drise_opt.sim import (
    L_F,
    L_R,
    ControllerState,
    KinematicPlant,
    PurePursuitPI,
    SingleTrackPlant,
    SquareWaveInput,
    TruthEstimator,
    default_reference,
    path_from_curvature,
    simulate,
)

DT = 0.05


def circle(R=30.0):
    length = 2.0 * math.pi * R
    n = round(length / 0.25)
    return path_from_curvature(
        lambda s: np.full_like(s, 1.0 / R), length, ds=length / n, closed=True, start=(0.0, -R, 0.0), a_lat_max=100.0
    )


def test_on_a_straight_with_target_speed_the_command_is_zero():
    ref = default_reference()
    u, state = PurePursuitPI(dt=DT)(ref.initial_state(), ref, ControllerState())
    np.testing.assert_allclose(u, [0.0, 0.0], atol=1e-12)
    assert state.index == 0


def test_pure_pursuit_on_a_circle_commands_the_circle_curvature():
    """Rear axle on the circle, heading tangent: every chord gives curvature 1/R, so
    delta = atan(L / R) for any lookahead, i.e. beta = atan(l_r / R)."""
    R = 30.0
    ref = circle(R)
    psi = 0.3
    rear = np.array([R * math.sin(psi), -R * math.cos(psi)])
    cog = rear + L_R * np.array([math.cos(psi), math.sin(psi)])
    for lookahead in (3.0, 8.0, 20.0):
        ctrl = PurePursuitPI(dt=DT, lookahead_min=lookahead, lookahead_time=0.0, ki_lateral=0.0)
        u, _ = ctrl(np.r_[cog, psi, ref.speed[0]], ref, ctrl.initial_state())
        assert u[0] == pytest.approx(math.atan(L_R / R), abs=1e-4)


def test_speed_pi_law_and_anti_windup():
    ref = default_reference()
    ctrl = PurePursuitPI(dt=DT, kp=1.0, ki=0.3)
    x = ref.initial_state(speed=9.0)
    u, s = ctrl(x, ref, ctrl.initial_state())
    assert u[1] == pytest.approx(1.0 + 0.3 * DT)
    assert s.integral == pytest.approx(DT)
    u, s2 = ctrl(ref.initial_state(speed=0.0), ref, s)  # far too slow: saturated at a_max
    assert u[1] == ctrl.a_max and s2.integral == s.integral
    u, _ = ctrl(ref.initial_state(speed=30.0), ref, s)
    assert u[1] == ctrl.a_min


def test_steering_saturation_and_lateral_integral_limit():
    ref = default_reference()
    ctrl = PurePursuitPI(dt=DT, delta_max=0.2, ki_lateral=0.5, beta_i_max=0.01)
    x = np.array([5.0, -30.0, math.pi / 2, 10.0])  # far right of the path, pointing left
    u, s = ctrl(x, ref, ControllerState(index=0))
    assert abs(u[0]) <= ctrl.beta_max + 1e-15
    assert ctrl.beta_max == pytest.approx(math.atan(L_R / (L_F + L_R) * math.tan(0.2)))
    for _ in range(200):
        _, s = ctrl(x, ref, s)
    assert abs(ctrl.ki_lateral * s.lateral_integral) == pytest.approx(0.01)


def test_controller_bad_options():
    with pytest.raises(ParameterRangeError, match="dt must be > 0"):
        PurePursuitPI(dt=0.0)
    with pytest.raises(ParameterRangeError, match="a_min < 0 < a_max"):
        PurePursuitPI(dt=DT, a_min=1.0)
    with pytest.raises(ParameterRangeError, match="delta_max must be < pi/2"):
        PurePursuitPI(dt=DT, delta_max=2.0)
    with pytest.raises(DimensionError, match=r"x_hat must have shape \(4,\), got \(3,\)"):
        PurePursuitPI(dt=DT)(np.zeros(3), default_reference(), ControllerState())


@pytest.fixture(scope="module")
def ref():
    return default_reference()


def _run(plant, ref, d_fn, steps=1000):
    return simulate(
        plant,
        PurePursuitPI(dt=DT),
        TruthEstimator(),
        reference=ref,
        x0=ref.initial_state(),
        steps=steps,
        dt=DT,
        d_fn=d_fn,
    )


@pytest.mark.parametrize("plant", [KinematicPlant(), SingleTrackPlant()], ids=["kinematic", "single-track"])
def test_tracking_with_a_perfect_estimator(plant, ref):
    r = _run(plant, ref, lambda k: np.zeros(2))
    cte = ref.cross_track_errors(r.x[:, :2])
    assert np.sqrt(np.mean(cte**2)) < 0.2
    assert np.max(np.abs(cte)) < 0.4
    # it drives around the track at about the target speed (~470 m in 50 s)
    assert np.sum(np.hypot(*np.diff(r.x[:, :2], axis=0).T)) > 450.0
    v_ref = np.array([ref.project(p).speed for p in r.x[::10, :2]])
    assert np.sqrt(np.mean((r.x[::10, 3] - v_ref) ** 2)) < 0.5


def test_tracking_rejects_the_default_unknown_input(ref):
    r = _run(SingleTrackPlant(), ref, SquareWaveInput())
    cte = ref.cross_track_errors(r.x[:, :2])
    assert np.sqrt(np.mean(cte**2)) < 0.6
    assert np.max(np.abs(cte)) < 2.5
