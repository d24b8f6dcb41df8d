"""Tables and figures of the vehicle experiment (the paper's Table 1 and Figs. 2-5)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._docs import fill_doc
from ..plotting import plot_covariance_traces, plot_error_envelopes, plot_trajectories
from ..sim.reference import default_reference
from .estimators import INPUT_ESTIMATORS
from .protocol import ExperimentRun
from .vehicle import PAPER_TABLE
from .vehicle_run import examples

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["format_table", "table_markdown", "table_rows", "write_table_csv", "make_figures", "write_outputs"]

#: Methods with an unknown-input estimate, in the order of Fig. 4 and Fig. 5's lower panel.
INPUT_METHODS = INPUT_ESTIMATORS


def _ci(mean: float, half: float, digits: int = 3) -> str:
    if not math.isfinite(mean):
        return "-"
    if not math.isfinite(half):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def _paper(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.2f}"


def table_rows(result: ExperimentRun) -> list[dict[str, Any]]:
    """The columns of ``table.csv`` per method: the :class:`SummaryRow` fields, the paper's numbers
    and the per-component RMSE means (the order of the CSV header).

    Parameters
    ----------
    result : ExperimentRun
        A result of :func:`~drise_opt.experiments.vehicle_run.run_experiment`.
    """
    out = []
    for r in result.summary():
        paper = PAPER_TABLE.get(r.method, (math.nan, math.nan))
        out.append(
            {
                "method": r.method,
                "rmse_x_mean": r.rmse_x_mean,
                "rmse_x_std": r.rmse_x_std,
                "rmse_d_mean": r.rmse_d_mean,
                "rmse_d_std": r.rmse_d_std,
                "rmse_x_ci95": r.rmse_x_ci95,
                "rmse_d_ci95": r.rmse_d_ci95,
                "cross_track_rms_mean": r.mean("cross_track_rms"),
                "runs_ok": r.runs_ok,
                "runs_failed": r.runs_failed,
                "paper_rmse_x": paper[0],
                "paper_rmse_d": paper[1],
                **{f"rmse_{c}": r.mean(f"rmse_{c}") for c in ("p_x", "p_y", "psi", "v")},
            }
        )
    return out


def format_table(result: ExperimentRun) -> str:
    """Plain-text table in the paper's Table 1 layout: our mean ± 95 % CI half-width (Student t over
    the successful runs) beside the paper's numbers.

    Parameters
    ----------
    result : ExperimentRun
        A result of :func:`~drise_opt.experiments.vehicle_run.run_experiment`.
    """
    cfg = result.config
    head = (
        f"Vehicle experiment: plant {cfg.plant}, {len(result.run_indices)} run(s) x {cfg.steps} steps "
        f"(dt = {cfg.dt:g} s), seed {result.seed}, d amplitude {tuple(cfg.d_amplitude)}, "
        f"outliers {cfg.outlier_prob:g}, theta2x {cfg.theta2x:g}, theta2v {cfg.theta2v:g}, eps {cfg.eps:g}; "
        f"mean ± 95 % CI\n"
    )
    lines = [
        f"{'Method':<18}{'RMSE(x)':>18}{'RMSE(d)':>18}{'paper RMSE(x)':>15}{'paper RMSE(d)':>15}{'failed':>8}",
        "-" * 92,
    ]
    for row in table_rows(result):
        lines.append(
            f"{row['method']:<18}{_ci(row['rmse_x_mean'], row['rmse_x_ci95']):>18}"
            f"{_ci(row['rmse_d_mean'], row['rmse_d_ci95']):>18}{_paper(row['paper_rmse_x']):>15}"
            f"{_paper(row['paper_rmse_d']):>15}{row['runs_failed']:>8}"
        )
    return head + "\n".join(lines)


def table_markdown(result: ExperimentRun) -> str:
    """The table as Markdown (mean ± 95 % CI half-width and standard deviation over runs, and the
    paper's numbers).

    Parameters
    ----------
    result : ExperimentRun
        A result of :func:`~drise_opt.experiments.vehicle_run.run_experiment`.
    """
    out = [
        "| Method | RMSE(x) mean ± 95 % CI | RMSE(x) std | RMSE(d) mean ± 95 % CI | RMSE p_x | RMSE p_y | RMSE psi "
        "| RMSE v | paper RMSE(x) | paper RMSE(d) | failed runs |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table_rows(result):
        comps = " | ".join(
            "-" if not math.isfinite(r[f"rmse_{c}"]) else f"{r[f'rmse_{c}']:.3f}" for c in ("p_x", "p_y", "psi", "v")
        )
        out.append(
            f"| {r['method']} | {_ci(r['rmse_x_mean'], r['rmse_x_ci95'])} | "
            f"{'-' if not math.isfinite(r['rmse_x_std']) else format(r['rmse_x_std'], '.3f')} | "
            f"{_ci(r['rmse_d_mean'], r['rmse_d_ci95'])} | "
            f"{comps} | {_paper(r['paper_rmse_x'])} | {_paper(r['paper_rmse_d'])} | {r['runs_failed']} |"
        )
    return "\n".join(out) + "\n"


@fill_doc
def write_table_csv(result: ExperimentRun, path: Path) -> None:
    """Write :func:`table_rows` as CSV.

    Parameters
    ----------
    {result_path}
    """
    rows = table_rows(result)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow(r)


def make_figures(result: ExperimentRun) -> dict[str, Figure]:
    """The paper's Figs. 2-5: error envelopes over every run, trajectories and covariance traces of
    the first kept run's closed loops (Figure objects by file stem).

    Parameters
    ----------
    result : ExperimentRun
        A result of :func:`~drise_opt.experiments.vehicle_run.run_experiment`.
    """
    ex = examples(result)
    est = {m: r for m, r in ex.items() if m != "measurement only"}
    figs: dict[str, Figure] = {}
    if not ex:
        return figs
    any_res = next(iter(ex.values()))
    t = any_res.t
    batch = result.extras
    n_runs = len(result.run_indices)
    ms = [m for m in batch.methods if m != "measurement only"] or list(batch.methods)
    tt = np.arange(batch.x_error_norm.shape[-1]) * batch.dt
    norms = {m: batch.x_error_norm[batch.methods.index(m)][:, 1:].astype(float) for m in ms}
    figs["fig2_state_errors"] = plot_error_envelopes(
        tt[1:],
        norms,
        reference="DRISE" if "DRISE" in norms else None,
        ylabel=r"$\|x_k - \hat x_k\|$, 1 s moving RMS",
        window=max(1, round(1.0 / batch.dt)),
        title=f"State estimation error, {n_runs} runs",
    )
    ref = default_reference()
    figs["fig3_trajectories"] = plot_trajectories(
        np.column_stack([ref.x, ref.y]),
        {m: r.x[:, :2] for m, r in ex.items()},
        title="X-Y trajectories, each estimator in its own loop (run 0)",
    )
    dms = [m for m in INPUT_METHODS if m in batch.methods]
    if dms:
        tt = np.arange(batch.d_error_norm.shape[-1]) * batch.dt
        figs["fig4_input_errors"] = plot_error_envelopes(
            tt,
            {m: batch.d_error_norm[batch.methods.index(m)].astype(float) for m in dms},
            reference="ISE" if "ISE" in dms and len(dms) > 1 else None,
            ylabel=r"$\|d_k - \hat d_k\|$, 1 s moving RMS",
            window=max(1, round(1.0 / batch.dt)),
            title=f"Unknown-input estimation error, {n_runs} runs",
        )
    if est:
        figs["fig5_covariance_traces"] = plot_covariance_traces(
            t[1:],
            {m: r.p_trace[1:] for m, r in est.items()},
            {m: ex[m].pd_trace for m in INPUT_METHODS if m in ex},
            t_d=t[:-1],
        )
    return figs


def write_outputs(result: ExperimentRun, out: Path) -> list[Path]:
    """Write table.csv, table.md, runs.csv, config.json and every figure as PNG and PDF into
    ``out``; returns the paths.

    Parameters
    ----------
    result : ExperimentRun
        A result of :func:`~drise_opt.experiments.vehicle_run.run_experiment`.
    out : Path
        The folder (created if needed).
    """
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "table.csv", out / "table.md"]
    write_table_csv(result, paths[0])
    paths[1].write_text(format_table(result).splitlines()[0] + "\n\n" + table_markdown(result))
    from .vehicle_outputs import write_config_json, write_runs_csv

    paths += [out / "runs.csv", out / "config.json"]
    write_runs_csv(result, paths[-2])
    write_config_json(result, paths[-1])
    for stem, fig in make_figures(result).items():
        for ext in ("png", "pdf"):
            p = out / f"{stem}.{ext}"
            fig.savefig(p, dpi=130)
            paths.append(p)
        plt.close(fig)
    return paths
