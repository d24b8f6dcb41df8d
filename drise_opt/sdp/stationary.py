"""Noise-centric robust filtering as SDPs: the per-step problem and the stationary one.

Model (:class:`~drise_opt.ambiguity.NoiseCentricSet`): ``Sigma_w`` in a set around ``Q``,
``Sigma_v`` in a set around ``R``, the prior ``P^- = A P A^T + Sigma_w``. An affine update
``x = x^- + K (y - C x^-)`` -- unbiased, ``K F = G`` with ``F = C G``, for the unknown-input
(ISE/DRISE-type) filters -- has error ``e = J z`` with ``J = [I, -K]`` and
``z = (x - x^-, y - C x^-)``, whose second moment is

    Mz = [[P^-, P^- C^T], [C P^-, C P^- C^T + Sigma_v]].

Write the unbiased gains as ``K = K0 + W U^T`` (``K0 = G F^+``, ``U`` an orthonormal basis of
``null(F^T)``; without ``G``: ``K0 = 0``, ``U = I``) and ``T = [[I, -K0], [0, U^T]]``. Then
``min_W (Loewner) J Mz J^T`` is the Schur complement of the lower-right block of ``T Mz T^T``, so

    X <= (the minimum-variance unbiased posterior)   <=>   T Mz T^T - blkdiag(X, 0) >= 0,

linear in ``(X, Sigma_w, Sigma_v)`` (``papers/derivations/steady_state.md``, Section 5). Hence

``step``
    ``max tr X`` s.t. that LMI with ``P^- = A P_{k-1} A^T + Sigma_w`` (``A P_{k-1} A^T`` given) and
    the two sets: the least-favourable noise covariances of one step, whose minimum-variance
    (unbiased) gain is the step's robust gain (a saddle point: the MSE is linear in the
    covariances and convex in the gain);
``stationary``
    the same with ``P^- = A X A^T + Sigma_w``: one SDP (Jang, Hakobyan & Yang 2025 for KF-type
    filters; new here for the unbiased, unknown-input ones) whose gain is the constant robust gain
    against stationary noise covariances. For moment sets (and any set with a Loewner-largest
    member) it is the limit of the per-step recursion; for Gelbrich balls on matrices it is *not*,
    even inside the papers' sufficient radius bounds (:func:`convergence_radii`), where the papers
    state convergence of the DR Riccati iteration to it: the per-step pair maximises the one-step
    weights ``(F^T F, K^T K)``, the stationary pair the stationary weights ``(F^T W F, K^T W K)``,
    ``W = sum_k ((F A)^k)^T (F A)^k`` (``papers/derivations/steady_state.md``, Section 5).

The optimal ``(Sigma_w, Sigma_v)`` are taken from the SDP; the posterior, the prior and the gain
are then recomputed in closed form from them (``X`` by iterating its own fixed point to 1e-14
for the stationary problem), so the returned matrices are consistent to round-off. The problems
are rebuilt per solve (a user's set shapes them), as in :mod:`drise_opt.sdp.sets`. Units: every
covariance is divided by ``c = (tr Q / n + tr R / l) / 2`` (carried by
:class:`~drise_opt.ambiguity.Nominal`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg

from .._validate import positive_int
from ..ambiguity.noise import NoiseCentricSet
from ..ambiguity.protocol import Nominal
from ..errors import DimensionError, NumericalError, ParameterRangeError, RankConditionError, SolverFailure
from ..linalg import symmetrize, symmetrize_expr
from .closed_form import lmmse_gain
from .runner import check_solver, run_problem

__all__ = ["ConvergenceRadii", "NoiseCentricSDP", "NoiseCentricSolution", "convergence_radii", "unbiased_posterior"]


@dataclass(frozen=True)
class NoiseCentricSolution:
    """Least-favourable noise covariances and the robust update they induce (caller's units).

    Attributes
    ----------
    Sigma_w : ndarray, shape (n, n)
        Least-favourable process-noise covariance.
    Sigma_v : ndarray, shape (l, l)
        Least-favourable measurement-noise covariance.
    P_pred : ndarray, shape (n, n)
        The prior ``A P A^T + Sigma_w``.
    P : ndarray, shape (n, n)
        The posterior of the robust gain (the worst case over the sets).
    gain : ndarray, shape (n, l)
        The robust gain (unbiased with ``G``).
    value : float
        ``tr P``.
    sdp_value : float
        The SDP's optimal value (``tr X``; equal to ``value`` up to the solver's accuracy).
    status : str
        Solver status.
    solver : str
        The solver that answered.
    solve_time : float
        Wall time of the solve, in seconds.
    tolerance : float or None
        The Clarabel tolerance (gap and feasibility) that answered, from :attr:`NoiseCentricSDP.TOLERANCES`
        (``None``: closed form, or another solver).
    """

    Sigma_w: np.ndarray
    Sigma_v: np.ndarray
    P_pred: np.ndarray
    P: np.ndarray
    gain: np.ndarray
    value: float
    sdp_value: float
    status: str
    solver: str
    solve_time: float
    tolerance: float | None = None


def unbiased_posterior(
    P_pred: np.ndarray, C: np.ndarray, Sigma_v: np.ndarray, G: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-variance (unbiased when ``G`` is given) gain and posterior for a prior and noise.

    Parameters
    ----------
    P_pred : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    Sigma_v : ndarray, shape (l, l)
    G : ndarray, shape (n, p), optional

    Returns
    -------
    (K, P) : ndarrays, shapes (n, l) and (n, n)
    """
    PCt = P_pred @ C.T
    K, _ = lmmse_gain(P_pred, PCt, C @ PCt + Sigma_v, G, None if G is None else C @ G)
    I_KC = np.eye(P_pred.shape[0]) - K @ C
    return K, symmetrize(I_KC @ P_pred @ I_KC.T + K @ Sigma_v @ K.T)


