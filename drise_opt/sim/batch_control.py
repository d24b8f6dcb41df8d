"""Pure pursuit + PI and the reference-path queries, vectorised over a batch of vehicles.

The same operations, in the same order, as :meth:`ReferencePath.point_at`,
:meth:`ReferencePath.project` and :func:`~drise_opt.sim.controllers.pure_pursuit_pi`, on arrays of
shape (L,) instead of floats (tested against them); the only memory, the path index and the two
integrators, is a :class:`BatchControllerState` of arrays. An index of ``-1`` means "no hint yet"
(a global search), as ``None`` in the scalar functions.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..angles import wrap_angle
from ..errors import DimensionError
from .controllers import PurePursuitPI
from .reference import ReferencePath

__all__ = ["BatchControllerState", "BatchProjection", "point_at_batch", "project_batch", "pure_pursuit_pi_batch"]


class BatchProjection(NamedTuple):
    """Per-vehicle :class:`~drise_opt.sim.reference.Projection` fields, arrays of shape (L,)."""

    index: np.ndarray  # type: ignore[assignment]  # a field named like tuple.index (public API)
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    cross_track: np.ndarray


class BatchControllerState(NamedTuple):
    """Memory of the batched controller: path index (-1: none yet), speed and lateral integrals, (L,)."""

    index: np.ndarray  # type: ignore[assignment]  # a field named like tuple.index (public API)
    integral: np.ndarray
    lateral_integral: np.ndarray

    @classmethod
    def initial(cls, L: int) -> BatchControllerState:
        """The state before the first call for ``L`` vehicles."""
        return cls(np.full(L, -1, dtype=int), np.zeros(L), np.zeros(L))

    def take(self, idx: np.ndarray) -> BatchControllerState:
        """The states of the vehicles ``idx``."""
        return BatchControllerState(self.index[idx], self.integral[idx], self.lateral_integral[idx])

    def put(self, idx: np.ndarray, new: BatchControllerState) -> BatchControllerState:
        """A copy with the vehicles ``idx`` replaced by ``new``."""
        out = BatchControllerState(self.index.copy(), self.integral.copy(), self.lateral_integral.copy())
        for a, b in zip(out, new, strict=True):
            a[idx] = b
        return out


def point_at_batch(ref: ReferencePath, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(s, x, y, heading, curvature, speed)`` at arc lengths ``s`` (L,), as ``ref.point_at``."""
    s = np.asarray(s, dtype=float)
    s = np.mod(s, ref.length) if ref.closed else np.clip(s, 0.0, ref.length)
    i = np.minimum(np.floor_divide(s, ref.ds).astype(int), ref.n - 1)
    if not ref.closed:
        i = np.where(i == ref.n - 1, ref.n - 2, i)
    j = (i + 1) % ref.n
    t = (s - ref.s[i]) / ref.ds
    dh = ref.heading[j] - ref.heading[i]
    if ref.closed:
        seam = j == 0
        dh = np.where(seam, np.mod(dh + math.pi, 2.0 * math.pi) - math.pi, dh)

    def lerp(a: np.ndarray) -> np.ndarray:
        return a[i] + t * (a[j] - a[i])

    return s, lerp(ref.x), lerp(ref.y), ref.heading[i] + t * dh, lerp(ref.curvature), lerp(ref.speed)


_PAD: dict[int, tuple[ReferencePath, int, np.ndarray, np.ndarray, float]] = {}

#: Samples per block of the coarse stage of the windowed search (:func:`_window_argmin`).
COARSE_BLOCK = 8


def _padded(ref: ReferencePath, pad: int) -> tuple[np.ndarray, np.ndarray, float]:
    """The path's ``x`` and ``y`` with the first ``pad`` samples repeated at the end, and the longest
    chord between consecutive samples (closing one included), cached per path."""
    hit = _PAD.get(id(ref))
    if hit is None or hit[0] is not ref or hit[1] < pad:
        if len(_PAD) >= 8:
            _PAD.clear()
        xp, yp = np.concatenate([ref.x, ref.x[:pad]]), np.concatenate([ref.y, ref.y[:pad]])
        chord = float(np.max(np.hypot(np.diff(np.append(ref.x, ref.x[0])), np.diff(np.append(ref.y, ref.y[0])))))
        hit = _PAD[id(ref)] = (ref, pad, xp, yp, chord)
    return hit[2], hit[3], hit[4]


