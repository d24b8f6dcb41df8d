"""Extended (EKF-style) versions of KF, ISE, DRE and DRISE for nonlinear discrete models.

The model is anything with the interface of :class:`drise_opt.models.CasadiModel`:
``discrete(x, u, d)``, ``jacobians(x, u, d) -> (A, B, G)``, ``output(x)``, ``output_jacobian(x)``
and the dimensions ``n, m, p, l``:

    x_{k+1} = F(x_k, u_k, d_k) + w_k,     y_k = h(x_k) + v_k.

What is linearised where (step ``k``, from ``x_hat_{k-1}, P_{k-1}``):

1. **Prediction.** ``x^-_k = F(x_hat_{k-1}, u_{k-1}, d_lin)`` with ``A_{k-1}, G_{k-1}`` the Jacobians
   of ``F`` at the same point and ``P^-_k = A P_{k-1} A^T + Q``. The filters estimate the increment
   ``d_{k-1} - d_lin`` through ``G_{k-1}``, so ``d_hat_{k-1} = d_lin + M_k (...)``. By default
   (``input_linearization="zero"``, and always for KF and DRE, which do not model the unknown input)
   ``d_lin = 0``. ``input_linearization="previous"`` (ISE/DRISE) uses ``d_lin = d_hat_{k-2}``:
   better for a large, slowly varying input known precisely, but a noisy one-step input estimate
   then feeds its noise into the prediction and the linearisation; on the vehicle experiment it
   raised the slip-angle input RMSE from about 0.4 rad to about 18 rad.
2. **Measurement.** ``C_k = dh/dx`` at ``x^-_k``; every innovation uses the linearisation of ``h``
   about ``x^-_k``: the kernels receive ``y_eff = (y_k - h(x^-_k)) + C_k x^-_k``, so that
   ``y_eff - C_k x = y_k - h(x^-_k) - C_k (x - x^-_k)``. Entries listed in ``angle_outputs`` of
   ``y_k - h(x^-_k)`` are wrapped to ``(-pi, pi]``.
3. The linear update kernels (:func:`kf_update`, :func:`ise_update`, :func:`dre_update`,
   :func:`drise_update`) do the rest through the shared loop of :mod:`drise_opt.filters.engine`, so
   with a linear model each extended filter is exactly its linear counterpart (tested).

Batches: ``x0`` of shape (B, n) (or per-trial parameters) runs B trajectories at once; the model,
its Jacobians and the output map are evaluated over the batch with ``casadi.Function.map``
(:class:`ExtendedPredictor`), never point by point, and each trial is linearised at its own
estimate.

``rank(C_k G_{k-1}) = p`` is checked at every step of ISE/DRISE (it depends on the linearisation
point: for the kinematic bicycle it fails at standstill): a
:class:`~drise_opt.errors.RankConditionError` naming the step (and the trial), raised, or recorded
for that trial with ``run(..., on_failure="record")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..ambiguity import Contamination, MomentSet
from ..angles import wrap_angle
from ..errors import ArgumentTypeError, DimensionError, ParameterRangeError, RankConditionError
from ..linalg import (
    RANK_COND_RTOL,
    RANK_RTOL,
    as_real_array,
    check_shape,
    check_symmetric_psd,
    full_column_rank,
    input_matrix,
    input_rank,
    input_rank_message,
    mT,
    mv,
    symmetrize,
)
from .common import StepMatrices
from .drise import FORMS
from .engine import Predictor
from .estimators import DRE_KERNEL, DRISE_KERNEL, ISE_KERNEL, KF_KERNEL, Estimator, check_rank_rtol, robust_options
from .result import StepOutput

__all__ = [
    "ExtendedEstimator",
    "ExtendedKalmanFilter",
    "ExtendedISE",
    "ExtendedDRE",
    "ExtendedDRISE",
    "ExtendedPredictor",
    "rank_deficient",
    "input_rank_deficient",
]

INPUT_LINEARIZATIONS = ("zero", "previous")


class ExtendedPredictor:
    """Step 1 of the extended filters: the model and its Jacobians over the batch (``Function.map``).

    Returns ``x^- = F(x, u, d_lin)``, ``P^- = A P A^T + Q`` with per-trial ``A, G`` at ``(x, u,
    d_lin)``, ``C = dh/dx`` at ``x^-`` and the effective measurement ``y_eff = (y - h(x^-)) + C x^-``
    (angles wrapped); see the module docstring. ``aux`` is ``d_lin`` (B, p) when the input
    linearisation follows the previous estimate, else ``None``.
    """

    def __init__(self, est: ExtendedEstimator, k0: int = 0) -> None:
        self.model, self.Q, self.R = est.model, est.Q[None], est.R[None]
        self.angle_outputs = est.angle_outputs
        self.uses_input, self.track_input = est.uses_input, est._track_input
        self.k0 = k0

    def __call__(
        self, x: np.ndarray, P: np.ndarray, aux: Any, i: int, y: np.ndarray, u: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, StepMatrices, np.ndarray, dict[int, Exception]]:
        model = self.model
        B = x.shape[0]
        d_lin = aux if aux is not None else np.zeros((B, model.p))
        U = u if u is not None else np.zeros((B, model.m))
        x_pred, A, Bu, G, h_pred, C = _linearize(model, x, U, d_lin)
        P_pred = symmetrize(A @ P @ mT(A) + self.Q)
        r = y - h_pred
        if self.angle_outputs.size:
            r[:, self.angle_outputs] = wrap_angle(r[:, self.angle_outputs])
        invalid: dict[int, Exception] = {}
        if self.uses_input:
            bad, sv, tol = input_rank_deficient(C, G)
            for j, s, t in zip(bad, sv, tol, strict=True):
                x_j = np.array2string(x[j], precision=3)
                where = f"time step k = {self.k0 + i + 1} at the linearisation point x = {x_j}"
                invalid[int(j)] = RankConditionError(
                    f"{input_rank_message(s, t, model.p, where)}; the unknown input is not observable there"
                )
        m = StepMatrices(A=A, Q=self.Q, C=C, R=self.R, B=Bu, G=G)
        return x_pred, P_pred, m, r + mv(C, x_pred), invalid

    def finish(self, aux: Any, out: StepOutput) -> tuple[Any, StepOutput]:
        """With ``input_linearization="previous"``: the input estimate is ``d_lin + M (...)`` and
        becomes the next linearisation point (where it is finite)."""
        if not self.track_input or aux is None:
            return aux, out
        d = aux + out.d
        return np.where(np.isfinite(d), d, aux), out._replace(d=d)


def _linearize(model: Any, x: np.ndarray, U: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, ...]:
    """``x^- = F(x, U, d)``, ``A, B, G`` there, ``h(x^-)`` and ``C = dh/dx`` at ``x^-``: one fused call
    (:meth:`CasadiModel.linearize_batch`) when the model has it, else the four batched calls."""
    if hasattr(model, "linearize_batch"):
        return tuple(model.linearize_batch(x, U, d))
    x_pred = model.discrete_batch(x, U, d)
    J = model.jacobians_batch(x, U, d)
    return x_pred, J.A, J.B, J.G, model.output_batch(x_pred), model.output_jacobian_batch(x_pred)


#: ``det(F^T F) / tr(F^T F)^p`` above this proves ``rank F = p`` with a wide margin (see
#: :func:`rank_deficient`); below it the SVD decides.
_GRAM_SURE = 1e-6


def _gram_sure(F: np.ndarray, rtol: float, tol: np.ndarray | None) -> np.ndarray:
    """True where ``F`` (B, l, p), l >= p >= 1, provably passes the rank test, from its Gram matrix.

    With ``G = F^T F``: ``det G = prod(sigma_i^2) <= sigma_p^2 sigma_1^(2(p-1))`` and
    ``sigma_1^2 <= tr G``, so ``sigma_p^2 >= det G / tr G^(p-1)`` and
    ``sigma_p^2 / sigma_1^2 >= det G / tr G^p``. Sure where the latter exceeds ``1e-6`` -- far above its
    rounding error (about ``1e-14``) -- and, for a test relative to ``sigma_1`` (``tol`` None),
    ``100 rtol^2``; for an absolute threshold ``tol`` (B,), where ``det G / tr G^(p-1) > 100 tol^2``.
    """
    p = F.shape[-1]
    with np.errstate(invalid="ignore", over="ignore", under="ignore", divide="ignore"):  # over/underflow: unsure
        Gm = mT(F) @ F
        tr = np.trace(Gm, axis1=-2, axis2=-1)
        if p == 1:
            det = Gm[:, 0, 0]
        elif p == 2:
            det = Gm[:, 0, 0] * Gm[:, 1, 1] - Gm[:, 0, 1] * Gm[:, 1, 0]
        else:
            det = np.linalg.det(Gm)
        if tol is None:
            return (det > max(_GRAM_SURE, 100.0 * rtol * rtol) * tr**p) & np.isfinite(tr)
        return (det > _GRAM_SURE * tr**p) & (det > 100.0 * tol * tol * tr ** (p - 1)) & np.isfinite(tr)


def rank_deficient(F: np.ndarray, rtol: float = RANK_COND_RTOL) -> np.ndarray:
    """Indices of the matrices of the stack ``F`` (B, l, p) that fail ``full_column_rank(F, rtol)``
    (the p-th singular value relative to the largest), with the same verdict, cheaper: only the
    matrices the Gram test (:func:`_gram_sure`) cannot clear go through the SVD."""
    B, l, p = F.shape
    if l < p:
        return np.arange(B)
    if p == 0:
        return np.zeros(0, dtype=int)
    unsure = np.flatnonzero(~_gram_sure(F, rtol, None))
    if unsure.size == 0:
        return unsure
    ok, _ = full_column_rank(F[unsure], rtol)
    return unsure[~np.atleast_1d(ok)]


def input_rank_deficient(
    C: np.ndarray, G: np.ndarray, rtol: float = RANK_COND_RTOL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trials whose ``C G`` fails the rank test :func:`drise_opt.linalg.input_rank`, with the same
    verdict, cheaper.

    Parameters
    ----------
    C : ndarray, shape (B, l, n)
    G : ndarray, shape (B, n, p)
    rtol : float

    Returns
    -------
    bad : ndarray of int
        Indices of the failing trials.
    sv, tol : ndarray
        Their singular values and thresholds (as :func:`~drise_opt.linalg.input_rank` returns them).

    The Gram test clears a trial when it proves the p-th singular value of ``F_n`` above ten times
    ``rtol ||C_n||_F ||G_n||_F`` (an upper bound of the test's threshold); the others are judged by
    :func:`~drise_opt.linalg.input_rank` itself.
    """
    B, l, p = G.shape[0], C.shape[-2], G.shape[-1]
    none = (np.zeros(0, dtype=int), np.zeros((0, min(l, p))), np.zeros(0))
    if p == 0:
        return none
    if l >= p:
        Fn, Cn, Gn = input_matrix(C, G)
        bound = rtol * np.sqrt(np.sum(Cn * Cn, axis=(-2, -1)) * np.sum(Gn * Gn, axis=(-2, -1)))
        unsure = np.flatnonzero(~_gram_sure(np.broadcast_to(Fn, (B, l, p)), rtol, np.broadcast_to(bound, (B,))))
    else:
        unsure = np.arange(B)
    if unsure.size == 0:
        return none
    Cu = C if C.shape[0] == 1 else C[unsure]
    ok, sv, tol = input_rank(np.broadcast_to(Cu, (unsure.size,) + C.shape[1:]), G[unsure], rtol)
    bad = ~np.atleast_1d(ok)
    return unsure[bad], np.reshape(sv, (unsure.size, -1))[bad], np.broadcast_to(tol, (unsure.size,))[bad]


