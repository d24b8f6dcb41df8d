"""Reusable outputs of the vehicle experiment: per-run results (CSV) and the configuration (JSON).

``runs.csv`` has one row per run x method (RMSE(x), RMSE(d), the per-component RMSEs, the
cross-track RMS, whether and why the loop failed). ``config.json`` holds every setting of
:class:`~drise_opt.experiments.vehicle.VehicleExperiment` (with ``Q`` and ``R``), the seed, the run
indices and the versions of python and the numerical packages. :func:`load_experiment` reads a
folder back into the configuration and the per-run arrays, so that its table can be regenerated
(:func:`summary_from_folder`) without rerunning anything.
"""

from __future__ import annotations

import csv
import json
import platform
from dataclasses import fields
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .._docs import fill_doc
from ..errors import DimensionError, ParameterRangeError
from .protocol import ExperimentRun, SummaryRow, summarize
from .vehicle import VehicleExperiment
from .vehicle_run import PLANT_SUBSTEPS, RUN_FIELDS

__all__ = ["write_runs_csv", "write_config_json", "config_dict", "load_experiment", "summary_from_folder"]

_PACKAGES = ("drise-opt", "numpy", "scipy", "casadi", "cvxpy", "matplotlib", "commonroad-vehicle-models")


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def config_dict(result: ExperimentRun) -> dict[str, Any]:
    """Everything needed to rerun ``result``: settings, seed, run indices, plant, versions.

    Parameters
    ----------
    result : ExperimentRun
        A result of :func:`~drise_opt.experiments.vehicle_run.run_experiment`.
    """
    cfg = result.config
    settings = {}
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        settings[f.name] = np.asarray(v).tolist() if isinstance(v, (np.ndarray, tuple)) else v
    batch = result.extras
    runs = [int(r) for r in batch.runs] if batch is not None else [int(r) for r in result.run_indices]
    return {
        "experiment": settings,
        "seed": int(result.seed),
        "runs": runs,
        "seeding": "run r uses numpy.random.SeedSequence(seed, spawn_key=(r,)), shared by all methods",
        "simulator": (
            "batched closed loop (drise_opt.sim.batch_loop), plant BatchPlant: CasADi RK4, "
            f"{PLANT_SUBSTEPS} substeps per sample, more at low speed"
        )
        if batch is not None
        else "scalar closed loop (drise_opt.sim.closed_loop), plant solve_ivp",
        "versions": _versions(),
    }


@fill_doc
def write_config_json(result: ExperimentRun, path: Path) -> None:
    """Write :func:`config_dict` as indented JSON.

    Parameters
    ----------
    {result_path}
    """
    Path(path).write_text(json.dumps(config_dict(result), indent=2, sort_keys=False) + "\n")


def write_runs_csv(result: ExperimentRun, path: Path) -> None:
    """One row per run x method (:data:`RUN_FIELDS`); NaN where a loop failed or has no input estimate.

    Parameters
    ----------
    result : ExperimentRun
        The result (its per-run table).
    path : Path
        The file.
    """
    kinds = {"run": int, "failed_step": int, "failed": bool, "method": str, "reason": str}
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(RUN_FIELDS))
        w.writeheader()
        for row in result.runs[list(RUN_FIELDS)].itertuples(index=False):
            out = {}
            for k, v in zip(RUN_FIELDS, row, strict=True):
                out[k] = kinds[k](v) if k in kinds else repr(float(v))
            w.writerow(out)


def load_experiment(folder: str | Path) -> tuple[VehicleExperiment, int, dict[str, dict[str, np.ndarray]]]:
    """Read ``config.json`` and ``runs.csv`` of a folder.

    Returns
    -------
    config : VehicleExperiment
    seed : int
    per_method : dict
        ``{method: {field: array over runs}}`` for the numeric fields of :data:`RUN_FIELDS`
        (``failed`` as bool, ``reason`` as str).
    """
    folder = Path(folder)
    for name in ("config.json", "runs.csv"):
        if not (folder / name).is_file():
            raise ParameterRangeError(f"folder {folder} has no {name}")
    conf = json.loads((folder / "config.json").read_text())
    settings = dict(conf["experiment"])
    for key in ("Q", "R"):
        settings[key] = np.array(settings[key], dtype=float)
    for key in ("d_amplitude", "methods"):
        settings[key] = tuple(settings[key])
    names = {f.name for f in fields(VehicleExperiment)}
    cfg = VehicleExperiment(**{k: v for k, v in settings.items() if k in names})
    per: dict[str, dict[str, list]] = {}
    with open(folder / "runs.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            d = per.setdefault(row["method"], {k: [] for k in RUN_FIELDS if k != "method"})
            for k in d:
                v = row[k]
                d[k].append(v == "True" if k == "failed" else v if k == "reason" else float(v))
    out = {m: {k: np.array(v) for k, v in d.items()} for m, d in per.items()}
    lengths = {v["run"].size for v in out.values()}
    if len(lengths) != 1:
        raise DimensionError(f"runs.csv holds different numbers of runs per method: {sorted(lengths)}")
    return cfg, int(conf["seed"]), out


def summary_from_folder(folder: str | Path) -> list[SummaryRow]:
    """The summary rows (:func:`~drise_opt.experiments.protocol.summarize`) recomputed from a
    folder's ``runs.csv``.

    Parameters
    ----------
    folder : str or Path
        A folder written by ``drise-opt reproduce``.
    """
    import pandas as pd

    cfg, _, _ = load_experiment(folder)
    table = pd.read_csv(Path(folder) / "runs.csv", keep_default_na=False, na_values=["nan"])
    table["failed"] = table["failed"].astype(str) == "True"
    return summarize(table, cfg.methods)
