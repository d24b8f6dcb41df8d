"""A regime map: in each cell of a sweep, which estimator wins and by how much, with 95 % intervals.

A *cell* is one setting of the swept parameters (for the input-versus-outlier map: input amplitude,
outlier probability and size). In each cell and for one metric (``rmse_x`` or ``rmse_d``),
:func:`regime_cells` gives every method's mean and 95 % Student-t half-width over its runs that did
not fail, its failed and *exploded* runs, the cell's best method and each method's ratio to it:

* the **best** is the candidate with the lowest mean; candidates are the methods with a finite mean,
  no failed and no exploded run, and not excluded (the ``measurement only`` baseline by default);
* the **ratio** ``mean(m) / mean(best)`` and its 95 % half-width are over the runs both completed,
  paired by run index (run ``r`` has the same noise for every method of a cell). With paired values
  ``a_r, b_r`` and ``q = mean(a) / mean(b)``, the half-width is the delta method's
  ``t_{0.975, n-1} sd(a_r - q b_r) / (sqrt(n) mean(b))``;
* **within 5 %** is the paired test of the regime-map issue: the upper 95 % bound of
  ``mean(a_r - 1.05 b_r)`` is below 0 (or the method is the best);
* a run **exploded** when it did not fail but its metric exceeds ``explode`` (default 10) times the
  median of the cell's best method among the methods with no failed run (the best before exploded
  runs are judged, so a method that explodes in every run cannot set the scale). Exploded runs stay
  in the means: they are results, and the count says how many there are. Excluded methods (the
  measurement-only baseline) are not judged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ParameterRangeError
from .protocol import mean_ci95

__all__ = ["CELL_KEYS", "EXPLODE_FACTOR", "cell_labels", "ratio_ci95", "regime_cells", "winners"]

#: The cell keys of the input-versus-outlier map.
CELL_KEYS = ("d_amplitude", "outlier_prob", "outlier_size")
#: A run whose metric exceeds this many times the cell best's median has exploded.
EXPLODE_FACTOR = 10.0


def ratio_ci95(a: Any, b: Any) -> tuple[float, float, int]:
    """``mean(a) / mean(b)`` of paired values, its 95 % half-width (delta method, module docstring)
    and the number of pairs where both are finite.

    Parameters
    ----------
    a, b : array_like, shape (n,)
        Paired values (``a[r]`` and ``b[r]`` from the same run).

    Examples
    --------
    >>> q, h, n = ratio_ci95([2.0, 4.0, 6.0], [1.0, 2.0, 3.0])
    >>> float(q), float(h), n
    (2.0, 0.0, 3)
    """
    from scipy.stats import t

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ParameterRangeError(
            f"a and b must be paired 1-D arrays of one length, got shapes {a.shape} and {b.shape}"
        )
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    n = int(a.size)
    if n == 0 or np.mean(b) == 0:
        return math.nan, math.nan, n
    q = float(np.mean(a) / np.mean(b))
    if n < 2:
        return q, math.nan, n
    half = float(t.ppf(0.975, n - 1) * np.std(a - q * b, ddof=1) / (math.sqrt(n) * abs(np.mean(b))))
    return q, half, n


def cell_labels(frame: Any, keys: Sequence[str] = CELL_KEYS) -> list[str]:
    """One string per row naming its cell (tuple-valued and missing keys included), e.g. to group by.

    Parameters
    ----------
    frame : pandas.DataFrame
        A table with the ``keys`` columns.
    keys : sequence of str
        The columns that make a cell.
    """
    return ["|".join(map(str, row)) for row in zip(*(frame[k] for k in keys), strict=True)]


def _cell_frames(runs: Any, keys: Sequence[str]) -> list[tuple[dict[str, Any], Any]]:
    missing = [k for k in (*keys, "run", "method", "failed") if k not in runs.columns]
    if missing:
        raise ParameterRangeError(
            f"runs must have the columns {missing} (columns: {', '.join(map(str, runs.columns))})"
        )
    out = []
    # tuple-valued keys (amplitudes) group as strings and are recovered from the first row
    labels = cell_labels(runs, keys)
    for _, g in runs.groupby(labels, sort=False):
        first = g.iloc[0]
        out.append(({k: first[k] for k in keys}, g))
    return out


def regime_cells(
    runs: Any,
    keys: Sequence[str] = CELL_KEYS,
    metric: str = "rmse_x",
    exclude: Sequence[str] = ("measurement only",),
    explode: float = EXPLODE_FACTOR,
) -> Any:
    """One row per cell x method (module docstring): ``mean``, ``ci95``, ``runs_ok``,
    ``runs_failed``, ``runs_exploded``, ``best`` (the cell's best method), ``is_best``, ``ratio``,
    ``ratio_ci95``, ``pairs`` and ``within5``; methods with no finite value of ``metric`` in a cell
    (e.g. no input estimate) are left out of it.

    Parameters
    ----------
    runs : pandas.DataFrame
        A sweep's per-run table (:attr:`~drise_opt.experiments.SweepResult.runs`).
    keys : sequence of str
        The columns that make a cell.
    metric : str
        The metric column (``"rmse_x"`` or ``"rmse_d"``).
    exclude : sequence of str
        Methods that are shown but never a cell's best.
    explode : float
        The factor over the best method's median above which a run counts as exploded (> 1).
    """
    import pandas as pd

    if metric not in runs.columns:
        raise ParameterRangeError(f"metric must be a column of runs, got {metric!r}")
    if not explode > 1:
        raise ParameterRangeError(f"explode must be a factor > 1, got {explode!r}")
    rows: list[dict[str, Any]] = []
    for head, g in _cell_frames(runs, keys):
        ok = g[~g["failed"].to_numpy(dtype=bool)]
        per: dict[str, Any] = {}
        for m in dict.fromkeys(g["method"]):
            v = ok[ok["method"] == m].set_index("run")[metric].astype(float)
            v = v[np.isfinite(v.to_numpy())]
            if v.empty and not g[(g["method"] == m)]["failed"].any():
                continue  # no value of this metric (e.g. no input estimate)
            mean, half, n = mean_ci95(v.to_numpy())
            per[m] = dict(
                values=v, mean=mean, ci95=half, runs_ok=n, runs_failed=int(g[g["method"] == m]["failed"].sum())
            )
        clean = {
            m: p for m, p in per.items() if m not in exclude and p["runs_failed"] == 0 and math.isfinite(p["mean"])
        }
        scale = min(clean.values(), key=lambda p: p["mean"]) if clean else None
        limit = explode * float(np.median(scale["values"].to_numpy())) if scale is not None else math.inf
        for m, p in per.items():  # an excluded baseline (measurement only) has no recursion to explode
            p["runs_exploded"] = 0 if m in exclude else int((p["values"].to_numpy() > limit).sum())
        cands = {m: p for m, p in clean.items() if p["runs_exploded"] == 0}
        best = min(cands, key=lambda m: cands[m]["mean"]) if cands else ""
        for m, p in per.items():
            row = {
                **head,
                "method": m,
                "metric": metric,
                "mean": p["mean"],
                "ci95": p["ci95"],
                "runs_ok": p["runs_ok"],
                "runs_failed": p["runs_failed"],
                "runs_exploded": p["runs_exploded"],
                "best": best,
                "is_best": m == best,
            }
            if best:
                b = per[best]["values"]
                common = p["values"].index.intersection(b.index)
                a_c, b_c = p["values"][common].to_numpy(), b[common].to_numpy()
                q, h, n = ratio_ci95(a_c, b_c)
                d5, h5, _ = mean_ci95(a_c - 1.05 * b_c)
                row.update(ratio=q, ratio_ci95=h, pairs=n, within5=bool(m == best or (d5 + h5 < 0)))
            else:
                row.update(ratio=math.nan, ratio_ci95=math.nan, pairs=0, within5=False)
            rows.append(row)
    return pd.DataFrame(rows)


def winners(cells: Any, keys: Sequence[str] = CELL_KEYS, exclude: Sequence[str] = ("measurement only",)) -> Any:
    """Per cell of :func:`regime_cells`: the best method, its mean and CI, and the runner-up with
    its ratio to the best (``runner_up``, ``runner_up_ratio``, ``runner_up_ratio_ci95``).

    Parameters
    ----------
    cells : pandas.DataFrame
        The output of :func:`regime_cells` (one metric).
    keys : sequence of str
        Its cell columns.
    exclude : sequence of str
        Methods that are never the runner-up (as in :func:`regime_cells`).
    """
    import pandas as pd

    rows = []
    for head, g in _cell_frames(cells.assign(run=0, failed=False), keys):
        best = g[g["is_best"]]
        others = g[
            ~g["is_best"]
            & (g["runs_failed"] == 0)
            & (g["runs_exploded"] == 0)
            & ~g["method"].isin(exclude)
            & np.isfinite(g["ratio"].to_numpy(dtype=float))
        ]
        row = {
            **head,
            "best": best["method"].iloc[0] if len(best) else "",
            "best_mean": float(best["mean"].iloc[0]) if len(best) else math.nan,
            "best_ci95": float(best["ci95"].iloc[0]) if len(best) else math.nan,
        }
        if len(others):
            ru = others.sort_values("ratio").iloc[0]
            row.update(
                runner_up=ru["method"], runner_up_ratio=float(ru["ratio"]), runner_up_ratio_ci95=float(ru["ratio_ci95"])
            )
        else:
            row.update(runner_up="", runner_up_ratio=math.nan, runner_up_ratio_ci95=math.nan)
        rows.append(row)
    return pd.DataFrame(rows)
