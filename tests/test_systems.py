"""LTVSystem validation: typed errors naming the matrix, the time step, expected vs actual."""

import numpy as np
import pytest

from drise_opt import (
    DimensionError,
    LTVSystem,
    NotPositiveDefiniteError,
    NotPSDError,
    RankConditionError,
    SymmetryError,
)

I2 = np.eye(2)


def base(**kw):
    d = dict(A=I2, C=I2, Q=0.1 * I2, R=I2)
    d.update(kw)
    return d


def test_dimensions_are_inferred():
    s = LTVSystem(**base(B=np.ones((2, 3)), G=np.array([[1.0], [0.0]])))
    assert (s.n, s.l, s.m, s.p) == (2, 2, 3, 1)
    assert s.is_time_invariant and s.has_known_input and s.has_unknown_input


@pytest.mark.parametrize(
    "kw,err,match",
    [
        (dict(A=np.ones((2, 3))), DimensionError, r"A must be square"),
        (dict(C=np.ones((2, 3))), DimensionError, r"C must have shape \(2, 2\), got \(2, 3\)"),
        (dict(Q=np.eye(3)), DimensionError, r"Q must have shape \(2, 2\), got \(3, 3\)"),
        (dict(R=np.eye(3)), DimensionError, r"R must have shape \(2, 2\), got \(3, 3\)"),
        (dict(B=np.ones((3, 1))), DimensionError, r"B must have shape \(2, 1\), got \(3, 1\)"),
        (dict(Q=np.array([[1.0, 0.5], [0.0, 1.0]])), SymmetryError, "Q must be symmetric"),
        (dict(Q=np.diag([1.0, -0.5])), NotPSDError, "Q must be positive semidefinite, got smallest eigenvalue -0.5"),
        (dict(R=np.diag([1.0, 0.0])), NotPositiveDefiniteError, "R must be positive definite"),
        (dict(A=np.array([[np.nan, 0], [0, 1]])), DimensionError, "A contains NaN"),
        (
            dict(G=np.array([[0.0], [1.0]]), C=np.array([[1.0, 0.0], [0.0, 0.0]]), R=I2),
            RankConditionError,
            r"rank\(C_k G_\(k-1\)\) must equal p = 1 \(Assumption 2\), got rank 0 at time step k = 1",
        ),
        (dict(G=np.eye(3)[:2], C=I2), RankConditionError, "p <= l"),
        (dict(A="eye"), DimensionError, "A must be an array"),
    ],
)
def test_bad_constant_matrices(kw, err, match):
    with pytest.raises(err, match=match):
        LTVSystem(**base(**kw))


def test_psd_q_with_zero_eigenvalue_is_accepted():
    LTVSystem(**base(Q=np.diag([1.0, 0.0])))


def test_time_varying_errors_name_the_time_step():
    s = LTVSystem(**base(Q=lambda k: np.diag([1.0, 1.0 - 0.25 * k])))
    s.horizon(0, 4)  # k = 0..3 fine
    with pytest.raises(NotPSDError, match=r"Q .time step 5. must be positive semidefinite"):
        s.horizon(0, 6)
    s = LTVSystem(**base(R=[I2, I2, -I2]))
    with pytest.raises(NotPositiveDefiniteError, match=r"R .time step 2."):
        s.horizon(0, 2)
    s = LTVSystem(
        **base(
            C=lambda k: I2 if k < 3 else np.ones((3, 2)),
        )
    )
    with pytest.raises(DimensionError, match="C at time step 3 must have shape"):
        s.horizon(0, 4)
    G = lambda k: np.array([[1.0], [0.0]]) if k != 4 else np.array([[0.0], [1.0]])  # noqa: E731
    s = LTVSystem(**base(C=np.array([[1.0, 0.0]]), R=np.eye(1), G=G))
    with pytest.raises(RankConditionError, match="time step k = 5"):
        s.horizon(0, 6)


def test_sequence_must_cover_the_horizon():
    s = LTVSystem(**base(A=[I2, I2, I2]))
    with pytest.raises(DimensionError, match=r"A is a sequence of 3 matrices but time steps 0..4 are needed"):
        s.horizon(0, 5)


def test_matrices_at_returns_step_k_matrices():
    s = LTVSystem(**base(A=lambda k: (k + 1.0) * I2, C=lambda k: (k + 10.0) * I2))
    h = s.matrices_at(3)
    np.testing.assert_array_equal(h.A, 3.0 * I2)  # A_{k-1} = A_2
    np.testing.assert_array_equal(h.C, 13.0 * I2)  # C_k = C_3


def test_equality_and_hash_are_by_value():
    """Two different systems of the same dimensions compare unequal (they used to compare and hash
    equal: the generated dataclass equality saw only n, l, m, p)."""
    a = LTVSystem(**base())
    b = LTVSystem(**base(A=0.5 * I2))
    assert (a.n, a.l, a.m, a.p) == (b.n, b.l, b.m, b.p)
    assert a != b and hash(a) != hash(b) and len({a, b}) == 2
    same = LTVSystem(**base(A=np.array(I2, dtype=np.float32).tolist()))  # same values, another array
    assert a == same and hash(a) == hash(same) and {a: 1}[same] == 1
    zero = LTVSystem(**base(Q=np.diag([1.0, 0.0])))
    assert zero == LTVSystem(**base(Q=np.diag([1.0, -0.0]))) == zero  # -0.0 == 0.0, hashes too
    assert hash(zero) == hash(LTVSystem(**base(Q=np.diag([1.0, -0.0]))))
    # one entry, one matrix, its presence or its form changes the system
    A2 = I2.copy()
    A2[0, 1] = 1e-15
    assert a != LTVSystem(**base(A=A2))
    assert a != LTVSystem(**base(G=np.array([[1.0], [0.0]])))
    assert a != LTVSystem(**base(A=[I2, I2]))  # a constant is not a sequence of equal matrices
    assert LTVSystem(**base(A=[I2, I2])) == LTVSystem(**base(A=np.stack([I2, I2])))
    # callables by identity (their values at every k cannot be compared)
    f = lambda k: I2  # noqa: E731
    assert LTVSystem(**base(A=f)) == LTVSystem(**base(A=f))
    assert LTVSystem(**base(A=f)) != LTVSystem(**base(A=lambda k: I2))
    assert a != "system" and (a == object()) is False
