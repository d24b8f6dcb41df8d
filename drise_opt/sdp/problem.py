"""Reusable min-max / max-min problem object and the one-shot ``solve_minimax``.

The cvxpy problems are built once per ``(n, l, p)`` with Parameters (DPP) and re-solved with new
``(P, C, R, G)`` data and, optionally, new moment sets. The first solve goes through cvxpy (which
compiles the problems); re-solves call Clarabel directly on cvxpy's cached conic data
(:mod:`drise_opt.sdp.conic`), which gives the same numbers without cvxpy's per-solve overhead.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

import numpy as np

from .._docs import fill_doc
from ..ambiguity.moment import MomentSet
from ..ambiguity.protocol import AmbiguitySet, check_set
from ..ambiguity.wasserstein import WassersteinSet
from ..errors import DimensionError, ParameterRangeError, RankConditionError, SolverFailure
from ..linalg import symmetrize
from . import closed_form
from .closed_form import WorstCase, lmmse_gain, worst_case_mse
from .data import SdpData, is_moment_set, prepare_data
from .gelbrich_dual import GelbrichMinimax, gelbrich_minimax
from .maxmin_sdp import MaxminSDP
from .minimax_sdp import MinimaxSDP, _shift_scale
from .result import MinimaxResult
from .runner import RunInfo, check_solver, check_solver_opts, run_problem
from .sets import SetsSDP, SetWorstCase

__all__ = ["CHECK_RTOL", "MinimaxProblem", "solve_minimax", "worst_case"]

MaxminMode = Literal["sdp", "closed_form"]
MAXMIN_MODES = ("sdp", "closed_form")

#: Default relative tolerance of the consistency checks of a result (MinimaxProblem.check_rtol).
#: The min-max SDP runs at 1e-9 and the max-min SDP at 1e-8; on random instances (theta2 up to
#: 1e4, both means shifting, units up to 1e+-6) the checked quantities agree to ~1e-7 at worst.
CHECK_RTOL: float = 1e-6

#: Default ambiguity set (the nominal distribution only); MomentSet is frozen, so sharing is safe.
NOMINAL = MomentSet()


def _resolve_sets(state_set: object, noise_set: object, joint_set: object):
    """Validate the sets (protocol, subclass rule); a joint set excludes non-nominal state/noise sets."""
    if joint_set is not None:
        js = check_set("joint_set", joint_set)
        for name, s in (("state_set", state_set), ("noise_set", noise_set)):
            if not (s is NOMINAL or (is_moment_set(s) and s.is_nominal)):
                raise ParameterRangeError(
                    f"{name} must be left at its default when joint_set is given (a joint set "
                    f"describes the law of (x, y) as a whole), got {s!r}"
                )
        return None, None, js
    return check_set("state_set", state_set), check_set("noise_set", noise_set), None


def _nominal_or(s: AmbiguitySet | None) -> AmbiguitySet | None:
    """``None`` (the nominal, fixed) for a nominal set, else the set."""
    return None if s is None or s.is_nominal else s


def worst_case(
    K: np.ndarray,
    P: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    state_set: AmbiguitySet = NOMINAL,
    noise_set: AmbiguitySet = NOMINAL,
    *,
    joint_set: AmbiguitySet | None = None,
    L_P: np.ndarray | None = None,
    L_R: np.ndarray | None = None,
    solver: str = "CLARABEL",
    fallback: str | None = "SCS",
) -> WorstCase:
    """Exact worst-case MSE of a *given* gain ``K`` over any ambiguity sets.

    Moment sets (both :class:`~drise_opt.MomentSet`, no joint set): the closed form of the
    derivation note's Theorem 1 (:func:`drise_opt.sdp.closed_form.worst_case`, ``L_P``, ``L_R``
    passed on). Any other sets: the worst-case SDP of :mod:`drise_opt.sdp.sets` (exact; see there).
    ``J(K) - minimax_value`` certifies (``~0``) or refutes min-max optimality of ``K``.

    Parameters
    ----------
    K : ndarray, shape (n, l)
    P, C, R : ndarray
        Nominal prior covariance, measurement matrix, noise covariance.
    state_set, noise_set : AmbiguitySet
        Independent sets on the state and the noise.
    joint_set : AmbiguitySet, optional
        A set on the joint covariance of ``(x, y)`` instead.
    L_P, L_R : ndarray, optional
        Factors with ``L L^T = P``, ``R`` for the closed form (computed when omitted).
    solver, fallback : str
        cvxpy solvers of the worst-case SDP (other sets than moment sets).

    Returns
    -------
    WorstCase
        With a joint set, ``state_cov`` / ``noise_cov`` are the ``x`` and ``y`` blocks of the
        worst member and the shifts those of ``x`` and ``y``.
    """
    sx, sv, js = _resolve_sets(state_set, noise_set, joint_set)
    if js is None and is_moment_set(sx) and is_moment_set(sv):
        return closed_form.worst_case(K, P, C, R, sx, sv, L_P=L_P, L_R=L_R)
    P, C, R = (np.asarray(a, dtype=float) for a in (P, C, R))
    sdp = SetsSDP(
        P.shape[0],
        R.shape[0],
        state_set=_nominal_or(sx),
        noise_set=_nominal_or(sv),
        joint_set=js,
        solver=solver,
        fallback=fallback,
    )
    return sdp.worst_case(np.asarray(K, dtype=float), P, C, R)


class MinimaxProblem:
    """One-step distributionally robust estimation problem, built once, solved many times.

    Nominal prior ``x ~ N(x_bar, P)`` (with ``G``: ``x = x_bar + G d + e``, ``e ~ N(0, P)``,
    ``d`` unknown), ``y = C x + v``, ``v ~ N(0, R)`` independent of ``x``; moment sets ``F_x``,
    ``F_v`` of the paper's Section 3; affine estimators ``x_hat = x_bar + K (y - C x_bar)``
    (with ``(I - K C) G = 0`` when ``p > 0``).

    Parameters
    ----------
    n, l : int
        State and measurement dimensions.
    p : int
        Unknown-input dimension (``0``: none), ``p <= l``.
    state_set, noise_set : MomentSet
        Default ambiguity sets ``F_x`` and ``F_v`` (may be overridden per solve).
    joint_set : AmbiguitySet, optional
        A set on the joint law of ``(x, y)`` instead of the two sets.
    solver : str
        Primary cvxpy solver (``"CLARABEL"``).
    fallback : str or None
        Solver tried when the primary one fails (``"SCS"``); ``None`` disables it.
    solver_opts : mapping, optional
        Extra options for the primary solver.
    maxmin : {"sdp", "closed_form"}
        ``"sdp"`` solves the max-min SDP; ``"closed_form"`` uses the proved least-favourable
        member ``(theta2^x P, theta2^v R)`` instead (note Theorem 3) and skips that solve.
    warm_start : bool
        Passed to cvxpy (for Clarabel: re-use of the cached solver object; see ``runner``).
    direct : bool
        Re-solve through Clarabel directly on cvxpy's cached conic data (default, used when
        ``solver`` is ``"CLARABEL"``): the first solve goes through ``cvxpy.Problem.solve``
        (which compiles the problem), later ones hand Clarabel the same data and settings
        without cvxpy's per-solve overhead and read the results from Clarabel's output (see
        :mod:`drise_opt.sdp.conic`); the numbers equal those of a cvxpy solve. ``False``: every
        solve goes through cvxpy.
    check_rtol : float
        Relative tolerance of the consistency checks every result must pass before it is
        returned (see :meth:`_check_consistency`: the SDP optimum against the exact worst case of
        the returned gain, max-min <= min-max, the max-min value against Theorem 3, no gap
        without the cross term); ``0 < check_rtol < 1``, default :data:`CHECK_RTOL`.

    Raises
    ------
    ParameterRangeError
        ``maxmin`` not one of ``"sdp"``, ``"closed_form"``; ``solver`` or ``fallback`` not an
        installed cvxpy solver that handles semidefinite cones; a ``solver_opts`` key that is
        not a setting of the (Clarabel) primary solver or a value of the wrong type;
        ``check_rtol`` out of range.

    Notes
    -----
    The data are solved in balanced units (:class:`~drise_opt.sdp.data.SdpData`): a diagonal
    change of measurement units ``y -> T y`` (``C -> T C``, ``R -> T R T``) gives the same result
    with ``K -> K T^{-1}`` (values unchanged), and a common change of state units ``x -> c x``
    the same with ``K -> c K`` (values times ``c^2``). A change of the units of single state
    components ``x -> D x`` changes the problem itself when both means shift (the MSE is the
    trace in the caller's units, so it weights the components differently); without the cross
    term (``theta3^x theta3^v = 0``) the gain is the same in both (``K -> D K``).

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt import MomentSet
    >>> prob = MinimaxProblem(2, 1, state_set=MomentSet(theta2=1.1))
    >>> res = prob.solve(np.eye(2), np.array([[1.0, 0.0]]), np.array([[0.5]]))
    >>> round(float(res.gain[0, 0]), 6)  # Kalman gain with 1.1 P: 1.1 / (1.1 + 0.5)
    0.6875
    >>> bool(abs(res.gap) < 1e-6)
    True
    """

    def __init__(
        self,
        n: int,
        l: int,
        p: int = 0,
        state_set: AmbiguitySet = NOMINAL,
        noise_set: AmbiguitySet = NOMINAL,
        *,
        joint_set: AmbiguitySet | None = None,
        solver: str = "CLARABEL",
        fallback: str | None = "SCS",
        solver_opts: Mapping[str, Any] | None = None,
        maxmin: MaxminMode = "sdp",
        warm_start: bool = False,
        direct: bool = True,
        check_rtol: float = CHECK_RTOL,
    ) -> None:
        for name, v in (("n", n), ("l", l), ("p", p)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise TypeError(f"{name} must be an int, got {type(v).__name__}")
        if n < 1 or l < 1:
            raise DimensionError(f"n and l must be >= 1, got n = {n}, l = {l}")
        if not 0 <= p <= l:
            raise DimensionError(f"p must satisfy 0 <= p <= l = {l}, got p = {p}")
        if not isinstance(maxmin, str) or maxmin not in MAXMIN_MODES:
            raise ParameterRangeError(f"maxmin must be one of {', '.join(map(repr, MAXMIN_MODES))}, got {maxmin!r}")
        if (
            isinstance(check_rtol, bool)
            or not isinstance(check_rtol, (int, float, np.floating))
            or not 0.0 < float(check_rtol) < 1.0
        ):
            raise ParameterRangeError(f"check_rtol must be a number in (0, 1), got {check_rtol!r}")
        self.n, self.l, self.p = int(n), int(l), int(p)
        _resolve_sets(state_set, noise_set, joint_set)
        self.state_set, self.noise_set, self.joint_set = state_set, noise_set, joint_set
        self.solver = check_solver("solver", solver)
        self.fallback = None if fallback is None else check_solver("fallback", fallback)
        self.solver_opts = check_solver_opts(self.solver, solver_opts)
        self.check_rtol = float(check_rtol)
        self.maxmin = maxmin
        self.warm_start = warm_start
        self.direct = bool(direct)
        self._minimax = MinimaxSDP(self.n, self.l, self.p)
        self._maxmin = MaxminSDP(self.n, self.l, self.p) if maxmin == "sdp" else None

    # ------------------------------------------------------------------ inspection
    @property
    def problems(self) -> tuple:
        """The built cvxpy problems (min-max first, then max-min if built).

        After a re-solve through the direct path their Parameters, variables and duals still
        hold the values of the last solve that went through cvxpy; the numbers of the latest
        solve are in its :class:`MinimaxResult`.
        """
        probs = [self._minimax.problem]
        if self._maxmin is not None:
            probs.append(self._maxmin.problem)
        return tuple(probs)

    def is_dpp(self) -> bool:
        """True when every built cvxpy problem follows the DPP rules (compiled once)."""
        return all(pr.is_dpp() for pr in self.problems)

    # ------------------------------------------------------------------ solving
    def _run(self, sdp, what: str) -> RunInfo:
        return run_problem(
            sdp.problem,
            what=what,
            problem_opts=sdp.SOLVER_OPTS,
            solver=self.solver,
            fallback=self.fallback,
            solver_opts=self.solver_opts,
            warm_start=self.warm_start,
            direct=sdp.direct if self.direct else None,
            values=sdp.values,
        )

    @fill_doc
    def solve(
        self,
        P: np.ndarray,
        C: np.ndarray,
        R: np.ndarray,
        G: np.ndarray | None = None,
        *,
        state_set: AmbiguitySet | None = None,
        noise_set: AmbiguitySet | None = None,
        joint_set: AmbiguitySet | None = None,
    ) -> MinimaxResult:
        """Solve with new data (and optionally new sets).

        Parameters
        ----------
        {sdp_PCR}
        G : array_like, shape (n, p), optional
            Unknown-input direction; required iff the problem was built with ``p > 0``.
        state_set, noise_set, joint_set : AmbiguitySet, optional
            Override the sets given at construction (a ``joint_set`` given here replaces the
            state and noise sets).

        Returns
        -------
        MinimaxResult

        Raises
        ------
        DimensionError, NotPSDError, NotPositiveDefiniteError, SymmetryError, RankConditionError
            Bad data (all ``ValueError`` subclasses; the message names the argument).
        SolverFailure
            A solver did not return ``"optimal"`` (carries the status).
        """
        if joint_set is not None:
            sx, sv, js = _resolve_sets(NOMINAL, NOMINAL, joint_set)
        else:
            sx, sv, js = _resolve_sets(
                self.state_set if state_set is None else state_set,
                self.noise_set if noise_set is None else noise_set,
                self.joint_set if state_set is None and noise_set is None else None,
            )
        if G is None and self.p:
            raise DimensionError(f"G of shape ({self.n}, {self.p}) is required (built with p = {self.p})")
        if G is not None and self.p == 0 and np.asarray(G).size:
            raise DimensionError(f"G must be None for a problem built with p = 0, got shape {np.asarray(G).shape}")
        data = prepare_data(P, C, R, G, n=self.n, l=self.l, p=self.p)
        if js is None and is_moment_set(sx) and is_moment_set(sv):
            return self._solve_data(data, sx, sv)
        return self._solve_sets(data, sx, sv, js)

    def worst_case(
        self,
        K: np.ndarray,
        P: np.ndarray,
        C: np.ndarray,
        R: np.ndarray,
        *,
        state_set: AmbiguitySet | None = None,
        noise_set: AmbiguitySet | None = None,
        joint_set: AmbiguitySet | None = None,
    ) -> WorstCase:
        """Exact worst case of the gain ``K`` over this problem's sets (or the ones given).

        See :func:`drise_opt.sdp.worst_case`.

        Parameters
        ----------
        K : ndarray, shape (n, l)
            The gain.
        P, C, R : ndarray
            Nominal prior covariance, measurement matrix, noise covariance.
        state_set, noise_set, joint_set : AmbiguitySet, optional
            Sets to use instead of the problem's own (none given: the problem's).
        """
        if joint_set is None and state_set is None and noise_set is None:
            joint_set = self.joint_set
        return worst_case(
            K,
            P,
            C,
            R,
            self.state_set if state_set is None else state_set,
            self.noise_set if noise_set is None else noise_set,
            joint_set=joint_set,
            solver=self.solver,
            fallback=self.fallback,
        )

    def _solve_sets(self, data: SdpData, sx, sv, js) -> MinimaxResult:
        """Any protocol sets (:mod:`drise_opt.sdp.sets`): no DPP re-solve, three SDPs at most.

        Without a mean ball on either side the max-min SDP's minimum-MSE gain is the saddle
        point (the adversary's problem is linear in the covariances, the estimator's convex in
        the gain: Sion), so one SDP gives the gain and the max-min value. With a mean ball the
        lifted saddle-point SDP gives the min-max gain and value and the mean-free max-min SDP
        the max-min value. In both cases the gain is certified by the worst-case SDP:
        ``minimax_value`` is its exact worst case ``J(K)``.

        A joint :class:`~drise_opt.ambiguity.WassersteinSet` (``p = 0``) gets one more step: the
        SDP's gain, accurate to ~1e-5 only (the optimal moment is read off a flat optimum), is
        polished by Newton's method on the Gelbrich dual (:mod:`drise_opt.sdp.gelbrich_dual`, an
        independent formulation); the dual's minimum must equal the saddle-point SDP's optimum and
        the worst-case SDP's value of the polished gain (``check_rtol``), and the result's worst
        case is the dual's.
        """
        P, C, R, G = data.caller
        Gc = G if self.p else None
        sdp = SetsSDP(
            self.n,
            self.l,
            self.p,
            state_set=_nominal_or(sx),
            noise_set=_nominal_or(sv),
            joint_set=js,
            solver=self.solver,
            fallback=self.fallback,
            solver_opts=self.solver_opts,
        )
        xm, Kxm = sdp.maxmin(P, C, R, Gc, lifted=False)
        if any(sdp.has_mean_balls):
            sp, K = sdp.maxmin(P, C, R, Gc, lifted=True)
        else:
            sp, K = xm, Kxm
        solvers = sorted({xm.solver, sp.solver})
        solver = solvers[0] if len(solvers) == 1 else ", ".join(solvers)
        polished = _gelbrich_polish(js, P, C, R, K) if not self.p else None
        if polished is not None:
            # a joint Gelbrich ball: the SDP's gain polished to round-off by Newton on the
            # Gelbrich dual (module gelbrich_dual: the SDP's matrices are good to ~1e-5 only);
            # the worst-case SDP of the polished gain certifies the dual's value
            source, K, v = "gelbrich-dual", polished.gain, polished.value
            check = sdp.worst_case(K, P, C, R)
            if abs(check.value - v) > self.check_rtol * abs(v):
                raise SolverFailure(
                    f"min-max result failed its consistency checks (check_rtol = {self.check_rtol:g}): the "
                    f"Gelbrich dual's worst case {v:.10g} of its gain differs from the worst-case SDP's "
                    f"{check.value:.10g} by {abs(check.value - v) / abs(v):.2e} relative",
                    status="inconsistent",
                    solver=solver,
                )
            n, Z = self.n, polished.worst_cov
            wc = SetWorstCase(
                value=v,
                state_shift=np.zeros(n),
                noise_shift=np.zeros(self.l),
                state_cov=Z[:n, :n],
                noise_cov=Z[n:, n:],
                error_moment=polished.error_moment,
            )
        else:
            source = "saddle"
            K_mult = sdp.multiplier_gain  # of the SDP that gave K
            wc = sdp.worst_case(K, P, C, R)
            if abs(sp.value - wc.value) > self.check_rtol * abs(wc.value) and K_mult is not None:
                # the minimum-MSE gain of the SDP's moment can miss (a face of optimal moments, read
                # off inaccurately); the LMI's multiplier is the second candidate: keep the better one
                if self.p:  # onto K F = G exactly (caller's units)
                    F = C @ Gc
                    K_mult = K_mult - np.linalg.solve(F.T @ F, (K_mult @ F - Gc).T).T @ F.T
                wc2 = sdp.worst_case(K_mult, P, C, R)
                if wc2.value < wc.value:
                    K, wc = K_mult, wc2
        v, tol = wc.value, self.check_rtol * abs(wc.value)
        found = []
        if abs(sp.value - v) > tol:
            found.append(
                f"saddle-point SDP optimum {sp.value:.10g} differs from the exact worst case "
                f"J(K) = {v:.10g} of its gain by {abs(sp.value - v) / abs(v):.2e} relative"
            )
        if xm.value > v + tol:
            found.append(f"max-min value {xm.value:.10g} exceeds the min-max value {v:.10g}")
        if found:
            raise SolverFailure(
                f"min-max result failed its consistency checks (check_rtol = {self.check_rtol:g}): " + "; ".join(found),
                status="inconsistent",
                solver=solver,
            )
        return MinimaxResult(
            gain=K,
            minimax_value=v,
            maxmin_value=xm.value,
            gap=v - xm.value,
            worst_state_cov=wc.state_cov,
            worst_noise_cov=wc.noise_cov,
            worst_state_shift=wc.state_shift,
            worst_noise_shift=wc.noise_shift,
            posterior_cov=wc.error_moment,
            status=sp.status,
            solve_time=xm.solve_time + (sp.solve_time if sp is not xm else 0.0),
            maxmin_gain=Kxm,
            maxmin_state_cov=xm.state_cov,
            maxmin_noise_cov=xm.noise_cov,
            lifted_maxmin_value=sp.value,
            solver=solver,
            sdp_value=sp.value,
            gain_source=source,
        )

    def _unbiased(self, K: np.ndarray, data: SdpData) -> np.ndarray:
        """Orthogonal projection of ``K`` onto ``{K : K F = G}`` (identity when ``p = 0``)."""
        if not self.p or not np.all(np.isfinite(K)):
            return K
        F = data.F
        return K - np.linalg.solve(F.T @ F, (K @ F - data.G).T).T @ F.T

    def _solve_data(self, data: SdpData, sx: MomentSet, sv: MomentSet) -> MinimaxResult:
        # The SDPs and every least-squares step work in balanced units (SdpData); the exact
        # worst case J(K) is evaluated in the caller's units (products only, which do not mind
        # the units), and everything is reported in the caller's units.
        n = self.n
        Gb = data.G if self.p else None
        Fb = data.F if self.p else None
        P0, C0, R0, _ = data.caller
        L_P0, L_R0 = data.caller_factors()

        # --- min-max SDP -------------------------------------------------------------------
        self._minimax.set_data(data, sx, sv)
        status, used_mm, t_mm, direct_mm = self._run(self._minimax, "min-max SDP")
        mm = self._minimax.extract(direct=direct_mm)

        # Gain recovery (note Section 6): an interior-point solve determines the gain only to
        # about sqrt(tol). Two candidates: the SDP's own gain (the multiplier of its Schur LMI,
        # "primal") and K* = argmin_K f(K, T) for the saddle-point moment T (the SDP's primal
        # solution), "dual" by the note's naming. Keep the one with the lower exact worst-case
        # MSE J(K) (Theorem 1), after projecting both onto K F = G exactly: a candidate that
        # violates the constraint by 1e-11 can look better than the constrained optimum.
        T = mm.saddle_moment
        Jx = np.hstack([data.L_P, np.zeros((n, self.l))])
        Jy = np.hstack([data.CL, data.L_R])
        moments = (Jx @ T @ Jx.T, Jx @ T @ Jy.T, Jy @ T @ Jy.T)
        K_dual, _ = lmmse_gain(*moments, Gb, Fb)
        lifted = data.weighted_trace(_error_moment(K_dual, *moments))
        candidates = [("primal", self._unbiased(mm.gain, data)), ("dual", self._unbiased(K_dual, data))]
        scored = []
        for src, Kb in candidates:
            if not np.all(np.isfinite(Kb)):
                continue
            K = data.caller_gain(Kb)
            J = worst_case_mse(K, P0, C0, R0, sx, sv, L_P=L_P0, L_R=L_R0)
            scored.append((J, src, K))
        if not scored:
            raise SolverFailure(
                "min-max SDP returned no finite gain (both gain candidates contain NaN or inf)",
                status="inconsistent",
                solver=used_mm,
            )
        _, gain_source, K = min(scored, key=lambda item: item[0])
        wc = closed_form.worst_case(K, P0, C0, R0, sx, sv, L_P=L_P0, L_R=L_R0)

        # --- max-min -----------------------------------------------------------------------
        if self._maxmin is not None:
            self._maxmin.set_data(data, sx, sv)
            _, used_xm, t_xm, direct_xm = self._run(self._maxmin, "max-min SDP")
            xm = self._maxmin.extract(direct=direct_xm)
            Sx, Sv, maxmin_sdp = xm.state_cov, xm.noise_cov, xm.value * data.scale
        else:
            used_xm, t_xm = "closed_form", 0.0
            Sx, Sv = sx.theta2 * data.P, sv.theta2 * data.R
            maxmin_sdp = None
        Kmm, _ = lmmse_gain(Sx, Sx @ data.C.T, data.C @ Sx @ data.C.T + Sv, Gb, Fb)
        # Theorem 3: the least-favourable member is (theta2^x P, theta2^v R); its minimum MSE
        St, Vt = sx.theta2 * data.P, sv.theta2 * data.R
        th3 = (St, St @ data.C.T, data.C @ St @ data.C.T + Vt)
        K3, _ = lmmse_gain(*th3, Gb, Fb)
        theorem3 = data.weighted_trace(_error_moment(K3, *th3))
        maxmin_value = theorem3 if maxmin_sdp is None else maxmin_sdp

        minimax_value = wc.value
        sdp_value = mm.value * data.scale
        solver = used_mm if used_mm == used_xm or used_xm == "closed_form" else (f"minimax={used_mm}, maxmin={used_xm}")
        self._check_consistency(
            minimax_value=minimax_value,
            sdp_value=sdp_value,
            maxmin_sdp=maxmin_sdp,
            theorem3=theorem3,
            no_cross_term=_shift_scale(sx, sv) == 0.0,
            solver=solver,
        )
        return MinimaxResult(
            gain=K,
            minimax_value=minimax_value,
            maxmin_value=maxmin_value,
            gap=minimax_value - maxmin_value,
            worst_state_cov=wc.state_cov,
            worst_noise_cov=wc.noise_cov,
            worst_state_shift=wc.state_shift,
            worst_noise_shift=wc.noise_shift,
            posterior_cov=wc.error_moment,
            status=status,
            solve_time=t_mm + t_xm,
            maxmin_gain=data.caller_gain(Kmm),
            maxmin_state_cov=data.caller_state_cov(Sx),
            maxmin_noise_cov=data.caller_noise_cov(Sv),
            lifted_maxmin_value=lifted,
            solver=solver,
            sdp_value=sdp_value,
            gain_source=gain_source,
        )

    def _check_consistency(
        self,
        *,
        minimax_value: float,
        sdp_value: float,
        maxmin_sdp: float | None,
        theorem3: float,
        no_cross_term: bool,
        solver: str,
    ) -> None:
        """Raise :class:`SolverFailure` when the numbers contradict what is proved about them.

        With ``v = minimax_value = J(K)`` (the exact worst case of the returned gain, an upper
        bound of the min-max value) and ``tol = check_rtol * v``:

        1. ``|sdp_value - v| <= tol``: the SDP's optimum is the min-max value, and ``J`` of its
           gain must match it (a worse gain or a wrong optimum shows here);
        2. ``maxmin_value <= v + tol``: max-min <= min-max (weak duality; a "negative gap");
        3. ``|maxmin_sdp - theorem3| <= tol``: the max-min SDP's value is the minimum MSE of
           ``(theta2^x P, theta2^v R)`` (note Theorem 3);
        4. without the cross term (``theta3^x theta3^v = 0``) the gap vanishes:
           ``v - theorem3 <= tol`` (note Theorem 2).
        """
        v = minimax_value
        tol = self.check_rtol * abs(v)
        found = []
        if not np.isfinite(v) or not np.isfinite(sdp_value):
            found.append(f"non-finite values (J(K) = {v!r}, SDP optimum = {sdp_value!r})")
        else:
            if abs(sdp_value - v) > tol:
                found.append(
                    f"min-max SDP optimum {sdp_value:.10g} differs from the exact worst case "
                    f"J(K) = {v:.10g} of its gain by {abs(sdp_value - v) / abs(v):.2e} relative"
                )
            if maxmin_sdp is not None:
                if not np.isfinite(maxmin_sdp) or maxmin_sdp > v + tol:
                    found.append(
                        f"max-min value {maxmin_sdp:.10g} exceeds the min-max value {v:.10g} "
                        f"(negative gap {v - maxmin_sdp:.3e})"
                    )
                if np.isfinite(maxmin_sdp) and abs(maxmin_sdp - theorem3) > tol:
                    found.append(
                        f"max-min SDP value {maxmin_sdp:.10g} differs from the minimum MSE "
                        f"{theorem3:.10g} of (theta2^x P, theta2^v R) (Theorem 3) by "
                        f"{abs(maxmin_sdp - theorem3) / abs(v):.2e} relative"
                    )
            if no_cross_term and v - theorem3 > tol:
                found.append(
                    f"gap {v - theorem3:.3e} ({(v - theorem3) / abs(v):.2e} relative) without "
                    f"the cross term (theta3^x theta3^v = 0), where it vanishes (Theorem 2)"
                )
        if found:
            raise SolverFailure(
                f"min-max result failed its consistency checks (check_rtol = {self.check_rtol:g}): " + "; ".join(found),
                status="inconsistent",
                solver=solver,
            )


def _gelbrich_polish(
    js: AmbiguitySet | None, P: np.ndarray, C: np.ndarray, R: np.ndarray, K: np.ndarray
) -> GelbrichMinimax | None:
    """For a joint :class:`~drise_opt.ambiguity.WassersteinSet` (described by its own constraints)
    around a definite nominal: the min-max gain by Newton on the Gelbrich dual, started at the
    SDP's gain ``K`` (:mod:`drise_opt.sdp.gelbrich_dual`); ``None`` for any other set."""
    if js is None or not isinstance(js, WassersteinSet) or js.is_nominal:
        return None
    if next(c for c in type(js).__mro__ if "constraints" in c.__dict__) is not WassersteinSet:
        return None  # a subclass with its own description: not the Gelbrich ball
    PCt = P @ C.T
    N = np.block([[P, PCt], [PCt.T, C @ PCt + R]])
    lam = np.linalg.eigvalsh(symmetrize(N))
    if not lam[0] > 1e-12 * lam[-1]:
        return None  # a singular nominal: the dual needs (gamma I - D)^{-1} N on its whole range
    return gelbrich_minimax(N, P.shape[0], float(js.radius), K0=K)


