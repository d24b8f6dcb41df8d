"""wrap_angle properties and RMSE definitions on hand-made data."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drise_opt.angles import wrap_angle
from drise_opt.errors import DimensionError, ParameterRangeError
from drise_opt.experiments.metrics import (
    component_rmse,
    input_component_rmse,
    input_rmse,
    loop_rmse,
    state_errors,
    state_rmse,
)
from drise_opt.sim import ClosedLoopResult

angles = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


@given(angles)
@settings(max_examples=300, deadline=None)
def test_wrap_angle_range_and_equivalence(a):
    w = float(wrap_angle(a))
    assert -math.pi < w <= math.pi
    turns = (a - w) / (2.0 * math.pi)
    assert abs(turns - round(turns)) < 1e-9 * max(1.0, abs(a))


@given(angles)
@settings(max_examples=300, deadline=None)
def test_wrap_angle_is_idempotent(a):
    w = wrap_angle(a)
    assert wrap_angle(w) == w


@given(st.floats(min_value=-math.pi, max_value=math.pi, exclude_min=True))
def test_wrap_angle_leaves_the_principal_range_unchanged(a):
    assert float(wrap_angle(a)) == a


def test_wrap_angle_edges_and_shapes():
    assert float(wrap_angle(-math.pi)) == math.pi
    assert float(wrap_angle(math.pi)) == math.pi
    assert float(wrap_angle(3.0 * math.pi)) == pytest.approx(math.pi)
    assert float(wrap_angle(-1e-300)) == -1e-300
    assert float(wrap_angle(2.0 * math.pi - 1e-17)) <= math.pi
    a = np.linspace(-20.0, 20.0, 12).reshape(3, 4)
    assert wrap_angle(a).shape == (3, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isnan(wrap_angle(np.inf))


def test_state_rmse_by_hand_with_wrapped_heading():
    x = np.array([[0.0, 0.0, math.pi - 0.1, 10.0], [1.0, 1.0, 0.0, 10.0]])
    x_hat = np.array([[3.0, 4.0, -math.pi + 0.1, 10.0], [1.0, 1.0, 0.0, 9.0]])
    e = state_errors(x, x_hat)
    np.testing.assert_allclose(e[0], [-3.0, -4.0, -0.2, 0.0], atol=1e-12)
    # ||e_0||^2 = 25.04, ||e_1||^2 = 1
    assert state_rmse(x, x_hat) == pytest.approx(math.sqrt((25.04 + 1.0) / 2.0))
    comp = component_rmse(x, x_hat)
    np.testing.assert_allclose(comp, [math.sqrt(4.5), math.sqrt(8.0), math.sqrt(0.02), math.sqrt(0.5)])
    assert np.sum(comp**2) == pytest.approx(state_rmse(x, x_hat) ** 2)
    # without wrapping the heading error would be 2 pi - 0.2
    assert state_errors(x, x_hat, angle_index=None)[0, 2] == pytest.approx(2.0 * math.pi - 0.2)


def test_input_rmse_ignores_nan_rows():
    d = np.array([[1.0, 10.0], [1.0, 10.0], [-1.0, -10.0]])
    d_hat = np.array([[0.0, 10.0], [np.nan, np.nan], [-1.0, -7.0]])
    assert input_rmse(d, d_hat) == pytest.approx(math.sqrt((1.0 + 9.0) / 2.0))
    np.testing.assert_allclose(input_component_rmse(d, d_hat), [math.sqrt(0.5), math.sqrt(4.5)])
    assert math.isnan(input_rmse(d, np.full((3, 2), np.nan)))
    assert np.all(np.isnan(input_component_rmse(d, np.full((3, 2), np.nan))))


def test_metric_shape_errors():
    with pytest.raises(DimensionError, match=r"x_hat must have shape \(3, 4\) like x, got \(3, 3\)"):
        state_rmse(np.zeros((3, 4)), np.zeros((3, 3)))
    with pytest.raises(DimensionError, match=r"x must have shape \(T, n\), got \(4,\)"):
        state_rmse(np.zeros(4), np.zeros(4))
    with pytest.raises(ParameterRangeError, match="angle_index must be in"):
        state_rmse(np.zeros((2, 4)), np.zeros((2, 4)), angle_index=7)
    with pytest.raises(ParameterRangeError, match="must be finite"):
        input_rmse(np.full((2, 2), np.nan), np.zeros((2, 2)))


def _result(T=4):
    x = np.zeros((T + 1, 4))
    x_hat = np.zeros((T + 1, 4))
    x_hat[0] = 100.0  # the given initial estimate is excluded by start = 1
    x_hat[1:, 0] = 1.0
    d = np.ones((T, 2))
    d_hat = np.ones((T, 2))
    d_hat[0] = [3.0, 1.0]  # estimate of d_0, from the call at time 1 -> included
    d_hat[-1] = np.nan
    return ClosedLoopResult(
        dt=0.1,
        x_plant=x,
        x=x,
        y=x,
        u=np.zeros((T, 2)),
        d=d,
        x_hat=x_hat,
        d_hat=d_hat,
        p_trace=np.full(T + 1, np.nan),
        pd_trace=np.full(T, np.nan),
    )


def test_loop_rmse_alignment():
    s = loop_rmse(_result())
    assert s.state == pytest.approx(1.0)
    np.testing.assert_allclose(s.state_components, [1.0, 0.0, 0.0, 0.0])
    assert s.input == pytest.approx(math.sqrt(4.0 / 3.0))  # rows 0..2 (row 3 is NaN)
    s2 = loop_rmse(_result(), start=2)
    assert s2.input == pytest.approx(0.0)
    with pytest.raises(ParameterRangeError, match=r"start must be an integer in \[1, 4\]"):
        loop_rmse(_result(), start=0)
