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
# # The paper's vehicle experiment, without CARLA
#
# The DRISE paper validates its filter in CARLA, which cannot run here. `drise_opt.sim` replaces it
# with a closed loop that gives the same kind of evidence: a BMW 320i single-track plant with tyre
# slip and load transfer (commonroad-vehicle-models, **not** the estimators' kinematic model), a
# pure-pursuit + PI controller that uses the *estimate*, the paper's $Q$ and $R$, and a square-wave
# unknown input on the actuators. Each estimator drives its own closed loop on the same noise.
#
# `drise-opt reproduce` runs all of this from the command line; `papers/drise_ifac/README.md` sets
# our table beside the paper's. Set `DRISE_FAST=1` for a short run.

# %%
# %matplotlib inline
import os

import matplotlib.pyplot as plt
import numpy as np

from drise_opt.experiments import run
from drise_opt.experiments.vehicle import PAPER_Q, PAPER_R, VehicleExperiment
from drise_opt.experiments.vehicle_report import format_table, make_figures
from drise_opt.models import kinematic_bicycle

FAST = os.environ.get("DRISE_FAST") == "1"

# %% [markdown]
# ## The estimators' model: the kinematic bicycle in CasADi
# State $[p_x, p_y, \psi, v]$, control $u = [\beta, a]$; the unknown input enters on the actuators
# ($u + d$), so $G_k = B_k$. The Jacobians come from CasADi's automatic differentiation of the RK4 map.

# %%
model = kinematic_bicycle(dt=0.05)
x, u = np.array([0.0, 0.0, 0.3, 10.0]), np.array([0.02, 0.5])
jac = model.jacobians(x, u, np.zeros(2))
print(model)
print("A =\n", np.round(jac.A, 4))
print("G = B:", np.allclose(jac.G, jac.B))
print("singular values of C G at v = 10 m/s:", np.linalg.svd(jac.G, compute_uv=False))
print("and at standstill:", np.linalg.svd(model.jacobians(np.zeros(4), u, np.zeros(2)).G, compute_uv=False))

# %% [markdown]
# At standstill $\beta$ has no effect, $\mathrm{rank}(C G) < p$ and Assumption 2 fails: the car starts
# at the path's target speed. The paper's $Q$ and $R$:

# %%
print("Q =", np.diag(PAPER_Q), " R =", np.diag(PAPER_R))

# %% [markdown]
# ## Default experiment (no outliers)

# %%
cfg = VehicleExperiment(steps=200 if FAST else 1300)
res = run(cfg, runs=1 if FAST else 3, seed=0)
print(format_table(res))

# %% [markdown]
# Without outliers every estimator is within a few percent of the measurement-only baseline
# $\hat x = C^+ y$: with all four states measured and the paper's large $Q$, the filters mostly
# follow the measurements. The unknown-input estimates are dominated by measurement noise divided
# by $dt$ (RMSE(d) about 1, the input's own size).

# %%
figs = make_figures(res)
plt.close("all")  # keep the figures, display them one per cell below
figs["fig2_state_errors"]

# %%
figs["fig3_trajectories"]

# %%
figs["fig4_input_errors"]

# %%
figs["fig5_covariance_traces"]

# %% [markdown]
# ## With measurement outliers
# Five percent of the steps carry a 10-sigma outlier on every component. This is where the
# Huber update earns its keep.

# %%
res_out = run(VehicleExperiment(steps=200 if FAST else 1300, outlier_prob=0.05), runs=1 if FAST else 3, seed=0)
print(format_table(res_out))
plt.close("all")