def _full_window(
    xp: np.ndarray, yp: np.ndarray, px: np.ndarray, py: np.ndarray, start: np.ndarray, width: int
) -> tuple[np.ndarray, np.ndarray]:
    """Squared distances (L, width) from ``(px, py)`` to the samples ``start .. start + width - 1`` of
    the padded path, computed as the scalar search does, and their first argmin."""
    dx = np.lib.stride_tricks.sliding_window_view(xp, width)[start]
    dy = np.lib.stride_tricks.sliding_window_view(yp, width)[start]
    dx -= px[:, None]
    dy -= py[:, None]
    dx *= dx
    dy *= dy
    dx += dy  # (x - px)^2 + (y - py)^2, as the scalar search
    return dx, np.argmin(dx, axis=1)


#: Half-width (samples) of the local stage of the windowed search, around the hint (:func:`_window_argmin`).
LOCAL_REACH = 10
_CLEAR: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _clearance(xp: np.ndarray, yp: np.ndarray, n: int, width: int, lo: int, hi: int) -> np.ndarray:
    """``T[s, o]``: distance from window sample ``lo + o`` to the nearest sample of the window outside
    ``lo..hi``, for the window starting at every path index ``s`` (n, hi - lo + 1); cached."""
    key = (id(xp), n, width, lo, hi)
    hit = _CLEAR.get(key)
    if hit is not None and hit[0] is xp:
        return hit[1]
    if len(_CLEAR) >= 8:
        _CLEAR.clear()
    far = np.r_[0:lo, hi + 1 : width]
    Wx = np.lib.stride_tricks.sliding_window_view(xp, width)[:n]
    Wy = np.lib.stride_tricks.sliding_window_view(yp, width)[:n]
    T = np.empty((n, hi - lo + 1))
    for c in range(0, n, 128):
        sl = slice(c, c + 128)
        dx = Wx[sl, lo : hi + 1, None] - Wx[sl, None, far]
        dy = Wy[sl, lo : hi + 1, None] - Wy[sl, None, far]
        T[sl] = np.min(np.sqrt(dx * dx + dy * dy), axis=2) if far.size else np.inf
    _CLEAR[key] = (xp, T)
    return T


def _ties(d2: np.ndarray, jj: np.ndarray, rows: np.ndarray, offset: np.ndarray | int, ties: dict) -> None:
    """Record, for the rows whose minimum of ``d2`` is attained more than once, every such offset."""
    mins = d2[np.arange(d2.shape[0]), jj]
    off = np.broadcast_to(np.asarray(offset), (d2.shape[0],))
    for t in np.flatnonzero((d2 == mins[:, None]).sum(axis=1) > 1):
        ties[int(rows[t])] = off[t] + np.flatnonzero(d2[t] == mins[t])


