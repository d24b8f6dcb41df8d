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
# # drise_opt quick start
#
# The four closed-form estimators of the DRISE paper on the built-in linear example: a planar
# constant-velocity target whose acceleration is an **unknown input** (a square wave, the shape
# of the paper's $d_k$), all four states measured, and occasional measurement **outliers**.
#
# * **KF** – Kalman filter, ignores the unknown input;
# * **ISE** – input and state estimation (Algorithm 1, Steps 1–3, then the minimum-variance update);
# * **DRE** – Wang & Ye's distributionally robust estimator (moment set + Huber), no unknown input;
# * **DRISE** – Algorithm 1 of the paper.
#
# Set `DRISE_FAST=1` to shrink the workload (the test suite does).

# %%
# %matplotlib inline
import os

import matplotlib.pyplot as plt
import numpy as np

import drise_opt as do
from drise_opt.experiments.linear import LinearScenario, linear_target, simulate_linear
from drise_opt.plotting import plot_covariance_traces, plot_input_errors, plot_state_errors

FAST = os.environ.get("DRISE_FAST") == "1"
sc = LinearScenario(steps=120 if FAST else 600)
system = linear_target(sc)
system

# %% [markdown]
# ## One realisation
# Row `i` of `Y` is $y_{i+1}$; row `i` of a result is $\hat x_{i+1}$ and $\hat d_i$.

# %%
rng = np.random.default_rng(1)
X, Y, D = simulate_linear(sc, rng)
x0, P0 = np.zeros(4), np.diag([1.0, 1.0, 0.1, 0.1])
theta_x, theta_v = do.MomentSet(theta2=sc.theta2x), do.MomentSet(theta2=sc.theta2v)
eps = do.Contamination(sc.eps)
print(eps)

results = {
    "DRISE": do.DRISE(system, x0, P0, theta_x, theta_v, eps).run(Y),
    "ISE": do.ISE(system, x0, P0).run(Y),
    "DRE": do.DRE(system, x0, P0, theta_x, theta_v, eps).run(Y),
    "KF": do.KalmanFilter(system, x0, P0).run(Y),
}
for name, r in results.items():
    rmse = np.sqrt(np.mean(np.sum((r.x - X) ** 2, axis=1)))
    print(f"{name:6s} RMSE(x) = {rmse:8.4f}   entries clipped by psi: {int(r.n_clipped.sum())}")

# %%
t = sc.dt * np.arange(1, sc.steps + 1)
labels = ["p_x [m]", "p_y [m]", "v_x [m/s]", "v_y [m/s]"]
fig = plot_state_errors(t, {k: X - r.x for k, r in results.items()}, labels)

# %% [markdown]
# DRE cannot follow the unknown acceleration: Huber's $\psi$ caps each correction, so a
# persistent model error accumulates. ISE and DRISE estimate $d$ and stay unbiased.

# %%
fig = plot_input_errors(t, {k: D - results[k].d for k in ("DRISE", "ISE")}, ["a_x [m/s^2]", "a_y [m/s^2]"])

# %%
fig = plot_covariance_traces(
    t, {k: r.P for k, r in results.items()}, {k: results[k].Pd for k in ("DRISE", "ISE")}
)

# %% [markdown]
# ## Diagnostics
# In the paper form with $\theta_2^x = \theta_2^v$ the innovation matrix $S_k$ has rank $l - p = 2$;
# with $\theta_2^x > \theta_2^v$ it is positive definite; with $\theta_2^x < \theta_2^v$ it is
# indefinite and DRISE refuses to run (use `form="consistent"`).

# %%
print("rank S_k (DRISE, theta2x > theta2v):", set(results["DRISE"].S_rank.tolist()))
print("rank S_k (ISE):", set(results["ISE"].S_rank.tolist()))
try:
    do.DRISE(system, x0, P0, do.MomentSet(theta2=1.0), do.MomentSet(theta2=1.2)).run(Y)
except do.IndefiniteInnovationError as err:
    print("IndefiniteInnovationError:", str(err)[:160], "...")
consistent = do.DRISE(system, x0, P0, do.MomentSet(theta2=1.0), do.MomentSet(theta2=1.2), eps, form="consistent").run(Y)
print("consistent form RMSE(x):", np.sqrt(np.mean(np.sum((consistent.x - X) ** 2, axis=1))))

# %% [markdown]
# ## A parameter grid in one call, failures per trial, and the gradient
# Every estimator takes per-trial parameters: one call evaluates a whole grid of $\theta_2^x$ on the
# same record (or on a batch of records `Y` of shape `(B, N, l)`). A trial that fails (here the
# paper form with $\theta_2^x < \theta_2^v$ makes $S_k$ indefinite) is recorded, the others go on.

# %%
grid = np.linspace(1.0, 1.3, 7)
batch = do.DRISE(system, x0, P0, do.MomentSet(theta2=grid), contamination=eps).run(Y)
rmse = np.sqrt(np.mean(np.sum((batch.x - X) ** 2, axis=-1), axis=-1))
print("theta2x:", grid.round(2).tolist())
print("RMSE(x):", rmse.round(3).tolist())
mixed = do.DRISE(system, x0, P0, do.MomentSet(theta2=[1.1, 1.0]), do.MomentSet(theta2=[1.0, 1.2]), eps).run(Y)
print("failed_step:", mixed.failed_step.tolist(), "|", mixed.failure[1][:90], "...")

# %% [markdown]
# The same run compiled (CasADi SX, a generated C loop) gives the same numbers, and, being one CasADi
# expression, it has an exact gradient: $\partial\,\mathrm{RMSE}/\partial\theta_2^x$ by AD.

# %%
from drise_opt.filters.gradient import loss_gradient

drise = do.DRISE(system, x0, P0, do.MomentSet(theta2=1.15), contamination=eps)
a, b = drise.run(Y, backend="numpy"), drise.run(Y, backend="compiled")
print("compiled vs numpy, max |x| difference:", float(np.abs(a.x - b.x).max()))
value, grad = loss_gradient(drise, Y, X, wrt=("theta2x", "eps"))
print(f"RMSE(x) = {value:.4f}, d/dtheta2x = {grad['theta2x']:.4f}, d/deps = {grad['eps']:.4f}")
fig, ax = plt.subplots(figsize=(5, 3))
ax.plot(grid, rmse, "o-", label="RMSE(x) over the grid")
ax.plot([1.1, 1.2], [value - 0.05 * grad["theta2x"], value + 0.05 * grad["theta2x"]], "r-", label="AD tangent at 1.15")
ax.set_xlabel(r"$\theta_2^x$")
ax.set_ylabel("RMSE(x) [m]")
ax.legend()

# %% [markdown]
# ## Monte Carlo table
# The same table as `drise-opt demo`: `run(config, runs=..., seed=...)` seeds run `r` from `(seed, r)`
# alone; `result.runs` is the per-run table, `result.summary()` one typed row per method.

# %%
from drise_opt.experiments import run

result = run(sc, runs=3 if FAST else 20, seed=0)
print(result.format())
result.runs.head()
plt.close("all")