class ExtendedEstimator(Estimator):
    """Shared set-up of the extended filters (see the module docstring for the linearisation).

    Parameters
    ----------
    model
        Discrete nonlinear model (``CasadiModel`` interface).
    Q : ndarray, shape (n, n)
        Process-noise covariance (symmetric PSD).
    R : ndarray, shape (l, l)
        Measurement-noise covariance (symmetric positive definite).
    x0 : ndarray, shape (n,) or (B, n)
    P0 : ndarray, shape (n, n) or (B, n, n)
    angle_outputs : sequence of int
        Output indices that are angles (their innovations are wrapped).
    """

    method = "extended"
    uses_input = False
    _track_input = False

    def __init__(
        self,
        model: Any,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        *,
        angle_outputs: Sequence[int] = (),
    ) -> None:
        for attr in ("discrete_batch", "jacobians_batch", "output_batch", "output_jacobian_batch", "n", "m", "p", "l"):
            if not hasattr(model, attr):
                raise ArgumentTypeError(f"model must provide {attr!r} (the CasadiModel interface)")
        n, l = model.n, model.l
        Q = as_real_array("Q", Q, copy=True)
        R = as_real_array("R", R, copy=True)
        check_shape("Q", Q, (n, n))
        check_symmetric_psd("Q", Q)
        check_shape("R", R, (l, l))
        check_symmetric_psd("R", R, definite=True)
        ang = tuple(int(i) for i in angle_outputs)
        if any(not 0 <= i < l for i in ang):
            raise DimensionError(f"angle_outputs must be output indices in [0, {l}), got {ang}")
        self.model, self.Q, self.R = model, Q, R
        self.angle_outputs = np.array(ang, dtype=int)
        self._init_state(n, x0, P0)
        self._params = {}
        self._kernel = KF_KERNEL

    @property
    def _dims(self) -> tuple[int, int, int]:
        return self.model.n, self.model.l, self.model.m

    @property
    def _has_known_input(self) -> bool:
        return True

    @property
    def p(self) -> int:
        """Dimension of the estimated unknown input (0 for EKF and extended DRE)."""
        return self.model.p if self.uses_input else 0

    def _predictor(self, N: int, k0: int = 0) -> Predictor:
        return ExtendedPredictor(self, k0)

    def compiled_spec(self) -> None:
        """The extended filters run on the numpy path (their closed loops are stepped)."""
        return None

    def _aux0(self, B: int) -> Any:
        return np.zeros((B, self.model.p)) if self._track_input else None

    def reset(self) -> None:
        """Return to ``(x0, P0)`` at time 0."""
        super().reset()
        self._aux = self._aux0(self._x.shape[0])

    def _check_u(self, U: Any, name: str, shape: tuple[int, ...]) -> np.ndarray | None:
        if U is None and self.model.m:
            raise DimensionError(f"{name} is required: the model has m = {self.model.m} known inputs")
        if U is None:
            return None
        U = as_real_array(name, U)
        check_shape(name, U, shape)
        if not np.all(np.isfinite(U)):
            raise DimensionError(f"{name} contains NaN or inf")
        return U

    def __repr__(self) -> str:
        return f"{type(self).__name__}(model={self.model!r})"


