"""The experiment protocol: run(config) dispatch, (seed, run) seeding, the typed summary row."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from drise_opt.errors import ParameterRangeError
from drise_opt.experiments import ExperimentRun, LinearScenario, SummaryRow, WangYeConfig, run, summarize
from drise_opt.experiments import wang_ye as wy
from drise_opt.experiments.protocol import episode_seed, mean_ci95, rmse, run_ids, run_rng


def test_run_dispatches_on_the_config_type():
    with pytest.raises(TypeError, match="config must be one of LinearScenario, VehicleExperiment, WangYeConfig"):
        run(object(), runs=2)
    res = run(LinearScenario(steps=30), runs=[4, 9], seed=2)
    assert isinstance(res, ExperimentRun) and res.experiment == "linear"
    assert res.run_indices.tolist() == [4, 9] and res.methods == LinearScenario().methods


def test_linear_runs_depend_on_seed_and_run_only():
    """Run 9 alone equals run 9 of a batch of ten, and it is drawn from run_rng(seed, 9)."""
    sc = LinearScenario(steps=30)
    alone = run(sc, runs=[9], seed=2)
    batch = run(sc, runs=10, seed=2)
    for m in alone.methods:
        assert alone.metric(m)[0] == pytest.approx(batch.metric(m)[9], rel=1e-12)
    from drise_opt.experiments.linear import simulate_linear

    X, Y, _ = simulate_linear(sc, run_rng(2, 9))
    assert alone.metric("measurement only")[0] == pytest.approx(float(rmse(Y - X)), rel=1e-15)


def test_wang_ye_under_the_protocol_keeps_the_published_seeding():
    res = run(WangYeConfig.from_case("alpha=0, 5% outliers", T=200), runs=3, seed=5)
    for r in range(3):
        ep = wy.simulate_episode(episode_seed(5, r), alpha=0.0, outlier_prob=0.05, T=200)
        ref = wy.episode_rmse(ep)
        for m in wy.METHODS:
            assert res.metric(m)[r] == ref[m]
    assert episode_seed(5, 3) == 8
    with pytest.raises(ParameterRangeError, match="case must be one of"):
        WangYeConfig.from_case("alpha=2")


def test_summary_row_against_hand_computed_statistics():
    t = pd.DataFrame(
        dict(
            run=[0, 1, 2, 3, 0, 1, 2, 3],
            method=["A"] * 4 + ["B"] * 4,
            rmse_x=[1.0, 2.0, 4.0, np.nan, 3.0, np.nan, np.nan, np.nan],
            rmse_d=[np.nan] * 4 + [0.5, np.nan, np.nan, np.nan],
            failed=[False, False, False, True, False, True, True, True],
            reason=[""] * 8,
            cross_track_rms=[0.1, 0.2, 0.3, np.nan, 1.0, np.nan, np.nan, np.nan],
        )
    )
    a, b = summarize(t)
    assert isinstance(a, SummaryRow) and (a.method, a.runs_ok, a.runs_failed) == ("A", 3, 1)
    s = np.std([1.0, 2.0, 4.0], ddof=1)
    assert a.rmse_x_mean == pytest.approx(7 / 3) and a.rmse_x_std == pytest.approx(s)
    assert a.rmse_x_ci95 == pytest.approx(4.302652729911275 * s / math.sqrt(3))  # t_{0.975, 2}
    assert math.isnan(a.rmse_d_mean) and a.mean("cross_track_rms") == pytest.approx(0.2)
    assert (b.runs_ok, b.runs_failed, b.rmse_x_mean, b.rmse_d_mean) == (1, 3, 3.0, 0.5)
    assert math.isnan(b.rmse_x_std) and math.isnan(b.rmse_x_ci95)  # one run: no spread
    assert a.as_dict()["cross_track_rms_mean"] == pytest.approx(0.2)
    with pytest.raises(ParameterRangeError, match="metric must be"):
        a.mean("nope")
    with pytest.raises(AttributeError):
        a.runs_ok = 4  # frozen


def test_mean_ci95_rmse_and_run_ids():
    mean, half, n = mean_ci95([1.0, 2.0, 3.0, 4.0, np.nan])
    assert (mean, n) == (2.5, 4) and abs(half - 3.182446305284263 * np.sqrt(5.0 / 3.0) / 2.0) < 1e-12
    assert math.isnan(mean_ci95([np.nan])[0]) and math.isnan(mean_ci95([1.0])[1])
    e = np.array([[[3.0, 4.0], [0.0, 0.0]], [[1.0, 0.0], [1.0, 0.0]]])
    np.testing.assert_allclose(rmse(e), [np.sqrt(12.5), 1.0])
    assert run_ids(3).tolist() == [0, 1, 2] and run_ids(range(5, 7)).tolist() == [5, 6]
    for bad in (0, [1, 1], [-1], "ab", []):
        with pytest.raises(ParameterRangeError, match="runs must be"):
            run_ids(bad)
