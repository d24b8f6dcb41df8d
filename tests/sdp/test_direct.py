"""The direct Clarabel re-solve path (``drise_opt.sdp.conic``) and the saddle-point form.

* re-solves through the direct path give the numbers of re-solves through ``cvxpy.Problem.solve``
  (same data and settings, so the same iterates): every result field to 1e-9;
* the parameter map reproduces the conic data cvxpy builds for new parameter values;
* failures on the direct path raise ``SolverFailure`` with the status, or fall back to SCS with
  the *new* data;
* the saddle-point form of the min-max SDP has the value of the epigraph form (4.3) and a gain
  at least as good (exact worst case ``J``), and the gain satisfies ``K C G = G`` exactly.
"""

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from drise_opt import MomentSet, ParameterRangeError, SolverFailure
from drise_opt.sdp import (
    MinimaxProblem,
    kalman_gain,
    lmmse_gain,
    runner,
    worst_case_mse,
)
from drise_opt.sdp.conic import DirectClarabel
from drise_opt.sdp.data import prepare_data
from drise_opt.sdp.minimax_sdp import MinimaxEpigraphSDP

from .util import random_data

SX, SV = MomentSet(0.5, 1.3, 0.4), MomentSet(0.8, 1.1, 0.3)
ARRAYS = ("gain", "posterior_cov", "maxmin_gain", "maxmin_state_cov", "maxmin_noise_cov")
#: the worst-case shifts follow the top singular pair of Phi_x^T Phi_v, which is not unique at a
#: kink of J (a multiple top singular value): compared to 1e-6, as in test_problem.py
SHIFTS = ("worst_state_cov", "worst_noise_cov", "worst_state_shift", "worst_noise_shift")
FLOATS = ("minimax_value", "maxmin_value", "gap", "lifted_maxmin_value", "sdp_value")


def _count_cvxpy_solves(monkeypatch) -> dict:
    calls: dict = {}
    original = runner._attempt

    def counting(problem, solver, opts, warm_start):
        calls[id(problem)] = calls.get(id(problem), 0) + 1
        return original(problem, solver, opts, warm_start)

    monkeypatch.setattr(runner, "_attempt", counting)
    return calls


@pytest.mark.parametrize("maxmin", ["sdp", "closed_form"])
@pytest.mark.parametrize("n,l,p", [(4, 4, 2), (4, 4, 0), (3, 2, 1), (3, 3, 3)])
def test_direct_path_equals_cvxpy_path(n, l, p, maxmin, monkeypatch):
    calls = _count_cvxpy_solves(monkeypatch)
    rng = np.random.default_rng(300 + 10 * n + l + p)
    fast = MinimaxProblem(n, l, p, SX, SV, maxmin=maxmin)
    slow = MinimaxProblem(n, l, p, SX, SV, maxmin=maxmin, direct=False)
    for k in range(5):
        P, C, R, G = random_data(rng, n, l, p)
        if k == 3:  # a singular prior covariance
            B = rng.standard_normal((n, n - 1))
            P = B @ B.T
        a, b = fast.solve(P, C, R, G), slow.solve(P, C, R, G)
        assert a.status == b.status == "optimal"
        assert a.solver == b.solver == "CLARABEL" and a.gain_source == b.gain_source
        for name in ARRAYS:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-9, err_msg=name)
        for name in SHIFTS:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-6, err_msg=name)
        for name in FLOATS:
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9, abs=1e-12), name
    # the direct problem went through cvxpy once per SDP (its first solve), the other always
    for pr in fast.problems:
        assert calls[id(pr)] == 1
    for pr in slow.problems:
        assert calls[id(pr)] == 5
    sdps = [fast._minimax] + ([fast._maxmin] if maxmin == "sdp" else [])
    assert all(s.direct.available for s in sdps)


