"""What the scripts that turn a sweep into a page share: their command line, a TOML sweep run with
its timing, ``mean ± CI`` cells, paired differences, and rewriting a generated page while keeping
its hand-written part.

``papers/drise_ifac/make_sweep.py`` and ``papers/input_vs_outlier/make_map.py`` are built from these.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterRangeError
from .protocol import mean_ci95

__all__ = ["DISCUSSION", "SweepTiming", "fmt_ci", "paired_difference", "script_parser", "timed_sweep", "write_page"]

#: The heading from which a generated page is hand-written (kept by :func:`write_page`).
DISCUSSION = "## Discussion"


def fmt_ci(mean: float, half: float, digits: int = 3) -> str:
    """``"mean ± half"`` with ``digits`` decimals (one decimal from 100 on), ``"mean"`` without a
    finite half-width, ``"-"`` without a finite mean.

    Parameters
    ----------
    mean : float
        The mean.
    half : float
        The half-width of its confidence interval (NaN: not shown).
    digits : int
        Decimals below 100.

    Examples
    --------
    >>> fmt_ci(0.43111, 0.0012), fmt_ci(535.71, 298.5), fmt_ci(float("nan"), 1.0)
    ('0.431 ± 0.001', '535.7 ± 298.5', '-')
    """
    if not math.isfinite(mean):
        return "-"
    if abs(mean) >= 100:
        digits = 1
    return f"{mean:.{digits}f}" if not math.isfinite(half) else f"{mean:.{digits}f} ± {half:.{digits}f}"


def _select(runs: Any, query: Mapping[str, Any], metric: str) -> Any:
    mask = np.ones(len(runs), dtype=bool)
    for key, value in query.items():
        if key not in runs.columns:
            raise ParameterRangeError(
                f"query names column {key!r}, which the table does not have "
                f"(columns: {', '.join(map(str, runs.columns))})"
            )
        col = runs[key]
        if isinstance(value, tuple):  # tuple-valued columns (amplitudes, method lists) compare whole
            mask &= np.array([x == value for x in col], dtype=bool)
        else:
            mask &= (col == value).to_numpy(dtype=bool)
    return runs[mask & ~runs["failed"].to_numpy(dtype=bool)].set_index("run")[metric]


def paired_difference(
    runs: Any, a: Mapping[str, Any], b: Mapping[str, Any], metric: str = "rmse_x", factor: float = 1.0
) -> tuple[float, float, int]:
    """Mean, 95 % CI half-width and count of ``metric(a) - factor * metric(b)`` over the runs where
    both succeeded, paired by run index (run ``r`` has the same noise in both).

    Parameters
    ----------
    runs : pandas.DataFrame
        A per-run table with ``run``, ``failed`` and the columns the queries name.
    a, b : mapping
        Column -> value selecting each side (e.g. ``{"method": "DRISE", "outlier_prob": 0.05}``);
        tuple values match tuple-valued columns whole.
    metric : str
        The metric column.
    factor : float
        Scales side ``b`` (``1.05``: is ``a`` within 5 % of ``b``?).
    """
    x, y = _select(runs, a, metric), _select(runs, b, metric)
    common = x.index.intersection(y.index)
    return mean_ci95((x[common] - factor * y[common]).to_numpy(dtype=float))


def script_parser(description: str, config: str | Path) -> argparse.ArgumentParser:
    """The command line of a sweep script: ``--store``, ``--config`` and ``--timing``.

    Parameters
    ----------
    description : str
        The script's one-line description.
    config : str or Path
        Its default TOML configuration.
    """
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--store", default=None, help="a store directory (resumable; a re-run only reformats)")
    ap.add_argument("--config", default=str(config))
    ap.add_argument(
        "--timing",
        default=None,
        help="the sentence on the computing run's time, when this invocation only reads a store",
    )
    return ap


@dataclass(frozen=True)
class SweepTiming:
    """Wall and CPU time of a sweep and the load average before and after it.

    Attributes
    ----------
    wall, cpu : float
        Seconds. CPU counts this process and the local worker processes it has waited for
        (``resource.RUSAGE_CHILDREN``, where the platform has it); a Dask cluster's workers are
        not counted.
    load_before, load_after : float
        One-minute load averages.
    """

    wall: float
    cpu: float
    load_before: float
    load_after: float

    def sentence(self, where: str = "in one process") -> str:
        """``"<wall> s wall, <cpu> s CPU <where> (Python x.y.z, load average a before, b after)."``

        Parameters
        ----------
        where : str
            How it ran (e.g. ``"on 2 worker processes"``).
        """
        return (
            f"{self.wall:.0f} s wall, {self.cpu:.0f} s CPU {where} (Python {platform.python_version()}, "
            f"load average {self.load_before:.1f} before, {self.load_after:.1f} after)."
        )


def timed_sweep(
    config: Any,
    *,
    store: str | None = None,
    progress: bool = True,
    n_jobs: int | None = None,
    chunk_runs: int | None = None,
    runs: int | None = None,
) -> tuple[Any, SweepTiming]:
    """Run a loaded sweep configuration (:func:`~drise_opt.experiments.config.load_sweep_config`)
    through :func:`~drise_opt.experiments.sweep` and time it.

    Parameters
    ----------
    config : SweepConfig
        The configuration.
    store : str, optional
        A resumable store directory.
    progress : bool
        Show a progress bar.
    n_jobs, chunk_runs, runs : int, optional
        Override the configuration's values.
    """
    from .sweep import sweep

    load0, t0, c0 = os.getloadavg()[0], time.perf_counter(), _cpu_seconds()
    res = sweep(
        config.experiment,
        config.grid,
        runs=config.runs if runs is None else runs,
        seed=config.seed,
        base=config.base,
        n_jobs=config.n_jobs if n_jobs is None else n_jobs,
        chunk_runs=config.chunk_runs if chunk_runs is None else chunk_runs,
        store=store,
        progress=progress,
    )
    return res, SweepTiming(time.perf_counter() - t0, _cpu_seconds() - c0, load0, os.getloadavg()[0])


def _cpu_seconds() -> float:
    """CPU seconds of this process plus those of its exited, waited-for children (worker processes)."""
    try:
        import resource
    except ImportError:  # not on this platform: this process only
        return time.process_time()
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


def write_page(
    path: str | Path, lines: Sequence[str], *, heading: str = DISCUSSION, placeholder: str | None = None
) -> str:
    """Write the generated ``lines`` to ``path``, then the page's hand-written part (from ``heading``
    on, as it stands in the existing file, trailing blank lines trimmed); returns the text written.

    Parameters
    ----------
    path : str or Path
        The page.
    lines : sequence of str
        The generated part, one line each (joined by newlines).
    heading : str
        Where the hand-written part starts.
    placeholder : str, optional
        The hand-written part when the page has none yet (none by default).
    """
    path = Path(path)
    old = path.read_text() if path.exists() else ""
    tail = old[old.index(heading) :] if heading in old else (placeholder or "")
    text = "\n".join([*lines, tail.rstrip(), ""]) if tail else "\n".join(lines)
    path.write_text(text)
    return text