class NoiseCentricSDP:
    """The per-step and stationary noise-centric SDPs (module docstring) for one system.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    Q : ndarray, shape (n, n)
        Nominal process-noise covariance (PSD).
    R : ndarray, shape (l, l)
        Nominal measurement-noise covariance (positive definite).
    sets : NoiseCentricSet
    G : ndarray, shape (n, p), optional
        Unknown-input matrix: the gains are unbiased, ``(I - K C) G = 0`` (needs ``rank(C G) = p``).
    solver, fallback : str
        cvxpy solvers (Clarabel, then SCS once).
    closed_form : bool
        Use the Loewner-largest pair of moment sets without an SDP (default); ``False`` always
        solves the SDPs (to check them against that closed form).
    """

    def __init__(
        self,
        A: np.ndarray,
        C: np.ndarray,
        Q: np.ndarray,
        R: np.ndarray,
        sets: NoiseCentricSet,
        G: np.ndarray | None = None,
        *,
        solver: str = "CLARABEL",
        fallback: str | None = "SCS",
        closed_form: bool = True,
    ) -> None:
        if not isinstance(sets, NoiseCentricSet):
            raise ParameterRangeError(f"sets must be a NoiseCentricSet, got {type(sets).__name__}")
        A, C, Q, R = (np.asarray(M, dtype=float) for M in (A, C, Q, R))
        n, l = A.shape[0], C.shape[0]
        for name, M, shape in (("A", A, (n, n)), ("C", C, (l, n)), ("Q", Q, (n, n)), ("R", R, (l, l))):
            if M.shape != shape:
                raise DimensionError(f"{name} must have shape {shape}, got {M.shape}")
        self.A, self.C, self.Q, self.R, self.sets = A, C, symmetrize(Q), symmetrize(R), sets
        self.n, self.l = n, l
        self.G = None if G is None else np.asarray(G, dtype=float)
        if self.G is not None:
            if self.G.ndim != 2 or self.G.shape[0] != n:
                raise DimensionError(f"G must have shape ({n}, p), got {self.G.shape}")
            F = C @ self.G
            p = self.G.shape[1]
            if np.linalg.matrix_rank(F) < p:
                raise ParameterRangeError(f"rank(C G) must equal p = {p} for unbiased gains")
            self.K0 = self.G @ np.linalg.pinv(F)
            self.U = scipy.linalg.null_space(F.T)  # (l, l - p), orthonormal
        else:
            self.K0, self.U = np.zeros((n, l)), np.eye(l)
        self.solver, self.fallback = check_solver("solver", solver), fallback
        self.closed_form = bool(closed_form)
        self.scale = 0.5 * (float(np.trace(self.Q)) / n + float(np.trace(self.R)) / l)
        if not self.scale > 0.0:
            raise ParameterRangeError("Q and R are both zero")

    # ------------------------------------------------------------------------------------------
    def _problem(self, propagated: np.ndarray | None):
        """``max tr X`` over the LMI; ``propagated`` = ``A P A^T`` (step) or ``None`` (stationary)."""
        n, l, c = self.n, self.l, self.scale
        X = cp.Variable((n, n), symmetric=True)
        Sw = cp.Variable((n, n), symmetric=True)
        Sv = cp.Variable((l, l), symmetric=True)
        Pp = (self.A @ X @ self.A.T if propagated is None else propagated / c) + Sw
        C = self.C
        PCt = Pp @ C.T
        Mz = cp.bmat([[Pp, PCt], [PCt.T, C @ PCt + Sv]])
        T = np.block([[np.eye(n), -self.K0], [np.zeros((self.U.shape[1], n)), self.U.T]])
        r = self.U.shape[1]
        lmi = T @ Mz @ T.T - cp.bmat([[X, np.zeros((n, r))], [np.zeros((r, n)), np.zeros((r, r))]])
        cons = [symmetrize_expr(lmi) >> 0, X >> 0, Sw >> 0, Sv >> 0]
        cons += self.sets.constraints(Sw, Sv, Nominal(self.Q / c, c), Nominal(self.R / c, c))
        return cp.Problem(cp.Maximize(cp.trace(X)), cons), X, Sw, Sv

    def _solve(self, propagated: np.ndarray | None, what: str):
        t0 = time.perf_counter()
        prob, X, Sw, Sv = self._problem(propagated)
        info, tol = self._run(prob, what)
        c = self.scale
        if Sw.value is None or Sv.value is None:  # pragma: no cover - run_problem raises first
            raise SolverFailure(f"the {what} returned no solution", status=info.status, solver=info.solver)
        return (
            symmetrize(np.asarray(Sw.value)) * c,
            symmetrize(np.asarray(Sv.value)) * c,
            symmetrize(np.asarray(X.value)) * c,
            float(prob.value) * c,
            info,
            time.perf_counter() - t0,
            tol,
        )

    #: Clarabel tolerances tried in turn, then the fallback. The last, 1e-7 (about MOSEK's default
    #: relative gap, the solver of the papers), is needed by ill-conditioned nominal covariances
    #: (eigenvalues 1e-4 .. 1, from EM on 10 samples) on which Clarabel stops ``optimal_inaccurate``
    #: at 1e-8; the tolerance that answered is in :attr:`NoiseCentricSolution.tolerance`.
    TOLERANCES = (1e-10, 1e-9, 1e-8, 1e-7)

    def _run(self, prob: cp.Problem, what: str) -> tuple[Any, float | None]:
        ladder = self.TOLERANCES if self.solver == "CLARABEL" else (None,)
        for i, tol in enumerate(ladder):
            last = i == len(ladder) - 1
            opts = None if tol is None else {"CLARABEL": {"tol_gap_abs": tol, "tol_gap_rel": tol, "tol_feas": tol}}
            try:
                info = run_problem(
                    prob, what=what, solver=self.solver, fallback=self.fallback if last else None, problem_opts=opts
                )
                return info, (tol if info.solver == "CLARABEL" else None)
            except SolverFailure:
                if last:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    def step(self, propagated: np.ndarray) -> NoiseCentricSolution:
        """The least-favourable noise of one step, given ``A P_{k-1} A^T``.

        Parameters
        ----------
        propagated : ndarray, shape (n, n)
            ``A P_{k-1} A^T`` (the prior before the process noise).
        """
        propagated = symmetrize(np.asarray(propagated, dtype=float))
        if propagated.shape != (self.n, self.n):
            raise DimensionError(f"propagated must have shape {(self.n, self.n)}, got {propagated.shape}")
        closed = self.sets.loewner_largest(self.Q, self.R) if self.closed_form else None
        if closed is not None:  # moment sets: the Loewner-largest pair (note, Section 4)
            Sw, Sv = closed
            info_status, info_solver, sdp_value, dt, used = "closed_form", "", np.nan, 0.0, None
        else:
            Sw, Sv, _, sdp_value, info, dt, used = self._solve(propagated, "noise-centric step SDP")
            info_status, info_solver = info.status, info.solver
        P_pred = symmetrize(propagated + Sw)
        K, P = unbiased_posterior(P_pred, self.C, Sv, self.G)
        return NoiseCentricSolution(
            Sw, Sv, P_pred, P, K, float(np.trace(P)), sdp_value, info_status, info_solver, dt, used
        )

    def stationary(self, *, tol: float = 1e-14, max_iter: int = 10_000) -> NoiseCentricSolution:
        """The stationary SDP: the constant robust gain against stationary noise covariances.

        Its solution maximises the stationary posterior ``tr X`` over every pair in the sets, i.e.
        the minimax constant gain against a constant adversary. For moment sets it is also the
        limit of the per-step recursion; for Gelbrich balls it is not in general (the per-step
        adversary is myopic; ``papers/steady_state/README.md``).

        Parameters
        ----------
        tol, max_iter
            Relative convergence test and step bound of the polishing of ``X`` for the optimal
            ``(Sigma_w, Sigma_v)``.

        Raises
        ------
        SolverFailure
            The SDP failed (for example no stationary solution: an undetectable system).
        NumericalError
            The polishing iteration does not converge.
        """
        closed = self.sets.loewner_largest(self.Q, self.R) if self.closed_form else None
        if closed is not None:
            Sw, Sv = closed
            X = None
            sdp_value, status, solver, dt, used = np.nan, "closed_form", "", 0.0, None
        else:
            Sw, Sv, X, sdp_value, info, dt, used = self._solve(None, "stationary noise-centric SDP")
            status, solver = info.status, info.solver
        P = self._fixed_point(Sw, Sv, X, tol, max_iter)
        P_pred = symmetrize(self.A @ P @ self.A.T + Sw)
        K, P = unbiased_posterior(P_pred, self.C, Sv, self.G)
        return NoiseCentricSolution(Sw, Sv, P_pred, P, K, float(np.trace(P)), sdp_value, status, solver, dt, used)

    def _fixed_point(self, Sw, Sv, X0, tol, max_iter) -> np.ndarray:
        """``X = post(A X A^T + Sw, Sv)`` from the SDP's ``X`` (or from ``Sw``)."""
        X = symmetrize(Sw if X0 is None else X0)
        for _ in range(int(max_iter)):
            _, Xn = unbiased_posterior(self.A @ X @ self.A.T + Sw, self.C, Sv, self.G)
            step = float(np.linalg.norm(Xn - X)) / max(float(np.linalg.norm(Xn)), np.finfo(float).tiny)
            X = Xn
            if step <= tol:
                return X
        raise NumericalError(
            f"the robust Riccati recursion for the least-favourable noise did not converge within {max_iter} "
            f"steps (last relative step {step:.3g}); the stationary solution may not exist"
        )


# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ConvergenceRadii:
    """Jang, Hakobyan & Yang's sufficient radius bounds for the convergence of their DR Riccati
    iterations (:func:`convergence_radii`).

    Attributes
    ----------
    phi : float
        The contraction parameter ``phi_T``: the largest ``phi < phi_max`` with
        ``Omega_T + J_T^T (L_T (I + H_T^T (D_T D_T^T)^{-1} H_T)^{-1} L_T^T - I / phi)^{-1} J_T > 0``.
    phi_max : float
        ``1 / lambda_max(L_T (I + H_T^T (D_T D_T^T)^{-1} H_T)^{-1} L_T^T)``.
    theta_w, theta_v : float
        Noise-centric paper: the Gelbrich radii on ``Q`` and on ``R`` up to which the iteration is
        stated to converge (``phi`` split equally between the two).
    theta_x : float or None
        Steady-state paper (a ball around the propagated prior, ``theta_v = 0``): the radius bound
        ``sqrt(tr P / (1 - phi lambda_max(P))) - sqrt(tr P)`` with ``P`` the Kalman prior after
        ``kalman_steps`` steps from ``Q``; ``None`` when ``phi lambda_max(P) >= 1``.
    horizon : int
        The observability horizon ``T`` of the block matrices.
    """

    phi: float
    phi_max: float
    theta_w: float
    theta_v: float
    theta_x: float | None
    horizon: int


