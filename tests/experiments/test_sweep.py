"""Sweeps give the same table serially, on a process pool, on a Dask LocalCluster and with any
chunking; they resume from a store; failing points are rows; a foreign store is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from drise_opt.errors import ParameterRangeError
from drise_opt.experiments import LinearExperiment, LinearScenario, StoreMismatchError, sweep

BASE = LinearScenario(steps=60)
GRID = {"theta2x": [1.0, 1.05, 1.2], "eps": [0.0, 0.05, 0.1]}
RUNS = 20


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Equal to 1e-12 (a batch of another size may round one last bit differently in BLAS)."""
    pd.testing.assert_frame_equal(
        a.reset_index(drop=True), b.reset_index(drop=True), check_exact=False, rtol=1e-12, atol=0.0
    )


@pytest.fixture(scope="module")
def serial():
    return sweep(LinearExperiment(), GRID, runs=RUNS, seed=3, base=BASE)


def test_tidy_table_with_numeric_parameter_columns(serial):
    t = serial.runs
    assert len(t) == 9 * 5 * RUNS and serial.parameters == ("theta2x", "eps")
    assert t["theta2x"].dtype.kind == "f" and t["eps"].dtype.kind == "f"
    assert set(t["method"]) == {"DRISE", "ISE", "DRE", "KF", "measurement only"}
    s = serial.summary()
    assert len(s) == 9 * 5 and (s["runs_ok"] + s["runs_failed"] == RUNS).all()
    row = s[(s.theta2x == 1.05) & (s.eps == 0.05) & (s.method == "DRISE")].iloc[0]
    v = t[(t.theta2x == 1.05) & (t.eps == 0.05) & (t.method == "DRISE")]["rmse_x"].to_numpy()
    assert row["rmse_x_mean"] == pytest.approx(v.mean()) and row["rmse_x_ci95"] > 0


def test_run_r_is_the_same_alone_and_at_every_point(serial):
    """Run r's numbers depend on (seed, r) only: run 7 alone equals run 7 of the 20-run sweep."""
    one = LinearExperiment().run(dataclasses.replace(BASE, theta2x=1.2, eps=0.1), range(7, 8), 3)
    t = serial.runs
    sel = t[(t.theta2x == 1.2) & (t.eps == 0.1) & (t.run == 7)].set_index("method")["rmse_x"]
    for _, r in one.iterrows():
        assert sel[r["method"]] == pytest.approx(r["rmse_x"], rel=1e-12)


def test_same_table_with_other_chunks_and_a_process_pool(serial):
    _same(sweep(LinearExperiment(), GRID, runs=RUNS, seed=3, base=BASE, chunk_runs=7).runs, serial.runs)
    _same(sweep(LinearExperiment(), GRID, runs=RUNS, seed=3, base=BASE, n_jobs=2, chunk_runs=5).runs, serial.runs)


def test_same_table_on_a_dask_local_cluster(serial):
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        res = sweep(LinearExperiment(), GRID, runs=RUNS, seed=3, base=BASE, scheduler=client, chunk_runs=10)
    _same(res.runs, serial.runs)


class _Interrupting(LinearExperiment):
    """Stops the sweep (as a kill would) at its ``stop_at``-th chunk."""

    def __init__(self, stop_at: int):
        object.__setattr__(self, "calls", [0])
        object.__setattr__(self, "stop_at", stop_at)

    def run(self, config, runs, seed):
        self.calls[0] += 1
        if self.calls[0] == self.stop_at:
            raise KeyboardInterrupt("stopped midway")
        return super().run(config, runs, seed)


def test_an_interrupted_sweep_resumes_from_its_store(serial, tmp_path):
    store = tmp_path / "store"
    with pytest.raises(KeyboardInterrupt):
        sweep(_Interrupting(stop_at=5), GRID, runs=RUNS, seed=3, base=BASE, store=str(store), chunk_runs=10)
    written = sorted(p.name for p in store.glob("p*_r*"))
    assert len(written) == 4  # the four chunks before the interruption
    again = _Interrupting(stop_at=10**9)
    res = sweep(again, GRID, runs=RUNS, seed=3, base=BASE, store=str(store), chunk_runs=10)
    assert again.calls[0] == 18 - 4  # only what was not done
    _same(res.runs, serial.runs)
    with pytest.raises(StoreMismatchError, match="holds a different sweep"):
        sweep(LinearExperiment(), {"theta2x": [1.0, 1.3]}, runs=RUNS, seed=3, base=BASE, store=str(store))
    with pytest.raises(StoreMismatchError, match="holds a different sweep"):
        sweep(LinearExperiment(), GRID, runs=RUNS, seed=4, base=BASE, store=str(store))


