"""Regenerate a regime map of papers/input_vs_outlier/ (which estimator wins where, by how much).

Usage (from the repository root)::

    OPENBLAS_NUM_THREADS=1 python papers/input_vs_outlier/make_map.py --scenario linear [--runs 1000]
    OPENBLAS_NUM_THREADS=1 python papers/input_vs_outlier/make_map.py --scenario vehicle --runs 30 --store DIR

Runs ``map.toml`` (linear demo) or ``map_vehicle.toml`` (vehicle experiment) through
:func:`drise_opt.experiments.sweep` (``--n-jobs`` processes across cells; ``drise-opt sweep`` on the
same file runs the same sweep), then writes, for the scenario:

* ``map_out/<scenario>/summary.csv`` (per cell x method: mean, std, 95 % CI, failed runs),
  ``cells_x.csv`` and ``cells_d.csv`` (:func:`drise_opt.experiments.regime.regime_cells`: each
  method's ratio to the cell's best with its paired 95 % CI, failed and exploded runs) and, with
  ``--runs-csv``, the per-run table ``runs.csv.gz``;
* the figures ``map.png`` / ``map_d.png`` (linear) or ``map_vehicle.png`` / ``map_vehicle_d.png``
  (:func:`drise_opt.experiments.plots.regime_map`, RMSE(x) and RMSE(d));
* the page ``map.md`` or ``map_vehicle.md``, whose hand-written part from ``## Discussion`` on is kept.

With ``--store`` every finished chunk is kept and a re-run only reformats (``--timing`` then gives
the sentence on the computing run's time).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
NEW = "PG-ISE"
SCENARIOS = {
    "linear": dict(
        config="map.toml",
        page="map.md",
        figure="map",
        what=(
            "the linear demo (`drise_opt.experiments.linear`: constant-velocity target, all four states measured, "
            "square-wave unknown acceleration `sign(sin(0.05 k)) (a_x, a_y)` [m/s²], {steps} steps of {dt:g} s)"
        ),
    ),
    "vehicle": dict(
        config="map_vehicle.toml",
        page="map_vehicle.md",
        figure="map_vehicle",
        what=(
            "the paper's vehicle experiment (`drise_opt.experiments.vehicle`: each estimator drives its own closed "
            "loop on the {plant} plant, {steps} steps of {dt:g} s, square-wave unknown input "
            "(slip [rad], acceleration [m/s²]))"
        ),
    ),
}


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def pg_version() -> str:
    """Which code the map is of: the checkout's commit and whether the package differs from it."""
    commit = _git("log", "-1", "--format=%h %cs")
    dirty = _git("status", "--porcelain", "--", "drise_opt")
    return f"the package as of commit {commit}" + (" **with uncommitted changes in drise_opt/**" if dirty else "")


def _outliers(prob: float, size: float) -> str:
    return "none" if prob == 0 else f"{100 * prob:g} % x {size:g} σ"


def _ratio(r) -> str:
    from drise_opt.experiments.report import fmt_ci

    if r["is_best"]:
        return f"**best** {r['mean']:.3f}"
    return fmt_ci(r["ratio"], r["ratio_ci95"]) if np.isfinite(r["ratio"]) else "-"


def _bad(g) -> str:
    parts = []
    for _, r in g.iterrows():
        s = "/".join(
            x
            for x in (
                (f"{int(r.runs_failed)} failed" if r.runs_failed else ""),
                (f"{int(r.runs_exploded)} exploded" if r.runs_exploded else ""),
            )
            if x
        )
        if s:
            parts.append(f"{r.method} {s}")
    return ", ".join(parts) or "-"


def tables(cells, metric: str, methods: list[str]) -> list[str]:
    """The page's tables of one metric: per cell the best and the runner-up, PG-ISE, failures; then
    every method's ratio to the best."""
    from drise_opt.experiments.regime import CELL_KEYS, cell_labels, winners
    from drise_opt.experiments.report import fmt_ci

    label = {"rmse_x": "RMSE(x)", "rmse_d": "RMSE(d)"}[metric]
    win = winners(cells).reset_index(drop=True)
    L = [
        f"| amplitude | outliers | best {label} (mean ± 95 % CI) | runner-up: ratio to the best | "
        f"{NEW}: ratio to the best | {NEW} within 5 % | failed / exploded runs |",
        "|---|---|---|---|---|---|---|",
    ]
    groups = list(cells.groupby(cell_labels(cells, CELL_KEYS), sort=False))
    for (_, g), (_, w) in zip(groups, win.iterrows(), strict=True):
        amp, prob, size = g.iloc[0][["d_amplitude", "outlier_prob", "outlier_size"]]
        mine = g[g.method == NEW]
        pg = (_ratio(mine.iloc[0]), "yes" if mine.iloc[0]["within5"] else "**no**") if len(mine) else ("-", "-")
        ru = f"{w.runner_up} {fmt_ci(w.runner_up_ratio, w.runner_up_ratio_ci95)}" if w.runner_up else "-"
        L.append(
            f"| {amp[0]:g}, {amp[1]:g} | {_outliers(prob, size)} | {w.best} {fmt_ci(w.best_mean, w.best_ci95)} | "
            f"{ru} | {pg[0]} | {pg[1]} | {_bad(g)} |"
        )
    shown = [m for m in methods if m in set(cells.method)]
    L += [
        "",
        f"Every method's {label} over the cell's best (paired ratio ± 95 % CI; **best**: the best's mean):",
        "",
        "| amplitude | outliers | " + " | ".join(shown) + " |",
        "|---|---|" + "---|" * len(shown),
    ]
    for _, g in groups:
        amp, prob, size = g.iloc[0][["d_amplitude", "outlier_prob", "outlier_size"]]
        by = g.set_index("method")
        L.append(
            f"| {amp[0]:g}, {amp[1]:g} | {_outliers(prob, size)} | "
            + " | ".join(_ratio(by.loc[m]) if m in by.index else "-" for m in shown)
            + " |"
        )
    return L


