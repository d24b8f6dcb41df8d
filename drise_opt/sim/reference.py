"""Reference paths for the closed loop: sampled geometry, a speed profile and projection queries.

A :class:`ReferencePath` is a frozen set of arrays sampled uniformly in arc length ``s``:
position ``(x, y)`` [m], tangent heading [rad] (continuous, not wrapped), signed curvature [1/m]
(positive = turning left) and target speed [m/s]. Closed paths wrap around in ``s`` (period
``length``); open paths are clamped at their ends.

Builders: :func:`rounded_rectangle` (the default track: a closed loop of straights and 90-degree
corners with clothoid transitions, so curvature and steering are continuous) and
:func:`figure_eight` (a lemniscate of Gerono; it crosses itself, which is why every query can be
given a ``hint`` index and searches only a window around it). :func:`path_from_curvature` builds
any path from a curvature profile.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .._validate import nonnegative, positive, real
from ..errors import DimensionError, ParameterRangeError

__all__ = [
    "ReferencePath",
    "Projection",
    "PathPoint",
    "speed_profile",
    "path_from_curvature",
    "rounded_rectangle",
    "figure_eight",
    "default_reference",
]


class PathPoint(NamedTuple):
    """A point of the path at arc length ``s`` (all floats).

    Attributes
    ----------
    s : float
        Arc length [m] (wrapped into one lap for a closed path, clamped for an open one).
    x, y : float
        Position [m].
    heading : float
        Tangent direction [rad] (unwrapped, as the path's samples).
    curvature : float
        Signed curvature [1/m], positive turning left.
    speed : float
        Target speed [m/s].
    """

    s: float
    x: float
    y: float
    heading: float
    curvature: float
    speed: float


class Projection(NamedTuple):
    """Closest point of the path to a query position.

    Attributes
    ----------
    index : int
        Nearest path sample to the query (use it as the next ``hint``).
    s : float
        Arc length of the closest point [m].
    x, y : float
        Position of the closest point [m].
    heading : float
        Tangent direction there [rad].
    curvature : float
        Signed curvature there [1/m].
    speed : float
        Target speed there [m/s].
    cross_track : float
        Signed lateral distance of the query from the path [m], positive to the LEFT of the
        direction of travel.
    """

    index: int  # type: ignore[assignment]  # a field named like tuple.index (public API)
    s: float
    x: float
    y: float
    heading: float
    curvature: float
    speed: float
    cross_track: float


@dataclass(frozen=True)
class ReferencePath:
    """A reference path sampled uniformly in arc length.

    Parameters
    ----------
    s : ndarray, shape (N,)
        Arc length of the samples [m], ``s[0] = 0``, uniform spacing ``ds``.
    x, y : ndarray, shape (N,)
        Positions [m].
    heading : ndarray, shape (N,)
        Tangent direction [rad], continuous (unwrapped).
    curvature : ndarray, shape (N,)
        Signed curvature [1/m].
    speed : ndarray, shape (N,)
        Target speed [m/s], ``> 0``.
    closed : bool
        Whether the path closes on itself; then sample ``N - 1`` connects back to sample 0 and
        ``length = N * ds``.

    Attributes
    ----------
    length : float
        Total length [m] (for a closed path, one lap).
    ds : float
        Sample spacing [m].
    """

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    closed: bool = True
    length: float = field(init=False)
    ds: float = field(init=False)

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("s", "x", "y", "heading", "curvature", "speed"):
            a = np.array(getattr(self, name), dtype=float)
            if a.ndim != 1:
                raise DimensionError(f"{name} must be one-dimensional, got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ParameterRangeError(f"{name} must be finite")
            arrays[name] = a
        n = arrays["s"].shape[0]
        if n < 3:
            raise DimensionError(f"s must have at least 3 samples, got {n}")
        for name, a in arrays.items():
            if a.shape != (n,):
                raise DimensionError(f"{name} must have shape ({n},) like s, got {a.shape}")
        s = arrays["s"]
        steps = np.diff(s)
        ds = float(s[1] - s[0])
        if s[0] != 0.0 or ds <= 0.0 or np.max(np.abs(steps - ds)) > 1e-6 * max(ds, 1.0):
            raise ParameterRangeError("s must start at 0 and be uniformly increasing")
        if np.any(arrays["speed"] <= 0.0):
            raise ParameterRangeError("speed must be > 0 everywhere")
        for name, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "closed", bool(self.closed))
        object.__setattr__(self, "ds", ds)
        object.__setattr__(self, "length", float(s[-1] + ds) if self.closed else float(s[-1]))

    @property
    def n(self) -> int:
        """Number of samples ``N``."""
        return int(self.s.shape[0])

    # -- sampling -----------------------------------------------------------------------------
    def _wrap_s(self, s: float) -> float:
        if self.closed:
            return float(s % self.length)
        return float(min(max(s, 0.0), self.length))

    def point_at(self, s: float) -> PathPoint:
        """Linearly interpolated path point at an arc length.

        Parameters
        ----------
        s : float
            Arc length [m]; wrapped into ``[0, length)`` on a closed path, clamped to
            ``[0, length]`` on an open one.

        Returns
        -------
        PathPoint
        """
        s = self._wrap_s(real("s", s))
        i = min(int(s // self.ds), self.n - 1)
        if not self.closed and i == self.n - 1:
            i = self.n - 2
        j = (i + 1) % self.n
        t = (s - self.s[i]) / self.ds
        dh = self.heading[j] - self.heading[i]
        if self.closed and j == 0:
            dh = (dh + math.pi) % (2.0 * math.pi) - math.pi  # across the seam
        lerp = lambda a: float(a[i] + t * (a[j] - a[i]))  # noqa: E731
        return PathPoint(
            s,
            lerp(self.x),
            lerp(self.y),
            float(self.heading[i] + t * dh),
            lerp(self.curvature),
            lerp(self.speed),
        )

    def initial_state(self, speed: float | None = None) -> np.ndarray:
        """Estimator-coordinate state at the start of the path, ``[x_0, y_0, heading_0, v]``.

        Parameters
        ----------
        speed : float, optional
            Initial speed ``v`` [m/s]; default the target speed at ``s = 0``.

        Returns
        -------
        ndarray, shape (4,)
        """
        v = float(self.speed[0]) if speed is None else real("speed", speed)
        return np.array([self.x[0], self.y[0], self.heading[0], v])

    # -- projection ---------------------------------------------------------------------------
    def project(
        self,
        p: ArrayLike,
        hint: int | None = None,
        *,
        back: float = 10.0,
        ahead: float = 30.0,
    ) -> Projection:
        """Closest point of the path to position ``p`` (shape (2,)).

        Without ``hint`` every sample is searched; with ``hint`` only samples whose arc length is
        within ``[s_hint - back, s_hint + ahead]`` (wrapping for closed paths) -- this keeps the
        progress along self-crossing paths. The nearest sample is refined by orthogonal projection
        onto its two adjacent segments.

        Parameters
        ----------
        p : array_like, shape (2,)
            Query position ``(x, y)`` [m].
        hint : int, optional
            A sample index in ``[0, N - 1]``, usually the previous projection's ``index``; default
            None: every sample is searched.
        back, ahead : float
            Arc length [m] searched behind and ahead of the ``hint`` sample, ``>= 0``; defaults
            10 and 30 m. Unused without ``hint``.

        Returns
        -------
        Projection
        """
        p = np.asarray(p, dtype=float)
        if p.shape != (2,):
            raise DimensionError(f"p must have shape (2,), got {p.shape}")
        n = self.n
        if hint is None:
            idx = np.arange(n)
        else:
            h = int(hint)
            if not 0 <= h < n:
                raise ParameterRangeError(f"hint must be in [0, {n - 1}], got {h}")
            lo = h - math.ceil(nonnegative("back", back) / self.ds)
            hi = h + math.ceil(nonnegative("ahead", ahead) / self.ds)
            idx = np.arange(lo, hi + 1)
            idx = np.unique(idx % n) if self.closed else np.unique(np.clip(idx, 0, n - 1))
        d2 = (self.x[idx] - p[0]) ** 2 + (self.y[idx] - p[1]) ** 2
        i = int(idx[int(np.argmin(d2))])
        best = None
        for a in (i - 1, i):
            if self.closed:
                a, b = a % n, (a + 1) % n
            else:
                if a < 0 or a + 1 > n - 1:
                    continue
                b = a + 1
            ex, ey = self.x[b] - self.x[a], self.y[b] - self.y[a]
            seg2 = ex * ex + ey * ey
            t = ((p[0] - self.x[a]) * ex + (p[1] - self.y[a]) * ey) / seg2
            t = min(max(t, 0.0), 1.0)
            fx, fy = self.x[a] + t * ex, self.y[a] + t * ey
            dist2 = (p[0] - fx) ** 2 + (p[1] - fy) ** 2
            if best is None or dist2 < best[0]:
                best = (dist2, a, t)
        assert best is not None  # the window holds at least one segment
        _, a, t = best
        pt = self.point_at(self.s[a] + t * self.ds)
        c, sn = math.cos(pt.heading), math.sin(pt.heading)
        cte = c * (p[1] - pt.y) - sn * (p[0] - pt.x)
        return Projection(i, pt.s, pt.x, pt.y, pt.heading, pt.curvature, pt.speed, float(cte))

    def cross_track_errors(self, xy: ArrayLike, *, back: float = 10.0, ahead: float = 30.0) -> np.ndarray:
        """Signed cross-track errors of a trajectory.

        The first position is projected globally, each next one with the previous nearest sample
        as ``hint`` (:meth:`project`).

        Parameters
        ----------
        xy : array_like, shape (T, 2)
            Positions [m] in time order.
        back, ahead : float
            The search window of :meth:`project` [m]; defaults 10 and 30 m.

        Returns
        -------
        ndarray, shape (T,)
            Cross-track errors [m], positive left of the path.
        """
        xy = np.asarray(xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise DimensionError(f"xy must have shape (T, 2), got {xy.shape}")
        out = np.empty(xy.shape[0])
        hint = None
        for k, p in enumerate(xy):
            pr = self.project(p, hint, back=back, ahead=ahead)
            out[k] = pr.cross_track
            hint = pr.index
        return out


def speed_profile(
    curvature: ArrayLike,
    ds: float,
    *,
    v_max: float = 10.0,
    a_lat_max: float = 3.0,
    a_long_max: float = 1.0,
    v_min: float = 1.0,
    closed: bool = True,
) -> np.ndarray:
    """Target speed from the curvature: a lateral-acceleration cap smoothed by ``a_long_max``.

    ``v_i = clip(sqrt(a_lat_max / |kappa_i|), v_min, v_max)``, then forward and backward passes
    enforce ``|v_{i+1}^2 - v_i^2| <= 2 a_long_max ds`` (wrapping around for a closed path).

    Parameters
    ----------
    curvature : array_like, shape (N,)
    ds : float
        Sample spacing [m].
    v_max, a_lat_max, a_long_max, v_min : float
        Cruise speed [m/s], lateral-acceleration cap [m/s^2], longitudinal acceleration used to
        blend speed changes [m/s^2], lowest target speed [m/s]; all ``> 0``, ``v_min <= v_max``.
    closed : bool

    Returns
    -------
    ndarray, shape (N,)
    """
    k = np.abs(np.asarray(curvature, dtype=float))
    if k.ndim != 1:
        raise DimensionError(f"curvature must be one-dimensional, got shape {k.shape}")
    ds = positive("ds", ds)
    v_max = positive("v_max", v_max)
    v_min = positive("v_min", v_min)
    if v_min > v_max:
        raise ParameterRangeError(f"v_min must be <= v_max, got v_min={v_min}, v_max={v_max}")
    a_lat = positive("a_lat_max", a_lat_max)
    a_long = positive("a_long_max", a_long_max)
    with np.errstate(divide="ignore"):
        v = np.where(k > 0.0, np.sqrt(a_lat / np.where(k > 0.0, k, 1.0)), v_max)
    v = np.clip(v, v_min, v_max)
    n = v.shape[0]
    reach = 2.0 * a_long * ds
    for _ in range(2 if closed else 1):
        for i in range(1, n + (1 if closed else 0)):  # forward: limited acceleration
            j = i % n
            v[j] = min(v[j], math.sqrt(v[i - 1] ** 2 + reach))
        for i in range(n - 2, (-2 if closed else -1), -1):  # backward: limited braking
            j = i % n
            v[j] = min(v[j], math.sqrt(v[(i + 1) % n] ** 2 + reach))
    return v


def path_from_curvature(
    kappa: Callable[[np.ndarray], np.ndarray],
    length: float,
    *,
    ds: float = 0.25,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    closed: bool = False,
    v_max: float = 10.0,
    a_lat_max: float = 3.0,
    a_long_max: float = 1.0,
    refine: int = 10,
) -> ReferencePath:
    """Integrate a curvature profile ``kappa(s)`` into a :class:`ReferencePath`.

    ``heading(s) = heading_0 + int_0^s kappa``, ``x(s) = x_0 + int_0^s cos(heading)``,
    ``y(s) = y_0 + int_0^s sin(heading)``, by the trapezoidal rule on a grid ``refine`` times finer
    than ``ds``; speed from :func:`speed_profile`.

    Parameters
    ----------
    kappa : callable
        Vectorised curvature [1/m] of the arc length, ``(M,) -> (M,)``.
    length : float
        Path length [m]; for a closed path it must be a multiple of ``ds`` (the sample at
        ``s = length`` is the start again and is dropped).
    ds : float
        Sample spacing [m].
    start : (x0, y0, heading0)
    closed : bool
    v_max, a_lat_max, a_long_max : float
        Passed to :func:`speed_profile`.
    refine : int
        Integration sub-samples per ``ds``.
    """
    length = positive("length", length)
    ds = positive("ds", ds)
    n = round(length / ds)
    if n < 3 or abs(n * ds - length) > 1e-9 * length:
        raise ParameterRangeError(f"length must be a multiple of ds with >= 3 samples, got {length}/{ds}")
    m = n * int(refine)
    sf = np.linspace(0.0, length, m + 1)
    kf = np.asarray(kappa(sf), dtype=float)
    if kf.shape != sf.shape:
        raise DimensionError(f"kappa(s) must return shape {sf.shape}, got {kf.shape}")
    h = sf[1] - sf[0]
    cum = lambda f: np.concatenate(([0.0], np.cumsum(0.5 * h * (f[1:] + f[:-1]))))  # noqa: E731
    psi = start[2] + cum(kf)
    xs = start[0] + cum(np.cos(psi))
    ys = start[1] + cum(np.sin(psi))
    sel = slice(0, m + 1, int(refine))
    s, x, y, hd, k = sf[sel], xs[sel], ys[sel], psi[sel], kf[sel]
    if closed:
        s, x, y, hd, k = s[:-1], x[:-1], y[:-1], hd[:-1], k[:-1]
    v = speed_profile(k, ds, v_max=v_max, a_lat_max=a_lat_max, a_long_max=a_long_max, closed=closed)
    return ReferencePath(s, x, y, hd, k, v, closed=closed)


def rounded_rectangle(
    straight_x: float = 100.0,
    straight_y: float = 30.0,
    radius: float = 25.0,
    transition: float = 10.0,
    *,
    ds: float = 0.25,
    v_max: float = 10.0,
    a_lat_max: float = 3.0,
    a_long_max: float = 1.0,
) -> ReferencePath:
    """Closed counter-clockwise loop: straights and four 90-degree corners with clothoids.

    Each corner is a clothoid of length ``transition`` (curvature 0 -> 1/radius), an arc of length
    ``pi/2 * radius - transition`` and a clothoid back to 0, so curvature is continuous. The path
    starts in the middle of the lower straight (length ``straight_x``) at the origin, heading +x.
    With the defaults it is about 457 m long; the target speed is 10 m/s on the straights and
    ``sqrt(3 * 25) = 8.66`` m/s in the corners.

    Parameters
    ----------
    straight_x, straight_y : float
        Lengths of the straights along x and y [m] (``>= 0``).
    radius : float
        Corner radius [m].
    transition : float
        Clothoid length [m], ``0 <= transition < pi/2 * radius``.
    ds, v_max, a_lat_max, a_long_max : float
        See :func:`path_from_curvature`.
    """
    a = nonnegative("straight_x", straight_x)
    b = nonnegative("straight_y", straight_y)
    r = positive("radius", radius)
    t = nonnegative("transition", transition)
    arc = 0.5 * math.pi * r - t
    if arc <= 0.0:
        raise ParameterRangeError(f"transition must be < pi/2 * radius = {0.5 * math.pi * r:.4g}, got {t}")
    # segment list: (length, kind) with kind 0 straight, 1 ramp up, 2 arc, 3 ramp down
    segs: list[tuple[float, int]] = [(a / 2.0, 0)]
    for side in (b, a, b):
        segs += [(t, 1), (arc, 2), (t, 3), (side, 0)]
    segs += [(t, 1), (arc, 2), (t, 3), (a / 2.0, 0)]
    total = sum(L for L, _ in segs)
    n = max(3, round(total / ds))
    ds_eff = total / n
    edges = np.cumsum([0.0] + [L for L, _ in segs])
    kinds = np.array([kd for _, kd in segs])

    def kappa(s: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(segs) - 1)
        loc = s - edges[j]
        kd = kinds[j]
        out = np.zeros_like(s)
        if t > 0.0:
            out = np.where(kd == 1, loc / t / r, out)
            out = np.where(kd == 3, (1.0 - loc / t) / r, out)
        return np.where(kd == 2, 1.0 / r, out)

    return path_from_curvature(
        kappa,
        n * ds_eff,
        ds=ds_eff,
        closed=True,
        v_max=v_max,
        a_lat_max=a_lat_max,
        a_long_max=a_long_max,
    )


def figure_eight(
    size: float = 60.0,
    *,
    ds: float = 0.25,
    v_max: float = 10.0,
    a_lat_max: float = 3.0,
    a_long_max: float = 1.0,
) -> ReferencePath:
    """Closed lemniscate of Gerono ``x = A sin t``, ``y = A sin t cos t`` (``A = size``), resampled
    uniformly in arc length. It crosses itself at the origin; query it with ``hint``.

    It starts at the crossing heading up-right (``t = 0``) and is about ``6.1 A`` long.

    Parameters
    ----------
    size : float
        ``A`` [m], half the width of the figure (``> 0``); default 60.
    ds : float
        Requested sample spacing [m]; the spacing used is the nearest that divides the length.
    v_max, a_lat_max, a_long_max : float
        Passed to :func:`speed_profile` [m/s, m/s^2, m/s^2].

    Returns
    -------
    ReferencePath
        A closed path.
    """
    A = positive("size", size)
    ds = positive("ds", ds)
    tt = np.linspace(0.0, 2.0 * math.pi, 200_001)
    sp = np.hypot(A * np.cos(tt), A * np.cos(2.0 * tt))  # |d(x, y)/dt|
    sc = np.concatenate(([0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(tt))))
    total = float(sc[-1])
    n = round(total / ds)
    ds_eff = total / n
    s = np.arange(n) * ds_eff
    t_of_s = np.interp(s, sc, tt)
    x = A * np.sin(t_of_s)
    y = 0.5 * A * np.sin(2.0 * t_of_s)
    xd, yd = A * np.cos(t_of_s), A * np.cos(2.0 * t_of_s)
    xdd, ydd = -A * np.sin(t_of_s), -2.0 * A * np.sin(2.0 * t_of_s)
    heading = np.unwrap(np.arctan2(yd, xd))
    kappa = (xd * ydd - yd * xdd) / np.hypot(xd, yd) ** 3
    v = speed_profile(kappa, ds_eff, v_max=v_max, a_lat_max=a_lat_max, a_long_max=a_long_max)
    return ReferencePath(s, x, y, heading, kappa, v, closed=True)


def default_reference() -> ReferencePath:
    """The default track: :func:`rounded_rectangle` with its defaults (about 457 m per lap)."""
    return rounded_rectangle()
