"""The closed loop for many vehicles at once: R runs x M methods advance in lockstep.

Loop ``(m, r)`` (method ``m``, run ``r``) is vehicle ``m R + r`` of one :class:`BatchPlant`. Each
method has one estimator batched over the R runs, stepped with ``on_failure="record"``. The time
line is that of :func:`drise_opt.sim.closed_loop.simulate` (module docstring there), row by row:

    y_k = x_k + v_k + o_k;  x_hat_k = est.step(y_k, u_{k-1}) (k >= 1);  u_k = controller(x_hat_k);
    x_{k+1} = plant(x_k, u_k + d_k) + w_k.

Run ``r`` uses only its own noise realisation and its own rows of every batched computation, so its
numbers do not depend on which other runs share the batch (tested to 1e-9). A loop fails -- and is
recorded as failed with the reason, its plant frozen and its estimates ignored -- when its plant
spins or becomes non-finite, its estimator fails, or the controller output is not finite; the
other loops go on.

Metrics are accumulated while the loop runs (so a 1,000-run batch needs no trajectory storage):
the RMSEs of :func:`drise_opt.experiments.metrics.loop_rmse` (states rows ``1..T``, heading wrapped; inputs
rows ``0..T-1`` where ``d_hat`` is finite), the cross-track RMS of the true path (as
``ReferencePath.cross_track_errors``), and per step the error norms ``|x_k - x_hat_k|`` and
``|d_k - d_hat_k|`` (float32) for the figures. Full trajectories are kept for the runs in
``keep_runs``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..angles import wrap_angle
from ..errors import DimensionError, ParameterRangeError
from .batch_control import BatchControllerState, project_batch, pure_pursuit_pi_batch
from .batch_plant import BatchPlant
from .closed_loop import ClosedLoopResult
from .controllers import PurePursuitPI
from .noise import NoiseRealisation
from .reference import ReferencePath

__all__ = ["BatchLoopResult", "BatchMeasurementOnly", "simulate_batch"]


class _Out:
    __slots__ = ("P", "Pd", "d", "x")

    def __init__(self, x: np.ndarray) -> None:
        self.x, self.d, self.P, self.Pd = x, None, None, None


class BatchMeasurementOnly:
    """``x_hat_k = y_k`` for a batch (the "measurement only" row; ``C = I``); it never fails."""

    def __init__(self, batch: int) -> None:
        self.failed_step = np.full(int(batch), -1)
        self.failure = np.full(int(batch), "", dtype=str)

    def step(self, y: np.ndarray, u: np.ndarray, *, on_failure: str = "record") -> _Out:
        """A copy of ``y`` (B, l) as the estimate; ``u`` is ignored."""
        return _Out(np.array(y, dtype=float))


@dataclass(frozen=True)
class BatchLoopResult:
    """Per-loop metrics of :func:`simulate_batch`; arrays have leading axes (M methods, R runs).

    Attributes
    ----------
    methods : tuple of str
    runs : ndarray of int, shape (R,)
        The run indices (as given).
    dt : float
    state_rmse : ndarray (M, R)
    state_components : ndarray (M, R, 4)
    input_rmse : ndarray (M, R)
        NaN for methods without input estimates.
    input_components : ndarray (M, R, 2)
    cross_track_rms : ndarray (M, R)
    failed_step : ndarray of int (M, R)
        Step at which the loop failed (-1: it did not); its metrics are NaN.
    failure : ndarray of str (M, R)
    x_error_norm : ndarray float32 (M, R, T + 1)
        ``|x_k - x_hat_k|`` (heading wrapped); row 0 is the initial estimate; NaN after a failure.
    d_error_norm : ndarray float32 (M, R, T)
        ``|d_i - d_hat_i|``; NaN where not estimated.
    p_trace : ndarray float32 (M, R, T + 1)
        ``tr P_k`` (NaN where not provided).
    examples : dict
        ``{(method, run): ClosedLoopResult}`` for ``keep_runs`` (loops that did not fail).
    """

    methods: tuple[str, ...]
    runs: np.ndarray
    dt: float
    state_rmse: np.ndarray
    state_components: np.ndarray
    input_rmse: np.ndarray
    input_components: np.ndarray
    cross_track_rms: np.ndarray
    failed_step: np.ndarray
    failure: np.ndarray
    x_error_norm: np.ndarray
    d_error_norm: np.ndarray
    p_trace: np.ndarray
    examples: dict


def _trace(a: Any, B: int) -> np.ndarray:
    if a is None or np.size(a) == 0:
        return np.full(B, np.nan)
    a = np.asarray(a, dtype=float)
    return np.broadcast_to(np.trace(a, axis1=-2, axis2=-1), (B,))


def simulate_batch(
    plant: BatchPlant,
    controller: PurePursuitPI,
    estimators: Mapping[str, Any],
    *,
    reference: ReferencePath,
    x0: np.ndarray,
    noises: Sequence[NoiseRealisation],
    dt: float,
    runs: Sequence[int] | np.ndarray | None = None,
    x_hat0: np.ndarray | None = None,
    keep_runs: Sequence[int] = (),
    progress: bool = False,
) -> BatchLoopResult:
    """Run M x R closed loops in lockstep (module docstring).

    Parameters
    ----------
    plant : BatchPlant
    controller : PurePursuitPI
        Its ``dt`` must equal ``dt``.
    estimators : mapping of str to estimator
        Per method an estimator batched over the R runs: ``step(Y (R, 4), U (R, 2),
        on_failure="record")`` returning ``.x`` (R, 4) and optionally ``.d``, ``.P``, ``.Pd``, with
        ``failed_step`` (R,) and ``failure`` (R,) attributes (the package's estimators, or
        :class:`BatchMeasurementOnly`). They must be fresh (at time 0, prior mean ``x_hat0``).
    reference : ReferencePath
    x0 : ndarray, shape (4,)
        Initial true state (estimator coordinates), the same for every loop.
    noises : sequence of NoiseRealisation
        One per run (shared by that run's methods), all of the same number of steps ``T``.
    dt : float
    runs : sequence of int, optional
        The run indices of ``noises`` (for ``keep_runs`` and the result); default ``0..R-1``.
    x_hat0 : ndarray, shape (4,), optional
        The estimate used at ``k = 0``; default ``x0``.
    keep_runs : sequence of int
        Run indices whose full trajectories are returned in ``examples``.
    progress : bool
        Show a tqdm progress bar over the time steps.

    Returns
    -------
    BatchLoopResult
    """
    methods = tuple(estimators)
    M, R = len(methods), len(noises)
    if M == 0 or R == 0:
        raise ParameterRangeError("need at least one method and one noise realisation")
    if not isinstance(plant, BatchPlant):
        raise TypeError(f"plant must be a BatchPlant, got {type(plant).__name__}")
    if not isinstance(controller, PurePursuitPI):
        raise TypeError(f"controller must be a PurePursuitPI, got {type(controller).__name__}")
    if not math.isclose(controller.dt, dt, rel_tol=1e-12):
        raise ParameterRangeError(f"controller.dt = {controller.dt} differs from dt = {dt}")
    T = noises[0].steps
    if any(nz.steps != T for nz in noises):
        raise ParameterRangeError("every noise realisation must have the same number of steps")
    run_ids = np.arange(R) if runs is None else np.asarray(list(runs), dtype=int)
    if run_ids.shape != (R,):
        raise DimensionError(f"runs must have {R} entries (one per noise realisation), got {run_ids.shape}")
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,):
        raise DimensionError(f"x0 must have shape (4,), got {x0.shape}")
    xh0 = x0 if x_hat0 is None else np.asarray(x_hat0, dtype=float)
    Lp = M * R
    V = np.stack([nz.v + nz.outliers for nz in noises])  # (R, T+1, 4)
    W = np.stack([nz.w for nz in noises])
    D = np.stack([nz.d for nz in noises])  # (R, T, 2)
    tile = lambda a: np.concatenate([a] * M, axis=0)  # noqa: E731 - loop m R + r gets run r

    X = plant.reset(np.tile(x0, (Lp, 1)))
    Xe = plant.to_estimator(X)
    Xh = np.tile(xh0, (Lp, 1))
    U = np.zeros((Lp, 2))
    cs = BatchControllerState.initial(Lp)
    ct_hint = np.full(Lp, -1, dtype=int)
    alive = np.ones(Lp, dtype=bool)
    failed_step = np.full(Lp, -1)
    failure = np.full(Lp, "", dtype=object)
    sse_x = np.zeros((Lp, 4))
    sse_d = np.zeros((Lp, 2))
    n_d = np.zeros(Lp)
    sse_ct = np.zeros(Lp)
    xerr = np.full((Lp, T + 1), np.nan, dtype=np.float32)
    derr = np.full((Lp, T), np.nan, dtype=np.float32)
    ptr = np.full((Lp, T + 1), np.nan, dtype=np.float32)
    keep = [int(np.flatnonzero(run_ids == r)[0]) for r in keep_runs if np.any(run_ids == r)]
    kl = np.array([m * R + j for m in range(M) for j in keep], dtype=int)
    rec = {
        name: np.full((kl.size,) + shp, np.nan)
        for name, shp in (
            ("x_plant", (T + 1, plant.n_state)),
            ("x", (T + 1, 4)),
            ("y", (T + 1, 4)),
            ("u", (T, 2)),
            ("x_hat", (T + 1, 4)),
            ("d_hat", (T, 2)),
            ("p_trace", (T + 1,)),
            ("pd_trace", (T,)),
        )
    }
    Dh = np.full((Lp, 2), np.nan)
    Ptr = np.full(Lp, np.nan)
    Pdtr = np.full(Lp, np.nan)

    def fail(idx: np.ndarray, k: int, reasons: Sequence[str]) -> None:
        for j, why in zip(idx, reasons, strict=True):
            if alive[j]:
                alive[j] = False
                failed_step[j] = k
                failure[j] = why

    steps: Any = range(T + 1)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc=f"{Lp} closed loops", unit="step")
    for k in steps:
        Y = Xe + tile(V[:, k])
        # cross-track error of the true position (every row 0..T, as cross_track_errors)
        pr = project_batch(reference, Xe[:, :2], ct_hint)
        ct_hint = np.where(alive, pr.index, ct_hint)
        sse_ct += np.where(alive, pr.cross_track**2, 0.0)
        if k >= 1:
            for mi, name in enumerate(methods):
                sl = slice(mi * R, (mi + 1) * R)
                est = estimators[name]
                before = np.asarray(est.failed_step) >= 0
                out = est.step(Y[sl], U[sl], on_failure="record")
                Xh[sl] = np.asarray(out.x, dtype=float)
                d = getattr(out, "d", None)
                has_d = d is not None and np.size(d) > 0
                Dh[sl] = d if has_d else np.nan
                Ptr[sl] = _trace(getattr(out, "P", None), R)
                Pdtr[sl] = _trace(getattr(out, "Pd", None), R) if has_d else np.nan
                new = np.flatnonzero((np.asarray(est.failed_step) >= 0) & ~before)
                fail(mi * R + new, k, [f"estimator at time step {k}: {est.failure[j]}" for j in new])
            bad = alive & ~np.all(np.isfinite(Xh), axis=1)
            fail(np.flatnonzero(bad), k, [f"estimate x_hat at time step {k} is not finite"] * int(bad.sum()))
            e = Xe - Xh
            e[:, 2] = wrap_angle(e[:, 2])
            sse_x += np.where(alive[:, None], e * e, 0.0)
            ed = tile(D[:, k - 1]) - Dh
            okd = alive & np.all(np.isfinite(Dh), axis=1)
            sse_d += np.where(okd[:, None], ed * ed, 0.0)
            n_d += okd
            xerr[alive, k] = np.sqrt(np.sum(e[alive] ** 2, axis=1))
            derr[okd, k - 1] = np.sqrt(np.sum(ed[okd] ** 2, axis=1))
            ptr[alive, k] = Ptr[alive]
        else:
            e = Xe - Xh
            e[:, 2] = wrap_angle(e[:, 2])
            xerr[:, 0] = np.sqrt(np.sum(e * e, axis=1))
        if kl.size:
            rec["x_plant"][:, k], rec["x"][:, k], rec["y"][:, k] = X[kl], Xe[kl], Y[kl]
            rec["x_hat"][:, k] = Xh[kl]
            if k >= 1:
                rec["d_hat"][:, k - 1], rec["p_trace"][:, k], rec["pd_trace"][:, k - 1] = Dh[kl], Ptr[kl], Pdtr[kl]
        if k == T:
            break
        a = np.flatnonzero(alive)
        if a.size:
            u_a, cs_a = pure_pursuit_pi_batch(Xh[a], reference, cs.take(a), controller)
            cs = cs.put(a, cs_a)
            U[a] = u_a
            badu = ~np.all(np.isfinite(u_a), axis=1)
            fail(a[badu], k, [f"controller output at time step {k} is not finite"] * int(badu.sum()))
        U[~alive] = 0.0  # the estimators of failed loops are ignored; keep their inputs finite
        a = np.flatnonzero(alive)
        if kl.size:
            rec["u"][:, k] = U[kl]
        if a.size:
            run_of = a % R
            Xn, why = plant.step(X[a], U[a] + D[run_of, k], dt)
            bad = why != ""
            fail(a[bad], k, [f"plant step {k} -> {k + 1}: {w}" for w in why[bad]])
            good = a[~bad]
            X[good] = plant.add_process_noise(Xn[~bad], W[run_of[~bad], k])
            Xe[good] = plant.to_estimator(X[good])

    ok = failed_step < 0
    nan = lambda a: np.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, np.nan)  # noqa: E731
    comp = nan(np.sqrt(sse_x / T))
    state = nan(np.sqrt(np.sum(sse_x, axis=1) / T))
    with np.errstate(invalid="ignore", divide="ignore"):
        din = np.where(n_d > 0, np.sqrt(np.sum(sse_d, axis=1) / np.maximum(n_d, 1)), np.nan)
        dcomp = np.where(n_d[:, None] > 0, np.sqrt(sse_d / np.maximum(n_d, 1)[:, None]), np.nan)
    ctr = nan(np.sqrt(sse_ct / (T + 1)))
    examples = {}
    for i, lp in enumerate(kl):
        if not ok[lp]:
            continue
        m, j = divmod(int(lp), R)
        res = {name: a[i] for name, a in rec.items()}
        examples[(methods[m], int(run_ids[j]))] = ClosedLoopResult(dt=dt, d=D[j], **res)
    shape = lambda a: a.reshape((M, R) + a.shape[1:])  # noqa: E731
    return BatchLoopResult(
        methods,
        run_ids,
        float(dt),
        shape(state),
        shape(comp),
        shape(nan(din)),
        shape(nan(dcomp)),
        shape(ctr),
        shape(failed_step),
        shape(failure.astype(str)),
        shape(xerr),
        shape(derr),
        shape(ptr),
        examples,
    )
