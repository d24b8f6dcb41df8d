"""Wasserstein-DRISE and KL-DRISE (``DRISE(..., state_set=WassersteinSet | KLSet)``, issue 10).

The Wasserstein update is checked per step against an SDP written here from the definitions (the
joint covariance of ``(e*, s)`` built from the linear map of ``(e^-, v)``, its range coordinates by
an eigendecomposition, and the Gelbrich-ball max-MMSE problem in the square-root form); both
variants by their reductions (radius / tolerance 0: ISE; no ``G``: the Wasserstein / KL Kalman
filters), batched against looped, and with missing rows.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import pytest
from scipy.linalg import sqrtm

from drise_opt import ISE, LTVSystem, MomentSet
from drise_opt.ambiguity import KLSet, WassersteinSet
from drise_opt.errors import ParameterRangeError
from drise_opt.filters import DRISE, KLRobustKalmanFilter, WassersteinKalmanFilter

N_STEPS = 8


def _system(seed: int, G: bool = True, n: int = 3, l: int = 3, p: int = 1):
    rng = np.random.default_rng(seed)
    A = 0.95 * np.linalg.qr(rng.standard_normal((n, n)))[0]
    C = rng.standard_normal((l, n))
    kw = dict(G=rng.standard_normal((n, p))) if G else {}
    R = np.diag(rng.uniform(0.2, 0.6, l))
    sys = LTVSystem(A=A, C=C, Q=0.1 * np.eye(n), R=R, **kw)
    return sys, rng.standard_normal((N_STEPS, l)), dict(A=A, C=C, R=R, **kw)


def _max_rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


# ------------------------------------------------------------------------------------------------
# an independent reference: the Gelbrich-ball least-favourable update of (e*, s), from the definitions
def _reference_step(x_pred, P_pred, y, C, R, G, rho):
    n, l = P_pred.shape[0], R.shape[0]
    F = C @ G
    Rt = np.linalg.inv(C @ P_pred @ C.T + R)
    M = np.linalg.solve(F.T @ Rt @ F, F.T @ Rt)
    x_star = x_pred + G @ M @ (y - C @ x_pred)
    # e* = (I - G M C) e^- - G M v,  s = y - C x* = (I - F M)(C e^- + v)
    T = np.block([[np.eye(n) - G @ M @ C, -G @ M], [(np.eye(l) - F @ M) @ C, np.eye(l) - F @ M]])
    J = T @ np.block([[P_pred, np.zeros((n, l))], [np.zeros((l, n)), R]]) @ T.T
    lam, V = np.linalg.eigh(J[n:, n:])
    U = V[:, lam > 1e-9 * lam.max()]  # range of Cov(s), dimension l - p
    B = np.block([[np.eye(n), np.zeros((n, l))], [np.zeros((U.shape[1], n)), U.T]])
    Sn = B @ J @ B.T
    d = Sn.shape[0]
    c = np.trace(Sn) / d  # scaled units
    Snc = Sn / c
    root = np.real(sqrtm(Snc))
    S = cp.Variable((d, d), symmetric=True)
    W = cp.Variable((n, n), symmetric=True)
    Vv = cp.Variable((d, d))
    cons = [
        S >> 0,
        cp.bmat([[W, S[:n, n:]], [S[n:, :n], S[n:, n:]]]) >> 0,
        cp.bmat([[root @ S @ root, Vv], [Vv.T, np.eye(d)]]) >> 0,
        cp.trace(S + Snc - 2 * Vv) <= rho**2 / c,
    ]
    prob = cp.Problem(cp.Maximize(cp.trace(S[:n, :n]) - cp.trace(W)), cons)
    with warnings.catch_warnings():  # tolerances at the solver's floor: "optimal_inaccurate" is accepted
        warnings.simplefilter("ignore", UserWarning)
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11, max_iter=400)
    assert prob.status in ("optimal", "optimal_inaccurate"), prob.status
    Sig = c * S.value
    Kz = Sig[:n, n:] @ np.linalg.inv(Sig[n:, n:])
    post = Sig[:n, :n] - Kz @ Sig[n:, :n]
    return x_star + Kz @ (U.T @ (y - C @ x_star)), post


@pytest.mark.parametrize("seed,rho", [(0, 0.1), (1, 0.3), (2, 0.6)])
def test_wasserstein_drise_matches_an_independent_sdp_per_step(seed, rho):
    sys, Y, mats = _system(seed)
    A, C, R, G = mats["A"], mats["C"], mats["R"], mats["G"]
    f = DRISE(sys, np.zeros(3), np.eye(3), state_set=WassersteinSet(rho))
    res = f.run(Y)
    assert np.all(np.asarray(res.failed_step) == -1)
    x, P = np.zeros(3), np.eye(3)
    worst = worst_value = 0.0
    for k in range(N_STEPS):
        xp, Pp = A @ x, A @ P @ A.T + 0.1 * np.eye(3)
        x_ref, P_ref = _reference_step(xp, Pp, Y[k], C, R, G, rho)
        worst = max(worst, _max_rel(res.x[k], x_ref), _max_rel(res.P[k], P_ref))
        worst_value = max(worst_value, abs(np.trace(res.P[k]) / np.trace(P_ref) - 1.0))
        x, P = res.x[k], res.P[k]  # the reference restarts from the filter's estimate every step
    # the worst-case MSE (a value) agrees to the SDP's accuracy; the matrices, where the problem is
    # flat, to ~1e-5 (measured over 3 x 8 steps: values <= 4.1e-10, x and P <= 3.8e-6)
    assert worst_value < 1e-8, worst_value
    assert worst < 2e-5, worst
    # and it is robust: the posterior exceeds ISE's from the same prior at the last step
    ise = ISE(sys, np.zeros(3), np.eye(3)).run(Y)
    assert np.trace(res.P[0]) > np.trace(ise.P[0])


@pytest.mark.parametrize("state_set", [WassersteinSet(0.0), KLSet(0.0)])
def test_zero_radius_or_tolerance_is_ise(state_set):
    sys, Y, _ = _system(3)
    a = DRISE(sys, np.zeros(3), np.eye(3), state_set=state_set).run(Y)
    b = ISE(sys, np.zeros(3), np.eye(3)).run(Y)
    for name in ("x", "P", "d", "Pd"):
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= 1e-10 * np.max(np.abs(getattr(b, name)))


def test_zero_entries_of_a_per_trial_batch_are_ise():
    """The rho = 0 / c = 0 trials of a batch go through the joint (e*, z) path, not the ISE kernel."""
    sys, Y, _ = _system(4)
    b = ISE(sys, np.zeros(3), np.eye(3)).run(Y)
    for s in (WassersteinSet(np.array([0.0, 0.4])), KLSet(np.array([0.0, 0.05]))):
        a = DRISE(sys, np.zeros(3), np.eye(3), state_set=s).run(np.stack([Y, Y]))
        for name in ("x", "P", "d"):
            ref = getattr(b, name)
            assert np.max(np.abs(getattr(a, name)[0] - ref)) <= 1e-10 * np.max(np.abs(ref))
        assert np.max(np.abs(a.x[1] - b.x)) > 1e-3  # the robust trial differs


def test_without_unknown_input_it_is_the_wasserstein_and_kl_filters():
    sys, Y, _ = _system(5, G=False)
    a = DRISE(sys, np.zeros(3), np.eye(3), state_set=WassersteinSet(0.3)).run(Y)
    b = WassersteinKalmanFilter(sys, np.zeros(3), np.eye(3), 0.3).run(Y)
    assert np.max(np.abs(a.x - b.x)) <= 1e-10 * np.max(np.abs(b.x))
    assert np.max(np.abs(a.P - b.P)) <= 1e-10 * np.max(np.abs(b.P))
    a = DRISE(sys, np.zeros(3), np.eye(3), state_set=KLSet(0.05)).run(Y)
    b = KLRobustKalmanFilter(sys, np.zeros(3), np.eye(3), 0.05).run(Y)
    assert np.max(np.abs(a.x - b.x)) <= 1e-10 * np.max(np.abs(b.x))
    assert np.max(np.abs(a.P - b.P)) <= 1e-10 * np.max(np.abs(b.P))


@pytest.mark.parametrize("make", [lambda r: WassersteinSet(r), lambda r: KLSet(r / 5.0)])
def test_batched_equals_looped_with_per_trial_parameters_and_missing_rows(make):
    sys, Y, _ = _system(6, l=3, p=1)
    radii = np.array([0.05, 0.2, 0.4])
    Yb = np.stack([Y, Y[::-1], Y + 0.3])
    Yb[1, 2, 0] = np.nan  # one row missing: l - 1 = 2 rows, rank(C G) = 1 still holds
    Yb[2, 4, :] = np.nan  # no row: the no-update
    batched = DRISE(sys, np.zeros(3), np.eye(3), state_set=make(radii)).run(Yb)
    for b in range(3):
        single = DRISE(sys, np.zeros(3), np.eye(3), state_set=make(float(radii[b]))).run(Yb[b])
        for name in ("x", "P", "d"):
            ref = getattr(single, name)
            got = getattr(batched, name)[b]
            ok = np.isfinite(ref)
            assert np.array_equal(ok, np.isfinite(got))
            assert np.max(np.abs(got[ok] - ref[ok])) <= 1e-12 * np.max(np.abs(ref[ok]))
    assert np.all(np.isnan(batched.d[2, 4]))  # no input estimate without a row
    assert np.all(np.isfinite(batched.x))


def test_kl_drise_inflates_ise():
    sys, Y, _ = _system(7)
    a = DRISE(sys, np.zeros(3), np.eye(3), state_set=KLSet(0.05)).run(Y)
    b = ISE(sys, np.zeros(3), np.eye(3)).run(Y)
    # one step from the same prior: the tilted prior V* >= P* gives a larger posterior
    assert np.all(np.linalg.eigvalsh(a.P[0] - b.P[0]) > -1e-12) and np.trace(a.P[0]) > np.trace(b.P[0])


def test_compiled_spec_is_none_and_options_are_refused():
    sys, _, _ = _system(8)
    for s in (WassersteinSet(0.2), KLSet(0.05)):
        assert DRISE(sys, np.zeros(3), np.eye(3), state_set=s).compiled_spec() is None
    with pytest.raises(ParameterRangeError, match="noise_set"):
        DRISE(sys, np.zeros(3), np.eye(3), state_set=WassersteinSet(0.2), noise_set=MomentSet(theta2=1.2))
    with pytest.raises(ParameterRangeError, match="form"):
        DRISE(sys, np.zeros(3), np.eye(3), state_set=KLSet(0.1), form="consistent")
    with pytest.raises(ParameterRangeError, match="tol"):
        DRISE(sys, np.zeros(3), np.eye(3), state_set=WassersteinSet(0.2), tol=2.0)


def test_one_row_left_with_one_input_estimates_the_input_only():
    """l = p after a missing row: s = 0, x = x*, and P the largest-trace member of the ball around P*."""
    sys, Y, mats = _system(9, l=2)
    A, C, R, G = mats["A"], mats["C"], mats["R"], mats["G"]
    rho = 0.2
    y = np.array([np.nan, 0.7])
    out = DRISE(sys, np.zeros(3), np.eye(3), state_set=WassersteinSet(rho)).step(y)
    xp, Pp = np.zeros(3), A @ A.T + 0.1 * np.eye(3)
    c, r = C[1], R[1, 1]
    f = float(c @ G[:, 0])  # the scalar F = c G
    d = (y[1] - c @ xp) / f
    T = np.eye(3) - np.outer(G[:, 0], c) / f
    P_star = T @ Pp @ T.T + r / f**2 * np.outer(G[:, 0], G[:, 0])
    assert np.allclose(out.d, [d], rtol=1e-12)
    assert np.allclose(out.x, xp + G[:, 0] * d, rtol=1e-12, atol=1e-14)
    assert np.allclose(out.P, (1 + rho / np.sqrt(np.trace(P_star))) ** 2 * P_star, rtol=1e-12)
