"""Shared numpydoc parameter descriptions, substituted into docstrings by :func:`fill_doc`.

Several measurement-update kernels take the same arguments (the contract of
:mod:`drise_opt.filters.common`); their descriptions live here once. A docstring names a
fragment with a line holding only ``{name}`` (indented as the surrounding section), and
:func:`fill_doc` replaces that line with the fragment, re-indented, at import time, so that
``help()``, numpydoc, Sphinx autodoc and ``tests/test_docstrings_params.py`` read the full text.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import TypeVar

from .errors import ParameterRangeError

__all__ = ["FRAGMENTS", "fill_doc"]

F = TypeVar("F", bound=Callable[..., object])

FRAGMENTS: dict[str, str] = {
    "update_prior": """\
x_pred : ndarray, shape (B, n)
P_pred : ndarray, shape (1 | B, n, n)
    Prediction ``x^-_k``, ``P^{x,-}_k`` (Algorithm 1, lines 2-3); ``P_pred`` has a leading axis
    of 1 when it is shared by every trial.
y : ndarray, shape (B, l)
    Measurement ``y_k`` (observed rows only: the engine drops the missing ones).""",
    "m_CR": """\
m : StepMatrices
    ``C`` and ``R`` of the step.""",
    "m_CRG": """\
m : StepMatrices
    ``C``, ``R`` and ``G`` of the step.""",
    "dre_radii": """\
theta2x, theta2v : float or ndarray of shape (B,)
    Second-moment radii ``theta2^x``, ``theta2^v`` (``Sigma^x``, ``Sigma^v``, line 11).
K : float or ndarray of shape (B,)
    Huber threshold of ``psi`` (``inf``: no clipping).
i_min : float or ndarray of shape (B,)
    Fisher information factor of line 15 (1 without contamination).
whitening : {"symmetric", "cholesky", "range"}
    How ``S_k^{-1/2}`` is formed (:mod:`drise_opt.filters.robust`).""",
    "model_point": """\
x : ndarray, shape (n,)
    State.
u : ndarray, shape (m,)
    Control.
d : ndarray, shape (p,)
    Unknown input.""",
    "model_batch": """\
X : ndarray, shape (N, n)
    States, one a row.
U : ndarray, shape (N, m)
    Controls, one a row.
D : ndarray, shape (N, p)
    Unknown inputs, one a row.""",
    "validator_real": """\
name : str
    The argument's name, for the message.
value : object
    A real number.""",
    "chunk_key": """\
point : int
    Index of the grid point.
start, stop : int
    The chunk's runs ``range(start, stop)``.""",
    "member_moments": """\
moments : Moments
    The member's covariance and, when not ``None``, its lifted shift moment.
nominal : Nominal
    The nominal covariance in the SDP's units.""",
    "least_favourable": """\
nominal : ndarray, shape (d, d)
    Nominal covariance (caller's units).
n : int, optional
    ``None``: the member of largest trace; an int: the joint case (:class:`AmbiguitySet`).""",
    "result_path": """\
result : ExperimentRun
    The result.
path : Path
    The file.""",
    "radius_tolerance": """\
radius : float
    Wasserstein radius (``WKF``, ``W-DRISE``).
tolerance : float
    KL tolerance (``KLKF``, ``KL-DRISE``).""",
    "experiment_methods": """\
methods : tuple of str
    Estimators by name (:mod:`drise_opt.experiments.estimators`) and ``"measurement only"``.""",
    "linear_runs": """\
config : LinearScenario
    The scenario.
runs : iterable of int
    Run indices.
seed : int
    Master seed.""",
    "gelbrich_ball": """\
Sigma_nom : ndarray, shape (n + l, n + l)
    Nominal joint covariance of ``(x, y)`` (positive definite).
n : int
    Dimension of ``x``.
radius : float
    Gelbrich radius ``> 0`` (caller's units).""",
    "sdp_PCR": """\
P : array_like, shape (n, n)
    Nominal prior covariance (symmetric PSD).
C : array_like, shape (l, n)
    Measurement matrix.
R : array_like, shape (l, l)
    Nominal measurement-noise covariance (symmetric positive definite).""",
}

_PLACEHOLDER = re.compile(r"^(?P<indent>[ \t]*)\{(?P<name>[A-Za-z_][A-Za-z0-9_]*)\}[ \t]*$", re.MULTILINE)


def substitute(doc: str, fragments: dict[str, str] | None = None) -> str:
    """Replace every placeholder line ``{name}`` of ``doc`` by its fragment, indented as the line.

    Parameters
    ----------
    doc : str
        The docstring to fill.
    fragments : dict of str to str, optional
        The fragments by name (default :data:`FRAGMENTS`).

    Returns
    -------
    str
        ``doc`` with each placeholder line replaced; other braces are left alone.

    Raises
    ------
    ParameterRangeError
        A placeholder names no fragment.
    """
    table = FRAGMENTS if fragments is None else fragments

    def repl(match: re.Match[str]) -> str:
        name = match.group("name")
        if name not in table:
            raise ParameterRangeError(f"doc: placeholder {{{name}}} names no fragment; expected one of {sorted(table)}")
        indent = match.group("indent")
        return "\n".join(indent + line if line else line for line in table[name].splitlines())

    return _PLACEHOLDER.sub(repl, doc)


def fill_doc(func: F) -> F:
    """Decorator: fill the placeholder lines of ``func.__doc__`` from :data:`FRAGMENTS`.

    Parameters
    ----------
    func : callable
        The function or class whose docstring holds ``{name}`` placeholder lines.

    Returns
    -------
    callable
        ``func`` itself, with its docstring filled.
    """
    if func.__doc__:
        func.__doc__ = substitute(func.__doc__)
    return func