def test_parameter_map_reproduces_cvxpy_data():
    rng = np.random.default_rng(17)
    prob = MinimaxProblem(4, 3, 1, SX, SV)
    for _ in range(2):
        prob.solve(*random_data(rng, 4, 3, 1))
    data = prepare_data(*random_data(rng, 4, 3, 1))
    for sdp in (prob._minimax, prob._maxmin):
        sdp.set_data(data, SX, SV)
        q, _, A, b = sdp.direct._apply(sdp.values)
        sdp.load_parameters()
        ref, _, _ = sdp.problem.get_problem_data(cp.CLARABEL)
        A_ref = sp.csc_matrix(ref["A"])
        assert A.shape == A_ref.shape
        np.testing.assert_array_equal(A.indptr, A_ref.indptr)
        np.testing.assert_array_equal(A.indices, A_ref.indices)
        np.testing.assert_allclose(A.data, A_ref.data, rtol=0, atol=1e-14)
        np.testing.assert_allclose(b, ref["b"], rtol=0, atol=1e-14)
        np.testing.assert_allclose(q, ref["c"], rtol=0, atol=1e-14)


def test_direct_object_rejects_reduced_parameters():
    """A symmetric Parameter is replaced inside cvxpy: the direct path declines, with a warning."""
    M = cp.Parameter((2, 2), symmetric=True)
    X = cp.Variable((2, 2), symmetric=True)
    prob = cp.Problem(cp.Minimize(cp.trace(M @ X)), [X >> np.eye(2)])
    M.value = np.array([[2.0, 0.5], [0.5, 1.0]])
    prob.solve(solver="CLARABEL")
    direct = DirectClarabel(prob, [X])
    data, _, _ = prob.get_problem_data(cp.CLARABEL)
    if M.id in data["param_prob"].param_id_to_col:  # cvxpy 1.8 keeps a symmetric Parameter
        assert direct.prepare({}) is True
        np.testing.assert_allclose(direct.variables()[0], X.value, rtol=1e-10, atol=1e-12)
        return
    with pytest.warns(RuntimeWarning, match="reduced parameters"):
        assert direct.prepare({}) is False
    assert direct.available is False


def _built(n=3, l=2, sets=(SX, SV), **kw):
    rng = np.random.default_rng(23)
    prob = MinimaxProblem(n, l, 0, *sets, **kw)
    for _ in range(2):  # the second solve sets up the direct path
        prob.solve(*random_data(rng, n, l)[:3])
    assert prob._minimax.direct.available
    return prob, rng


def test_direct_failure_raises_solver_failure_with_the_status():
    prob, rng = _built(fallback=None, maxmin="closed_form")
    prob.solver_opts["max_iter"] = 1
    with pytest.raises(SolverFailure) as info:
        prob.solve(*random_data(rng, 3, 2)[:3])
    assert info.value.status == cp.USER_LIMIT and info.value.solver == "CLARABEL"
    assert "min-max SDP" in str(info.value) and "user_limit" in str(info.value)


def test_direct_failure_falls_back_to_scs_with_the_new_data():
    prob, rng = _built(sets=(MomentSet(), MomentSet()))
    prob.solver_opts["max_iter"] = 1
    P, C, R, _ = random_data(rng, 3, 2)
    res = prob.solve(P, C, R)
    assert res.solver == "SCS" and res.status == "optimal"
    np.testing.assert_allclose(res.gain, kalman_gain(P, C, R), atol=1e-5)
    prob.solver_opts.pop("max_iter")
    again = prob.solve(P, C, R)  # back on the direct path
    assert again.solver == "CLARABEL"
    np.testing.assert_allclose(again.gain, kalman_gain(P, C, R), atol=1e-8)


