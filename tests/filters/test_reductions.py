"""Algebraic reductions on random systems (hypothesis): DRISE -> ISE, DRE -> KF, DRISE(G=None) -> DRE."""

from itertools import pairwise

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from drise_opt import DRE, DRISE, ISE, Contamination, KalmanFilter, LTVSystem, MomentSet
from tests.helpers import random_spd, simulate, system_of_seed, systems

N = 30


def _run_pair(est_a, est_b, Y, U):
    return est_a.run(Y, U), est_b.run(Y, U)


@given(systems(with_input=True), st.sampled_from(["symmetric", "range"]))
@example((system_of_seed(3, 2, 1, 0, 4455849), 4455849), "symmetric")  # ill-conditioned P, see below
def test_drise_nominal_equals_ise(sys_seed, whitening):
    system, seed = sys_seed
    rng = np.random.default_rng(seed + 1)
    X, Y, U, D = simulate(system, N, rng, d_fn=lambda i: np.sin(0.3 * i) * np.ones(system.p))
    x0, P0 = np.zeros(system.n), random_spd(rng, system.n)
    a, b = _run_pair(ISE(system, x0, P0), DRISE(system, x0, P0, whitening=whitening), Y, U)
    # The two recursions are equal step by step, but where the ISE itself diverges (a system that is
    # not strongly detectable: tr P grows without bound although A is stable, seen at n = 5, l = 2,
    # p = 1) the growing error dynamics amplify their different rounding (2e-7 relative after 20
    # steps). Compare the steps before tr P has grown 1000-fold; on a converging ISE that is all.
    trP = np.trace(a.P, axis1=1, axis2=2)
    k = int(np.argmax(np.append(trP > 1e3 * trP[0], True)))
    k = max(k, 1)
    a_x, b_x, a_P, b_P = a.x[:k], b.x[:k], a.P[:k], b.P[:k]
    a_d, b_d, a_Pd, b_Pd = a.d[:k], b.d[:k], a.Pd[:k], b.Pd[:k]
    # Rounding grows with the conditioning of P: on an ISE that converges to an ill-conditioned
    # P (seed 4455849: cond P = 1.5e4, spectral radius of (I - G M C) A = 23) the two orders of
    # operations differ by up to ~1e4 eps cond(P) relative (P^d the most). 1e-10 holds up to
    # cond P = 100; an algebraic slip would differ at O(1).
    tol = max(1e-10, 1e-12 * max(np.linalg.cond(P) for P in a_P))
    scale = 1.0 + np.abs(a_x).max()
    np.testing.assert_allclose(b_x, a_x, atol=tol * scale, rtol=0)
    np.testing.assert_allclose(b_P, a_P, atol=tol * (1 + np.abs(a_P).max()), rtol=0)
    np.testing.assert_allclose(b_d, a_d, atol=tol * (1 + np.abs(a_d).max()), rtol=0)
    np.testing.assert_allclose(b_Pd, a_Pd, atol=tol * (1 + np.abs(a_Pd).max()), rtol=0)
    # the innovation matrix has rank l - p (singular whenever p > 0)
    assert np.all(b.S_rank == system.l - system.p)


@given(systems(with_input=False), st.sampled_from(["symmetric", "cholesky", "range"]))
def test_dre_nominal_equals_kf(sys_seed, whitening):
    system, seed = sys_seed
    rng = np.random.default_rng(seed + 2)
    X, Y, U, _ = simulate(system, N, rng)
    x0, P0 = rng.standard_normal(system.n), random_spd(rng, system.n)
    a, b = _run_pair(KalmanFilter(system, x0, P0), DRE(system, x0, P0, whitening=whitening), Y, U)
    np.testing.assert_allclose(b.x, a.x, atol=1e-10 * (1 + np.abs(a.x).max()), rtol=0)
    np.testing.assert_allclose(b.P, a.P, atol=1e-10 * (1 + np.abs(a.P).max()), rtol=0)


@given(
    systems(with_input=False),
    st.floats(1.0, 2.0),
    st.floats(1.0, 2.0),
    st.sampled_from([0.0, 0.05, 0.2]),
    st.sampled_from(["symmetric", "cholesky", "range"]),
)
def test_drise_without_unknown_input_equals_dre(sys_seed, t2x, t2v, eps, whitening):
    system, seed = sys_seed
    rng = np.random.default_rng(seed + 3)
    X, Y, U, _ = simulate(system, N, rng)
    x0, P0 = np.zeros(system.n), random_spd(rng, system.n)
    kw = dict(
        state_set=MomentSet(theta2=t2x),
        noise_set=MomentSet(theta2=t2v),
        contamination=Contamination(eps),
        whitening=whitening,
    )
    a = DRE(system, x0, P0, **kw).run(Y, U)
    b = DRISE(system, x0, P0, **kw).run(Y, U)
    np.testing.assert_array_equal(b.x, a.x)
    np.testing.assert_array_equal(b.P, a.P)
    assert b.d.shape == (N, 0)


@given(systems(with_input=True))
def test_ise_without_unknown_input_rows_is_kf(sys_seed):
    """ISE on a system without G is the Kalman filter."""
    system, seed = sys_seed
    H = system.horizon(0, 1)
    plain = LTVSystem(A=H.A[0], C=H.C[0], Q=H.Q[0], R=H.R[0], B=None if H.B is None else H.B[0])
    rng = np.random.default_rng(seed)
    _, Y, U, _ = simulate(plain, N, rng)
    x0, P0 = np.zeros(system.n), np.eye(system.n)
    a = KalmanFilter(plain, x0, P0).run(Y, U)
    b = ISE(plain, x0, P0).run(Y, U)
    np.testing.assert_array_equal(a.x, b.x)


def test_drise_approaches_ise_as_theta_to_one_and_K_to_infinity():
    """Continuity of the reduction: the DRISE-ISE gap shrinks as theta -> 1 and K -> inf."""
    rng = np.random.default_rng(5)
    from tests.helpers import random_system

    system = LTVSystem(**random_system(rng, 4, 3, 2))
    _, Y, U, _ = simulate(system, 60, rng, d_fn=lambda i: np.array([1.0, -2.0]))
    x0, P0 = np.zeros(4), np.eye(4)
    ref = ISE(system, x0, P0).run(Y, U)
    gaps = []
    for t in [1e-1, 1e-2, 1e-3, 1e-4]:
        est = DRISE(system, x0, P0, MomentSet(theta2=1 + 2 * t), MomentSet(theta2=1 + t), Contamination(K=1.0 / t))
        gaps.append(np.abs(est.run(Y, U).x - ref.x).max())
    assert all(g2 < g1 for g1, g2 in pairwise(gaps)), gaps
    assert gaps[-1] < 1e-2 * gaps[0]


@pytest.mark.parametrize("whitening", ["symmetric", "range"])
def test_drise_consistent_form_nominal_equals_ise(whitening):
    rng = np.random.default_rng(11)
    from tests.helpers import random_system

    system = LTVSystem(**random_system(rng, 5, 4, 2, 1))
    _, Y, U, _ = simulate(system, 50, rng, d_fn=lambda i: np.array([np.sign(np.sin(0.2 * i)), 0.5]))
    x0, P0 = np.zeros(5), np.eye(5)
    a = ISE(system, x0, P0).run(Y, U)
    b = DRISE(system, x0, P0, form="consistent", whitening=whitening).run(Y, U)
    np.testing.assert_allclose(b.x, a.x, atol=1e-10 * (1 + np.abs(a.x).max()))
