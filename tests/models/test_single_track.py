"""The CasADi single-track model against commonroad's own Python functions (the oracle).

* right-hand side = ``vehiclemodels.vehicle_dynamics_st``: per component
  ``|f_sx - f_cr| <= 1e-10 * max(1, |f_cr|)`` (absolute below 1, relative above);
* constraints = ``steering_constraints`` / ``acceleration_constraints``, exactly;
* a 65 s run (1,300 samples of 50 ms) of the RK4 map = ``solve_ivp`` (RK45, rtol 1e-8, atol 1e-10)
  on commonroad's function with the input held over each sample, within the tolerances of
  ``RUN_TOLERANCES`` (about 3x what was measured, see ``benchmarks/bench_single_track.py``);
* ``Function.map`` over a batch = one-by-one evaluation, bit for bit.

:func:`manoeuvre`, :func:`servo_commands` and :func:`zoh_reference` are also used by the benchmark.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from vehiclemodels.parameters_vehicle1 import parameters_vehicle1
from vehiclemodels.parameters_vehicle3 import parameters_vehicle3
from vehiclemodels.utils.acceleration_constraints import acceleration_constraints
from vehiclemodels.utils.steering_constraints import steering_constraints
from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

from drise_opt.errors import DimensionError, ParameterRangeError
from drise_opt.models import (
    DEFAULT_SUBSTEPS,
    SingleTrackModel,
    acceleration_constraints_sx,
    commonroad_vehicle2,
    single_track_rhs_sx,
    steering_constraints_sx,
)

DT = 0.05
STEPS = 1300  # 65 s
X0 = np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
SERVO_GAIN = 20.0  # SingleTrackPlant's k_delta

#: substeps -> (max position error over the run [m], max |error| of any state), rate-input run
RUN_TOLERANCES = {1: (2e-3, 3e-2), 2: (2.5e-5, 8e-4), 4: (1e-6, 3e-5), 8: (5e-8, 1.5e-6)}
#: the same for the servo run (closed-loop-like slip commands through the steering servo)
SERVO_TOLERANCES = {1: (2e-3, 5e-3), 2: (5e-5, 1.5e-4), 4: (2e-6, 7e-6), 8: (1e-7, 4e-7)}


# ---------------------------------------------------------------------------------- helpers
def manoeuvre(steps: int = STEPS, dt: float = DT) -> np.ndarray:
    """Inputs ``[v_delta, a_long]`` of a 65 s drive from 10 m/s, one row per sample.

    Smooth steering (the rate of ``0.05 sin(2 pi t / 15) + 0.015 sin(2 pi t / 4.3)`` rad, lateral
    acceleration up to 8 m/s^2) and speed changes between 4.8 and 18.5 m/s, with: full throttle
    (10 m/s^2) for 0.7 s from t = 3 s, crossing ``v_switch`` into the engine limit; full braking
    (-12 m/s^2, clipped to -11.5) for 0.8 s from t = 30 s; a steering-rate burst of +-0.6 rad/s
    (clipped to +-0.4) for 0.4 s from t = 50 s.
    """
    t = np.arange(steps) * dt
    w1, w2 = 2.0 * math.pi / 15.0, 2.0 * math.pi / 4.3
    rate = 0.05 * w1 * np.cos(w1 * t) + 0.015 * w2 * np.cos(w2 * t)
    rate = np.where((t >= 50.0) & (t < 50.2), 0.6, rate)
    rate = np.where((t >= 50.2) & (t < 50.4), -0.6, rate)
    acc = 0.5 * np.sin(2.0 * math.pi * t / 26.0)
    acc = np.where((t >= 3.0) & (t < 3.7), 10.0, acc)
    acc = np.where((t >= 30.0) & (t < 30.8), -12.0, acc)
    return np.c_[rate, acc]


def servo_commands(params, steps: int = STEPS) -> np.ndarray:
    """Inputs ``[delta_cmd, a_long]`` of the plant test's slip commands
    ``beta = 0.08 sin(0.05 k)``, ``a = 0.5 cos(0.03 k)``, converted as SingleTrackPlant does
    (``delta = arctan((l_f + l_r) / l_r tan(beta))``, no steering-limit clipping needed)."""
    k = np.arange(steps)
    beta = 0.08 * np.sin(0.05 * k)
    delta = np.arctan((params.a + params.b) / params.b * np.tan(beta))
    return np.c_[delta, 0.5 * np.cos(0.03 * k)]


def zoh_reference(
    x0: np.ndarray,
    inputs: np.ndarray,
    params,
    dt: float = DT,
    servo_gain: float | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "RK45",
) -> np.ndarray:
    """``solve_ivp`` on commonroad's ``vehicle_dynamics_st``, each input held over its sample.

    With ``servo_gain`` the first input is a steering command and the rate given to commonroad
    is ``clip(k (delta_cmd - delta), v_min, v_max)`` (SingleTrackPlant's servo).
    """
    st = params.steering
    X = [np.asarray(x0, dtype=float)]
    for u in np.asarray(inputs, dtype=float):
        u0, u1 = float(u[0]), float(u[1])
        if servo_gain is None:
            fun = lambda t, z, u0=u0, u1=u1: vehicle_dynamics_st(z, [u0, u1], params)  # noqa: E731
        else:

            def fun(t, z, u0=u0, u1=u1):
                rate = min(max(servo_gain * (u0 - z[2]), st.v_min), st.v_max)
                return vehicle_dynamics_st(z, [rate, u1], params)

        sol = solve_ivp(fun, (0.0, dt), X[-1], method=method, rtol=rtol, atol=atol)
        assert sol.status == 0, sol.message
        X.append(sol.y[:, -1])
    return np.array(X)


def random_points(rng: np.random.Generator, p) -> tuple[np.ndarray, np.ndarray]:
    """States and inputs covering every regime of commonroad's model (see the test)."""
    st, lon = p.steering, p.longitudinal
    X, U = [], []

    def add(n, v, delta, r, beta, rate, acc):
        pos = rng.uniform(-100.0, 100.0, (n, 2))
        psi = rng.uniform(-math.pi, math.pi, n)
        X.append(np.c_[pos, delta, v, psi, r, beta])
        U.append(np.c_[rate, acc])

    n = 80  # normal driving
    add(
        n,
        rng.uniform(1.0, 40.0, n),
        rng.uniform(-0.3, 0.3, n),
        rng.uniform(-1.0, 1.0, n),
        rng.uniform(-0.1, 0.1, n),
        rng.uniform(-0.5, 0.5, n),
        rng.uniform(-13.0, 13.0, n),
    )
    n = 60  # high slip and yaw rate
    add(
        n,
        rng.uniform(0.5, 50.0, n),
        rng.uniform(-0.8, 0.8, n),
        rng.uniform(-4.0, 4.0, n),
        rng.uniform(-1.2, 1.2, n),
        rng.uniform(-1.0, 1.0, n),
        rng.uniform(-15.0, 15.0, n),
    )
    n = 60  # steering at and beyond its limits, rates of both signs and zero
    delta = rng.choice([st.min, st.max, st.min - 0.05, st.max + 0.05, st.min + 1e-9], n)
    rate = rng.choice([-1.0, -0.4, -0.1, 0.0, 0.1, 0.4, 1.0], n)
    v = np.r_[rng.uniform(0.0, 0.1, n // 2), rng.uniform(0.1, 20.0, n - n // 2)]
    add(n, v, delta, rng.uniform(-1.0, 1.0, n), rng.uniform(-0.3, 0.3, n), rate, rng.uniform(-12.0, 12.0, n))
    n = 80  # near and below the |v| < 0.1 switch, including the switch itself
    v = np.r_[
        rng.uniform(-0.15, 0.15, n - 10),
        [0.0, 0.1, -0.1, 0.09999999999, -0.09999999999, 0.10000000001, 1e-12, -1e-12, 0.05, 0.1],
    ]
    add(
        n,
        v,
        rng.uniform(-1.0, 1.0, n),
        rng.uniform(-0.5, 0.5, n),
        rng.uniform(-0.5, 0.5, n),
        rng.uniform(-0.6, 0.6, n),
        rng.uniform(-12.0, 12.0, n),
    )
    n = 40  # negative speed (commonroad allows down to v_min = -13.9) and the speed limits
    v = np.r_[
        rng.uniform(-14.5, -0.1, n - 8),
        [
            lon.v_min,
            lon.v_max,
            lon.v_min - 0.5,
            lon.v_max + 0.5,
            lon.v_switch,
            lon.v_switch + 1e-9,
            -lon.v_switch,
            55.0,
        ],
    ]
    add(
        n,
        v,
        rng.uniform(-0.5, 0.5, n),
        rng.uniform(-1.0, 1.0, n),
        rng.uniform(-0.5, 0.5, n),
        rng.uniform(-0.6, 0.6, n),
        rng.choice([-12.0, -11.5, -1.0, 0.0, 1.0, 11.5, 12.0], n),
    )
    return np.vstack(X), np.vstack(U)


def commonroad_rhs(X: np.ndarray, U: np.ndarray, p) -> np.ndarray:
    return np.array(
        [vehicle_dynamics_st([float(c) for c in x], [float(c) for c in u], p) for x, u in zip(X, U, strict=True)]
    )


def assert_rhs_close(F_sx: np.ndarray, F_cr: np.ndarray) -> None:
    scale = np.maximum(1.0, np.abs(F_cr))
    err = np.abs(F_sx - F_cr) / scale
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() <= 1e-10, f"scaled error {err.max():.3g} at point {worst[0]}, component {worst[1]}"


@pytest.fixture(scope="module")
def params():
    return commonroad_vehicle2()


@pytest.fixture(scope="module")
def model(params):
    return SingleTrackModel(params)


# ------------------------------------------------------------------------- (a) right-hand side
def test_rhs_matches_commonroad_in_every_regime(model, params):
    X, U = random_points(np.random.default_rng(20240601), params)
    assert len(X) == 320
    low = np.abs(X[:, 3]) < 0.1
    assert low.sum() >= 80 and (X[:, 3] < -0.1).sum() >= 30  # both branches, reversing included
    F_sx = np.asarray(model.rhs.map(len(X))(X.T, U.T)).T
    assert_rhs_close(F_sx, commonroad_rhs(X, U, params))


@pytest.mark.parametrize("make_params", [parameters_vehicle1, parameters_vehicle3])
def test_rhs_matches_commonroad_for_other_parameter_sets(make_params):
    p = make_params()
    X, U = random_points(np.random.default_rng(7), p)
    F_sx = np.asarray(SingleTrackModel(p).rhs.map(len(X))(X.T, U.T)).T
    assert_rhs_close(F_sx, commonroad_rhs(X, U, p))


def test_rhs_sx_is_one_expression_of_x_and_u(params):
    x, u = ca.SX.sym("x", 7), ca.SX.sym("u", 2)
    f = single_track_rhs_sx(x, u, params)
    assert f.shape == (7, 1)
    assert all(ca.depends_on(f, x[i]) for i in range(7) if i not in (0, 1))  # position is cyclic
    with pytest.raises(DimensionError, match=r"x must be a casadi.SX of shape \(7, 1\)"):
        single_track_rhs_sx(ca.SX.sym("x", 6), u, params)
    with pytest.raises(DimensionError, match=r"u must be a casadi.SX of shape \(2, 1\)"):
        single_track_rhs_sx(x, ca.SX.sym("u", 3), params)


def test_rhs_and_step_jacobians_are_finite_at_and_near_standstill(model):
    """The 1/v of the unselected dynamic branch is guarded: no inf/NaN in values or derivatives."""
    x, u = ca.SX.sym("x", 7), ca.SX.sym("u", 2)
    jac = ca.Function("jacobians", [x, u], [ca.jacobian(model.rhs(x, u), x), ca.jacobian(model.step(x, u), x)])
    for v in (0.0, 0.05, -0.05, 0.1, 5.0):
        for J in jac([0.0, 0.0, 0.2, v, 0.1, 0.05, 0.02], [0.1, 1.0]):
            assert np.all(np.isfinite(np.asarray(J))), v


# ------------------------------------------------------------------------------- (b) constraints
def _constraint_functions(params):
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    steer = ca.Function("steer", [a, b], [steering_constraints_sx(a, b, params.steering)])
    accel = ca.Function("accel", [a, b], [acceleration_constraints_sx(a, b, params.longitudinal)])
    return steer, accel


def test_steering_constraints_equal_commonroad(params):
    st = params.steering
    steer, _ = _constraint_functions(params)
    deltas = np.r_[np.linspace(-1.3, 1.3, 53), st.min, st.max, np.nextafter(st.min, 0), np.nextafter(st.max, 0)]
    rates = np.r_[np.linspace(-1.0, 1.0, 41), 0.0, st.v_min, st.v_max, -1e-15, 1e-15]
    D, R = (g.ravel() for g in np.meshgrid(deltas, rates))
    ours = np.asarray(steer.map(D.size)(D[None, :], R[None, :])).ravel()
    theirs = np.array([steering_constraints(float(d), float(r), st) for d, r in zip(D, R, strict=True)], dtype=float)
    np.testing.assert_array_equal(ours, theirs)
    # the cases of the rule, by hand
    assert float(steer(st.max, 0.3)) == 0.0 and float(steer(st.max, -0.3)) == -0.3
    assert float(steer(0.0, 0.9)) == st.v_max and float(steer(st.min, -0.9)) == 0.0


def test_acceleration_constraints_equal_commonroad(params):
    lon = params.longitudinal
    _, accel = _constraint_functions(params)
    speeds = np.r_[
        np.linspace(-16.0, 55.0, 72),
        lon.v_min,
        lon.v_max,
        lon.v_switch,
        np.nextafter(lon.v_switch, 100.0),
        0.0,
        0.1,
        -0.1,
    ]
    accs = np.r_[np.linspace(-14.0, 14.0, 57), 0.0, -lon.a_max, lon.a_max, lon.a_max * lon.v_switch / 20.0]
    V, A = (g.ravel() for g in np.meshgrid(speeds, accs))
    ours = np.asarray(accel.map(V.size)(V[None, :], A[None, :])).ravel()
    theirs = np.array(
        [acceleration_constraints(float(v), float(a), lon) for v, a in zip(V, A, strict=True)], dtype=float
    )
    np.testing.assert_array_equal(ours, theirs)
    # engine limit above v_switch, by hand: a <= a_max v_switch / v
    assert float(accel(20.0, 10.0)) == pytest.approx(lon.a_max * lon.v_switch / 20.0, rel=1e-15)
    assert float(accel(lon.v_max, 1.0)) == 0.0 and float(accel(lon.v_max, -1.0)) == -1.0


def test_rhs_applies_the_constraints(model, params):
    st, lon = params.steering, params.longitudinal
    f = lambda x, u: np.asarray(model.rhs(x, u)).ravel()  # noqa: E731
    assert f([0, 0, st.max, 10.0, 0, 0, 0], [0.3, 0.0])[2] == 0.0  # at the steering limit
    assert f([0, 0, 0.0, 10.0, 0, 0, 0], [-2.0, 0.0])[2] == st.v_min
    assert f([0, 0, 0.0, 20.0, 0, 0, 0], [0.0, 20.0])[3] == pytest.approx(lon.a_max * lon.v_switch / 20.0)
    assert f([0, 0, 0.0, 0.05, 0, 0, 0], [0.0, -20.0])[3] == -lon.a_max  # kinematic branch too


# ------------------------------------------------------------------------- (c) 65 s trajectories
@pytest.fixture(scope="module")
def rate_run(params):
    U = manoeuvre()
    return U, zoh_reference(X0, U, params)


@pytest.fixture(scope="module")
def servo_run(params):
    U = servo_commands(params)
    return U, zoh_reference(X0, U, params, servo_gain=SERVO_GAIN)


def _check_run(model, U, ref, tol_pos, tol_state):
    X = model.simulate(X0, U)
    assert X.shape == ref.shape == (STEPS + 1, 7)
    pos_err = np.hypot(*(X[:, :2] - ref[:, :2]).T)
    state_err = np.abs(X - ref).max()
    assert pos_err.max() <= tol_pos, f"position error {pos_err.max():.3g} m > {tol_pos:g} m"
    assert state_err <= tol_state, f"state error {state_err:.3g} > {tol_state:g}"
    return X


def test_manoeuvre_covers_what_it_claims(rate_run, params):
    U, ref = rate_run
    v = ref[:, 3]
    lon = params.longitudinal
    assert 4.5 < v.min() < 5.5 and 18.0 < v.max() < 19.0
    assert np.any(v[:-1][U[:, 1] == 10.0] > lon.v_switch)  # throttle beyond the engine limit
    assert np.any(U[:, 1] < -lon.a_max) and np.any(np.abs(U[:, 0]) > params.steering.v_max)
    assert np.max(np.abs(ref[:, 3] * ref[:, 5])) < 9.0  # lateral acceleration ~ v psi_dot


@pytest.mark.parametrize("substeps", sorted(RUN_TOLERANCES))
def test_65s_run_matches_solve_ivp(rate_run, params, substeps):
    U, ref = rate_run
    _check_run(SingleTrackModel(params, substeps=substeps), U, ref, *RUN_TOLERANCES[substeps])


@pytest.mark.parametrize("substeps", sorted(SERVO_TOLERANCES))
def test_65s_servo_run_matches_solve_ivp(servo_run, params, substeps):
    U, ref = servo_run
    model = SingleTrackModel(params, substeps=substeps, steering_servo_gain=SERVO_GAIN)
    _check_run(model, U, ref, *SERVO_TOLERANCES[substeps])


def test_default_substeps_is_in_the_study():
    assert DEFAULT_SUBSTEPS in RUN_TOLERANCES and SingleTrackModel().substeps == DEFAULT_SUBSTEPS


def test_simulate_equals_repeated_step(model):
    U = manoeuvre(200)
    X = model.simulate(X0, U)
    x = X0.copy()
    for k, u in enumerate(U):
        x = np.asarray(model.step(x, u)).ravel()
        np.testing.assert_array_equal(x, X[k + 1])


def test_fixed_step_rk4_diverges_below_min_stable_speed(params):
    """The warning of the module docstring: with a small lateral disturbance and a = 0 the yaw
    rate decays above :meth:`min_stable_speed` and grows below it."""
    for substeps in (1, 2):
        model = SingleTrackModel(params, substeps=substeps)
        v_s = model.min_stable_speed()
        assert 3.9 / substeps * 0.9 < v_s < 3.9 / substeps * 1.1
        for v, stable in ((1.3 * v_s, True), (0.75 * v_s, False)):
            X = model.simulate([0, 0, 0, v, 0, 0.01, 0], np.zeros((40, 2)))
            assert (abs(X[-1, 5]) < 0.01) == stable, (substeps, v)


def test_steering_limit_is_passed_by_at_most_one_substep_of_rate(params):
    """commonroad stops the rate at the limit but never clips the angle: with a constant rate into
    the limit, fixed-step RK4 ends slightly beyond it (by less than h v_max), solve_ivp by ~4e-7."""
    st = params.steering
    U = np.tile([st.v_max, 0.0], (20, 1))
    x0 = [0.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.0]
    assert 0.0 < zoh_reference(x0, U, params)[-1, 2] - st.max < 1e-6
    for substeps in (1, 4):
        X = SingleTrackModel(params, substeps=substeps).simulate(x0, U)
        over = X[-1, 2] - st.max
        assert 0.0 < over <= DT / substeps * st.v_max
        np.testing.assert_array_equal(X[-5:, 2], X[-1, 2])  # and stays there


# --------------------------------------------------------------------------------- (d) batches
@pytest.mark.parametrize("parallelization, threads", [("serial", None), ("thread", None), ("thread", 3)])
def test_batch_map_equals_one_by_one(model, params, parallelization, threads):
    rng = np.random.default_rng(3)
    B = 24
    X = np.c_[
        rng.uniform(-50, 50, (B, 2)),
        rng.uniform(-0.3, 0.3, B),
        rng.uniform(2.0, 30.0, B),
        rng.uniform(-3, 3, B),
        rng.uniform(-0.5, 0.5, B),
        rng.uniform(-0.1, 0.1, B),
    ]
    X[:3, 3] = [0.0, 0.05, -0.05]  # kinematic branch in the batch as well
    U = np.c_[rng.uniform(-0.5, 0.5, B), rng.uniform(-12, 12, B)]
    fun = model.step_batch(B, parallelization, threads)
    assert fun is model.step_batch(B, parallelization, threads)  # cached
    out = np.asarray(fun(X.T, U.T))
    for i in range(B):
        np.testing.assert_array_equal(out[:, i], np.asarray(model.step(X[i], U[i])).ravel())


# --------------------------------------------------------------------------------- arguments
def test_bad_arguments(model):
    with pytest.raises(ParameterRangeError, match="substeps must be an integer >= 1"):
        SingleTrackModel(substeps=0)
    with pytest.raises(ParameterRangeError, match="dt must be > 0"):
        SingleTrackModel(dt=0.0)
    with pytest.raises(ParameterRangeError, match="steering_servo_gain must be > 0"):
        SingleTrackModel(steering_servo_gain=-1.0)
    with pytest.raises(ParameterRangeError, match="missing attribute"):
        SingleTrackModel(params=object())
    with pytest.raises(ParameterRangeError, match="batch must be an integer >= 1"):
        model.step_batch(0)
    with pytest.raises(ParameterRangeError, match="max_num_threads must be >= 1"):
        model.step_batch(4, "thread", 0)
    with pytest.raises(DimensionError, match=r"x0 must have shape \(7,\)"):
        model.simulate(np.zeros(4), np.zeros((3, 2)))
    with pytest.raises(DimensionError, match=r"inputs must have shape \(T, 2\)"):
        model.simulate(X0, np.zeros((3, 3)))
    assert model.simulate(X0, np.zeros((0, 2))).shape == (1, 7)
    assert model.input_names == ("v_delta", "a_long")
    assert SingleTrackModel(steering_servo_gain=20.0).input_names == ("delta_cmd", "a_long")
