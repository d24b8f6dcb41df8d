"""Where the time of one regime-map cell goes, before and after batching the simulation, in one run.

Usage (from the repository root)::

    OPENBLAS_NUM_THREADS=1 python papers/input_vs_outlier/time_cells.py [--runs 1000] [--reps 3]

One linear cell (input (0.1, 2), 5 % outliers of 10 sigma, every method of ``map.toml``) of
``--runs`` runs: the simulation run by run (``simulate_linear`` in a loop, the former path) and
batched (``simulate_linear_batch``, the same numbers to the last bit), then each estimator on the
whole batch (one ``run`` per estimator, as ``LinearExperiment.run`` does) and the per-run table.
Medians of ``--reps`` interleaved repetitions; the ratio of the cell's time after to before is
measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args(argv)
    from dataclasses import replace

    from drise_opt.experiments import LinearExperiment
    from drise_opt.experiments.config import load_sweep_config
    from drise_opt.experiments.linear import P0, X0, estimators, linear_target, simulate_linear, simulate_linear_batch
    from drise_opt.experiments.protocol import run_rng

    class Before(LinearExperiment):  # the former simulation: one run after the other, then stacked
        def simulate(self, config, runs, seed):
            sims = [simulate_linear(config, run_rng(seed, r)) for r in runs]
            return tuple(np.stack(a) for a in zip(*sims, strict=True))

    cfg = load_sweep_config(Path(__file__).resolve().parent / "map.toml")
    sc = replace(cfg.base, d_amplitude=(0.1, 2.0), outlier_prob=0.05, outlier_size=10.0)
    ids = range(args.runs)
    times: dict[str, list[float]] = {}

    def clock(name: str, fn):
        t0 = time.perf_counter()
        out = fn()
        times.setdefault(name, []).append(time.perf_counter() - t0)
        return out

    load0 = os.getloadavg()[0]
    for _ in range(args.reps):
        loop = clock(
            "simulate, run by run (before)",
            lambda: [np.stack(a) for a in zip(*[simulate_linear(sc, run_rng(0, r)) for r in ids], strict=True)],
        )
        X, Y, D = clock("simulate, batched (after)", lambda: simulate_linear_batch(sc, (run_rng(0, r) for r in ids)))
        assert all(np.array_equal(a, b) for a, b in zip(loop, (X, Y, D), strict=True))
        system = linear_target(sc)
        for name, make in estimators(sc).items():
            clock(
                f"  {name}",
                lambda make=make, system=system, Y=Y: make(system, X0, P0).run(Y, keep=("x", "d"), on_failure="record"),
            )
        clock("whole cell, before", lambda: Before().run(sc, ids, 0))
        clock("whole cell, after (LinearExperiment.run)", lambda: LinearExperiment().run(sc, ids, 0))
    med = {k: float(np.median(v)) for k, v in times.items()}
    filters = sum(v for k, v in med.items() if k.startswith("  "))
    after, before = med["whole cell, after (LinearExperiment.run)"], med["whole cell, before"]
    print(
        f"one cell, {args.runs} runs x {sc.steps} steps, medians of {args.reps} repetitions "
        f"(load average {load0:.1f} before, {os.getloadavg()[0]:.1f} after):"
    )
    for k, v in med.items():
        print(f"  {k:<44} {v:8.2f} s")
    print(f"  {'estimators together':<44} {filters:8.2f} s")
    print(f"cell before: {before:.1f} s; after: {after:.1f} s ({after / before:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
