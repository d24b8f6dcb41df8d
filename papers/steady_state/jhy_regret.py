"""A published comparison reproduced: the steady-state DRKF's MSE regret over the KF (Jang, Hakobyan & Yang).

"Distributionally robust Kalman filter" (Jang, Hakobyan & Yang, arXiv 2512.06286) plots, as a 3-D
surface over the two Gelbrich radii ``(theta_w, theta_v)``, the average MSE *regret* of its
steady-state noise-centric DRKF: the time-averaged ``||x_hat_t - x_t||^2`` of the DRKF run with
covariances *estimated* from little data, minus that of the Kalman filter that knows the true
covariances, on the same noise. The numbers behind that figure are published with the authors'
code (``results/3d_data/regret_3d_data_normal.csv``: mean and standard deviation over 100
experiments); ``PUBLISHED`` below holds the rows we re-run, rounded to 4 significant digits.

Their setting, as read in their paper's repository (facts; no code of theirs is used here):

* ``A = [[1, .2, 0, 0], [0, .2, .2, 0], [0, 0, .2, .2], [0, 0, 0, -1]]``, ``C`` measures states 1
  and 3; true noise Gaussian, ``Q = R = 0.01 I``; ``x_0 ~ N(0, 0.01 I)``; horizon ``T = 50``
  (51 measurements ``y_0 .. y_50``, the MSE averaged over ``t = 0 .. 50``); 100 experiments of one
  run each, experiment ``i`` seeded ``2024 + 12345 i``.
* Nominal covariances: EM (pykalman; covariances and offsets; start ``Q = R = I``; at most 100
  iterations, stopping when the log-likelihood gains at most 1e-4) on 10 outputs of an independent
  run, then the eigenvalues raised to at least 1e-4; the noise means are taken as known (zero).
* DRKF: the gain of the stationary SDP for the Gelbrich balls of radii ``theta_w`` around the
  estimated ``Q`` and ``theta_v`` around the estimated ``R`` (theirs also asks ``Sigma >=
  lambda_min(nominal) I``, which never binds: ``tests/sdp/test_stationary.py``), used from the first
  update ``x_hat_0 = K y_0`` on. KF: the time-varying Kalman filter with the true ``Q``, ``R``,
  prior ``N(0, 0.01 I)`` at ``t = 0``.

Ours: ``SteadyState(NoiseCentricFilter(...))`` (its stationary SDP, solved by Clarabel; the authors
used MOSEK) and ``KalmanFilter``; only the data generation and the EM step are in this script.
Two seedings:

* ``--seeds authors``: their seeds and draw order with NumPy's legacy generator, so each experiment
  sees their data (the remaining differences are EM/solver versions and round-off);
* ``--seeds independent``: fresh ``numpy.random.default_rng`` streams, an independent replication
  whose mean must agree with theirs within Monte Carlo error.

    pip install -e ".[papers]"                     # pykalman, the authors' EM, needed here only
    python papers/steady_state/jhy_regret.py       # both seedings, writes jhy_regret.md (~10 min)
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

import drise_opt as do
from drise_opt.ambiguity import NoiseCentricSet
from drise_opt.errors import DriseError
from drise_opt.filters import NoiseCentricFilter, SteadyState

HERE = Path(__file__).resolve().parent
A = np.array([[1.0, 0.2, 0.0, 0.0], [0.0, 0.2, 0.2, 0.0], [0.0, 0.0, 0.2, 0.2], [0.0, 0.0, 0.0, -1.0]])
C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
Q_TRUE, R_TRUE, P0 = 0.01 * np.eye(4), 0.01 * np.eye(2), 0.01 * np.eye(4)
T, N_EM, EXPERIMENTS, SEED_BASE = 50, 10, 100, 2024

#: (theta_w, theta_v) -> (mean, std) of the regret over their 100 experiments (their CSV, 4 digits).
PUBLISHED = {
    (0.01, 0.01): (0.5892, 0.5267),
    (0.02, 0.02): (0.4440, 0.4025),
    (0.05, 0.05): (0.2268, 0.2133),
    (0.1, 0.1): (0.1104, 0.09319),
    (0.2, 0.2): (0.05767, 0.04535),
    (0.5, 0.5): (0.03178, 0.02427),
    (1.0, 1.0): (0.02277, 0.01635),
    (2.0, 2.0): (0.01943, 0.01394),
    (5.0, 5.0): (0.01763, 0.01342),
    (7.0, 7.0): (0.01764, 0.01277),
    (10.0, 10.0): (0.01927, 0.01429),
    (0.1, 0.01): (0.1921, 0.1968),
    (0.1, 0.05): (0.1505, 0.1413),
    (0.1, 0.5): (0.04716, 0.03347),
    (0.1, 1.0): (0.06143, 0.06009),
    (0.1, 5.0): (0.1616, 0.1643),
    (0.1, 10.0): (0.2055, 0.2002),
    (0.01, 0.1): (0.2164, 0.1409),
    (0.5, 0.1): (0.04996, 0.03571),
    (1.0, 0.1): (0.03883, 0.02703),
    (5.0, 0.1): (0.02986, 0.02261),
    (10.0, 0.1): (0.02892, 0.02225),
}


def _legacy_normal(rng: np.random.RandomState, cov: np.ndarray) -> np.ndarray:
    return rng.multivariate_normal(np.zeros(cov.shape[0]), cov, size=1)[0]


def experiment_data(i: int, seeds: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(outputs for EM (N_EM, 2), true states (T+1, 4), measurements (T+1, 2)) of experiment i."""
    if seeds == "authors":
        seed = SEED_BASE + 12345 * i
        g = np.random.RandomState(seed)
        draw = lambda cov: _legacy_normal(g, cov)  # noqa: E731
        x = draw(P0)
        y_em = []
        for _ in range(N_EM):  # their order: w_t before v_t
            w, v = draw(Q_TRUE), draw(R_TRUE)
            y_em.append(C @ x + v)
            x = A @ x + w
        h = np.random.RandomState(seed + 2000)
        x0 = _legacy_normal(h, P0)
        W = np.array([_legacy_normal(h, Q_TRUE) for _ in range(T + 1)])
        V = np.array([_legacy_normal(h, R_TRUE) for _ in range(T + 1)])
    else:
        g = np.random.default_rng([7, i])
        x = g.multivariate_normal(np.zeros(4), P0)
        y_em = []
        for _ in range(N_EM):
            y_em.append(C @ x + g.multivariate_normal(np.zeros(2), R_TRUE))
            x = A @ x + g.multivariate_normal(np.zeros(4), Q_TRUE)
        x0 = g.multivariate_normal(np.zeros(4), P0)
        W = g.multivariate_normal(np.zeros(4), Q_TRUE, size=T + 1)
        V = g.multivariate_normal(np.zeros(2), R_TRUE, size=T + 1)
    X = np.empty((T + 1, 4))
    X[0] = x0
    for t in range(T):
        X[t + 1] = A @ X[t] + W[t]
    return np.array(y_em), X, X @ C.T + V


