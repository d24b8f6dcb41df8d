"""Filter cost: single trajectories against filterpy, batches against the single-trajectory loop, memory.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_filters.py [--steps N] [--repeats R]
        [--batches 1,10,100,1000,10000] [--memory] [--quick] [--out FILE.md]

Every figure is a median over ``R`` repetitions, and every ratio is to a baseline measured in the
same run: the items of one table are *interleaved* (filterpy, then ours, then filterpy again ...),
so that a slow phase of the machine shifts all of them alike. System: n = 4, l = 4, p = 2 (a
random stable A, C = I + noise, Q = 0.1 I, R = 0.2 I), DRE/DRISE with theta2x = 1.05, eps = 0.05.

1. Single trajectory: time per step of ``run`` for each estimator and backend, and the ratio to
   filterpy's ``KalmanFilter.predict() + update()``.
2. Batches: time per trial-step of a batched ``run`` (B trials of ``--batch-steps`` steps), and the
   ratio to the single-trajectory numpy loop of the same estimator; "per-trial theta" gives every
   trial its own theta2x (the covariance is per trial), "shared" uses one (computed once per step).
3. ``--memory``: peak resident memory of a B = 10,000 x 2,000-step DRISE run keeping only x and d,
   measured in a fresh subprocess (``ru_maxrss``), beside the size of the kept arrays.

The compiled backend's one-off build (a few seconds per filter structure, then cached on disk) is
done before timing and reported separately. ``--quick`` is the tiny configuration the test suite
runs to prove the script works (it asserts nothing about time).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np


def _system(seed: int = 0):
    import drise_opt as do

    rng = np.random.default_rng(seed)
    n, l, p = 4, 4, 2
    A = np.eye(n) + 0.05 * rng.standard_normal((n, n))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    C = np.eye(l, n) + 0.1 * rng.standard_normal((l, n))
    G = rng.standard_normal((n, p))
    return do.LTVSystem(A=A, C=C, Q=0.1 * np.eye(n), R=0.2 * np.eye(l), G=G), rng


def estimators(system, theta2x=1.05) -> dict[str, Callable[[], object]]:
    """Factories of the benchmarked estimators (``theta2x`` may be per-trial)."""
    import drise_opt as do

    n = system.n
    c = do.Contamination(0.05)
    sx = do.MomentSet(theta2=theta2x)

    def drise(**kw):
        return lambda: do.DRISE(system, np.zeros(n), np.eye(n), sx, contamination=c, **kw)

    return {
        "KF": lambda: do.KalmanFilter(system, np.zeros(n), np.eye(n)),
        "ISE": lambda: do.ISE(system, np.zeros(n), np.eye(n)),
        "DRE": lambda: do.DRE(system, np.zeros(n), np.eye(n), sx, contamination=c),
        "DRISE": drise(),
        "DRISE range": drise(whitening="range"),
        "DRISE cholesky": drise(whitening="cholesky"),
        "DRISE consistent": drise(form="consistent"),
        "DRISE clip_input": drise(clip_input=True),
    }


def _median_interleaved(items: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    times: dict[str, list[float]] = {k: [] for k in items}
    for _ in range(repeats):
        for k, f in items.items():
            times[k].append(f())
    return {k: float(np.median(v)) for k, v in times.items()}


def single_trajectory(steps: int, repeats: int) -> list[tuple[str, float, float]]:
    from filterpy.kalman import KalmanFilter as FP

    import drise_opt as do

    system, rng = _system()
    H = system.horizon(0, 1)
    A, C, Q, R = H.A[0], H.C[0], H.Q[0], H.R[0]
    Y = rng.standard_normal((steps, system.l))

    def filterpy() -> float:
        f = FP(dim_x=system.n, dim_z=system.l)
        f.F, f.H, f.Q, f.R = A, C, Q, R
        t0 = time.perf_counter()
        for y in Y:
            f.predict()
            f.update(y)
        return (time.perf_counter() - t0) / steps

    def timed(make, backend) -> Callable[[], float]:
        est = make()

        def f() -> float:
            t0 = time.perf_counter()
            est.run(Y, backend=backend)
            return (time.perf_counter() - t0) / steps

        return f

    items: dict[str, Callable[[], float]] = {"filterpy KalmanFilter": filterpy}
    for name, make in estimators(system).items():
        items[f"{name} [numpy]"] = timed(make, "numpy")
        items[f"{name} [compiled]"] = timed(make, "compiled")
    items["Wasserstein rho=0.1 [numpy]"] = timed(
        lambda: do.WassersteinKalmanFilter(system, np.zeros(4), np.eye(4), radius=0.1), "numpy"
    )
    items["KL c=0.05 [numpy]"] = timed(
        lambda: do.KLRobustKalmanFilter(system, np.zeros(4), np.eye(4), tolerance=0.05), "numpy"
    )
    for f in items.values():  # warm up: builds (or loads) the compiled libraries
        f()
    med = _median_interleaved(items, repeats)
    base = med["filterpy KalmanFilter"]
    return [(k, v, v / base) for k, v in med.items()]


def batches(batch_sizes: list[int], steps: int, repeats: int, loop_steps: int) -> list[tuple]:
    """Per trial-step cost of batched runs; the baseline (the single-trajectory numpy loop of the
    same estimator) is timed interleaved with every batch size's items."""
    system, rng = _system()
    rows = []
    for name in ("KF", "DRISE", "DRISE cholesky", "DRISE range"):
        single = estimators(system)[name]()
        Y1 = rng.standard_normal((loop_steps, system.l))
        for B in batch_sizes:
            Y = rng.standard_normal((B, steps, system.l))
            theta = 1.0 + 0.1 * rng.random(B)
            shared = estimators(system)[name]()
            per = estimators(system, theta2x=theta)[name]()
            items: dict[str, Callable[[], float]] = {
                "loop": lambda e=single, y=Y1: _per(e.run, y, "numpy", loop_steps),
                "shared [numpy]": lambda e=shared, y=Y, b=B: _per(e.run, y, "numpy", b * steps),
            }
            if name != "KF":
                items["per-trial theta [numpy]"] = lambda e=per, y=Y, b=B: _per(e.run, y, "numpy", b * steps)
                items["per-trial theta [compiled]"] = lambda e=per, y=Y, b=B: _per(e.run, y, "compiled", b * steps)
            else:
                items["shared [compiled]"] = lambda e=shared, y=Y, b=B: _per(e.run, y, "compiled", b * steps)
            for f in items.values():
                f()
            med = _median_interleaved(items, max(1, repeats if B <= 1000 else 2))
            loop = med.pop("loop")
            for k, v in med.items():
                rows.append((name, B, k, v, v / loop, loop))
    return rows


