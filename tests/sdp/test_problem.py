"""The reusable problem object: DPP, re-solve vs fresh solve, warm start, overrides, results."""

import dataclasses

import numpy as np
import pytest

from drise_opt import MomentSet
from drise_opt.sdp import MinimaxProblem, MinimaxResult, solve_minimax

from .util import random_data

SX, SV = MomentSet(0.5, 1.3, 0.4), MomentSet(0.8, 1.1, 0.3)


@pytest.mark.parametrize("p", [0, 2])
@pytest.mark.parametrize("maxmin", ["sdp", "closed_form"])
def test_every_built_problem_is_dpp(p, maxmin):
    prob = MinimaxProblem(4, 4, p, SX, SV, maxmin=maxmin)
    assert len(prob.problems) == (2 if maxmin == "sdp" else 1)
    assert prob.is_dpp()
    for pr in prob.problems:
        assert pr.is_dpp() and pr.is_dcp()
        assert pr.parameters()  # the data really are Parameters


def _assert_same(a: MinimaxResult, b: MinimaxResult, atol: float):
    np.testing.assert_allclose(a.gain, b.gain, atol=atol)
    for name in ("minimax_value", "maxmin_value", "lifted_maxmin_value"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=atol, abs=atol)
    np.testing.assert_allclose(a.worst_state_shift, b.worst_state_shift, atol=1e3 * atol)


@pytest.mark.parametrize("p", [0, 2])
def test_resolve_equals_fresh_solve_on_a_sequence(p):
    rng = np.random.default_rng(40 + p)
    prob = MinimaxProblem(4, 4, p, SX, SV)
    for _ in range(6):
        P, C, R, G = random_data(rng, 4, 4, p)
        re = prob.solve(P, C, R, G)
        fresh = solve_minimax(P, C, R, G=G, state_set=SX, noise_set=SV)
        assert re.status == fresh.status == "optimal"
        assert re.solver == fresh.solver == "CLARABEL"
        _assert_same(re, fresh, atol=1e-9)


@pytest.mark.parametrize(
    "sets,gain_tol",
    [((MomentSet(0.5, 1.3, 0.0), MomentSet(0.8, 1.1, 0.0)), 1e-8), ((SX, SV), 5e-5)],
    ids=["no-shift", "shifts"],
)
def test_warm_start_resolves_agree_with_fresh_solves(sets, gain_tol):
    """cvxpy's Clarabel 'warm start' re-uses the solver object (``update``) for both SDPs here.

    The iterates then differ from a fresh solve: values agree to ~1e-10, but with both means
    shifting the gain is only determined to ~sqrt(value accuracy) and differs by up to ~1e-5.
    """
    sx, sv = sets
    rng = np.random.default_rng(7)
    warm = MinimaxProblem(4, 4, 2, sx, sv, warm_start=True, fallback=None)
    cold = MinimaxProblem(4, 4, 2, sx, sv, fallback=None)
    for _ in range(6):
        P, C, R, G = random_data(rng, 4, 4, 2)
        a, b = warm.solve(P, C, R, G), cold.solve(P, C, R, G)
        assert a.status == b.status == "optimal"
        np.testing.assert_allclose(a.gain, b.gain, atol=gain_tol)
        assert a.minimax_value == pytest.approx(b.minimax_value, rel=1e-8)
        assert a.maxmin_value == pytest.approx(b.maxmin_value, rel=1e-6)


def test_set_override_equals_building_with_the_sets():
    rng = np.random.default_rng(8)
    P, C, R, G = random_data(rng, 3, 2, 1)
    prob = MinimaxProblem(3, 2, 1)  # nominal sets by default
    a = prob.solve(P, C, R, G, state_set=SX, noise_set=SV)
    b = MinimaxProblem(3, 2, 1, SX, SV).solve(P, C, R, G)
    _assert_same(a, b, atol=1e-9)
    c = prob.solve(P, C, R, G)  # the defaults are untouched
    assert c.gap == pytest.approx(0.0, abs=1e-6)


def test_closed_form_maxmin_mode_matches_sdp():
    rng = np.random.default_rng(9)
    P, C, R, G = random_data(rng, 4, 4, 2)
    a = MinimaxProblem(4, 4, 2, SX, SV, maxmin="closed_form").solve(P, C, R, G)
    b = MinimaxProblem(4, 4, 2, SX, SV, maxmin="sdp").solve(P, C, R, G)
    assert a.maxmin_value == pytest.approx(b.maxmin_value, rel=1e-6)
    np.testing.assert_allclose(a.gain, b.gain, atol=1e-12)


@pytest.mark.parametrize("c", [1e-4, 1e4])
def test_scale_invariance(c):
    rng = np.random.default_rng(10)
    P, C, R, G = random_data(rng, 4, 3, 1)
    a = solve_minimax(P, C, R, G=G, state_set=SX, noise_set=SV)
    b = solve_minimax(c * P, C, c * R, G=G, state_set=SX, noise_set=SV)
    np.testing.assert_allclose(b.gain, a.gain, atol=1e-7)
    assert b.minimax_value == pytest.approx(c * a.minimax_value, rel=1e-7)
    assert b.maxmin_value == pytest.approx(c * a.maxmin_value, rel=1e-6)
    np.testing.assert_allclose(b.worst_state_shift, np.sqrt(c) * a.worst_state_shift, rtol=1e-5)


def test_result_is_immutable_and_exports():
    rng = np.random.default_rng(11)
    P, C, R, _ = random_data(rng, 2, 2)
    res = solve_minimax(P, C, R, state_set=SX, noise_set=SV)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.gain = np.zeros((2, 2))
    with pytest.raises(ValueError):
        res.gain[0, 0] = 1.0
    d = res.to_dict()
    assert set(d) >= {
        "gain",
        "minimax_value",
        "maxmin_value",
        "gap",
        "worst_state_cov",
        "worst_noise_cov",
        "worst_state_shift",
        "worst_noise_shift",
        "posterior_cov",
        "status",
        "solve_time",
    }
    assert d["gain"].shape == (2, 2) and d["worst_noise_shift"].shape == (2,)
    assert res.solve_time > 0 and isinstance(res.status, str)
