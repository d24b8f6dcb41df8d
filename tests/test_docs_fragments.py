"""The shared docstring fragments of :mod:`drise_opt._docs` are substituted, and none is left raw."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

import drise_opt
from drise_opt._docs import FRAGMENTS, fill_doc, substitute
from drise_opt.errors import ParameterRangeError

_RAW = re.compile(r"^\s*\{[A-Za-z_][A-Za-z0-9_]*\}\s*$", re.MULTILINE)


def test_substitute_reindents_each_line() -> None:
    doc = "Head.\n\n    Parameters\n    ----------\n    {x}\n    z : int\n        Last.\n    "
    out = substitute(doc, {"x": "a : int\n    First.\nb : float\n    Second."})
    assert out == (
        "Head.\n\n    Parameters\n    ----------\n    a : int\n        First.\n    b : float\n        Second.\n"
        "    z : int\n        Last.\n    "
    )


def test_other_braces_are_left_alone() -> None:
    doc = "``P^{x,-}_k`` and {a, b} stay; so does ``{x}`` inside a line.\n    {x} trailing words\n"
    assert substitute(doc, {"x": "never"}) == doc


def test_unknown_placeholder_is_a_typed_error_naming_it() -> None:
    with pytest.raises(ParameterRangeError, match=r"\{nope\} names no fragment"):
        substitute("    {nope}\n", {"x": "y"})


def test_fill_doc_returns_the_same_object_with_full_text() -> None:
    def f(x_pred: object, P_pred: object, y: object) -> None:
        """Doc.

        Parameters
        ----------
        {update_prior}
        """

    g = fill_doc(f)
    assert g is f
    assert f.__doc__ is not None
    assert "        x_pred : ndarray, shape (B, n)\n" in f.__doc__
    assert "{update_prior}" not in f.__doc__


def test_every_fragment_is_a_numpydoc_parameter_block() -> None:
    for name, text in FRAGMENTS.items():
        lines = text.splitlines()
        assert " : " in lines[0] or lines[0].strip().isidentifier(), name
        assert not lines[0].startswith(" "), name
        assert not text.endswith("\n"), name


def _docstrings() -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    mods = [drise_opt] + [
        importlib.import_module(i.name)
        for i in pkgutil.walk_packages(drise_opt.__path__, "drise_opt.")
        if not i.name.endswith("__main__")  # importing it runs the command line
    ]
    for mod in mods:
        for qual, obj in vars(mod).items():
            if getattr(obj, "__module__", None) != mod.__name__:
                continue
            members = [(qual, obj)]
            if inspect.isclass(obj):
                members += [(f"{qual}.{k}", v) for k, v in vars(obj).items()]
            for q, o in members:
                doc = getattr(inspect.unwrap(o) if callable(o) else o, "__doc__", None)
                if isinstance(o, (staticmethod, classmethod, property)):
                    doc = getattr(o, "__doc__", None)
                if isinstance(doc, str):
                    out.append((f"{mod.__name__}.{q}", doc))
    return out


def test_no_placeholder_is_left_unfilled() -> None:
    raw = [name for name, doc in _docstrings() if _RAW.search(doc)]
    assert raw == [], f"docstrings with a raw {{fragment}} line (missing @fill_doc): {raw}"
