"""Interop: a state-space model (python-control's StateSpace or any object with A, B, C, D, dt).

Formerly a python-control ``StateSpace`` passed as ``A`` was taken as a ``k -> matrix`` callable
(it is callable) and failed with a misleading shape error.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from drise_opt import DimensionError, LTVSystem, ParameterRangeError
from drise_opt.filters import KalmanFilter


class StandIn:
    """A tiny stand-in for control.StateSpace: the attributes, and callable like it."""

    def __init__(self, A, B, C, D, dt):
        self.A, self.B, self.C, self.D, self.dt = (
            np.asarray(A, float),
            np.asarray(B, float),
            np.asarray(C, float),
            np.asarray(D, float),
            dt,
        )

    def __call__(self, s):  # python-control evaluates the transfer function here
        n = self.A.shape[0]
        return self.C @ np.linalg.solve(s * np.eye(n) - self.A, self.B) + self.D


A = np.array([[1.0, 0.1], [0.0, 1.0]])
B = np.array([[0.005], [0.1]])
C = np.array([[1.0, 0.0]])
Q, R = 0.01 * np.eye(2), np.array([[0.25]])


def test_from_statespace_builds_the_discrete_system():
    sys = LTVSystem.from_statespace(StandIn(A, B, C, [[0.0]], 0.1), Q=Q, R=R)
    assert (sys.n, sys.l, sys.m, sys.p) == (2, 1, 1, 0)
    h = sys.horizon(0, 1)
    np.testing.assert_array_equal(h.A[0], A)
    np.testing.assert_array_equal(h.B[0], B)
    np.testing.assert_array_equal(h.C[0], C)
    # and it runs through a filter
    res = KalmanFilter(sys, np.zeros(2), np.eye(2)).run(np.zeros((5, 1)), np.zeros((5, 1)))
    assert res.x.shape == (5, 2)


def test_from_statespace_with_unknown_input_and_no_known_input():
    ss = StandIn(np.eye(2), np.zeros((2, 0)), np.eye(2), np.zeros((2, 0)), True)
    sys = LTVSystem.from_statespace(ss, Q=Q, R=np.eye(2), G=np.array([[1.0], [0.0]]))
    assert (sys.m, sys.p) == (0, 1) and not sys.has_known_input


@pytest.mark.parametrize(
    "dt,what",
    [
        (0, "is continuous-time"),
        (0.0, "is continuous-time"),
        (False, "is continuous-time"),
        (None, "has no timebase"),
        (-0.1, "invalid sampling time"),
    ],
)
def test_continuous_time_is_refused_with_a_hint_to_discretise(dt, what):
    with pytest.raises(ParameterRangeError, match=what) as ei:
        LTVSystem.from_statespace(StandIn(A, B, C, [[0.0]], dt), Q=Q, R=R)
    assert "discretise it first" in str(ei.value) and "sys.sample(dt)" in str(ei.value)


def test_feedthrough_is_refused():
    with pytest.raises(DimensionError, match=r"sys.D must be zero"):
        LTVSystem.from_statespace(StandIn(A, B, C, [[0.3]], 0.1), Q=Q, R=R)


def test_missing_attributes_are_named():
    with pytest.raises(TypeError, match="has no D, dt"):
        LTVSystem.from_statespace(SimpleNamespace(A=A, B=B, C=C), Q=Q, R=R)


@pytest.mark.parametrize("arg", ["A", "C", "Q"])
def test_a_state_space_object_as_a_matrix_points_at_from_statespace(arg):
    kw = dict(A=A, C=C, Q=Q, R=R)
    kw[arg] = StandIn(A, B, C, [[0.0]], 0.1)
    with pytest.raises(DimensionError, match=rf"^{arg} is a state-space system .*LTVSystem.from_statespace"):
        LTVSystem(**kw)


def test_a_plain_callable_is_still_a_time_varying_matrix():
    sys = LTVSystem(A=lambda k: A, C=C, Q=Q, R=R)
    assert sys.n == 2


def test_python_control_statespace_if_installed():
    control = pytest.importorskip("control")
    ss = control.ss(A, B, C, 0.0, 0.1)
    with pytest.raises(DimensionError, match="from_statespace"):
        LTVSystem(A=ss, C=C, Q=Q, R=R)
    sys = LTVSystem.from_statespace(ss, Q=Q, R=R)
    assert (sys.n, sys.l, sys.m) == (2, 1, 1)
    with pytest.raises(ParameterRangeError, match="continuous-time"):
        LTVSystem.from_statespace(control.ss(A, B, C, 0.0), Q=Q, R=R)
