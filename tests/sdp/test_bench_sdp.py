"""benchmarks/bench_sdp.py runs, alone and against a baseline copy of the package (no timings asserted)."""

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_sdp_benchmark_runs_with_a_baseline(capsys):
    spec = importlib.util.spec_from_file_location("bench_sdp", ROOT / "benchmarks" / "bench_sdp.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    try:
        mod.main(["--reps", "3", "--n", "2", "--l", "2", "--p", "1", "--baseline", str(ROOT)])
        out = capsys.readouterr().out
        mod.main(["--accuracy", "2", "--baseline", str(ROOT)])
        acc = capsys.readouterr().out
    finally:
        for name in [m for m in sys.modules if m.startswith("drise_opt_baseline")]:
            del sys.modules[name]
    for row in ("sdp     this", "sdp baseline", "closed_form     this", "this / baseline: resolve"):
        assert row in out
    assert "load average" in out
    assert "this: max" in acc and "baseline: max" in acc
