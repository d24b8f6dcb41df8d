"""The least-favourable covariance of a Gelbrich (2-Wasserstein) ball as an SDP (note W3).

The set, its closed forms and the Frank-Wolfe algorithm are in
:mod:`drise_opt.ambiguity.wasserstein`; this is the cvxpy problem (every cvxpy problem lives in
:mod:`drise_opt.sdp`), an independent second solver of the same maximisation
``max mmse(Sigma) s.t. G(Sigma, Sigma_nom) <= radius`` (``papers/derivations/wasserstein_kl.md``).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any, ClassVar

import numpy as np

from ..ambiguity.wasserstein import (
    SDP_FORMS,
    LeastFavourable,
    WassersteinSet,
    _check_joint,
    _is_definite,
    bayes_fields,
    gelbrich_distance,
    nominal_solution,
)
from ..errors import DimensionError, NotPositiveDefiniteError, ParameterRangeError
from ..linalg import check_shape, psd_sqrt, symmetrize, symmetrize_expr

__all__ = ["GelbrichSDP", "cached_sdp", "least_favourable_sdp"]


class GelbrichSDP:
    """The least-favourable-covariance problem as an SDP, built once for sizes ``(n, l)``.

    ``form="sqrt"`` (note W3, eq. (W3.4))::

        maximise   tr(E)
        subject to Sigma - blkdiag(E, 0) >= 0,
                   [[sym(H Y), U], [U, I]] >= 0,   Y = Sigma H,     H = Sigma_nom^{1/2},
                   tr(Sigma) - 2 tr(U) <= radius^2 - tr(Sigma_nom),

    (the auxiliary ``Y`` keeps ``H Sigma H`` DPP). It is exact for a positive definite
    ``Sigma_nom``; a singular one raises :class:`NotPositiveDefiniteError` (use
    ``form="coupling"``). ``form="coupling"`` (note W3.2) replaces the second and third lines by
    ``[[Sigma, Xc], [Xc^T, Sigma_nom]] >= 0``, ``tr(Sigma) - 2 tr(Xc) <= radius^2 - tr(Sigma_nom)``,
    exact for every PSD ``Sigma_nom``.

    Data are divided by ``c = tr(Sigma_nom) / d`` before the solve (the problem is homogeneous:
    ``Sigma*`` scales with ``c``, the squared radius too).

    Solver policy: Clarabel at tolerance ``1e-9``; if it does not report ``"optimal"``, again at
    ``1e-8`` and ``1e-7`` (:attr:`TOLERANCES`; on this problem Clarabel often stops "almost
    solved" at ``1e-9``), then the optional ``fallback`` solver; then
    :class:`~drise_opt.errors.SolverFailure` with the status. The fallback is off by default: SCS
    took about 10 s per solve here and still returned "optimal_inaccurate" (note W3.3).
    Accuracy (note W3.3): the value to about ``1e-8`` relative, the matrices to about ``1e-5``.

    Parameters
    ----------
    n, l : int
        Dimensions of ``x`` and ``y``.
    form : {"sqrt", "coupling"}
    solver : str
        Primary cvxpy solver.
    fallback : str or None
        Solver tried once after the tolerance ladder fails.
    solver_opts : mapping, optional
        Extra options of the primary solver (override the ladder's tolerances).

    Attributes
    ----------
    problem : cvxpy.Problem
        The DPP problem.
    """

    #: Clarabel tolerances tried in turn (gap abs/rel and feasibility).
    TOLERANCES: ClassVar[tuple[float, ...]] = (1e-9, 1e-8, 1e-7)

    def __init__(
        self,
        n: int,
        l: int,
        *,
        form: str = "sqrt",
        solver: str = "CLARABEL",
        fallback: str | None = None,
        solver_opts: dict[str, Any] | None = None,
    ) -> None:
        import cvxpy as cp

        for name, v in (("n", n), ("l", l)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise TypeError(f"{name} must be an int, got {type(v).__name__}")
        if n < 1 or l < 1:
            raise DimensionError(f"n and l must be >= 1, got n = {n}, l = {l}")
        if form not in SDP_FORMS:
            raise ParameterRangeError(f"form must be one of {SDP_FORMS}, got {form!r}")
        self.n, self.l, self.form = int(n), int(l), form
        self.solver, self.fallback, self.solver_opts = solver, fallback, dict(solver_opts or {})
        d = self.n + self.l
        self.budget = cp.Parameter(name="radius2_minus_tr_Sigma_nom")
        self.Sigma = cp.Variable((d, d), symmetric=True, name="Sigma")
        self.E = cp.Variable((n, n), symmetric=True, name="E")
        zero_xy, zero_yy = np.zeros((n, l)), np.zeros((l, l))
        cons = [self.Sigma - cp.bmat([[self.E, zero_xy], [zero_xy.T, zero_yy]]) >> 0]
        if form == "sqrt":
            self.data = cp.Parameter((d, d), symmetric=True, name="Sigma_nom_sqrt")
            self.U = cp.Variable((d, d), symmetric=True, name="U")
            self.Y = cp.Variable((d, d), name="Y")  # = Sigma @ Sigma_nom^{1/2}
            HY = self.data @ self.Y
            M = symmetrize_expr(HY)  # = Sigma_nom^{1/2} Sigma Sigma_nom^{1/2}
            cons += [
                self.Y == self.Sigma @ self.data,
                cp.bmat([[M, self.U], [self.U, np.eye(d)]]) >> 0,
                cp.trace(self.Sigma) - 2.0 * cp.trace(self.U) <= self.budget,
            ]
        else:
            self.data = cp.Parameter((d, d), symmetric=True, name="Sigma_nom")
            self.Xc = cp.Variable((d, d), name="cross_covariance")
            cons += [
                cp.bmat([[self.Sigma, self.Xc], [self.Xc.T, self.data]]) >> 0,
                cp.trace(self.Sigma) - 2.0 * cp.trace(self.Xc) <= self.budget,
            ]
        self.problem = cp.Problem(cp.Maximize(cp.trace(self.E)), cons)

    def is_dpp(self) -> bool:
        """True when the built problem follows the DPP rules (compiled once, re-solved with new data)."""
        return bool(self.problem.is_dpp())

    def __repr__(self) -> str:
        return f"GelbrichSDP(n={self.n}, l={self.l}, form={self.form!r}, solver={self.solver!r})"

    def solve(self, Sigma_nom: np.ndarray, radius: float) -> LeastFavourable:
        """Solve for new data.

        Parameters
        ----------
        Sigma_nom : ndarray, shape (n + l, n + l)
            Nominal joint covariance.
        radius : float
            ``>= 0``; 0 returns the nominal solution without a solve.

        Raises
        ------
        DimensionError, SymmetryError, NotPSDError, NotPositiveDefiniteError
            Bad data (``form="sqrt"`` also needs ``Sigma_nom`` definite).
        SolverFailure
            No attempt returned ``"optimal"`` (carries the status).
        """
        t0 = time.perf_counter()
        radius = WassersteinSet(radius)._scalar_radius()
        d = self.n + self.l
        Sigma_nom = _check_joint("Sigma_nom", Sigma_nom, self.n)
        check_shape("Sigma_nom", Sigma_nom, (d, d))
        if radius == 0.0:
            return nominal_solution(Sigma_nom, self.n)
        if self.form == "sqrt" and not _is_definite(Sigma_nom):
            raise NotPositiveDefiniteError(
                'form="sqrt" of the Gelbrich SDP needs a positive definite Sigma_nom (smallest eigenvalue '
                f'{np.linalg.eigvalsh(Sigma_nom)[0]:.3g}); use form="coupling"'
            )
        c = float(np.trace(Sigma_nom)) / d
        Sn = Sigma_nom / c
        self.data.value = psd_sqrt(Sn) if self.form == "sqrt" else Sn
        self.budget.value = radius * radius / c - float(np.trace(Sn))
        status, used, tol = self._run()
        Sigma = symmetrize(np.asarray(self.Sigma.value, dtype=float)) * c
        stats = self.problem.solver_stats
        iters = int(stats.num_iters) if stats is not None and stats.num_iters is not None else -1
        return LeastFavourable(
            **bayes_fields(Sigma, self.n),
            distance=gelbrich_distance(Sigma, Sigma_nom),
            radius=radius,
            algorithm=f"sdp-{self.form}",
            iterations=iters,
            residual=math.nan,
            gap=math.nan,
            multiplier=math.nan,
            status=status,
            solver=used,
            tolerance=tol,
            solve_time=time.perf_counter() - t0,
        )

    def _run(self) -> tuple[str, str, float]:
        from .runner import run_ladder

        what = f"Gelbrich SDP ({self.form} form)"
        info, tol = run_ladder(
            self.problem,
            self.TOLERANCES,
            what=what,
            solver=self.solver,
            fallback=self.fallback,
            solver_opts=self.solver_opts,
        )
        return str(info[0]), str(info[1]), tol  # (status, solver used, ...)

    def for_size(self, n: int, l: int) -> GelbrichSDP:
        """This problem if it has sizes ``(n, l)``, else a sibling with the same settings (built once).

        Parameters
        ----------
        n, l : int
            State and measurement dimensions.
        """
        if (n, l) == (self.n, self.l):
            return self
        sib = self.__dict__.setdefault("_siblings", {})
        if (n, l) not in sib:
            sib[(n, l)] = GelbrichSDP(
                n, l, form=self.form, solver=self.solver, fallback=self.fallback, solver_opts=self.solver_opts
            )
        return sib[(n, l)]


@functools.lru_cache(maxsize=32)
def cached_sdp(n: int, l: int, form: str = "sqrt") -> GelbrichSDP:
    """A :class:`GelbrichSDP` with default settings, built once per ``(n, l, form)``.

    Not thread-safe: the problem holds its Parameters' values between ``solve`` calls.

    Parameters
    ----------
    n, l : int
        State and measurement dimensions.
    form : {"sqrt", "coupling"}
        The SDP's form (see :class:`GelbrichSDP`).
    """
    return GelbrichSDP(n, l, form=form)


def least_favourable_sdp(Sigma_nom: np.ndarray, n: int, radius: float, *, form: str = "sqrt") -> LeastFavourable:
    """One-shot SDP solve with a cached problem (see :class:`GelbrichSDP`).

    Parameters
    ----------
    Sigma_nom : ndarray, shape (n + l, n + l)
        Nominal joint covariance of ``(x, y)``.
    n : int
        State dimension (``1 <= n < n + l``).
    radius : float
        Gelbrich radius ``>= 0``.
    form : {"sqrt", "coupling"}
        The SDP's form (see :class:`GelbrichSDP`).
    """
    S = np.asarray(Sigma_nom, dtype=float)
    if S.ndim != 2 or S.shape[0] != S.shape[1]:
        raise DimensionError(f"Sigma_nom must be a square 2-D array, got shape {S.shape}")
    if form not in SDP_FORMS:
        raise ParameterRangeError(f"form must be one of {SDP_FORMS}, got {form!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n < S.shape[0]:
        raise DimensionError(f"n must be an int with 1 <= n < {S.shape[0]}, got {n!r}")
    return cached_sdp(int(n), S.shape[0] - int(n), form).solve(S, radius)
