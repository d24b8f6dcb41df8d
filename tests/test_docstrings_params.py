"""Every public callable documents every parameter in its numpydoc ``Parameters`` section.

Public means exported in ``__all__`` of ``drise_opt`` or of one of its subpackages; for a class
the constructor's parameters are checked against the class docstring (numpydoc style; a
dataclass or named tuple may document its fields under ``Attributes`` instead), and so are the
parameters of its public methods defined in drise_opt. In the style of python-control's docstring
test, with our own parser of the numpydoc sections (no docs dependency needed to run it).

Undocumented parameters that existed when the test was written were listed in ``KNOWN_GAPS``
(empty now that all are documented): a new gap fails the test, and so does a listed gap that is
now documented (remove it from the list), so the list can only shrink.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from collections.abc import Iterator
from typing import Any

import pytest

import drise_opt

_SKIP_PARAMS = {"self", "cls"}
_PARAM_SECTIONS = ("Parameters", "Other Parameters")


def _public_packages() -> Iterator[Any]:
    yield drise_opt
    for info in pkgutil.walk_packages(drise_opt.__path__, "drise_opt."):
        if info.ispkg:
            yield importlib.import_module(info.name)


def numpydoc_sections(doc: str | None) -> dict[str, list[str]]:
    """The lines of each numpydoc section (a title underlined with dashes) of a docstring."""
    lines = inspect.cleandoc(doc or "").splitlines()
    out: dict[str, list[str]] = {}
    current = None
    i = 0
    while i < len(lines):
        title = lines[i]
        if (
            i + 1 < len(lines)
            and title.strip()
            and not title[0].isspace()
            and re.fullmatch(r"-{3,}", lines[i + 1].strip())
        ):
            current = title.strip()
            out.setdefault(current, [])
            i += 2
            continue
        if current is not None:
            out[current].append(title)
        i += 1
    return out


def documented_names(doc: str | None, sections: tuple[str, ...] = _PARAM_SECTIONS) -> set[str]:
    """Names introduced at the left margin of the given sections (``a, b : type`` gives a and b)."""
    found: set[str] = set()
    secs = numpydoc_sections(doc)
    for name in sections:
        for line in secs.get(name, []):
            if line and not line[0].isspace():
                head = line.split(" : ")[0].strip().rstrip(":")
                found.update(p.strip().lstrip("*").strip() for p in head.split(",") if p.strip())
    return found


def _parameters(func: Any) -> list[str]:
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # builtins without a signature
        return []
    return [p.name for p in sig.parameters.values() if p.name not in _SKIP_PARAMS and not p.name.startswith("_")]


def _own_init(cls: type) -> Any | None:
    """The constructor that defines the class's parameters, or None (inherited from outside drise_opt)."""
    for klass in cls.__mro__:
        for attr in ("__init__", "__new__"):
            f = klass.__dict__.get(attr)
            if f is None:
                continue
            if klass.__module__.startswith("drise_opt") or _is_record(klass):
                return f
            return None
    return None


def _is_record(cls: type) -> bool:
    """Dataclasses and named tuples: their fields are the constructor's parameters."""
    return hasattr(cls, "__dataclass_fields__") or (issubclass(cls, tuple) and hasattr(cls, "_fields"))


def public_callables() -> dict[str, Any]:
    """``module.qualname`` -> object for every callable in a public ``__all__`` (deduplicated)."""
    out: dict[str, Any] = {}
    for pkg in _public_packages():
        for name in getattr(pkg, "__all__", ()):
            obj = getattr(pkg, name)
            if not callable(obj) or not getattr(obj, "__module__", "").startswith("drise_opt"):
                continue
            out.setdefault(f"{obj.__module__}.{obj.__qualname__}", obj)
    return out


