"""Closed forms against the min-max SDP along runs (drise_opt.verify)."""

import numpy as np
import pytest

from drise_opt import MomentSet, ParameterRangeError
from drise_opt.cli import main
from drise_opt.experiments.linear import LinearScenario, linear_target, simulate_linear
from drise_opt.sdp import MinimaxProblem
from drise_opt.verify import check_step, closed_form_update, verify_run

P0 = np.diag([1.0, 1.0, 0.1, 0.1])


@pytest.fixture(scope="module")
def run500():
    sc = LinearScenario(steps=500, outlier_prob=0.0)
    system = linear_target(sc)
    _, Y, _ = simulate_linear(sc, np.random.default_rng(3))
    return system, Y


@pytest.mark.parametrize(
    "method,sx,sv,form",
    [
        ("dre", MomentSet(theta1=0.5, theta2=1.3), MomentSet(theta2=1.1), "paper"),
        ("drise", MomentSet(theta1=0.5, theta2=1.3), MomentSet(theta2=1.1), "paper"),
        ("drise", MomentSet(theta2=1.0), MomentSet(theta2=1.2), "consistent"),
        ("dre", MomentSet(theta2=1.2, theta3=0.7), MomentSet(theta2=1.1), "paper"),  # one-sided theta3
    ],
)
def test_closed_form_is_exact_along_500_steps(run500, method, sx, sv, form):
    """theta3 of one set zero: the closed form is the min-max solution at every step (1e-5 rel.)."""
    system, Y = run500
    v = verify_run(system, np.zeros(4), P0, Y, method=method, state_set=sx, noise_set=sv, form=form, every=1)
    assert v.k.size == 500
    assert v.gain_rel_err.max() < 1e-5
    assert v.cov_rel_err.max() < 1e-5
    assert np.abs(v.gap).max() < 1e-6 * v.minimax.max()
    assert v.worst_state_is_theta2.all()


def _mse(K, C, Mx, Mv, dx, dv):
    """Exact MSE of x_hat = x_bar + K (y - C x_bar) for independent x, v with the given moments."""
    A = np.eye(K.shape[0]) - K @ C
    b = A @ dx - K @ dv  # error mean
    cov = A @ (Mx - np.outer(dx, dx)) @ A.T + K @ (Mv - np.outer(dv, dv)) @ K.T
    return float(np.trace(cov) + b @ b)


def test_with_both_mean_shifts_the_gap_is_positive_and_the_sdp_is_right(run500):
    system, Y = run500
    sx, sv = MomentSet(theta2=1.3, theta3=0.5), MomentSet(theta2=1.1, theta3=0.5)
    Y = Y[:40]
    v1 = verify_run(system, np.zeros(4), P0, Y, method="drise", state_set=sx, noise_set=sv, every=8)
    v2 = verify_run(system, np.zeros(4), P0, Y, method="drise", state_set=sx, noise_set=sv, every=8)
    assert np.all(v1.gap > 1e-3)
    np.testing.assert_allclose(v1.gap, v2.gap, rtol=1e-6)
    assert np.all(v1.excess > 1e-3 * v1.minimax)  # the closed-form gain is not min-max optimal
    assert np.all(v1.bound_slack < 0)  # and its covariance understates its own worst case
    # brute force at one step: random members of the sets (M = theta2 P, shifts on the ellipsoid
    # boundaries, random directions) never exceed the SDP min-max value for the SDP gain, but some
    # exceed it for the closed-form gain
    H = system.horizon(0, 1)
    from drise_opt.filters.common import predict
    from tests.helpers import step_matrices

    _, P_pred = predict(np.zeros((1, 4)), P0[None], step_matrices(H.C[0], H.R[0], A=H.A[0], Q=H.Q[0]))
    P_pred = P_pred[0]
    C, R, G = H.C[0], H.R[0], H.G[0]
    res = MinimaxProblem(4, 4, 2, sx, sv).solve(P_pred, C, R, G)
    K_c, P_c = closed_form_update("drise", P_pred, C, R, G, sx, sv)
    rng = np.random.default_rng(0)
    Lp, Lr = np.linalg.cholesky(P_pred), np.linalg.cholesky(R)
    best_sdp = best_closed = 0.0
    for _ in range(3000):
        u, w = rng.standard_normal(4), rng.standard_normal(4)
        dx = np.sqrt(sx.theta3) * Lp @ (u / np.linalg.norm(u))
        dv = np.sqrt(sv.theta3) * Lr @ (w / np.linalg.norm(w))
        Mx, Mv = sx.theta2 * P_pred, sv.theta2 * R
        best_sdp = max(best_sdp, _mse(res.gain, C, Mx, Mv, dx, dv))
        best_closed = max(best_closed, _mse(K_c, C, Mx, Mv, dx, dv))
    assert best_sdp <= res.minimax_value * (1 + 1e-7)
    assert best_closed > res.minimax_value
    assert best_closed > np.trace(P_c)


def test_check_step_for_a_nominal_point_matches_kalman():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, 3))
    P = A @ A.T + np.eye(3)
    C = rng.standard_normal((2, 3))
    R = np.eye(2)
    prob = MinimaxProblem(3, 2, 0)
    c = check_step(prob, "dre", P, C, R, None, MomentSet(), MomentSet())
    assert c.gain_err < 1e-7 and abs(c.gap) < 1e-7


def test_verify_bad_options(run500):
    system, Y = run500
    with pytest.raises(ParameterRangeError, match="method must be one of"):
        verify_run(system, np.zeros(4), P0, Y[:5], method="kf")
    with pytest.raises(ParameterRangeError, match="every must be an integer >= 1"):
        verify_run(system, np.zeros(4), P0, Y[:5], every=0)


def test_verify_command(tmp_path, capsys):
    out = tmp_path / "v"
    assert main(["verify", "--steps", "20", "--every", "5", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "max |K_sdp - K_closed|" in text
    assert {"verify.csv", "verify.png", "verify.pdf"} <= {p.name for p in out.iterdir()}
    assert len((out / "verify.csv").read_text().splitlines()) == 1 + 4


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["verify", "--theta1x", "1.5"], "argument --theta1x: expected a number in [0, 1]"),
        (["verify", "--theta2v", "0.5"], "argument --theta2v: expected a number in [1, 100]"),
        (["verify", "--method", "kf"], "invalid choice"),
        (["verify", "--every", "0"], "positive integer"),
        (["verify", "--theta3x", "nan"], "argument --theta3x: expected a number in [0, 100], got 'nan'"),
    ],
)
def test_verify_bad_options_exit_2(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as ei:
        main(argv + ["--out", str(tmp_path)])
    assert ei.value.code == 2
    assert needle in capsys.readouterr().err


def test_verify_command_reports_the_indefinite_paper_form(tmp_path, capsys):
    code = main(
        ["verify", "--theta2x", "1.0", "--theta2v", "1.2", "--steps", "5", "--out", str(tmp_path), "--no-progress"]
    )
    assert code == 1
    assert "form='consistent'" in capsys.readouterr().err