def test_direct_forced_status_and_crash(monkeypatch):
    prob, rng = _built(fallback=None, maxmin="closed_form")
    data = random_data(rng, 3, 2)[:3]
    monkeypatch.setattr(runner, "_attempt_direct", lambda *a: (cp.INFEASIBLE, "", 0.0))
    with pytest.raises(SolverFailure) as info:
        prob.solve(*data)
    assert info.value.status == cp.INFEASIBLE and info.value.solver == "CLARABEL"
    monkeypatch.undo()

    def boom(self, *a, **k):
        raise cp.error.SolverError("crashed")

    monkeypatch.setattr(DirectClarabel, "solve", boom)
    with pytest.raises(SolverFailure, match="crashed") as info:
        prob.solve(*data)
    assert info.value.status == runner.SOLVER_ERROR


def test_bad_setting_is_a_parameter_range_error_on_both_paths():
    # checked when the problem is built ...
    with pytest.raises(ParameterRangeError, match=r"solver_opts\['no_such_setting'\] is not a Clarabel"):
        MinimaxProblem(2, 2, solver_opts={"no_such_setting": 1})
    # ... and, if the options are changed afterwards, when the direct path hands them to Clarabel
    prob, rng = _built(maxmin="closed_form")
    prob.solver_opts["no_such_setting"] = 1
    with pytest.raises(ParameterRangeError, match="solver_opts: CLARABEL rejected a setting") as ei:
        prob.solve(*random_data(rng, 3, 2)[:3])
    assert "no_such_setting" in str(ei.value)


def _epigraph_best_J(P, C, R, G, sx, sv):
    """Value and best exact J of the epigraph form (4.3), with its two gain candidates."""
    n, l = P.shape[0], R.shape[0]
    p = 0 if G is None else G.shape[1]
    data = prepare_data(P, C, R, G, balance=False)
    epi = MinimaxEpigraphSDP(n, l, p)
    assert epi.problem.is_dpp()
    epi.set_data(data, sx, sv)
    epi.problem.solve(solver="CLARABEL", warm_start=False, **epi.SOLVER_OPTS["CLARABEL"])
    assert epi.problem.status == "optimal"
    sol = epi.extract()
    Jx = np.hstack([data.L_P, np.zeros((n, l))])
    Jy = np.hstack([data.CL, data.L_R])
    T = sol.saddle_moment
    Gb, F = (None, None) if G is None else (data.G, data.F)
    K_dual, _ = lmmse_gain(Jx @ T @ Jx.T, Jx @ T @ Jy.T, Jy @ T @ Jy.T, Gb, F)
    J = min(worst_case_mse(K, P, C, R, sx, sv) for K in (sol.gain, K_dual))
    return sol.value * data.scale, J


@pytest.mark.parametrize("n,l,p", [(4, 4, 2), (3, 2, 0), (4, 3, 1)])
@pytest.mark.parametrize(
    "sx,sv",
    [
        (SX, SV),
        (MomentSet(0.2, 1.2, 5.0), MomentSet(0.9, 1.5, 4.0)),
        (MomentSet(1.0, 1.0, 1.0), MomentSet(1.0, 1.0, 1.0)),
        (MomentSet(0.5, 1.3, 0.0), SV),
    ],
    ids=["shifts", "theta3>theta2", "mean-only", "one-shift"],
)
def test_saddle_form_matches_the_epigraph_form(n, l, p, sx, sv):
    rng = np.random.default_rng(50 + n + l + p)
    prob = MinimaxProblem(n, l, p, sx, sv, maxmin="closed_form")
    for _ in range(3):
        P, C, R, G = random_data(rng, n, l, p)
        res = prob.solve(P, C, R, G)
        value, J_epi = _epigraph_best_J(P, C, R, G, sx, sv)
        assert res.sdp_value == pytest.approx(value, rel=1e-7)
        # the gain is as good as the best the epigraph form offers (exact J), to the SDPs'
        # tolerance 1e-9 (the saddle form solves the balanced data, the epigraph form the
        # caller's: the two interior-point paths differ, and with both means shifting J(K) is
        # flat to ~1e-9 around the optimum)
        assert res.minimax_value <= J_epi * (1 + 2e-9)
        if p:
            np.testing.assert_allclose(res.gain @ C @ G, G, atol=1e-12)
