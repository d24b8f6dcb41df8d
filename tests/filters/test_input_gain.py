"""Issue 11, item 3: the rank of C G judged against its factors, and the input-estimation gain M_k
(Algorithm 1, Step 2) by QR, accurate at cond(C G) ~ 1e9 where the normal matrix cannot be inverted.

The reference for M and P^d is exact rational arithmetic (``fractions.Fraction``) on the same
floating-point inputs: a second formulation (Gauss-Jordan on F^T R~ F) with no rounding at all.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from drise_opt import DRISE, ISE, Contamination, LTVSystem, MomentSet
from drise_opt.errors import NumericalError, RankConditionError
from drise_opt.filters.extended import input_rank_deficient
from drise_opt.filters.ise import GAIN_RCOND, input_estimate, input_gain
from drise_opt.linalg import RANK_COND_RTOL, input_rank

# ----------------------------------------------------------------------------- exact reference


def _fr(X: np.ndarray) -> list[list[Fraction]]:
    return [[Fraction(float(v)) for v in row] for row in np.atleast_2d(X)]


def _mul(A, B):
    return [
        [sum((A[i][k] * B[k][j] for k in range(len(B))), Fraction(0)) for j in range(len(B[0]))] for i in range(len(A))
    ]


def _T(A):
    return [list(r) for r in zip(*A, strict=True)]


def _inv(A):
    n = len(A)
    M = [list(r) + [Fraction(int(i == j)) for j in range(n)] for i, r in enumerate(A)]
    for c in range(n):
        piv = next(r for r in range(c, n) if M[r][c] != 0)
        M[c], M[piv] = M[piv], M[c]
        pv = M[c][c]
        M[c] = [v / pv for v in M[c]]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c]
                M[r] = [a - f * b for a, b in zip(M[r], M[c], strict=True)]
    return [r[n:] for r in M]


def exact_gain(P: np.ndarray, C: np.ndarray, R: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """M = (F^T R~ F)^{-1} F^T R~ and P^d = (F^T R~ F)^{-1}, R~ = (C P C^T + R)^{-1}, exactly."""
    Cf, Gf = _fr(C), _fr(G)
    CPC = _mul(_mul(Cf, _fr(P)), _T(Cf))
    S = [[a + b for a, b in zip(r1, r2, strict=True)] for r1, r2 in zip(CPC, _fr(R), strict=True)]
    Rt = _inv(S)
    F = _mul(Cf, Gf)
    N = _mul(_mul(_T(F), Rt), F)
    Pd = _inv(N)
    M = _mul(_mul(Pd, _T(F)), Rt)
    return np.array(M, dtype=float), np.array(Pd, dtype=float)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ----------------------------------------------------------------------------- the rank test


def test_a_product_that_cancels_to_round_off_is_rank_deficient():
    """C G = 5.55e-17 with |C| = |G| = 1: G is in the kernel of C to working precision (it used to
    pass as rank 1, and ISE.step returned d = 1.8e16)."""
    C, G = np.array([[1.0, 0.0]]), np.array([[5.55e-17], [1.0]])
    ok, sv, tol = input_rank(C, G)
    assert not ok and sv[0] == pytest.approx(5.55e-17) and tol == pytest.approx(RANK_COND_RTOL)
    with pytest.raises(RankConditionError, match=r"got rank 0 at time step k = 1 .*kernel of C"):
        LTVSystem(A=np.eye(2), C=C, Q=np.eye(2), R=np.eye(1), G=G)
    # the same relation reached by cancellation: C = [1, 1], G = [1, -1 + 1e-16]
    with pytest.raises(RankConditionError, match="time step k = 1"):
        LTVSystem(A=np.eye(2), C=[[1.0, 1.0]], Q=np.eye(2), R=np.eye(1), G=[[1.0], [-1.0 + 2.0**-52]])


def test_the_rank_error_names_the_time_step_of_a_time_varying_system():
    def G(k: int) -> np.ndarray:
        return np.array([[1.0], [0.0]]) if k != 4 else np.array([[1e-17], [1.0]])

    s = LTVSystem(A=np.eye(2), C=[[1.0, 0.0]], Q=np.eye(2), R=np.eye(1), G=G)
    with pytest.raises(RankConditionError, match=r"got rank 0 at time step k = 5 "):
        ISE(s, np.zeros(2), np.eye(2)).run(np.zeros((8, 1)))


def test_the_rank_verdict_is_free_of_measurement_and_input_units():
    """Row scaling of C (measurement units) and column scaling of G (input units) leave the verdict
    and the singular values of F_n unchanged; a product relative to itself (the old test) would
    pass every one of these nearly rank-deficient cases."""
    rng = np.random.default_rng(7)
    for trial in range(200):
        l, n, p = rng.integers(1, 5), rng.integers(1, 5), 0
        p = int(rng.integers(1, l + 1))
        C, G = rng.standard_normal((l, n)), rng.standard_normal((n, p))
        if trial % 3 == 0:  # push a column of G towards ker C, by a factor around the threshold
            K = np.linalg.svd(C)[2][min(l, n) :].T if n > l else np.zeros((n, 0))
            if K.shape[1]:
                G[:, 0] = K[:, 0] + 10.0 ** rng.uniform(-12, -6) * G[:, 0]
        Ty = np.diag(10.0 ** rng.uniform(-8, 8, l))
        Td = np.diag(10.0 ** rng.uniform(-8, 8, p))
        ok, sv, _ = input_rank(C, G)
        ok2, sv2, _ = input_rank(Ty @ C, G @ Td)
        assert ok == ok2
        np.testing.assert_allclose(sv2, sv, rtol=1e-6, atol=1e-15)


def test_the_extended_filters_cheap_test_gives_the_same_verdict():
    rng = np.random.default_rng(3)
    B, l, n, p = 600, 3, 4, 2
    C = rng.standard_normal((B, l, n)) * 10.0 ** rng.uniform(-100, 100, (B, 1, 1))
    G = rng.standard_normal((B, n, p)) * 10.0 ** rng.uniform(-8, 8, (B, 1, p))
    for b in range(0, B, 3):  # a column of G moved towards ker C_b
        k = np.linalg.svd(C[b])[2][-1]
        G[b, :, 1] = np.linalg.norm(G[b, :, 1]) * (k + 10.0 ** rng.uniform(-13, -5) * rng.standard_normal(n))
    G[5] = 0.0
    ok, sv, tol = input_rank(C, G)
    bad, bsv, btol = input_rank_deficient(C, G)
    np.testing.assert_array_equal(bad, np.flatnonzero(~ok))
    np.testing.assert_array_equal(bsv, sv[bad])
    np.testing.assert_array_equal(btol, tol[bad])
    assert 20 < bad.size < B / 3  # both verdicts occur among the perturbed trials


# ----------------------------------------------------------------------------- the gain by QR

# cond(C G) = 6.7e8: passes the rank test; F^T R~ F has condition ~4.5e17
C9 = np.eye(3)
G9 = np.array([[1.0, 1.0], [0.0, 3e-9], [0.0, 0.0]])


def _case9():
    rng = np.random.default_rng(0)
    Qo, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    P = (Qo * [0.3, 1.0, 2.0]) @ Qo.T
    R = np.diag([0.5, 1.0, 2.0])
    return P, R


def test_cond_1e9_passes_the_rank_test_and_the_normal_matrix_is_useless():
    ok, sv, _ = input_rank(C9, G9)
    assert ok and sv[0] / sv[1] > 5e8
    P, R = _case9()
    Rt = np.linalg.inv(C9 @ P @ C9.T + R)
    F = C9 @ G9
    M_ref, _ = exact_gain(P, C9, R, G9)
    try:  # the former formula: it either fails or loses every digit
        N = F.T @ Rt @ F
        M_old = np.linalg.inv(N) @ F.T @ Rt
        assert _rel(M_old, M_ref) > 1e-3
    except np.linalg.LinAlgError:
        pass


def test_cond_1e9_gain_is_accurate_to_what_the_conditioning_allows():
    P, R = _case9()
    M_ref, Pd_ref = exact_gain(P, C9, R, G9)
    y, xp = np.array([1.0, -2.0, 0.5]), np.array([0.1, 0.2, 0.3])
    ie = input_estimate(xp, P, y, C9, R, G9)
    cond = np.linalg.cond(G9)  # the whitening adds a factor ~ sqrt(cond(S_hat)) ~ 3
    assert _rel(ie.M, M_ref) < 10 * cond * np.finfo(float).eps  # ~1.5e-6; the normal matrix: > 1e-3
    assert _rel(ie.Pd, Pd_ref) < 10 * cond * np.finfo(float).eps
    d_ref = M_ref @ (y - C9 @ xp)
    assert _rel(ie.d, d_ref) < 10 * cond * np.finfo(float).eps


def test_well_conditioned_gain_equals_the_exact_one_to_rounding():
    rng = np.random.default_rng(11)
    for _ in range(20):
        n, l, p = 4, 3, 2
        C, G = rng.standard_normal((l, n)), rng.standard_normal((n, p))
        A = rng.standard_normal((n, n))
        P, R = A @ A.T + 0.1 * np.eye(n), np.diag(rng.uniform(0.1, 2.0, l))
        Li = np.linalg.inv(np.linalg.cholesky(C @ P @ C.T + R))
        M, Pd = input_gain(Li, C @ G)
        M_ref, Pd_ref = exact_gain(P, C, R, G)
        cond = np.linalg.cond(Li @ C @ G)
        assert _rel(M, M_ref) < 50 * cond * np.finfo(float).eps
        assert _rel(Pd, Pd_ref) < 50 * cond**2 * np.finfo(float).eps


def test_compiled_gain_agrees_with_numpy_at_cond_1e9():
    """The SX step (Gram-Schmidt twice) and the numpy step (Householder) on the cond ~ 1e9 system:
    both within the conditioning of the exact answer, and ISE/DRISE runs of the two backends agree."""
    P, R = _case9()
    s = LTVSystem(A=0.9 * np.eye(3), C=C9, Q=0.1 * np.eye(3), R=R, G=G9)
    Y = np.random.default_rng(1).standard_normal((30, 3))
    for est in (
        ISE(s, np.zeros(3), P),
        DRISE(s, np.zeros(3), P, MomentSet(theta2=1.1), contamination=Contamination(0.05)),
    ):
        a, b = est.run(Y, backend="numpy"), est.run(Y, backend="compiled")
        cond = np.linalg.cond(G9)
        assert _rel(b.d, a.d) < 100 * cond * np.finfo(float).eps
        assert _rel(b.x, a.x) < 1e-6
        assert np.all(np.isfinite(a.P)) and np.all(np.linalg.eigvalsh(a.P)[:, 0] > -1e-9 * np.abs(a.P).max())


def test_a_whitened_gain_singular_to_working_precision_is_a_numerical_error():
    """C G passes the rank test, but R is nearly singular along C G's columns' difference, so the
    whitened R~^(1/2) C G has condition ~1e14: refused (numpy) and marked for the numpy path to raise
    (compiled), naming the step."""
    eps_ = 1e-8
    C = np.eye(2)
    G = np.array([[1.0, 1.0 + eps_], [-1.0, -1.0 + eps_]])
    R = np.array([[1.0, 1.0 - 4e-13], [1.0 - 4e-13, 1.0]])
    ok, _, _ = input_rank(C, G)
    assert ok
    Li = np.linalg.inv(np.linalg.cholesky(R))
    with pytest.raises(NumericalError, match=r"Step 2\) is numerically singular.*<= 1e-13"):
        input_gain(Li, C @ G)
    s = LTVSystem(A=np.zeros((2, 2)), C=C, Q=np.zeros((2, 2)), R=R, G=G)
    for backend in ("numpy", "compiled"):
        with pytest.raises(NumericalError, match=r"at time step k = 1.*numerically singular"):
            ISE(s, np.zeros(2), np.zeros((2, 2))).run(np.ones((3, 2)), backend=backend)
    assert GAIN_RCOND == 1e-13


def test_extended_rank_error_names_the_step_the_trial_and_the_point():
    """The kinematic bicycle's C G loses rank at standstill: in a batch the trial at rest fails with a
    RankConditionError naming step, trial and linearisation point; the moving one runs on."""
    from drise_opt.filters import ExtendedISE
    from drise_opt.models import kinematic_bicycle

    model = kinematic_bicycle(dt=0.05)
    x0 = np.array([[0.0, 0.0, 0.3, 8.0], [0.0, 0.0, 0.3, 0.0]])
    est = ExtendedISE(model, 1e-3 * np.eye(4), np.eye(4), x0, np.eye(4))
    Y, U = np.zeros((2, 3, 4)), np.zeros((2, 3, 2))
    with pytest.raises(
        RankConditionError,
        match=r"got rank 1 at time step k = 1 at the linearisation point "
        r"x = \[0. +0. +0.3 +0. *\].*\(trial 1\)$",
    ):
        est.run(Y, U, on_failure="raise")
    res = est.run(Y, U)
    assert list(res.failed_step) == [-1, 1] and res.failure[1].startswith("RankConditionError")
    assert np.all(np.isfinite(res.trial(0).x))
