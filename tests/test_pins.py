"""The declared dependency bounds (pyproject.toml) against what the code needs and what is installed.

Formerly ``clarabel>=0.6`` admitted 0.7.1, which rejects the settings the SDPs use (every
``MinimaxProblem.solve`` raised ``TypeError``), ``cvxpy>=1.4`` admitted versions that do not import
with numpy 2 or lack the internals ``sdp/conic.py`` reads, and SCS (the fallback) was undeclared.
The lower bounds are tested by ``.ci/min-versions`` (outcome in ``.ci/README.md``).
"""

import importlib.metadata as md
import os
import re
import sys
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")  # as experiments/config.py


def _deps() -> dict[str, Requirement]:
    with open(ROOT / "pyproject.toml", "rb") as fh:
        deps = tomllib.load(fh)["project"]["dependencies"]
    return {Requirement(d).name.lower(): Requirement(d) for d in deps}


def _lower(req: Requirement) -> Version:
    (low,) = [Version(s.version) for s in req.specifier if s.operator == ">="]
    return low


def test_every_runtime_dependency_has_a_lower_bound_that_is_installed():
    for name, req in _deps().items():
        assert _lower(req), name
        if req.marker is not None and not req.marker.evaluate():
            continue  # not required on this interpreter (tomli below Python 3.11)
        installed = md.version(name)
        assert req.specifier.contains(installed, prereleases=True), f"{name} {installed} not in {req}"


def test_solver_bounds_are_the_tested_ones():
    deps = _deps()
    assert "scs" in deps, "SCS is the SDPs' fallback solver and must be declared"
    assert _lower(deps["clarabel"]) >= Version("0.10")
    assert _lower(deps["cvxpy"]) >= Version("1.7.4")
    assert _lower(deps["scs"]) >= Version("3.2.5")  # 3.2.4.post1 does not import with numpy 2


def test_the_installed_clarabel_accepts_every_setting_the_sdps_use():
    """clarabel 0.7.1 rejected these (TypeError on every solve)."""
    from drise_opt.sdp.maxmin_sdp import MaxminSDP
    from drise_opt.sdp.minimax_sdp import MinimaxSDP
    from drise_opt.sdp.runner import DEFAULT_SOLVER_OPTS, check_solver_opts

    for sdp in (MinimaxSDP, MaxminSDP):
        merged = {**DEFAULT_SOLVER_OPTS["CLARABEL"], **sdp.SOLVER_OPTS["CLARABEL"]}
        assert check_solver_opts("CLARABEL", merged) == merged
    import clarabel

    assert hasattr(clarabel.DefaultSolver, "is_data_update_allowed")  # warm starts (conic.py)


def test_min_versions_script_exists_and_is_not_part_of_ci_run():
    script = ROOT / ".ci" / "min-versions"
    assert script.is_file() and os.access(script, os.X_OK)
    text = script.read_text()
    assert "-c " in text and "pip install" in text and "pytest" in text
    assert "min-versions" not in re.sub(r"#.*", "", (ROOT / ".ci" / "run").read_text())


def test_the_toml_reader_is_declared_where_the_standard_library_lacks_it():
    """``load_sweep_config`` reads TOML with tomllib from Python 3.11 on and with tomli before
    (``requires-python >= 3.10``): tomli is a dependency exactly where tomllib is missing."""
    req = _deps()["tomli"]
    assert _lower(req) >= Version("2.0.0")  # loads() of str and TOMLDecodeError, as tomllib's
    assert req.marker is not None
    for version, needed in (("3.10", True), ("3.11", False), ("3.12", False), ("3.13", False)):
        assert req.marker.evaluate({"python_version": version}) is needed, version
    import importlib

    reader = importlib.import_module("tomli" if req.marker.evaluate() else "tomllib")
    assert reader.loads("a = [1, 2]") == {"a": [1, 2]}
