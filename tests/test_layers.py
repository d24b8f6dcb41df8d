"""The package's layering, read from the source with ``ast`` (no import is executed).

systems -> ambiguity -> sdp / filters -> sim -> experiments -> cli (papers/design.md): a lower
layer never imports a higher one, at module level or inside a function, and the subpackages
import each other without a cycle. The test also checks that it can fail: a forbidden import
written into a temporary module is found.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import drise_opt

ROOT = Path(drise_opt.__file__).resolve().parent

#: subpackage -> subpackages it must not import (directly or in a function body)
FORBIDDEN = {
    "ambiguity": {"sdp", "filters", "sim", "experiments", "cli", "verify"},
    "sdp": {"filters", "sim", "experiments", "cli", "verify"},
    "filters": {"sim", "experiments", "cli"},
    "sim": {"experiments", "cli"},
}


def _unit(root: Path, path: Path) -> str:
    """The top-level unit of a module: its subpackage, or the module name for a top-level file."""
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imported_units(root: Path, path: Path) -> set[str]:
    """Top-level units of the package at ``root`` that the file ``path`` imports (every import statement)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = path.relative_to(root).parts[:-1]  # the module's package, relative to the root
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "drise_opt" and len(parts) > 1:
                    found.add(parts[1])
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = (node.module or "").split(".")
                if parts[0] != "drise_opt":
                    continue
                target = parts[1:]
            else:
                if node.level - 1 > len(pkg):
                    continue
                target = list(pkg[: len(pkg) - (node.level - 1)]) + (node.module.split(".") if node.module else [])
            if target:
                found.add(target[0])
            else:  # "from .. import x" at the root: x are the units
                found.update(a.name for a in node.names)
    return found


def _graph(root: Path) -> dict[str, set[str]]:
    g: dict[str, set[str]] = {}
    for f in root.rglob("*.py"):
        u = _unit(root, f)
        g.setdefault(u, set()).update(x for x in imported_units(root, f) if x != u)
    return g


def _violations(root: Path) -> list[str]:
    bad = []
    for f in sorted(root.rglob("*.py")):
        u = _unit(root, f)
        for target in sorted(imported_units(root, f) & FORBIDDEN.get(u, set())):
            bad.append(f"{f.relative_to(root).as_posix()} ({u}) imports {target}")
    return bad


def _cycles(root: Path) -> list[list[str]]:
    """Import cycles among the subpackages, by depth-first search."""
    g = _graph(root)
    packages = {u for u in g if (root / u).is_dir()}
    out: list[list[str]] = []
    state: dict[str, int] = {}

    def visit(u: str, stack: list[str]) -> None:
        state[u] = 1
        for v in sorted(g.get(u, set()) & packages):
            if state.get(v) == 1:
                out.append(stack[stack.index(v) :] + [v])
            elif v not in state:
                visit(v, stack + [v])
        state[u] = 2

    for u in sorted(packages):
        if u not in state:
            visit(u, [u])
    return out


def test_the_layer_rule_holds():
    assert _violations(ROOT) == []


def test_no_cycle_between_subpackages():
    assert _cycles(ROOT) == []


def test_the_checks_can_fail(tmp_path):
    """The same checks on a fake package with forbidden imports and a cycle report them."""
    pkg = tmp_path / "drise_opt"
    for sub in ("ambiguity", "sdp", "filters"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "ambiguity" / "bad.py").write_text("def f():\n    from ..sdp.problem import solve_minimax\n")
    (pkg / "sdp" / "ok.py").write_text("from ..ambiguity import bad\nimport drise_opt.filters.x\n")
    (pkg / "filters" / "x.py").write_text("from drise_opt.sdp import ok\n")
    bad = _violations(pkg)
    assert "ambiguity/bad.py (ambiguity) imports sdp" in bad
    assert "sdp/ok.py (sdp) imports filters" in bad
    assert ["ambiguity", "sdp", "ambiguity"] in _cycles(pkg)


@pytest.mark.parametrize("unit", sorted(FORBIDDEN))
def test_every_layer_exists(unit):
    assert (ROOT / unit).is_dir()
