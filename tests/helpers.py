"""Test helpers: valid random systems (SPD covariances, rank(C G) = p) and simulation."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from drise_opt import LTVSystem


def random_spd(rng: np.random.Generator, n: int, lo: float = 0.1, hi: float = 2.0) -> np.ndarray:
    """SPD matrix with eigenvalues in [lo, hi] and a random orientation."""
    Qo, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = rng.uniform(lo, hi, n)
    return (Qo * lam) @ Qo.T


def random_stable(rng: np.random.Generator, n: int, rho: float = 0.95) -> np.ndarray:
    """Random matrix with spectral radius ``rho``."""
    A = rng.standard_normal((n, n))
    return rho * A / max(np.abs(np.linalg.eigvals(A)))


def random_system(
    rng: np.random.Generator,
    n: int,
    l: int,
    p: int = 0,
    m: int = 0,
) -> dict[str, np.ndarray]:
    """Matrices of a random LTI system with SPD Q and R and rank(C G) = p (almost surely)."""
    mats = dict(
        A=random_stable(rng, n, rng.uniform(0.5, 0.99)),
        C=rng.standard_normal((l, n)),
        Q=random_spd(rng, n, 0.05, 1.0),
        R=random_spd(rng, l, 0.05, 1.0),
    )
    if p:
        mats["G"] = rng.standard_normal((n, p))
    if m:
        mats["B"] = rng.standard_normal((n, m))
    return mats


@st.composite
def systems(draw, with_input: bool = True, max_n: int = 5):
    """Hypothesis strategy: (LTVSystem, rng seed, dims) with valid covariances."""
    n = draw(st.integers(1, max_n))
    l = draw(st.integers(1, max_n))
    p = 0
    if with_input:
        # Strong detectability (Assumption 1): a generic system with l > p has no invariant zeros;
        # with p = l it has n - p of them, so allow p = l only when n <= l.
        p_max = min(n, l if n <= l else l - 1)
        if p_max < 1:
            l = max(l, 2)
            p_max = min(n, l - 1) if n > l else min(n, l)
        p = draw(st.integers(1, max(1, p_max)))
    m = draw(st.integers(0, 2))
    seed = draw(st.integers(0, 2**32 - 1))
    return system_of_seed(n, l, p, m, seed), seed


def system_of_seed(n: int, l: int, p: int, m: int, seed: int) -> LTVSystem:
    """The random system that :func:`systems` draws for these dimensions and seed (to pin an example)."""
    rng = np.random.default_rng(seed)
    mats = random_system(rng, n, l, p, m)
    if p:
        sv = np.linalg.svd(mats["C"] @ mats["G"], compute_uv=False)
        if sv[-1] < 1e-3 * sv[0]:  # keep the rank condition well conditioned
            mats["G"] = mats["G"] + np.linalg.pinv(mats["C"])[:, :p]
    return LTVSystem(**mats)


def simulate(system: LTVSystem, N: int, rng: np.random.Generator, d_fn=None, x0=None):
    """Simulate the LTV system; returns X (N, n) = x_1..x_N, Y (N, l), U (N, m) or None, D (N, p)."""
    n, l, m, p = system.n, system.l, system.m, system.p
    H = system.horizon(0, N)
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=float)
    U = rng.standard_normal((N, m)) if system.has_known_input else None
    X = np.empty((N, n))
    Y = np.empty((N, l))
    D = np.empty((N, p))
    for i in range(N):
        d = np.zeros(p) if d_fn is None else d_fn(i)
        D[i] = d
        x = H.A[i] @ x + rng.multivariate_normal(np.zeros(n), H.Q[i])
        if U is not None:
            x = x + H.B[i] @ U[i]
        if p:
            x = x + H.G[i] @ d
        X[i] = x
        Y[i] = H.C[i] @ x + rng.multivariate_normal(np.zeros(l), H.R[i])
    return X, Y, U, D


def step_matrices(C, R, G=None, A=None, Q=None):
    """A :class:`StepMatrices` record with a batch axis of 1 (shared) for single-step kernel calls."""
    from drise_opt.filters import StepMatrices

    n = C.shape[1]
    A = np.eye(n) if A is None else A
    Q = np.zeros((n, n)) if Q is None else Q
    return StepMatrices(A=A[None], Q=Q[None], C=C[None], R=R[None], G=None if G is None else G[None])


def single(update, x_pred, P_pred, y, C, R, G=None, **opts):
    """Call a batched update kernel on one trial and drop the batch axis of every output."""
    out = update(x_pred[None], P_pred[None], y[None], step_matrices(C, R, G), **opts)
    return type(out)(*(v if v is None or np.ndim(v) == 0 else np.asarray(v)[0] for v in out))


def seeded_system(seed: int, n: int, l: int, p: int = 0, m: int = 0) -> LTVSystem:
    """The :func:`random_system` drawn from ``default_rng(seed)``, as an ``LTVSystem``."""
    return LTVSystem(**random_system(np.random.default_rng(seed), n, l, p, m))


def seeded_record(system: LTVSystem, steps: int, seed: int, *, random_mean: bool = True):
    """``(Y, U, x0, P0)``: a simulated record and an initial estimate, all from ``default_rng(seed)``
    (drawn in that order; ``x0 = 0`` without ``random_mean``)."""
    rng = np.random.default_rng(seed)
    _, Y, U, _ = simulate(system, steps, rng)
    x0 = rng.standard_normal(system.n) if random_mean else np.zeros(system.n)
    return Y, U, x0, random_spd(rng, system.n)


def assert_runs_close(res, ref, rel: float) -> None:
    """``x`` and ``P`` of two results agree to ``rel`` times (1 + the largest entry of the reference)."""
    np.testing.assert_allclose(res.x, ref.x, atol=rel * (1 + np.abs(ref.x).max()), rtol=0)
    np.testing.assert_allclose(res.P, ref.P, atol=rel * (1 + np.abs(ref.P).max()), rtol=0)


def assert_settles_symmetric_pd(res, rel: float, last: int = 500) -> None:
    """A long run stays finite with exactly symmetric, positive definite covariances, and its last
    ``last`` covariances agree to ``rel`` (a time-invariant system settles)."""
    P = res.P
    assert np.all(np.isfinite(P)) and np.all(np.isfinite(res.x))
    np.testing.assert_array_equal(P, np.swapaxes(P, 1, 2))
    assert np.linalg.eigvalsh(P).min() > 0
    assert np.abs(P[-last:] - P[-1]).max() < rel * np.abs(P[-1]).max()


def assert_traces_grow(make, values, dims, steps: int, seed0: int, what: str) -> None:
    """On a random system per ``(n, l)`` of ``dims`` (system seed ``seed0 + i``, record seed ``i``),
    ``trace P_k`` of ``make(system, x0, P0, value)`` increases with ``value`` at every step."""
    for seed, (n, l) in enumerate(dims):
        system = seeded_system(seed0 + seed, n, l)
        Y, U, x0, P0 = seeded_record(system, steps, seed, random_mean=False)
        traces = np.array([np.trace(make(system, x0, P0, v).run(Y, U).P, axis1=1, axis2=2) for v in values])
        assert np.all(np.diff(traces, axis=0) > 0), f"traces not increasing in the {what} (seed {seed})"


def linear_casadi_model(mats: dict[str, np.ndarray], dt: float = 0.1):
    """The linear system ``mats`` (with ``B`` and ``G``) as a :class:`~drise_opt.models.CasadiModel`:
    Euler with ``Ac = (A - I) / dt``, so that its discrete map is ``A x + B u + G d`` and ``h = C x``."""
    import casadi as ca

    from drise_opt.models import CasadiModel

    n, m, p = mats["A"].shape[0], mats["B"].shape[1], mats["G"].shape[1]
    x, u, d = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("d", p)
    Ac = (mats["A"] - np.eye(n)) / dt
    f = ca.mtimes(ca.DM(Ac), x) + ca.mtimes(ca.DM(mats["B"] / dt), u) + ca.mtimes(ca.DM(mats["G"] / dt), d)
    return CasadiModel(x, u, d, f, h=ca.mtimes(ca.DM(mats["C"]), x), dt=dt, method="euler")
