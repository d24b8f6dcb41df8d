"""A numerical robust filter for any ambiguity sets: a one-step min-max SDP at every step.

Kalman prediction (Algorithm 1, Step 1, typeset lines 2-3), then at every step a one-step min-max
problem of :mod:`drise_opt.sdp` for the step's nominal quantities and the given sets:

    x_k = x_prior + K_k s_k,      P_k = E_worst[(x - x_k)(x - x_k)^T],

with ``K_k`` the min-max gain and ``P_k`` its worst-case error second moment over the sets (the
least-favourable posterior at a saddle point). Which problem depends on the sets:

* **independent** ``state_set`` (around the prior) and ``noise_set`` (around ``R_k``): the prior is
  the prediction ``P^-_k``. With an unknown input ``G`` the gain is the min-max gain among the
  unbiased ones, ``(I - K C) G = 0``, on ``(e^-, v)``, which are independent - the problem
  ``verify_run`` compares DRISE with (``papers/derivations/minimax_sdp.md``, Section 9: for moment
  sets DRISE's Steps 2-4 as a whole are its solution);
* a **joint_set** on the law of (estimation error, innovation). Without ``G`` it is around the
  nominal joint of ``(x_k, y_k)`` (SNKM's Wasserstein filter). With ``G`` it has Algorithm 1's
  input-estimation structure: Steps 1-3 (typeset lines 2-10) give ``x*_k``, ``P*_k``, ``d``, ``P^d``;
  then Step 4 (lines 11-15) robustly, for the post-input prior ``e* = x - x*`` and the innovation
  ``s = y - C x*`` (line 13), which are correlated through the noise (``E[e* v^T] = -G M R``): the set
  is around their nominal joint, written in the ``l - p`` coordinates ``z = U^T s`` in which ``s``
  lives (:func:`~drise_opt.filters.drise_sets.post_input_joint`). Wasserstein-DRISE
  (``DRISE(..., state_set=WassersteinSet(rho))``) is this filter with ``joint_set=WassersteinSet(rho)``;
* a **prior_set**: the robust *time* update of Levy & Nikoukhah (2013): before the measurement update
  the prior covariance (``P*_k`` with ``G``, ``P^-_k`` without) is replaced by the set's member of
  largest trace, the worst case of the estimate before the new measurement
  (:func:`~drise_opt.sdp.sets.largest_trace_member`, an SDP for any set); then the Bayes update of
  that prior, or the ``joint_set``'s saddle around it. KL-DRISE (``DRISE(..., state_set=KLSet(c))``)
  is this filter with ``prior_set=KLSet(c)``, and the KL Kalman filter the same without ``G``.

The joint-set saddle is solved with :func:`drise_opt.sdp.solve_minimax` on the nominal joint
``[[Pe, Lz], [Lz^T, Szz]]`` written as a prior ``Pe`` and a measurement ``z = C' e + v'`` with
``C' = Lz^T Pe^{-1}`` and ``R' = Szz - C' Pe C'^T`` (the Schur complement; the same joint).
For a Wasserstein (Gelbrich) joint set the SDP's gain is then polished by Newton on the ball's
one-dimensional Lagrangian dual (:mod:`drise_opt.sdp.gelbrich_dual`), and a KL prior set's
largest-trace member by Newton on its KKT system (:mod:`drise_opt.sdp.kl_polish`); each polish must
reproduce the SDP's optimal value, else :class:`~drise_opt.errors.SolverFailure`. The bare
interior-point moments are good to only ~1e-5 on the boundary of a ball (a value error eps leaves a
matrix error of order sqrt(eps)); polished, the reference gains are good to ~1e-8
(``papers/derivations/wasserstein_kl.md``, section U).

It is slow (a few small SDPs per step and trial, ~10-100 ms) and exists as the reference that the
closed forms and algorithms are checked against along a run. Missing rows are dropped by the
engine; with none left the estimate is the prediction with the largest-trace member of the set
around ``P^-`` (the prior set, else the state set, else the joint set around ``P^-`` alone).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..ambiguity.moment import MomentSet
from ..ambiguity.protocol import AmbiguitySet, check_set, trusted_closed_form
from ..errors import NumericalError
from ..linalg import mv, symmetrize
from ..systems import LTVSystem
from .common import StepMatrices, chol_inv
from .drise_sets import _finish, post_input_joint
from .engine import FilterKernel
from .estimators import Estimator
from .ise import input_estimate
from .result import StepOutput

__all__ = ["sdp_robust_update", "SDPRobustFilter"]

_NOMINAL = MomentSet()


def _post_input_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    joint_set: Any,
    prior_set: Any,
    solver: Any,
) -> StepOutput:
    """Steps 1-3, then the joint / prior set's robust Step 4 on ``(e*, z)`` (module docstring)."""
    from ..sdp import solve_minimax

    ie, U, LU, Szz, s = post_input_joint(x_pred, P_pred, y, m)  # typeset lines 4-10, 13
    n, r = x_pred.shape[-1], Szz.shape[-1]
    Bs = max(ie.P_star.shape[0], U.shape[0], LU.shape[0], Szz.shape[0])
    gains, post, Szz_lf = np.empty((Bs, n, r)), np.empty((Bs, n, n)), np.empty((Bs, r, r))
    for b in range(Bs):
        Pe, Lz, Sz = (a[min(b, a.shape[0] - 1)] for a in (ie.P_star, LU, Szz))
        if prior_set is not None:  # the robust time update: Cov(e*) -> the largest-trace member V
            V = _largest_trace(prior_set, Pe, closed_form=False)
            CU = m.C[min(b, m.C.shape[0] - 1)].T @ U[min(b, U.shape[0] - 1)]
            Lz, Sz, Pe = Lz + (V - Pe) @ CU, symmetrize(Sz + CU.T @ (V - Pe) @ CU), V
        if r == 0:  # l = p: s = 0, only the input is estimated
            post[b] = Pe if joint_set is None else _largest_trace(joint_set, Pe)
            continue
        if joint_set is None or joint_set.is_nominal:  # the Bayes update of the (e*, z) joint
            K = np.linalg.solve(Sz, Lz.T).T
            gains[b], post[b], Szz_lf[b] = K, symmetrize(Pe - K @ Lz.T), Sz
            continue
        Cz = np.linalg.solve(Pe, Lz).T  # z = C' e* + v', Cov(v') = Sz - C' Pe C'^T
        res = solve_minimax(Pe, Cz, symmetrize(Sz - Cz @ Pe @ Cz.T), joint_set=joint_set, solver=solver)
        gains[b], post[b] = res.gain, symmetrize(res.posterior_cov)
        Szz_lf[b] = Sz  # the nominal E[z z^T] whitens the normalised innovation
    return _finish(ie, np.broadcast_to(U, (Bs,) + U.shape[1:]), s, gains, post, Szz_lf)