def _window_argmin(
    xp: np.ndarray,
    yp: np.ndarray,
    chord: float,
    px: np.ndarray,
    py: np.ndarray,
    start: np.ndarray,
    width: int,
    *,
    block: int = COARSE_BLOCK,
    centre: int | None = None,
    n: int | None = None,
    reach: int = LOCAL_REACH,
) -> tuple[np.ndarray, dict]:
    """Offset (in the window) of the first nearest sample of each window; exact, in up to three stages.

    1. Local (with ``centre``, the hint's offset in the window, and ``n``, the path's sample count):
       the samples within ``reach`` of the hint. If the nearest of them, at distance ``e``, is
       farther than ``2 e`` from every other window sample (a precomputed clearance), every other
       sample is farther than ``e`` from the position (triangle inequality), so the local minimum is
       the window's -- and so is every tie.
    2. Coarse: for the other windows, the distance ``d_J`` to one sample per block of ``block``
       samples. A sample ``h`` steps from it is at most ``h * chord`` away, so no sample of block
       ``J`` is nearer than ``d_J - h_J chord``; blocks whose bound exceeds the best coarse distance
       cannot hold the nearest sample or a tie and are skipped, and the remaining contiguous range is
       searched (windows with a wide range search the full window).

    Every comparison has a relative margin of 1e-9 (far above rounding), and every searched sample
    uses the full search's arithmetic, so the result (first minimum in window order) and every tie
    are those of the full window (tested).

    Returns the offsets (L,) and ``{window: offsets of every sample tying with its minimum}`` for the
    windows whose minimum is attained more than once, as the full search sees them.
    """
    L = px.size
    j = np.empty(L, dtype=int)
    ties: dict = {}
    rest = np.arange(L)
    if centre is not None and n is not None and width > 2 * reach + 1:
        lo, hi = max(centre - reach, 0), min(centre + reach, width - 1)
        T = _clearance(xp, yp, n, width, lo, hi)
        d2, jj = _full_window(xp, yp, px, py, start + lo, hi - lo + 1)
        e = np.sqrt(d2[np.arange(L), jj])
        ok = T[start, jj] > 2.0 * e * (1.0 + 1e-9) + 1e-12
        j[ok] = lo + jj[ok]
        good = np.flatnonzero(ok)
        _ties(d2[good], jj[good], good, lo, ties)
        rest = np.flatnonzero(~ok)
        if rest.size == 0:
            return j, ties
    px, py, start = px[rest], py[rest], start[rest]
    nJ = -(-width // block)
    first = np.arange(nJ) * block
    last = np.minimum(first + block, width) - 1
    mid = (first + last) // 2
    bound = np.maximum(mid - first, last - mid) * chord * (1.0 + 1e-12)
    cx = xp[start[:, None] + mid[None, :]] - px[:, None]
    cy = yp[start[:, None] + mid[None, :]] - py[:, None]
    dc = np.sqrt(cx * cx + cy * cy)
    best = np.min(dc, axis=1)
    cand = dc - bound[None, :] <= best[:, None] * (1.0 + 1e-9) + 1e-9
    b_lo = np.argmax(cand, axis=1)
    b_hi = nJ - 1 - np.argmax(cand[:, ::-1], axis=1)
    f_lo = first[b_lo]
    span = last[b_hi] + 1 - f_lo
    fine = span <= 4 * block
    if fine.any():
        f = np.flatnonzero(fine)
        Wf = int(span[f].max())
        f0 = np.minimum(f_lo[f], width - Wf)  # a window of Wf samples covering the range, inside the window
        d2, jj = _full_window(xp, yp, px[f], py[f], start[f] + f0, Wf)
        j[rest[f]] = f0 + jj
        _ties(d2, jj, rest[f], f0, ties)
    if not fine.all():
        w = np.flatnonzero(~fine)
        d2, jj = _full_window(xp, yp, px[w], py[w], start[w], width)
        j[rest[w]] = jj
        _ties(d2, jj, rest[w], 0, ties)
    return j, ties


def project_batch(
    ref: ReferencePath, p: np.ndarray, hint: np.ndarray, *, back: float = 10.0, ahead: float = 30.0
) -> BatchProjection:
    """Closest path points to positions ``p`` (L, 2), as ``ref.project`` per row.

    ``hint`` (L,) is each vehicle's previous index, ``-1`` for a search of the whole path.
    """
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise DimensionError(f"p must have shape (L, 2), got {p.shape}")
    hint = np.asarray(hint, dtype=int)
    L, n = p.shape[0], ref.n
    px, py = p[:, 0], p[:, 1]
    i = np.empty(L, dtype=int)
    glob = hint < 0
    if glob.any():
        g = np.flatnonzero(glob)
        pts, inv = np.unique(p[g], axis=0, return_inverse=True)  # loops often start at one point
        d2 = (ref.x[None, :] - pts[:, :1]) ** 2 + (ref.y[None, :] - pts[:, 1:]) ** 2
        i[g] = np.argmin(d2, axis=1)[np.reshape(inv, -1)]
    if (~glob).any():
        w = np.flatnonzero(~glob)
        nb, na = math.ceil(back / ref.ds), math.ceil(ahead / ref.ds)
        width = nb + na + 1
        if ref.closed and width <= n:
            # the window is a contiguous run of the path repeated once: a coarse-then-fine search
            start = np.mod(hint[w] - nb, n)
            xp, yp, chord = _padded(ref, width)
            j, ties = _window_argmin(xp, yp, chord, px[w], py[w], start, width, centre=nb, n=n)
            i[w] = np.mod(start + j, n)
            # the scalar search runs over the sorted np.unique(...): on a tie the smallest index wins,
            # which differs from the window's order only where it wraps past the seam
            for t, offs in ties.items():
                if start[t] + width > n:
                    i[w[t]] = int(np.mod(start[t] + offs, n).min())
        else:
            offs = np.arange(-nb, na + 1)
            idx = hint[w, None] + offs[None, :]
            idx = np.mod(idx, n) if ref.closed else np.clip(idx, 0, n - 1)
            idx = np.sort(idx, axis=1)  # as np.unique(...) (duplicates tie harmlessly)
            d2 = (ref.x[idx] - px[w, None]) ** 2 + (ref.y[idx] - py[w, None]) ** 2
            i[w] = idx[np.arange(w.size), np.argmin(d2, axis=1)]
    best_d2 = np.full(L, np.inf)
    best_a = np.zeros(L, dtype=int)
    best_t = np.zeros(L)
    for a in (i - 1, i):
        if ref.closed:
            a, b = np.mod(a, n), np.mod(a + 1, n)
            valid = np.ones(L, dtype=bool)
        else:
            valid = (a >= 0) & (a + 1 <= n - 1)
            a = np.clip(a, 0, n - 2)
            b = a + 1
        ex, ey = ref.x[b] - ref.x[a], ref.y[b] - ref.y[a]
        seg2 = ex * ex + ey * ey
        t = ((px - ref.x[a]) * ex + (py - ref.y[a]) * ey) / seg2
        t = np.minimum(np.maximum(t, 0.0), 1.0)
        fx, fy = ref.x[a] + t * ex, ref.y[a] + t * ey
        dist2 = (px - fx) ** 2 + (py - fy) ** 2
        better = valid & (dist2 < best_d2)
        best_d2 = np.where(better, dist2, best_d2)
        best_a = np.where(better, a, best_a)
        best_t = np.where(better, t, best_t)
    s, x, y, heading, curv, speed = point_at_batch(ref, ref.s[best_a] + best_t * ref.ds)
    cte = np.cos(heading) * (py - y) - np.sin(heading) * (px - x)
    return BatchProjection(i, s, x, y, heading, curv, speed, cte)


def pure_pursuit_pi_batch(
    x_hat: np.ndarray, ref: ReferencePath, state: BatchControllerState, params: PurePursuitPI
) -> tuple[np.ndarray, BatchControllerState]:
    """The control law of :class:`~drise_opt.sim.controllers.PurePursuitPI` for L vehicles.

    Parameters
    ----------
    x_hat : ndarray, shape (L, 4)
        Estimated ``[p_x, p_y, psi, v]`` (finite).
    ref : ReferencePath
    state : BatchControllerState
    params : PurePursuitPI

    Returns
    -------
    u : ndarray, shape (L, 2)
        ``[beta, a]``.
    state : BatchControllerState
    """
    x_hat = np.asarray(x_hat, dtype=float)
    if x_hat.ndim != 2 or x_hat.shape[1] != 4:
        raise DimensionError(f"x_hat must have shape (L, 4), got {x_hat.shape}")
    c = params
    px, py, psi, v = x_hat.T
    proj = project_batch(ref, x_hat[:, :2], state.index, back=c.search_back, ahead=c.search_ahead)
    wheelbase = c.l_f + c.l_r
    rx, ry = px - c.l_r * np.cos(psi), py - c.l_r * np.sin(psi)
    _, tx, ty, _, _, _ = point_at_batch(ref, proj.s + np.maximum(c.lookahead_min, c.lookahead_time * np.abs(v)))
    dx, dy = tx - rx, ty - ry
    alpha = wrap_angle(np.arctan2(dy, dx) - psi)
    ld = np.maximum(np.hypot(dx, dy), 1e-9)
    delta = np.arctan2(2.0 * wheelbase * np.sin(alpha), ld)
    delta = np.minimum(np.maximum(delta, -c.delta_max), c.delta_max)
    beta = np.arctan(c.l_r / wheelbase * np.tan(delta))
    lat = state.lateral_integral
    if c.ki_lateral > 0.0:
        lat = lat + proj.cross_track * c.dt
        lim = c.beta_i_max / c.ki_lateral
        lat = np.minimum(np.maximum(lat, -lim), lim)
        beta = beta - c.ki_lateral * lat
        beta = np.minimum(np.maximum(beta, -c.beta_max), c.beta_max)
    e = proj.speed - v
    integral = state.integral + e * c.dt
    a_raw = c.kp * e + c.ki * integral
    a = np.minimum(np.maximum(a_raw, c.a_min), c.a_max)
    frozen = ((a_raw > c.a_max) & (e > 0.0)) | ((a_raw < c.a_min) & (e < 0.0))
    integral = np.where(frozen, state.integral, integral)
    return np.column_stack([beta, a]), BatchControllerState(proj.index, integral, np.asarray(lat, dtype=float))
