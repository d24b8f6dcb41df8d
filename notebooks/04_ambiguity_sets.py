# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Ambiguity sets: moment, Wasserstein, KL - and one of your own
#
# The DRISE paper robustifies Algorithm 1 with moment-based sets and names Wasserstein and KL balls
# as future work. Here all of them run on the built-in linear example (a planar constant-velocity
# target with an unknown square-wave acceleration), with and without the unknown-input structure:
#
# | filter | set | unknown input |
# |---|---|---|
# | `KalmanFilter` | none | ignored |
# | `DRE` | moment (`theta2`) + Huber contamination | ignored |
# | `WassersteinKalmanFilter` | Gelbrich ball on the joint of `(x, y)` | ignored |
# | `KLRobustKalmanFilter` | KL ball, Levy-Nikoukhah prior tilt | ignored |
# | `ISE` | none | Algorithm 1, Steps 1-3 |
# | `DRISE` | moment + contamination | Algorithm 1 |
# | `DRISE(state_set=WassersteinSet)` | Gelbrich ball on the joint of `(e*, z)` | Steps 1-3, then the ball |
# | `DRISE(state_set=KLSet)` | KL tilt of the post-input prior `P*` | Steps 1-3, then the tilt |
#
# Two regimes: a **persistent unknown input** (no outliers) and **measurement outliers** (no input).
# Then a new set is defined in a few lines and used in the SDP, the numerical robust filter and
# `verify_run` without touching the library. Derivations: `papers/derivations/wasserstein_kl.md`.
#
# The vehicle experiment is not compared here: its estimators are the *extended* filters on the
# nonlinear bicycle model, and there are no extended Wasserstein / KL filters yet.

# %%
# %matplotlib inline
import os
from dataclasses import dataclass

import cvxpy as cp
import matplotlib.pyplot as plt
import numpy as np

import drise_opt as do
from drise_opt.ambiguity import AmbiguitySet, KLSet, WassersteinSet
from drise_opt.experiments.linear import LinearScenario, linear_target, simulate_linear
from drise_opt.verify import verify_run

FAST = os.environ.get("DRISE_FAST") == "1"
RUNS, STEPS = (3, 120) if FAST else (20, 400)

# %% [markdown]
# ## The estimators and the two regimes

# %%
def estimators(system):
    x0, P0 = np.zeros(4), np.diag([1.0, 1.0, 0.1, 0.1])
    sx, sv, c = do.MomentSet(theta2=1.05), do.MomentSet(theta2=1.0), do.Contamination(eps=0.05)
    rho, tol = 0.1, 0.05
    return {
        "KF": do.KalmanFilter(system, x0, P0),
        "DRE": do.DRE(system, x0, P0, sx, sv, c),
        "WKF": do.WassersteinKalmanFilter(system, x0, P0, rho),
        "KLKF": do.KLRobustKalmanFilter(system, x0, P0, tol),
        "ISE": do.ISE(system, x0, P0),
        "DRISE": do.DRISE(system, x0, P0, sx, sv, c),
        "W-DRISE": do.DRISE(system, x0, P0, state_set=WassersteinSet(rho)),
        "KL-DRISE": do.DRISE(system, x0, P0, state_set=KLSet(tol)),
    }


regimes = {
    "persistent unknown input": LinearScenario(steps=STEPS, outlier_prob=0.0),
    "measurement outliers": LinearScenario(steps=STEPS, d_amplitude=(0.0, 0.0), outlier_prob=0.05),
}
rmse = {}
for regime, sc in regimes.items():
    system = linear_target(sc)
    sims = [simulate_linear(sc, np.random.default_rng(r)) for r in range(RUNS)]
    X = np.stack([s[0] for s in sims])
    Y = np.stack([s[1] for s in sims])
    for name, est in estimators(system).items():
        res = est.run(Y, keep=("x",))  # the runs as one batch
        per_run = np.sqrt(np.mean(np.sum((res.x - X) ** 2, axis=-1), axis=-1))
        rmse[regime, name] = (per_run.mean(), per_run.std())

names = list(estimators(linear_target()).keys())
print(f"RMSE(x), mean +- std over {RUNS} runs of {STEPS} steps")
print(f"{'':10s}" + "".join(f"{r:>30s}" for r in regimes))
for name in names:
    print(f"{name:10s}" + "".join(f"{rmse[r, name][0]:>22.3f} +- {rmse[r, name][1]:5.3f}" for r in regimes))

# %% [markdown]
# What to read in the table (see the printed numbers, they are this run's):
# * under the **persistent input**, the filters that ignore `G` (KF, DRE, WKF, KLKF) carry the
#   unmodelled acceleration as a bias; the unknown-input versions remove it. Wasserstein and KL
#   robustification of the *state-only* filters inflate the prior, which makes them trust the
#   measurements more and partly follow the input;
# * under **outliers**, only the Huber clipping of DRE / DRISE bounds the effect of a large
#   innovation: the Wasserstein and KL balls are balls of *Gaussians* and give linear updates,
#   which pass an outlier through with a (larger) gain - here they are worse than the plain KF.
#   The unknown-input filters pay for estimating an input that is absent (the one-step input
#   estimate divides measurement noise by `dt`), and DRISE's clipping does not reach its input
#   estimate (README, "The demo and what it shows"), so DRE is best in this regime.
#
# (Full workload, `python notebooks/execute.py 04_ambiguity_sets.py`: 20 runs x 400 steps,
# about 40 s here; the test suite runs it with `DRISE_FAST=1`.)

# %%
fig, ax = plt.subplots(figsize=(8, 3.5))
w = 0.38
for j, regime in enumerate(regimes):
    vals = [rmse[regime, n][0] for n in names]
    ax.bar(np.arange(len(names)) + (j - 0.5) * w, vals, w, label=regime)
