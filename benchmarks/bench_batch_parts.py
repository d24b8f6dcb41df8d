"""Per-step parts of the batched vehicle Monte Carlo: each new path against the one it replaced.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_batch_parts.py --vehicles 1000 --repeats 41

For ``--vehicles`` loops (one method's batch; the path projections see all 5 methods' loops, 5x as
many), interleaved ``--repeats`` times, medians and the ratio baseline / new:

* the extended filters' prediction: ``CasadiModel.linearize_batch`` (one fused mapped call,
  compiled or not) against the four mapped calls and DM conversions it replaced;
* the rank test ``rank(C G) = p``: ``rank_deficient`` against the SVD test on every trial;
* the windowed nearest-sample search of the path projection: local (then coarse-then-fine) against
  the full window;
* the plant's mapped RK4 step through ``Function.buffer`` against a call with DM conversion;
* the noise draws of ``--vehicles`` runs (1,300 steps): the square wave as one array against a
  Python call per step.

Every pair is checked for identical results before it is timed.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

from drise_opt.filters.extended import rank_deficient
from drise_opt.filters.ise import full_column_rank
from drise_opt.models import kinematic_bicycle
from drise_opt.sim.batch_control import _full_window, _padded, _window_argmin
from drise_opt.sim.batch_plant import BatchPlant
from drise_opt.sim.reference import default_reference


def _interleaved(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in times.items()}


def _separate(model, X, U, D):
    xn = model.discrete_batch(X, U, D)
    J = model.jacobians_batch(X, U, D)
    return xn, J.A, J.B, J.G, model.output_batch(xn), model.output_jacobian_batch(xn)


def main(argv: Sequence[str] | None = None) -> str:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=41)
    a = ap.parse_args(argv)
    N, rng = a.vehicles, np.random.default_rng(0)
    lines = [
        f"python {platform.python_version()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, {N} vehicles, {a.repeats} repeats",
        "",
        "| part | baseline | new | baseline / new |",
        "|---|---|---|---|",
    ]

    def row(name, base, new, t):
        lines.append(f"| {name} | {t[base] * 1e3:.3f} ms | {t[new] * 1e3:.3f} ms | {t[base] / t[new]:.1f} |")

    vm, jit = kinematic_bicycle(), kinematic_bicycle()
    jit.jit = True
    X = np.column_stack([rng.normal(size=(N, 3)), 9.0 + rng.normal(size=N)])
    U, D = 0.05 * rng.normal(size=(N, 2)), np.zeros((N, 2))
    ref = _separate(vm, X, U, D)
    for m in (vm, jit):
        assert all(np.array_equal(p, q) for p, q in zip(m.linearize_batch(X, U, D), ref, strict=True))
    t = _interleaved(
        {
            "four calls": lambda: _separate(vm, X, U, D),
            "fused": lambda: vm.linearize_batch(X, U, D),
            "fused jit": lambda: jit.linearize_batch(X, U, D),
        },
        a.repeats,
    )
    row("prediction: four mapped calls -> `linearize_batch`, virtual machine", "four calls", "fused", t)
    row("prediction: four mapped calls -> `linearize_batch`, jit", "four calls", "fused jit", t)

    lin = jit.linearize_batch(X, U, D)
    F = lin.C @ lin.G
    svd = lambda: np.flatnonzero(~full_column_rank(F)[0])  # noqa: E731
    assert np.array_equal(svd(), rank_deficient(F))
    t = _interleaved({"svd": svd, "gram": lambda: rank_deficient(F)}, a.repeats)
    row("rank test of C G: SVD -> `rank_deficient`", "svd", "gram", t)

    path = default_reference()
    L = 5 * N
    i = rng.integers(0, path.n, L)
    px = path.x[i] + 0.5 * rng.normal(size=L)
    py = path.y[i] + 0.5 * rng.normal(size=L)
    width = 161
    start = np.mod(i + rng.integers(-3, 4, L) - 40, path.n)
    xp, yp, chord = _padded(path, width)
    local = dict(centre=40, n=path.n)
    for kw in ({}, local):
        assert np.array_equal(
            _window_argmin(xp, yp, chord, px, py, start, width, **kw)[0], _full_window(xp, yp, px, py, start, width)[1]
        )
    t = _interleaved(
        {
            "full": lambda: _full_window(xp, yp, px, py, start, width),
            "coarse": lambda: _window_argmin(xp, yp, chord, px, py, start, width),
            "local": lambda: _window_argmin(xp, yp, chord, px, py, start, width, **local),
        },
        a.repeats,
    )
    row(f"nearest-sample search, {L} positions 0.5 m off: full window -> coarse-then-fine", "full", "coarse", t)
    row(f"nearest-sample search, {L} positions 0.5 m off: full window -> local, then coarse", "full", "local", t)

    plant = BatchPlant()
    Xp = plant.reset(np.column_stack([rng.normal(size=(N, 3)), 9.0 + 0.3 * rng.normal(size=N)]))
    Up = np.column_stack([0.02 * rng.normal(size=N), 0.3 * rng.normal(size=N)])
    fun, h = plant._mapped(N), 0.05 / plant.substeps

    def dm_call():
        return np.asarray(fun(Xp.T, Up.T, h)).T

    assert np.array_equal(dm_call(), plant._integrate(Xp, Up, h, 1))
    t = _interleaved({"dm": dm_call, "buffer": lambda: plant._integrate(Xp, Up, h, 1)}, a.repeats)
    row("plant RK4 step (single-track, jit): DM call -> `Function.buffer`", "dm", "buffer", t)
    from drise_opt.experiments.vehicle import VehicleExperiment
    from drise_opt.sim.noise import NoiseRealisation, SquareWaveInput

    cfg = VehicleExperiment()
    sq = SquareWaveInput(cfg.d_amplitude, cfg.d_omega)
    runs = max(1, N // 10)

    def draws(fn):
        return [NoiseRealisation.draw(cfg.steps, rng=r, Rv=cfg.R, d_fn=fn) for r in range(runs)]

    per_step = lambda k: sq(k)  # noqa: E731 - any callable takes the per-step path
    assert all(np.array_equal(p.d, q.d) for p, q in zip(draws(per_step), draws(sq), strict=True))
    t = _interleaved({"loop": lambda: draws(per_step), "seq": lambda: draws(sq)}, max(3, a.repeats // 6))
    t = {k: v * N / runs for k, v in t.items()}  # seconds for N runs
    lines.append(
        f"| noise draws of {N} runs x {cfg.steps} steps: a Python call per step -> `SquareWaveInput.sequence` "
        f"| {t['loop']:.2f} s | {t['seq']:.2f} s | {t['loop'] / t['seq']:.1f} |"
    )
    text = "\n".join(lines)
    print(text)
    return text


if __name__ == "__main__":
    main()
