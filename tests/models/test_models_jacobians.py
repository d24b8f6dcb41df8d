"""CasADi Jacobians of the discrete map (A, B, G) and of the output (C) against central finite
differences of the numpy maps, for RK4 and Euler, at random points."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drise_opt.models import CasadiModel, kinematic_bicycle

RTOL = 1e-6


def central_diff(fun, z: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Jacobian of ``fun`` (shape (k,) -> (r,)) at ``z`` by central differences, shape (r, k)."""
    cols = []
    for j in range(z.size):
        h = step * max(1.0, abs(z[j]))
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        cols.append((fun(zp) - fun(zm)) / (zp[j] - zm[j]))
    return np.stack(cols, axis=-1) if cols else np.zeros((fun(z).size, 0))


def assert_jac_close(J: np.ndarray, J_fd: np.ndarray, what: str) -> None:
    assert J.shape == J_fd.shape, what
    scale = max(1.0, float(np.max(np.abs(J), initial=0.0)))
    err = float(np.max(np.abs(J - J_fd), initial=0.0))
    assert err <= RTOL * scale, f"{what}: max error {err:.3g} > {RTOL} * {scale:.3g}"


def check_model_jacobians(model: CasadiModel, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> None:
    jac = model.jacobians(x, u, d)
    assert_jac_close(jac.A, central_diff(lambda z: model.discrete(z, u, d), x), "A")
    assert_jac_close(jac.B, central_diff(lambda z: model.discrete(x, z, d), u), "B")
    assert_jac_close(jac.G, central_diff(lambda z: model.discrete(x, u, z), d), "G")
    assert_jac_close(model.output_jacobian(x), central_diff(model.output, x), "C")


def random_bicycle_point(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-np.pi, np.pi), rng.uniform(-5, 30)])
    u = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-5, 5)])
    d = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-5, 5)])
    return x, u, d


@pytest.mark.parametrize("method", ["rk4", "euler"])
@pytest.mark.parametrize("dt", [0.01, 0.05, 0.2])
def test_bicycle_jacobians_match_finite_differences(method: str, dt: float) -> None:
    model = kinematic_bicycle(dt=dt, method=method)
    rng = np.random.default_rng(20240611)
    for _ in range(20):
        check_model_jacobians(model, *random_bicycle_point(rng))


def pendulum_model(method: str) -> CasadiModel:
    """A nonlinear user model with a nonlinear output: a pendulum with quadratic damping."""
    th, om = ca.SX.sym("theta"), ca.SX.sym("omega")
    tau = ca.SX.sym("tau")
    w1, w2 = ca.SX.sym("w1"), ca.SX.sym("w2")
    f = [om + 0.1 * w2 * th, -9.81 * ca.sin(th) - 0.3 * om * ca.fabs(om) + tau * ca.cos(th) + w1]
    h = [ca.sin(th), th * om, ca.exp(0.1 * om)]
    return CasadiModel(ca.vertcat(th, om), ca.vertcat(tau), ca.vertcat(w1, w2), f, h=h, dt=0.05, method=method)


PENDULUM = {m: pendulum_model(m) for m in ("rk4", "euler")}


@pytest.mark.parametrize("method", ["rk4", "euler"])
@settings(max_examples=40, deadline=None)
@given(
    x=st.tuples(st.floats(-3, 3), st.floats(0.1, 4)).map(np.array),
    u=st.tuples(st.floats(-5, 5)).map(np.array),
    d=st.tuples(st.floats(-2, 2), st.floats(-2, 2)).map(np.array),
)
def test_user_model_jacobians_match_finite_differences(method, x, u, d) -> None:
    # omega kept away from 0, where |omega| is not differentiable
    check_model_jacobians(PENDULUM[method], x, u, d)


def test_bicycle_G_equals_B_everywhere() -> None:
    """d enters as u + d, so dF/dd = dF/du at every point (paper: G_k = B_k)."""
    rng = np.random.default_rng(7)
    for method in ("rk4", "euler"):
        model = kinematic_bicycle(method=method)
        for _ in range(10):
            jac = model.jacobians(*random_bicycle_point(rng))
            np.testing.assert_array_equal(jac.G, jac.B)


def test_bicycle_output_is_identity() -> None:
    model = kinematic_bicycle()
    x = np.array([1.0, -2.0, 0.3, 12.0])
    np.testing.assert_array_equal(model.output(x), x)
    np.testing.assert_array_equal(model.output_jacobian(x), np.eye(4))