ax.set_xticks(np.arange(len(names)), names, rotation=30)
ax.set_yscale("log")
ax.set_ylabel("RMSE(x)")
ax.legend()
fig.tight_layout()

# %% [markdown]
# ## A new ambiguity set in a few lines
#
# A set only has to describe itself to the SDPs: `constraints(moments, nominal)` returns cvxpy
# constraints on the worst-case member's covariance (`moments.cov`) around the nominal
# (`nominal.matrix`, in scaled units). Here: covariances below `a N` whose trace is at most
# `b tr N` - a spectral bound tightened by a total-variance budget.

# %%
@dataclass(frozen=True)
class SpectralTraceSet(AmbiguitySet):
    a: float = 1.5  # Sigma <= a N
    b: float = 1.1  # tr Sigma <= b tr N

    def constraints(self, moments, nominal):
        S, N = moments.cov, nominal.matrix
        return [S << self.a * N, cp.trace(S) <= self.b * float(np.trace(N))]


# %% [markdown]
# **In the SDP.** With a loose trace budget it is the moment set `theta2 = a`; with a tight one the
# worst case is smaller and the min-max gain differs from the closed form's.

# %%
sc = LinearScenario(steps=30 if FAST else 200, outlier_prob=0.0)
system = linear_target(sc)
_, Y, _ = simulate_linear(sc, np.random.default_rng(0))
P, C, R = np.diag([0.3, 0.3, 0.2, 0.2]), np.eye(4), system.horizon(1, 1).R[0]
for s in (SpectralTraceSet(1.5, 100.0), do.MomentSet(theta2=1.5), SpectralTraceSet(1.5, 1.1)):
    r = do.sdp.solve_minimax(P, C, R, state_set=s)
    print(f"{s!r:42s} min-max value {r.minimax_value:.5f}, gap {r.gap:.1e}")

# %% [markdown]
# **In the numerical robust filter** (the min-max SDP at every step) and **in `verify_run`**, which
# checks whether DRE's closed form (`theta2^x = 1.5`) is the min-max update for this set along the
# run: it is not (the report says by how much its gain is sub-optimal).

# %%
x0, P0 = np.zeros(4), np.diag([1.0, 1.0, 0.1, 0.1])
n_filter = 5 if FAST else 40
plain = do.KalmanFilter(system, x0, P0).run(Y[:n_filter])
robust = do.SDPRobustFilter(system, x0, P0, state_set=SpectralTraceSet()).run(Y[:n_filter])
print(f"trace of P, last step: KF {np.trace(plain.P[-1]):.4f}, SDP filter with the new set "
      f"{np.trace(robust.P[-1]):.4f}")
dre = do.DRE(system, x0, P0, do.MomentSet(theta2=1.5))
v = verify_run(system, x0, P0, Y[:n_filter], method=dre, state_set=SpectralTraceSet(), every=1)
print(v.format())

# %% [markdown]
# The same works for any update function of your own with the kernel signature
# `update(x_pred, P_pred, y, m) -> StepOutput | (x, P)` (`drise_opt.verify`): here the Kalman
# update with the prior inflated to `1.5 P^-`, checked against the moment set it was derived for.

# %%
def inflated_kalman(x_pred, P_pred, y, m):
    C, R, V = m.C[0], m.R[0], 1.5 * P_pred[0]
    K = np.linalg.solve(C @ V @ C.T + R, C @ V).T
    A = np.eye(V.shape[0]) - K @ C
    return x_pred + (y - x_pred @ C.T) @ K.T, (A @ V @ A.T + K @ R @ K.T)[None]


v = verify_run(system, x0, P0, Y[:n_filter], method=inflated_kalman, state_set=do.MomentSet(theta2=1.5),
               unknown_input=False)
print(v.format())

# %% [markdown]
# ## The vehicle experiment
#
# The same estimators by name on the paper's closed loop (`drise_opt.experiments.vehicle`: the
# single-track plant, the filters on the linearised kinematic bicycle), in the two regimes: a
# persistent unknown input of `(0.1 rad, 2 m/s^2)` without outliers, and the default small input
# with 5 % of the steps carrying a 10-sigma outlier. Every method drives its own loop on the same
# noise. (Full workload: 3 runs x 1300 steps per regime, a few minutes; `DRISE_FAST=1`: 1 run x 100.)

# %%
from drise_opt.experiments import run as run_experiment
from drise_opt.experiments.vehicle import VehicleExperiment

vehicle_methods = ("KF", "DRE", "WKF", "KLKF", "ISE", "DRISE", "W-DRISE", "KL-DRISE")
v_runs, v_steps = (1, 100) if FAST else (3, 1300)
vehicle = {
    "persistent input": VehicleExperiment(steps=v_steps, d_amplitude=(0.1, 2.0), methods=vehicle_methods),
    "outliers": VehicleExperiment(steps=v_steps, outlier_prob=0.05, methods=vehicle_methods),
}
for regime, cfg in vehicle.items():
    print(regime)
    print(run_experiment(cfg, runs=v_runs, seed=0).format())
    print()

# %% [markdown]
# What the full workload printed (3 runs, mean ± 95 % CI): with the persistent input every filter
# but DRE stays at RMSE(x) 0.42-0.43 (DRE clips the innovation the input causes and drifts away:
# 15.1); with outliers DRE (0.75) and DRISE (0.82) are best, and the Wasserstein and KL filters and
# their unknown-input versions are at the KF's level (1.05-1.09), as on the linear demo: balls of
# Gaussians give linear updates. On the vehicle the state is fully measured, so the unknown-input
# versions change RMSE(x) little; no set here is safe in both regimes (the research issue on
# telling an input change from an outlier).