def _per(run, Y, backend, count) -> float:
    t0 = time.perf_counter()
    run(Y, backend=backend, keep=("x", "d"))
    return (time.perf_counter() - t0) / count


_MEMORY_CHILD = r"""
import resource, sys, time, numpy as np
sys.path.insert(0, {root!r})
from benchmarks.bench_filters import _system, estimators
system, rng = _system()
B, N = {B}, {N}
Y = rng.standard_normal((B, N, system.l))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
est = estimators(system, theta2x=1.0 + 0.1 * rng.random(B))["DRISE"]()
t0 = time.perf_counter()
res = est.run(Y, keep=("x", "d"), backend={backend!r})
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(base / 1024, peak / 1024, (res.x.nbytes + res.d.nbytes) / 2**20, Y.nbytes / 2**20, dt)
"""


def memory(B: int, N: int, backend: str) -> tuple[float, float, float, float, float]:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    code = _MEMORY_CHILD.format(root=root, B=B, N=N, backend=backend)
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env=dict(os.environ, OPENBLAS_NUM_THREADS="1"),
    )
    base, peak, kept, inp, dt = (float(v) for v in out.stdout.split())
    return base, peak, kept, inp, dt


def machine() -> str:
    import casadi
    import scipy

    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        import filterpy

        fp = filterpy.__version__
    except Exception:  # pragma: no cover - filterpy is a test dependency
        fp = "absent"
    return (
        f"{cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, casadi {casadi.__version__}, filterpy {fp}; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}"
    )


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000, help="steps of a single trajectory")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--batches", default="1,10,100,1000,10000", help="comma-separated batch sizes")
    ap.add_argument("--batch-steps", type=int, default=100, help="steps of each trial in a batch")
    ap.add_argument("--memory", action="store_true", help="also measure a B = 10,000 x 2,000 run")
    ap.add_argument("--quick", action="store_true", help="a tiny configuration (the test suite's)")
    ap.add_argument("--out", help="also write the tables to this markdown file")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.repeats, args.batches, args.batch_steps = 40, 1, "1,3", 10
    lines = [f"Machine: {machine()}", ""]
    lines += [
        f"## Single trajectory ({args.steps} steps, median of {args.repeats})",
        "",
        "| estimator [backend] | us/step | ratio to filterpy |",
        "|---|---:|---:|",
    ]
    for name, t, r in single_trajectory(args.steps, args.repeats):
        lines.append(f"| {name} | {1e6 * t:.2f} | {r:.3f} |")
    sizes = [int(b) for b in args.batches.split(",") if b]
    lines += [
        "",
        f"## Batches ({args.batch_steps} steps per trial; baseline: the single-trajectory numpy loop)",
        "",
        "| estimator | B | path | us/trial-step | ratio to the loop | loop us/step |",
        "|---|---:|---|---:|---:|---:|",
    ]
    for name, B, path, t, r, loop in batches(sizes, args.batch_steps, args.repeats, min(args.steps, 500)):
        lines.append(f"| {name} | {B} | {path} | {1e6 * t:.3f} | {r:.4f} | {1e6 * loop:.1f} |")
    if args.memory or args.quick:
        B, N = (10_000, 2_000) if not args.quick else (20, 30)
        lines += [
            "",
            f"## Memory: DRISE, per-trial theta, B = {B} x {N} steps, keep=('x', 'd')",
            "",
            "| backend | peak RSS [MiB] | RSS before the run [MiB] | kept x, d [MiB] | input Y [MiB] | run [s] |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for backend in ("numpy", "compiled"):
            base, peak, kept, inp, dt = memory(B, N, backend)
            lines.append(f"| {backend} | {peak:.0f} | {base:.0f} | {kept:.0f} | {inp:.0f} | {dt:.1f} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return text


if __name__ == "__main__":
    main()
