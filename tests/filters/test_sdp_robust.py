"""SDPRobustFilter: the one-step min-max SDP at every step, against the closed forms (issue 10)."""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import pytest

from drise_opt import (
    DRE,
    DRISE,
    ISE,
    KLRobustKalmanFilter,
    LTVSystem,
    MomentSet,
    SDPRobustFilter,
    StepMatrices,
    WassersteinKalmanFilter,
)
from drise_opt.ambiguity import AmbiguitySet, KLSet, WassersteinSet
from drise_opt.errors import AmbiguitySetError


@dataclass(frozen=True)
class SpectralTrace(AmbiguitySet):
    """A set defined in this test: ``Sigma <= a N`` and ``tr Sigma <= b tr N``."""

    a: float = 2.0
    b: float = 1.3

    def constraints(self, moments, nominal):
        S, N = moments.cov, nominal.matrix
        return [S << self.a * N, cp.trace(S) <= self.b * float(np.trace(N))]


_A = {}


def _system(seed: int, G: bool = False):
    rng = np.random.default_rng(seed)
    n, l = 3, 2
    A = _A[seed] = 0.95 * np.linalg.qr(rng.standard_normal((n, n)))[0]
    C = rng.standard_normal((l, n))
    kw = dict(G=rng.standard_normal((n, 1))) if G else {}
    sys = LTVSystem(A=A, C=C, Q=0.1 * np.eye(n), R=np.diag([0.2, 0.4]), **kw)
    return sys, rng.standard_normal((8, l))


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_moment_sets_reproduce_dre():
    sys, Y = _system(0)
    sx, sv = MomentSet(theta2=1.3), MomentSet(theta2=1.1)
    a = SDPRobustFilter(sys, np.zeros(3), np.eye(3), state_set=sx, noise_set=sv).run(Y)
    b = DRE(sys, np.zeros(3), np.eye(3), sx, sv).run(Y)
    assert rel(a.x, b.x) < 1e-8 and rel(a.P, b.P) < 1e-8


def test_joint_wasserstein_ball_reproduces_the_wasserstein_filter():
    sys, Y = _system(1)
    a = SDPRobustFilter(sys, np.zeros(3), np.eye(3), joint_set=WassersteinSet(0.3)).run(Y)
    b = WassersteinKalmanFilter(sys, np.zeros(3), np.eye(3), 0.3).run(Y)
    assert rel(a.x, b.x) < 1e-5 and rel(a.P, b.P) < 1e-5


def test_unknown_input_with_nominal_sets_is_ise():
    sys, Y = _system(2, G=True)
    a = SDPRobustFilter(sys, np.zeros(3), np.eye(3)).run(Y)
    b = ISE(sys, np.zeros(3), np.eye(3)).run(Y)
    assert rel(a.x, b.x) < 1e-6 and rel(a.P, b.P) < 1e-6
    assert a.d.shape == b.d.shape == (8, 1)  # (an empty d would pass allclose by broadcasting)
    assert np.allclose(a.d, b.d, rtol=1e-9, atol=1e-12)


def test_user_defined_set_reduces_to_the_moment_set():
    sys, Y = _system(3)
    a = SDPRobustFilter(sys, np.zeros(3), np.eye(3), state_set=SpectralTrace(a=1.3, b=100.0)).run(Y)
    b = DRE(sys, np.zeros(3), np.eye(3), MomentSet(theta2=1.3)).run(Y)
    assert rel(a.x, b.x) < 1e-5 and rel(a.P, b.P) < 1e-5
    tight = SDPRobustFilter(
        sys, np.zeros(3), np.eye(3), state_set=SpectralTrace(a=1.3, b=1.1), noise_set=KLSet(0.05)
    ).run(Y)
    assert np.all(np.isfinite(tight.x)) and np.all(np.linalg.eigvalsh(tight.P) > 0)


