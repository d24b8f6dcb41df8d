"""The batched path projection (coarse-then-fine window search) equals the scalar projection exactly."""

from __future__ import annotations

import numpy as np
import pytest

from drise_opt.sim.batch_control import COARSE_BLOCK, _padded, _window_argmin, project_batch
from drise_opt.sim.reference import figure_eight, rounded_rectangle


def _brute(xp, yp, px, py, start, width):
    """First argmin of the full window and all offsets that tie with it (the full search's numbers)."""
    out, ties = [], []
    for j in range(px.size):
        d2 = (xp[start[j] : start[j] + width] - px[j]) ** 2 + (yp[start[j] : start[j] + width] - py[j]) ** 2
        out.append(int(np.argmin(d2)))
        t = np.flatnonzero(d2 == d2.min())
        ties.append(t if t.size > 1 else None)
    return np.array(out), ties


def _as_list(ties: dict, L: int) -> list:
    return [ties.get(r) for r in range(L)]


def _queries(ref, rng, L):
    """Positions near and far from the path (up to 25 m off), on samples, at corner centres (every
    corner sample ties), with hints near, behind and ahead of the nearest sample, across the seam."""
    i = rng.integers(0, ref.n, L)
    normal = np.column_stack([-np.sin(ref.heading[i]), np.cos(ref.heading[i])])
    off = rng.choice([0.0, 0.01, 0.3, 1.0, 3.0, 8.0, 25.0], size=L)[:, None] * rng.choice([-1, 1], size=(L, 1))
    P = np.column_stack([ref.x[i], ref.y[i]]) + off * normal
    k = np.abs(ref.curvature[i]) > 1e-9
    centre = np.column_stack([ref.x[i], ref.y[i]]) + normal / np.where(k, ref.curvature[i], 1.0)[:, None]
    use_c = k & (rng.random(L) < 0.15)
    P[use_c] = centre[use_c]
    hint = np.mod(i + rng.integers(-60, 60, L), ref.n)
    hint[: L // 10] = np.mod(rng.integers(-50, 50, L // 10), ref.n)  # windows across the seam
    return P, hint


@pytest.mark.parametrize("ref_fn", [rounded_rectangle, lambda: figure_eight(40.0)])
@pytest.mark.parametrize("block", [COARSE_BLOCK, 3, 16])
@pytest.mark.parametrize("local", [True, False])
def test_window_argmin_equals_the_full_window(ref_fn, block, local):
    ref = ref_fn()
    rng = np.random.default_rng(block)
    P, hint = _queries(ref, rng, 3000)
    width = 161
    xp, yp, chord = _padded(ref, width)
    start = np.mod(hint - 40, ref.n)
    kw = dict(centre=40, n=ref.n) if local else {}
    j, ties = _window_argmin(xp, yp, chord, P[:, 0].copy(), P[:, 1].copy(), start, width, block=block, **kw)
    jb, tb = _brute(xp, yp, P[:, 0], P[:, 1], start, width)
    np.testing.assert_array_equal(j, jb)
    for a, b in zip(_as_list(ties, len(tb)), tb, strict=True):
        assert (a is None and b is None) or np.array_equal(a, b)


@pytest.mark.parametrize("block", [COARSE_BLOCK, 5])
@pytest.mark.parametrize("centre", [None, 0, 30, 96])
def test_window_argmin_exact_ties(block, centre):
    """Integer geometry, so that distances tie exactly: a path folding back on itself (x = 0, 1, ..,
    20, 19, .., 0, ...), queries at half-integers and straight above samples."""
    rng = np.random.default_rng(block)
    x = np.concatenate([np.arange(21.0), np.arange(19.0, 0.0, -1.0)] * 6)
    y = np.where(np.arange(x.size) % 7 == 0, 1.0, 0.0)
    width = 97
    xp, yp = np.concatenate([x, x[:width]]), np.concatenate([y, y[:width]])
    chord = float(np.max(np.hypot(np.diff(xp), np.diff(yp))))
    L = 2000
    px = rng.integers(-2, 23, L) + rng.choice([0.0, 0.5], L)
    py = rng.choice([0.0, 0.5, 2.0, 9.0], L)
    start = rng.integers(0, x.size, L)
    j, ties = _window_argmin(xp, yp, chord, px, py, start, width, block=block, centre=centre, n=x.size, reach=4)
    jb, tb = _brute(xp, yp, px, py, start, width)
    np.testing.assert_array_equal(j, jb)
    assert sum(t is not None for t in tb) > L // 2
    for a, b in zip(_as_list(ties, len(tb)), tb, strict=True):
        assert (a is None and b is None) or np.array_equal(a, b)


@pytest.mark.parametrize("ref_fn", [rounded_rectangle, lambda: figure_eight(40.0)])
def test_project_batch_equals_the_scalar_projection(ref_fn):
    ref = ref_fn()
    rng = np.random.default_rng(7)
    P, hint = _queries(ref, rng, 1500)
    hint[:20] = -1  # global searches
    pr = project_batch(ref, P, hint)
    for r in range(P.shape[0]):
        q = ref.project(P[r], hint=None if hint[r] < 0 else int(hint[r]))
        got = tuple(float(getattr(pr, f)[r]) for f in pr._fields)
        assert int(pr.index[r]) == q.index, r
        np.testing.assert_array_equal(got[1:], tuple(q)[1:], err_msg=f"row {r}")