def _input_linearization(value: str) -> bool:
    if value not in INPUT_LINEARIZATIONS:
        raise ParameterRangeError(f"input_linearization must be one of {INPUT_LINEARIZATIONS}, got {value!r}")
    return value == "previous"


class ExtendedKalmanFilter(ExtendedEstimator):
    """Extended Kalman filter (unknown input set to zero).

    Parameters
    ----------
    model, Q, R, x0, P0, angle_outputs
        As for :class:`ExtendedEstimator`.
    """

    method = "EKF"

    def __init__(
        self,
        model: Any,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        *,
        angle_outputs: Sequence[int] = (),
    ) -> None:
        super().__init__(model, Q, R, x0, P0, angle_outputs=angle_outputs)
        self._finish_init()


class ExtendedISE(ExtendedEstimator):
    """Extended ISE: :func:`~drise_opt.filters.ise_update` on the linearisation (module docstring).

    Parameters
    ----------
    model, Q, R, x0, P0, angle_outputs
        As for :class:`ExtendedEstimator`.
    rank_rtol : float
        As for :class:`~drise_opt.ISE`.
    input_linearization : {"zero", "previous"}
        Where the model is linearised in the unknown input: ``d = 0`` or the previous estimate
        (module docstring).
    """

    method = "ISE"
    uses_input = True

    def __init__(
        self,
        model: Any,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        *,
        rank_rtol: float = RANK_RTOL,
        angle_outputs: Sequence[int] = (),
        input_linearization: str = "zero",
    ) -> None:
        super().__init__(model, Q, R, x0, P0, angle_outputs=angle_outputs)
        if model.p < 1:
            raise DimensionError("ExtendedISE needs a model with an unknown input (p >= 1)")
        check_rank_rtol(rank_rtol)
        self.input_linearization = input_linearization
        self._track_input = _input_linearization(input_linearization)
        self._kernel, self._params = ISE_KERNEL, {"rank_rtol": rank_rtol}
        self._finish_init()


