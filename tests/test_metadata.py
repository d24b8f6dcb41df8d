"""Packaging metadata and self-containedness of the repository.

* The version is written once (``drise_opt.__version__``) and the installed distribution reports
  the same string (pyproject.toml reads it dynamically).
* No tracked file points outside the repository: neither at the maintainers' shared folder next
  to it (a relative path climbing into ``shared``) nor at the absolute work-tree root of the
  machines the project was developed on. Notebooks are checked as well, outputs included.
"""

from __future__ import annotations

import importlib.metadata
import shutil
import subprocess
from pathlib import Path

import pytest

import drise_opt

ROOT = Path(__file__).resolve().parents[1]

# Built from pieces so that this file does not contain the strings it forbids.
FORBIDDEN = ("../" + "shared", "/" + "work" + "/")


def test_installed_version_is_the_package_version():
    assert importlib.metadata.version("drise-opt") == drise_opt.__version__


def test_version_is_written_only_in_the_package():
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert 'dynamic = ["version"]' in text
    assert 'attr = "drise_opt.__version__"' in text
    assert "\nversion = " not in text.split("[project]", 1)[1].split("\n[", 1)[0]


def test_py_typed_marker_is_shipped():
    assert (ROOT / "drise_opt" / "py.typed").is_file()
    assert 'drise_opt = ["py.typed"]' in (ROOT / "pyproject.toml").read_text(encoding="utf-8")


def _tracked_files() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True).stdout.decode("utf-8")
    return [ROOT / name for name in out.split("\0") if name]


def test_no_tracked_file_points_outside_the_repository():
    files = _tracked_files()
    assert any(f.name == "README.md" for f in files)  # the listing is not empty
    offenders = []
    for path in files:
        if not path.is_file():  # deleted in the work tree but still in the index
            continue
        data = path.read_bytes()
        for needle in FORBIDDEN:
            if needle.encode() in data:
                line = data[: data.index(needle.encode())].count(b"\n") + 1
                offenders.append(f"{path.relative_to(ROOT)}:{line}: {needle!r}")
    assert not offenders, "paths outside the repository:\n" + "\n".join(offenders)
