"""Every estimator of the library by name, on the linear and the vehicle experiment and in sweeps.

Independent references: each set filter on the linearised model equals the linear filter on a
linear model (the extended machinery adds nothing), and the sets' reductions (radius 0 and
tolerance 0 are the Kalman filter, resp. ISE for the unknown-input versions) hold inside the
experiments' tables.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from drise_opt import DRISE, KLRobustKalmanFilter, KLSet, LTVSystem, MomentSet, WassersteinKalmanFilter, WassersteinSet
from drise_opt.errors import ParameterRangeError
from drise_opt.experiments import LinearExperiment, LinearScenario, VehicleExperiment, VehicleMonteCarlo, run, sweep
from drise_opt.experiments.estimators import ESTIMATORS, INPUT_ESTIMATORS, ExtendedSetFilter
from drise_opt.filters import SDPRobustFilter
from drise_opt.models import CasadiModel
from tests.helpers import random_system, simulate

ALL = ESTIMATORS + ("measurement only",)


@pytest.fixture(scope="module")
def linear():
    """A random linear system and the same system as a CasadiModel (Euler with Ac = (A - I)/dt)."""
    rng = np.random.default_rng(7)
    n, l, p, m = 4, 4, 2, 1
    mats = random_system(rng, n, l, p, m)
    dt = 0.1
    x, u, d = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("d", p)
    Ac = (mats["A"] - np.eye(n)) / dt
    f = ca.mtimes(ca.DM(Ac), x) + ca.mtimes(ca.DM(mats["B"] / dt), u) + ca.mtimes(ca.DM(mats["G"] / dt), d)
    model = CasadiModel(x, u, d, f, h=ca.mtimes(ca.DM(mats["C"]), x), dt=dt, method="euler")
    system = LTVSystem(**mats)
    _, Y, U, _ = simulate(system, 40, rng, d_fn=lambda i: np.array([np.sign(np.sin(0.2 * i)), 1.0]))
    return mats, model, system, Y, U


@pytest.mark.parametrize(
    "kind,make",
    [
        ("WKF", lambda s, x0, P0: WassersteinKalmanFilter(s, x0, P0, radius=0.3)),
        ("KLKF", lambda s, x0, P0: KLRobustKalmanFilter(s, x0, P0, tolerance=0.05)),
        ("W-DRISE", lambda s, x0, P0: DRISE(s, x0, P0, state_set=WassersteinSet(0.3))),
        ("KL-DRISE", lambda s, x0, P0: DRISE(s, x0, P0, state_set=KLSet(0.05))),
        (
            "SDP",
            lambda s, x0, P0: SDPRobustFilter(
                s, x0, P0, state_set=MomentSet(theta2=1.2), noise_set=MomentSet(theta2=1.1)
            ),
        ),
    ],
)
def test_extended_set_filter_equals_the_linear_filter_on_a_linear_model(linear, kind, make):
    mats, model, system, Y, U = linear
    x0, P0 = np.ones(4), np.eye(4)
    N = 8 if kind == "SDP" else len(Y)
    a = make(system, x0, P0).run(Y[:N], U[:N])
    b = ExtendedSetFilter(
        model,
        mats["Q"],
        mats["R"],
        x0,
        P0,
        kind,
        radius=0.3,
        tolerance=0.05,
        state_set=MomentSet(theta2=1.2),
        noise_set=MomentSet(theta2=1.1),
    ).run(Y[:N], U[:N])
    # the SDP's solver accuracy and Frank-Wolfe's stopping tolerance (its iterates follow round-off)
    tol = 1e-6 if kind in ("SDP", "WKF", "W-DRISE") else 1e-9
    np.testing.assert_allclose(b.x, a.x, rtol=tol, atol=tol)
    np.testing.assert_allclose(b.P, a.P, rtol=tol, atol=tol)
    assert b.d.shape == a.d.shape
    np.testing.assert_allclose(b.d, a.d, rtol=tol, atol=tol)


def test_bad_kind_and_method_names_are_refused():
    with pytest.raises(ParameterRangeError, match="kind must be one of"):
        ExtendedSetFilter(None, np.eye(1), np.eye(1), np.zeros(1), np.eye(1), "UKF")
    with pytest.raises(ParameterRangeError, match=r"unknown methods \['UKF'\]"):
        LinearScenario(methods=("KF", "UKF"))
    with pytest.raises(ParameterRangeError, match=r"unknown methods \['UKF'\]"):
        VehicleExperiment(methods=("UKF",))
    with pytest.raises(ParameterRangeError, match="distinct"):
        LinearScenario(methods=("KF", "KF"))
    with pytest.raises(ParameterRangeError, match="radius"):
        LinearScenario(radius=-1.0)
    with pytest.raises(ParameterRangeError, match="tolerance"):
        VehicleExperiment(tolerance=-0.1)


def test_every_estimator_runs_in_the_linear_table():
    res = run(LinearScenario(steps=50, methods=ALL), runs=3, seed=1)
    assert res.methods == ALL
    for r in res.summary():
        assert r.runs_ok == 3 and np.isfinite(r.rmse_x_mean)
        assert np.isfinite(r.rmse_d_mean) == (r.method in INPUT_ESTIMATORS)


def _pairs(res, pairs, name="rmse_x", tol=1e-9):
    for a, b in pairs:
        np.testing.assert_allclose(res.metric(a, name), res.metric(b, name), rtol=tol, atol=0, err_msg=f"{a} vs {b}")


def test_linear_table_reductions_radius_and_tolerance_zero():
    res = run(
        LinearScenario(
            steps=80, radius=0.0, tolerance=0.0, methods=("KF", "WKF", "KLKF", "ISE", "W-DRISE", "KL-DRISE")
        ),
        runs=4,
        seed=2,
    )
    _pairs(res, [("WKF", "KF"), ("KLKF", "KF"), ("W-DRISE", "ISE"), ("KL-DRISE", "ISE")])
    _pairs(res, [("W-DRISE", "ISE"), ("KL-DRISE", "ISE")], "rmse_d")
    # and a positive radius / tolerance changes them (the parameters reach the filters)
    other = run(dataclasses.replace(res.config, radius=0.5, tolerance=0.1), runs=4, seed=2)
    for m in ("WKF", "KLKF", "W-DRISE", "KL-DRISE"):
        assert not np.allclose(other.metric(m), res.metric(m), rtol=1e-6)


def test_vehicle_table_takes_every_estimator_with_its_reductions():
    base = VehicleExperiment(steps=40, radius=0.0, tolerance=0.0, methods=ALL)
    res = run(base, runs=2, seed=3)
    assert res.methods == ALL and not res.runs["failed"].any()
    _pairs(res, [("WKF", "KF"), ("KLKF", "KF"), ("W-DRISE", "ISE"), ("KL-DRISE", "ISE")], tol=1e-8)
    for r in res.summary():
        assert np.isfinite(r.rmse_d_mean) == (r.method in INPUT_ESTIMATORS), r.method


def test_sweeps_take_the_set_filters_by_name():
    lin = sweep(
        LinearExperiment(),
        {"radius": [0.0, 0.2], "tolerance": [0.0, 0.05]},
        runs=3,
        seed=0,
        base=LinearScenario(steps=40, methods=("KF", "W-DRISE", "KL-DRISE")),
    )
    s = lin.summary()
    assert set(s["method"]) == {"KF", "W-DRISE", "KL-DRISE"} and (s["runs_ok"] == 3).all()
    w = s[s.method == "W-DRISE"].set_index(["radius", "tolerance"])["rmse_x_mean"]
    assert w[(0.0, 0.0)] == w[(0.0, 0.05)] and w[(0.0, 0.0)] != w[(0.2, 0.0)]  # W-DRISE reads the radius only
    veh = sweep(
        VehicleMonteCarlo(),
        {"radius": [0.0, 0.3]},
        runs=2,
        seed=0,
        base=VehicleExperiment(steps=30, methods=("ISE", "W-DRISE", "WKF")),
    )
    t = veh.runs
    assert not t["failed"].any() and len(t) == 2 * 2 * 3
    a = t[(t.radius == 0.0) & (t.method == "W-DRISE")]["rmse_x"].to_numpy()
    b = t[(t.radius == 0.0) & (t.method == "ISE")]["rmse_x"].to_numpy()
    np.testing.assert_allclose(a, b, rtol=1e-8)