def _raise_eigenvalues(S: np.ndarray, eps: float = 1e-4) -> np.ndarray:
    S = 0.5 * (S + S.T)
    lo = float(np.linalg.eigvalsh(S)[0])
    return S + (eps - lo) * np.eye(S.shape[0]) if lo < eps else S


def em_nominal(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Their nominal covariances: pykalman's EM with their start, stopping rule and floor."""
    try:
        from pykalman import KalmanFilter as EMFilter
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            'jhy_regret.py needs pykalman (the authors\' EM for the nominal covariances): pip install -e ".[papers]"'
        ) from exc

    kf = EMFilter(
        transition_matrices=A,
        observation_matrices=C,
        transition_covariance=np.eye(4),
        observation_covariance=np.eye(2),
        transition_offsets=np.zeros(4),
        observation_offsets=np.zeros(2),
        initial_state_mean=np.zeros(4),
        initial_state_covariance=P0,
        em_vars=["transition_covariance", "observation_covariance", "transition_offsets", "observation_offsets"],
    )
    last = -np.inf
    for _ in range(100):
        kf = kf.em(X=y, n_iter=1)
        ll = kf.loglikelihood(y)
        if ll - last <= 1e-4:
            break
        last = ll
    return _raise_eigenvalues(kf.transition_covariance), _raise_eigenvalues(kf.observation_covariance)


def _mse(xhat: np.ndarray, X: np.ndarray) -> float:
    return float(np.mean(np.sum((xhat - X) ** 2, axis=-1)))


