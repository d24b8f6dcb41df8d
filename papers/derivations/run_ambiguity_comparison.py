"""Compare the three ambiguity sets (moment / Wasserstein / KL) on the built-in linear example.

Usage::

    python papers/derivations/run_ambiguity_comparison.py [--runs 5] [--steps 400] [--seed 0]
        [--outliers 0.03] [--algorithm frank-wolfe|sdp]

Prints a markdown table (section C of ``papers/derivations/wasserstein_kl.md``): RMSE(x) =
sqrt(mean_k ||x_k - x_hat_k||^2) per run, mean +- standard deviation over the runs, every filter on
the same realisations (``drise_opt.experiments.linear``: constant-velocity target, C = I, unknown
square-wave acceleration through G, which all of these filters ignore, and measurement outliers
with probability ``--outliers`` per component of 15 standard deviations). ``mean tr P`` is the
filter's own error covariance, averaged over the steps and runs. About a minute on one core.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from drise_opt import DRE, Contamination, KalmanFilter, MomentSet
from drise_opt.experiments.linear import LinearScenario, linear_target, simulate_linear
from drise_opt.filters.kl import KLRobustKalmanFilter
from drise_opt.filters.wasserstein import WassersteinKalmanFilter

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--runs", type=int, default=5)
ap.add_argument("--steps", type=int, default=400)
ap.add_argument("--seed", type=int, default=0)
ap.add_argument("--outliers", type=float, default=0.03, help="outlier probability per step and component")
ap.add_argument("--algorithm", choices=("frank-wolfe", "sdp"), default="frank-wolfe")
args = ap.parse_args()

sc = replace(LinearScenario(), steps=args.steps, outlier_prob=args.outliers)
system = linear_target(sc)
x0, P0 = np.zeros(4), np.diag([1.0, 1.0, 0.1, 0.1])  # as in drise-opt demo

filters = {"KF": lambda: KalmanFilter(system, x0, P0)}
for t2 in (1.05, 1.5, 3.0, 10.0):  # moment set alone (Sigma_x = theta2 P^-, no Huber clipping)
    filters[f"moment theta2x={t2:g}"] = lambda t2=t2: DRE(system, x0, P0, MomentSet(theta2=t2))
filters["DRE theta2x=1.05, eps=0.05"] = lambda: DRE(  # the paper's DRE baseline (moment set + Huber)
    system, x0, P0, MomentSet(theta2=1.05), MomentSet(), Contamination(0.05)
)
for r in (0.02, 0.05, 0.1, 0.2, 0.5):
    filters[f"Wasserstein rho={r:g}"] = lambda r=r: WassersteinKalmanFilter(
        system, x0, P0, radius=r, algorithm=args.algorithm
    )
for c in (1e-3, 1e-2, 0.1, 1.0):
    filters[f"KL c={c:g}"] = lambda c=c: KLRobustKalmanFilter(system, x0, P0, tolerance=c)

rng = np.random.default_rng(args.seed)
rmse = {k: np.empty(args.runs) for k in filters}
trP = {k: np.empty(args.runs) for k in filters}
secs = dict.fromkeys(filters, 0.0)
for run in range(args.runs):
    X, Y, _ = simulate_linear(sc, rng)
    for name, make in filters.items():
        t0 = time.perf_counter()
        res = make().run(Y)
        secs[name] += time.perf_counter() - t0
        e = res.x - X
        rmse[name][run] = np.sqrt(np.mean(np.sum(e * e, axis=1)))
        trP[name][run] = np.mean(np.trace(res.P, axis1=1, axis2=2))

print(f"runs={args.runs} steps={args.steps} seed={args.seed} outliers={args.outliers} algorithm={args.algorithm}\n")
print("| filter | RMSE(x) | mean tr P | ms / step |")
print("|---|---|---|---|")
for name in filters:
    sd = rmse[name].std(ddof=1) if args.runs > 1 else 0.0
    print(
        f"| {name} | {rmse[name].mean():.3f} ± {sd:.3f} | {trP[name].mean():.4f} | "
        f"{1e3 * secs[name] / (args.runs * args.steps):.2f} |"
    )
