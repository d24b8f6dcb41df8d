"""The min-max SDP, solved in its saddle-point (lifted max-min) form.

The min-max value ``min_K J(K)`` (derivation note, Theorem 1 and eq. (4.3)) equals, by Sion's
theorem over the lifted set (note Section 6), ``max_{T in lifted set} min_K tr(Phi(K) T Phi(K)^T)``.
``min_K`` of a quadratic is non-decreasing in ``T``, so the maximum is over the cross block
``X`` only, with ``Tx = theta2^x I``, ``Tv = theta2^v I`` and ``||X||_* <= s``
(``s = sqrt(r_x r_v)``, ``r = min(theta3, theta2)``); the inner minimum is the Schur-complement
form of eq. (5.2) for the moments of ``T``. With the measurement whitened (``H = L_R^{-1} C L_P``,
``F~ = L_R^{-1} C G``) and ``X = s X~``::

    maximise_{E, Lam, X~, W1, W2}   theta2^x tr P - tr E + 2 <Lam, G>
    subject to  [[E, B], [B^T, S]] >= 0,
                B = theta2^x L_P H^T + (s L_P) X~ + Lam F~^T,
                S = theta2^x H H^T + theta2^v I + (s H) X~ + ((s H) X~)^T,
                [[W1, X~], [X~^T, W2]] >= 0,   tr W1 + tr W2 <= 2     (i.e. ||X~||_* <= 1),

(``Lam``, ``G`` only with an unknown input). Its optimum is the min-max value. The primal
solution is the saddle-point moment ``T* = [[theta2^x I, s X~], [s X~^T, theta2^v I]]``; the
multiplier ``Z`` of the Schur LMI has ``Z_11 = I`` (stationarity in ``E``), ``Z_12 F~ = -G``
(in ``Lam``), so ``K = -Z_12 L_R^{-1}`` is the min-max gain. Both PSD blocks are
``(n + l) x (n + l)``, against ``(2n + l)`` and ``(n + l)`` for the epigraph form (4.3), which
makes Clarabel's iterations about 40 % cheaper (``benchmarks/bench_sdp.py``).

:class:`MinimaxEpigraphSDP` is the epigraph form (4.3) itself, kept as a second formulation for
the tests. Every product of two data matrices is a numpy-computed parameter in both, so the
problems are DPP and are compiled once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import cvxpy as cp
import numpy as np

from ..ambiguity.moment import MomentSet
from ..linalg import symmetrize
from .conic import DirectClarabel
from .data import SdpData, effective_radius
from .runner import clarabel_options

__all__ = ["MinimaxEpigraphSDP", "MinimaxSDP", "MinimaxSolution"]


@dataclass(frozen=True)
class MinimaxSolution:
    """Raw (scaled) output of :class:`MinimaxSDP` (values divided by ``SdpData.scale``)."""

    gain: np.ndarray  #: shape (n, l)
    value: float  #: optimal value (scaled)
    saddle_moment: np.ndarray  #: shape (n + l, n + l), whitened lifted worst case ``T``


def _shift_scale(state_set: MomentSet, noise_set: MomentSet) -> float:
    return float(np.sqrt(effective_radius(state_set) * effective_radius(noise_set)))


class MinimaxSDP:
    """The min-max problem for fixed sizes ``(n, l, p)`` (saddle-point form), built once.

    Parameters
    ----------
    n, l, p : int
        State, measurement and unknown-input dimensions (``p = 0``: no unknown input).

    Attributes
    ----------
    problem : cvxpy.Problem
        The DPP problem (``problem.is_dpp()`` is True).
    direct : DirectClarabel
        Direct Clarabel path for re-solves (see :mod:`drise_opt.sdp.conic`).
    """

    #: Per-solver defaults for :func:`~drise_opt.sdp.runner.run_problem` (derivation note,
    #: benchmark section). ``1e-9``: at ``1e-10`` Clarabel stops short ("almost solved" or the
    #: iteration limit) on 7 of 75 random instances with both means shifting, at ``1e-8`` the
    #: gains lose a factor ~4 in accuracy.
    #: Chordal decomposition only adds overhead for these small dense cones. Iterative
    #: refinement off: ~20 % faster, the same statuses and the same or better accuracy on 300
    #: random instances.
    SOLVER_OPTS: ClassVar[dict[str, dict[str, Any]]] = clarabel_options(1e-9, iterative_refinement=False)

    def __init__(self, n: int, l: int, p: int = 0) -> None:
        self.n, self.l, self.p = n, l, p
        # --- parameters (all numpy-computed; see set_data) --------------------------------
        self.B0 = cp.Parameter((n, l), name="theta2x_P_Ct_LRinvT")
        self.sLP = cp.Parameter((n, n), name="s_L_P")
        self.sH = cp.Parameter((l, n), name="s_LRinv_C_L_P")
        self.S0 = cp.Parameter((l, l), name="theta2x_HHt_plus_theta2v_I")
        self.c0 = cp.Parameter(name="theta2x_trWP")
        self.w = cp.Parameter(n, name="state_weights")
        # --- variables ----------------------------------------------------------------------
        self.E = cp.Variable((n, n), symmetric=True, name="E")
        self.Xt = cp.Variable((n, l), name="X_over_s")
        self.W1 = cp.Variable((n, n), symmetric=True, name="W1")
        self.W2 = cp.Variable((l, l), symmetric=True, name="W2")
        B = self.B0 + self.sLP @ self.Xt  # (n, l)
        objective = self.c0 - self.w @ cp.diag(self.E)
        if p:
            self.G = cp.Parameter((n, p), name="weights_G")
            self.Ft = cp.Parameter((l, p), name="LRinv_C_G")
            self.Lam = cp.Variable((n, p), name="Lambda")
            B = B + self.Lam @ self.Ft.T
            objective = objective + 2.0 * cp.sum(cp.multiply(self.Lam, self.G))
        HX = self.sH @ self.Xt  # (l, l)
        S = self.S0 + HX + HX.T
        # Symmetric by construction (E symmetric, off-diagonal blocks transposes of each other;
        # S0 has symmetric values): cvxpy passes one triangle to the solver.
        self.schur = cp.bmat([[self.E, B], [B.T, S]]) >> 0
        nuclear = cp.bmat([[self.W1, self.Xt], [self.Xt.T, self.W2]]) >> 0
        constraints = [self.schur, nuclear, cp.trace(self.W1) + cp.trace(self.W2) <= 2.0]
        self.problem = cp.Problem(cp.Maximize(objective), constraints)
        self.direct = DirectClarabel(self.problem, [self.Xt], [self.schur])
        self.values: dict[cp.Parameter, np.ndarray] = {}
        self._L_R_inv = np.eye(l)
        self._s = 0.0
        self._t2 = (1.0, 1.0)
        self._w = np.ones(n)

    def set_data(self, data: SdpData, state_set: MomentSet, noise_set: MomentSet) -> None:
        """Compute the Parameter values for the (scaled) data and the thetas.

        They are kept in :attr:`values` and written into the Parameters only when cvxpy
        solves (:meth:`load_parameters`; the direct path reads them from :attr:`values`).
        """
        t2x, t2v = float(state_set.theta2), float(noise_set.theta2)  # scalar sets (checked)
        s = _shift_scale(state_set, noise_set)
        # np.linalg.solve, not scipy's solve_triangular: for a 4 x 4 matrix the latter costs
        # ~1 ms under a multi-threaded OpenBLAS on a loaded machine (numpy's ~5 us)
        Li = np.linalg.solve(data.L_R, np.eye(self.l))
        H = Li @ data.CL
        S0 = t2x * (H @ H.T) + t2v * np.eye(self.l)
        w = data.weights
        values = {
            self.B0: t2x * (data.L_P @ H.T),
            self.sLP: s * data.L_P,
            self.sH: s * H,
            self.S0: symmetrize(S0),
            self.c0: np.array(t2x * float(np.dot(w, np.diag(data.P)))),
            self.w: w,
        }
        if self.p:
            values[self.G] = w[:, None] * data.G
            values[self.Ft] = Li @ data.F
        self.values = values
        self._L_R_inv, self._s, self._t2, self._w = Li, s, (t2x, t2v), w

    def load_parameters(self) -> None:
        """Write :attr:`values` into the cvxpy Parameters."""
        for par, val in self.values.items():
            par.value = val

    def extract(self, direct: bool = False) -> MinimaxSolution:
        """Read the solution after a successful solve (``direct``: of the direct path)."""
        n, l = self.n, self.l
        if direct:
            (Xt,) = self.direct.variables()
            (Z,) = self.direct.duals()
            value = self.direct.value
        else:
            Xt, Z, value = self.Xt.value, self.schur.dual_value, self.problem.value
        X = self._s * np.asarray(Xt, dtype=float)
        t2x, t2v = self._t2
        T = np.block([[t2x * np.eye(n), X], [X.T, t2v * np.eye(l)]])
        Z = np.asarray(Z, dtype=float)
        K = (-0.5 * (Z[:n, n:] + Z[n:, :n].T) / self._w[:, None]) @ self._L_R_inv
        return MinimaxSolution(gain=K, value=float(value), saddle_moment=T)


class MinimaxEpigraphSDP:
    """The min-max SDP in its epigraph form (derivation note, eq. (4.3)); a test oracle.

    ``minimise theta2^x tr Xi_xx + theta2^v tr Xi_vv + a_x + a_v`` subject to
    ``[[Xi, Phi(K)^T], [Phi(K), I_n]] >= 0``, ``[[a_x I_n, s Xi_xv], [s Xi_xv^T, a_v I_l]] >= 0``
    and ``K F = G``, with ``Phi(K) = [L_P - K (C L_P), -K L_R]``. The dual of the Schur LMI is
    the saddle-point moment. With state weights ``w`` (balanced data, :class:`SdpData`) the
    variable is ``K~ = W^{1/2} K`` and ``L_P``, ``G`` enter as ``W^{1/2} L_P``, ``W^{1/2} G``, so
    that ``Phi^T Phi`` is the weighted ``Phi(K)^T W Phi(K)``.
    """

    SOLVER_OPTS: ClassVar[dict[str, dict[str, Any]]] = MinimaxSDP.SOLVER_OPTS

    def __init__(self, n: int, l: int, p: int = 0) -> None:
        self.n, self.l, self.p = n, l, p
        N = n + l
        self.L_P = cp.Parameter((n, n), name="sqrtW_L_P")
        self.CL = cp.Parameter((l, n), name="C_L_P")
        self.L_R = cp.Parameter((l, l), name="L_R")
        self.theta2x = cp.Parameter(nonneg=True, name="theta2_x")
        self.theta2v = cp.Parameter(nonneg=True, name="theta2_v")
        self.s = cp.Parameter(nonneg=True, name="sqrt_rx_rv")
        self.K = cp.Variable((n, l), name="K")
        self.Xi = cp.Variable((N, N), symmetric=True, name="Xi")
        self.a_x = cp.Variable(name="a_x")
        self.a_v = cp.Variable(name="a_v")
        Phi = cp.hstack([self.L_P - self.K @ self.CL, -self.K @ self.L_R])  # (n, n + l)
        self.schur = cp.bmat([[self.Xi, Phi.T], [Phi, np.eye(n)]]) >> 0
        Y = self.Xi[:n, n:]
        cross = cp.bmat([[self.a_x * np.eye(n), self.s * Y], [self.s * Y.T, self.a_v * np.eye(l)]])
        constraints = [self.schur, cross >> 0]
        if p:
            self.G = cp.Parameter((n, p), name="G")
            self.F = cp.Parameter((l, p), name="C_G")
            constraints.append(self.K @ self.F == self.G)
        objective = (
            self.theta2x * cp.trace(self.Xi[:n, :n]) + self.theta2v * cp.trace(self.Xi[n:, n:]) + self.a_x + self.a_v
        )
        self.problem = cp.Problem(cp.Minimize(objective), constraints)

    def set_data(self, data: SdpData, state_set: MomentSet, noise_set: MomentSet) -> None:
        """Write the (scaled) data and the thetas into the Parameters (no direct path)."""
        rw = np.sqrt(data.weights)[:, None]
        self._rw = rw
        self.L_P.value = rw * data.L_P
        self.CL.value = data.CL
        self.L_R.value = data.L_R
        self.theta2x.value = state_set.theta2
        self.theta2v.value = noise_set.theta2
        self.s.value = _shift_scale(state_set, noise_set)
        if self.p:
            self.G.value = rw * data.G
            self.F.value = data.F

    def extract(self) -> MinimaxSolution:
        """Read the solution after a successful solve."""
        N = self.n + self.l
        W = self.schur.dual_value
        T = symmetrize(W[:N, :N])
        return MinimaxSolution(
            gain=np.array(self.K.value, dtype=float) / self._rw,
            value=float(self.problem.value),
            saddle_moment=T,
        )
