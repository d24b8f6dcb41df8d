"""Run a built cvxpy problem: Clarabel first, an optional fallback solver, typed failure.

Policy (documented in the derivation note, Section 7):

* the primary solver (default ``"CLARABEL"``) is called with tightened tolerances;
* if it raises ``cvxpy.error.SolverError`` or returns a status other than ``"optimal"``
  (``"optimal_inaccurate"`` included), the fallback solver (default ``"SCS"``, high accuracy)
  is tried once;
* if no solver returns ``"optimal"``, :class:`~drise_opt.errors.SolverFailure` is raised with
  the last cvxpy status and the solver name; no numbers are returned.

Re-solves of a built problem (every solve after its first Clarabel solve) skip
``cvxpy.Problem.solve`` and call Clarabel on cvxpy's cached conic data
(:class:`~drise_opt.sdp.conic.DirectClarabel`): the same data and settings, hence the same
iterates, without cvxpy's per-solve overhead. The first solve goes through cvxpy, which compiles
the problem. The fallback solver always goes through cvxpy, with the Parameters loaded first.

``warm_start`` is passed to cvxpy (the direct path does the same). For Clarabel, cvxpy's "warm
start" re-uses the cached solver object through ``update`` (new data, same structure; no
iterate warm start, and only when chordal decomposition is not active). ``update`` keeps the
equilibration of the first data, so those re-solves follow different iterates than a fresh
solve (values agree to ~1e-10, gains with both means shifting only to ~1e-5) for a saving of
0.2-0.4 ms; it is off by default, and then a re-solve of a built problem reproduces a fresh
solve.
"""

from __future__ import annotations

import difflib
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import cvxpy as cp

from ..errors import ParameterRangeError, SolverFailure
from .conic import _CVXPY_ONLY, DirectClarabel

__all__ = [
    "DEFAULT_SOLVER_OPTS",
    "SOLVER_ERROR",
    "RunInfo",
    "check_solver",
    "clarabel_options",
    "check_solver_opts",
    "run_ladder",
    "run_problem",
    "sdp_solvers",
]

#: Default options per solver (merged under the problem's and the caller's options).
DEFAULT_SOLVER_OPTS: dict[str, dict[str, Any]] = {
    "CLARABEL": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000},
}


def _options(solver: str, problem_opts: Mapping[str, Mapping[str, Any]] | None) -> dict[str, Any]:
    out = dict(DEFAULT_SOLVER_OPTS.get(solver, {}))
    if problem_opts:
        out.update(problem_opts.get(solver, {}))
    return out


#: Status reported when cvxpy raises ``SolverError`` (the solver returned no usable solution).
SOLVER_ERROR = "solver_error"


def sdp_solvers() -> tuple[str, ...]:
    """Installed cvxpy solvers that accept semidefinite cones (``("CLARABEL", "SCS", ...)``)."""
    installed = cp.installed_solvers()
    try:
        from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC
    except ImportError:  # pragma: no cover - older cvxpy layouts: trust the installed list
        return tuple(installed)
    out = []
    for name in installed:
        cls = SOLVER_MAP_CONIC.get(name)
        supported = getattr(cls, "SUPPORTED_CONSTRAINTS", ())
        if any("PSD" in getattr(c, "__name__", "") for c in supported):
            out.append(name)
    return tuple(out)


def check_solver(option: str, name: object) -> str:
    """``name`` in upper case if it is an installed cvxpy solver for SDPs, else raise.

    Raises
    ------
    ParameterRangeError
        Not a string, or not one of :func:`sdp_solvers` (the message names ``option`` and the
        allowed values).
    """
    allowed = sdp_solvers()
    if not isinstance(name, str) or name.upper() not in allowed:
        hint = "; fallback=None solves without a fallback" if option == "fallback" else ""
        raise ParameterRangeError(
            f"{option} must be one of the installed cvxpy solvers for semidefinite programs "
            f"({', '.join(allowed)}), got {name!r}{hint}"
        )
    return name.upper()


