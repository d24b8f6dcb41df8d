"""Cost of PG-ISE against ISE and DRISE on the numpy path: B = 200 runs of the linear demo x 400 steps.

Usage (from the repository root)::

    OPENBLAS_NUM_THREADS=1 python papers/input_vs_outlier/bench.py

Medians of 7 interleaved repetitions, each ratio against ISE timed in the same run.
"""

import time

import numpy as np

import drise_opt as do
from drise_opt.experiments.linear import P0, X0, LinearScenario, linear_target, simulate_linear
from drise_opt.experiments.protocol import run_rng
from drise_opt.filters.memory import PersistenceISE

sc = LinearScenario(outlier_prob=0.05)
Y = np.stack([simulate_linear(sc, run_rng(0, r))[1] for r in range(200)])
sy = linear_target(sc)
ests = {
    "ISE": do.ISE(sy, X0, P0),
    "DRISE": do.DRISE(sy, X0, P0, do.MomentSet(theta2=1.05), do.MomentSet(), do.Contamination(0.05)),
    "PG-ISE": PersistenceISE(sy, X0, P0),
}
t = {k: [] for k in ests}
for _rep in range(7):
    for k, e in ests.items():
        t0 = time.perf_counter()
        e.run(Y, keep=("x", "d"), backend="numpy")
        t[k].append(time.perf_counter() - t0)
B, N = Y.shape[:2]
base = np.median(t["ISE"])
for k, v in t.items():
    m = np.median(v)
    print(
        f"{k}: median {m * 1e3:.0f} ms for B={B} x N={N} ({m / (B * N) * 1e6:.2f} us per trial-step), "
        f"{m / base:.2f}x ISE"
    )
