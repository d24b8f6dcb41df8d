"""``drise-opt sweep CONFIG.toml``: runs and writes the tables; bad configs exit 2 naming the field."""

import pandas as pd
import pytest

from drise_opt.cli import main
from drise_opt.experiments import LinearExperiment, sweep
from drise_opt.experiments.linear import LinearScenario
from drise_opt.experiments.plots import heatmap, lineplot

GOOD = """
experiment = "linear"
runs = 4
seed = 1
out = "{out}"
[base]
steps = 40
[grid]
theta2x = [1.0, 1.1]
eps = [0, 0.05]
"""


def test_sweep_command_writes_runs_and_summary(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text(GOOD.format(out=tmp_path / "out"))
    assert main(["sweep", str(cfg), "--no-progress"]) == 0
    runs = pd.read_csv(tmp_path / "out" / "runs.csv")
    summary = pd.read_csv(tmp_path / "out" / "summary.csv")
    assert len(runs) == 4 * 5 * 4 and len(summary) == 4 * 5
    ref = sweep(
        LinearExperiment(), {"theta2x": [1.0, 1.1], "eps": [0.0, 0.05]}, runs=4, seed=1, base=LinearScenario(steps=40)
    )
    assert runs["rmse_x"].to_numpy() == pytest.approx(ref.runs["rmse_x"].to_numpy(), rel=1e-12)
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize(
    "text,match",
    [
        ("runs = 2\n[grid]\ntheta9 = [1.0]\n", "grid.theta9 is not a setting of the linear experiment"),
        ('runs = 2\n[grid]\ntheta2x = ["a"]\n', "grid.theta2x must be float"),
        ("runs = 2\n[grid]\n", "grid is empty"),
        ("runs = 2\n[grid]\ntheta2x = []\n", "grid.theta2x must be a non-empty list"),
        ("runz = 2\n[grid]\ntheta2x = [1.0]\n", "unknown key 'runz'"),
        ('runs = "2"\n[grid]\ntheta2x = [1.0]\n', "runs must be an integer"),
        ('experiment = "car"\n[grid]\ntheta2x = [1.0]\n', "experiment must be one of"),
        ("[base]\nsteps = 1.5\n[grid]\ntheta2x = [1.0]\n", "base.steps must be int"),
        ("runs = [\n", "not valid TOML"),
        ('[grid]\nmethods = [["KF", "UKF"]]\n', "grid.methods: unknown methods ['UKF']"),
        ("[[grid]]\ntheta2x = [1.0]\n[[grid]]\nepz = [0.1]\n", "grid[1].epz is not a setting"),
    ],
)
def test_bad_configs_exit_2_with_one_line_naming_the_field(tmp_path, capsys, text, match):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    with pytest.raises(SystemExit) as ei:
        main(["sweep", str(cfg)])
    assert ei.value.code == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1


def test_pictures():
    res = sweep(LinearExperiment(), {"theta2x": [1.0, 1.1], "eps": [0.0, 0.05]}, runs=3, base=LinearScenario(steps=30))
    s = res.summary()
    fig = heatmap(s, "theta2x", "eps", methods=["DRISE", "DRE"])
    assert len(fig.axes) == 3  # two panels and the colour bar
    fig2 = lineplot(s, "theta2x", eps=0.05)
    assert len(fig2.axes[0].lines) == 5


BLOCKS = """
experiment = "linear"
runs = 3
seed = 2
out = "{out}"
[base]
steps = 30
theta2x = 1.05
[[grid]]                       # baselines: once per outlier rate
methods = [["KF", "measurement only"]]
outlier_prob = [0.0, 0.03]
[[grid]]                       # the robust filters over theta and the set radius
methods = [["DRISE", "W-DRISE"]]
theta2x = [1.0, 1.1]
radius = [0.0, 0.2]
"""


def test_grid_blocks_are_the_union_of_their_products(tmp_path, capsys):
    from drise_opt.experiments.config import load_sweep_config

    path = tmp_path / "b.toml"
    path.write_text(BLOCKS.format(out=tmp_path / "out"))
    cfg = load_sweep_config(path)
    assert len(cfg.grid) == 2 + 4
    assert cfg.grid[0] == {"methods": ("KF", "measurement only"), "outlier_prob": 0.0, "theta2x": 1.05, "radius": 0.1}
    assert cfg.grid[-1] == {"methods": ("DRISE", "W-DRISE"), "outlier_prob": 0.03, "theta2x": 1.1, "radius": 0.2}
    assert main(["sweep", str(path), "--no-progress"]) == 0
    runs = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert len(runs) == 3 * (2 * 2 + 4 * 2) and not runs["failed"].any()
    # the same numbers as the equivalent explicit sweep
    ref = sweep(LinearExperiment(), cfg.grid, runs=3, seed=2, base=cfg.base)
    assert runs["rmse_x"].to_numpy() == pytest.approx(ref.runs["rmse_x"].to_numpy(), rel=1e-12)
    s = ref.summary()
    assert set(s[s.point < 2]["method"]) == {"KF", "measurement only"} and len(s) == 2 * 2 + 4 * 2
