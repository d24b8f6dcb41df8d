"""The experiment protocol: a frozen config, per-run results seeded by (seed, run) alone, a summary.

An *experiment* is any object with

* ``name`` -- a short identifier (used in stores and the CLI);
* ``default_config()`` -- a frozen dataclass of every setting (the sweep varies its fields);
* ``run(config, runs, seed) -> pandas.DataFrame`` -- one row per run x method with the columns of
  :data:`RUN_COLUMNS` (plus any metrics of its own), where run ``r``'s randomness is drawn from
  :func:`run_rng` ``(seed, r)`` only, so that a run gives the same numbers alone, in any batch, on
  any worker.

:func:`drise_opt.experiments.run` wraps that table in an :class:`ExperimentRun`, whose
:meth:`~ExperimentRun.summary` gives one :class:`SummaryRow` per method (:func:`summarize`).

Every point of a sweep uses the same noise for run ``r`` (common random numbers): differences
between settings are then paired, which is what a comparison of settings wants.

This module also holds the one RMSE of every experiment (:func:`rmse`) and the one confidence
interval (:func:`mean_ci95`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields, is_dataclass
from typing import Any, Protocol, cast, runtime_checkable

import numpy as np
import numpy.typing as npt

from ..errors import ParameterRangeError

__all__ = [
    "Experiment",
    "ExperimentRun",
    "RUN_COLUMNS",
    "SummaryRow",
    "config_fields",
    "episode_seed",
    "mean_ci95",
    "rmse",
    "run_ids",
    "run_rng",
    "run_seed",
    "summarize",
]

#: Columns every per-run table has (metrics may add more, e.g. per-component RMSEs).
RUN_COLUMNS = ("run", "method", "rmse_x", "rmse_d", "failed", "reason")


@runtime_checkable
class Experiment(Protocol):
    """What :func:`drise_opt.experiments.sweep` needs of an experiment (module docstring)."""

    @property
    def name(self) -> str:  # read-only, so that frozen dataclasses satisfy the protocol
        """The experiment's name in sweep tables and configs."""

    def default_config(self) -> Any:
        """The frozen dataclass of default settings."""

    def run(self, config: Any, runs: Iterable[int], seed: int) -> Any:
        """Per-run results (a ``pandas.DataFrame`` with :data:`RUN_COLUMNS`).

        Parameters
        ----------
        config : dataclass
            The settings.
        runs : iterable of int
            The run indices ``r`` (run ``r`` draws from ``run_rng(seed, r)``).
        seed : int
            Master seed.
        """


def run_seed(seed: int, run: int) -> np.random.SeedSequence:
    """The seed of run ``run`` under master seed ``seed``: depends on the two numbers only.

    It is child ``run`` of ``SeedSequence(seed)`` (``SeedSequence(seed).spawn(n)[run]`` for any
    ``n > run``).

    Parameters
    ----------
    seed : int
        Master seed (>= 0).
    run : int
        Run index (>= 0).
    """
    return np.random.SeedSequence(int(seed), spawn_key=(int(run),))


def run_rng(seed: int, run: int) -> np.random.Generator:
    """A generator for run ``run`` (see :func:`run_seed`).

    Parameters
    ----------
    seed, run : int
        As for :func:`run_seed`.
    """
    return np.random.default_rng(run_seed(seed, run))


def episode_seed(seed: int, run: int) -> int:
    """The integer seed ``seed + run`` of episode ``run``: the convention of the Wang & Ye table.

    ``papers/wang_ye_2022/table.md`` was published with episode ``i`` drawn from
    ``default_rng(seed + i)``; that experiment keeps it so that its numbers stay the same. It is a
    function of ``(seed, run)`` alone too, but two master seeds share episodes (``(0, 1)`` and
    ``(1, 0)``), which :func:`run_seed` avoids; new experiments use :func:`run_rng`.

    Parameters
    ----------
    seed, run : int
        Master seed and episode index (>= 0).
    """
    return int(seed) + int(run)


def run_ids(runs: int | Iterable[int]) -> np.ndarray:
    """Run indices from ``R`` (runs ``0 .. R-1``) or an iterable of distinct non-negative indices.

    Parameters
    ----------
    runs : int or iterable of int
        The number of runs or the run indices themselves (e.g. ``range(500, 1000)``).
    """
    if isinstance(runs, (int, np.integer)) and not isinstance(runs, bool):
        if runs < 1:
            raise ParameterRangeError(f"runs must be a positive integer or a sequence of run indices, got {runs!r}")
        return np.arange(int(runs))
    try:
        # a bool is an int, not an iterable: iterating it raises TypeError, reported below
        ids: npt.NDArray[np.int_] = np.array([int(r) for r in cast(Iterable[int], runs)], dtype=np.int_)
    except (TypeError, ValueError):
        raise ParameterRangeError(
            f"runs must be a positive integer or a sequence of run indices, got {runs!r}"
        ) from None
    if ids.size == 0 or np.any(ids < 0) or np.unique(ids).size != ids.size:
        raise ParameterRangeError(f"runs must be distinct non-negative run indices, got {runs!r}")
    return ids


