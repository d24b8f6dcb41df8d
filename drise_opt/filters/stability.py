"""What the error of DRISE does when Huber's psi saturates: the dynamics the clipped correction leaves.

In Algorithm 1 the unknown-input estimate (Step 2) and the time update (Step 3) use the raw
innovation, and only Step 4 is clipped. When an outlier (or a large model error) saturates psi in
every component, Step 4's correction ``L S^{-1/2} psi(...)`` is bounded by ``K`` whatever the
error, so the error evolves, up to bounded terms, as

    e_{k+1} = (I - G M_{k+1} C) A e_k + (bounded),

with ``M`` the input-estimation gain of line 5. If the spectral radius of ``(I - G M C) A``
exceeds 1, one outlier that throws the estimate far enough for psi to saturate is never recovered
from: the error grows geometrically with that rate while ``tr P`` stays small (the covariance
recursion does not see the clipping). Without clipping the full Step-4 correction is linear and
the error dynamics are those of the (stable) time-varying filter.

:func:`saturated_error_dynamics` computes the matrix and its spectral radius for a given
prediction covariance; :func:`clipped_stability` runs an estimator's covariance recursion to its
steady state (it does not depend on the data) and evaluates them there. Policy: DRISE does not
refuse such a system at run time (a persistent large innovation may be a genuine unknown input as
well as an outlier); this check is how to find out before trusting clipping on a system.
The finding and the reproducer are in ``papers/derivations/clipped_drise_stability.md``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .._validate import positive_int
from ..errors import DimensionError, ParameterRangeError
from ..linalg import symmetrize
from .ise import input_estimate

__all__ = ["SaturatedDynamics", "saturated_error_dynamics", "clipped_stability"]


class SaturatedDynamics(NamedTuple):
    """The error dynamics left when psi saturates."""

    matrix: np.ndarray  #: (n, n) ``(I - G M C) A``
    spectral_radius: float  #: its largest eigenvalue modulus (> 1: saturation is never left)
    P_pred: np.ndarray  #: (n, n) the prediction covariance it was evaluated at
    M: np.ndarray  #: (p, l) the input-estimation gain (line 5)


def saturated_error_dynamics(
    P_pred: np.ndarray,
    A: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    G: np.ndarray,
    *,
    theta2x: float = 1.0,
    theta2v: float = 1.0,
    form: str = "paper",
) -> SaturatedDynamics:
    """``(I - G M C) A`` and its spectral radius at the prediction covariance ``P_pred``.

    ``M`` is computed as DRISE computes it (line 5): from ``P^-`` and ``R`` in the paper form, from
    ``theta2x P^-`` and ``theta2v R`` in the consistent form. ``A`` is the transition *into* the
    step (the next prediction), ``C``, ``R``, ``G`` those of the step.
    """
    if form not in ("paper", "consistent"):
        raise ParameterRangeError(f"form must be 'paper' or 'consistent', got {form!r}")
    P_nom, R_nom = (theta2x * P_pred, theta2v * R) if form == "consistent" else (P_pred, R)
    n = A.shape[0]
    if G.ndim != 2 or G.shape[0] != n:
        raise DimensionError(f"G must have shape ({n}, p), got {np.shape(G)}")
    ie = input_estimate(np.zeros(n), P_nom, np.zeros(C.shape[0]), C, R_nom, G)
    Mx = (np.eye(n) - G @ ie.M @ C) @ A
    return SaturatedDynamics(Mx, float(np.max(np.abs(np.linalg.eigvals(Mx)))), P_pred, ie.M)


def clipped_stability(estimator: Any, steps: int = 2000) -> SaturatedDynamics:
    """:func:`saturated_error_dynamics` of a DRISE estimator on an LTI system at its steady state.

    The covariance recursion is run for ``steps`` steps on zero measurements (it does not depend
    on them) from the estimator's ``P0``; the prediction covariance of the last step is used.
    """
    system = getattr(estimator, "system", None)
    if system is None or not system.has_unknown_input:
        raise ParameterRangeError("clipped_stability needs an estimator on a system with an unknown input G")
    if not system.is_time_invariant:
        raise ParameterRangeError("clipped_stability needs a time-invariant system (its steady state)")
    if estimator.batch_size is not None:
        raise ParameterRangeError("clipped_stability takes an unbatched estimator")
    steps = positive_int("steps", steps)
    res = estimator.run(
        np.zeros((int(steps), system.l)),
        None if not system.has_known_input else np.zeros((int(steps), system.m)),
        keep=("P",),
        backend="numpy",
    )
    H = system.matrices_at(1)
    P_pred = H.A @ res.P[-1] @ H.A.T + H.Q
    return saturated_dynamics_of(symmetrize(P_pred), H, estimator._params)


def saturated_dynamics_of(P_pred: np.ndarray, H: Any, params: dict[str, Any]) -> SaturatedDynamics:
    """:func:`saturated_error_dynamics` at ``P_pred`` with the matrices ``H`` and a kernel's ``params``.

    Parameters
    ----------
    P_pred : ndarray, shape (n, n)
        Prediction covariance.
    H : StepMatrices-like
        ``A``, ``C``, ``R``, ``G`` of the step.
    params : dict
        The kernel parameters (``theta2x``, ``theta2v``, ``form``; the defaults when absent).
    """
    return saturated_error_dynamics(
        P_pred,
        H.A,
        H.C,
        H.R,
        H.G,
        theta2x=float(params.get("theta2x", 1.0)),
        theta2v=float(params.get("theta2v", 1.0)),
        form=params.get("form", "paper"),
    )
