"""CasadiModel.linearize_batch: one fused mapped call equals the separate batched and per-sample calls."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

from drise_opt.errors import DimensionError
from drise_opt.models import CasadiModel, kinematic_bicycle
from drise_opt.models.casadi_model import ModelLinearization


def _nonlinear_output_model(**kw) -> CasadiModel:
    x, u, d = ca.SX.sym("x", 3), ca.SX.sym("u", 1), ca.SX.sym("d", 2)
    f = ca.vertcat(x[1] * ca.cos(x[2]), -x[0] + u[0] * d[0], ca.sin(x[0]) + d[1])
    h = ca.vertcat(x[0] ** 2 + x[1], ca.atan2(x[1], 1.0 + x[2] ** 2))
    return CasadiModel(x, u, d, f, h=h, dt=0.1, **kw)


def _no_inputs_model(**kw) -> CasadiModel:
    x = ca.SX.sym("x", 2)
    return CasadiModel(x, ca.SX.sym("u", 0), ca.SX.sym("d", 0), ca.vertcat(x[1], -ca.sin(x[0])), dt=0.05, **kw)


FACTORIES = {"bicycle": kinematic_bicycle, "nonlinear_output": _nonlinear_output_model, "no_inputs": _no_inputs_model}


def _separate(model: CasadiModel, X, U, D) -> list[np.ndarray]:
    xn = model.discrete_batch(X, U, D)
    J = model.jacobians_batch(X, U, D)
    return [xn, J.A, J.B, J.G, model.output_batch(xn), model.output_jacobian_batch(xn)]


@pytest.mark.parametrize("key", sorted(FACTORIES))
@pytest.mark.parametrize("N", [1, 9])
@pytest.mark.parametrize("jit", [False, True])
def test_linearize_batch_equals_the_separate_calls(key: str, N: int, jit: bool) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no C compiler: the virtual machine, same numbers
        model = FACTORIES[key]() if key != "bicycle" else kinematic_bicycle()
        model.jit = jit
        rng = np.random.default_rng(N)
        X, U, D = rng.normal(size=(N, model.n)), rng.normal(size=(N, model.m)), rng.normal(size=(N, model.p))
        X = np.asfortranarray(X)  # a non-C-contiguous input is fine
        lin = model.linearize_batch(X, U, D)
    assert isinstance(lin, ModelLinearization)
    ref = _separate(model, X, U, D)
    for name, a, b in zip(ModelLinearization._fields, lin, ref, strict=True):
        assert a.shape == b.shape, name
        assert a.flags.c_contiguous, name
        np.testing.assert_array_equal(a, b, err_msg=name)  # the same arithmetic: bit for bit
    for i in range(N):  # and the per-sample methods (separate CasADi functions)
        xn = model.discrete(X[i], U[i], D[i])
        j = model.jacobians(X[i], U[i], D[i])
        for a, b in (
            (lin.x_next[i], xn),
            (lin.A[i], j.A),
            (lin.B[i], j.B),
            (lin.G[i], j.G),
            (lin.y[i], model.output(xn)),
            (lin.C[i], model.output_jacobian(xn)),
        ):
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)


def test_linearize_batch_against_finite_differences() -> None:
    """An independent check of the Jacobian blocks (central differences of the discrete map)."""
    model = _nonlinear_output_model()
    rng = np.random.default_rng(3)
    x, u, d = rng.normal(size=3), rng.normal(size=1), rng.normal(size=2)
    lin = model.linearize_batch(x[None], u[None], d[None])
    h = 1e-6
    for block, arg in ((lin.A[0], 0), (lin.B[0], 1), (lin.G[0], 2)):
        pts = [x, u, d]
        cols = []
        for k in range(pts[arg].size):
            e = np.zeros(pts[arg].size)
            e[k] = h
            plus, minus = list(pts), list(pts)
            plus[arg], minus[arg] = pts[arg] + e, pts[arg] - e
            cols.append((model.discrete(*plus) - model.discrete(*minus)) / (2 * h))
        np.testing.assert_allclose(block, np.column_stack(cols), atol=1e-7)
    xn = lin.x_next[0]
    C_fd = np.column_stack([(model.output(xn + e) - model.output(xn - e)) / (2 * h) for e in h * np.eye(3)])
    np.testing.assert_allclose(lin.C[0], C_fd, atol=1e-7)


def test_linearize_batch_empty_and_errors() -> None:
    model = _nonlinear_output_model()
    lin = model.linearize_batch(np.zeros((0, 3)), np.zeros((0, 1)), np.zeros((0, 2)))
    assert [a.shape for a in lin] == [(0, 3), (0, 3, 3), (0, 3, 1), (0, 3, 2), (0, 2), (0, 2, 3)]
    with pytest.raises(DimensionError, match=r"U must have shape \(4, 1\)"):
        model.linearize_batch(np.zeros((4, 3)), np.zeros((5, 1)), np.zeros((4, 2)))
    with pytest.raises(DimensionError, match="X must have shape"):
        model.linearize_batch(np.zeros(3), np.zeros((1, 1)), np.zeros((1, 2)))
    with pytest.raises(TypeError, match="jit must be a bool"):
        model.jit = "yes"
    assert _nonlinear_output_model(jit=True).jit is True
