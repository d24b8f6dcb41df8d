"""Sweeps: a grid of settings x Monte Carlo runs, on one process, a local pool or a Dask cluster.

:func:`sweep` splits the work into chunks (one grid point, a range of runs), runs them serially,
on ``n_jobs`` local processes or on a Dask cluster (``scheduler="tcp://host:port"`` or a
``dask.distributed.Client``; ``pip install drise-opt[dask]``), and returns a :class:`SweepResult`:
a tidy table with one row per point x method x run and numeric parameter columns, and per-point
summaries with 95 % confidence intervals. Because run ``r`` draws its randomness from
``(seed, r)`` only (:func:`~drise_opt.experiments.protocol.run_rng`), the table is the same,
bit for bit, whatever the backend and the chunking.

Failures inside a run (an indefinite ``S_k``, a spin-out, a solver failure) are rows with
``failed = True`` and their reason; an unexpected error of a whole chunk becomes one failed row
per run of it. Nothing aborts the sweep but an interruption; with ``store=PATH`` every finished
chunk is written at once (:mod:`drise_opt.experiments.store`) and a re-run skips it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..errors import ParameterRangeError
from .protocol import Experiment, config_fields, summarize
from .store import SweepStore

__all__ = ["sweep", "SweepResult", "grid_points", "summarize_runs"]


def grid_points(base: Any, grid: Mapping[str, Sequence[Any]] | Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The points of ``grid``: the Cartesian product of a mapping ``field -> values``, or an explicit
    list of ``{field: value}``. Field names and values are checked against ``base`` (a dataclass
    config): an unknown field, an empty list or a value the config refuses raises
    :class:`ParameterRangeError` naming it.

    Parameters
    ----------
    base : dataclass
        The experiment's config.
    grid : mapping or sequence of mappings
        ``field -> values`` or a list of points.
    """
    known = config_fields(base)
    if isinstance(grid, Mapping):
        if not grid:
            raise ParameterRangeError("grid must name at least one field")
        for name, values in grid.items():
            if name not in known:
                raise ParameterRangeError(
                    f"grid field {name!r} is not a setting of {type(base).__name__} (settings: {', '.join(known)})"
                )
            if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or len(values) == 0:
                raise ParameterRangeError(f"grid field {name!r} needs a non-empty list of values, got {values!r}")
        names = list(grid)
        points = [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(grid[n] for n in names))]
    else:
        points = [dict(p) for p in grid]
        if not points:
            raise ParameterRangeError("grid must hold at least one point")
        for p in points:
            for name in p:
                if name not in known:
                    raise ParameterRangeError(f"grid field {name!r} is not a setting of {type(base).__name__}")
    for p in points:
        try:
            replace(base, **p)
        except (TypeError, ValueError) as err:
            raise ParameterRangeError(f"grid point {p} is not a valid {type(base).__name__}: {err}") from None
    return points


