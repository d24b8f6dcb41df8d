"""Regenerate the Wang & Ye (2022) comparison table (see README.md in this folder).

    python papers/wang_ye_2022/run.py                 # 200 episodes per case, seed 0, T = 1000
    python papers/wang_ye_2022/run.py --episodes 40   # quicker

Prints, and writes to ``table.md`` beside this script (or ``--out``): per case and method the
median and interquartile range of the per-episode RMSE over seeded episodes, the 5-95 % range of
single episodes, Wang & Ye's published single-episode number and its percentile in our
distribution, the paired orderings (fraction of episodes in which one method beats another) and
paired RMSE ratios. ``--sweep N`` adds DRE against theta2, with and without clipping.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from drise_opt.experiments import wang_ye as wy
from drise_opt.experiments.protocol import rmse

PAIRS = [("TMKF", "Huber KF"), ("TMKF", "DRE"), ("DRE", "KF"), ("Huber KF", "KF"), ("DRE", "Huber KF")]

RATIOS = [("DRE", "KF"), ("Huber KF", "KF"), ("DRE", "Huber KF"), ("DRE", "TMKF")]


def table(results: dict[str, dict[str, np.ndarray]], episodes: int, seed: int, T: int) -> str:
    """Markdown tables of the Monte Carlo results beside Wang & Ye's numbers."""
    lines = [
        (
            f"Episodes per case: {episodes} (seeds {seed}..{seed + episodes - 1}), T = {T}; "
            "RMSE = sqrt(mean_k ||x_k - x_hat_k||^2) per episode."
        ),
        "",
        "| case | method | median | IQR (25-75 %) | 5-95 % of episodes | Wang-Ye | its percentile here |",
        "|---|---|---|---|---|---|---|",
    ]
    for case, res in results.items():
        for m in wy.METHODS:
            v = res[m]
            q5, q25, q50, q75, q95 = np.percentile(v, [5, 25, 50, 75, 95])
            pub = wy.PUBLISHED[case][m]
            pct = 100.0 * np.mean(v < pub)
            lines.append(
                f"| {case} | {m} | {q50:.2f} | {q25:.2f}-{q75:.2f} | {q5:.2f}-{q95:.2f} | {pub:.2f} | {pct:.0f} % |"
            )
    lines += [
        "",
        (
            "Paired orderings (same episodes for every method): fraction of episodes with "
            "RMSE(first) < RMSE(second), and Wang-Ye's single-episode order."
        ),
        "",
        "| case | " + " | ".join(f"{a} < {b}" for a, b in PAIRS) + " | median ordering here | Wang-Ye ordering |",
        "|---|" + "---|" * (len(PAIRS) + 2),
    ]
    for case, res in results.items():
        frac = [f"{100.0 * np.mean(res[a] < res[b]):.0f} %" for a, b in PAIRS]
        med = {m: float(np.median(res[m])) for m in wy.METHODS}
        ours = " < ".join(sorted(med, key=med.get))
        pub = wy.PUBLISHED[case]
        theirs = " < ".join(sorted(pub, key=pub.get))
        lines.append(f"| {case} | " + " | ".join(frac) + f" | {ours} | {theirs} |")
    lines += [
        "",
        (
            "Paired RMSE ratios (per episode; the episode-to-episode variation common to all "
            "methods cancels): median, IQR and 5-95 % range of ours, Wang-Ye's ratio and its percentile here."
        ),
        "",
        "| case | ratio | median | IQR | 5-95 % | Wang-Ye | its percentile here |",
        "|---|---|---|---|---|---|---|",
    ]
    for case, res in results.items():
        for a, b in RATIOS:
            q = res[a] / res[b]
            q5, q25, q50, q75, q95 = np.percentile(q, [5, 25, 50, 75, 95])
            pub = wy.PUBLISHED[case][a] / wy.PUBLISHED[case][b]
            lines.append(
                f"| {case} | {a} / {b} | {q50:.3f} | {q25:.3f}-{q75:.3f} | {q5:.3f}-{q95:.3f} | "
                f"{pub:.3f} | {100.0 * np.mean(q < pub):.0f} % |"
            )
    return "\n".join(lines) + "\n"


SWEEP_THETAS = (1.0, 1.01, 1.02, 1.03, 1.04, 1.05)


def theta_sweep(episodes: int, seed: int, T: int) -> str:
    """DRE median RMSE against theta2^x = theta2^v, with (eps = 0.05) and without (eps = 0) clipping.

    Same seeded episodes as the main table (the first ``episodes`` of them).
    """
    from drise_opt import DRE, Contamination, MomentSet

    lines = [
        (
            f"DRE median RMSE over {episodes} episodes (seeds {seed}..{seed + episodes - 1}), T = {T}, "
            "against theta2^x = theta2^v; 'eps = 0' is DRE without clipping (K = inf, i_min = 1)."
        ),
        "",
        "| case | eps | " + " | ".join(f"theta2 = {t:g}" for t in SWEEP_THETAS) + " |",
        "|---|---|" + "---|" * len(SWEEP_THETAS),
    ]
    nominal = wy.nominal_system()
    for case in wy.CASES.values():
        eps_list = [
            wy.simulate_episode(seed + i, alpha=case.alpha, outlier_prob=case.outlier_prob, T=T)
            for i in range(episodes)
        ]
        for eps in (0.05, 0.0):
            c = Contamination(eps=eps)
            row = []
            for th in SWEEP_THETAS:
                f = DRE(
                    nominal, np.zeros(2), np.eye(2), MomentSet(theta2=th), MomentSet(theta2=th), c, whitening="cholesky"
                )
                r = [float(rmse(ep.X - f.run(ep.Y).x)) for ep in eps_list]
                row.append(f"{np.median(r):.2f}")
            lines.append(f"| {case.name} | {eps:g} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--T", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("table.md"))
    ap.add_argument("--npz", type=Path, default=None, help="also save the per-episode RMSEs here")
    ap.add_argument(
        "--sweep",
        type=int,
        default=0,
        metavar="N",
        help="also tabulate DRE against theta2 (with and without clipping) over N episodes",
    )
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    results = {
        case: wy.monte_carlo(case, args.episodes, seed=args.seed, T=args.T, progress=not args.no_progress)
        for case in wy.CASES
    }
    if args.npz is not None:
        np.savez(args.npz, **{f"{case}|{m}": v for case, res in results.items() for m, v in res.items()})
    text = table(results, args.episodes, args.seed, args.T)
    command = f"python papers/wang_ye_2022/run.py --episodes {args.episodes} --seed {args.seed} --T {args.T}"
    text += f"\nGenerated by `{command}` in {time.perf_counter() - t0:.0f} s.\n"
    if args.sweep:
        t1 = time.perf_counter()
        text += "\n" + theta_sweep(args.sweep, args.seed, args.T)
        seconds = time.perf_counter() - t1
        text += f"\nSweep: `python papers/wang_ye_2022/run.py --sweep {args.sweep}` ({seconds:.0f} s).\n"
    print(text)
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
