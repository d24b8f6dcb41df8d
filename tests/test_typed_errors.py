"""Issue 11, item 9 (part): options and arguments of the wrong kind raise drise_opt's typed errors,
naming the argument -- never a plain ValueError / TypeError."""

from __future__ import annotations

import ast
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import drise_opt
from drise_opt.errors import ArgumentTypeError, DriseError, ParameterRangeError
from drise_opt.models import kinematic_bicycle
from drise_opt.models.discretization import check_method, check_substeps

PKG = Path(drise_opt.__file__).parent
#: Modules whose raises are checked here (the reliability scope; see the report of issue 11 for the rest).
CHECKED = [
    "linalg.py",
    "systems.py",
    "models/discretization.py",
    "ambiguity/kl.py",
    *(f"filters/{m}.py" for m in ("ise", "drise", "kl", "engine", "common", "compiled", "sx_linalg", "extended")),
]


@pytest.mark.parametrize("module", CHECKED)
def test_no_plain_builtin_exception_is_raised(module):
    tree = ast.parse((PKG / module).read_text())
    plain = [
        node.lineno
        for node in ast.walk(tree)
        if isinstance(node, ast.Raise)
        and isinstance(node.exc, ast.Call)
        and isinstance(node.exc.func, ast.Name)
        and node.exc.func.id in ("ValueError", "TypeError", "KeyError", "IndexError", "RuntimeError")
    ]
    assert plain == [], f"{module} raises a plain builtin exception at lines {plain}"


@pytest.mark.parametrize("method", ["rk45", "RK", "", None, 4])
def test_unknown_discretisation_method_is_a_parameter_range_error(method):
    with pytest.raises(ParameterRangeError, match=r"^method must be one of 'rk4', 'euler', got ") as e:
        check_method(method)
    assert repr(method) in str(e.value)
    with pytest.raises(ParameterRangeError, match="method"):
        kinematic_bicycle(method=method)


@pytest.mark.parametrize("substeps", [0, -1, 1.5, True, "2"])
def test_bad_substeps_is_a_parameter_range_error(substeps):
    with pytest.raises(ParameterRangeError, match=r"^substeps must be an integer >= 1"):
        check_substeps(substeps)
    assert check_substeps(np.int64(3)) == 3


def test_a_non_state_space_object_is_an_argument_type_error():
    with pytest.raises(ArgumentTypeError, match=r"sys must be a state-space model .* has no D, dt") as e:
        drise_opt.LTVSystem.from_statespace(
            SimpleNamespace(A=np.eye(1), B=np.eye(1), C=np.eye(1)), Q=np.eye(1), R=np.eye(1)
        )
    assert isinstance(e.value, TypeError) and isinstance(e.value, DriseError)


def test_extended_filters_wrong_kinds_are_argument_type_errors():
    from drise_opt.filters.extended import ExtendedDRISE, ExtendedKalmanFilter

    with pytest.raises(ArgumentTypeError, match="model must provide 'discrete_batch'"):
        ExtendedKalmanFilter(object(), np.eye(4), np.eye(2), np.zeros(4), np.eye(4))
    model = kinematic_bicycle()
    with pytest.raises(ArgumentTypeError, match="clip_input must be a bool, got str"):
        ExtendedDRISE(model, np.eye(4), np.eye(model.l), np.zeros(4), np.eye(4), clip_input="no")