def sdp_robust_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    *,
    state_set: AmbiguitySet = _NOMINAL,
    noise_set: AmbiguitySet = _NOMINAL,
    joint_set: AmbiguitySet | None = None,
    prior_set: AmbiguitySet | None = None,
    solver: str = "CLARABEL",
) -> StepOutput:
    """Min-max SDP measurement update (batched; one SDP solve per distinct covariance).

    Parameters
    ----------
    x_pred : ndarray, shape (B, n)
    P_pred : ndarray, shape (1 | B, n, n)
        The prediction (Step 1).
    y : ndarray, shape (B, l)
    m : StepMatrices
        The step's ``C``, ``R`` and, for an unknown-input filter, ``G``.
    state_set, noise_set, joint_set, prior_set : AmbiguitySet
        As for :class:`SDPRobustFilter` (the module docstring says which problem each gives).
    solver : str
        cvxpy solver.

    Returns
    -------
    StepOutput
        Independent sets: ``y - C x^-`` whitened by the nominal ``C P^- C^T + R`` (Cholesky) for
        the normalised innovation. Joint / prior sets with ``G``: as for
        :func:`~drise_opt.filters.wasserstein_drise_update` (``z`` whitened by its nominal
        covariance, ``l - p`` entries).
    """
    from ..sdp import solve_minimax

    C, R, G = m.C, m.R, m.G
    if G is not None and (joint_set is not None or prior_set is not None):
        return _post_input_update(x_pred, P_pred, y, m, joint_set=joint_set, prior_set=prior_set, solver=solver)
    if prior_set is not None:
        P_pred = np.stack([_largest_trace(prior_set, Pb, closed_form=False) for Pb in P_pred])
    n, l = x_pred.shape[-1], y.shape[-1]
    Bs = max(P_pred.shape[0], C.shape[0], R.shape[0], 1 if G is None else G.shape[0])
    gains = np.empty((Bs, n, l))
    post = np.empty((Bs, n, n))
    for b in range(Bs):
        Pb, Cb, Rb = (a[min(b, a.shape[0] - 1)] for a in (P_pred, C, R))
        Gb = None if G is None else G[min(b, G.shape[0] - 1)]
        if joint_set is None and state_set.is_nominal and noise_set.is_nominal and Gb is None:
            K = np.linalg.solve(Cb @ Pb @ Cb.T + Rb, Cb @ Pb).T  # nominal sets: the Kalman update
            gains[b], post[b] = K, symmetrize(Pb - K @ Cb @ Pb)
            continue
        res = solve_minimax(
            Pb, Cb, Rb, G=Gb, state_set=state_set, noise_set=noise_set, joint_set=joint_set, solver=solver
        )
        gains[b], post[b] = res.gain, symmetrize(res.posterior_cov)
    # Steps 2-3 (typeset lines 4-10) on the nominal model
    return gain_output(x_pred, y, C, G, gains, post, P_pred, R, "the nominal innovation covariance C P^- C^T + R")


