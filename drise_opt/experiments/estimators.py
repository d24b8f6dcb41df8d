"""Every estimator of the library by name, for the linear example and for the vehicle's model.

An experiment's config names its methods (``methods=("DRISE", "W-DRISE", ...)``) and carries the
parameters they need (:class:`EstimatorSettings`: ``theta2x``, ``theta2v``, ``eps``, ``form``, the
Wasserstein ``radius`` and the KL ``tolerance``). The names:

=================== ==============================================================================
``KF``              Kalman filter (ignores ``G``)
``ISE``             Algorithm 1, Steps 1-3 and the minimum-variance update (Gillijns-De Moor)
``DRE``             Wang & Ye's DRE: ``MomentSet(theta2x)``, ``MomentSet(theta2v)``, ``Contamination(eps)``
``DRISE``           Algorithm 1 with the same sets, ``form``
``DRISE (clip d)``  DRISE with the Step-2 innovation clipped too (``clip_input``, an extension)
``DRISE (cons.)``   DRISE in the consistent form whatever ``form`` says (both forms side by side)
``WKF``             Wasserstein Kalman filter, ball of ``radius`` (Frank-Wolfe)
``KLKF``            KL-robust Kalman filter, ``tolerance`` (Levy-Nikoukhah)
``W-DRISE``         ``DRISE(state_set=WassersteinSet(radius))``: Steps 1-3, then the Wasserstein update
``KL-DRISE``        ``DRISE(state_set=KLSet(tolerance))``: Steps 1-3, then the KL update
``SDP``             the numerical min-max filter over the two moment sets (one SDP per step and trial)
``PG-ISE``          persistence-gated ISE (this project's extension, :mod:`drise_opt.filters.memory`):
                    ``Contamination(eps)``, window 3
=================== ==============================================================================

plus ``measurement only`` (``x_hat = C^+ y``), which each experiment computes itself.

On the vehicle the filters run on the linearised kinematic bicycle (:mod:`drise_opt.filters.extended`):
KF, ISE, DRE and DRISE are the library's extended classes; for the other sets this module plugs the
same update kernels into :class:`~drise_opt.filters.ExtendedEstimator` (:class:`ExtendedSetFilter`),
which is how the extended classes are built too.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from .._docs import fill_doc
from ..ambiguity import Contamination, KLSet, MomentSet, WassersteinSet
from ..errors import DimensionError, ParameterRangeError
from ..filters import (
    DRE,
    DRISE,
    ISE,
    ExtendedDRE,
    ExtendedDRISE,
    ExtendedEstimator,
    ExtendedISE,
    ExtendedKalmanFilter,
    ExtendedPersistenceISE,
    KalmanFilter,
    KLRobustKalmanFilter,
    PersistenceISE,
    SDPRobustFilter,
    WassersteinKalmanFilter,
)
from ..filters.drise_sets import KL_DRISE_KERNEL, WASSERSTEIN_DRISE_KERNEL
from ..filters.kl import KL_KERNEL
from ..filters.sdp_robust import SDP_KERNEL_INPUT
from ..filters.wasserstein import WASSERSTEIN_KERNEL, wasserstein_options
from ..linalg import RANK_RTOL

__all__ = [
    "ESTIMATORS",
    "INPUT_ESTIMATORS",
    "EstimatorSettings",
    "ExtendedSetFilter",
    "check_methods",
    "linear_estimators",
    "extended_estimators",
]

#: Every estimator name (module docstring), in table order.
ESTIMATORS = (
    "DRISE",
    "ISE",
    "DRE",
    "KF",
    "DRISE (clip d)",
    "WKF",
    "KLKF",
    "W-DRISE",
    "KL-DRISE",
    "SDP",
    "PG-ISE",
    "DRISE (cons.)",
)
#: The names that estimate the unknown input.
INPUT_ESTIMATORS = ("DRISE", "ISE", "DRISE (clip d)", "W-DRISE", "KL-DRISE", "SDP", "PG-ISE", "DRISE (cons.)")
_BASELINE = "measurement only"


class EstimatorSettings(Protocol):
    """The fields of a config the estimators read (:class:`~drise_opt.experiments.linear.LinearScenario`,
    :class:`~drise_opt.experiments.vehicle.VehicleExperiment`)."""

    # read-only members, so that frozen dataclasses satisfy the protocol
    @property
    def theta2x(self) -> float: ...
    @property
    def theta2v(self) -> float: ...
    @property
    def eps(self) -> float: ...
    @property
    def form(self) -> str: ...
    @property
    def radius(self) -> float: ...
    @property
    def tolerance(self) -> float: ...


def check_methods(methods: Sequence[str]) -> None:
    """Raise :class:`ParameterRangeError` unless ``methods`` is a non-empty tuple of known, distinct names.

    Parameters
    ----------
    methods : sequence of str
        Names of :data:`ESTIMATORS` or ``"measurement only"``.
    """
    known = ESTIMATORS + (_BASELINE,)
    if isinstance(methods, str) or not methods:
        raise ParameterRangeError(f"methods must be a non-empty tuple of names from {known}, got {methods!r}")
    unknown = [m for m in methods if m not in known]
    if unknown:
        raise ParameterRangeError(f"unknown methods {sorted(unknown)}; choose from {known}")
    if len(set(methods)) != len(methods):
        raise ParameterRangeError(f"methods must be distinct, got {methods!r}")


def check_set_parameters(radius: float, tolerance: float) -> None:
    """Validate the Wasserstein radius and the KL tolerance (the sets' own checks).

    Parameters
    ----------
    radius : float
        Wasserstein radius, ``>= 0``.
    tolerance : float
        KL tolerance, ``>= 0``.
    """
    WassersteinSet(radius), KLSet(tolerance)


def _moment(s: EstimatorSettings) -> tuple[MomentSet, MomentSet, Contamination]:
    return MomentSet(theta2=s.theta2x), MomentSet(theta2=s.theta2v), Contamination(s.eps)


def linear_estimators(s: EstimatorSettings, methods: Sequence[str]) -> dict[str, Callable[..., Any]]:
    """Factories ``(system, x0, P0) -> estimator`` of ``methods`` (without ``measurement only``).

    Parameters
    ----------
    s : EstimatorSettings
        The parameters (module docstring).
    methods : sequence of str
        Names of :data:`ESTIMATORS`.
    """
    sx, sv, c = _moment(s)
    facs: dict[str, Callable[..., Any]] = {
        "DRISE": lambda sy, x0, P0: DRISE(sy, x0, P0, sx, sv, c, form=s.form),
        "DRISE (clip d)": lambda sy, x0, P0: DRISE(sy, x0, P0, sx, sv, c, form=s.form, clip_input=True),
        "DRISE (cons.)": lambda sy, x0, P0: DRISE(sy, x0, P0, sx, sv, c, form="consistent"),
        "ISE": lambda sy, x0, P0: ISE(sy, x0, P0),
        "DRE": lambda sy, x0, P0: DRE(sy, x0, P0, sx, sv, c),
        "KF": lambda sy, x0, P0: KalmanFilter(sy, x0, P0),
        "WKF": lambda sy, x0, P0: WassersteinKalmanFilter(sy, x0, P0, radius=s.radius),
        "KLKF": lambda sy, x0, P0: KLRobustKalmanFilter(sy, x0, P0, tolerance=s.tolerance),
        "W-DRISE": lambda sy, x0, P0: DRISE(sy, x0, P0, state_set=WassersteinSet(s.radius)),
        "KL-DRISE": lambda sy, x0, P0: DRISE(sy, x0, P0, state_set=KLSet(s.tolerance)),
        "SDP": lambda sy, x0, P0: SDPRobustFilter(sy, x0, P0, state_set=sx, noise_set=sv),
        "PG-ISE": lambda sy, x0, P0: PersistenceISE(sy, x0, P0, c),
    }
    return {m: facs[m] for m in methods if m != _BASELINE}


@fill_doc
class ExtendedSetFilter(ExtendedEstimator):
    """An update kernel of the Wasserstein, KL or SDP filters on the linearised model.

    :class:`~drise_opt.filters.ExtendedEstimator` does the prediction and the linearisation (module
    docstring of :mod:`drise_opt.filters.extended`); the update is the linear filter's kernel, so
    with a linear model this is exactly the linear filter (tested).

    Parameters
    ----------
    model, Q, R, x0, P0, angle_outputs
        As for :class:`~drise_opt.filters.ExtendedEstimator`.
    kind : {"WKF", "KLKF", "W-DRISE", "KL-DRISE", "SDP"}
        The filter.
    {radius_tolerance}
    state_set, noise_set : MomentSet
        The sets of the ``SDP`` filter.
    """

    KINDS = ("WKF", "KLKF", "W-DRISE", "KL-DRISE", "SDP")

    def __init__(
        self,
        model: Any,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        kind: str,
        *,
        radius: float = 0.0,
        tolerance: float = 0.0,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        angle_outputs: Sequence[int] = (),
    ) -> None:
        if kind not in self.KINDS:
            raise ParameterRangeError(f"kind must be one of {self.KINDS}, got {kind!r}")
        super().__init__(model, Q, R, x0, P0, angle_outputs=angle_outputs)
        self.method = kind
        self.uses_input = kind in ("W-DRISE", "KL-DRISE", "SDP")
        if self.uses_input and model.p < 1:
            raise DimensionError(f"{kind} needs a model with an unknown input (p >= 1)")
        if kind in ("WKF", "W-DRISE"):
            ws, opts = wasserstein_options(radius, "frank-wolfe", "sqrt", *_fw_defaults())
            if kind == "WKF":  # Gelbrich ball on the joint of (x_k, y_k), Frank-Wolfe
                self._kernel, self._params = WASSERSTEIN_KERNEL, dict(radius=ws.radius, sdp=None, **opts)
            else:  # Algorithm 1, Steps 1-3 (lines 4-10), then the ball's update of (e*, s)
                self._kernel = WASSERSTEIN_DRISE_KERNEL
                self._params = dict(radius=ws.radius, tol=opts["tol"], max_iter=opts["max_iter"], rank_rtol=RANK_RTOL)
        elif kind in ("KLKF", "KL-DRISE"):
            tol = KLSet(tolerance).tolerance
            self._kernel = KL_KERNEL if kind == "KLKF" else KL_DRISE_KERNEL
            self._params = {"tolerance": tol} if kind == "KLKF" else {"tolerance": tol, "rank_rtol": RANK_RTOL}
        else:  # the min-max SDP with unbiased gains, (I - K C) G = 0
            self._kernel = SDP_KERNEL_INPUT
            self._params = dict(state_set=state_set, noise_set=noise_set, joint_set=None, solver="CLARABEL")
        self._finish_init()


def _fw_defaults() -> tuple[float, int]:
    from ..ambiguity.wasserstein import FW_MAX_ITER, FW_TOL

    return FW_TOL, FW_MAX_ITER


def extended_estimators(
    s: EstimatorSettings,
    methods: Sequence[str],
    model: Any,
    Q: np.ndarray,
    R: np.ndarray,
    x0: np.ndarray,
    P0: np.ndarray,
    *,
    angle_outputs: Sequence[int] = (),
) -> dict[str, Callable[[], Any]]:
    """Fresh-estimator factories ``() -> estimator`` of ``methods`` on a nonlinear ``model``
    (without ``measurement only``).

    Parameters
    ----------
    s : EstimatorSettings
        The parameters (module docstring).
    methods : sequence of str
        Names of :data:`ESTIMATORS`.
    model
        A :class:`~drise_opt.models.CasadiModel`.
    Q, R : ndarray
        Process- and measurement-noise covariances.
    x0, P0 : ndarray
        Initial estimate and covariance, ``(n,)`` / ``(n, n)`` or batched ``(B, n)`` / ``(B, n, n)``.
    angle_outputs : sequence of int
        Output indices that are angles.
    """
    sx, sv, c = _moment(s)
    kw: dict[str, Any] = dict(angle_outputs=angle_outputs)
    facs: dict[str, Callable[[], Any]] = {
        "DRISE": lambda: ExtendedDRISE(model, Q, R, x0, P0, sx, sv, c, form=s.form, **kw),
        "DRISE (clip d)": lambda: ExtendedDRISE(model, Q, R, x0, P0, sx, sv, c, form=s.form, clip_input=True, **kw),
        "DRISE (cons.)": lambda: ExtendedDRISE(model, Q, R, x0, P0, sx, sv, c, form="consistent", **kw),
        "ISE": lambda: ExtendedISE(model, Q, R, x0, P0, **kw),
        "DRE": lambda: ExtendedDRE(model, Q, R, x0, P0, sx, sv, c, **kw),
        "KF": lambda: ExtendedKalmanFilter(model, Q, R, x0, P0, **kw),
        "PG-ISE": lambda: ExtendedPersistenceISE(model, Q, R, x0, P0, c, **kw),
    }

    def set_filter(kind: str) -> Callable[[], Any]:
        return lambda: ExtendedSetFilter(
            model, Q, R, x0, P0, kind, radius=s.radius, tolerance=s.tolerance, state_set=sx, noise_set=sv, **kw
        )

    for kind in ExtendedSetFilter.KINDS:
        facs[kind] = set_filter(kind)
    return {m: facs[m] for m in methods if m != _BASELINE}
