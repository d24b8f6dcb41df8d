"""Pictures of a sweep: a heat map over two swept axes (one panel per method), a line plot with
95 % confidence bands over one axis (both take a summary, :meth:`SweepResult.summary`), and a
regime map (which method wins where and by how much, from
:func:`~drise_opt.experiments.regime.regime_cells`). Each returns a matplotlib Figure."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["heatmap", "lineplot", "regime_map"]


def heatmap(
    summary: Any,
    x: str,
    y: str,
    value: str = "rmse_x_mean",
    methods: Sequence[str] | None = None,
    annotate: bool = False,
) -> Any:
    """``value`` over the grid of ``x`` and ``y``, one panel per method (shared colour scale).

    Parameters
    ----------
    summary : pandas.DataFrame
        A sweep's summary (:meth:`SweepResult.summary`).
    x, y : str
        Swept parameters for the horizontal and vertical axes.
    value : str
        The summary column shown.
    methods : sequence of str, optional
        The panels (default: every method, in order of appearance).
    annotate : bool
        Write each cell's value in it (NaN cells, e.g. where every run failed, stay blank).
    """
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(summary["method"])) if methods is None else list(methods)
    xs, ys = sorted(set(summary[x])), sorted(set(summary[y]))
    grids = []
    for m in methods:
        s = summary[summary["method"] == m]
        G = np.full((len(ys), len(xs)), np.nan)
        for _, r in s.iterrows():
            G[ys.index(r[y]), xs.index(r[x])] = r[value]
        grids.append(G)
    finite = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.array([])
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    fig, axes = plt.subplots(1, len(methods), figsize=(3.2 * len(methods), 3.0), squeeze=False, sharey=True)
    for ax, m, G in zip(axes[0], methods, grids, strict=True):
        im = ax.imshow(G, origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")
        if annotate:
            for (i, j), v in np.ndenumerate(G):
                if np.isfinite(v):
                    light = (v - vmin) < 0.5 * (vmax - vmin)
                    ax.text(
                        j,
                        i,
                        f"{v:.3g}",
                        ha="center",
                        va="center",
                        fontsize="small",
                        color="white" if light else "black",
                    )
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_title(m)
        ax.set_xlabel(x)
    axes[0][0].set_ylabel(y)
    fig.colorbar(im, ax=axes[0].tolist(), label=value)
    return fig


def lineplot(summary: Any, x: str, metric: str = "rmse_x", methods: Sequence[str] | None = None, **fixed: Any) -> Any:
    """``metric`` mean over ``x`` with its 95 % confidence band, one line per method; other swept
    parameters are held at ``fixed`` (``name=value``).

    Parameters
    ----------
    summary : pandas.DataFrame
        A sweep's summary.
    x : str
        The swept parameter on the horizontal axis.
    metric : str
        ``rmse_x`` or ``rmse_d`` (its ``_mean`` and ``_ci95`` columns).
    methods : sequence of str, optional
        The lines (default: every method).
    **fixed
        Values of the other swept parameters.
    """
    import matplotlib.pyplot as plt

    s = summary
    for k, v in fixed.items():
        s = s[s[k] == v]
    methods = list(dict.fromkeys(s["method"])) if methods is None else list(methods)
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for m in methods:
        g = s[s["method"] == m].sort_values(x)
        mean, ci = g[f"{metric}_mean"].to_numpy(float), g[f"{metric}_ci95"].to_numpy(float)
        if not np.isfinite(mean).any():
            continue
        (line,) = ax.plot(g[x], mean, "o-", label=m)
        ax.fill_between(g[x], mean - ci, mean + ci, color=line.get_color(), alpha=0.2)
    ax.set_xlabel(x)
    ax.set_ylabel(f"{metric} (mean, 95 % CI)")
    ax.legend(fontsize="small")
    return fig


def _cell_label(prob: float, size: float) -> str:
    return "none" if prob == 0 else f"{100 * prob:g} % x {size:g}\N{GREEK SMALL LETTER SIGMA}"


def regime_map(
    cells: Any, title: str = "", methods: Sequence[str] | None = None, ncols: int = 3, saturate: float = 3.0
) -> Any:
    """A regime map (:func:`~drise_opt.experiments.regime.regime_cells` of one metric): a first panel
    with each cell's best method and the runner-up's ratio to it, then one panel per method with its
    ratio to the cell's best and the ratio's 95 % half-width, and its failed (``f``) and exploded
    (``e``) runs. Rows are the input amplitudes, columns the outlier settings.

    Parameters
    ----------
    cells : pandas.DataFrame
        Rows of :func:`~drise_opt.experiments.regime.regime_cells` with the columns ``d_amplitude``,
        ``outlier_prob`` and ``outlier_size``.
    title : str
        The figure's title.
    methods : sequence of str, optional
        The method panels (default: every method of ``cells``, in order of appearance).
    ncols : int
        Panels per row.
    saturate : float
        Ratios from this value on share the darkest colour.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from .regime import winners

    methods = list(dict.fromkeys(cells["method"])) if methods is None else list(methods)
    amps = sorted({tuple(a) for a in cells["d_amplitude"]})
    outl = sorted(
        {
            (float(p), float(s) if p > 0 else 0.0)
            for p, s in zip(cells["outlier_prob"], cells["outlier_size"], strict=True)
        }
    )

    def index(row: Any) -> tuple[int, int]:
        p = float(row["outlier_prob"])
        return amps.index(tuple(row["d_amplitude"])), outl.index((p, float(row["outlier_size"]) if p > 0 else 0.0))

    nrows = -(-(len(methods) + 1) // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(6.0 * ncols, (0.55 * len(amps) + 1.0) * nrows + 0.8), squeeze=False, layout="constrained"
    )
    flat = axes.ravel()
    win = winners(cells)
    palette = plt.get_cmap("tab20")
    colour = {m: palette(i % 20) for i, m in enumerate(methods)}
    ax = flat[0]
    ax.imshow(np.ones((len(amps), len(outl), 3)), aspect="auto")
    for _, w in win.iterrows():
        i, j = index(w)
        if w["best"]:
            ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, color=colour.get(w["best"], "0.8"), alpha=0.55))
            nxt = f"\nnext x{w['runner_up_ratio']:.2f}" if np.isfinite(w["runner_up_ratio"]) else ""
            ax.text(j, i, f"{w['best'].replace(' (', chr(10) + '(')}{nxt}", ha="center", va="center", fontsize=5)
    ax.set_title("best method (lowest mean) and the runner-up's ratio to it", fontsize=8)
    norm = LogNorm(vmin=1.0, vmax=saturate)
    for ax, m in zip(flat[1:], methods, strict=False):
        G = np.full((len(amps), len(outl)), np.nan)
        sub = cells[cells["method"] == m]
        for _, r in sub.iterrows():
            i, j = index(r)
            G[i, j] = min(max(float(r["ratio"]), 1.0), saturate) if np.isfinite(r["ratio"]) else np.nan
            if r["is_best"]:
                txt = "best"
            elif np.isfinite(r["ratio"]):
                txt = f"{r['ratio']:.2f}" if r["ratio"] < 100 else f"{r['ratio']:.0f}"
                if np.isfinite(r["ratio_ci95"]):
                    txt += f"\n±{r['ratio_ci95']:.2f}" if r["ratio_ci95"] < 10 else "\n±>10"
            else:
                txt = "-"
            bad = ", ".join(f"{k}{int(r[c])}" for k, c in (("f", "runs_failed"), ("e", "runs_exploded")) if r[c])
            dark = np.isfinite(G[i, j]) and G[i, j] >= 2.0
            ax.text(
                j,
                i,
                txt + (f"\n{bad}" if bad else ""),
                ha="center",
                va="center",
                fontsize=5.5,
                color=("gold" if dark else "firebrick") if bad else ("white" if dark else "black"),
            )
        im = ax.imshow(G, aspect="auto", cmap="Blues", norm=norm)
        ax.set_title(f"{m}: ratio to the cell's best, 95 % CI", fontsize=8)
    for ax in flat[: len(methods) + 1]:
        ax.set_yticks(range(len(amps)), [f"{a[0]:g}, {a[1]:g}" for a in amps], fontsize=6)
        ax.set_xticks(range(len(outl)), [_cell_label(p, s) for p, s in outl], rotation=45, ha="right", fontsize=6)
    for ax in flat[len(methods) + 1 :]:
        ax.axis("off")
    if len(methods):
        ticks = [t for t in (1.0, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0) if t <= saturate]
        cb = fig.colorbar(
            im,
            ax=flat.tolist(),
            shrink=0.5,
            aspect=40,
            ticks=ticks,
            label=f"ratio to the cell's best (saturates at {saturate:g})",
        )
        cb.ax.set_yticklabels([f"{t:g}" for t in ticks])
        cb.ax.minorticks_off()
    fig.suptitle(
        title + ("\n" if title else "") + "rows: input amplitude; columns: outliers (probability per step "
        "and component x size); f: failed runs, e: exploded runs",
        fontsize=9,
    )
    return fig