def rmse(err: np.ndarray) -> np.ndarray:
    """``sqrt(mean_k |e_k|^2)`` over the steps (axis -2) of errors ``(..., N, d)``.

    The RMSE of every experiment (the paper's and Wang & Ye's definition: one number per run that
    mixes the components). NaN entries give NaN.

    Parameters
    ----------
    err : ndarray, shape (..., N, d)
        Errors ``x_k - x_hat_k`` (angles already wrapped by the caller).

    Examples
    --------
    >>> float(rmse(np.array([[3.0, 4.0], [0.0, 0.0]])))
    3.5355339059327378
    """
    err = np.asarray(err, dtype=float)
    return np.sqrt(np.mean(np.sum(err * err, axis=-1), axis=-1))


def mean_ci95(a: Any) -> tuple[float, float, int]:
    """Mean, half-width of its 95 % Student-t confidence interval, and the count of finite values.

    The interval is ``mean +- t_{0.975, n-1} s / sqrt(n)`` (``s`` the sample standard deviation);
    the half-width is NaN for fewer than two values, the mean NaN for none.

    Parameters
    ----------
    a : array_like
        Values; non-finite ones are ignored.
    """
    from scipy.stats import t

    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    n = int(a.size)
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(a[0]), math.nan, 1
    return float(np.mean(a)), float(t.ppf(0.975, n - 1) * np.std(a, ddof=1) / math.sqrt(n)), n


def config_fields(config: Any) -> dict[str, Any]:
    """The fields of a dataclass config (what a sweep may vary).

    Parameters
    ----------
    config : dataclass instance
        An experiment's config.
    """
    if not is_dataclass(config):
        raise TypeError(f"an experiment config must be a dataclass, got {type(config).__name__}")
    return {f.name: getattr(config, f.name) for f in fields(config)}