def gain_output(
    x_pred: np.ndarray,
    y: np.ndarray,
    C: np.ndarray,
    G: np.ndarray | None,
    gains: np.ndarray,
    post: np.ndarray,
    prior: np.ndarray,
    noise: np.ndarray,
    what: str,
) -> StepOutput:
    """The step output of per-trial ``gains`` with error covariances ``post``, innovation statistics
    from the model ``(prior, noise)`` and, with ``G``, the input estimate of Steps 2-3 on it.

    Parameters
    ----------
    x_pred : ndarray, shape (B, n)
        Prediction ``x^-_k``.
    y : ndarray, shape (B, l)
        Measurement.
    C : ndarray, shape (1 | B, l, n)
        Measurement matrix.
    G : ndarray, shape (1 | B, n, p), or None
        Unknown-input matrix (``None``: no input estimate).
    gains : ndarray, shape (B, n, l)
        The gains: ``x = x^- + K (y - C x^-)``.
    post : ndarray, shape (B, n, n)
        Their error covariances.
    prior, noise : ndarray, shape (1 | B, n, n) and (1 | B, l, l)
        The prior and noise covariances of the innovation ``S = C prior C^T + noise``.
    what : str
        Name of ``S`` in the error raised when it is not positive definite.
    """
    l = y.shape[-1]
    s = y - mv(C, x_pred)
    S = symmetrize(C @ prior @ np.swapaxes(C, -1, -2) + noise)
    Li = chol_inv(S, what)
    out = dict(
        x=x_pred + mv(gains, s),
        P=post,
        innovation=s,
        normalized_innovation=mv(Li, s),
        S_rank=np.full(S.shape[0], l),
        S_min_eig=np.linalg.eigvalsh(S)[:, 0],
    )
    if G is not None:
        ie = input_estimate(x_pred, prior, y, C, noise, G)
        out.update(d=ie.d, Pd=ie.Pd)
    return StepOutput(**out)


def _largest_trace(s: AmbiguitySet, P: np.ndarray, closed_form: bool = True) -> np.ndarray:
    """The set's largest-trace member around ``P``: its closed form when trusted and
    ``closed_form``, else the SDP (:func:`~drise_opt.sdp.sets.largest_trace_member`)."""
    if s.is_nominal:
        return P
    if closed_form and trusted_closed_form(s):
        V = s.least_favourable_cov(P)
        if V is not None:
            return symmetrize(np.asarray(V, dtype=float))
    from ..sdp.sets import largest_trace_member

    return largest_trace_member(s, P)


def _sdp_no_update(
    x_pred: np.ndarray,
    P_pred: np.ndarray,
    *,
    state_set: Any = _NOMINAL,
    joint_set: Any = None,
    prior_set: Any = None,
    **_: Any,
) -> tuple[np.ndarray, np.ndarray]:
    """No row observed: ``x^-`` and the largest-trace member of the set around ``P^-``."""
    s = prior_set if prior_set is not None else joint_set if joint_set is not None else state_set
    try:
        return x_pred, np.stack([_largest_trace(s, Pb) for Pb in P_pred])
    except (ValueError, ArithmeticError) as exc:  # pragma: no cover - reported with the step
        raise NumericalError(f"no measurement: the set's largest-trace member failed ({exc})") from exc


