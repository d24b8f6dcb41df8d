"""Scalar argument validators: the one home of the checks every layer repeats.

Each returns the value as a Python ``float`` or ``int`` or raises
:class:`~drise_opt.errors.ParameterRangeError` whose message names the argument, what was
expected and what was given (``"dt must be > 0, got 0.0"``). A ``bool`` is not a number here.
Array-valued (per-trial) parameters of the ambiguity sets are checked by
``drise_opt.ambiguity._params``, which uses the same wording.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeGuard

import numpy as np

from ._docs import fill_doc
from .errors import ParameterRangeError

__all__ = ["real", "positive", "nonnegative", "positive_int", "open_unit"]


def _is_real(value: object) -> TypeGuard[int | float | np.integer[Any] | np.floating[Any]]:
    """A Python or numpy real number that is not a ``bool``."""
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def _bounded(name: str, value: object, ok: Callable[[float], bool], bound: str) -> float:
    """``real(name, value)`` when ``ok`` holds for it, else the error ``"{name} must be {bound}"``."""
    v = real(name, value)
    if not ok(v):
        raise ParameterRangeError(f"{name} must be {bound}, got {v!r}")
    return v


def real(name: str, value: object) -> float:
    """Return ``value`` as a finite float.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : object
        A real number (Python or numpy; not a ``bool``).
    """
    if not _is_real(value):
        raise ParameterRangeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterRangeError(f"{name} must be finite, got {v!r}")
    return v


@fill_doc
def positive(name: str, value: object) -> float:
    """Return ``value`` as a finite float ``> 0``.

    Parameters
    ----------
    {validator_real}
    """
    return _bounded(name, value, lambda v: v > 0.0, "> 0")


@fill_doc
def nonnegative(name: str, value: object) -> float:
    """Return ``value`` as a finite float ``>= 0``.

    Parameters
    ----------
    {validator_real}
    """
    return _bounded(name, value, lambda v: v >= 0.0, ">= 0")


@fill_doc
def open_unit(name: str, value: object) -> float:
    """Return ``value`` as a float in the open interval ``(0, 1)`` (tolerances, levels).

    Parameters
    ----------
    {validator_real}
    """
    if not _is_real(value):
        raise ParameterRangeError(f"{name} must be a real number in (0, 1), got {value!r}")
    v = float(value)
    if not 0.0 < v < 1.0:
        raise ParameterRangeError(f"{name} must be in (0, 1), got {v!r}")
    return v


def positive_int(name: str, value: object) -> int:
    """Return ``value`` as an int ``>= 1`` (a count: steps, iterations, substeps).

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : object
        An integer (Python or numpy; not a ``bool`` or a float).
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ParameterRangeError(f"{name} must be an integer >= 1, got {value!r}")
    if int(value) < 1:
        raise ParameterRangeError(f"{name} must be an integer >= 1, got {int(value)}")
    return int(value)
