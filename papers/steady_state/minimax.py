"""Is the stationary SDP's constant gain minimax against stationary noise in the Gelbrich balls?

The noise-centric DRKF paper states that its steady-state filter is asymptotically minimax in the
worst-case mean-square error. For a constant gain K the stationary error covariance solves the
Lyapunov equation ``P = F (A P A^T + Sigma_w) F^T + K Sigma_v K^T`` (``F = I - K C``), linear in
``(Sigma_w, Sigma_v)``, so ``tr P = <Lw, Sigma_w> + <Lv, Sigma_v>`` and the worst case of a given
gain over the two balls is two small SDPs (a linear objective over each Gelbrich ball). This
script computes, on the double integrator of the papers (dt = 0.2, Q = R = 0.01 I, radius 0.03 on
both), for the nominal Kalman gain, the stationary SDP's gain and the per-step recursion's limit:
the stationary MSE under the nominal noise, under the stationary least-favourable noise, and the
worst case over the balls; and checks the stationary MSE of the SDP gain under its least-favourable
noise by Monte Carlo (Gaussian noise, 200 runs x 3,000 steps, the first 500 dropped).

    python papers/steady_state/minimax.py       # writes papers/steady_state/minimax.md (~1 min)
"""

from __future__ import annotations

from pathlib import Path

import cvxpy as cp
import numpy as np
import scipy.linalg

import drise_opt as do
from drise_opt.ambiguity import NoiseCentricSet
from drise_opt.ambiguity.protocol import Moments, Nominal
from drise_opt.filters.steady_state import kalman_dare
from drise_opt.sdp.runner import run_problem
from drise_opt.sdp.stationary import NoiseCentricSDP

HERE = Path(__file__).resolve().parent
DT, RADIUS = 0.2, 0.03


def system():
    A = np.array([[1, DT, 0, 0], [0, 1, 0, 0], [0, 0, 1, DT], [0, 0, 0, 1.0]])
    C = np.array([[1, 0, 0, 0], [0, 0, 1, 0.0]])
    return A, C, 0.01 * np.eye(4), 0.01 * np.eye(2)


def stationary_mse(K, A, C, Sw, Sv) -> float:
    """``tr P`` of the constant-gain filter's stationary error (posterior) covariance."""
    F = np.eye(A.shape[0]) - K @ C
    Phi = F @ A
    P = scipy.linalg.solve_discrete_lyapunov(Phi, F @ Sw @ F.T + K @ Sv @ K.T)
    return float(np.trace(P))


def worst_case(K, A, C, Q, R, radius) -> float:
    """``max tr P`` over Sigma_w, Sigma_v in the Gelbrich balls (the objective is linear in them)."""
    F = np.eye(A.shape[0]) - K @ C
    Phi = F @ A
    Wt = scipy.linalg.solve_discrete_lyapunov(Phi.T, np.eye(A.shape[0]))  # sum_k (Phi^k)^T Phi^k
    Lw, Lv = F.T @ Wt @ F, K.T @ Wt @ K
    total = 0.0
    ball = do.WassersteinSet(radius)
    for L, N in ((Lw, Q), (Lv, R)):
        c = float(np.trace(N)) / N.shape[0]
        S = cp.Variable(N.shape, symmetric=True)
        prob = cp.Problem(cp.Maximize(cp.trace(L @ S)), [S >> 0] + ball.constraints(Moments(S), Nominal(N / c, c)))
        run_problem(prob, what="worst case of a constant gain")
        total += float(prob.value) * c
    return total


def monte_carlo(K, A, C, Sw, Sv, runs=200, steps=3000, burn=500, seed=0) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    n, l = A.shape[0], C.shape[0]
    Lw, Lv = np.linalg.cholesky(Sw), np.linalg.cholesky(Sv)
    x = np.zeros((runs, n))
    xh = np.zeros((runs, n))
    F = np.eye(n) - K @ C
    acc = np.zeros(runs)
    for k in range(steps):
        x = x @ A.T + rng.standard_normal((runs, n)) @ Lw.T
        y = x @ C.T + rng.standard_normal((runs, l)) @ Lv.T
        xh = (xh @ A.T) @ F.T + y @ K.T
        if k >= burn:
            acc += np.sum((x - xh) ** 2, axis=1)
    per_run = acc / (steps - burn)
    return float(per_run.mean()), float(1.96 * per_run.std(ddof=1) / np.sqrt(runs))


def main() -> str:
    A, C, Q, R = system()
    sets = NoiseCentricSet(do.WassersteinSet(RADIUS), do.WassersteinSet(RADIUS))
    sdp = NoiseCentricSDP(A, C, Q, R, sets)
    st = sdp.stationary()
    P = st.P
    for _ in range(300):  # the per-step recursion's fixed point
        s = sdp.step(A @ P @ A.T)
        P = s.P
    Pp, _ = kalman_dare(A, C, Q, R)
    gains = {
        "Kalman (nominal Q, R)": Pp @ C.T @ np.linalg.inv(C @ Pp @ C.T + R),
        "stationary SDP (steady-state DRKF)": st.gain,
        "per-step limit": s.gain,
    }
    lines = [
        f"Double integrator (dt = {DT}), Q = R = 0.01 I, Gelbrich radius {RADIUS} on both. "
        "Stationary tr P of each constant gain.",
        "",
        "| gain | nominal noise | least-favourable stationary noise | worst case over the balls |",
        "|---|---|---|---|",
    ]
    for name, K in gains.items():
        lines.append(
            f"| {name} | {stationary_mse(K, A, C, Q, R):.6f} | {stationary_mse(K, A, C, st.Sigma_w, st.Sigma_v):.6f}"
            f" | {worst_case(K, A, C, Q, R, RADIUS):.6f} |"
        )
    m, h = monte_carlo(st.gain, A, C, st.Sigma_w, st.Sigma_v)
    lines += [
        "",
        f"stationary SDP value tr X* = {st.value:.6f}; Monte Carlo of the SDP gain under its "
        f"least-favourable noise: {m:.6f} +- {h:.6f} (95 %, 200 runs x 2,500 steps).",
    ]
    text = "\n".join(lines)
    (HERE / "minimax.md").write_text("Generated by `python papers/steady_state/minimax.py`.\n\n" + text + "\n")
    print(text)
    return text


if __name__ == "__main__":
    main()
