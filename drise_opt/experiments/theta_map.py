"""The closed-form theta map: where DRE / DRISE equal the numerical min-max SDP over a theta grid.

:func:`theta_map` runs :func:`drise_opt.verify.verify_run` (the closed form against
:class:`drise_opt.sdp.MinimaxProblem` along one run) at every ``(state_set, noise_set)`` pair of a
grid and tabulates the summary of each; :func:`map_markdown` writes the table of
``papers/derivations/theta_map.md`` (``python papers/derivations/run_theta_map.py``). It is a
deterministic experiment: one given record ``Y``, no Monte Carlo.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..ambiguity import MomentSet
from ..errors import IndefiniteInnovationError, SolverFailure
from ..systems import LTVSystem
from ..verify import verify_run

__all__ = ["MAP_COLUMNS", "theta_map", "default_grid", "map_markdown"]

#: Columns of :func:`theta_map`'s table (the statistics are :meth:`Verification.summary`'s).
MAP_COLUMNS = (
    "method",
    "form",
    "theta1x",
    "theta2x",
    "theta3x",
    "theta1v",
    "theta2v",
    "theta3v",
    "status",
    "steps_checked",
    "max_gain_err",
    "max_gain_rel_err",
    "max_cov_rel_err",
    "max_gap",
    "max_rel_excess",
    "min_rel_bound_slack",
    "worst_state_is_theta2",
)
_NAN_SUMMARY = {
    "steps_checked": 0,
    "max_gain_err": np.nan,
    "max_gain_rel_err": np.nan,
    "max_cov_rel_err": np.nan,
    "max_gap": np.nan,
    "max_rel_excess": np.nan,
    "min_rel_bound_slack": np.nan,
    "worst_state_is_theta2": None,
}


def theta_map(
    system: LTVSystem,
    x0: np.ndarray,
    P0: np.ndarray,
    Y: np.ndarray,
    U: np.ndarray | None = None,
    *,
    method: str = "dre",
    grid: list[tuple[MomentSet, MomentSet]] | None = None,
    every: int = 10,
    progress: bool = False,
) -> Any:
    """:func:`~drise_opt.verify.verify_run` over a grid of ``(state_set, noise_set)`` pairs: a
    ``pandas.DataFrame`` with one row per checked point and form (:data:`MAP_COLUMNS`).

    DRISE in the paper form raises :class:`~drise_opt.errors.IndefiniteInnovationError` when
    ``theta2^x < theta2^v``; such points are recorded with ``status`` = the error's class name and
    then checked in the consistent form (a second row). A point where the SDP fails (or its
    result fails its consistency checks) is recorded with ``status = "SolverFailure"``; the
    statistics of a row whose ``status`` is not ``"ok"`` are NaN.

    Parameters
    ----------
    system : LTVSystem
        For ``method="drise"`` with an unknown input ``G``.
    x0, P0, Y, U
        As for the filters' ``run``.
    method : {"dre", "drise"}
        The closed form checked.
    grid : list of (MomentSet, MomentSet), optional
        ``(state_set, noise_set)`` pairs (default :func:`default_grid`).
    every : int
        Check every ``every``-th step.
    progress : bool
        Show a progress bar over the points.
    """
    import pandas as pd

    if grid is None:
        grid = default_grid()
    rows = []
    it = grid
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(grid, desc=f"theta map ({method})", unit="point")
    for sx, sv in it:
        forms = ["paper"] if method == "dre" else ["paper", "consistent"]
        for form in forms:
            base = {
                "method": method,
                "form": form,
                "theta1x": sx.theta1,
                "theta2x": sx.theta2,
                "theta3x": sx.theta3,
                "theta1v": sv.theta1,
                "theta2v": sv.theta2,
                "theta3v": sv.theta3,
            }
            try:
                v = verify_run(system, x0, P0, Y, U, method=method, state_set=sx, noise_set=sv, form=form, every=every)
            except (IndefiniteInnovationError, SolverFailure) as err:
                rows.append({**base, "status": type(err).__name__, **_NAN_SUMMARY})
                continue
            rows.append({**base, "status": "ok", **v.summary()})
            if method == "drise" and form == "paper":
                break  # the consistent form only where the paper form fails
    return pd.DataFrame(rows, columns=list(MAP_COLUMNS))


def default_grid() -> list[tuple[MomentSet, MomentSet]]:
    """The theta grid of ``papers/derivations/closed_form_checks.md`` (50 pairs)."""
    g = []
    for t2x, t2v in ((1.0, 1.0), (1.2, 1.0), (1.0, 1.2), (1.5, 1.2), (1.2, 1.5)):
        for t1x in (1.0, 0.5):
            for t3x, t3v in ((0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5), (2.0, 2.0)):
                g.append((MomentSet(t1x, t2x, t3x), MomentSet(1.0, t2v, t3v)))
    return g


def map_markdown(rows: Any) -> str:
    """Markdown table of :func:`theta_map`'s rows.

    Parameters
    ----------
    rows : pandas.DataFrame
        What :func:`theta_map` returned.
    """
    head = (
        "| method | form | theta2x | theta2v | theta1x | theta3x | theta3v | max gain err | max rel. cov err "
        "| max gap | rel. excess J(K_closed) | rel. bound slack | Sigma = theta2 P |"
    )
    out = [head, "|" + "---|" * 13]
    for _, r in rows.iterrows():
        cells = [r["method"], r["form"], r["theta2x"], r["theta2v"], r["theta1x"], r["theta3x"], r["theta3v"]]
        if r["status"] != "ok":
            cells += [r["status"], "", "", "", "", ""]
        else:
            cells += [
                f"{r['max_gain_err']:.1e}",
                f"{r['max_cov_rel_err']:.1e}",
                f"{r['max_gap']:.1e}",
                f"{r['max_rel_excess']:.1e}",
                f"{r['min_rel_bound_slack']:.1e}",
                str(r["worst_state_is_theta2"]),
            ]
        out.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(out) + "\n"
