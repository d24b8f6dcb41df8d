"""Error metrics of the closed-loop vehicle experiment (the paper's Table 1 columns).

Definitions (``T`` rows, ``n`` components; the heading error is wrapped):

* state error ``e_k = x_k - x_hat_k`` with component ``angle_index`` (the heading ``psi``, index 2)
  replaced by ``wrap_angle(psi_k - psi_hat_k)`` in ``(-pi, pi]``;
* **state RMSE** ``= sqrt( (1/T) sum_k ||e_k||_2^2 )`` -- one number mixing metres, radians and
  m/s, as in the paper and in Wang & Ye (2022): :func:`~drise_opt.experiments.protocol.rmse`;
* **per-component RMSE** ``RMSE_i = sqrt( (1/T) sum_k e_{k,i}^2 )``, so that
  ``RMSE^2 = sum_i RMSE_i^2``;
* **input RMSE** ``= sqrt( (1/T') sum_k ||d_k - d_hat_k||_2^2 )`` over the ``T'`` rows where
  ``d_hat_k`` has no NaN (rows of NaN mean "no estimate"); NaN when ``T' = 0``.

Which rows enter is the caller's choice (see :func:`loop_rmse` for the closed-loop convention).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..angles import wrap_angle
from ..errors import DimensionError, ParameterRangeError
from .protocol import rmse

__all__ = [
    "wrap_angle",
    "state_errors",
    "state_rmse",
    "component_rmse",
    "input_rmse",
    "input_component_rmse",
    "RMSESummary",
    "loop_rmse",
]


def _pair(name_a: str, a: ArrayLike, name_b: str, b: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 2:
        raise DimensionError(f"{name_a} must have shape (T, n), got {a.shape}")
    if b.shape != a.shape:
        raise DimensionError(f"{name_b} must have shape {a.shape} like {name_a}, got {b.shape}")
    if a.shape[0] == 0:
        raise DimensionError(f"{name_a} must have at least one row, got {a.shape}")
    return a, b


def state_errors(x: ArrayLike, x_hat: ArrayLike, *, angle_index: int | None = 2) -> np.ndarray:
    """Estimation errors ``x - x_hat``, shape (T, n), with the angle component wrapped.

    Parameters
    ----------
    x, x_hat : array_like, shape (T, n)
        True states and estimates.
    angle_index : int or None
        Component holding an angle (the heading, 2 for ``[p_x, p_y, psi, v]``); None wraps nothing.
    """
    x, x_hat = _pair("x", x, "x_hat", x_hat)
    e = x - x_hat
    if angle_index is not None:
        if not 0 <= int(angle_index) < x.shape[1]:
            raise ParameterRangeError(f"angle_index must be in [0, {x.shape[1] - 1}] or None, got {angle_index}")
        e[:, int(angle_index)] = wrap_angle(e[:, int(angle_index)])
    return e


def component_rmse(x: ArrayLike, x_hat: ArrayLike, *, angle_index: int | None = 2) -> np.ndarray:
    """Per-component RMSE ``sqrt(mean_k e_{k,i}^2)``, shape (n,) (heading error wrapped)."""
    e = state_errors(x, x_hat, angle_index=angle_index)
    return np.sqrt(np.mean(e * e, axis=0))


def state_rmse(x: ArrayLike, x_hat: ArrayLike, *, angle_index: int | None = 2) -> float:
    """State RMSE ``sqrt(mean_k ||x_k - x_hat_k||^2)`` (heading error wrapped).

    Examples
    --------
    >>> state_rmse([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], [[3.0, 4.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    3.5355339059327378
    """
    return float(rmse(state_errors(x, x_hat, angle_index=angle_index)))


def _valid_input_rows(d: ArrayLike, d_hat: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    d, d_hat = _pair("d", d, "d_hat", d_hat)
    if not np.all(np.isfinite(d)):
        raise ParameterRangeError("d (the true unknown input) must be finite")
    keep = ~np.any(np.isnan(d_hat), axis=1)
    return d[keep], d_hat[keep]


def input_rmse(d: ArrayLike, d_hat: ArrayLike) -> float:
    """Input RMSE ``sqrt(mean_k ||d_k - d_hat_k||^2)`` over rows of ``d_hat`` without NaN.

    Returns NaN when every row of ``d_hat`` has a NaN (an estimator without input estimates).
    """
    d, d_hat = _valid_input_rows(d, d_hat)
    if d.shape[0] == 0:
        return float("nan")
    return float(rmse(d - d_hat))


def input_component_rmse(d: ArrayLike, d_hat: ArrayLike) -> np.ndarray:
    """Per-component input RMSE, shape (p,), over rows without NaN (all NaN if none)."""
    d, d_hat = _valid_input_rows(d, d_hat)
    if d.shape[0] == 0:
        return np.full(d.shape[1], np.nan)
    e = d - d_hat
    return np.sqrt(np.mean(e * e, axis=0))


class RMSESummary(NamedTuple):
    """RMSEs of one closed-loop run (see :func:`loop_rmse`)."""

    state: float
    state_components: np.ndarray  #: shape (4,): p_x [m], p_y [m], psi [rad], v [m/s]
    input: float  #: NaN for estimators without input estimates
    input_components: np.ndarray  #: shape (2,): beta [rad], a [m/s^2]


def loop_rmse(result: Any, *, start: int = 1) -> RMSESummary:
    """RMSEs of a :class:`~drise_opt.sim.closed_loop.ClosedLoopResult`.

    States: rows ``start .. T`` of ``result.x`` against ``result.x_hat`` (row 0 of ``x_hat`` is
    the given initial estimate, not an estimator output, hence ``start = 1``). Inputs: rows
    ``start - 1 .. T - 1`` of ``result.d`` against ``result.d_hat`` (``d_hat[i]`` estimates
    ``d_i`` and comes from the estimator call at time ``i + 1``), so both cover the same calls.

    Parameters
    ----------
    result : ClosedLoopResult
        One closed loop.
    start : int
        First state row that enters (see above).
    """
    T = result.d.shape[0]
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or not 1 <= start <= T:
        raise ParameterRangeError(f"start must be an integer in [1, {T}], got {start!r}")
    xs, xh = result.x[start:], result.x_hat[start:]
    ds, dh = result.d[start - 1 :], result.d_hat[start - 1 :]
    return RMSESummary(
        state_rmse(xs, xh),
        component_rmse(xs, xh),
        input_rmse(ds, dh),
        input_component_rmse(ds, dh),
    )
