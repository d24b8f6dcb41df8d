"""The command line: the demo's table and exit code 2 on bad options."""

import subprocess
import sys

import pytest

from drise_opt.cli import main


def test_demo_prints_a_table(capsys):
    assert main(["demo", "--runs", "2", "--steps", "60", "--no-progress"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0] for line in out.splitlines()[3:] if line.strip()}
    assert {"DRISE", "ISE", "DRE", "KF", "measurement"} <= rows
    assert "nan" not in out.lower()


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["demo", "--runs", "-1"], "expected a positive integer"),
        (["demo", "--runs", "x"], "expected a positive integer"),
        (["demo", "--outliers", "1.5"], "expected a number in [0, 1]"),
        (["demo", "--seed", "-3"], "non-negative"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_options_exit_2_with_a_message(argv, needle, capsys):
    with pytest.raises(SystemExit) as ei:
        main(argv)
    assert ei.value.code == 2
    assert needle in capsys.readouterr().err


def test_python_dash_m_entry_point():
    r = subprocess.run(
        [sys.executable, "-m", "drise_opt", "demo", "--runs", "1", "--steps", "20", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "DRISE" in r.stdout