def _error_moment(K: np.ndarray, Mxx: np.ndarray, Mxy: np.ndarray, Myy: np.ndarray) -> np.ndarray:
    """``Mxx - K Mxy^T - Mxy K^T + K Myy K^T``: the error moment of ``x - K y``."""
    cross = K @ Mxy.T
    return Mxx - cross - cross.T + K @ Myy @ K.T


@fill_doc
def solve_minimax(
    P: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    *,
    G: np.ndarray | None = None,
    state_set: AmbiguitySet = NOMINAL,
    noise_set: AmbiguitySet = NOMINAL,
    joint_set: AmbiguitySet | None = None,
    solver: str = "CLARABEL",
    **kwargs: Any,
) -> MinimaxResult:
    """Build and solve the one-step min-max / max-min problem once.

    Parameters
    ----------
    {sdp_PCR}
    G : array_like, shape (n, p), optional
        Unknown-input direction, ``rank(C G) = p``.
    state_set, noise_set : AmbiguitySet
        Ambiguity sets of the state and the noise (:class:`~drise_opt.MomentSet` ``F_x``,
        ``F_v`` of the paper's Section 3, a :class:`~drise_opt.ambiguity.WassersteinSet`, a
        :class:`~drise_opt.ambiguity.KLSet` or a user's :class:`~drise_opt.ambiguity.AmbiguitySet`,
        in any combination). Two moment sets use the DPP problems of this module; any other
        pair the SDPs of :mod:`drise_opt.sdp.sets`.
    joint_set : AmbiguitySet, optional
        A set on the joint covariance of ``(x, y)`` instead (e.g. SNKM's Wasserstein ball).
    solver : str
        Primary cvxpy solver.
    **kwargs
        Passed to :class:`MinimaxProblem` (``fallback``, ``solver_opts``, ``maxmin``,
        ``warm_start``, ``direct``).

    Returns
    -------
    MinimaxResult

    Examples
    --------
    >>> import numpy as np
    >>> res = solve_minimax(np.eye(2), np.eye(2), np.eye(2))
    >>> np.round(np.diag(res.gain), 6)  # nominal sets: Kalman gain P (P + R)^{-1}
    array([0.5, 0.5])
    """
    Parr = np.asarray(P, dtype=float)
    Rarr = np.asarray(R, dtype=float)
    if Parr.ndim != 2:
        raise DimensionError(f"P must be a 2-D array, got shape {Parr.shape}")
    if Rarr.ndim != 2:
        raise DimensionError(f"R must be a 2-D array, got shape {Rarr.shape}")
    p = 0
    if G is not None:
        Garr = np.asarray(G, dtype=float)
        if Garr.ndim != 2:
            raise DimensionError(f"G must be a 2-D array of shape (n, p), got shape {Garr.shape}")
        p = Garr.shape[1]
        G = Garr if p else None
    if p > Rarr.shape[0]:
        raise RankConditionError(f"rank(C @ G) = p needs p <= l, got p = {p} > l = {Rarr.shape[0]}")
    prob = MinimaxProblem(
        Parr.shape[0], Rarr.shape[0], p, state_set, noise_set, joint_set=joint_set, solver=solver, **kwargs
    )
    return prob.solve(Parr, C, Rarr, G)
