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
# # Input change or outlier: the regime map
#
# The paper's two threats pull in opposite directions. A persistent unknown input makes the
# innovation large for many steps; a measurement outlier makes it large for one. DRE clips both
# (and diverges under the input), ISE and DRISE's Step 2 clip neither along `C G`, and
# `DRISE(clip_input=True)` clips both again. PG-ISE (`drise_opt.filters.memory`, this project's
# extension) clips an exceedance only while it is isolated in time.
#
# A *regime map* asks, for every setting of input amplitude x outlier probability x outlier size,
# which estimator is best and how far each other one is from it. This notebook
#
# 1. runs a few cells of the linear map live (small: 50 runs per cell, fewer under test), through the
#    sweep API, and reads them with `drise_opt.experiments.regime`;
# 2. loads the committed maps (`papers/input_vs_outlier/map_out/`, written by
#    `python papers/input_vs_outlier/make_map.py --scenario linear|vehicle`) and draws them.
#
# How the map is read (`drise_opt.experiments.regime`): the *best* method of a cell has the lowest mean
# RMSE among those with no failed and no exploded run; every method's *ratio* to it is over the runs both
# completed, paired by run (run `r` has the same noise for every method), with a 95 % interval.

# %%
# %matplotlib inline
import ast
import os
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from drise_opt.experiments import LinearExperiment, LinearScenario, sweep
from drise_opt.experiments.plots import regime_map
from drise_opt.experiments.regime import regime_cells, winners

FAST = os.environ.get("DRISE_FAST") == "1"
RUNS, STEPS = (8, 120) if FAST else (50, 400)
MAPS = Path("..") / "papers" / "input_vs_outlier" / "map_out"

# %% [markdown]
# ## A few cells, live
#
# Three cells of the linear demo at the middle input amplitude (0.1, 2) m/s²: no outliers, 5 % of
# 10 sigma, 10 % of 30 sigma. Every method of a cell runs once over all its runs (one batch per
# estimator); the sweep could spread the cells over processes (`n_jobs=2`) with the same numbers.

# %%
methods = ("PG-ISE", "DRISE", "ISE", "DRE", "KF", "DRISE (clip d)", "KL-DRISE", "measurement only")
base = LinearScenario(steps=STEPS, methods=methods)
grid = [{"d_amplitude": (0.1, 2.0), "outlier_prob": p, "outlier_size": s} for p, s in ((0.0, 10.0), (0.05, 10.0),
                                                                                      (0.1, 30.0))]
live = sweep(LinearExperiment(), grid, runs=RUNS, seed=0, base=base)
cells = regime_cells(live.runs)
winners(cells)[["outlier_prob", "outlier_size", "best", "best_mean", "best_ci95", "runner_up", "runner_up_ratio"]]

# %% [markdown]
# Each method's ratio to the cell's best, with its paired 95 % half-width, and the failed and exploded
# runs (DRE's clipped corrections accumulate the input: it explodes in every run):

# %%
cells.pivot_table(index="method", columns=["outlier_prob", "outlier_size"], values="ratio",
                  sort=False).round(2)

# %%
fig = regime_map(cells, title=f"live: linear demo, input (0.1, 2), {RUNS} runs per cell", ncols=3)
plt.show()

# %% [markdown]
# ## The committed maps
#
# `make_map.py` writes `cells_x.csv` and `cells_d.csv` (the output of `regime_cells` for RMSE(x) and
# RMSE(d)) next to `summary.csv`. The pages `papers/input_vs_outlier/map.md` (linear) and
# `map_vehicle.md` (vehicle) hold the tables and the discussion, with the commands and run counts.

# %%
def load(scenario, metric="x"):
    c = pd.read_csv(MAPS / scenario / f"cells_{metric}.csv")
    c["d_amplitude"] = c["d_amplitude"].map(ast.literal_eval)
    return c


linear_x = load("linear")
runs_per_cell = int(linear_x["runs_ok"].max())
fig = regime_map(linear_x, title=f"linear demo, RMSE(x), {runs_per_cell} runs per cell (committed)")
plt.show()

# %% [markdown]
# Where PG-ISE is best, where it is within 5 % of the best (paired 95 % test), and where it is not,
# per input amplitude (rows) and outlier setting (columns):

# %%
def verdicts(cells):
    pg = cells[cells.method == "PG-ISE"].copy()
    pg["amplitude"] = pg["d_amplitude"].map(lambda a: f"{a[0]:g}, {a[1]:g}")
    pg["outliers"] = [("none" if p == 0 else f"{100 * p:g} % x {s:g}") for p, s in zip(pg.outlier_prob,
                                                                                      pg.outlier_size, strict=True)]
    pg["verdict"] = [("best" if b else "within 5 %" if w else f"{r:.2f}x {best}")
                     for b, w, r, best in zip(pg.is_best, pg.within5, pg.ratio, pg.best, strict=True)]
    return pg.pivot(index="amplitude", columns="outliers", values="verdict")


verdicts(linear_x)

# %%
verdicts(load("linear", "d"))

# %% [markdown]
# The vehicle map (each estimator drives its own closed loop; far fewer runs per cell, see its page):

# %%
vehicle_x = load("vehicle")
fig = regime_map(vehicle_x, title=f"vehicle, RMSE(x), {int(vehicle_x['runs_ok'].max())} runs per cell (committed)")
plt.show()
verdicts(vehicle_x)
