"""Constant-gain filters against filterpy's Kalman step and against the time-varying filters.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_steady_state.py [--steps N] [--repeats R] [--quick]

Single trajectory of ``N`` steps (default 2,000) on the system of ``bench_filters.py`` (n = 4,
l = 4, p = 2; DRE/DRISE with theta2x = 1.05, eps = 0.05). For each item the time per step of one
``run`` is measured ``R`` times, the items *interleaved* (filterpy, ours, filterpy, ...), and the
median is reported with its ratio to filterpy's ``KalmanFilter.predict() + update()`` per step,
measured in the same run. The constant-gain filters' one-off stationary solve is reported apart.
``--quick`` is the tiny configuration the tests run (it asserts nothing about time).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    steps, repeats = (50, 2) if args.quick else (args.steps, args.repeats)

    from bench_filters import _system
    from filterpy.kalman import KalmanFilter as FP

    import drise_opt as do
    from drise_opt.filters.constant_gain import SteadyState

    system, rng = _system()
    n, l = system.n, system.l
    H = system.matrices_at(1)
    Y = rng.standard_normal((steps, l))
    c, sx = do.Contamination(0.05), do.MomentSet(theta2=1.05)
    tv = {
        "KF": do.KalmanFilter(system, np.zeros(n), np.eye(n)),
        "DRE": do.DRE(system, np.zeros(n), np.eye(n), sx, contamination=c),
        "DRISE": do.DRISE(system, np.zeros(n), np.eye(n), sx, contamination=c),
    }
    solve_times: dict[str, float] = {}
    ss: dict[str, SteadyState] = {}
    for name, est in tv.items():
        t0 = time.perf_counter()
        ss[name] = SteadyState(est)
        solve_times[name] = time.perf_counter() - t0

    def filterpy() -> float:
        f = FP(dim_x=n, dim_z=l)
        f.F, f.H, f.Q, f.R, f.P, f.x = H.A, H.C, H.Q, H.R, np.eye(n), np.zeros(n)
        t0 = time.perf_counter()
        for y in Y:
            f.predict()
            f.update(y)
        return (time.perf_counter() - t0) / steps

    def timed(est, **kw) -> Callable[[], float]:
        def f() -> float:
            t0 = time.perf_counter()
            est.run(Y, **kw)
            return (time.perf_counter() - t0) / steps

        return f

    items: dict[str, Callable[[], float]] = {"filterpy KalmanFilter": filterpy}
    for name in tv:
        items[f"SteadyState({name})"] = timed(ss[name])
        items[f"SteadyState({name}) keep=x"] = timed(ss[name], keep=("x",))
    for name in tv:
        items[f"{name} time-varying [numpy]"] = timed(tv[name], backend="numpy")
    times: dict[str, list[float]] = {k: [] for k in items}
    for _ in range(repeats):
        for k, f in items.items():
            times[k].append(f())
    med = {k: float(np.median(v)) for k, v in times.items()}
    base = med["filterpy KalmanFilter"]
    lines = [
        "# Constant-gain filters (single trajectory)",
        "",
        f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; {steps} steps, median of {repeats} interleaved repetitions.",
        "",
        "| item | us / step | ratio to filterpy |",
        "|---|---|---|",
    ]
    for k, v in med.items():
        lines.append(f"| {k} | {1e6 * v:.2f} | {v / base:.3f} |")
    lines += ["", "One-off stationary solve (SteadyState construction):", ""]
    lines += [f"* {k}: {1e3 * v:.1f} ms" for k, v in solve_times.items()]
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
