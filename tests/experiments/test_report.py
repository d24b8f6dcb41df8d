"""The shared report helpers of the sweep scripts, and make_sweep.py's page unchanged by their move.

``papers/drise_ifac/sweep.md`` was written by the former ``make_sweep.py`` (its own formatting); the
script now formats through :mod:`drise_opt.experiments.report`. Fed the committed per-run table of
that sweep (``sweep_out/runs.csv``, the frame the page was made from) instead of re-running it, the
script must write the committed page again, character for character.
"""

from __future__ import annotations

import ast
import importlib.util
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from drise_opt.errors import ParameterRangeError
from drise_opt.experiments import SweepResult, report
from drise_opt.experiments.report import SweepTiming, fmt_ci, paired_difference, write_page

ROOT = Path(__file__).resolve().parents[2]
IFAC = ROOT / "papers" / "drise_ifac"


def test_fmt_ci():
    assert fmt_ci(0.43111, 0.0012) == "0.431 ± 0.001"
    assert fmt_ci(535.71, 298.5) == "535.7 ± 298.5"  # one decimal from 100 on
    assert fmt_ci(1.5, math.nan, 2) == "1.50" and fmt_ci(math.nan, 0.1) == "-"


def _table() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    b = rng.uniform(1, 2, 30)
    a = b + 0.1 + rng.normal(0, 0.01, 30)
    rows = [
        dict(run=r, method=m, amp=(0.1, 2.0), rmse_x=v[r], failed=False)
        for m, v in (("A", a), ("B", b))
        for r in range(30)
    ]
    rows[3]["failed"] = True  # run 3 of A failed: the pair is dropped
    return pd.DataFrame(rows)


def test_paired_difference_pairs_by_run_and_drops_failed_runs():
    t = _table()
    m, h, n = paired_difference(t, {"method": "A", "amp": (0.1, 2.0)}, {"method": "B"})
    a = t[t.method == "A"].rmse_x.to_numpy()
    b = t[t.method == "B"].rmse_x.to_numpy()
    keep = np.arange(30) != 3
    d = a[keep] - b[keep]
    from scipy.stats import t as student

    assert n == 29 and m == pytest.approx(d.mean(), rel=1e-14)
    assert h == pytest.approx(student.ppf(0.975, 28) * d.std(ddof=1) / math.sqrt(29), rel=1e-12)
    m5, _, _ = paired_difference(t, {"method": "A"}, {"method": "B"}, factor=1.05)
    assert m5 == pytest.approx((a[keep] - 1.05 * b[keep]).mean(), rel=1e-12)
    with pytest.raises(ParameterRangeError, match="nope"):
        paired_difference(t, {"nope": 1}, {"method": "B"})


def test_write_page_keeps_the_hand_written_part(tmp_path):
    page = tmp_path / "p.md"
    assert (
        write_page(page, ["# T", "", "new"], placeholder="## Discussion\n\n(todo)\n")
        == "# T\n\nnew\n## Discussion\n\n(todo)\n"
    )
    page.write_text("# T\n\nold\n\n## Discussion\n\nmine\n\n\n")
    assert write_page(page, ["# T", "", "newer", ""]) == "# T\n\nnewer\n\n## Discussion\n\nmine\n"
    assert page.read_text().endswith("mine\n")


def _committed_sweep() -> SweepResult:
    runs = pd.read_csv(IFAC / "sweep_out" / "runs.csv")
    for c in ("methods", "d_amplitude"):
        runs[c] = runs[c].map(ast.literal_eval)
    runs["reason"] = runs["reason"].fillna("").astype(str)
    return SweepResult(runs, ("methods", "d_amplitude", "outlier_prob", "theta2x", "theta2v", "eps"))


def test_make_sweep_writes_the_committed_sweep_md_again(tmp_path, monkeypatch, capsys):
    pytest.importorskip("matplotlib")
    for f in ("make_sweep.py", "sweep.toml", "sweep.md"):
        shutil.copy(IFAC / f, tmp_path / f)
    (tmp_path / "figures").mkdir()
    result = _committed_sweep()
    monkeypatch.setattr(report, "timed_sweep", lambda cfg, **kw: (result, SweepTiming(1.0, 1.0, 0.0, 0.0)))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    spec = importlib.util.spec_from_file_location("make_sweep_copy", tmp_path / "make_sweep.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    committed = (IFAC / "sweep.md").read_text()
    timing = next(line for line in committed.splitlines() if line.startswith("Computed in"))
    assert mod.main(["--timing", timing]) == 0
    capsys.readouterr()
    assert (tmp_path / "sweep.md").read_text() == committed
    assert {p.name for p in (tmp_path / "figures").iterdir()} == {
        "sweep_amplitude.png",
        "sweep_theta_drise.png",
        "sweep_theta_dre.png",
    }
