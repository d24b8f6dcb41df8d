"""Wall time of the batched vehicle Monte Carlo, and run r of a large batch against run r alone.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_batch_loop.py --runs 1000 --workers 2 --check 0 499 999

Measures, in one process tree: the 10-run and the R-run experiment (``run_experiment``,
every method, 1,300 steps; the same work as ``drise-opt reproduce --runs R`` minus writing files),
interleaved ``--repeats`` times (medians of wall and CPU time reported), and for the ``--check`` runs the largest
difference of any per-run metric between the R-run batch and the run computed alone.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import time

import numpy as np

from drise_opt.experiments.vehicle import VehicleExperiment
from drise_opt.experiments.vehicle_run import run_experiment


def _cpu() -> float:
    """User + system CPU seconds of this process and its finished children (the workers)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


CPU: dict[int, list[float]] = {}


def _timed(cfg, runs, workers):
    t, c = time.perf_counter(), _cpu()
    res = run_experiment(cfg, runs=runs, seed=0, workers=workers)
    CPU.setdefault(runs, []).append(_cpu() - c)
    return time.perf_counter() - t, res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--check", type=int, nargs="*", default=[0, 499, 999])
    a = ap.parse_args()
    cfg = VehicleExperiment(steps=a.steps)
    print(
        f"python {platform.python_version()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    small, large, big = [], [], None
    for _ in range(a.repeats):  # interleaved
        small.append(_timed(cfg, 10, 1)[0])
        t, big = _timed(cfg, a.runs, a.workers)
        large.append(t)
    print(f"runs=10 (1 process):            median {statistics.median(small):.1f} s  {[f'{x:.1f}' for x in small]}")
    print(
        f"runs={a.runs} ({a.workers} workers):       median {statistics.median(large):.1f} s  "
        f"{[f'{x:.1f}' for x in large]}"
    )
    print(
        f"CPU time (user + system, all processes): runs=10 {statistics.median(CPU[10]):.1f} s, "
        f"runs={a.runs} {statistics.median(CPU[a.runs]):.1f} s (less sensitive to other jobs than wall time)"
    )
    print(
        f"per closed loop (R={a.runs}): {statistics.median(large) / (a.runs * len(cfg.methods)) * 1e3:.2f} ms "
        f"vs {statistics.median(small) / (10 * len(cfg.methods)) * 1e3:.2f} ms at R=10"
    )
    worst = 0.0
    b = big.extras
    for r in a.check:
        if r >= a.runs:
            continue
        alone = run_experiment(cfg, runs=[r], seed=0).extras
        for name in ("state_rmse", "state_components", "input_rmse", "input_components", "cross_track_rms"):
            x, y = getattr(b, name)[:, r], getattr(alone, name)[:, 0]
            both = np.isnan(x) & np.isnan(y)
            worst = max(worst, float(np.max(np.where(both, 0.0, np.abs(x - y)))))
        assert (b.failed_step[:, r] == alone.failed_step[:, 0]).all()
    print(f"run r of the {a.runs}-run batch vs alone, runs {a.check}: max |difference| of any metric = {worst:.3g}")
    print("failed loops:", {m: int((b.failed_step[i] >= 0).sum()) for i, m in enumerate(b.methods)})


if __name__ == "__main__":
    main()
