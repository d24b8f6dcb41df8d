"""Batched evaluation (casadi.Function.map) equals the per-sample numpy methods; outputs are numpy."""

from __future__ import annotations

import doctest

import casadi as ca
import numpy as np
import pytest

import drise_opt.models.bicycle
import drise_opt.models.casadi_model
from drise_opt.models import CasadiModel, ModelJacobians, kinematic_bicycle


def nonlinear_output_model() -> CasadiModel:
    x, u, d = ca.SX.sym("x", 3), ca.SX.sym("u", 1), ca.SX.sym("d", 2)
    f = ca.vertcat(x[1] * ca.cos(x[2]), -x[0] + u[0] * d[0], ca.sin(x[0]) + d[1])
    h = ca.vertcat(x[0] ** 2 + x[1], ca.atan2(x[1], 1.0 + x[2] ** 2))
    return CasadiModel(x, u, d, f, h=h, dt=0.1)


MODELS = {
    "bicycle_rk4": kinematic_bicycle(),
    "bicycle_euler": kinematic_bicycle(method="euler"),
    "nonlinear_output": nonlinear_output_model(),
}


@pytest.mark.parametrize("key", sorted(MODELS))
@pytest.mark.parametrize("N", [1, 7])
def test_batch_equals_per_sample(key: str, N: int) -> None:
    model = MODELS[key]
    rng = np.random.default_rng(N)
    X, U, D = rng.normal(size=(N, model.n)), rng.normal(size=(N, model.m)), rng.normal(size=(N, model.p))
    Xn = model.discrete_batch(X, U, D)
    Xd = model.f_batch(X, U, D)
    J = model.jacobians_batch(X, U, D)
    Y = model.output_batch(X)
    C = model.output_jacobian_batch(X)
    assert Xn.shape == (N, model.n) and Xd.shape == (N, model.n) and Y.shape == (N, model.l)
    assert J.A.shape == (N, model.n, model.n)
    assert J.B.shape == (N, model.n, model.m)
    assert J.G.shape == (N, model.n, model.p)
    assert C.shape == (N, model.l, model.n)
    for i in range(N):
        np.testing.assert_allclose(Xn[i], model.discrete(X[i], U[i], D[i]), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(Xd[i], model.f(X[i], U[i], D[i]), rtol=1e-14, atol=1e-15)
        j = model.jacobians(X[i], U[i], D[i])
        np.testing.assert_allclose(J.A[i], j.A, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(J.B[i], j.B, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(J.G[i], j.G, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(Y[i], model.output(X[i]), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(C[i], model.output_jacobian(X[i]), rtol=1e-14, atol=1e-15)


def test_empty_batch() -> None:
    model = MODELS["nonlinear_output"]
    Z = np.zeros((0, 3))
    assert model.discrete_batch(Z, np.zeros((0, 1)), np.zeros((0, 2))).shape == (0, 3)
    J = model.jacobians_batch(Z, np.zeros((0, 1)), np.zeros((0, 2)))
    assert (J.A.shape, J.B.shape, J.G.shape) == ((0, 3, 3), (0, 3, 1), (0, 3, 2))
    assert model.output_batch(Z).shape == (0, 2)
    assert model.output_jacobian_batch(Z).shape == (0, 2, 3)


def test_results_are_numpy_float_arrays() -> None:
    model = kinematic_bicycle()
    x, u, d = np.array([0.0, 1.0, 0.2, 5.0]), np.array([0.1, 1.0]), np.zeros(2)
    outputs = [model.f(x, u, d), model.discrete(x, u, d), model.output(x), model.output_jacobian(x)]
    jac = model.jacobians(x, u, d)
    assert isinstance(jac, ModelJacobians)
    outputs += list(jac)
    outputs += [model.discrete_batch(x[None], u[None], d[None]), *model.jacobians_batch(x[None], u[None], d[None])]
    for out in outputs:
        assert type(out) is np.ndarray and out.dtype == np.float64
    assert model.discrete(x, u, d).shape == (4,)
    assert (jac.A.shape, jac.B.shape, jac.G.shape) == ((4, 4), (4, 2), (4, 2))
    # lists are accepted as array-likes
    np.testing.assert_array_equal(model.discrete(list(x), list(u), list(d)), model.discrete(x, u, d))


def test_properties_names_and_named_functions() -> None:
    model = kinematic_bicycle(dt=0.02)
    assert (model.n, model.m, model.p, model.l, model.dt, model.method) == (4, 2, 2, 4, 0.02, "rk4")
    assert model.state_names == ("p_x", "p_y", "psi", "v")
    assert model.control_names == ("beta", "a")
    assert model.input_names == ("d_beta", "d_a")
    assert model.output_names == model.state_names
    fns = model.functions
    assert fns.F.name_in() == ["x", "u", "d"] and fns.F.name_out() == ["x_next"]
    assert fns.jacobians.name_out() == ["A", "B", "G"]
    assert fns.h.name_in() == ["x"] and fns.C.name_out() == ["C"]
    assert fns.f.name_out() == ["xdot"]
    assert "n=4" in repr(model) and "kinematic_bicycle" in repr(model)
    # the casadi functions can be called symbolically (e.g. inside an NLP)
    xs = ca.MX.sym("x", 4)
    assert fns.F(x=xs, u=ca.DM.zeros(2), d=ca.DM.zeros(2))["x_next"].shape == (4, 1)


def test_default_names_from_generic_symbols() -> None:
    model = MODELS["nonlinear_output"]
    assert model.state_names == ("x_0", "x_1", "x_2")
    assert model.output_names == ("y_0", "y_1")
    x = ca.SX.sym("x", 2)
    named = CasadiModel(
        x,
        ca.SX.sym("u", 1),
        ca.SX.sym("d", 0),
        [x[1], -x[0]],
        dt=0.1,
        state_names=["q", "qd"],
        control_names=["tau"],
    )
    assert named.state_names == ("q", "qd") and named.output_names == ("q", "qd")
    assert named.control_names == ("tau",) and named.input_names == ()


def test_map_functions_are_cached() -> None:
    model = nonlinear_output_model()
    X, U, D = np.zeros((5, 3)), np.zeros((5, 1)), np.zeros((5, 2))
    model.discrete_batch(X, U, D)
    first = model._maps[("F", 5)]
    model.discrete_batch(X + 1.0, U, D)
    assert model._maps[("F", 5)] is first


@pytest.mark.parametrize("module", [drise_opt.models.casadi_model, drise_opt.models.bicycle])
def test_docstring_examples_run(module) -> None:
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