def test_batched_equals_looped_and_missing_rows():
    sys, Y = _system(4)
    Yb = np.stack([Y, Y[::-1]])
    Yb[1, 3, 0] = np.nan
    Yb[0, 5, :] = np.nan
    f = SDPRobustFilter(sys, np.zeros(3), np.eye(3), joint_set=WassersteinSet(0.2))
    batched = f.run(Yb)
    for b in range(2):
        single = SDPRobustFilter(sys, np.zeros(3), np.eye(3), joint_set=WassersteinSet(0.2)).run(Yb[b])
        assert np.max(np.abs(batched.x[b] - single.x)) <= 1e-12 * np.max(np.abs(single.x))
    # no row at step 6 of trial 0: the largest-trace member (1 + rho / sqrt(tr P^-))^2 P^-
    P5 = batched.P[0, 4]
    Pp = _A[4] @ P5 @ _A[4].T + 0.1 * np.eye(3)
    assert np.allclose(batched.P[0, 5], (1 + 0.2 / np.sqrt(np.trace(Pp))) ** 2 * Pp, rtol=1e-12)


def test_refuses_what_it_cannot_describe():
    sys, _ = _system(5)

    @dataclass(frozen=True)
    class Tightened(MomentSet):
        trace_bound: float = 1.0

    with pytest.raises(AmbiguitySetError, match="state_set"):
        SDPRobustFilter(sys, np.zeros(3), np.eye(3), state_set=Tightened(theta2=1.2))
    with pytest.raises(ValueError, match="scalar"):
        SDPRobustFilter(sys, np.zeros(3), np.eye(3), noise_set=KLSet([0.1, 0.2]))


# ------------------------------------------------------------------------------------------------
# the unknown-input structure (Steps 1-3, then a robust Step 4 on (e*, z)): W- and KL-DRISE
def _g_system(seed: int, n: int = 3, l: int = 3, p: int = 1, steps: int = 8):
    rng = np.random.default_rng(seed)
    A = 0.95 * np.linalg.qr(rng.standard_normal((n, n)))[0]
    sys = LTVSystem(
        A=A,
        C=rng.standard_normal((l, n)),
        Q=0.1 * np.eye(n),
        R=np.diag(rng.uniform(0.2, 0.6, l)),
        G=rng.standard_normal((n, p)),
    )
    return sys, rng.standard_normal((steps, l))


def _per_step(sys, res, x0, P0, updates):
    """Gains and covariances of each update from the same priors (those of the run ``res``)."""
    from drise_opt import predict
    from drise_opt.verify import update_gain

    H = sys.horizon(0, res.x.shape[0])
    out = [[] for _ in updates]
    x, P = x0[None], P0[None]
    for i in range(res.x.shape[0]):
        m = StepMatrices(A=H.A[i][None], Q=H.Q[i][None], C=H.C[i][None], R=H.R[i][None], G=H.G[i][None])
        _, P_pred = predict(x, P, m)
        for j, up in enumerate(updates):
            out[j].append(update_gain(up, P_pred[0], m))
        x, P = res.x[i][None], res.P[i][None]
    return out


def _kernel(est):
    return lambda xp, Pp, y, m: est._kernel.update(xp, Pp, y, m, **est._params)


