"""The regime map: per-cell winners, paired ratios with their intervals, failed and exploded runs;
the map's batched cells equal their runs one at a time; its figure."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drise_opt.errors import ParameterRangeError
from drise_opt.experiments import LinearExperiment, LinearScenario, sweep
from drise_opt.experiments.linear import simulate_linear, simulate_linear_batch
from drise_opt.experiments.protocol import mean_ci95, run_rng
from drise_opt.experiments.regime import ratio_ci95, regime_cells, winners

KEYS = ("d_amplitude", "outlier_prob", "outlier_size")
ROOT = Path(__file__).resolve().parents[2]


def test_ratio_ci95_reductions():
    q, h, n = ratio_ci95([2.0, 4.0, 6.0], [1.0, 2.0, 3.0])  # a = 2 b exactly: no spread of a - q b
    assert (q, h, n) == (2.0, 0.0, 3)
    q, h, n = ratio_ci95([1.0, np.nan, 3.0], [1.0, 2.0, 1.0])  # a non-finite pair is dropped
    assert n == 2 and q == 2.0
    with pytest.raises(ParameterRangeError, match="paired"):
        ratio_ci95([1.0, 2.0], [1.0])


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.floats(0.5, 3.0), st.floats(0.01, 0.3), st.integers(0, 2**31 - 1))
def test_ratio_ci95_is_the_delta_method_and_agrees_with_a_paired_bootstrap(true_ratio, noise, seed):
    """The half-width equals t * sd(a - q b) / (sqrt(n) mean(b)) (written out here), and a paired
    percentile bootstrap of mean(a) / mean(b) -- a second, independent estimate of the same
    interval -- agrees with it to 25 % at n = 400."""
    from scipy.stats import t

    rng = np.random.default_rng(seed)
    b = rng.lognormal(0.0, 0.3, 400)
    a = true_ratio * b * rng.lognormal(0.0, noise, 400)
    q, h, n = ratio_ci95(a, b)
    assert q == pytest.approx(a.mean() / b.mean(), rel=1e-14)
    assert h == pytest.approx(t.ppf(0.975, n - 1) * np.std(a - q * b, ddof=1) / (math.sqrt(n) * b.mean()), rel=1e-12)
    idx = rng.integers(0, n, size=(2000, n))
    boot = a[idx].mean(axis=1) / b[idx].mean(axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    assert (hi - lo) / 2 == pytest.approx(h, rel=0.25)


def _cell_rows(amp, prob, size, values: dict[str, np.ndarray], failed: dict[str, set[int]] | None = None):
    failed = failed or {}
    return [
        dict(
            d_amplitude=amp,
            outlier_prob=prob,
            outlier_size=size,
            run=r,
            method=m,
            rmse_x=np.nan if r in failed.get(m, ()) else float(v[r]),
            failed=r in failed.get(m, ()),
        )
        for m, v in values.items()
        for r in range(len(v))
    ]


def _synthetic():
    rng = np.random.default_rng(1)
    base = rng.uniform(0.9, 1.1, 50)
    one = {
        "good": base,
        "close": 1.02 * base + rng.normal(0, 1e-3, 50),
        "far": 2.0 * base,
        "measurement only": 0.5 * base,  # excluded: never the best, never exploded
        "boom": np.where(np.arange(50) == 7, 50.0, 0.8 * base),
    }  # best mean without its one exploded run
    two = {"good": 1.5 * base, "close": base, "far": 3.0 * base, "measurement only": base, "boom": 4.0 * base}
    rows = _cell_rows((0.1, 2.0), 0.05, 10.0, one, failed={"far": {4, 9}})
    rows += _cell_rows((0.2, 4.0), 0.0, 10.0, two)
    return pd.DataFrame(rows), one


def test_regime_cells_best_ratio_failed_and_exploded():
    runs, one = _synthetic()
    cells = regime_cells(runs)
    c1 = cells[cells.outlier_prob == 0.05].set_index("method")
    assert c1.loc["boom", "runs_exploded"] == 1 and c1.loc["boom", "runs_failed"] == 0
    assert c1.loc["measurement only", "runs_exploded"] == 0
    assert c1.loc["far", "runs_failed"] == 2 and c1.loc["far", "runs_ok"] == 48
    assert (c1["best"] == "good").all() and c1.loc["good", "is_best"] and c1.loc["good", "ratio"] == 1.0
    # the ratio is over the runs both completed, paired (far's failed runs 4 and 9 drop out)
    keep = ~np.isin(np.arange(50), [4, 9])
    q, h, n = ratio_ci95(one["far"][keep], one["good"][keep])
    assert (c1.loc["far", "ratio"], c1.loc["far", "ratio_ci95"], c1.loc["far", "pairs"]) == (q, h, 48)
    assert c1.loc["close", "within5"] and not c1.loc["far", "within5"]
    d5, h5, _ = mean_ci95(one["close"] - 1.05 * one["good"])
    assert d5 + h5 < 0
    assert c1.loc["good", "mean"] == pytest.approx(one["good"].mean(), rel=1e-14)
    c2 = cells[cells.outlier_prob == 0.0].set_index("method")
    assert (c2["best"] == "close").all() and c2.loc["good", "ratio"] == pytest.approx(1.5, rel=1e-12)
    w = winners(cells).set_index("outlier_prob")
    assert w.loc[0.05, "best"] == "good" and w.loc[0.05, "runner_up"] == "close"
    assert w.loc[0.0, "runner_up"] == "good"  # the excluded baseline (also 1.0x) is never the runner-up


def test_regime_cells_refuses_bad_arguments():
    runs, _ = _synthetic()
    with pytest.raises(ParameterRangeError, match="metric"):
        regime_cells(runs, metric="rmse_q")
    with pytest.raises(ParameterRangeError, match="explode"):
        regime_cells(runs, explode=1.0)
    with pytest.raises(ParameterRangeError, match="columns"):
        regime_cells(runs.drop(columns=["outlier_size"]))


MAP = LinearScenario(
    steps=80,
    methods=(
        "PG-ISE",
        "DRISE",
        "DRISE (cons.)",
        "ISE",
        "DRE",
        "KF",
        "DRISE (clip d)",
        "WKF",
        "KLKF",
        "W-DRISE",
        "KL-DRISE",
        "measurement only",
    ),
    d_amplitude=(0.2, 4.0),
    outlier_prob=0.1,
    outlier_size=30.0,
)


def test_batched_simulation_equals_runs_one_at_a_time_to_the_bit():
    for sc in (MAP, LinearScenario(dt=0.37, d_amplitude=(0.05, 1.0), outlier_prob=0.0, steps=50)):
        one = [simulate_linear(sc, run_rng(4, r)) for r in range(9)]
        batch = simulate_linear_batch(sc, (run_rng(4, r) for r in range(9)))
        for k in range(3):
            assert np.array_equal(np.stack([o[k] for o in one]), batch[k])
    with pytest.raises(ParameterRangeError, match="rngs"):
        simulate_linear_batch(MAP, [])


def test_a_batched_cell_equals_its_runs_one_at_a_time():
    """Every estimator of the map runs once over the whole cell; the same runs one at a time give
    the same table to 1e-12 (a batch may round a last bit differently in BLAS)."""
    ex = LinearExperiment()
    batch = ex.run(MAP, range(6), 2)
    alone = pd.concat([ex.run(MAP, [r], 2) for r in range(6)]).sort_values(["method", "run"], kind="stable")
    batch = batch.sort_values(["method", "run"], kind="stable")
    assert set(batch.method) == set(MAP.methods) and not batch.failed.any()
    pd.testing.assert_frame_equal(
        batch.reset_index(drop=True), alone.reset_index(drop=True), check_exact=False, rtol=1e-12, atol=0.0
    )


def test_cells_in_parallel_equal_the_serial_map():
    grid = [
        {"d_amplitude": (0.05, 1.0), "outlier_prob": 0.0},
        {"d_amplitude": (0.2, 4.0), "outlier_prob": 0.05, "outlier_size": 10.0},
    ]
    base = LinearScenario(steps=60, methods=("PG-ISE", "DRISE (cons.)", "ISE", "measurement only"))
    serial = sweep(LinearExperiment(), grid, runs=8, seed=1, base=base, chunk_runs=8)
    par = sweep(LinearExperiment(), grid, runs=8, seed=1, base=base, chunk_runs=8, n_jobs=2)
    pd.testing.assert_frame_equal(serial.runs, par.runs, check_exact=False, rtol=1e-12, atol=0.0)
    a, b = regime_cells(serial.runs), regime_cells(par.runs)
    pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-12, atol=0.0)


def test_regime_map_figure():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from drise_opt.experiments.plots import regime_map

    runs, _ = _synthetic()
    fig = regime_map(regime_cells(runs), title="synthetic")
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert "best" in texts and any(t.startswith("good") for t in texts)  # the winner panel names it
    assert any("e1" in t for t in texts) and any("f2" in t for t in texts)
    assert len([ax for ax in fig.axes if ax.get_title()]) == 1 + 5  # winner panel + one per method


def test_drise_in_both_forms_by_name():
    """``DRISE (cons.)`` is DRISE in the consistent form whatever the config's form, on the linear
    system and on the vehicle's model (the extended class)."""
    from drise_opt.experiments.estimators import INPUT_ESTIMATORS, extended_estimators, linear_estimators
    from drise_opt.experiments.linear import P0, X0, linear_target
    from drise_opt.filters import DRISE, ExtendedDRISE
    from drise_opt.models import kinematic_bicycle

    assert "DRISE (cons.)" in INPUT_ESTIMATORS
    sc = LinearScenario(form="paper")
    est = linear_estimators(sc, ["DRISE (cons.)"])["DRISE (cons.)"](linear_target(sc), X0, P0)
    assert isinstance(est, DRISE) and est.form == "consistent"
    ext = extended_estimators(
        sc, ["DRISE (cons.)"], kinematic_bicycle(dt=0.05), np.eye(4), np.eye(4), np.zeros(4), np.eye(4)
    )["DRISE (cons.)"]()
    assert isinstance(ext, ExtendedDRISE) and ext._params["form"] == "consistent"


def test_a_vehicle_cell_in_one_batched_closed_loop_equals_its_runs_one_at_a_time():
    """The vehicle map's methods (each its own closed loop, all runs in lockstep) on a short horizon
    with outliers and the largest input: a run alone equals the same run in the batch to 1e-9
    (as ``test_vehicle_run.py`` checks for the paper's methods)."""
    from drise_opt.experiments import VehicleExperiment, VehicleMonteCarlo
    from drise_opt.experiments.config import load_sweep_config

    methods = load_sweep_config(ROOT / "papers" / "input_vs_outlier" / "map_vehicle.toml").base.methods
    cfg = VehicleExperiment(steps=60, methods=methods, d_amplitude=(0.2, 4.0), outlier_prob=0.1, outlier_size=30.0)
    ex = VehicleMonteCarlo()
    batch = ex.run(cfg, range(3), 5).sort_values(["method", "run"], kind="stable").reset_index(drop=True)
    alone = pd.concat([ex.run(cfg, [r], 5) for r in range(3)]).sort_values(["method", "run"], kind="stable")
    assert set(batch.method) == set(methods)
    pd.testing.assert_frame_equal(batch, alone.reset_index(drop=True), check_exact=False, rtol=1e-9, atol=1e-12)
