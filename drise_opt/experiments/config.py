"""Sweep configurations in TOML, for ``drise-opt sweep CONFIG.toml``.

::

    experiment = "linear"          # or "vehicle", "wang-ye"
    runs = 20                      # Monte Carlo runs per point
    seed = 0
    n_jobs = 2                     # local processes (or: scheduler = "tcp://host:8786")
    store = "sweep_store"          # optional: resumable
    out = "sweep_out"              # runs.csv, summary.csv (and a figure)

    [base]                         # settings that differ from the experiment's defaults
    steps = 200

    [grid]                         # the Cartesian product of these values
    theta2x = [1.0, 1.05, 1.1]
    eps = [0.0, 0.05]

``grid`` may instead be an array of tables (``[[grid]]`` blocks): the points are then the union of
the blocks' Cartesian products, in order, and a setting that a block does not vary takes its
``base`` value there (so the baselines that do not depend on the thetas need not be rerun at every
theta). Every key is checked before anything runs: an unknown key or setting, a value of the wrong type or
an empty grid raises :class:`SweepConfigError` (a :class:`ParameterRangeError`) naming it.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ParameterRangeError
from .estimators import check_methods
from .linear import LinearExperiment
from .protocol import Experiment
from .sweep import grid_points
from .vehicle_run import VehicleMonteCarlo
from .wang_ye import WangYeExperiment

__all__ = ["SweepConfig", "SweepConfigError", "load_sweep_config", "EXPERIMENTS"]

#: The experiments a config can name.
EXPERIMENTS: dict[str, Callable[[], Experiment]] = {
    "linear": LinearExperiment,
    "vehicle": VehicleMonteCarlo,
    "wang-ye": WangYeExperiment,
}
_TOP = {
    "experiment": str,
    "runs": int,
    "seed": int,
    "n_jobs": int,
    "scheduler": str,
    "store": str,
    "out": str,
    "chunk_runs": int,
    "base": dict,
    "grid": dict,
}


class SweepConfigError(ParameterRangeError):
    """A sweep configuration is invalid (the message names the key)."""


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep configuration."""

    experiment: Any
    base: Any
    grid: dict[str, list[Any]] | list[dict[str, Any]]  #: a Cartesian grid or explicit points
    runs: int = 20
    seed: int = 0
    n_jobs: int = 1
    scheduler: str | None = None
    store: str | None = None
    out: str = "sweep_out"
    chunk_runs: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _value(key: str, value: Any, default: Any) -> Any:
    """``value`` converted to the type of ``default`` (a float setting takes an integer), or an error."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, tuple) and default and all(isinstance(v, str) for v in default):
        ok = isinstance(value, list) and len(value) > 0 and all(isinstance(v, str) for v in value)
        value = tuple(value) if ok else value
    elif isinstance(default, tuple):
        ok = (
            isinstance(value, list)
            and len(value) == len(default)
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        )
        value = tuple(float(v) for v in value) if ok else value
    elif isinstance(default, str):
        ok = isinstance(value, str)
    else:
        ok = True
    if not ok:
        raise SweepConfigError(f"{key} must be {type(default).__name__} like its default {default!r}, got {value!r}")
    if isinstance(value, tuple) and value and isinstance(value[0], str) and key.endswith("methods"):
        try:
            check_methods(value)
        except ParameterRangeError as err:
            raise SweepConfigError(f"{key}: {err}") from None
    return value


def load_sweep_config(path: str | Path) -> SweepConfig:
    """Read and validate a TOML sweep configuration (module docstring)."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib  # type: ignore[import-not-found]  # declared for Python < 3.11 (pyproject.toml)
    try:
        raw = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise SweepConfigError(f"no sweep configuration at {path}") from None
    except tomllib.TOMLDecodeError as err:
        raise SweepConfigError(f"{path} is not valid TOML: {err}") from None
    for key, value in raw.items():
        if key not in _TOP:
            raise SweepConfigError(f"unknown key {key!r} (known: {', '.join(_TOP)})")
        want = _TOP[key]
        if want is int and (not isinstance(value, int) or isinstance(value, bool)):
            raise SweepConfigError(f"{key} must be an integer, got {value!r}")
        if key == "grid" and isinstance(value, list):
            continue  # [[grid]] blocks, checked below
        if want in (str, dict) and not isinstance(value, want):
            raise SweepConfigError(f"{key} must be a {'table' if want is dict else 'string'}, got {value!r}")
    name = raw.get("experiment", "linear")
    if name not in EXPERIMENTS:
        raise SweepConfigError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {name!r}")
    experiment = EXPERIMENTS[name]()
    defaults = {
        f.name: getattr(experiment.default_config(), f.name) for f in dataclasses.fields(experiment.default_config())
    }
    base_kw = {}
    for key, value in raw.get("base", {}).items():
        if key not in defaults:
            raise SweepConfigError(f"base.{key} is not a setting of the {name} experiment")
        base_kw[key] = _value(f"base.{key}", value, defaults[key])
    if not raw.get("grid"):
        raise SweepConfigError("grid is empty: give at least one setting with a list of values")
    blocks = raw["grid"] if isinstance(raw["grid"], list) else [raw["grid"]]
    parsed = []
    for b, block in enumerate(blocks):
        where = "grid" if len(blocks) == 1 and not isinstance(raw["grid"], list) else f"grid[{b}]"
        if not isinstance(block, dict) or not block:
            raise SweepConfigError(f"{where} must be a non-empty table of settings, got {block!r}")
        g: dict[str, list[Any]] = {}
        for key, values in block.items():
            if key not in defaults:
                raise SweepConfigError(f"{where}.{key} is not a setting of the {name} experiment")
            if not isinstance(values, list) or not values:
                raise SweepConfigError(f"{where}.{key} must be a non-empty list of values, got {values!r}")
            g[key] = [_value(f"{where}.{key}", v, defaults[key]) for v in values]
        parsed.append(g)
    for key in ("runs", "n_jobs", "chunk_runs"):
        if key in raw and raw[key] < 1:
            raise SweepConfigError(f"{key} must be at least 1, got {raw[key]}")
    if raw.get("seed", 0) < 0:
        raise SweepConfigError(f"seed must be non-negative, got {raw['seed']}")
    try:
        base = dataclasses.replace(experiment.default_config(), **base_kw)
    except (TypeError, ValueError) as err:
        raise SweepConfigError(f"base: {err}") from None
    grid: dict[str, list[Any]] | list[dict[str, Any]] = parsed[0]
    if isinstance(raw["grid"], list):  # the union of the blocks, every point with every varied key
        keys = list(dict.fromkeys(k for g in parsed for k in g))
        grid = [{k: p.get(k, getattr(base, k)) for k in keys} for g in parsed for p in grid_points(base, g)]
    return SweepConfig(
        experiment,
        base,
        grid,
        runs=raw.get("runs", 20),
        seed=raw.get("seed", 0),
        n_jobs=raw.get("n_jobs", 1),
        scheduler=raw.get("scheduler"),
        store=raw.get("store"),
        out=raw.get("out", "sweep_out"),
        chunk_runs=raw.get("chunk_runs"),
    )
