"""How each whitening behaves under a change of measurement units (the README's numerical policy)."""

import numpy as np
import pytest

from drise_opt import DRE, DRISE, Contamination, LTVSystem, MomentSet
from tests.helpers import random_system


def _runs(whitening, T, cls=DRE, backend="numpy", **kw):
    rng = np.random.default_rng(4)
    mats = random_system(rng, 3, 3, 1 if cls is DRISE else 0)
    Y = 3.0 * rng.standard_normal((80, 3))  # large innovations: psi clips
    a = cls(
        LTVSystem(**mats),
        np.zeros(3),
        np.eye(3),
        MomentSet(theta2=1.2),
        contamination=Contamination(0.1),
        whitening=whitening,
        **kw,
    ).run(Y, backend=backend)
    scaled = dict(mats, C=T @ mats["C"], R=T @ mats["R"] @ T)
    b = cls(
        LTVSystem(**scaled),
        np.zeros(3),
        np.eye(3),
        MomentSet(theta2=1.2),
        contamination=Contamination(0.1),
        whitening=whitening,
        **kw,
    ).run(Y @ T.T, backend=backend)
    assert a.n_clipped.sum() > 10
    return np.abs(a.x - b.x).max() / np.abs(a.x).max()


def test_cholesky_whitening_is_unit_free_per_component():
    T = np.diag([0.01, 1.0, 100.0])  # cm, m, hm: a positive diagonal change of units
    assert _runs("cholesky", T) < 1e-9


def test_rank_decision_is_unit_free_for_widely_spread_units():
    """Components 1e7 apart (variances 1e14): the rank of S_k is decided in the units of its
    ingredients, so no genuine eigenvalue is cut (it was, with the trace as the scale)."""
    assert _runs("cholesky", np.diag([1e-3, 1.0, 1e4])) < 1e-9


@pytest.mark.parametrize("cls", [DRE, DRISE])
def test_both_backends_decide_the_rank_alike_for_widely_spread_units(cls):
    """The compiled (SX) step makes the same unit-free rank decision and Cholesky whitening: its
    estimate in spread units equals its own in plain units and the numpy path's."""
    T = np.diag([1e-3, 1.0, 1e4])
    assert _runs("cholesky", T, cls=cls, backend="compiled") < 1e-9
    rng = np.random.default_rng(4)
    mats = random_system(rng, 3, 3, 1 if cls is DRISE else 0)
    Y = 3.0 * rng.standard_normal((80, 3))
    scaled = dict(mats, C=T @ mats["C"], R=T @ mats["R"] @ T)
    est = cls(
        LTVSystem(**scaled),
        np.zeros(3),
        np.eye(3),
        MomentSet(theta2=1.2),
        contamination=Contamination(0.1),
        whitening="cholesky",
    )
    a, b = est.run(Y @ T.T, backend="numpy"), est.run(Y @ T.T, backend="compiled")
    assert np.abs(a.x - b.x).max() < 1e-10 * np.abs(a.x).max()
    np.testing.assert_array_equal(a.S_rank, b.S_rank)
    assert (a.S_rank == 3).all()


@pytest.mark.parametrize("whitening", ["symmetric", "range"])
def test_symmetric_and_range_whitening_are_unit_free_for_a_scalar_change_only(whitening):
    assert _runs(whitening, 1e3 * np.eye(3)) < 1e-9
    assert _runs(whitening, np.diag([1e-3, 1.0, 1e4])) > 1e-3  # per-component units change the estimate