def test_a_failing_point_is_failed_rows_and_the_others_complete():
    """The paper form with theta2x < theta2v: DRISE's S_k is indefinite at that point."""
    res = sweep(
        LinearExperiment(),
        [{"theta2x": 1.0, "theta2v": 1.2}, {"theta2x": 1.1, "theta2v": 1.0}],
        runs=6,
        seed=0,
        base=BASE,
    )
    t = res.runs
    bad = t[(t.point == 0) & (t.method == "DRISE")]
    assert bad["failed"].all() and bad["reason"].str.contains("IndefiniteInnovationError").all()
    assert not t[t.point == 1]["failed"].any() and t[t.point == 1]["rmse_x"].notna().all()
    assert not t[(t.point == 0) & (t.method != "DRISE")]["failed"].any()
    s = res.summary()
    assert int(s[(s.point == 0) & (s.method == "DRISE")]["runs_failed"].iloc[0]) == 6


@pytest.mark.parametrize(
    "grid,match",
    [
        ({"theta9": [1.0]}, "grid field 'theta9' is not a setting of LinearScenario"),
        ({"theta2x": []}, "grid field 'theta2x' needs a non-empty list"),
        ({}, "grid must name at least one field"),
        ({"outlier_prob": [2.0]}, "not a valid LinearScenario"),
    ],
)
def test_bad_grids_are_refused_before_running(grid, match):
    with pytest.raises(ParameterRangeError, match=match):
        sweep(LinearExperiment(), grid, runs=2, base=BASE)


def test_xarray_view(serial):
    pytest.importorskip("xarray")
    da = serial.to_xarray("rmse_x")
    assert da.dims == ("theta2x", "eps", "method", "run") and da.shape == (3, 3, 5, RUNS)
    assert np.isfinite(da.sel(method="KF").values).all()


def test_the_vehicle_experiment_sweeps_through_the_batched_loop():
    from drise_opt.experiments import VehicleMonteCarlo, run

    exp = VehicleMonteCarlo()
    base = dataclasses.replace(exp.default_config(), steps=25)
    res = sweep(exp, {"theta2x": [1.02, 1.2]}, runs=3, seed=5, base=base, chunk_runs=2)
    t = res.runs
    assert len(t) == 2 * 3 * len(set(t["method"])) and not t["failed"].any()
    alone = run(dataclasses.replace(base, theta2x=1.2), runs=range(2, 3), seed=5)
    got = t[(t.theta2x == 1.2) & (t.run == 2) & (t.method == "DRISE")]["rmse_x"].iloc[0]
    assert got == pytest.approx(float(alone.metric("DRISE")[0]), rel=1e-9)


def test_a_vehicle_sweep_stores_and_resumes(tmp_path):
    """The vehicle config holds arrays (Q, R): its store manifest must still be written and matched."""
    from drise_opt.experiments import VehicleMonteCarlo

    class _Refuses(VehicleMonteCarlo):
        def run(self, config, runs, seed):
            raise AssertionError("a stored chunk was recomputed")

    base = dataclasses.replace(VehicleMonteCarlo().default_config(), steps=20, methods=("KF", "measurement only"))
    first = sweep(VehicleMonteCarlo(), {"outlier_prob": [0.0, 0.05]}, runs=2, seed=1, base=base, store=str(tmp_path))
    again = sweep(_Refuses(), {"outlier_prob": [0.0, 0.05]}, runs=2, seed=1, base=base, store=str(tmp_path))
    _same(again.runs, first.runs)
    with pytest.raises(StoreMismatchError):
        sweep(
            VehicleMonteCarlo(),
            {"outlier_prob": [0.0, 0.05]},
            runs=2,
            seed=1,
            base=dataclasses.replace(base, R=2 * base.R),
            store=str(tmp_path),
        )
