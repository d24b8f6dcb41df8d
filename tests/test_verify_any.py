"""verify_run for any estimator and any sets (issue 10, item 5).

The update function and the ambiguity set below are written here, not in the library; the
library's public pieces they use are ``predict``-compatible kernels' contract (``StepMatrices``,
``StepOutput``) and the ``AmbiguitySet`` protocol. Each check can fail: a deliberately wrong gain
is flagged, and a closed form is reported sub-optimal for a set it was not derived for.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import pytest

import drise_opt as do
from drise_opt import DRE, DRISE, KalmanFilter, LTVSystem, MomentSet, WassersteinKalmanFilter
from drise_opt.ambiguity import AmbiguitySet, WassersteinSet
from drise_opt.errors import ParameterRangeError
from drise_opt.filters import StepMatrices, StepOutput
from drise_opt.verify import verify_run


@dataclass(frozen=True)
class TraceCapped(AmbiguitySet):
    """Covariances with ``Sigma <= a N`` and ``tr Sigma <= b tr N`` (a user's set)."""

    a: float = 1.3
    b: float = 100.0

    def constraints(self, moments, nominal):
        S, N = moments.cov, nominal.matrix
        return [S << self.a * N, cp.trace(S) <= self.b * float(np.trace(N))]


def inflated_kalman(a: float, gain_factor: float = 1.0):
    """A user's update: the Kalman update with the prior inflated to ``a P^-`` (DRE with eps = 0).

    ``gain_factor != 1`` scales the gain: a deliberately wrong estimator.
    """

    def update(x_pred, P_pred, y, m: StepMatrices):
        C, R = m.C[0], m.R[0]
        V = a * P_pred[0]
        S = C @ V @ C.T + R
        K = gain_factor * np.linalg.solve(S, C @ V).T
        x = x_pred + (y - x_pred @ C.T) @ K.T
        A = np.eye(V.shape[0]) - K @ C
        P = A @ V @ A.T + K @ R @ K.T  # the covariance of this gain under (a P^-, R)
        s = y - x_pred @ C.T
        return StepOutput(x=x, P=P[None], innovation=s, normalized_innovation=s)

    return update


def _system(seed=0, G=False):
    rng = np.random.default_rng(seed)
    n, l = 3, 2
    A = 0.95 * np.linalg.qr(rng.standard_normal((n, n)))[0]
    kw = dict(G=rng.standard_normal((n, 1))) if G else {}
    sys = LTVSystem(A=A, C=rng.standard_normal((l, n)), Q=0.1 * np.eye(n), R=np.diag([0.3, 0.5]), **kw)
    return sys, rng.standard_normal((12, l))


def test_a_user_update_with_a_user_set_is_min_max():
    sys, Y = _system(0)
    v = verify_run(sys, np.zeros(3), np.eye(3), Y, method=inflated_kalman(1.3), state_set=TraceCapped(1.3), every=3)
    s = v.summary()
    assert s["steps_checked"] == 4 and v.method == "update"
    assert s["max_gain_rel_err"] < 1e-5 and s["max_cov_rel_err"] < 1e-5, s
    assert abs(s["max_rel_excess"]) < 1e-6 and s["worst_state_is_theta2"] is None
    assert v.ok and v.failures() == []
    assert "min-max solution at rtol 1e-05:          yes" in v.format()


def test_a_wrong_gain_is_flagged():
    sys, Y = _system(0)
    v = verify_run(
        sys,
        np.zeros(3),
        np.eye(3),
        Y,
        method=inflated_kalman(1.3, gain_factor=1.05),
        state_set=TraceCapped(1.3),
        every=3,
    )
    assert not v.ok
    text = " ".join(v.failures())
    assert "gain differs" in text and "sub-optimal" in text
    assert v.summary()["max_gain_rel_err"] > 1e-2 and v.summary()["max_rel_excess"] > 1e-4
    assert "NO" in v.format()


def test_a_closed_form_is_refuted_for_a_set_it_was_not_derived_for():
    """With a binding trace cap the least-favourable prior is not 1.3 P^-: DRE's gain is not min-max."""
    sys, Y = _system(1)
    tight = TraceCapped(a=1.3, b=1.05)
    v = verify_run(
        sys,
        np.zeros(3),
        np.eye(3),
        Y,
        method=DRE(sys, np.zeros(3), np.eye(3), MomentSet(theta2=1.3)),
        state_set=tight,
        every=4,
    )
    assert v.method == "DRE"
    assert v.summary()["max_gain_rel_err"] > 1e-3
    assert np.all(v.excess >= -1e-7 * v.minimax)  # J(K_DRE) >= min-max: certified sub-optimality
    assert not v.ok


@pytest.mark.parametrize(
    "make,sets",
    [
        (lambda s: KalmanFilter(s, np.zeros(3), np.eye(3)), {}),
        (lambda s: WassersteinKalmanFilter(s, np.zeros(3), np.eye(3), 0.3), {"joint_set": WassersteinSet(0.3)}),
        (
            lambda s: DRE(s, np.zeros(3), np.eye(3), MomentSet(theta2=1.2), MomentSet(theta2=1.1)),
            {"state_set": MomentSet(theta2=1.2), "noise_set": MomentSet(theta2=1.1)},
        ),
    ],
)
def test_estimator_instances_are_verified_with_their_own_update(make, sets):
    sys, Y = _system(2)
    v = verify_run(sys, np.zeros(3), np.eye(3), Y[:6], method=make(sys), every=2, **sets)
    # values to ~1e-10; the SDP's matrices to ~1e-5 where the problem is flat (the Wasserstein
    # ball: 1.5e-5 on the gain measured), hence the tolerance
    assert v.summary()["max_gain_rel_err"] < 3e-5 and v.summary()["max_cov_rel_err"] < 3e-5
    assert abs(v.summary()["max_rel_excess"]) < 1e-8
    assert v.failures(rtol=1e-4) == []


def test_drise_instance_against_the_unbiased_sdp():
    sys, Y = _system(3, G=True)
    sx, sv = MomentSet(theta2=1.2), MomentSet(theta2=1.1)
    est = DRISE(sys, np.zeros(3), np.eye(3), sx, sv)
    v = verify_run(sys, np.zeros(3), np.eye(3), Y[:6], method=est, state_set=sx, noise_set=sv, every=2)
    legacy = verify_run(sys, np.zeros(3), np.eye(3), Y[:6], method="drise", state_set=sx, noise_set=sv, every=2)
    assert v.ok and legacy.ok
    np.testing.assert_allclose(v.minimax, legacy.minimax, rtol=1e-9)


def test_public_api_and_refusals():
    assert do.predict is do.filters.predict and do.StepMatrices is StepMatrices
    sys, Y = _system(4)
    other, _ = _system(5)
    with pytest.raises(ParameterRangeError, match="built on the system"):
        verify_run(sys, np.zeros(3), np.eye(3), Y, method=KalmanFilter(other, np.zeros(3), np.eye(3)))
    with pytest.raises(ParameterRangeError, match="method must be one of"):
        verify_run(sys, np.zeros(3), np.eye(3), Y, method=42)
    clipped = DRE(sys, np.zeros(3), np.eye(3), MomentSet(theta2=1.2), contamination=do.Contamination(eps=0.3))
    Yout = Y.copy()
    Yout[0] = 50.0  # an outlier: the clipped update is not affine there
    with pytest.raises(ParameterRangeError, match="not affine"):
        verify_run(sys, np.zeros(3), np.eye(3), Yout, method=clipped, state_set=MomentSet(theta2=1.2))
    with pytest.raises(ParameterRangeError, match="closed form"):
        verify_run(sys, np.zeros(3), np.eye(3), Y, method="dre", state_set=TraceCapped())


USER_FILE = """
import numpy as np
from drise_opt import StepOutput


def kalman(x_pred, P_pred, y, m):
    C, R, V = m.C[0], m.R[0], P_pred[0]
    K = np.linalg.solve(C @ V @ C.T + R, C @ V).T
    s = y - x_pred @ C.T
    A = np.eye(V.shape[0]) - K @ C
    return x_pred + s @ K.T, (A @ V @ A.T + K @ R @ K.T)[None]
"""


def test_verify_command_with_a_user_update(tmp_path, capsys):
    from drise_opt.cli import main

    f = tmp_path / "mine.py"
    f.write_text(USER_FILE)
    out = tmp_path / "v"
    argv = [
        "verify",
        "--update",
        f"{f}:kalman",
        "--input",
        "no",
        "--theta2x",
        "1",
        "--steps",
        "10",
        "--every",
        "5",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "kalman (form=paper) vs min-max SDP over 2 steps" in text and "yes" in text
    # the Kalman gain against a Wasserstein ball: refuted (sub-optimal), reported, exit 0
    assert main(argv[:-3] + ["--set", "wasserstein", "--radius", "0.3", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "joint set: WassersteinSet(radius=0.3)" in text and "NO" in text and "sub-optimal" in text
    with pytest.raises(SystemExit) as ei:
        main(["verify", "--update", f"{f}:nothing", "--out", str(tmp_path / "w")])
    assert ei.value.code == 2 and "has no function 'nothing'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ei:
        main(["verify", "--set", "kl", "--out", str(tmp_path / "w")])
    assert ei.value.code == 2 and "--update" in capsys.readouterr().err
