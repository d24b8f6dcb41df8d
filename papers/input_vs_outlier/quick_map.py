"""A quick linear regime map of PG-ISE variants on the issue's grid (a decision aid, not the 1,000-run map).

Usage (from the repository root)::

    OPENBLAS_NUM_THREADS=1 python papers/input_vs_outlier/quick_map.py [--runs 100] [--amplitudes small]

Input amplitude {(0.05, 1), (0.1, 2), (0.2, 4)} x outlier probability {0, 0.01, 0.05, 0.1} x size
{5, 10, 30} sigma (the size does not matter without outliers: one cell per amplitude), runs ``r`` from
``run_rng(0, r)`` as in the linear experiment. Per cell it prints the best other estimator (lowest mean
RMSE(x), and RMSE(d), among those without failed runs) and, per PG-ISE variant, the ratio of its mean to
the best and ``!`` where the paired 95 % upper bound of RMSE(PG) - 1.05 RMSE(best) is not below 0; then
per variant the count of cells within 5 %, its failed runs and the worst ratio. About 7 min at 100 runs.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

REFS = ("DRISE", "ISE", "DRE", "KF", "DRISE (clip d)", "WKF", "KLKF", "W-DRISE", "KL-DRISE")
AMPS = [(0.05, 1.0), (0.1, 2.0), (0.2, 4.0)]


def _variants() -> dict[str, Any]:
    from drise_opt import Contamination
    from drise_opt.experiments.linear import P0, X0
    from drise_opt.filters.memory import PersistenceISE

    c = Contamination(eps=0.05)
    return {
        "PG-ISE": lambda sy: PersistenceISE(sy, X0, P0, c),
        "window 3": lambda sy: PersistenceISE(sy, X0, P0, c, window=3),
        "window 3, no confirmation": lambda sy: PersistenceISE(sy, X0, P0, c, window=3, confirm=False),
    }


def _per_run(res: Any, X: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from drise_opt.experiments.protocol import rmse

    ex = rmse(res.x - X)
    ed = rmse(res.d - D) if getattr(res, "d", None) is not None and res.d.shape[-1] == 2 else np.full(len(X), np.nan)
    return ex, ed, np.asarray(res.failed_step) >= 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--amplitudes", choices=("all", "small"), default="all", help="small: (0.05, 1) only")
    args = ap.parse_args(argv)
    from drise_opt.experiments.estimators import linear_estimators
    from drise_opt.experiments.linear import P0, X0, LinearExperiment, LinearScenario, linear_target
    from drise_opt.experiments.protocol import mean_ci95

    amps = AMPS if args.amplitudes == "all" else AMPS[:1]
    cells = [(a, 0.0, 10.0) for a in amps] + [
        (a, p, s) for a in amps for p in (0.01, 0.05, 0.1) for s in (5.0, 10.0, 30.0)
    ]
    variants = _variants()
    tally = {v: dict(x=0, d=0, failed=0, worst=0.0) for v in variants}
    for amp, prob, size in cells:
        sc = LinearScenario(d_amplitude=amp, outlier_prob=prob, outlier_size=size, methods=REFS)
        X, Y, D = LinearExperiment().simulate(sc, range(args.runs), 0)
        system = linear_target(sc)
        ref = {
            m: _per_run(f(system, X0, P0).run(Y, keep=("x", "d"), on_failure="record"), X, D)
            for m, f in linear_estimators(sc, REFS).items()
        }
        ok = {m: v for m, v in ref.items() if not v[2].any()}
        bx = min(ok, key=lambda m: float(np.mean(ok[m][0])))
        okd = {m: v for m, v in ok.items() if np.all(np.isfinite(v[1]))}
        bd = min(okd, key=lambda m: float(np.mean(okd[m][1])))
        row = (
            f"{amp} {prob:.2f} x {size:.0f}: best x {bx} {np.mean(ok[bx][0]):.3f}, "
            f"best d {bd} {np.mean(okd[bd][1]):.3f} |"
        )
        for name, make in variants.items():
            ex, ed, fail = _per_run(make(system).run(Y, keep=("x", "d"), on_failure="record"), X, D)
            m5, h5 = mean_ci95(ex - 1.05 * ok[bx][0])[:2]
            d5, hd5 = mean_ci95(ed - 1.05 * okd[bd][1])[:2]
            t = tally[name]
            t["x"] += int(m5 + h5 < 0)
            t["d"] += int(d5 + hd5 < 0)
            t["failed"] += int(fail.sum())
            rx = float(np.mean(ex) / np.mean(ok[bx][0]))
            t["worst"] = max(t["worst"], rx)
            row += (
                f" {name}: {rx:.2f}{'' if m5 + h5 < 0 else '!'} "
                f"d {np.mean(ed) / np.mean(okd[bd][1]):.2f}{'' if d5 + hd5 < 0 else '!'}"
            )
        print(row, flush=True)
    for name, t in tally.items():
        print(
            f"{name}: RMSE(x) within 5 % in {t['x']}/{len(cells)} cells, RMSE(d) in {t['d']}/{len(cells)}, "
            f"failed runs {t['failed']}, worst RMSE(x) ratio {t['worst']:.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