@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` returns.

    Attributes
    ----------
    runs : pandas.DataFrame
        One row per point x method x run: ``point``, the swept parameters (numeric where the
        values are), ``run``, ``method``, the metrics, ``failed``, ``reason``.
    parameters : tuple of str
        The swept fields.
    """

    runs: Any
    parameters: tuple[str, ...]

    def summary(self, metrics: Sequence[str] = ("rmse_x", "rmse_d")) -> Any:
        """Per point x method: mean, standard deviation and 95 % CI half-width of RMSE(x) and
        RMSE(d) over the runs that did not fail, the numbers of runs that succeeded and failed
        (:func:`summarize_runs`), and the means of further ``metrics``.

        Parameters
        ----------
        metrics : sequence of str
            Metric columns of :attr:`runs`.
        """
        return summarize_runs(self.runs, list(self.parameters), metrics)

    def to_xarray(self, metric: str = "rmse_x") -> Any:
        """``metric`` as an ``xarray.DataArray`` over (swept parameters..., method, run) (needs xarray).

        Parameters
        ----------
        metric : str
            A metric column of :attr:`runs`.
        """
        try:
            import xarray  # noqa: F401
        except ImportError as err:  # pragma: no cover - optional extra
            raise ImportError("to_xarray needs xarray: pip install drise-opt[dask]") from err
        idx = [*self.parameters, "method", "run"]
        return self.runs.set_index(idx)[metric].to_xarray()


def summarize_runs(runs: Any, parameters: list[str], metrics: Sequence[str] = ("rmse_x", "rmse_d")) -> Any:
    """Per point x method: the :class:`~drise_opt.experiments.protocol.SummaryRow` fields
    (:func:`~drise_opt.experiments.protocol.summarize`: mean, std, 95 % CI half-width of RMSE(x)
    and RMSE(d), runs that succeeded and failed) and the means of further ``metrics``.

    Parameters
    ----------
    runs : pandas.DataFrame
        A sweep's per-run table (:attr:`SweepResult.runs`).
    parameters : list of str
        The swept columns.
    metrics : sequence of str
        Metric columns; those other than ``rmse_x`` and ``rmse_d`` enter as ``<metric>_mean``.
    """
    import pandas as pd

    extra = [m for m in metrics if m not in ("rmse_x", "rmse_d")]
    rows = []
    for key, g in runs.groupby(["point", *parameters], sort=False, dropna=False):
        head = dict(zip(["point", *parameters], key if isinstance(key, tuple) else (key,), strict=True))
        for row in summarize(g, extra=extra):
            rows.append({**head, **row.as_dict()})
    return pd.DataFrame(rows)


def _run_chunk(experiment: Experiment, config: Any, start: int, stop: int, seed: int) -> Any:
    """One chunk: the experiment's rows for runs ``start .. stop - 1``; an unexpected error is one
    failed row per run (the sweep goes on)."""
    import pandas as pd

    try:
        return experiment.run(config, range(start, stop), seed)
    except Exception as err:  # recorded, by design: a failing point must not stop a sweep
        reason = f"{type(err).__name__}: {err}"
        return pd.DataFrame(
            [
                dict(run=r, method="", rmse_x=np.nan, rmse_d=np.nan, failed=True, reason=reason)
                for r in range(start, stop)
            ]
        )


def sweep(
    experiment: Experiment,
    grid: Mapping[str, Sequence[Any]] | Sequence[Mapping[str, Any]],
    *,
    runs: int,
    seed: int = 0,
    base: Any = None,
    n_jobs: int = 1,
    scheduler: Any = None,
    store: str | None = None,
    chunk_runs: int | None = None,
    progress: bool = False,
) -> SweepResult:
    """Run ``experiment`` at every point of ``grid`` for runs ``0 .. runs - 1``.

    Parameters
    ----------
    experiment : Experiment
        E.g. :class:`~drise_opt.experiments.LinearExperiment` or
        :class:`~drise_opt.experiments.VehicleMonteCarlo`.
    grid : mapping or sequence of mappings
        ``{field: [values]}`` (Cartesian product) or ``[{field: value}, ...]`` (explicit points) over
        any field of the experiment's config.
    runs : int
        Monte Carlo runs per point.
    seed : int
        Master seed; run ``r`` uses ``(seed, r)`` at every point (common random numbers).
    base : dataclass, optional
        The config the grid modifies (default ``experiment.default_config()``).
    n_jobs : int
        Local worker processes (1: this process).
    scheduler : str or dask.distributed.Client, optional
        A Dask scheduler address (``"tcp://host:port"``) or client: the chunks run on that cluster.
    store : str, optional
        A directory where every finished chunk is written at once; a re-run with the same
        experiment, base, grid and seed skips them; a store of another sweep is refused.
    chunk_runs : int, optional
        Runs per chunk (default: all runs of a point, split over the workers).
    progress : bool
        A progress bar over points x runs.
    """
    import pandas as pd

    if not isinstance(experiment, Experiment):
        raise TypeError(
            f"experiment must implement the Experiment protocol (name, default_config, run), "
            f"got {type(experiment).__name__}"
        )
    base = experiment.default_config() if base is None else base
    points = grid_points(base, grid)
    checked = (("runs", runs), ("n_jobs", n_jobs)) + ((("chunk_runs", chunk_runs),) if chunk_runs is not None else ())
    for name, v in checked:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ParameterRangeError(f"{name} must be a positive integer, got {v!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterRangeError(f"seed must be a non-negative integer, got {seed!r}")
    workers = int(n_jobs) if scheduler is None else 2
    size = int(chunk_runs) if chunk_runs is not None else max(1, math.ceil(runs / max(1, workers)))
    chunks = [(i, a, min(a + size, runs)) for i in range(len(points)) for a in range(0, runs, size)]
    st = SweepStore(store, experiment.name, base, points, int(seed)) if store is not None else None
    done = {c: st.load(*c) for c in chunks if st is not None and st.has(*c)}
    todo = [c for c in chunks if c not in done]
    bar = _progress(progress, len(points) * runs, sum(b - a for (_, a, b) in done))
    configs = [replace(base, **p) for p in points]

    def finished(chunk: tuple[int, int, int], table: Any) -> None:
        if st is not None:
            st.save(*chunk, table)
        done[chunk] = table
        bar(chunk[2] - chunk[1])

    if scheduler is not None:
        _run_dask(scheduler, experiment, configs, todo, int(seed), finished)
    elif n_jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(max_workers=int(n_jobs)) as pool:
            futs = {pool.submit(_run_chunk, experiment, configs[i], a, b, int(seed)): (i, a, b) for (i, a, b) in todo}
            for fut in _as_completed(futs):
                finished(futs[fut], fut.result())
    else:
        for i, a, b in todo:
            finished((i, a, b), _run_chunk(experiment, configs[i], a, b, int(seed)))
    bar(0, close=True)
    parts = []
    for i, a, b in chunks:
        t = done[(i, a, b)].copy()
        t.insert(0, "point", i)
        for k, (name, value) in enumerate(points[i].items()):
            t.insert(1 + k, name, [value] * len(t))
        parts.append(t)
    table = pd.concat(parts, ignore_index=True)
    table = table.sort_values(["point", "method", "run"], kind="stable").reset_index(drop=True)
    params = tuple(points[0]) if points else ()
    for name in params:
        table[name] = _numeric(table[name])
    return SweepResult(table, params)


def _numeric(col: Any) -> Any:
    """A parameter column as numbers where every value is a number (tuples stay as they are)."""
    import pandas as pd

    try:
        return pd.to_numeric(col)
    except (TypeError, ValueError):
        return col


def _as_completed(futs: Mapping[Any, Any]):
    from concurrent.futures import as_completed

    return as_completed(futs)


def _run_dask(
    scheduler: Any,
    experiment: Experiment,
    configs: list[Any],
    todo: list[tuple[int, int, int]],
    seed: int,
    finished: Callable[[tuple[int, int, int], Any], None],
) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError as err:  # pragma: no cover - optional extra
        raise ImportError("scheduler= needs dask.distributed: pip install drise-opt[dask]") from err
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futs = {
            client.submit(_run_chunk, experiment, configs[i], a, b, seed, pure=False): (i, a, b) for (i, a, b) in todo
        }
        for fut in as_completed(list(futs)):
            finished(futs[fut], fut.result())
    finally:
        if client is not scheduler:
            client.close()


def _progress(show: bool, total: int, initial: int) -> Callable[..., None]:
    if not show:
        return lambda n, close=False: None
    from tqdm.auto import tqdm

    bar = tqdm(total=total, initial=initial, desc="sweep (points x runs)", unit="run")

    def update(n: int, close: bool = False) -> None:
        if n:
            bar.update(n)
        if close:
            bar.close()

    return update
