"""Gradients of a run's loss with respect to the ambiguity parameters (CasADi's AD on the compiled run).

A compiled run (:mod:`drise_opt.filters.compiled`) is one CasADi expression of
``theta = (theta2^x, theta2^v, K, i_min)``, so the derivative of, say, the state RMSE over a whole
record with respect to ``theta2^x`` or ``eps`` is exact up to rounding (reverse mode through every
step, the Jacobi rotations included) -- useful to tune a robust filter by gradient descent, or to
see how sensitive a conclusion is to a parameter. Huber's psi makes the loss piecewise smooth in
``K``: the gradient is that of the piece the data are on.

``eps`` enters through ``K(eps)`` and ``i_min(eps, K)``; with ``g(K) = 2 phi(K) / K - 2 Phi(-K)``
(``g'(K) = -2 phi(K) / K^2``) and ``g(K) = eps / (1 - eps)``,

    dK/deps = -K^2 / (2 phi(K) (1 - eps)^2),
    di_min/deps = -(1 - 2 Phi(-K)) + 2 (1 - eps) phi(K) dK/deps.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np
from scipy.stats import norm

from ..errors import DimensionError, ParameterRangeError
from .compiled import horizon_rows, run_function

__all__ = ["loss_gradient", "WRT", "TARGETS"]

#: Parameters a gradient can be taken with respect to.
WRT = ("theta2x", "theta2v", "K", "i_min", "eps")
#: What the loss compares: the state estimates or the input estimates.
TARGETS = ("x", "d")


def loss_gradient(
    estimator: Any,
    Y: np.ndarray,
    truth: np.ndarray,
    U: np.ndarray | None = None,
    *,
    wrt: Sequence[str] = ("theta2x",),
    target: str = "x",
) -> tuple[float, dict[str, float]]:
    """RMSE of a run and its gradient with respect to the estimator's parameters.

    Parameters
    ----------
    estimator : KalmanFilter, ISE, DRE or DRISE
        With shared (scalar) parameters; its compiled step is differentiated.
    Y : ndarray, shape (N, l) or (B, N, l)
        Records without missing rows (B trials share the parameters; the RMSE pools them).
    truth : ndarray, shape ([B,] N, n) for ``target="x"`` or ([B,] N, p) for ``"d"``
        The true states ``x_1 .. x_N`` (or inputs ``d_0 .. d_{N-1}``), aligned with the result rows.
    U : ndarray, shape ([B,] N, m), optional
        Known inputs.
    wrt : sequence of {"theta2x", "theta2v", "K", "i_min", "eps"}
        ``eps`` is the derivative along ``(K(eps), i_min(eps))`` of the estimator's contamination.
    target : {"x", "d"}

    Returns
    -------
    (float, dict)
        ``sqrt(mean_k |e_k|^2)`` pooled over trials and steps, and ``{name: d RMSE / d name}``.
    """
    spec = estimator.compiled_spec()
    if spec is None:
        raise ParameterRangeError(
            f"loss_gradient needs a filter the compiled path covers, got {type(estimator).__name__}"
        )
    bad = [w for w in wrt if w not in WRT]
    if bad or isinstance(wrt, str):
        raise ParameterRangeError(f"wrt must be a sequence of names from {WRT}, got {wrt!r}")
    if target not in TARGETS:
        raise ParameterRangeError(f"target must be one of {TARGETS}, got {target!r}")
    if target == "d" and spec.kind not in ("ISE", "DRISE"):
        raise ParameterRangeError(f"target='d' needs an unknown-input filter (ISE, DRISE), got {spec.kind}")
    if estimator.batch_size is not None and any(np.ndim(v) for v in estimator._params.values()):
        raise ParameterRangeError("loss_gradient needs shared (scalar) parameters, not per-trial arrays")
    Yb, Ub, B = estimator._records(Y, U)
    if np.isnan(Yb).any():
        raise ParameterRangeError("loss_gradient needs records without missing rows (NaN in Y)")
    N = Yb.shape[1]
    width = spec.n if target == "x" else spec.p
    T = np.asarray(truth, dtype=float)
    T = T[None] if T.ndim == 2 else T
    if T.shape != (B, N, width):
        raise DimensionError(f"truth must have shape {(N, width)} or {(B, N, width)}, got {np.shape(truth)}")
    n, l, m, p = spec.n, spec.l, spec.m, spec.p
    H = estimator.system.horizon(0, N)
    mats = horizon_rows(H, n, l, m, p, N)
    x0 = np.broadcast_to(estimator._x0b, (B, n))
    P0r = np.reshape(np.swapaxes(estimator._P0b, -1, -2), (estimator._P0b.shape[0], n * n))
    th = ca.MX.sym("theta", 4)
    F = run_function(spec, N)
    if B > 1:
        F = F.map(B)
    Ucols = np.zeros((m, 1)) if Ub is None or not m else np.reshape(Ub, (B * N, m)).T
    outs = F(x0.T, P0r.T, np.reshape(Yb, (B * N, l)).T, Ucols, *(M.T for M in mats), th)
    est = outs[0] if target == "x" else outs[2]
    err = est - ca.DM(np.reshape(T, (B * N, width)).T)
    loss = ca.sqrt(ca.sumsqr(err) / (B * N))
    fun = ca.Function("loss_gradient", [th], [loss, ca.gradient(loss, th)])
    theta = estimator._theta(1)[0]
    value, grad = fun(theta)
    g = dict(zip(("theta2x", "theta2v", "K", "i_min"), np.asarray(grad).ravel().tolist(), strict=True))
    if "eps" in wrt:
        g["eps"] = _eps_chain(float(np.asarray(estimator._params.get("K", np.inf))), theta, g)
    return float(value), {w: float(g[w]) for w in wrt}


def _eps_chain(K: float, theta: np.ndarray, g: dict[str, float]) -> float:
    """``d loss / d eps`` from the partial derivatives in ``K`` and ``i_min`` (module docstring)."""
    if not np.isfinite(K):
        raise ParameterRangeError("the derivative in eps needs eps > 0 (K finite); at eps = 0 psi is the identity")
    i_min = float(theta[3])
    c = 1.0 - 2.0 * norm.cdf(-K)
    one_minus_eps = i_min / c
    phi = norm.pdf(K)
    dK = -K * K / (2.0 * phi * one_minus_eps**2)
    di = -c + 2.0 * one_minus_eps * phi * dK
    return g["K"] * dK + g["i_min"] * di
