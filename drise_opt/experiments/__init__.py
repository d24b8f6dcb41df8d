"""Every experiment of the project, under one protocol, and sweeps over them.

* the protocol (:mod:`~drise_opt.experiments.protocol`): a frozen config, per-run results seeded by
  ``(seed, run)`` alone (a ``pandas.DataFrame``), one :class:`SummaryRow` per method, the one RMSE;
  :func:`run` runs any experiment from its config;
* the experiments: the linear demo (:mod:`~drise_opt.experiments.linear`), the paper's vehicle
  experiment (:mod:`~drise_opt.experiments.vehicle`, ``vehicle_run``, ``vehicle_report``,
  ``vehicle_outputs``, ``metrics``), Wang & Ye's benchmark (:mod:`~drise_opt.experiments.wang_ye`)
  and the closed-form theta map (:mod:`~drise_opt.experiments.theta_map`);
* :func:`sweep`, which runs any experiment over a grid of settings serially, on local processes
  or on a Dask cluster, with a resumable store;
* reading a sweep: :mod:`~drise_opt.experiments.regime` (which method wins in each cell, by how
  much, with paired 95 % intervals, failed and exploded runs), :mod:`~drise_opt.experiments.plots`
  (heat maps, lines with bands, the regime map) and :mod:`~drise_opt.experiments.report` (what the
  scripts that turn a sweep into a page share).
"""

from .linear import LinearExperiment, LinearScenario
from .protocol import RUN_COLUMNS, Experiment, ExperimentRun, SummaryRow, rmse, run_rng, run_seed, summarize
from .runner import experiment_for, run
from .store import StoreMismatchError, SweepStore
from .sweep import SweepResult, grid_points, summarize_runs, sweep
from .vehicle import VehicleExperiment
from .vehicle_run import VehicleMonteCarlo
from .wang_ye import WangYeConfig, WangYeExperiment

__all__ = [
    "Experiment",
    "ExperimentRun",
    "SummaryRow",
    "RUN_COLUMNS",
    "run",
    "experiment_for",
    "rmse",
    "run_rng",
    "run_seed",
    "summarize",
    "LinearExperiment",
    "LinearScenario",
    "VehicleExperiment",
    "VehicleMonteCarlo",
    "WangYeConfig",
    "WangYeExperiment",
    "sweep",
    "SweepResult",
    "grid_points",
    "summarize_runs",
    "SweepStore",
    "StoreMismatchError",
]
