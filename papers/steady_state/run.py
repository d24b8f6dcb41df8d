"""Does the per-step robust recursion converge to the stationary SDP's solution?

Jang, Hakobyan & Yang state it for their steady-state DR Kalman filters: for the prior-centric
ball of "On the steady-state distributionally robust Kalman filter" (2025; a Gelbrich ball around
the propagated prior ``A X A^T + Q``, theta_v = 0, under a radius bound) and for the noise-centric
balls of "Distributionally robust Kalman filter" (2025; Gelbrich balls around Q and R). This script
measures, for both formulations, the relative gap in ``tr P`` and in the gain between the fixed
point of the per-step SDP recursion (iterated until its step is below 1e-9) and the stationary
SDP, on

* their convergence example (A = [[0.1, 1], [0, 1.2]], C = [1, -1], Q = I, R = 1: the system of
  the repository's ``convergence_check.py`` for the steady-state paper),
* their 4-state double integrator (dt = 0.2, C measures the positions, Q = R = 0.01 I),
* the 2-state example of the DRISE reliability issue (Q = R = 0.1 I);

at the radii 0.01 .. 0.3 on both balls and at the papers' own sufficient radius bounds for the
convergence of the per-step iteration (:func:`drise_opt.sdp.stationary.convergence_radii`, which
also writes the bounds into the second table).

    python papers/steady_state/run.py          # writes papers/steady_state/gap.md (a few minutes)
"""

from __future__ import annotations

import sys
from pathlib import Path

import cvxpy as cp
import numpy as np

import drise_opt as do
from drise_opt.ambiguity import NoiseCentricSet
from drise_opt.sdp.runner import run_problem
from drise_opt.sdp.stationary import NoiseCentricSDP, convergence_radii, unbiased_posterior

HERE = Path(__file__).resolve().parent


def systems():
    dt = 0.2
    A4 = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1.0]])
    C4 = np.array([[1, 0, 0, 0], [0, 0, 1, 0.0]])
    return {
        "JHY convergence example": (np.array([[0.1, 1.0], [0.0, 1.2]]), np.array([[1.0, -1.0]]), np.eye(2), np.eye(1)),
        "JHY double integrator": (A4, C4, 0.01 * np.eye(4), 0.01 * np.eye(2)),
        "DRISE reliability example": (
            np.array([[-0.9, -0.8], [0.0, -0.5]]),
            np.array([[-0.4, 0.5], [0.7, 0.7]]),
            0.1 * np.eye(2),
            0.1 * np.eye(2),
        ),
    }


def _prior_ball_sdp(A, C, Q, R, radius, P_prev=None):
    """max tr X s.t. X <= Kalman posterior of (Xp, R), G(Xp, Xhat) <= radius, Xhat = A P A^T + Q
    (P = P_prev given: one step; P = X: the stationary problem). Returns (X, Xp) in caller's units."""
    n = A.shape[0]
    c = float(np.trace(Q)) / n
    X = cp.Variable((n, n), symmetric=True)
    Xp = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, n))
    Xhat = (A @ X @ A.T if P_prev is None else A @ (P_prev / c) @ A.T) + Q / c
    L1 = cp.bmat([[Xp - X, Xp @ C.T], [C @ Xp, C @ Xp @ C.T + R / c]])
    L2 = cp.bmat([[Xhat, Y], [Y.T, Xp]])
    cons = [
        0.5 * (L1 + L1.T) >> 0,
        0.5 * (L2 + L2.T) >> 0,
        cp.trace(Xhat + Xp - 2 * Y) <= radius**2 / c,
        X >> 0,
        Xp >> 0,
    ]
    prob = cp.Problem(cp.Maximize(cp.trace(X)), cons)
    for tol in (1e-9, 1e-8, 1e-7):
        try:
            run_problem(
                prob,
                what="prior-ball SDP",
                fallback=None if tol < 1e-7 else "SCS",
                problem_opts={"CLARABEL": {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}},
            )
            break
        except do.errors.SolverFailure:
            if tol == 1e-7:
                raise
    Xpv = 0.5 * (Xp.value + Xp.value.T) * c
    K, P = unbiased_posterior(Xpv, C, R)
    return P, K


