"""EstimationResult for notebooks: compact repr, HTML summary, dataframe / xarray views, and files
that keep the configuration and the version (old files still load)."""

from html.parser import HTMLParser

import numpy as np
import pytest

import drise_opt
from drise_opt import DRISE, Contamination, EstimationResult, KalmanFilter, MomentSet, ParameterRangeError
from drise_opt.errors import ResultFileError
from drise_opt.experiments.linear import linear_target
from drise_opt.filters.result import RESULT_FIELDS, estimator_config


@pytest.fixture(scope="module")
def scenario():
    system = linear_target()
    Y = np.random.default_rng(3).normal(size=(400, system.l))
    return system, Y


@pytest.fixture(scope="module")
def drise_run(scenario):
    system, Y = scenario
    est = DRISE(
        system,
        np.zeros(system.n),
        np.eye(system.n),
        state_set=MomentSet(theta2=1.05),
        contamination=Contamination(eps=0.05),
    )
    return est, est.run(Y)


@pytest.fixture(scope="module")
def batched_run(scenario):
    """Two trials, the second fails at step 1 (paper form with theta2^x < theta2^v)."""
    system, Y = scenario
    est = DRISE(
        system,
        np.zeros(system.n),
        np.eye(system.n),
        noise_set=MomentSet(theta2=np.array([1.0, 1.3])),
        contamination=Contamination(eps=0.05),
    )
    return est, est.run(Y[:30], on_failure="record")


# -- repr ------------------------------------------------------------------------------------------
def test_repr_of_a_400_step_result_is_one_short_line(drise_run):
    _, res = drise_run
    text = repr(res)
    assert len(text) < 300 and "\n" not in text and "array(" not in text
    assert text.startswith("EstimationResult(method='DRISE', N=400, x=(400, 4), P=(400, 4, 4), d=(400, 2)")
    assert text.endswith("failures=none)")


def test_repr_of_a_batch_names_the_trials_and_the_first_failure(batched_run):
    _, res = batched_run
    text = repr(res)
    assert "B=2, N=30" in text and "failures=1/2 (first: trial 1 at step 1: IndefiniteInnovationError" in text
    assert len(text) < 400
    one = repr(res.trial(1))
    assert "failures=at step 1: IndefiniteInnovationError" in one


class _Cells(HTMLParser):
    def __init__(self):
        super().__init__()
        self.cells, self.tags = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)

    def handle_data(self, data):
        self.cells.append(data)


def test_html_summary_lists_every_kept_field_with_its_shape(drise_run, batched_run):
    _, res = drise_run
    parser = _Cells()
    parser.feed(res._repr_html_())
    assert parser.tags[0] == "table" and parser.tags.count("tr") == 4 + 1 + len(RESULT_FIELDS)
    for name in RESULT_FIELDS:
        i = parser.cells.index(name)
        assert parser.cells[i + 1] == str(getattr(res, name).shape)
    _, bres = batched_run
    parser = _Cells()
    parser.feed(bres.with_config({"note": "<b>"})._repr_html_())
    assert "2" in parser.cells and any("1/2" in c for c in parser.cells)
    assert "<b>" not in bres.with_config({"note": "<b>"})._repr_html_()  # escaped


# -- dataframe / xarray ------------------------------------------------------------------------------
def test_dataframe_is_tidy_and_matches_the_arrays(batched_run):
    _, res = batched_run
    df = res.to_dataframe()
    B, N = 2, res.n_steps
    assert len(df) == B * N and list(df.columns[:3]) == ["trial", "step", "failed"]
    assert df.groupby("trial").size().tolist() == [N, N] and df["step"].min() == 1 and df["step"].max() == N
    rng = np.random.default_rng(0)
    for _ in range(20):
        b, i, j = int(rng.integers(B)), int(rng.integers(N)), int(rng.integers(4))
        row = df[(df.trial == b) & (df.step == i + 1)].iloc[0]
        np.testing.assert_array_equal(row[f"x_{j}"], res.x[b, i, j])
        np.testing.assert_array_equal(row[f"P_{j}{j}"], res.P[b, i, j, j])
        np.testing.assert_array_equal(row["S_rank"], res.S_rank[b, i])
    for j in range(2):
        np.testing.assert_array_equal(df[df.trial == 0][f"d_{j}"].to_numpy(), res.d[0, :, j])
    # the failed flag is the invariant of a recorded failure: rows from failed_step on are NaN
    np.testing.assert_array_equal(df["failed"].to_numpy(), np.isnan(res.x).all(axis=-1).reshape(-1))
    assert not df[df.trial == 0]["failed"].any()


def test_dataframe_of_a_single_run_and_field_selection(drise_run):
    _, res = drise_run
    df = res.to_dataframe(fields=("x", "n_clipped"))
    assert list(df.columns) == ["trial", "step", "failed", "x_0", "x_1", "x_2", "x_3", "n_clipped"]
    assert (df.trial == 0).all() and len(df) == 400
    np.testing.assert_array_equal(df[["x_0", "x_1", "x_2", "x_3"]].to_numpy(), res.x)
    with pytest.raises(ParameterRangeError, match=r"fields must name fields this result kept .* got \['y'\]"):
        res.to_dataframe(fields=["y"])


