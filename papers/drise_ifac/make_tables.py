"""The tables of papers/drise_ifac/README.md from the per-run results of `drise-opt reproduce`.

Usage (after the commands in the README have written their folders)::

    python papers/drise_ifac/make_tables.py > papers/drise_ifac/tables.md

Every cell is a mean over the successful runs with its 95 % Student-t confidence half-width
(``mean +- t s / sqrt(n)``). Methods share the noise of a run, so the paired differences (per run,
then averaged, over the runs where both loops succeeded) are given too: their intervals are much
narrower than those of the means, and they decide the orderings.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from drise_opt.experiments.protocol import mean_ci95
from drise_opt.experiments.vehicle_outputs import load_experiment

HERE = Path(__file__).resolve().parent
#: (label, folder) of the settings, in the order of the README's tables.
SETTINGS = {
    "default": HERE / "figures",
    "--outliers 0.05": HERE / "runs" / "outliers_clip",
    "--plant kinematic": HERE / "runs" / "kinematic",
    "--paper-input --plant kinematic": HERE / "runs" / "paper_input_kinematic",
}
CLIP_SETTINGS = {
    "default": HERE / "runs" / "default_clip",
    "5 % outliers": HERE / "runs" / "outliers_clip",
    "d amplitude (0.1, 2.0), no outliers": HERE / "runs" / "damp_clip",
    "d amplitude (0.1, 2.0), 5 % outliers": HERE / "runs" / "damp_outliers_clip",
}
MAIN_METHODS = ("DRISE", "ISE", "DRE", "KF", "measurement only")


def _digits(half: float, least: int = 3) -> int:
    """Decimals that show the half-width to two significant digits (at least ``least``, at most 6)."""
    if not math.isfinite(half) or half <= 0:
        return least
    return int(min(6, max(least, 1 - math.floor(math.log10(half)))))


def _fmt(mean: float, half: float) -> str:
    if not math.isfinite(mean):
        return "-"
    digits = 1 if abs(mean) >= 100 else _digits(half)
    return f"{mean:.{digits}f}" if not math.isfinite(half) else f"{mean:.{digits}f} ± {half:.{digits}f}"


def _cell(per: dict, m: str, with_d: bool = True) -> str:
    d = per[m]
    ok = ~d["failed"]
    x = _fmt(*mean_ci95(d["rmse_x"][ok])[:2])
    fails = int((~ok).sum())
    tail = f" ({fails} failed)" if fails else ""
    if with_d and np.isfinite(d["rmse_d"][ok]).any():
        return f"{x} / {_fmt(*mean_ci95(d['rmse_d'][ok])[:2])}{tail}"
    return x + tail


def _paired(per: dict, a: str, b: str, key: str = "rmse_x") -> str:
    """Mean of ``a - b`` over the runs where both succeeded, with its 95 % CI half-width."""
    da, db = per[a], per[b]
    ok = ~da["failed"] & ~db["failed"]
    if not ok.any():
        return "-"
    diff = da[key][ok] - db[key][ok]
    mean, half, _ = mean_ci95(diff)
    digits = _digits(half)
    sign = "**" if math.isfinite(half) and abs(mean) > half else ""
    return f"{sign}{mean:+.{digits}f} ± {half:.{digits}f}{sign}"


def _load(folder: Path) -> tuple[int, dict]:
    _, _, per = load_experiment(folder)
    runs = {v["run"].size for v in per.values()}.pop()
    return runs, per


def main() -> None:
    out = ["# Tables of the vehicle experiment (`make_tables.py`)\n"]
    loaded = {k: _load(v) for k, v in SETTINGS.items()}
    runs = sorted({r for r, _ in loaded.values()})
    out.append(f"## Our table beside the paper's Table 1 ({'/'.join(map(str, runs))} runs per setting)\n")
    ours = " | ".join(f"ours, `{k}`" if k != "default" else "ours, default" for k in SETTINGS)
    out.append("| method | paper RMSE(x) | paper RMSE(d) | " + ours + " |")
    out.append("|---|---|---|" + "---|" * len(SETTINGS))
    paper = {
        "DRISE": ("14.21", "7.48"),
        "ISE": ("29.30", "8.40"),
        "DRE": ("47.37", "–"),
        "KF": ("69.23", "–"),
        "measurement only": ("–", "–"),
    }
    for m in MAIN_METHODS:
        cells = [_cell(per, m) for _, per in loaded.values()]
        out.append(f"| {m} | {paper[m][0]} | {paper[m][1]} | " + " | ".join(cells) + " |")
    out.append("\n(cells: RMSE(x) / RMSE(d), mean ± 95 % CI half-width over the runs that did not fail)\n")
    out.append(
        "Paired differences of RMSE(x), method minus DRISE (negative: better than DRISE; bold: the "
        "95 % CI excludes 0):\n"
    )
    out.append("| method − DRISE | " + " | ".join(SETTINGS) + " |")
    out.append("|---|" + "---|" * len(SETTINGS))
    for m in MAIN_METHODS[1:]:
        out.append(f"| {m} | " + " | ".join(_paired(per, m, "DRISE") for _, per in loaded.values()) + " |")
    out.append(
        "\nPaired difference of RMSE(d), ISE minus DRISE: "
        + ", ".join(f"{k}: {_paired(per, 'ISE', 'DRISE', 'rmse_d')}" for k, (_, per) in loaded.items())
        + "\n"
    )

    clip = {k: _load(v) for k, v in CLIP_SETTINGS.items()}
    runs = sorted({r for r, _ in clip.values()})
    out.append(f"## Clipping Step 2 as well ({'/'.join(map(str, runs))} runs per setting)\n")
    out.append(
        "| setting | DRISE | DRE | DRISE (clip d) | clip d − DRISE, RMSE(x) | clip d − DRISE, RMSE(d) "
        "| clip d − DRE, RMSE(x) |"
    )
    out.append("|---|---|---|---|---|---|---|")
    for k, (_, per) in clip.items():
        out.append(
            f"| {k} | {_cell(per, 'DRISE')} | {_cell(per, 'DRE')} | {_cell(per, 'DRISE (clip d)')} | "
            f"{_paired(per, 'DRISE (clip d)', 'DRISE')} | {_paired(per, 'DRISE (clip d)', 'DRISE', 'rmse_d')} | "
            f"{_paired(per, 'DRISE (clip d)', 'DRE')} |"
        )
    out.append("\nPaired differences of RMSE(x), method minus DRISE, in these settings:\n")
    out.append("| method − DRISE | " + " | ".join(CLIP_SETTINGS) + " |")
    out.append("|---|" + "---|" * len(CLIP_SETTINGS))
    for m in MAIN_METHODS[1:] + ("DRISE (clip d)",):
        out.append(f"| {m} | " + " | ".join(_paired(per, m, "DRISE") for _, per in clip.values()) + " |")
    out.append(
        "\nPaired difference of RMSE(x), KF minus ISE: "
        + ", ".join(f"{k}: {_paired(per, 'KF', 'ISE')}" for k, (_, per) in clip.items())
        + "\n"
    )
    out.append("Per-component RMSE, mean over runs (p_x, p_y [m], psi [rad], v [m/s]):\n")
    out.append("| setting | method | p_x | p_y | psi | v |")
    out.append("|---|---|---|---|---|---|")
    for k, (_, per) in list(loaded.items())[:2]:
        for m in MAIN_METHODS:
            ok = ~per[m]["failed"]
            comps = " | ".join(f"{np.mean(per[m][f'rmse_{c}'][ok]):.3f}" for c in ("p_x", "p_y", "psi", "v"))
            out.append(f"| {k} | {m} | {comps} |")
    out.append("\nAll methods of these settings (RMSE(x) / RMSE(d)):\n")
    ms = ("DRISE", "ISE", "DRE", "KF", "measurement only", "DRISE (clip d)")
    out.append("| setting | " + " | ".join(ms) + " |")
    out.append("|---|" + "---|" * len(ms))
    for k, (_, per) in clip.items():
        out.append(f"| {k} | " + " | ".join(_cell(per, m) for m in ms) + " |")
    st = HERE / "runs" / "paper_input_single_track"
    if (st / "runs.csv").is_file():
        runs, per = _load(st)
        out.append(f"\n## `--paper-input` on the single-track plant ({runs} runs)\n")
        out.append("| method | failed loops | failed at steps | reasons |")
        out.append("|---|---|---|---|")
        for m in MAIN_METHODS:
            d = per[m]
            f = d["failed"]
            steps = d["failed_step"][f]
            span = f"{int(steps.min())}-{int(steps.max())}" if f.any() else "-"
            kinds = sorted(
                {"spun out (yaw rate above 20 rad/s)" if "spun out" in r else r[:80] for r in d["reason"][f]}
            )
            out.append(f"| {m} | {int(f.sum())} of {runs} | {span} | {'; '.join(kinds) or '-'} |")
    print("\n".join(out))


if __name__ == "__main__":
    sys.exit(main())
