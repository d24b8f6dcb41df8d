"""A quick vehicle check of PG-ISE (not the vehicle regime map): 10 closed-loop runs per setting.

Usage (from the repository root)::

    OPENBLAS_NUM_THREADS=1 python papers/input_vs_outlier/vehicle_check.py [--runs 10] [--seed 0]
        [--prob 0.05] [--size 10]

For the issue's three input amplitudes, without and with outliers (probability ``--prob`` per step, size
``--size`` sigma; default 5 % of 10 sigma), it prints the mean RMSE(x) and the failed runs of DRISE, ISE,
DRE, KF, DRISE (clip d) and PG-ISE, and PG-ISE's worst run.
"""

from __future__ import annotations

import argparse
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--prob", type=float, default=0.05, help="outlier probability per step")
    ap.add_argument("--size", type=float, default=10.0, help="outlier size in measurement standard deviations")
    args = ap.parse_args(argv)
    from drise_opt.experiments import VehicleExperiment, run

    methods = ("DRISE", "ISE", "DRE", "KF", "DRISE (clip d)", "PG-ISE")
    for amp in [(0.05, 1.0), (0.1, 2.0), (0.2, 4.0)]:
        for prob in (0.0, args.prob):
            t0 = time.perf_counter()
            cfg = VehicleExperiment(methods=methods, d_amplitude=amp, outlier_prob=prob, outlier_size=args.size)
            out = run(cfg, runs=args.runs, seed=args.seed)
            pg = out.runs[out.runs.method == "PG-ISE"].rmse_x.to_numpy()
            rows = ", ".join(
                f"{r.method} {r.rmse_x_mean:.3f}" + (f" ({r.runs_failed} failed)" if r.runs_failed else "")
                for r in out.summary()
            )
            print(
                f"d = {amp}, outliers {prob:g}: {rows}; PG-ISE worst run {pg.max():.2f} "
                f"({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
