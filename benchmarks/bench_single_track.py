"""Accuracy and per-step cost of the CasADi single-track model (``drise_opt.models.SingleTrackModel``).

Usage: ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_single_track.py [--steps N] [--repeats R]``
from the repository root.

1. Accuracy: the 65 s runs of ``tests/models/test_single_track.py`` (1,300 samples of 50 ms; the
   rate-input manoeuvre and the servo run with the plant test's slip commands), RK4 with 1, 2, 4, 8
   substeps against ``solve_ivp`` (RK45, rtol 1e-8, atol 1e-10) on commonroad's
   ``vehicle_dynamics_st`` with the inputs held over each sample. The reference itself is checked
   against DOP853 at rtol 1e-10 / atol 1e-12.
2. Cost per 50 ms step, called from Python with numpy arrays (servo mode, the ODE of
   ``SingleTrackPlant``), against ``SingleTrackPlant().step`` (``solve_ivp`` RK45, rtol 1e-6, its
   default) on the same commands; each repetition runs every contender over N consecutive steps,
   in a rotated order (interleaved); medians over R repetitions. Also ``step_batch(64)`` per
   vehicle (default substeps), serial and ``"thread"``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import platform
import sys
import time
from importlib.metadata import version
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drise_opt.models import SingleTrackModel, commonroad_vehicle2
from drise_opt.sim import SingleTrackPlant
from tests.models.test_single_track import (
    DT,
    SERVO_GAIN,
    X0,
    manoeuvre,
    servo_commands,
    zoh_reference,
)

SUBSTEPS = (1, 2, 4, 8)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def accuracy(params) -> None:
    runs = {
        "rate input (manoeuvre)": (manoeuvre(), None),
        "servo, slip commands": (servo_commands(params), SERVO_GAIN),
    }
    for name, (U, gain) in runs.items():
        t0 = time.perf_counter()
        ref = zoh_reference(X0, U, params, servo_gain=gain)
        t_ref = time.perf_counter() - t0
        tight = zoh_reference(X0, U, params, servo_gain=gain, rtol=1e-10, atol=1e-12, method="DOP853")
        print(
            f"\n{name}: 65 s, speed {ref[:, 3].min():.1f}-{ref[:, 3].max():.1f} m/s; "
            f"reference {t_ref:.2f} s, its end position vs DOP853 rtol 1e-10: "
            f"{np.hypot(*(ref[-1, :2] - tight[-1, :2])):.1e} m"
        )
        print("  substeps  end position error [m]  max position error [m]  max |state error|")
        rows = {
            f"RK4 x{n}": SingleTrackModel(params, substeps=n, steering_servo_gain=gain).simulate(X0, U)
            for n in SUBSTEPS
        }
        # SingleTrackPlant's own setting (RK45, rtol 1e-6, atol 1e-8), for comparison
        rows["RK45 1e-6"] = zoh_reference(X0, U, params, servo_gain=gain, rtol=1e-6, atol=1e-8)
        for label, X in rows.items():
            e = np.hypot(*(X[:, :2] - ref[:, :2]).T)
            print(f"  {label:>9s} {e[-1]:22.2e}  {e.max():22.2e}  {np.abs(X - ref).max():17.2e}")


def cost(params, steps: int, repeats: int) -> None:
    k = np.arange(steps)
    beta = 0.08 * np.sin(0.05 * k)
    acc = 0.5 * np.cos(0.03 * k)
    U_plant = np.c_[beta, acc]
    ratio = (params.a + params.b) / params.b

    plant = SingleTrackPlant(params=params)
    models = {n: SingleTrackModel(params, substeps=n, steering_servo_gain=SERVO_GAIN) for n in SUBSTEPS}

    def run_plant() -> float:
        x = X0.copy()
        t0 = time.perf_counter()
        for u in U_plant:
            x = plant.step(x, u, DT)
        return (time.perf_counter() - t0) / steps

    def run_model(model: SingleTrackModel):
        step = model.step

        def run() -> float:
            x = X0.copy()
            t0 = time.perf_counter()
            for b, a in U_plant:
                u = np.array([math.atan(ratio * math.tan(b)), a])  # the plant's slip -> steering map
                x = step(x, u).full().ravel()
            return (time.perf_counter() - t0) / steps

        return run

    def run_dm() -> float:  # the same call without numpy <-> DM conversion (fixed arguments)
        step = dflt.step
        xd, ud = ca.DM(X0), ca.DM([0.05, 0.5])
        t0 = time.perf_counter()
        for _ in range(steps):
            step(xd, ud)
        return (time.perf_counter() - t0) / steps

    B = 64
    rng = np.random.default_rng(0)
    XB = np.tile(X0, (B, 1)).T.copy()
    XB[3] = rng.uniform(5.0, 20.0, B)
    UB = np.c_[rng.uniform(-0.1, 0.1, B), rng.uniform(-2, 2, B)].T.copy()
    dflt = SingleTrackModel(params, steering_servo_gain=SERVO_GAIN)

    def run_batch(mode: str, threads: int | None = None):
        fun = dflt.step.map(B, "thread") if threads == -1 else dflt.step_batch(B, mode, threads)
        n_calls = max(1, steps // 10)

        def run() -> float:
            X = XB
            t0 = time.perf_counter()
            for _ in range(n_calls):
                X = fun(X, UB).full()
            return (time.perf_counter() - t0) / (n_calls * B)

        return run

    contenders = {"SingleTrackPlant.step (solve_ivp RK45, rtol 1e-6)": run_plant}
    for n, m in models.items():
        contenders[f"SingleTrackModel.step, RK4 x{n}"] = run_model(m)
    contenders[f"SingleTrackModel.step, RK4 x{dflt.substeps}, DM arguments"] = run_dm
    contenders[f"step_batch({B}) serial, per vehicle (RK4 x{dflt.substeps})"] = run_batch("serial")
    contenders[f"step_batch({B}, 'thread'), {os.cpu_count()} threads, per vehicle"] = run_batch("thread")
    contenders[f"step.map({B}, 'thread') (1 thread/vehicle), per vehicle"] = run_batch("thread", -1)
    names = list(contenders)
    for fn in contenders.values():  # warm-up
        fn()
    times: dict[str, list[float]] = {n: [] for n in names}
    for r in range(repeats):
        order = names[r % len(names) :] + names[: r % len(names)]
        for n in order:
            times[n].append(contenders[n]())
    base = float(np.median(times[names[0]]))
    print(f"\nper 50 ms step, median of {repeats} interleaved repetitions of {steps} steps:")
    for n in names:
        med = float(np.median(times[n]))
        print(f"  {n:58s} {med * 1e6:9.1f} us   plant / this = {base / med:7.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--skip-accuracy", action="store_true")
    args = ap.parse_args()
    print(
        f"CPU: {cpu_model()} ({os.cpu_count()} logical CPUs); OPENBLAS_NUM_THREADS="
        f"{os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    print(
        "python "
        + platform.python_version()
        + ", "
        + ", ".join(f"{p} {version(p)}" for p in ("numpy", "scipy", "casadi", "commonroad-vehicle-models"))
    )
    params = commonroad_vehicle2()
    if not args.skip_accuracy:
        accuracy(params)
    cost(params, args.steps, args.repeats)


if __name__ == "__main__":
    main()
