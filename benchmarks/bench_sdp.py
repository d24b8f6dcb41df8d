"""Benchmark of the one-step min-max SDP: re-solve of a built problem vs rebuilding it each step.

Usage::

    python benchmarks/bench_sdp.py [--reps 100] [--n 4] [--l 4] [--p 2] [--seed 0]
                                   [--modes sdp closed_form] [--no-direct] [--solver-opts JSON]
                                   [--baseline DIR]

For each max-min mode (``sdp``: min-max SDP + max-min SDP; ``closed_form``: min-max SDP only,
the max-min from its proved closed form) and each of ``reps`` random data sets it times, in
turn (interleaved, so that load changes on a shared machine hit both alike):

* ``rebuild``  what a user without the reusable object pays per step: construct a new
  :class:`~drise_opt.sdp.MinimaxProblem` (cvxpy expressions) and solve it once; that first
  solve goes through ``cvxpy.Problem.solve``, which compiles the DPP problem and solves it
  (split into ``build`` and ``first``);
* ``resolve``  ``problem.solve(P, C, R, G)`` of one problem built before the loop (after its
  first solve, i.e. through the direct Clarabel path unless ``--no-direct``).

It prints medians (ms) of the wall time and of the process CPU time (less sensitive to other
processes on a shared machine), the ratio ``rebuild / resolve`` of the medians, the part of a
resolve spent in the solver calls (``solve``: wall time of the attempts, including the
parameter map) and in Clarabel itself (``clarabel``: Clarabel's own solve time), Clarabel's
iterations of a re-solve (``iters``, both SDPs: independent of the load), and ``cold``, the very
first construct + solve in the process (one sample). ``--no-direct`` re-solves through
``cvxpy.Problem.solve`` (the behaviour before the direct path), for comparison.

``--baseline DIR`` times a second copy of the package, ``DIR/drise_opt`` (another commit, e.g.
``git archive main drise_opt | tar -x -C DIR``), imported under another name, in the same loop:
each step of each data set is timed for both, in alternating order, and the ratios of the
medians (this / baseline) are printed.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

from drise_opt import MomentSet
from drise_opt.sdp import MinimaxProblem


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * rng.uniform(0.2, 2.0, n)) @ Q.T


def _datasets(rng: np.random.Generator, reps: int, n: int, l: int, p: int):
    out = []
    while len(out) < reps:
        P, R, C = _spd(rng, n), _spd(rng, l), rng.standard_normal((l, n))
        G = rng.standard_normal((n, p)) if p else None
        if p:
            sv = np.linalg.svd(C @ G, compute_uv=False)
            if sv[-1] < 0.1 * sv[0]:
                continue
        out.append((P, C, R, G))
    return out


def _clarabel_time(prob: MinimaxProblem) -> float:
    """Clarabel's own solve time of the last solve (direct path or cvxpy's statistics)."""
    total = 0.0
    for sdp in (prob._minimax, prob._maxmin):
        if sdp is None:
            continue
        if prob.direct and sdp.direct.available and sdp.direct.last is not None:
            total += float(sdp.direct.last.solve_time)
        else:
            total += float(sdp.problem.solver_stats.solve_time or 0.0)
    return total


def _clarabel_iterations(prob) -> int:
    """Clarabel's iterations of the last re-solve, both SDPs (direct path; -1 when unknown)."""
    total = 0
    for sdp in (prob._minimax, prob._maxmin):
        if sdp is None:
            continue
        last = getattr(sdp.direct, "last", None)
        if not (prob.direct and sdp.direct.available and last is not None):
            return -1
        total += int(last.iterations)
    return total


def _timed(fn, *args, **kwargs):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - w0, time.process_time() - c0