SDP_KERNEL = FilterKernel(sdp_robust_update, _sdp_no_update)
SDP_KERNEL_INPUT = FilterKernel(sdp_robust_update, _sdp_no_update, uses_input=True)


class SDPRobustFilter(Estimator):
    """The numerical min-max robust filter for any ambiguity sets (the reference filter).

    Parameters
    ----------
    system, x0, P0
        As for :class:`~drise_opt.KalmanFilter`; with an unknown input ``G``, ``d`` and ``P^d``
        are Algorithm 1's input estimate (Steps 2-3).
    state_set, noise_set : AmbiguitySet
        Independent sets on the prior state (nominal ``P^-_k``) and the noise (``R_k``), any
        protocol sets (:class:`~drise_opt.ambiguity.AmbiguitySet`), scalar parameters; with ``G``
        the gain is unbiased, ``(I - K C) G = 0``.
    joint_set : AmbiguitySet, optional
        A set on the joint law of (error, innovation) instead: of ``(x_k, y_k)`` without ``G``;
        with ``G``, of ``(e*, z)`` after Steps 1-3 (module docstring; Wasserstein-DRISE).
    prior_set : AmbiguitySet, optional
        A robust time update: the prior (``P*`` with ``G``, ``P^-`` without) is replaced by this
        set's largest-trace member before the update (KL-DRISE and the KL Kalman filter with a
        ``KLSet``); combines with ``joint_set``, not with ``state_set`` / ``noise_set``.
    solver : str
        cvxpy solver of the SDPs.

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt import LTVSystem, MomentSet, DRE
    >>> sys = LTVSystem(A=np.eye(1), C=np.eye(1), Q=np.eye(1), R=np.eye(1))
    >>> f = SDPRobustFilter(sys, np.zeros(1), np.eye(1), state_set=MomentSet(theta2=1.2))
    >>> g = DRE(sys, np.zeros(1), np.eye(1), MomentSet(theta2=1.2))
    >>> bool(np.allclose(f.step(np.array([1.0])).x, g.step(np.array([1.0])).x, rtol=1e-6))
    True
    """

    method = "SDP"

    def __init__(
        self,
        system: LTVSystem,
        x0: np.ndarray,
        P0: np.ndarray,
        *,
        state_set: AmbiguitySet = _NOMINAL,
        noise_set: AmbiguitySet = _NOMINAL,
        joint_set: AmbiguitySet | None = None,
        prior_set: AmbiguitySet | None = None,
        solver: str = "CLARABEL",
    ) -> None:
        super().__init__(system, x0, P0)
        from ..errors import ParameterRangeError
        from ..sdp.problem import _resolve_sets
        from ..sdp.runner import check_solver

        _resolve_sets(state_set, noise_set, joint_set)
        for name, s in (
            ("state_set", state_set),
            ("noise_set", noise_set),
            ("joint_set", joint_set),
            ("prior_set", prior_set),
        ):
            if s is not None and check_set(name, s).batch_size is not None:
                raise ParameterRangeError(f"{name} must have scalar parameters for SDPRobustFilter")
        if prior_set is not None and not (
            check_set("state_set", state_set).is_nominal and check_set("noise_set", noise_set).is_nominal
        ):
            raise ParameterRangeError(
                "prior_set combines with joint_set only: state_set and noise_set must keep their "
                "defaults (the prior set already describes the state's law before the update)"
            )
        self.state_set, self.noise_set, self.joint_set = state_set, noise_set, joint_set
        self.prior_set = prior_set
        self._kernel = SDP_KERNEL_INPUT if system.has_unknown_input else SDP_KERNEL
        self._params = dict(
            state_set=state_set,
            noise_set=noise_set,
            joint_set=joint_set,
            prior_set=prior_set,
            solver=check_solver("solver", solver),
        )
        self._finish_init()

    @property
    def p(self) -> int:
        """Dimension of the unknown input (its estimate ``d`` is Algorithm 1's, Steps 2-3)."""
        return self.system.p if self.system.has_unknown_input else 0