def convergence_radii(
    A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray, *, horizon: int = 8, kalman_steps: int = 20
) -> ConvergenceRadii:
    """The papers' sufficient radius bounds for convergence of the per-step DR Riccati iteration.

    Evaluated as the authors' convergence scripts of both papers evaluate them (the formulas are
    taken from there as facts; we have not re-derived the theorems). With ``B = chol(Q)``,
    ``O_T = [C A^{T-1}; ...; C]``, ``O^R_T = [A^{T-1}; ...; I]``, ``D_T = I_T (x) chol(R)`` and the
    block upper-triangular ``L_T``, ``H_T`` with blocks ``A^{j-i-1} B``, ``C A^{j-i-1} B``
    (``j > i``): ``M = D_T D_T^T + H_T H_T^T``, ``J_T = O^R_T - L_T H_T^T M^{-1} O_T``,
    ``Omega_T = O_T^T M^{-1} O_T``; ``phi`` by bisection (:class:`ConvergenceRadii`). Noise-centric
    radii, with ``delta = 1 / lambda_min(Q) + ||C||^2 / lambda_min(R)`` and ``phi_x = phi_v = phi / 2``
    (``phi_x`` capped just below ``delta``)::

        theta_v = sqrt(lambda_max(R) + phi_v lambda_min(R)^2 / (||C||^2 + phi_v lambda_min(R))) - sqrt(lambda_max(R))
        theta_w = sqrt(lambda_max(Q) + phi_x / (||A^+||^2 delta (delta - phi_x))) - sqrt(lambda_max(Q))

    Parameters
    ----------
    A : ndarray, shape (n, n)
    C : ndarray, shape (l, n)
    Q : ndarray, shape (n, n)
        Nominal process-noise covariance (positive definite, as the papers assume).
    R : ndarray, shape (l, l)
        Nominal measurement-noise covariance (positive definite).
    horizon : int
        ``T`` (the authors' scripts use 8).
    kalman_steps : int
        Kalman prediction steps from ``Q`` for ``theta_x`` (their scripts: 20).

    Raises
    ------
    ParameterRangeError
        ``Q`` or ``R`` is not positive definite.
    RankConditionError
        ``(A, C)`` is not observable within ``horizon`` steps (the papers' assumption; their other
        one, ``(A, Q^{1/2})`` reachable, holds whenever ``Q`` is positive definite).
    """
    A, C, Q, R = (np.asarray(M, dtype=float) for M in (A, C, Q, R))
    n, l = A.shape[0], C.shape[0]
    for name, M, shape in (("A", A, (n, n)), ("C", C, (l, n)), ("Q", Q, (n, n)), ("R", R, (l, l))):
        if M.shape != shape:
            raise DimensionError(f"{name} must have shape {shape}, got {M.shape}")
    T = positive_int("horizon", horizon)
    steps = positive_int("kalman_steps", kalman_steps)
    Q, R = symmetrize(Q), symmetrize(R)
    for name, M in (("Q", Q), ("R", R)):
        if not float(np.linalg.eigvalsh(M)[0]) > 0.0:
            raise ParameterRangeError(
                f"{name} must be positive definite for the convergence bounds "
                f"(smallest eigenvalue {float(np.linalg.eigvalsh(M)[0]):.3g})"
            )
    Bq, Rc = np.linalg.cholesky(Q), np.linalg.cholesky(R)
    powers = [np.eye(n)]
    for _ in range(T):
        powers.append(A @ powers[-1])
    O = np.vstack([C @ powers[T - 1 - i] for i in range(T)])
    if np.linalg.matrix_rank(O) < n:
        raise RankConditionError(f"(A, C) must be observable within horizon = {T} steps for the convergence bounds")
    OR = np.vstack([powers[T - 1 - i] for i in range(T)])
    D = np.kron(np.eye(T), Rc)
    L = np.zeros((T * n, T * n))
    H = np.zeros((T * l, T * n))
    for i in range(T):
        for j in range(i + 1, T):
            blk = powers[j - i - 1] @ Bq
            L[i * n : (i + 1) * n, j * n : (j + 1) * n] = blk
            H[i * l : (i + 1) * l, j * n : (j + 1) * n] = C @ blk
    DD = D @ D.T
    G = L @ np.linalg.solve(np.eye(T * n) + H.T @ np.linalg.solve(DD, H), L.T)
    G = symmetrize(G)
    phi_max = 1.0 / float(np.linalg.eigvalsh(G)[-1])
    M = DD + H @ H.T
    J = OR - L @ H.T @ np.linalg.solve(M, O)
    Om = symmetrize(O.T @ np.linalg.solve(M, O))

    def margin(phi: float) -> float:
        try:
            inner = np.linalg.solve(G - np.eye(T * n) / phi, J)
        except np.linalg.LinAlgError:
            return -np.inf
        return float(np.linalg.eigvalsh(symmetrize(Om + J.T @ inner))[0])

    lo, hi = 0.0, phi_max
    for _ in range(200):  # bisection (the authors' threshold on the margin: 1e-10)
        if hi - lo <= 1e-12 * phi_max:
            break
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) > 1e-10 else (lo, mid)
    phi = lo
    sC = float(np.linalg.norm(C, 2))
    sAp = float(np.linalg.norm(np.linalg.pinv(A), 2))
    lw, lv = np.linalg.eigvalsh(Q), np.linalg.eigvalsh(R)
    delta = 1.0 / float(lw[0]) + sC**2 / float(lv[0])
    phi_x = phi_v = 0.5 * phi
    if phi_x >= delta:
        phi_x = delta - 1e-9
        phi_v = phi - phi_x
    vmin, vmax, wmax = float(lv[0]), float(lv[-1]), float(lw[-1])
    theta_v = math.sqrt(vmax + phi_v * vmin**2 / (sC**2 + phi_v * vmin)) - math.sqrt(vmax)
    theta_w = math.sqrt(wmax + phi_x / (sAp**2 * delta * (delta - phi_x))) - math.sqrt(wmax)
    P = Q.copy()
    for _ in range(steps):
        S = C @ P @ C.T + R
        P = symmetrize(A @ (P - P @ C.T @ np.linalg.solve(S, C @ P)) @ A.T + Q)
    lm, tr = float(np.linalg.eigvalsh(P)[-1]), float(np.trace(P))
    theta_x = None if phi * lm >= 1.0 else math.sqrt(tr / (1.0 - phi * lm)) - math.sqrt(tr)
    return ConvergenceRadii(phi, phi_max, theta_w, theta_v, theta_x, T)