class ExtendedDRE(ExtendedEstimator):
    """Extended DRE (unknown input set to zero); options as for :class:`~drise_opt.DRE`.

    Parameters
    ----------
    model, Q, R, x0, P0, angle_outputs
        As for :class:`ExtendedEstimator`.
    state_set, noise_set, contamination, whitening, rank_rtol
        As for :class:`~drise_opt.DRE`.
    """

    method = "DRE"

    def __init__(
        self,
        model: Any,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        contamination: Contamination = Contamination(),
        *,
        whitening: str = "symmetric",
        rank_rtol: float = RANK_RTOL,
        angle_outputs: Sequence[int] = (),
    ) -> None:
        super().__init__(model, Q, R, x0, P0, angle_outputs=angle_outputs)
        self._kernel = DRE_KERNEL
        self._params = robust_options(state_set, noise_set, contamination, whitening, rank_rtol)
        self._finish_init()


class ExtendedDRISE(ExtendedEstimator):
    """Extended DRISE (Algorithm 1 on the linearisation); options as for :class:`~drise_opt.DRISE`.

    Parameters
    ----------
    model, Q, R, x0, P0, angle_outputs
        As for :class:`ExtendedEstimator`.
    state_set, noise_set, contamination, whitening, form, rank_rtol, clip_input
        As for :class:`~drise_opt.DRISE`.
    input_linearization : {"zero", "previous"}
        Where the model is linearised in the unknown input: ``d = 0`` or the previous estimate
        (module docstring).
    """

    method = "DRISE"
    uses_input = True

    def __init__(
        self,
        model: Any,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        contamination: Contamination = Contamination(),
        *,
        whitening: str = "symmetric",
        form: str = "paper",
        rank_rtol: float = RANK_RTOL,
        angle_outputs: Sequence[int] = (),
        input_linearization: str = "zero",
        clip_input: bool = False,
    ) -> None:
        super().__init__(model, Q, R, x0, P0, angle_outputs=angle_outputs)
        if model.p < 1:
            raise DimensionError("ExtendedDRISE needs a model with an unknown input (p >= 1)")
        if form not in FORMS:
            raise ParameterRangeError(f"form must be one of {FORMS}, got {form!r}")
        if not isinstance(clip_input, bool):
            raise ArgumentTypeError(f"clip_input must be a bool, got {type(clip_input).__name__}")
        self.input_linearization = input_linearization
        self._track_input = _input_linearization(input_linearization)
        opts = robust_options(state_set, noise_set, contamination, whitening, rank_rtol)
        self._kernel, self._params = DRISE_KERNEL, dict(opts, form=form, clip_input=clip_input)
        self._finish_init()