@dataclass(frozen=True)
class SummaryRow:
    """One method's summary over the runs (:func:`summarize`): the typed row of every experiment.

    ``*_mean``, ``*_std`` (sample standard deviation, NaN below two runs) and ``*_ci95`` (half-width
    of the 95 % Student-t interval of the mean, :func:`mean_ci95`) are over the runs that did not
    fail and have a finite value; ``rmse_d_*`` are NaN for methods without an input estimate.
    ``means`` holds the mean of every further numeric metric of the per-run table, by column.

    Attributes
    ----------
    method : str
        The estimator's name.
    runs_ok, runs_failed : int
        Runs that succeeded and that failed.
    rmse_x_mean, rmse_x_std, rmse_x_ci95 : float
        Mean, sample standard deviation and 95 % CI half-width of the state RMSE.
    rmse_d_mean, rmse_d_std, rmse_d_ci95 : float
        The same for the input RMSE (NaN without an input estimate).
    means : tuple of (str, float)
        Means of the further metric columns.
    """

    method: str
    runs_ok: int
    runs_failed: int
    rmse_x_mean: float
    rmse_x_std: float
    rmse_x_ci95: float
    rmse_d_mean: float
    rmse_d_std: float
    rmse_d_ci95: float
    means: tuple[tuple[str, float], ...] = ()

    def mean(self, metric: str) -> float:
        """The mean of ``metric`` (``"rmse_x"``, ``"rmse_d"`` or a column of ``means``).

        Parameters
        ----------
        metric : str
            The metric's column name in the per-run table.
        """
        if metric in ("rmse_x", "rmse_d"):
            return getattr(self, f"{metric}_mean")
        extra = dict(self.means)
        if metric not in extra:
            raise ParameterRangeError(f"metric must be rmse_x, rmse_d or one of {sorted(extra)}, got {metric!r}")
        return extra[metric]

    def as_dict(self) -> dict[str, Any]:
        """A flat dict (``means`` as ``<metric>_mean`` entries), e.g. for a DataFrame row."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "means"}
        out.update({f"{k}_mean": v for k, v in self.means})
        return out


def _stats(values: np.ndarray) -> tuple[float, float, float]:
    mean, half, n = mean_ci95(values)
    v = values[np.isfinite(values)]
    return mean, float(np.std(v, ddof=1)) if n > 1 else math.nan, half


#: Columns of a per-run table that are not metrics.
_NOT_METRICS = {"run", "method", "failed", "reason", "failed_step", "point"}


def summarize(runs: Any, methods: Sequence[str] | None = None, extra: Sequence[str] | None = None) -> list[SummaryRow]:
    """One :class:`SummaryRow` per method of a per-run table (module docstring).

    Parameters
    ----------
    runs : pandas.DataFrame
        One row per run x method with :data:`RUN_COLUMNS`.
    methods : sequence of str, optional
        The methods, in order (default: in order of appearance).
    extra : sequence of str, optional
        Further metric columns whose means go into ``means`` (default: every other numeric column).
    """
    methods = list(dict.fromkeys(runs["method"])) if methods is None else list(methods)
    if extra is None:
        extra = [
            c
            for c in runs.columns
            if c not in _NOT_METRICS and c not in ("rmse_x", "rmse_d") and runs[c].dtype.kind in "fi"
        ]
    out = []
    for m in methods:
        g = runs[runs["method"] == m]
        failed = g["failed"].to_numpy(dtype=bool)
        ok = g[~failed]
        x = _stats(ok["rmse_x"].to_numpy(dtype=float))
        d = _stats(ok["rmse_d"].to_numpy(dtype=float))
        means = []
        for c in extra:
            v = ok[c].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            means.append((c, float(np.mean(v)) if v.size else math.nan))
        out.append(SummaryRow(m, int((~failed).sum()), int(failed.sum()), *x, *d, tuple(means)))
    return out


@dataclass(frozen=True)
class ExperimentRun:
    """What :func:`drise_opt.experiments.run` returns.

    Attributes
    ----------
    experiment : str
        The experiment's name.
    config : dataclass
        Its frozen config.
    seed : int
        The master seed.
    runs : pandas.DataFrame
        One row per run x method (:data:`RUN_COLUMNS` and the experiment's further metrics), in
        the experiment's order (:meth:`metric` sorts by run).
    extras : object
        Experiment-specific artefacts (the vehicle experiment: its batched loop's arrays and
        example closed loops), or None.
    """

    experiment: str
    config: Any
    seed: int
    runs: Any
    extras: Any = None

    @property
    def methods(self) -> tuple[str, ...]:
        """The methods, in the table's order."""
        return tuple(dict.fromkeys(self.runs["method"]))

    @property
    def run_indices(self) -> np.ndarray:
        """The run indices, ascending."""
        return np.unique(self.runs["run"].to_numpy(dtype=int))

    def metric(self, method: str, name: str = "rmse_x") -> np.ndarray:
        """Per-run values of ``name`` for ``method`` in run order (NaN where the run failed).

        Parameters
        ----------
        method : str
            A method of the table.
        name : str
            A metric column.
        """
        if method not in self.methods:
            raise ParameterRangeError(f"method must be one of {self.methods}, got {method!r}")
        g = self.runs[self.runs["method"] == method].sort_values("run", kind="stable")
        return g[name].to_numpy(dtype=float)

    def failures(self) -> dict[str, list[str]]:
        """Per method, ``"run r: reason"`` for each failed run."""
        out: dict[str, list[str]] = {m: [] for m in self.methods}
        for _, r in self.runs[self.runs["failed"].astype(bool)].iterrows():
            out[r["method"]].append(f"run {int(r['run'])}: {r['reason']}")
        return out

    def summary(self) -> list[SummaryRow]:
        """One :class:`SummaryRow` per method (:func:`summarize`)."""
        return summarize(self.runs, self.methods)

    def summary_frame(self) -> Any:
        """:meth:`summary` as a ``pandas.DataFrame``."""
        import pandas as pd

        return pd.DataFrame([r.as_dict() for r in self.summary()])

    def format(self) -> str:
        """A plain-text table: mean ± 95 % CI half-width of RMSE(x) and RMSE(d), and failures."""
        return format_summary(self.summary())


def _ci(mean: float, half: float, digits: int = 4) -> str:
    if not math.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f}" if not math.isfinite(half) else f"{mean:.{digits}f} ± {half:.{digits}f}"


def format_summary(rows: Sequence[SummaryRow]) -> str:
    """Plain-text table of summary rows: method, RMSE(x) and RMSE(d) as mean ± 95 % CI, failed runs.

    Parameters
    ----------
    rows : sequence of SummaryRow
        The rows, in the order to print.
    """
    lines = [f"{'method':<22}{'RMSE(x)':>22}{'RMSE(d)':>22}{'failed':>8}", "-" * 74]
    for r in rows:
        lines.append(
            f"{r.method:<22}{_ci(r.rmse_x_mean, r.rmse_x_ci95):>22}{_ci(r.rmse_d_mean, r.rmse_d_ci95):>22}"
            f"{r.runs_failed:>8}"
        )
    return "\n".join(lines)
