"""The paper's experiment: one command writes the table and figures; runs are reproducible."""

import csv
import math

import numpy as np
import pytest

from drise_opt.cli import main
from drise_opt.errors import ParameterRangeError
from drise_opt.experiments import run
from drise_opt.experiments.vehicle import METHODS, VehicleExperiment
from drise_opt.experiments.vehicle_report import format_table, table_markdown, table_rows
from drise_opt.experiments.vehicle_run import examples


@pytest.fixture(scope="module")
def short():
    return run(VehicleExperiment(steps=120), runs=2, seed=4)


def test_summary_has_every_method_and_finite_numbers(short):
    rows = short.summary()
    assert [r.method for r in rows] == list(METHODS)
    for r in rows:
        assert r.runs_ok == 2 and r.runs_failed == 0
        assert math.isfinite(r.rmse_x_mean) and r.rmse_x_mean > 0
        assert math.isfinite(r.rmse_d_mean) == (r.method in ("DRISE", "ISE"))
        # the summary is the per-run table's: mean and Student-t half-width of its two runs
        v = short.metric(r.method, "rmse_x")
        t975 = 12.706204736174707  # Student-t 97.5 % quantile, 1 degree of freedom
        assert r.rmse_x_mean == np.mean(v) and abs(r.rmse_x_ci95 - t975 * np.std(v, ddof=1) / np.sqrt(2)) < 1e-12
    assert [t["method"] for t in table_rows(short)] == list(METHODS)
    txt = format_table(short)
    assert "14.21" in txt and "DRISE" in txt
    assert table_markdown(short).count("\n") == 2 + len(METHODS)


def test_runs_are_reproducible_from_the_seed(short):
    again = run(VehicleExperiment(steps=120), runs=2, seed=4)
    for m in METHODS:
        np.testing.assert_array_equal(again.metric(m), short.metric(m))
    other = run(VehicleExperiment(steps=120), runs=2, seed=5)
    assert not np.array_equal(other.metric("KF"), short.metric("KF"))


def test_all_estimators_see_the_same_noise(short):
    ex = examples(short)
    y_minus_x = {m: r.y - r.x for m, r in ex.items()}  # measurement noise (states differ per loop)
    ref = y_minus_x["KF"]
    for m, v in y_minus_x.items():
        np.testing.assert_allclose(v, ref, atol=1e-12, err_msg=m)
    for m, r in ex.items():
        np.testing.assert_array_equal(r.d, ex["KF"].d)


def test_reproduce_command_writes_table_and_figures(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(
        [
            "reproduce",
            "--out",
            str(out),
            "--runs",
            "1",
            "--steps",
            "80",
            "--no-progress",
            "--outliers",
            "0.05",
            "--with-clipped-input",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "RMSE(x)" in printed
    names = {p.name for p in out.iterdir()}
    for stem in ("fig2_state_errors", "fig3_trajectories", "fig4_input_errors", "fig5_covariance_traces"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
        assert (out / f"{stem}.png").stat().st_size > 5000
    with open(out / "table.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["method"] for r in rows] == list(METHODS) + ["DRISE (clip d)"]
    for r in rows:
        assert math.isfinite(float(r["rmse_x_mean"]))
    assert "| DRISE |" in (out / "table.md").read_text()


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["reproduce", "--plant", "carla"], "invalid choice"),
        (["reproduce", "--runs", "-1"], "expected a positive integer"),
        (["reproduce", "--runs", "0"], "expected a positive integer"),
        (["reproduce", "--out", "/proc/no/such/dir"], "not a writable directory"),
    ],
)
def test_bad_reproduce_options_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as ei:
        main(argv)
    assert ei.value.code == 2
    assert needle in capsys.readouterr().err


def test_bad_experiment_settings_raise():
    with pytest.raises(ParameterRangeError, match="plant must be one of"):
        VehicleExperiment(plant="carla")
    with pytest.raises(ParameterRangeError, match="theta2"):
        VehicleExperiment(theta2x=0.5)
    with pytest.raises(ParameterRangeError, match="unknown methods"):
        VehicleExperiment(methods=("UKF",))


def test_a_vehicle_sweep_reports_the_indefinite_paper_form():
    """theta2x < theta2v: the paper form's S_k is indefinite (failed rows with the reason), the
    consistent form runs, and DRE at the same point is unaffected."""
    from drise_opt.experiments import VehicleMonteCarlo, sweep

    base = VehicleExperiment(steps=40, methods=("DRISE", "DRE"), theta2x=1.0, theta2v=1.5)
    res = sweep(VehicleMonteCarlo(), {"form": ["paper", "consistent"]}, runs=2, seed=0, base=base)
    t = res.runs
    bad = t[(t.form == "paper") & (t.method == "DRISE")]
    assert bad["failed"].all() and bad["reason"].str.contains("IndefiniteInnovationError").all()
    assert bad["rmse_x"].isna().all()
    assert not t[t.form == "consistent"]["failed"].any() and t[t.form == "consistent"]["rmse_x"].notna().all()
    assert not t[(t.form == "paper") & (t.method == "DRE")]["failed"].any()
    s = res.summary()
    assert s[(s.form == "paper") & (s.method == "DRISE")]["runs_failed"].iloc[0] == 2


def test_reproduce_takes_estimators_by_name(tmp_path, capsys):
    out = tmp_path / "rep"
    assert (
        main(
            [
                "reproduce",
                "--out",
                str(out),
                "--runs",
                "1",
                "--steps",
                "30",
                "--no-progress",
                "--methods",
                "KF",
                "WKF",
                "KL-DRISE",
                "--radius",
                "0.2",
                "--tolerance",
                "0.05",
            ]
        )
        == 0
    )
    with open(out / "table.csv") as fh:
        assert [r["method"] for r in csv.DictReader(fh)] == ["KF", "WKF", "KL-DRISE"]
    import json

    conf = json.loads((out / "config.json").read_text())["experiment"]
    assert (conf["radius"], conf["tolerance"]) == (0.2, 0.05)
    capsys.readouterr()
    with pytest.raises(SystemExit) as ei:
        main(["reproduce", "--out", str(out), "--runs", "1", "--methods", "UKF"])
    assert ei.value.code == 2 and "unknown methods ['UKF']" in capsys.readouterr().err
