"""The one-step min-max / max-min problems for any ambiguity sets (the AmbiguitySet protocol).

Setting as in :mod:`drise_opt.sdp.problem`: nominal prior ``x ~ N(x_bar, P)``, ``y = C x + v``,
``v ~ N(0, R)``; affine estimators ``x_hat = x_bar + K (y - C x_bar)`` (with ``K F = G``,
``F = C G``, when an unknown input ``G`` is given; Algorithm 1's unbiasedness). The adversary picks
either a member of ``state_set`` (around ``P``) and of ``noise_set`` (around ``R``), independent,
or one member of ``joint_set`` around the nominal joint covariance of ``(x, y)``.

For a fixed gain the error is ``e = J z`` with ``J = [I, -K]`` and ``z = (x - x_bar, y - C x_bar)``,
so its MSE is linear in the second moment ``M`` of ``z``:

* independent sets: ``M_xx = Sigma_x + D_x``, ``M_xy = M_xx C^T + X``,
  ``M_yy = C M_xx C^T + C X + X^T C^T + Sigma_v + D_v`` with the lifted shift moment
  ``[[D_x, X], [X^T, D_v]] >= 0`` (``delta delta^T`` relaxed; blocks absent for a set without a
  mean ball);
* a joint set: ``M = Sigma_z + D_z``.

Three SDPs, each written once here for every protocol set (the sets give their constraints):

``worst_case``
    ``max tr(J M J^T)`` over the (lifted) sets: the exact worst-case MSE of a *given* gain. The
    lifting is exact when each mean ball enters the set's description through a single linear
    bound on its shift block (moment, Wasserstein, KL): a linear objective over a PSD matrix
    with two linear constraints has a rank-one maximiser (Pataki's rank bound), i.e. a real mean
    shift. For the moment sets it reproduces Theorem 1 (tested).
``saddle``
    ``max_M min_{K: K F = G} tr(J M J^T)`` over the lifted sets, the inner minimum as a Schur
    complement with the multiplier ``Lam`` of ``K F = G`` (derivation note, eq. (5.4)):
    ``maximise tr M_xx - tr E + 2 <Lam, G>`` s.t. ``[[E, M_xy + Lam F^T], [(.)^T, M_yy]] >= 0``.
    The lifted set is convex and the MSE is convex in ``K`` and linear in ``M``, so by Sion's
    theorem this is ``min_K max_M``, the min-max value, and the minimum-MSE gain of its optimal
    ``M`` is a min-max gain (certified by ``worst_case``).
``maxmin``
    The same with mean-free members (``D = 0``): the least-favourable member's minimum MSE over
    *all* estimators (which know the member's mean, so a shift does not hurt them). For sets
    without a mean ball it *is* ``saddle``, and its minimum-MSE gain is a saddle point: the
    adversary's problem is linear in the covariances and the estimator's convex in ``K``.

No cycle: the sets live in :mod:`drise_opt.ambiguity` and only return constraints; the problems
are built here (rebuilt per solve: a user's set may shape the problem in any way, so there is no
DPP re-solve on this path; the moment sets keep their DPP problems in :mod:`.problem`).

Units: all covariances are divided by one ``scale`` (the mean variance of ``(x, y)``, i.e.
``tr Sigma_nom / (n + l)``), carried by :class:`~drise_opt.ambiguity.Nominal`; ``C`` and ``G`` do
not change and neither does a gain; values are multiplied back.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import cvxpy as cp
import numpy as np

from ..ambiguity.kl import KLSet
from ..ambiguity.protocol import AmbiguitySet, Moments, Nominal
from ..errors import SolverFailure
from ..linalg import symmetrize, symmetrize_expr
from .closed_form import WorstCase, lmmse_gain
from .kl_polish import kl_largest_trace_kkt
from .runner import run_ladder

if TYPE_CHECKING:
    from typing_extensions import TypeIs

__all__ = ["SetSolution", "SetsSDP", "SetWorstCase", "largest_trace_member"]


@dataclass(frozen=True)
class SetSolution:
    """Solution of one of the SDPs of :class:`SetsSDP` (caller's units)."""

    value: float  #: optimal value
    moment: np.ndarray  #: (n + l, n + l) second moment ``M`` of ``z = (x - x_bar, y - C x_bar)``
    state_cov: np.ndarray  #: (n, n) member's state covariance (joint set: the ``x`` block)
    noise_cov: np.ndarray  #: (l, l) member's noise covariance (joint set: the ``y`` block)
    state_shift: np.ndarray  #: (n,) mean shift of ``x`` (zeros when none)
    noise_shift: np.ndarray  #: (l,) mean shift of ``v`` (joint set: of ``y``)
    status: str
    solver: str
    solve_time: float


class SetWorstCase(WorstCase):
    """:class:`~drise_opt.sdp.closed_form.WorstCase` of a gain over any sets (same fields)."""


class SetsSDP:
    """Builds and solves the three SDPs of this module for sizes ``(n, l, p)`` and given sets.

    Parameters
    ----------
    n, l, p : int
    state_set, noise_set : AmbiguitySet or None
        Independent sets on ``x`` (nominal ``P``) and ``v`` (nominal ``R``); ``None`` = nominal.
    joint_set : AmbiguitySet or None
        A set on the joint covariance of ``(x, y)`` (then ``state_set``, ``noise_set`` are None).
    solver, fallback, solver_opts
        As for :class:`~drise_opt.sdp.MinimaxProblem`.
    """

    #: Clarabel tolerances tried in turn (gap abs/rel and feasibility): Clarabel sometimes stops
    #: "almost solved" at the tightest one on these problems; then the fallback solver, then
    #: :class:`~drise_opt.errors.SolverFailure`.
    TOLERANCES: ClassVar[tuple[float, ...]] = (1e-11, 1e-10, 1e-9, 1e-8)

    def __init__(
        self,
        n: int,
        l: int,
        p: int = 0,
        *,
        state_set: AmbiguitySet | None = None,
        noise_set: AmbiguitySet | None = None,
        joint_set: AmbiguitySet | None = None,
        solver: str = "CLARABEL",
        fallback: str | None = "SCS",
        solver_opts: Mapping[str, Any] | None = None,
    ) -> None:
        self.n, self.l, self.p = n, l, p
        self.state_set, self.noise_set, self.joint_set = state_set, noise_set, joint_set
        self.solver, self.fallback, self.solver_opts = solver, fallback, dict(solver_opts or {})
        #: After :meth:`maxmin`: the gain read off the multiplier of its Schur LMI (``None`` when
        #: the solver gave no dual), the second gain candidate (``papers/derivations/minimax_sdp.md``,
        #: Section 6, "Gain recovery for any protocol set").
        self.multiplier_gain: np.ndarray | None = None

    @property
    def has_mean_balls(self) -> tuple[bool, bool]:
        """(state side, noise side) mean balls; a joint set reports its ball on both."""
        if self.joint_set is not None:
            b = bool(self.joint_set.has_mean_ball)
            return b, b
        return (
            self.state_set is not None and bool(self.state_set.has_mean_ball),
            self.noise_set is not None and bool(self.noise_set.has_mean_ball),
        )

    # ------------------------------------------------------------------ building blocks
    def _moments(self, P, C, R, lifted: bool):
        """Variables, set constraints and the expression of ``M`` (scaled units)."""
        n, l = self.n, self.l
        scale = float(np.trace(P) + np.trace(C @ P @ C.T + R)) / (n + l)
        cons: list = []
        if self.joint_set is not None:
            PCt = P @ C.T
            Nz = Nominal(np.block([[P, PCt], [PCt.T, C @ PCt + R]]) / scale, scale)
            Sz = cp.Variable((n + l, n + l), symmetric=True)
            Dz = None
            if lifted and self.joint_set.has_mean_ball:
                Dz = cp.Variable((n + l, n + l), symmetric=True)
                cons.append(Dz >> 0)
            cons += [Sz >> 0] + list(self.joint_set.constraints(Moments(Sz, Dz), Nz))
            M = Sz if Dz is None else Sz + Dz
            return scale, cons, M, ("joint", Sz, Dz)
        Nx, Nv = Nominal(P / scale, scale), Nominal(R / scale, scale)
        Sx = cp.Variable((n, n), symmetric=True)
        Sv = cp.Variable((l, l), symmetric=True)
        cons += [Sx >> 0, Sv >> 0]
        mx, mv = self.has_mean_balls if lifted else (False, False)
        Dx = Dv = X = None
        if mx and mv:
            Dz = cp.Variable((n + l, n + l), symmetric=True)
            cons.append(Dz >> 0)
            Dx, Dv, X = Dz[:n, :n], Dz[n:, n:], Dz[:n, n:]
        elif mx:
            Dx = cp.Variable((n, n), symmetric=True)
            cons.append(Dx >> 0)
        elif mv:
            Dv = cp.Variable((l, l), symmetric=True)
            cons.append(Dv >> 0)
        for s, S, D, N in ((self.state_set, Sx, Dx, Nx), (self.noise_set, Sv, Dv, Nv)):
            if s is None:  # the nominal only
                cons.append(S == N.matrix)
                if D is not None:  # pragma: no cover - no mean ball without a set
                    cons.append(D == 0)
            else:
                cons += list(s.constraints(Moments(S, D), N))
        Mxx = Sx if Dx is None else Sx + Dx
        Mvv = Sv if Dv is None else Sv + Dv
        Mxy = Mxx @ C.T if X is None else Mxx @ C.T + X
        CX = C @ X if X is not None else None
        Myy = C @ Mxx @ C.T + Mvv if CX is None else C @ Mxx @ C.T + CX + CX.T + Mvv
        M = cp.bmat([[Mxx, Mxy], [Mxy.T, Myy]])
        return scale, cons, M, ("independent", Sx, Sv, Dx, Dv)

    def _run(self, problem: cp.Problem, what: str):
        return run_ladder(
            problem,
            self.TOLERANCES,
            what=what,
            solver=self.solver,
            fallback=self.fallback,
            solver_opts=self.solver_opts,
        )[0]

    def _solution(self, value, M, handles, scale, info, t0) -> SetSolution:
        n, l = self.n, self.l
        Mv = symmetrize(np.asarray(M.value, dtype=float)) * scale
        if handles[0] == "joint":
            _, Sz, Dz = handles
            Sig = symmetrize(np.asarray(Sz.value)) * scale
            sx, sv = Sig[:n, :n], Sig[n:, n:]
            dz = _top_shift(Dz, scale, n + l)
            dx, dv = dz[:n], dz[n:]
        else:
            _, Sx, Sv, Dx, Dv = handles
            sx = symmetrize(np.asarray(Sx.value)) * scale
            sv = symmetrize(np.asarray(Sv.value)) * scale
            dx, dv = _top_shift(Dx, scale, n), _top_shift(Dv, scale, l)
        return SetSolution(
            value=float(value) * scale,
            moment=Mv,
            state_cov=sx,
            noise_cov=sv,
            state_shift=dx,
            noise_shift=dv,
            status=info.status,
            solver=info.solver,
            solve_time=time.perf_counter() - t0,
        )

    # ------------------------------------------------------------------ the three problems
    def worst_case(self, K: np.ndarray, P, C, R) -> SetWorstCase:
        """Exact worst-case MSE of the gain ``K`` over the (lifted) sets, and the member attaining it."""
        t0 = time.perf_counter()
        n = self.n
        scale, cons, M, handles = self._moments(P, C, R, lifted=True)
        J = np.hstack([np.eye(n), -np.asarray(K, dtype=float)])
        E = J @ M @ J.T
        prob = cp.Problem(cp.Maximize(cp.trace(E)), cons)
        info = self._run(prob, "worst-case SDP of a given gain")
        sol = self._solution(prob.value, M, handles, scale, info, t0)
        Em = symmetrize(J @ sol.moment @ J.T)
        return SetWorstCase(
            value=float(np.trace(Em)),
            state_shift=sol.state_shift,
            noise_shift=sol.noise_shift,
            state_cov=sol.state_cov,
            noise_cov=sol.noise_cov,
            error_moment=Em,
        )

    def maxmin(self, P, C, R, G=None, *, lifted: bool = False) -> tuple[SetSolution, np.ndarray]:
        """``lifted=False``: the max-min SDP (mean-free members); ``True``: the saddle-point SDP.

        Returns the solution and the minimum-MSE (unbiased) gain of its moment ``M``.
        """
        t0 = time.perf_counter()
        n, p = self.n, self.p
        scale, cons, M, handles = self._moments(P, C, R, lifted=lifted)
        Mxx, Mxy, Myy = M[:n, :n], M[:n, n:], M[n:, n:]
        E = cp.Variable((n, n), symmetric=True)
        B = Mxy
        objective = cp.trace(Mxx) - cp.trace(E)
        F = None
        if p:
            F = C @ G
            Lam = cp.Variable((n, p))
            B = B + Lam @ F.T
            objective = objective + 2.0 * cp.sum(cp.multiply(Lam, G))
        schur = symmetrize_expr(cp.bmat([[E, B], [B.T, Myy]])) >> 0
        cons.append(schur)
        prob = cp.Problem(cp.Maximize(objective), cons)
        info = self._run(prob, "saddle-point SDP" if lifted else "max-min SDP")
        sol = self._solution(prob.value, M, handles, scale, info, t0)
        Mm = sol.moment
        K, _ = lmmse_gain(Mm[:n, :n], Mm[:n, n:], Mm[n:, n:], G if p else None, F)
        # the multiplier of the Schur LMI is [[I, -K], [-K^T, K^T K]] at a saddle point: a second
        # gain, which certifies min-max optimality even where the optimal moments form a face
        self.multiplier_gain = None
        if schur.dual_value is not None:
            Z = np.asarray(schur.dual_value, dtype=float)
            z11 = float(np.mean(np.diag(Z[:n, :n])))
            if np.isfinite(z11) and z11 > 0.0:
                self.multiplier_gain = -Z[:n, n:] / z11

        if not np.all(np.isfinite(K)):
            raise SolverFailure("the SDP's moment gives no finite gain", status="inconsistent", solver=info.solver)
        return sol, K


def _top_shift(D, scale: float, d: int) -> np.ndarray:
    """The mean shift of a rank-one lifted moment ``D ~ delta delta^T`` (its top eigenpair)."""
    if D is None or D.value is None:
        return np.zeros(d)
    lam, U = np.linalg.eigh(symmetrize(np.asarray(D.value, dtype=float)))
    if lam[-1] <= 1e-9 * max(1.0, abs(lam).max()):
        return np.zeros(d)
    return np.sqrt(lam[-1] * scale) * U[:, -1]


def largest_trace_member(
    s: AmbiguitySet, P: np.ndarray, *, solver: str = "CLARABEL", fallback: str | None = None
) -> np.ndarray:
    """``argmax tr Sigma`` over the (mean-free) members of ``s`` around the nominal ``P``, by an SDP.

    The worst case of an estimate that uses no new measurement (a prediction): its MSE is
    ``tr Sigma``. For a :class:`~drise_opt.ambiguity.KLSet` this is Levy & Nikoukhah's tilt
    ``P (I - theta P)^{-1}`` and for a moment set ``theta2 P`` (their closed forms; this SDP is
    the independent check and the answer for a set without one). Solved in units where
    ``tr P / n = 1``. For a :class:`~drise_opt.ambiguity.KLSet` the SDP's matrix (accurate to
    ~1e-5) is then polished by Newton on the problem's KKT system
    (:func:`~drise_opt.sdp.kl_polish.kl_largest_trace_kkt`), whose trace must equal the SDP's
    optimum to 1e-6 (else :class:`~drise_opt.errors.SolverFailure`, status ``"inconsistent"``).

    Parameters
    ----------
    s : AmbiguitySet
        The set (scalar parameters).
    P : ndarray, shape (n, n)
        Nominal covariance (symmetric PSD; definite for sets that need it, e.g. KL).
    solver, fallback : str
        cvxpy solvers; Clarabel runs the tolerance ladder of :attr:`SetsSDP.TOLERANCES`.

    Returns
    -------
    ndarray, shape (n, n)
    """
    P = symmetrize(np.asarray(P, dtype=float))
    n = P.shape[0]
    c = float(np.trace(P)) / n or 1.0
    S = cp.Variable((n, n), symmetric=True)
    prob = cp.Problem(cp.Maximize(cp.trace(S)), [S >> 0] + list(s.constraints(Moments(S), Nominal(P / c, c))))
    SetsSDP(n, 0, solver=solver, fallback=fallback)._run(prob, "largest-trace member of the set")
    S_sdp = symmetrize(np.asarray(S.value, dtype=float))
    if _is_own_kl_ball(s) and float(s.tolerance) > 0.0:
        # the SDP's matrix is good to ~1e-5 only (exponential cones, a flat optimum): polish it by
        # Newton on the KKT system (sdp/kl_polish.py); its value must match the SDP's optimum
        S_kkt = kl_largest_trace_kkt(P / c, float(s.tolerance), S_sdp)
        t_sdp, t_kkt = float(np.trace(S_sdp)), float(np.trace(S_kkt))
        if abs(t_kkt - t_sdp) > 1e-6 * abs(t_kkt):
            raise SolverFailure(
                f"largest-trace member of the KL ball: the KKT polish's trace {t_kkt * c:.10g} differs "
                f"from the SDP's optimum {t_sdp * c:.10g} by {abs(t_kkt - t_sdp) / abs(t_kkt):.2e} relative",
                status="inconsistent",
                solver=solver,
            )
        S_sdp = S_kkt
    return symmetrize(S_sdp * c)


def _is_own_kl_ball(s: AmbiguitySet) -> TypeIs[KLSet]:
    """A :class:`~drise_opt.ambiguity.KLSet` described by its own constraints (not a subclass's)."""
    return isinstance(s, KLSet) and next(k for k in type(s).__mro__ if "constraints" in k.__dict__) is KLSet
