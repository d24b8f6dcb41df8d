"""The estimator protocol of the closed loop and two reference estimators.

An estimator is ANY object with ``step(y, u) -> out`` where ``out.x`` has shape (n,) = (4,) and
optionally ``out.d`` (p,), ``out.P`` (n, n), ``out.Pd`` (p, p) (missing, ``None`` or empty means
"not provided"). :func:`~drise_opt.sim.closed_loop.simulate` calls it at each time ``k >= 1`` with
the measurement ``y_k`` and the previously applied KNOWN control ``u_{k-1}``; ``out.x`` is
``x_hat_k`` and ``out.d`` the estimate of ``d_{k-1}``.

An estimator whose class attribute ``wants_truth`` is True is instead called as
``step(y, u, truth=x_k)`` with the true state in estimator coordinates (for tests and as the
"perfect estimator" baseline).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from ..errors import DimensionError

__all__ = ["Estimator", "EstimateOutput", "MeasurementOnlyEstimator", "TruthEstimator"]


@runtime_checkable
class Estimator(Protocol):
    """Anything with ``step(y, u)`` returning an object with ``.x`` (see the module docstring)."""

    def step(self, y: np.ndarray, u: np.ndarray) -> Any:
        """Estimate at time k from ``y_k`` and ``u_{k-1}``.

        Parameters
        ----------
        y : ndarray, shape (l,)
            Measurement ``y_k`` (``l = 4``, ``[p_x, p_y, psi, v]``, in the closed loop).
        u : ndarray, shape (2,)
            Known control applied at the previous step, ``u_{k-1} = [beta, a]``.

        Returns
        -------
        object
            With ``.x`` of shape (n,) and optionally ``.d``, ``.P``, ``.Pd`` (module docstring).
        """


class EstimateOutput(NamedTuple):
    """Minimal estimator output (the fields :func:`~drise_opt.sim.closed_loop.simulate` reads).

    Attributes
    ----------
    x : ndarray, shape (n,)
        State estimate ``x_hat_k``.
    d : ndarray, shape (p,), optional
        Estimate of the unknown input ``d_{k-1}``; default None (not provided).
    P : ndarray, shape (n, n), optional
        Error covariance of ``x``; default None.
    Pd : ndarray, shape (p, p), optional
        Error covariance of ``d``; default None.
    """

    x: np.ndarray
    d: np.ndarray | None = None
    P: np.ndarray | None = None
    Pd: np.ndarray | None = None


@dataclass(frozen=True)
class MeasurementOnlyEstimator:
    """``x_hat_k = C^+ y_k`` (Moore-Penrose pseudo-inverse; the measurement itself for C = I).

    A memoryless baseline row of the paper's table: no model, no input estimate.

    Parameters
    ----------
    C : array_like, shape (l, n), optional
        Measurement matrix; default the 4 x 4 identity.

    Examples
    --------
    >>> MeasurementOnlyEstimator().step(np.array([1.0, 2.0, 0.1, 9.0]), np.zeros(2)).x.tolist()
    [1.0, 2.0, 0.1, 9.0]
    """

    C: np.ndarray = field(default_factory=lambda: np.eye(4))
    _C_pinv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        C = np.array(self.C, dtype=float)
        if C.ndim != 2:
            raise DimensionError(f"C must have shape (l, n), got {C.shape}")
        C.setflags(write=False)
        pinv = np.linalg.pinv(C)
        pinv.setflags(write=False)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "_C_pinv", pinv)

    def step(self, y: ArrayLike, u: ArrayLike) -> EstimateOutput:
        """``C^+ y``, shape (n,).

        Parameters
        ----------
        y : array_like, shape (l,)
            Measurement ``y_k``; ``l`` is the number of rows of ``C``.
        u : array_like
            The previous control; ignored (the estimator has no model).

        Returns
        -------
        EstimateOutput
            ``x = C^+ y``; no ``d``, ``P`` or ``Pd``.
        """
        y = np.asarray(y, dtype=float)
        if y.shape != (self.C.shape[0],):
            raise DimensionError(f"y must have shape ({self.C.shape[0]},), got {y.shape}")
        return EstimateOutput(self._C_pinv @ y)


class TruthEstimator:
    """Returns the true state (``wants_truth = True``): the "perfect estimator" of the tests."""

    wants_truth: ClassVar[bool] = True

    def step(self, y: ArrayLike, u: ArrayLike, *, truth: ArrayLike) -> EstimateOutput:
        """A copy of ``truth``.

        Parameters
        ----------
        y : array_like
            The measurement; ignored.
        u : array_like
            The previous control; ignored.
        truth : array_like, shape (4,)
            The true state ``x_k`` in estimator coordinates ``[p_x, p_y, psi, v]``, passed by the
            closed loop because ``wants_truth`` is True.

        Returns
        -------
        EstimateOutput
            ``x`` a float copy of ``truth``; no ``d``, ``P`` or ``Pd``.
        """
        return EstimateOutput(np.array(truth, dtype=float))