def test_dataframe_of_a_result_with_few_fields_kept(scenario):
    system, Y = scenario
    res = DRISE(system, np.zeros(4), np.eye(4)).run(Y[:10], keep=("d",))
    df = res.to_dataframe()
    assert list(df.columns) == ["trial", "step", "failed", "d_0", "d_1"]
    with pytest.raises(ParameterRangeError, match="fields"):
        res.to_dataframe(fields="x")


def test_xarray_has_named_dimensions_and_the_same_values(batched_run):
    pytest.importorskip("xarray")
    est, res = batched_run
    ds = res.with_config(est).to_xarray()
    assert ds["x"].dims == ("trial", "step", "state") and ds["P"].dims == ("trial", "step", "state", "state_col")
    assert ds["d"].dims == ("trial", "step", "input") and ds["S_min_eig"].dims == ("trial", "step")
    np.testing.assert_array_equal(ds["x"].sel(trial=0, step=5).values, res.x[0, 4])
    np.testing.assert_array_equal(ds["Pd"].values, res.Pd)
    assert ds["failed_step"].values.tolist() == [-1, 1]
    assert ds.attrs["method"] == "DRISE" and '"theta2v": [1.0, 1.3]' in ds.attrs["config"]
    single = res.trial(0).to_xarray(fields=["x"])
    assert single["x"].dims == ("step", "state") and set(single.data_vars) == {"x", "failed_step", "failure"}


# -- configuration and version in files ------------------------------------------------------------
def test_save_keeps_the_configuration_and_the_version(tmp_path, drise_run):
    est, res = drise_run
    path = tmp_path / "r.npz"
    res.save(path, estimator=est)
    back = EstimationResult.load(path)
    assert back.version == drise_opt.__version__
    assert back.config == estimator_config(est)
    assert back.config["estimator"] == "DRISE" and back.config["system"] == {"n": 4, "l": 4, "m": 0, "p": 2}
    prm = back.config["parameters"]
    assert prm["theta2x"] == 1.05 and prm["form"] == "paper" and prm["K"] == pytest.approx(1.3983771, rel=1e-6)
    assert "MomentSet(theta1=1.0, theta2=1.05" in back.config["sets"]["state_set"]
    for name in RESULT_FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    # the version and config are plain strings in the file (readable without pickle)
    with np.load(path, allow_pickle=False) as z:
        assert str(z["drise_opt_version"]) == drise_opt.__version__ and "theta2x" in str(z["config_json"])
    # a loaded result saved again keeps its configuration
    back.save(tmp_path / "again.npz")
    assert EstimationResult.load(tmp_path / "again.npz").config == back.config


def test_per_trial_parameters_and_infinite_K_survive_the_file(tmp_path, batched_run, scenario):
    est, res = batched_run
    res.save(tmp_path / "b.npz", estimator=est)
    back = EstimationResult.load(tmp_path / "b.npz")
    assert back.config["parameters"]["theta2v"] == [1.0, 1.3] and back.config["batch_size"] == 2
    assert back.trial(1).config == back.config and back.failure[1].startswith("IndefiniteInnovationError")
    system, Y = scenario
    kf = DRISE(system, np.zeros(4), np.eye(4))  # eps = 0: K = inf
    kf.run(Y[:5]).save(tmp_path / "k.npz", estimator=kf)
    assert EstimationResult.load(tmp_path / "k.npz").config["parameters"]["K"] == np.inf


def test_an_old_file_without_configuration_or_version_still_loads(tmp_path, drise_run):
    _, res = drise_run
    old = {k: v for k, v in res.to_dict().items() if v is not None}  # what save() wrote before
    old["method"] = np.asarray("DRISE")
    old.pop("failed_step")
    old.pop("failure")  # files from before the per-trial status
    np.savez(tmp_path / "old.npz", **old)
    back = EstimationResult.load(tmp_path / "old.npz")
    assert back.config is None and back.version is None and int(back.failed_step) == -1
    np.testing.assert_array_equal(back.x, res.x)
    assert "failures=none" in repr(back)


def test_a_broken_configuration_is_a_result_file_error(tmp_path, drise_run):
    _, res = drise_run
    d = {k: v for k, v in res.to_dict().items() if v is not None}
    d["method"] = np.asarray("DRISE")
    d["config_json"] = np.asarray("{not json")
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(ResultFileError, match="not a readable saved EstimationResult"):
        EstimationResult.load(tmp_path / "bad.npz")


def test_with_config_and_its_argument_checks(drise_run, scenario):
    est, res = drise_run
    tagged = res.with_config({"seed": np.int64(4), "grid": np.array([1.0, 2.0])})
    assert tagged.config == {"seed": 4, "grid": [1.0, 2.0]} and tagged.x is res.x and res.config is None
    assert "configuration" in tagged._repr_html_()
    assert res.with_config(est).config["method"] == "DRISE"
    system, _ = scenario
    assert estimator_config(KalmanFilter(system, np.zeros(4), np.eye(4)))["parameters"] == {}
    kw = {f: getattr(res, f) for f in RESULT_FIELDS}
    with pytest.raises(ParameterRangeError, match="config must be a mapping or None, got int"):
        EstimationResult("DRISE", failed_step=res.failed_step, failure=res.failure, config=5, **kw)
    with pytest.raises(ParameterRangeError, match="version must be a str or None, got float"):
        EstimationResult("DRISE", failed_step=res.failed_step, failure=res.failure, version=0.1, **kw)
    assert "config" not in res.to_dict() and "version" not in res.to_dict()