def _iterate(step, P0, tol=1e-9, max_iter=300):
    P = P0
    for k in range(max_iter):
        Pn, K = step(P)
        if np.linalg.norm(Pn - P) <= tol * np.linalg.norm(Pn):
            return Pn, K, k + 1
        P = Pn
    return P, K, max_iter


def _noise_row(name, A, C, Q, R, rw, rv, label):
    sets = NoiseCentricSet(do.WassersteinSet(rw), do.WassersteinSet(rv))
    sdp = NoiseCentricSDP(A, C, Q, R, sets)
    try:
        st = sdp.stationary()
        Pl, Kl, it = _iterate(lambda P: (lambda s: (s.P, s.gain))(sdp.step(A @ P @ A.T)), st.P)
    except do.errors.SolverFailure:
        return (name, "noise-centric", label, np.nan, np.nan, 0, np.nan)  # reported as a failure
    return (
        name,
        "noise-centric",
        label,
        float(np.trace(st.P)),
        float(np.trace(Pl)),
        it,
        float(np.abs(Kl - st.gain).max() / np.abs(st.gain).max()),
    )


def _prior_row(name, A, C, Q, R, r, label):
    try:
        Ps, Ks = _prior_ball_sdp(A, C, Q, R, r)
        Pl, Kl, it = _iterate(lambda P: _prior_ball_sdp(A, C, Q, R, r, P), Ps)
    except do.errors.SolverFailure:
        return (name, "prior-centric", label, np.nan, np.nan, 0, np.nan)  # reported as a failure
    return (
        name,
        "prior-centric",
        label,
        float(np.trace(Ps)),
        float(np.trace(Pl)),
        it,
        float(np.abs(Kl - Ks).max() / np.abs(Ks).max()),
    )


def gap_rows(radii=(0.01, 0.03, 0.1, 0.3)):
    rows, bounds = [], []
    for name, (A, C, Q, R) in systems().items():
        b = convergence_radii(A, C, Q, R)
        bounds.append((name, b))
        for r in radii:
            rows.append(_noise_row(name, A, C, Q, R, r, r, f"{r:g}"))  # Gelbrich balls of radius r on Q and R
            rows.append(_prior_row(name, A, C, Q, R, r, f"{r:g}"))  # the steady-state paper, theta_v = 0
            print(rows[-2], rows[-1], file=sys.stderr)
        rows.append(
            _noise_row(name, A, C, Q, R, b.theta_w, b.theta_v, f"their bound ({b.theta_w:.3g}, {b.theta_v:.3g})")
        )
        if b.theta_x is not None:
            rows.append(_prior_row(name, A, C, Q, R, b.theta_x, f"their bound {b.theta_x:.3g}"))
        print(rows[-2], rows[-1], file=sys.stderr)
    return rows, bounds


def main() -> str:
    rows, bounds = gap_rows()
    lines = [
        "| system | phi_T | theta_w bound | theta_v bound | theta_x bound (prior-centric) |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {name} | {b.phi:.4g} | {b.theta_w:.3g} | {b.theta_v:.3g} | "
        f"{'none' if b.theta_x is None else f'{b.theta_x:.3g}'} |"
        for name, b in bounds
    ]
    lines += [
        "",
        "| system | ball | radius | tr P, stationary SDP | tr P, per-step limit | steps | gain gap (rel, max entry) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, kind, r, ts, tl, it, g in rows:
        if not it:
            lines.append(f"| {name} | {kind} | {r} | SDP not solved (Clarabel and SCS: optimal_inaccurate) | | | |")
            continue
        lines.append(f"| {name} | {kind} | {r} | {ts:.6g} | {tl:.6g} | {it} | {g:.2e} |")
    text = "\n".join(lines)
    (HERE / "gap.md").write_text("Generated by `python papers/steady_state/run.py`.\n\n" + text + "\n")
    print(text)
    return text


if __name__ == "__main__":
    main()
