"""The max-min SDP: the least-favourable member's minimum MSE over the lifted moment sets.

Derivation note, Section 5 (eq. (5.4))::

    maximise   tr(Sx) - tr(E) + 2 <Lam, G>
    subject to [[E, Sx C^T + Lam F^T], [(.)^T, C Sx C^T + Sv]] >= 0,
               Sx >= 0,  Dx = L_P Ux L_P^T,  Ux >= 0,  tr Ux <= theta3^x,
               theta1^x P <= Sx + Dx <= theta2^x P,          (and the same for v with R, L_R)

over centred covariances ``Sx, Sv``, lifted shift second moments ``Dx, Dv`` (relaxing
``delta delta^T``) and the multiplier ``Lam`` of the unbiasedness constraint ``K F = G``
(dropped when ``p = 0``). The Schur complement is the minimum over (unbiased) gains.

What is solved is an exact reformulation that avoids cancellation (derivation note, Section 7,
"Balancing"). In (5.4) the value is ``tr Sx - tr E``, a small difference of two large numbers
when the measurements are precise or ``theta2^x / theta2^v`` is large (1e-5 relative errors at
``theta2 = 1e3`` with status "optimal"). Instead, for a fixed reference gain ``K0`` with
``K0 F = G`` (the unbiased Kalman gain of the nominal pair), write the minimum over
``K = K0 + Delta`` (``Delta F = 0``)::

    maximise   tr(W A0 Sx A0^T) + tr(W K0 Sv K0^T) - tr(W E)         (A0 = I - K0 C)
    subject to [[E, A0 Sx C^T - K0 Sv + Lam F^T], [(.)^T, C Sx C^T + Sv]] >= 0, ...

whose first two terms are the MSE of ``K0`` (close to the value) and ``E`` the small
improvement over it. The measurement block is whitened by the nominal innovation
``C P C^T + R = L0 L0^T`` (a congruence with ``diag(I, L0^{-T})``), states and measurements are
in units of ``sqrt(theta2)`` (so the sets become ``(theta1 / theta2, 1, theta3 / theta2)`` and
the optimum is O(1)), and ``W = diag(weights)`` carries the caller's state units (balanced data,
:class:`~drise_opt.sdp.data.SdpData`). Products of a parameter, a variable and a parameter are
avoided with auxiliary variables ``Y = Sx (L0^{-1} C)^T`` and ``V = Sv L0^{-T}`` (equality
constraints), so the problem is DPP.

Reduced: the lifted shift moments ``Dx, Dv`` are dropped, with ``Sx >= 0``, ``Sv >= 0`` (implied
by ``Sx >= theta1^x P``, ``theta1 >= 0``). This is exact for the max-min: the objective depends on
``Sx, Sv`` only, and from a feasible ``(Sx, Dx, Sv, Dv)`` the point ``(Sx + Dx, 0, Sv + Dv, 0)`` is
feasible (the same second moments) with an objective at least as large, because the minimum MSE
over (unbiased) gains is nondecreasing in both covariances (for each gain the MSE is
``tr(J Sigma J^T)``, monotone in ``Sigma``). Every feasible point of the reduced problem is a real
member (zero mean shift), so it is not a relaxation. It has 70 instead of 122 variables and 5
instead of 9 PSD cones at ``n = l = 4, p = 2``, and Clarabel takes about half the time
(``benchmarks/README.md``, issue 10). Theorem 3 (``Sx = theta2^x P``) is still what the solve
checks, not what it assumes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import cvxpy as cp
import numpy as np

from ..ambiguity.moment import MomentSet
from ..linalg import symmetrize, symmetrize_expr
from .closed_form import lmmse_gain
from .conic import DirectClarabel
from .data import SdpData
from .runner import clarabel_options

__all__ = ["MaxminSDP", "MaxminSolution"]


@dataclass(frozen=True)
class MaxminSolution:
    """Raw (scaled) output of :class:`MaxminSDP`."""

    value: float  #: optimal value (scaled)
    state_cov: np.ndarray  #: shape (n, n), least-favourable ``Sigma_x`` (scaled)
    noise_cov: np.ndarray  #: shape (l, l), least-favourable ``Sigma_v`` (scaled)


class _MomentBlock:
    """Variables and constraints of one moment set in the max-min SDP (x with P, or v with R).

    Only the centred covariance: ``theta1 N <= Sigma <= theta2 N``. The note's (5.4) also carries
    the lifted shift moment ``D = L U L^T`` (``U >= 0``, ``tr U <= theta3``) in
    ``theta1 N <= Sigma + D <= theta2 N``; for the max-min it can be dropped exactly (module
    docstring, "Reduced"). ``Sigma >= 0`` is implied by ``Sigma >= theta1 N`` (``theta1 >= 0``).
    """

    def __init__(self, d: int, tag: str) -> None:
        # symmetric values, but no ``symmetric=True``: cvxpy would replace attribute-carrying
        # parameters by reduced ones, which the direct re-solve path does not handle
        self.lower = cp.Parameter((d, d), name=f"theta1_{tag}_nominal")
        self.upper = cp.Parameter((d, d), name=f"theta2_{tag}_nominal")
        self.S = cp.Variable((d, d), symmetric=True, name=f"Sigma_{tag}")
        self.constraints = [self.S - self.lower >> 0, self.upper - self.S >> 0]

    def values(self, nominal: np.ndarray, ms: MomentSet) -> dict:
        """Parameter values of this block."""
        nominal = symmetrize(nominal)
        return {self.lower: ms.theta1 * nominal, self.upper: ms.theta2 * nominal}


class MaxminSDP:
    """The max-min problem for fixed sizes ``(n, l, p)``, built once with cvxpy Parameters.

    Clarabel is run at tolerance ``1e-8`` (:attr:`SOLVER_OPTS`): at ``1e-9`` it stops with
    "almost solved" more often (the optimum sits on the boundary of several cones). With the
    reference-gain form the value is accurate to ~1e-8 relative for ``theta2 <= 10`` and to
    ~1e-6 up to ``theta2^x / theta2^v ~ 100``; beyond that (1e3 - 1e4) about a third of random
    instances miss Theorem 3 by 1e-6 - 4e-5, which the caller's consistency check reports.

    Parameters
    ----------
    n, l, p : int
        State, measurement and unknown-input dimensions.

    Attributes
    ----------
    problem : cvxpy.Problem
        The DPP problem.
    direct : DirectClarabel
        Direct Clarabel path for re-solves (see :mod:`drise_opt.sdp.conic`).
    """

    #: Per-solver defaults for :func:`~drise_opt.sdp.runner.run_problem`. Iterative refinement
    #: and chordal decomposition off: ~15 % faster, the same accuracy and nearly the same
    #: (rare) "almost solved" rate on 500 random instances (3 against 2; SCS takes over then).
    SOLVER_OPTS: ClassVar[dict[str, dict[str, Any]]] = clarabel_options(1e-8, iterative_refinement=False)

    def __init__(self, n: int, l: int, p: int = 0) -> None:
        self.n, self.l, self.p = n, l, p
        self.x = _MomentBlock(n, "x")
        self.v = _MomentBlock(l, "v")
        self.E = cp.Variable((n, n), symmetric=True, name="E")
        self.w = cp.Parameter(n, name="state_weights")
        # reference gain K0 (K0 F = G): A0 = I - K0 C, weights of tr W cov(K0)
        self.A0 = cp.Parameter((n, n), name="I_minus_K0_C")
        self.K0 = cp.Parameter((n, l), name="K0")
        self.W1 = cp.Parameter((n, n), name="A0t_W_A0")
        self.W2 = cp.Parameter((l, l), name="K0t_W_K0")
        # measurement block whitened by the nominal innovation S0 = L0 L0^T
        self.H0 = cp.Parameter((l, n), name="L0inv_C")
        self.Li0 = cp.Parameter((l, l), name="L0inv")
        self.Y = cp.Variable((n, l), name="Y")  # = Sigma_x H0^T
        self.V = cp.Variable((l, l), name="V")  # = Sigma_v L0^{-T}
        B = self.A0 @ self.Y - self.K0 @ self.V
        objective = cp.trace(self.W1 @ self.x.S) + cp.trace(self.W2 @ self.v.S) - self.w @ cp.diag(self.E)
        constraints = (
            self.x.constraints
            + self.v.constraints
            + [
                self.Y == self.x.S @ self.H0.T,
                self.V == self.v.S @ self.Li0.T,
            ]
        )
        if p:
            self.F = cp.Parameter((l, p), name="L0inv_C_G")
            self.Lam = cp.Variable((n, p), name="Lambda")
            B = B + self.Lam @ self.F.T
        S = symmetrize_expr(self.H0 @ self.Y + self.Li0 @ self.V)
        constraints.append(cp.bmat([[self.E, B], [B.T, S]]) >> 0)
        self.problem = cp.Problem(cp.Maximize(objective), constraints)
        self.direct = DirectClarabel(self.problem, [self.x.S, self.v.S])
        self.values: dict[cp.Parameter, np.ndarray] = {}
        self._t2 = (1.0, 1.0)

    def set_data(self, data: SdpData, state_set: MomentSet, noise_set: MomentSet) -> None:
        """Compute the Parameter values for the (scaled) data and the thetas.

        Kept in :attr:`values`; written into the Parameters only when cvxpy solves
        (:meth:`load_parameters`).
        """
        # Units of theta2: x'' = x / sqrt(theta2^x), y'' = y / sqrt(theta2^v), so that both
        # blocks have nominal P, R with the sets (theta1 / theta2, 1, theta3 / theta2) and the
        # optimum Sigma'' is O(1) whatever theta2 is; C'' = C sqrt(theta2^x / theta2^v).
        t2x, t2v = float(state_set.theta2), float(noise_set.theta2)  # scalar sets (checked)
        sx = MomentSet(state_set.theta1 / t2x, 1.0, state_set.theta3 / t2x)
        sv = MomentSet(noise_set.theta1 / t2v, 1.0, noise_set.theta3 / t2v)
        C = data.C * np.sqrt(t2x / t2v)
        w = data.weights
        # reference gain: the (unbiased) Kalman gain of the nominal pair in these units
        G, F = (data.G, C @ data.G) if self.p else (None, None)
        K0, _ = lmmse_gain(data.P, data.P @ C.T, C @ data.P @ C.T + data.R, G, F)
        A0 = np.eye(self.n) - K0 @ C
        W1 = A0.T @ (w[:, None] * A0)
        W2 = K0.T @ (w[:, None] * K0)
        L0 = np.linalg.cholesky(C @ data.P @ C.T + data.R)
        Li0 = np.linalg.solve(L0, np.eye(self.l))
        values = {
            self.H0: Li0 @ C,
            self.Li0: Li0,
            self.w: w,
            self.A0: A0,
            self.K0: K0,
            self.W1: symmetrize(W1),
            self.W2: symmetrize(W2),
        }
        values.update(self.x.values(data.P, sx))
        values.update(self.v.values(data.R, sv))
        if self.p:
            values[self.F] = Li0 @ data.F
        self.values = values
        self._t2 = (t2x, t2v)

    def load_parameters(self) -> None:
        """Write :attr:`values` into the cvxpy Parameters."""
        for par, val in self.values.items():
            par.value = val

    def extract(self, direct: bool = False) -> MaxminSolution:
        """Read the solution after a successful solve (``direct``: of the direct path)."""
        if direct:
            Sx, Sv = self.direct.variables()
            value = self.direct.value
        else:
            Sx = np.array(self.x.S.value, dtype=float)
            Sv = np.array(self.v.S.value, dtype=float)
            value = self.problem.value
        t2x, t2v = self._t2
        return MaxminSolution(
            value=t2x * float(value),
            state_cov=0.5 * t2x * (Sx + Sx.T),
            noise_cov=0.5 * t2v * (Sv + Sv.T),
        )
