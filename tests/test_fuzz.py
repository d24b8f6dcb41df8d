"""A bounded property-based fuzz of the estimators' public API: valid systems mutated into invalid
ones, and scale stressed. Every outcome must be a typed drise_opt error or a finite, symmetric PSD
result -- never a bare exception, never a silent NaN."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import drise_opt as do
from drise_opt.errors import DriseError
from tests.helpers import systems

MUTATIONS = [
    "none",
    "scale",
    "nan_Q",
    "asym_P0",
    "neg_P0",
    "inf_Y",
    "complex_Y",
    "theta_low",
    "theta_huge",
    "eps_one",
    "bad_x0",
    "zero_R",
    "zero_G",
    "str_option",
    "missing_all",
    "tiny_units",
    "G_in_ker_C",
    "G_ill_conditioned",
    "kl_huge",
    "spread_units",
]
FILTERS = ["KF", "ISE", "DRE", "DRISE", "DRISE-consistent-range", "DRISE-cholesky", "KL"]


def _make(kind, system, x0, P0, theta, eps, kl=0.05):
    sx, c = do.MomentSet(theta2=theta), do.Contamination(eps=eps)
    if kind == "KF":
        return do.KalmanFilter(system, x0, P0)
    if kind == "ISE":
        return do.ISE(system, x0, P0)
    if kind == "DRE":
        return do.DRE(system, x0, P0, sx, contamination=c)
    if kind == "DRISE":
        return do.DRISE(system, x0, P0, sx, contamination=c)
    if kind == "DRISE-consistent-range":
        return do.DRISE(system, x0, P0, sx, do.MomentSet(theta2=1.1), c, form="consistent", whitening="range")
    if kind == "DRISE-cholesky":
        return do.DRISE(system, x0, P0, sx, contamination=c, whitening="cholesky")
    return do.KLRobustKalmanFilter(system, x0, P0, tolerance=kl)


# deterministic (a fixed example sequence, no example database) and bounded: 60 examples, about 10-20 s
@settings(
    max_examples=int(__import__("os").environ.get("FUZZ_EXAMPLES", "60")),
    derandomize=True,
    database=None,
    deadline=None,
)
@given(systems(), st.sampled_from(MUTATIONS), st.sampled_from(FILTERS), st.floats(-8, 8), st.integers(0, 2**31))
def test_every_outcome_is_typed_or_finite_psd(sys_seed, mutation, kind, log_scale, seed):
    system, sseed = sys_seed
    rng = np.random.default_rng(seed)
    n, l, m = system.n, system.l, system.m
    H = system.matrices_at(1)
    mats = dict(A=H.A, C=H.C, Q=H.Q, R=H.R)
    if H.B is not None:
        mats["B"] = H.B
    if H.G is not None:
        mats["G"] = H.G
    x0, P0 = np.zeros(n), np.eye(n)
    Y = rng.standard_normal((25, l))
    U = rng.standard_normal((25, m)) if m else None
    theta, eps, opt, kl = 1.1, 0.05, {}, 0.05
    s = 10.0**log_scale
    if mutation == "scale":
        mats["Q"], mats["R"], P0, Y = s * mats["Q"], s * mats["R"], s * P0, np.sqrt(s) * Y
    elif mutation == "nan_Q":
        mats["Q"] = mats["Q"].copy()
        mats["Q"][0, 0] = np.nan
    elif mutation == "asym_P0":
        P0 = P0.copy()
        P0[0, -1] += 0.5 if n > 1 else 0.0
    elif mutation == "neg_P0":
        P0 = np.diag(np.r_[-s, np.ones(n - 1)])
    elif mutation == "inf_Y":
        Y[3, 0] = np.inf
    elif mutation == "complex_Y":
        Y = Y + 1j
    elif mutation == "theta_low":
        theta = 0.5
    elif mutation == "theta_huge":
        theta = 1e12
    elif mutation == "eps_one":
        eps = 1.0
    elif mutation == "bad_x0":
        x0 = np.zeros(n + 1)
    elif mutation == "zero_R":
        mats["R"] = np.zeros((l, l))
    elif mutation == "zero_G" and "G" in mats:
        mats["G"] = np.zeros_like(mats["G"])
    elif mutation == "str_option":
        opt = {"whitening": "Cholesky "}
    elif mutation == "missing_all":
        Y[:] = np.nan
    elif mutation == "G_in_ker_C" and "G" in mats:  # C G cancels to round-off (item 3)
        K = np.linalg.svd(mats["C"])[2][l:]
        if K.shape[0]:
            mats["G"] = mats["G"].copy()
            mats["G"][:, 0] = K[0] + 1e-17 * mats["G"][:, 0]
    elif mutation == "G_ill_conditioned" and "G" in mats and mats["G"].shape[1] > 1:  # cond(C G) ~ 1e9
        mats["G"] = mats["G"].copy()
        mats["G"][:, 1] = mats["G"][:, 0] + 10.0 ** rng.uniform(-10, -7) * mats["G"][:, 1]
    elif mutation == "kl_huge":
        kl = 10.0 ** rng.uniform(6, 300)
    elif mutation == "spread_units":  # per-component units 1e7 apart (item 2 of the units note)
        T = np.diag(10.0 ** np.linspace(-3.5, 3.5, l))
        mats["C"], mats["R"], Y = T @ mats["C"], T @ mats["R"] @ T, Y @ T.T
    elif mutation == "tiny_units":
        T = np.diag(10.0 ** rng.uniform(-6, 6, l))
        mats["C"], mats["R"], Y = T @ mats["C"], T @ mats["R"] @ T, Y @ T.T
    try:
        system2 = do.LTVSystem(**mats)
        est = _make(kind, system2, x0, P0, theta, eps, kl)
        if opt and kind.startswith("DR"):
            est = do.DRE(system2, x0, P0, **opt)
        res = est.run(Y, U)
    except DriseError:
        if mutation == "none" and kind == "KF":
            raise  # a valid system: the Kalman filter must run
        return  # a typed error: the documented outcome for bad input or numerical trouble
    P = res.P
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(P))
    np.testing.assert_array_equal(P, np.swapaxes(P, -1, -2))
    lam = np.linalg.eigvalsh(P)
    assert np.all(lam >= -1e-8 * np.maximum(1.0, np.abs(lam).max(axis=-1, keepdims=True)))