def main(argv: list[str] | None = None) -> int:
    from drise_opt.experiments.report import script_parser

    ap = script_parser(__doc__.splitlines()[0], "")
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), default="linear")
    ap.add_argument("--runs", type=int, default=None, help="runs per cell (default: the config's)")
    ap.add_argument("--n-jobs", type=int, default=None, help="worker processes across cells (default: the config's)")
    ap.add_argument("--runs-csv", action="store_true", help="also write the per-run table runs.csv.gz")
    args = ap.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib.pyplot as plt

    from drise_opt.experiments.config import load_sweep_config
    from drise_opt.experiments.plots import regime_map
    from drise_opt.experiments.regime import CELL_KEYS, cell_labels, regime_cells
    from drise_opt.experiments.report import timed_sweep, write_page

    sc = SCENARIOS[args.scenario]
    cfg = load_sweep_config(args.config or HERE / sc["config"])
    res, timing = timed_sweep(cfg, store=args.store, runs=args.runs, n_jobs=args.n_jobs)
    runs = res.runs
    n = int(runs["run"].nunique())
    out = HERE / "map_out" / args.scenario
    out.mkdir(parents=True, exist_ok=True)
    res.summary().to_csv(out / "summary.csv", index=False)
    if args.runs_csv:
        runs.to_csv(out / "runs.csv.gz", index=False)
    methods = list(cfg.base.methods)
    cells = {m: regime_cells(runs, metric=m) for m in ("rmse_x", "rmse_d")}
    for m, c in cells.items():
        c.to_csv(out / f"cells_{m[-1]}.csv", index=False)
    what = {"rmse_x": "RMSE(x)", "rmse_d": "RMSE(d)"}
    for m, suffix in (("rmse_x", ""), ("rmse_d", "_d")):
        shown = [x for x in methods if x in set(cells[m].method)]
        fig = regime_map(cells[m], title=f"{args.scenario} regime map, {what[m]}, {n} runs per cell", methods=shown)
        fig.savefig(HERE / f"{sc['figure']}{suffix}.png", dpi=110)
        plt.close(fig)

    cx, cd = cells["rmse_x"], cells["rmse_d"]
    n_cells = len(set(cell_labels(cx, CELL_KEYS)))
    mine_x, mine_d = cx[cx.method == NEW], cd[cd.method == NEW]
    timing_text = args.timing or timing.sentence(
        f"with {cfg.n_jobs if args.n_jobs is None else args.n_jobs} worker process(es) across cells"
    )
    cfg_name = sc["config"]
    what = sc["what"].format(steps=cfg.base.steps, dt=cfg.base.dt, plant=getattr(cfg.base, "plant", ""))
    L = [
        f"# Input change or outlier: the {args.scenario} regime map (generated)",
        "",
        f"Regenerate: `OPENBLAS_NUM_THREADS=1 python papers/input_vs_outlier/make_map.py --scenario {args.scenario} "
        f"--runs {n}` (config [`{cfg_name}`]({cfg_name}); `drise-opt sweep papers/input_vs_outlier/{cfg_name}` runs "
        "the same sweep). Outputs: `map_out/" + args.scenario + "/` (`summary.csv`, `cells_x.csv`, `cells_d.csv`) "
        "and the figures below.",
        "",
        f"The scenario is {what}. {n_cells} cells x {n} runs (seed {cfg.seed}; run r has the same noise and "
        "input in every cell with the same outlier setting, and for every method of a cell). Outliers: with the given "
        "probability per step and component, ±size measurement standard deviations. "
        f"Estimators: {', '.join(methods)} (`drise_opt.experiments.estimators`; thetas, eps, radius and "
        f"tolerance as in the config's base). {NEW} and the others are those of {pg_version()}.",
        "",
        f"Computing run: {timing_text}",
        "",
        "How to read the tables (`drise_opt.experiments.regime`): *best* is the method with the lowest mean among "
        "those with no failed and no exploded run (never the measurement-only baseline); ratios are "
        "mean(method) / mean(best) over the runs both completed, paired by run, with the delta method's 95 % "
        "half-width; *within 5 %* is the paired test `mean(a_r - 1.05 b_r) + half-width < 0`; a run *exploded* when it "
        "did not fail but its RMSE exceeds 10 times the median of the cell's best method. Means are over the runs "
        "that did not fail (exploded runs included).",
        "",
        f"**{NEW}**: best RMSE(x) in {int(mine_x.is_best.sum())} of {n_cells} cells, within 5 % of the best in "
        f"{int(mine_x.within5.sum())}; best RMSE(d) in {int(mine_d.is_best.sum())}, within 5 % in "
        f"{int(mine_d.within5.sum())}; {int(mine_x.runs_failed.sum())} failed and {int(mine_x.runs_exploded.sum())} "
        f"exploded runs over all cells.",
        "",
        "## RMSE(x)",
        "",
        f"![regime map, RMSE(x)]({sc['figure']}.png)",
        "",
        *tables(cx, "rmse_x", methods),
        "",
        "## RMSE(d)",
        "",
        f"![regime map, RMSE(d)]({sc['figure']}_d.png)",
        "",
        *tables(cd, "rmse_d", methods),
        "",
        "(Outlier size has no effect without outliers: the one cell per amplitude stands for all three sizes.)",
        "",
    ]
    write_page(HERE / sc["page"], L, placeholder="## Discussion\n\n(to be written)\n")
    print(f"wrote {HERE / sc['page']}: {timing.sentence()}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