def check_solver_opts(solver: str, opts: Mapping[str, Any] | None) -> dict[str, Any]:
    """Copy of ``opts`` after checking it; Clarabel settings are checked name by name.

    Raises
    ------
    TypeError
        ``opts`` is not a mapping.
    ParameterRangeError
        A key that is not a string, or (for ``"CLARABEL"``) not a Clarabel setting or with a value
        of the wrong type. Other solvers' options are checked by the solver when it runs (a
        rejected one raises ``ParameterRangeError`` then, from :func:`run_problem`).
    """
    if opts is None:
        return {}
    if not isinstance(opts, Mapping):
        raise TypeError(f"solver_opts must be a mapping of option names to values, got {type(opts).__name__}")
    out = dict(opts)
    for key in out:
        if not isinstance(key, str):
            raise ParameterRangeError(f"solver_opts keys must be option names (str), got {key!r}")
    if solver == "CLARABEL":
        import clarabel

        settings = clarabel.DefaultSettings()
        known = sorted(a for a in dir(settings) if not a.startswith("_") and a != "default")
        for key, val in out.items():
            if key in _CVXPY_ONLY:
                continue
            if key not in known:
                close = difflib.get_close_matches(key, known, n=3)
                hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
                raise ParameterRangeError(
                    f"solver_opts[{key!r}] is not a Clarabel setting{hint}; the "
                    f"{len(known)} settings of clarabel {getattr(clarabel, '__version__', '?')} "
                    "are the attributes of clarabel.DefaultSettings()"
                )
            try:
                setattr(settings, key, val)
            except (TypeError, ValueError, OverflowError) as exc:
                raise ParameterRangeError(
                    f"solver_opts[{key!r}] = {val!r} is not a valid Clarabel setting value ({exc})"
                ) from None
    return out


def _bad_option(solver: str, opts: Mapping[str, Any], user: Mapping[str, Any], exc: Exception):
    return ParameterRangeError(
        f"solver_opts: {solver} rejected a setting ({exc}); settings passed: "
        f"{', '.join(sorted(opts))} (from solver_opts: {', '.join(sorted(user)) or 'none'}, the "
        "rest are drise_opt's defaults)"
    )


def _attempt(problem: cp.Problem, solver: str, merged: Mapping[str, Any], warm_start: bool) -> tuple[str, str, float]:
    t0 = time.perf_counter()
    detail = ""
    try:
        with warnings.catch_warnings():
            # cvxpy warns on inaccurate statuses; they are handled explicitly below (fallback or
            # SolverFailure), so the warning would only duplicate that.
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=solver, warm_start=warm_start, **merged)
        status = str(problem.status)
    except cp.error.SolverError as exc:  # the solver crashed or returned no solution
        status, detail = SOLVER_ERROR, f" ({exc})"
    return status, detail, time.perf_counter() - t0


def _attempt_direct(
    direct: DirectClarabel,
    merged: Mapping[str, Any],
    warm_start: bool,
    values: Mapping[cp.Parameter, Any] | None = None,
) -> tuple[str, str, float]:
    t0 = time.perf_counter()
    detail = ""
    try:
        status, _ = direct.solve(merged, warm_start=warm_start, values=values)
    except cp.error.SolverError as exc:
        status, detail = SOLVER_ERROR, f" ({exc})"
    return status, detail, time.perf_counter() - t0


def clarabel_options(tol: float, *, iterative_refinement: bool = True) -> dict[str, dict[str, Any]]:
    """Per-problem Clarabel settings (``problem_opts`` of :func:`run_problem`) at one tolerance.

    The gap and feasibility tolerances are all ``tol``; chordal decomposition is off (it only adds
    overhead for the small dense cones of this package).

    Parameters
    ----------
    tol : float
        ``tol_gap_abs``, ``tol_gap_rel`` and ``tol_feas``.
    iterative_refinement : bool
        ``False`` adds ``iterative_refinement_enable=False`` (default: Clarabel's own setting).

    Returns
    -------
    dict
        ``{"CLARABEL": {...}}``.
    """
    opts: dict[str, Any] = {
        "tol_gap_abs": tol,
        "tol_gap_rel": tol,
        "tol_feas": tol,
        "chordal_decomposition_enable": False,
    }
    if not iterative_refinement:
        opts["iterative_refinement_enable"] = False
    return {"CLARABEL": opts}


class RunInfo(NamedTuple):
    """Outcome of :func:`run_problem`."""

    status: str  #: cvxpy status of the successful attempt (``"optimal"``)
    solver: str  #: solver that produced it
    elapsed: float  #: wall time of all attempts, seconds
    direct: bool  #: True if the solution is in ``direct`` (else in the cvxpy objects)