@pytest.mark.parametrize("seed,kind,param", [(0, "W", 0.3), (1, "W", 0.6), (2, "KL", 0.05), (3, "KL", 0.3)])
def test_w_and_kl_drise_agree_with_the_sdp_filter_along_a_run(seed, kind, param):
    """Relative agreement on the run's x, P, d and on every step's gain and covariance (same priors)."""
    sys, Y = _g_system(seed)
    x0, P0 = np.zeros(3), np.eye(3)
    if kind == "W":
        closed = DRISE(sys, x0, P0, state_set=WassersteinSet(param))
        sdp = SDPRobustFilter(sys, x0, P0, joint_set=WassersteinSet(param))
    else:
        closed = DRISE(sys, x0, P0, state_set=KLSet(param))
        sdp = SDPRobustFilter(sys, x0, P0, prior_set=KLSet(param))
    a, b = closed.run(Y), sdp.run(Y)
    # The bound, 1e-5, on everything. The bare SDPs gave up to 1.8e-5 (W, a step's gain)
    # and 7.6e-6 (KL): interior-point matrices. The references now polish them - the joint ball's
    # gain by Newton on the Gelbrich dual (sdp/gelbrich_dual.py), the KL ball's largest-trace
    # member by Newton on its KKT system (sdp/kl_polish.py) - and measure W <= 5.4e-8 (what is
    # left is Frank-Wolfe's tolerance) and KL <= 7.6e-15
    tol = 1e-5
    for name in ("x", "P", "d", "Pd"):
        assert rel(getattr(b, name), getattr(a, name)) < tol, name
    worst_K = worst_P = 0.0
    for (Ka, Pa), (Kb, Pb) in zip(*_per_step(sys, a, x0, P0, [_kernel(closed), _kernel(sdp)]), strict=True):
        worst_K, worst_P = max(worst_K, rel(Kb, Ka)), max(worst_P, rel(Pb, Pa))
    assert worst_K < tol and worst_P < tol, (worst_K, worst_P)
    # the SDPs alone do not get there: the polished references are what is checked
    assert max(worst_K, worst_P) < (1e-6 if kind == "W" else 1e-8), (worst_K, worst_P)
    # and the structure matters: not the plain (state-only) filter on the same record
    plain = WassersteinKalmanFilter(sys, x0, P0, param) if kind == "W" else KLRobustKalmanFilter(sys, x0, P0, param)
    assert rel(plain.run(Y).x, a.x) > 1e-2


def test_the_sdp_filter_reduces_to_ise_and_to_the_plain_filters():
    sys, Y = _g_system(4)
    x0, P0 = np.zeros(3), np.eye(3)
    ise = ISE(sys, x0, P0).run(Y)
    for kw in ({"joint_set": WassersteinSet(0.0)}, {"prior_set": KLSet(0.0)}):
        r = SDPRobustFilter(sys, x0, P0, **kw).run(Y)
        for name in ("x", "P", "d"):
            assert rel(getattr(r, name), getattr(ise, name)) < 1e-10, (kw, name)
    plain, Yp = _system(6)  # no G: the KL Kalman filter is the prior-set filter
    a = SDPRobustFilter(plain, np.zeros(3), np.eye(3), prior_set=KLSet(0.1)).run(Yp)
    b = KLRobustKalmanFilter(plain, np.zeros(3), np.eye(3), 0.1).run(Yp)
    assert rel(a.x, b.x) < 1e-5 and rel(a.P, b.P) < 1e-5


def test_the_kl_joint_saddle_is_not_kl_drise():
    """A KL ball on the joint of (e*, z) gives ISE's gain with a tilted posterior (Levy-Nikoukhah
    2004, static), not KL-DRISE's prior tilt (Levy-Nikoukhah 2013): they differ by > 1 %."""
    sys, Y = _g_system(5, steps=3)
    x0, P0 = np.zeros(3), np.eye(3)
    joint = SDPRobustFilter(sys, x0, P0, joint_set=KLSet(0.1))
    tilt = DRISE(sys, x0, P0, state_set=KLSet(0.1))
    ise = ISE(sys, x0, P0)
    res = joint.run(Y)
    (Kj, Pj), (Kt, _), (Ki, Pi) = (
        c[0] for c in _per_step(sys, res, x0, P0, [_kernel(joint), _kernel(tilt), _kernel(ise)])
    )
    assert rel(Kj, Ki) < 1e-5  # the nominal (ISE) gain is the min-max gain of the joint ball
    assert rel(Kj, Kt) > 1e-2
    from drise_opt.ambiguity.kl import KLSet as _K

    V = _K(0.1).least_favourable(Pi).covariance  # the tilt of ISE's posterior
    assert rel(Pj, V) < 1e-5


def test_prior_set_refuses_independent_sets():
    sys, _ = _g_system(7)
    with pytest.raises(ValueError, match="prior_set combines with joint_set only"):
        SDPRobustFilter(sys, np.zeros(3), np.eye(3), prior_set=KLSet(0.1), state_set=MomentSet(theta2=1.2))