def _signatures() -> Iterator[tuple[str, set[str], list[str], set[str]]]:
    """``(name, names allowed, parameters, names in Parameters sections)`` of every public callable
    and public method (a record may document its fields under ``Attributes``)."""
    for qual, obj in public_callables().items():
        if inspect.isclass(obj):
            if issubclass(obj, BaseException):
                continue  # exceptions take a message; their docstrings describe the condition
            init = None if getattr(obj, "_is_protocol", False) else _own_init(obj)  # protocols: no instances
            if init is not None:
                in_params = documented_names(obj.__doc__) | documented_names(init.__doc__)
                allowed = in_params | (documented_names(obj.__doc__, ("Attributes",)) if _is_record(obj) else set())
                yield qual, allowed, (_parameters(obj) if _is_record(obj) else _parameters(init)), in_params
            for mname, member in vars(obj).items():
                if mname.startswith("_"):
                    continue
                func = member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
                if inspect.isfunction(func):
                    names = documented_names(func.__doc__)
                    yield f"{qual}.{mname}", names, _parameters(func), names
        else:
            names = documented_names(getattr(obj, "__doc__", None))
            yield qual, names, _parameters(obj), names


def undocumented() -> set[str]:
    """``"module.qualname(param)"`` for every undocumented parameter of a public callable."""
    return {f"{name}({p})" for name, allowed, params, _ in _signatures() for p in params if p not in allowed}


def documented_but_absent() -> set[str]:
    """Names in a ``Parameters`` section that are no parameter (a stale name, or prose that ended
    up inside the section and would render as a parameter)."""
    out: set[str] = set()
    for name, _, params, in_params in _signatures():
        out.update(f"{name}: {d}" for d in in_params - set(params))
    return out


#: Parameters that were undocumented when this test was written. Document one, then delete it here.
#: Empty since the last gaps (drise_opt.sim and drise_opt.models) were documented: every public
#: parameter is documented, and a new gap fails ``test_every_public_parameter_is_documented``.
KNOWN_GAPS: frozenset[str] = frozenset()
#: The number of known gaps may only go down (354 when this test was written, 107 after the
#: first round of documentation, 91 after the second, 0 now).
MAX_KNOWN_GAPS = 0


def test_the_parser_reads_numpydoc_parameters():
    doc = """Summary.

    Parameters
    ----------
    a, b : float
        Two.
    *args
        More.
    c
        Described
        over two lines: d : not a parameter.

    Returns
    -------
    e : float
    """
    assert documented_names(doc) == {"a", "b", "args", "c"}
    assert documented_names("No sections.") == set()
    assert "Parameters" in numpydoc_sections(doc) and "Returns" in numpydoc_sections(doc)


def test_the_walk_sees_the_public_api():
    names = public_callables()
    for qual in (
        "drise_opt.filters.estimators.DRISE",
        "drise_opt.systems.LTVSystem",
        "drise_opt.sdp.problem.solve_minimax",
        "drise_opt.experiments.sweep.sweep",
    ):
        assert any(q == qual for q in names), qual
    assert len(names) > 100


def test_every_public_parameter_is_documented():
    gaps = undocumented()
    new = sorted(gaps - KNOWN_GAPS)
    assert not new, "undocumented parameters (add them to the numpydoc 'Parameters' section):\n" + "\n".join(new)


def test_known_gaps_only_shrink():
    fixed = sorted(KNOWN_GAPS - undocumented())
    assert not fixed, "documented now, delete from KNOWN_GAPS:\n" + "\n".join(fixed)
    assert len(KNOWN_GAPS) <= MAX_KNOWN_GAPS, "KNOWN_GAPS may only shrink: lower MAX_KNOWN_GAPS, never raise it"


def test_parameters_sections_name_only_parameters():
    stray = sorted(documented_but_absent())
    assert not stray, "names in a Parameters section that are no parameter (a section header missing?):\n" + "\n".join(
        stray
    )


@pytest.mark.parametrize(
    "qual", ["drise_opt.filters.result.EstimationResult.save(estimator)", "drise_opt.systems.LTVSystem(A)"]
)
def test_documented_examples_are_not_reported(qual):
    assert qual not in undocumented()