def run_problem(
    problem: cp.Problem,
    *,
    what: str,
    solver: str = "CLARABEL",
    fallback: str | None = "SCS",
    solver_opts: Mapping[str, Any] | None = None,
    warm_start: bool = False,
    problem_opts: Mapping[str, Mapping[str, Any]] | None = None,
    direct: DirectClarabel | None = None,
    values: Mapping[cp.Parameter, Any] | None = None,
) -> RunInfo:
    """Solve ``problem`` and return ``(status, solver_used, wall_time, direct_used)``.

    Parameters
    ----------
    problem : cvxpy.Problem
        A built problem whose Parameters hold the data.
    what : str
        Name used in the error message (``"min-max SDP"``).
    solver : str
        Primary cvxpy solver name.
    fallback : str or None
        Solver tried once when the primary one fails; ``None`` disables the fallback.
    solver_opts : mapping, optional
        Extra options for the primary solver only.
    warm_start : bool
        Passed to ``cvxpy.Problem.solve``.
    problem_opts : mapping, optional
        Per-solver defaults of this problem (``{"CLARABEL": {...}}``), applied over
        :data:`DEFAULT_SOLVER_OPTS` and under ``solver_opts``.
    direct : DirectClarabel, optional
        Direct Clarabel path of ``problem``; used for the primary solver ``"CLARABEL"`` once
        cvxpy has compiled the problem (i.e. from the second solve on).
    values : mapping, optional
        Parameter values of this solve. The direct path reads them from here; they are
        written into the Parameters before any cvxpy attempt (the Parameters are assumed to
        hold the data already when ``values`` is omitted).

    Raises
    ------
    SolverFailure
        No solver returned ``"optimal"``; ``status`` is the last cvxpy status.
    ParameterRangeError
        A solver rejected one of its settings (cvxpy's ``TypeError``; the message lists the
        settings passed and which came from ``solver_opts``).
    """
    opts = {**_options(solver, problem_opts), **dict(solver_opts or {})}
    loaded = values is None

    def load() -> None:
        nonlocal loaded
        if not loaded:
            assert values is not None  # not loaded: there are values
            for par, val in values.items():
                par.value = val
            loaded = True

    use_direct = direct is not None and solver == "CLARABEL"
    try:
        if use_direct and direct is not None and direct.compiled and direct.prepare(opts):
            status, detail, elapsed = _attempt_direct(direct, opts, warm_start, values)
        else:
            load()
            status, detail, elapsed = _attempt(problem, solver, opts, warm_start)
            if use_direct and direct is not None:
                direct.compiled = True  # cvxpy has compiled it for Clarabel (even if it failed)
            use_direct = False
    except TypeError as exc:  # cvxpy and the direct path raise TypeError on a bad setting
        raise _bad_option(solver, opts, solver_opts or {}, exc) from exc
    except ValueError as exc:  # older SCS: "Error parsing inputs" for an unknown keyword
        if not solver_opts:
            raise
        raise _bad_option(solver, opts, solver_opts, exc) from exc
    if status == cp.OPTIMAL:
        return RunInfo(status, solver, elapsed, use_direct)
    first = f"{solver} returned {status!r}{detail}"
    if fallback is not None and fallback != solver:
        load()
        fb_opts = _options(fallback, problem_opts)
        try:
            status2, detail2, elapsed2 = _attempt(problem, fallback, fb_opts, warm_start)
        except TypeError as exc:
            raise _bad_option(fallback, fb_opts, {}, exc) from exc
        elapsed += elapsed2
        if status2 == cp.OPTIMAL:
            return RunInfo(status2, fallback, elapsed, False)
        raise SolverFailure(
            f"{what} not solved to optimality: {first}; fallback {fallback} returned {status2!r}{detail2}",
            status=status2,
            solver=fallback,
        )
    raise SolverFailure(f"{what} not solved to optimality: {first}", status=status, solver=solver)


def run_ladder(
    problem: cp.Problem,
    tolerances: Sequence[float],
    *,
    what: str,
    solver: str,
    fallback: str | None,
    solver_opts: Mapping[str, Any] | None,
) -> tuple[RunInfo, float]:
    """:func:`run_problem` down a ladder of Clarabel tolerances, the fallback only on the last rung.

    With another primary solver there is one attempt, without per-problem options.

    Parameters
    ----------
    problem : cvxpy.Problem
        The built problem.
    tolerances : sequence of float
        Clarabel tolerances (:func:`clarabel_options`), tried in order until one solves.
    what, solver, fallback, solver_opts
        As for :func:`run_problem`.

    Returns
    -------
    tuple of (RunInfo, float)
        The successful run and its tolerance (NaN with a solver other than Clarabel).
    """
    clarabel = solver == "CLARABEL"
    ladder = tuple(tolerances) if clarabel else (math.nan,)
    for i, tol in enumerate(ladder):
        last = i == len(ladder) - 1
        try:
            info = run_problem(
                problem,
                what=what,
                solver=solver,
                fallback=fallback if last else None,
                solver_opts=solver_opts,
                problem_opts=clarabel_options(tol) if clarabel else None,
            )
        except SolverFailure:
            if last:
                raise
            continue
        return info, tol
    raise AssertionError("unreachable")  # pragma: no cover