def kf_mse(X: np.ndarray, Y: np.ndarray) -> float:
    """The true-covariance KF from the prior N(0, P0) at t = 0.

    Our filters start from a posterior at t = -1 and predict; from (0, 0) the prediction is
    N(0, Q), which is N(0, P0) here (Q = P0 = 0.01 I), so ``run(Y)`` gives x_hat_0 .. x_hat_T.
    """
    sysm = do.LTVSystem(A=A, C=C, Q=Q_TRUE, R=R_TRUE)
    return _mse(do.KalmanFilter(sysm, np.zeros(4), np.zeros((4, 4))).run(Y, keep=("x",)).x, X)


def drkf_mse(X: np.ndarray, Y: np.ndarray, Qh: np.ndarray, Rh: np.ndarray, tw: float, tv: float) -> float:
    """Our steady-state noise-centric DRKF (stationary SDP gain) on the nominal (Qh, Rh).

    From x = 0 at t = -1 the prediction is 0, so the first update is x_hat_0 = K y_0, as theirs.
    """
    sysm = do.LTVSystem(A=A, C=C, Q=Qh, R=Rh)
    sets = NoiseCentricSet(do.WassersteinSet(tw), do.WassersteinSet(tv))
    ss = SteadyState(NoiseCentricFilter(sysm, np.zeros(4), P0, sets))  # refuses a non-Schur gain
    return _mse(ss.run(Y, keep=("x",)).x, X)


def regrets(points, seeds: str, experiments: int) -> dict:
    data = [experiment_data(i, seeds) for i in range(experiments)]
    nominal = [em_nominal(y) for y, _, _ in data]
    base = np.array([kf_mse(X, Y) for _, X, Y in data])
    out = {}
    for tw, tv in points:
        t0 = time.perf_counter()
        r = np.full(experiments, np.nan)
        for i, ((_, X, Y), (Qh, Rh)) in enumerate(zip(data, nominal, strict=True)):
            try:
                r[i] = drkf_mse(X, Y, Qh, Rh, tw, tv) - base[i]
            except DriseError as exc:  # reported in the table, never dropped silently
                print(f"{seeds} experiment {i} theta=({tw:g}, {tv:g}): {type(exc).__name__}: {exc}", file=sys.stderr)
        ok = r[np.isfinite(r)]
        out[(tw, tv)] = (float(ok.mean()), float(ok.std()), experiments - ok.size)
        print(
            f"{seeds:11s} theta=({tw:g}, {tv:g}): {ok.mean():.5g} +- {ok.std():.3g}, {experiments - ok.size} failed "
            f"({time.perf_counter() - t0:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
    return out


def table(results: dict, experiments: int) -> str:
    lines = [
        "| theta_w | theta_v | published (mean, sd) | ours, their seeds | ours, independent seeds "
        "| z (independent vs published) |",
        "|---|---|---|---|---|---|",
    ]
    for key, (pm, ps) in PUBLISHED.items():
        a = results.get("authors", {}).get(key)
        b = results.get("independent", {}).get(key)
        cell = lambda v: "" if v is None else f"{v[0]:.4g} ({v[1]:.3g})" + (f", {v[2]} failed" if v[2] else "")  # noqa: E731
        z = "" if b is None else f"{(b[0] - pm) / math.sqrt((b[1] ** 2 + ps**2) / experiments):+.2f}"
        lines.append(f"| {key[0]:g} | {key[1]:g} | {pm:.4g} ({ps:.3g}) | {cell(a)} | {cell(b)} | {z} |")
    return "\n".join(lines)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", choices=("authors", "independent", "both"), default="both")
    ap.add_argument("--experiments", type=int, default=EXPERIMENTS)
    ap.add_argument("--out", type=Path, default=HERE / "jhy_regret_table.md")
    args = ap.parse_args(argv)
    kinds = ("authors", "independent") if args.seeds == "both" else (args.seeds,)
    t0 = time.perf_counter()
    results = {k: regrets(list(PUBLISHED), k, args.experiments) for k in kinds}
    text = table(results, args.experiments)
    args.out.write_text(
        f"Generated by `python papers/steady_state/jhy_regret.py` ({args.experiments} experiments, "
        f"{time.perf_counter() - t0:.0f} s).\n\n" + text + "\n"
    )
    print(text)
    return text


if __name__ == "__main__":
    main()