def _load_baseline(directory: str):
    """The package ``directory/drise_opt`` imported as ``drise_opt_baseline`` (relative imports only)."""
    root = Path(directory) / "drise_opt"
    spec = importlib.util.spec_from_file_location(
        "drise_opt_baseline", root / "__init__.py", submodule_search_locations=[str(root)]
    )
    if spec is None or spec.loader is None:
        raise SystemExit(f"--baseline: no package at {root}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["drise_opt_baseline"] = mod
    spec.loader.exec_module(mod)
    return mod


KEYS = ("build", "first", "rebuild", "rebuild_cpu", "resolve", "resolve_cpu", "solve", "clarabel", "iters")


def bench(mode: str, data, n: int, l: int, p: int, sets: dict, opts: dict, direct: bool) -> dict:
    """Medians per contender (``sets``: name -> (MinimaxProblem class, state set, noise set)),
    every step of every data set timed for each contender in turn (the order alternates)."""
    kw = {"maxmin": mode, "solver_opts": opts, "direct": direct}
    probs, s, cold = {}, {}, {}
    for name, (cls, sx, sv) in sets.items():
        t0 = time.perf_counter()
        prob = cls(n, l, p, sx, sv, **kw)
        prob.solve(*data[0])
        cold[name] = time.perf_counter() - t0
        prob.solve(*data[1])  # second solve: sets up (and checks) the direct path once
        probs[name] = prob
        s[name] = {k: [] for k in KEYS}
    names = list(sets)
    for i, d in enumerate(data):
        for name in names if i % 2 == 0 else names[::-1]:
            cls, sx, sv = sets[name]
            prob, rec = probs[name], s[name]
            fresh, wb, cb = _timed(cls, n, l, p, sx, sv, **kw)
            _, wf, cf = _timed(fresh.solve, *d)
            res, wr, cr = _timed(prob.solve, *d)
            rec["build"].append(wb)
            rec["first"].append(wf)
            rec["rebuild"].append(wb + wf)
            rec["rebuild_cpu"].append(cb + cf)
            rec["resolve"].append(wr)
            rec["resolve_cpu"].append(cr)
            rec["solve"].append(res.solve_time)
            rec["clarabel"].append(_clarabel_time(prob))
            rec["iters"].append(_clarabel_iterations(prob))
    out = {}
    for name in names:
        med = {k: float(np.median(v)) for k, v in s[name].items()}
        med["cold"] = cold[name]
        med["ratio"] = med["rebuild"] / med["resolve"]
        med["ratio_cpu"] = med["rebuild_cpu"] / med["resolve_cpu"]
        out[name] = med
    return out


def accuracy(sets: dict, count: int, seed: int) -> dict:
    """How far the max-min SDP's value is from Theorem 3 (relative to the min-max value) on
    ``count`` random instances (``n, l`` in 1..4, any ``p``, ``theta2^x / theta2^v`` up to 1e3),
    per contender; ``(max, median, misses above 1e-6, failures)``."""
    rng = np.random.default_rng(seed)
    errs = {name: [] for name in sets}
    fails = dict.fromkeys(sets, 0)
    for k in range(count):
        n, l = int(rng.integers(1, 5)), int(rng.integers(1, 5))
        p = int(rng.integers(0, min(n, l) + 1))
        P, R, C = _spd(rng, n), _spd(rng, l), rng.standard_normal((l, n))
        G = rng.standard_normal((n, p)) if p else None
        t2x = 10 ** rng.uniform(0, 3 if k % 2 else 1)
        px = dict(theta1=rng.uniform(0, 1), theta2=t2x, theta3=rng.uniform(0, 2))
        pv = dict(theta1=rng.uniform(0, 1), theta2=10 ** rng.uniform(0, 1), theta3=rng.uniform(0, 2))
        for name, (cls, sx, _) in sets.items():
            ms = type(sx)
            try:
                r = cls(n, l, p, ms(**px), ms(**pv), check_rtol=0.5).solve(P, C, R, G)
                c = cls(n, l, p, ms(**px), ms(**pv), maxmin="closed_form", check_rtol=0.5).solve(P, C, R, G)
            except RuntimeError:  # SolverFailure (either package's)
                fails[name] += 1
                continue
            errs[name].append(abs(r.maxmin_value - c.maxmin_value) / abs(r.minimax_value))
    return {name: (max(e), float(np.median(e)), sum(x > 1e-6 for x in e), fails[name]) for name, e in errs.items()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=100)
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--l", type=int, default=4)
    ap.add_argument("--p", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", nargs="+", default=["sdp", "closed_form"], choices=["sdp", "closed_form"])
    ap.add_argument(
        "--no-direct", action="store_true", help="re-solve through cvxpy.Problem.solve instead of the direct path"
    )
    ap.add_argument(
        "--solver-opts",
        type=json.loads,
        default={},
        help="extra Clarabel options as JSON, e.g. '{\"iterative_refinement_enable\": true}'",
    )
    ap.add_argument(
        "--baseline", metavar="DIR", help="also time DIR/drise_opt (another commit), interleaved, and print the ratios"
    )
    ap.add_argument(
        "--accuracy",
        type=int,
        default=0,
        metavar="N",
        help="instead of timing: the max-min SDP's miss of Theorem 3 on N random instances",
    )
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    data = _datasets(rng, a.reps, a.n, a.l, a.p)
    sets = {"this": (MinimaxProblem, MomentSet(0.5, 1.3, 0.4), MomentSet(0.8, 1.1, 0.3))}
    if a.baseline:
        base = _load_baseline(a.baseline)
        from drise_opt_baseline.sdp import MinimaxProblem as BaseProblem  # type: ignore[import-not-found]

        sets["baseline"] = (BaseProblem, base.MomentSet(0.5, 1.3, 0.4), base.MomentSet(0.8, 1.1, 0.3))
    if a.accuracy:
        print(f"max-min SDP value vs Theorem 3, relative to the min-max value, {a.accuracy} random instances")
        for name, (mx, med, above, fails) in accuracy(sets, a.accuracy, a.seed).items():
            print(f"{name:>8}: max {mx:.2e}, median {med:.2e}, above 1e-6: {above}, solver failures: {fails}")
        return
    direct = not a.no_direct
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    print(
        f"n={a.n} l={a.l} p={a.p} reps={a.reps} direct={direct} solver_opts={a.solver_opts} "
        f"load average (1 min) at start {load}"
    )
    print(f"sets: x {sets['this'][1]}, v {sets['this'][2]}")
    print("medians in ms; ratio = rebuild / resolve (wall and CPU time)")
    print(
        f"{'maxmin':>12} {'code':>8} {'cold':>7} {'build':>7} {'first':>7} {'rebuild':>8} {'resolve':>8} "
        f"{'ratio':>6} {'reb_cpu':>8} {'res_cpu':>8} {'ratio':>6} {'solve':>7} {'clarabel':>8} {'iters':>5}"
    )
    for mode in a.modes:
        res = bench(mode, data, a.n, a.l, a.p, sets, a.solver_opts, direct)
        for name, m in res.items():
            ms = {k: 1e3 * v for k, v in m.items()}
            print(
                f"{mode:>12} {name:>8} {ms['cold']:7.2f} {ms['build']:7.2f} {ms['first']:7.2f} "
                f"{ms['rebuild']:8.2f} {ms['resolve']:8.2f} {m['ratio']:6.1f} "
                f"{ms['rebuild_cpu']:8.2f} {ms['resolve_cpu']:8.2f} {m['ratio_cpu']:6.1f} "
                f"{ms['solve']:7.2f} {ms['clarabel']:8.2f} {m['iters']:5.0f}"
            )
        if "baseline" in res:
            t, b = res["this"], res["baseline"]
            print(
                f"{mode:>12} this / baseline: resolve {t['resolve'] / b['resolve']:.2f} (CPU "
                f"{t['resolve_cpu'] / b['resolve_cpu']:.2f}), clarabel {t['clarabel'] / b['clarabel']:.2f}"
            )


if __name__ == "__main__":
    main()
