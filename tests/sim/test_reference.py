"""Reference paths: geometry consistency, projection, speed profile, bad options."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drise_opt.errors import DimensionError, ParameterRangeError
from drise_opt.sim import (
    ReferencePath,
    default_reference,
    figure_eight,
    path_from_curvature,
    rounded_rectangle,
    speed_profile,
)


@pytest.fixture(scope="module")
def rect():
    return default_reference()


def test_rounded_rectangle_geometry(rect):
    assert rect.closed
    expected = 2 * 100.0 + 2 * 30.0 + 4 * (0.5 * math.pi * 25.0 + 10.0)
    assert rect.length == pytest.approx(expected, rel=1e-9)
    # closes: the sample after the last is the first
    assert math.hypot(rect.x[-1] - rect.x[0], rect.y[-1] - rect.y[0]) == pytest.approx(rect.ds, rel=1e-4)
    assert rect.heading[-1] + rect.ds * rect.curvature[-1] == pytest.approx(2.0 * math.pi, abs=1e-6)
    assert np.max(rect.curvature) == pytest.approx(1.0 / 25.0)
    assert np.min(rect.curvature) >= 0.0
    assert rect.speed.max() == pytest.approx(10.0) and rect.speed.min() == pytest.approx(math.sqrt(75.0))
    # extent: straights plus the corner offsets
    assert np.ptp(rect.x) > 100.0 + 2 * 20.0 and np.ptp(rect.y) > 30.0 + 2 * 20.0


@pytest.mark.parametrize("path", [default_reference(), figure_eight()], ids=["rect", "eight"])
def test_heading_and_curvature_are_consistent_with_positions(path):
    dx, dy = np.diff(path.x), np.diff(path.y)
    chord_heading = np.unwrap(np.arctan2(dy, dx))
    mid_heading = 0.5 * (path.heading[1:] + path.heading[:-1])
    np.testing.assert_allclose(chord_heading, mid_heading, atol=1e-3)
    np.testing.assert_allclose(np.hypot(dx, dy), path.ds, rtol=1e-3)
    np.testing.assert_allclose(
        np.diff(path.heading) / path.ds, 0.5 * (path.curvature[1:] + path.curvature[:-1]), atol=2e-3
    )


def test_speed_profile_respects_acceleration_limit(rect):
    v2 = rect.speed**2
    jumps = np.abs(np.diff(np.r_[v2, v2[0]]))
    assert np.all(jumps <= 2.0 * 1.0 * rect.ds + 1e-9)
    v = speed_profile(np.r_[np.zeros(50), np.full(50, 0.1)], 1.0, v_max=10.0, a_lat_max=1.0, closed=False)
    assert v[0] == 10.0 and v[-1] == pytest.approx(math.sqrt(10.0))
    assert np.all(np.abs(np.diff(v**2)) <= 2.0 + 1e-9)


def test_projection_signs_and_refinement(rect):
    left = rect.project([10.1, 1.5])
    assert left.cross_track == pytest.approx(1.5) and left.s == pytest.approx(10.1)
    right = rect.project([10.1, -0.5], hint=left.index)
    assert right.cross_track == pytest.approx(-0.5)
    assert rect.project([-0.05, 0.0]).s == pytest.approx(rect.length - 0.05)


def test_point_at_wraps_on_a_closed_path(rect):
    a, b = rect.point_at(12.3), rect.point_at(12.3 + 2.0 * rect.length)
    assert (a.x, a.y, a.speed) == pytest.approx((b.x, b.y, b.speed))
    seam = rect.point_at(rect.length - 0.5 * rect.ds)
    assert seam.heading == pytest.approx(2.0 * math.pi, abs=1e-3)


def test_hint_keeps_the_branch_at_the_figure_eight_crossing():
    eight = figure_eight()
    near = np.array([0.05, 0.0])
    first = eight.project(near, hint=5)
    second = eight.project(near, hint=eight.n // 2)
    assert abs(first.s - second.s) == pytest.approx(eight.length / 2.0, rel=1e-2)
    assert abs(math.cos(first.heading - second.heading)) < 0.1  # the two branches cross at 90 deg


def test_cross_track_errors_of_an_offset_lap(rect):
    n = np.c_[-np.sin(rect.heading), np.cos(rect.heading)]
    xy = np.c_[rect.x, rect.y] + 0.7 * n
    np.testing.assert_allclose(rect.cross_track_errors(xy[::4]), 0.7, atol=1e-3)


def test_open_path_from_curvature_is_clamped():
    line = path_from_curvature(lambda s: np.zeros_like(s), 20.0, ds=0.5)
    assert not line.closed and line.length == pytest.approx(20.0)
    assert line.point_at(25.0).x == pytest.approx(20.0)
    assert line.project([30.0, 1.0]).s == pytest.approx(20.0)
    x0 = line.initial_state()
    np.testing.assert_allclose(x0, [0.0, 0.0, 0.0, 10.0])


def test_reference_bad_options():
    with pytest.raises(ParameterRangeError, match="transition must be < pi/2"):
        rounded_rectangle(radius=5.0, transition=10.0)
    with pytest.raises(ParameterRangeError, match="radius must be > 0"):
        rounded_rectangle(radius=0.0)
    with pytest.raises(DimensionError, match=r"x must have shape \(5,\) like s, got \(4,\)"):
        ReferencePath(np.arange(5.0), np.zeros(4), np.zeros(5), np.zeros(5), np.zeros(5), np.ones(5))
    with pytest.raises(ParameterRangeError, match="speed must be > 0"):
        ReferencePath(np.arange(5.0), np.zeros(5), np.zeros(5), np.zeros(5), np.zeros(5), np.zeros(5))
    with pytest.raises(ParameterRangeError, match="uniformly increasing"):
        ReferencePath(np.array([0.0, 1.0, 3.0]), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.ones(3))
    with pytest.raises(DimensionError, match=r"p must have shape \(2,\)"):
        default_reference().project([1.0, 2.0, 3.0])
    with pytest.raises(ParameterRangeError, match="hint must be in"):
        default_reference().project([1.0, 2.0], hint=10**6)
    with pytest.raises(ParameterRangeError, match="v_min must be <= v_max"):
        speed_profile(np.zeros(3), 1.0, v_max=1.0, v_min=2.0)
