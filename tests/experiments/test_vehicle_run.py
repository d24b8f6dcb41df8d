"""The vehicle experiment's Monte Carlo on the batched closed loop: the scalar oracle, run
independence, per-loop failures and the outputs that regenerate the table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drise_opt.experiments.metrics import loop_rmse
from drise_opt.experiments.protocol import mean_ci95
from drise_opt.experiments.vehicle import VehicleExperiment
from drise_opt.experiments.vehicle_outputs import load_experiment, summary_from_folder
from drise_opt.experiments.vehicle_report import write_outputs
from drise_opt.experiments.vehicle_run import draw_run_noise, run_experiment, scalar_plant
from drise_opt.sim.batch_loop import BatchMeasurementOnly, simulate_batch
from drise_opt.sim.batch_plant import BatchPlant
from drise_opt.sim.closed_loop import simulate
from drise_opt.sim.controllers import PurePursuitPI
from drise_opt.sim.reference import default_reference

CFG = VehicleExperiment(steps=120)
COMPS = ("p_x", "p_y", "psi", "v")


@pytest.fixture(scope="module")
def batch12():
    return run_experiment(CFG, runs=12, seed=3, keep_runs=[5])


def per(res, name):
    """``{method: per-run values of name}`` of an ExperimentRun."""
    return {m: res.metric(m, name) for m in res.methods}


# -- closed loop -----------------------------------------------------------------------------------
def test_batched_loop_reproduces_scalar_loop_with_the_same_plant(batch12):
    ref = default_reference()
    x0 = ref.initial_state()
    facs = CFG.estimator_factories(x0)
    for m in CFG.methods:
        res = simulate(
            scalar_plant(CFG),
            PurePursuitPI(dt=CFG.dt),
            facs[m](),
            reference=ref,
            x0=x0,
            steps=CFG.steps,
            dt=CFG.dt,
            noise=draw_run_noise(CFG, 3, 5),
            x_hat0=x0,
        )
        s = loop_rmse(res)
        assert abs(s.state - per(batch12, "rmse_x")[m][5]) < 1e-9
        np.testing.assert_allclose(
            s.state_components, [per(batch12, f"rmse_{c}")[m][5] for c in COMPS], rtol=0, atol=1e-9
        )
        if np.isfinite(s.input):
            assert abs(s.input - per(batch12, "rmse_d")[m][5]) < 1e-9
        else:
            assert np.isnan(per(batch12, "rmse_d")[m][5])
        ex = batch12.extras.examples[(m, 5)]
        np.testing.assert_allclose(ex.x_hat, res.x_hat, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ex.x_plant, res.x_plant, rtol=0, atol=1e-9)
        ct = np.sqrt(np.mean(ref.cross_track_errors(res.x[:, :2]) ** 2))
        assert abs(ct - per(batch12, "cross_track_rms")[m][5]) < 1e-9


def test_run_alone_equals_run_in_batch(batch12):
    for r in (0, 7, 11):
        alone = run_experiment(CFG, runs=[r], seed=3)
        for m in CFG.methods:
            assert abs(per(alone, "rmse_x")[m][0] - per(batch12, "rmse_x")[m][r]) < 1e-9
            a, b = per(alone, "rmse_d")[m][0], per(batch12, "rmse_d")[m][r]
            assert (np.isnan(a) and np.isnan(b)) or abs(a - b) < 1e-9


def test_workers_and_run_ranges_merge_by_run_index(batch12):
    split = run_experiment(CFG, runs=range(4, 12), seed=3, workers=2)
    assert split.extras.runs.tolist() == list(range(4, 12))
    for m in CFG.methods:
        np.testing.assert_allclose(per(split, "rmse_x")[m], per(batch12, "rmse_x")[m][4:], rtol=0, atol=1e-9)


class _FailsTrial:
    """Wraps a batched estimator; trial ``j`` fails at step ``k`` (as a recorded numerical failure)."""

    def __init__(self, est, j, k):
        self.est, self.j, self.k = est, j, k
        self.failed_step = np.full(2, -1)
        self.failure = np.full(2, "", dtype=object)

    def step(self, y, u, *, on_failure="record"):
        out = self.est.step(y, u, on_failure=on_failure)
        if self.est.k >= self.k:
            out.x[self.j] = np.nan
            if self.failed_step[self.j] < 0:
                self.failed_step[self.j], self.failure[self.j] = self.est.k, "NumericalError: injected"
        return out


def test_failure_of_one_loop_is_recorded_and_does_not_touch_the_others():
    ref = default_reference()
    x0 = ref.initial_state()
    noises = [draw_run_noise(CFG, 1, r) for r in range(2)]

    def run(inject):
        ests = {m: CFG.estimator_factories(np.tile(x0, (2, 1)))[m]() for m in ("DRISE", "KF")}
        if inject:
            ests["KF"] = _FailsTrial(ests["KF"], 1, 30)
        ests["measurement only"] = BatchMeasurementOnly(2)
        return simulate_batch(
            BatchPlant(jit=False), PurePursuitPI(dt=CFG.dt), ests, reference=ref, x0=x0, noises=noises, dt=CFG.dt
        )

    a, b = run(False), run(True)
    assert b.failed_step.tolist() == [[-1, -1], [-1, 30], [-1, -1]]
    assert "injected" in b.failure[1, 1]
    assert np.isnan(b.state_rmse[1, 1]) and np.isnan(b.x_error_norm[1, 1, 31:]).all()
    mask = np.ones((3, 2), dtype=bool)
    mask[1, 1] = False
    np.testing.assert_array_equal(a.state_rmse[mask], b.state_rmse[mask])


# -- outputs ---------------------------------------------------------------------------------------
def test_outputs_regenerate_the_table(batch12, tmp_path):
    paths = write_outputs(batch12, tmp_path)
    names = {p.name for p in paths}
    assert {"runs.csv", "config.json", "table.csv", "fig2_state_errors.png"} <= names
    conf = json.loads((tmp_path / "config.json").read_text())
    assert conf["seed"] == 3 and conf["runs"] == list(range(12)) and "numpy" in conf["versions"]
    cfg, seed, per_run = load_experiment(tmp_path)
    from dataclasses import fields

    for f in fields(VehicleExperiment):
        np.testing.assert_array_equal(np.asarray(getattr(cfg, f.name)), np.asarray(getattr(CFG, f.name)))
    assert seed == 3
    np.testing.assert_array_equal(per_run["DRISE"]["rmse_x"], per(batch12, "rmse_x")["DRISE"])
    rows = {r.method: r for r in summary_from_folder(tmp_path)}
    for r in batch12.summary():
        assert abs(rows[r.method].rmse_x_mean - r.rmse_x_mean) < 1e-12
        assert abs(rows[r.method].rmse_x_ci95 - r.rmse_x_ci95) < 1e-12
        assert rows[r.method].runs_ok == r.runs_ok == 12


def test_mean_ci95_against_the_t_quantile():
    # n = 4, s = sqrt(5/3), t_{0.975, 3} = 3.182446305284263
    mean, half, n = mean_ci95(np.array([1.0, 2.0, 3.0, 4.0, np.nan]))
    assert (mean, n) == (2.5, 4)
    assert abs(half - 3.182446305284263 * np.sqrt(5.0 / 3.0) / 2.0) < 1e-12


def test_cli_reproduce_new_options(tmp_path):
    from drise_opt.cli import main

    assert (
        main(
            [
                "reproduce",
                "--runs",
                "2",
                "--steps",
                "30",
                "--theta2x",
                "1.1",
                "--theta2v",
                "1.05",
                "--eps",
                "0.1",
                "--first-run",
                "3",
                "--no-progress",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    conf = json.loads((tmp_path / "config.json").read_text())
    assert conf["runs"] == [3, 4]
    assert (conf["experiment"]["theta2x"], conf["experiment"]["theta2v"], conf["experiment"]["eps"]) == (1.1, 1.05, 0.1)
    with pytest.raises(SystemExit):
        main(["reproduce", "--runs", "1", "--steps", "30", "--theta2x", "0.5", "--out", str(tmp_path)])


def test_cli_reproduce_d_amplitude(tmp_path, capsys):
    from drise_opt.cli import main

    assert (
        main(
            [
                "reproduce",
                "--runs",
                "1",
                "--steps",
                "30",
                "--d-amplitude",
                "0.1",
                "2",
                "--no-progress",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "config.json").read_text())["experiment"]["d_amplitude"] == [0.1, 2.0]
    for argv, needle in (
        (["--d-amplitude", "0.1", "2", "--paper-input"], "not both"),
        (["--d-amplitude", "-0.1", "2"], "non-negative"),
    ):
        with pytest.raises(SystemExit) as ei:
            main(["reproduce", "--runs", "1", "--steps", "30", "--out", str(tmp_path)] + argv)
        assert ei.value.code == 2 and needle in capsys.readouterr().err
