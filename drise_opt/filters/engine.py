"""The one loop every filter runs: batched over trials, with missing rows and per-trial failures.

A filter is a :class:`FilterKernel` (its measurement update and what it outputs when no
measurement can be used). :func:`run_batch` advances B trials in lockstep through N steps:

1. the *predictor* gives ``x^-`` (B, n), ``P^-`` (1|B, n, n) and the step's
   :class:`~drise_opt.filters.common.StepMatrices` (Algorithm 1, Step 1; the linear prediction or
   the linearisation of a nonlinear model);
2. the trials are grouped by their pattern of observed rows (a NaN in ``y`` is a missing row), and
   each group runs the update on its observed rows only (for unknown-input filters, while
   ``rank(C_rows G) = p`` holds; otherwise the update is skipped);
3. a numerical failure of one trial (an error of the update, or a non-finite estimate) is
   recorded for that trial, whose rows are NaN from that step on, and the others go on; with
   ``on_failure="raise"`` it raises instead, naming the time step (and the trial of a batch).

When the system matrices and the parameters are shared and no trial has a missing row, ``P`` keeps
a leading axis of length 1: the covariance recursion (gains, whiteners) is computed once per step
for the whole batch and only the state update is per trial.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..errors import NumericalError
from ..linalg import input_rank
from .common import StepMatrices, at_step, predict
from .result import RESULT_FIELDS, EstimationResult, StepOutput

__all__ = ["FilterKernel", "Predictor", "LinearPredictor", "run_batch", "advance", "ON_FAILURE"]

ON_FAILURE = ("raise", "record")
_P_LIKE = ("P", "Pd", "S_rank", "S_min_eig")  # fields that may be shared by every trial


@dataclass(frozen=True)
class FilterKernel:
    """What one filter contributes to the shared loop.

    Attributes
    ----------
    update
        ``update(x_pred, P_pred, y, m, **params) -> StepOutput`` on the observed rows.
    no_update
        ``no_update(x_pred, P_pred, **params) -> (x, P)`` when no measurement row can be used
        (all missing, or for unknown-input filters the observed rows break ``rank(C G) = p``).
    uses_input
        True for the unknown-input filters (ISE, DRISE): ``d`` and ``P^d`` have ``p`` columns.
    """

    update: Callable[..., StepOutput]
    no_update: Callable[..., tuple[np.ndarray, np.ndarray]]
    uses_input: bool = False


class Predictor(Protocol):
    """Step 1 of every filter.

    ``predictor(x, P, aux, i, y, u) -> (x^-, P^-, m, y_for_update, invalid)`` where ``i`` is the row
    of the record (step ``k = i + 1``), ``m`` the step's :class:`StepMatrices`, ``y_for_update``
    the measurement the update sees (the effective one of a linearisation) and ``invalid`` maps
    trials (local indices) whose update is impossible to the error that says why. ``aux`` is
    per-trial state of the predictor (``None`` if it has none); ``finish(aux, out) -> (aux, out)``
    advances it after the update.
    """

    def __call__(
        self, x: np.ndarray, P: np.ndarray, aux: Any, i: int, y: np.ndarray, u: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, StepMatrices, np.ndarray, dict[int, Exception]]: ...

    def finish(self, aux: Any, out: StepOutput) -> tuple[Any, StepOutput]: ...


class LinearPredictor:
    """The linear prediction ``x^- = A x + B u``, ``P^- = A P A^T + Q`` of an LTV system's horizon."""

    def __init__(self, H: Any, time_invariant: bool) -> None:
        self.H = H
        self._fixed = self._at(0) if time_invariant and H.A.shape[0] else None

    def _at(self, i: int) -> StepMatrices:
        H = self.H
        sl = slice(i, i + 1)
        return StepMatrices(
            A=H.A[sl],
            Q=H.Q[sl],
            C=H.C[sl],
            R=H.R[sl],
            B=None if H.B is None else H.B[sl],
            G=None if H.G is None else H.G[sl],
        )

    def __call__(
        self, x: np.ndarray, P: np.ndarray, aux: Any, i: int, y: np.ndarray, u: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, StepMatrices, np.ndarray, dict[int, Exception]]:
        m = self._fixed if self._fixed is not None else self._at(i)
        x_pred, P_pred = predict(x, P, m, u)
        return x_pred, P_pred, m, y, {}

    def finish(self, aux: Any, out: StepOutput) -> tuple[Any, StepOutput]:
        return aux, out


# ------------------------------------------------------------------------------------------------
def _take(a: Any, idx: np.ndarray | None) -> Any:
    """Rows ``idx`` of a per-trial array; shared values (leading axis 1, floats, None) unchanged."""
    if idx is None or a is None or np.ndim(a) == 0 or np.shape(a)[0] == 1:
        return a
    return a[idx]


def _take_params(params: dict[str, Any], idx: np.ndarray | None) -> dict[str, Any]:
    return {k: _take(v, idx) for k, v in params.items()}


def _take_matrices(m: StepMatrices, idx: np.ndarray | None) -> StepMatrices:
    return StepMatrices(*(_take(M, idx) for M in m))


def _full(out: StepOutput, Bg: int, l: int, p: int, rows: np.ndarray | None) -> StepOutput:
    """A group's output with every field batched and the measurement fields back at length l."""
    s, nu = out.innovation, out.normalized_innovation
    if rows is not None:
        s_full = np.full((Bg, l), np.nan)
        s_full[:, rows] = s
        nu_full = np.full((Bg, l), np.nan)
        nu_full[:, : nu.shape[-1]] = nu
        s, nu = s_full, nu_full
    d = out.d if out.d is not None else np.zeros((Bg, p))
    Pd = out.Pd if out.Pd is not None else np.zeros((1, p, p))
    n_clipped = np.broadcast_to(np.asarray(out.n_clipped, dtype=int), (Bg,))
    S_rank = np.asarray(out.S_rank, dtype=int).reshape(-1)
    S_min_eig = np.asarray(out.S_min_eig, dtype=float).reshape(-1)
    return StepOutput(
        x=out.x,
        P=out.P,
        d=d,
        Pd=Pd,
        innovation=s,
        normalized_innovation=nu,
        n_clipped=n_clipped,
        S_rank=S_rank,
        S_min_eig=S_min_eig,
    )


def _no_update_output(
    kernel: FilterKernel, xp: np.ndarray, Pp: np.ndarray, params: dict[str, Any], Bg: int, l: int, p: int
) -> StepOutput:
    x, P = kernel.no_update(xp, Pp, **params)
    nan = np.full((Bg, l), np.nan)
    d = np.full((Bg, p), np.nan) if kernel.uses_input else np.zeros((Bg, 0))
    Pd = np.full((1, p, p), np.nan) if kernel.uses_input else np.zeros((1, 0, 0))
    return StepOutput(
        x=x,
        P=P,
        d=d,
        Pd=Pd,
        innovation=nan,
        normalized_innovation=nan.copy(),
        n_clipped=np.zeros(Bg, dtype=int),
        S_rank=np.zeros(1, dtype=int),
        S_min_eig=np.full(1, np.nan),
    )


def _group_update(
    kernel: FilterKernel,
    xp: np.ndarray,
    Pp: np.ndarray,
    y: np.ndarray,
    m: StepMatrices,
    params: dict[str, Any],
    rows: np.ndarray | None,
    l: int,
    p: int,
) -> StepOutput:
    """The update of trials that share their observed ``rows`` (``None``: all rows)."""
    Bg = xp.shape[0]
    if rows is not None:
        if rows.size == 0:
            return _no_update_output(kernel, xp, Pp, params, Bg, l, p)
        m = m.rows(rows)
        y = y[:, rows]
        if kernel.uses_input:
            assert m.G is not None  # uses_input: the system has an unknown input
            ok, _, _ = input_rank(m.C, m.G)
            ok = np.broadcast_to(ok, (m.C.shape[0],))
            if not ok.any():
                return _no_update_output(kernel, xp, Pp, params, Bg, l, p)
            if not ok.all():  # per-trial linearisations: some trials keep the rank, some do not
                good, bad = np.flatnonzero(ok), np.flatnonzero(~ok)
                upd = kernel.update(
                    xp[good], _take(Pp, good), y[good], _take_matrices(m, good), **_take_params(params, good)
                )
                skip = _no_update_output(kernel, xp[bad], _take(Pp, bad), _take_params(params, bad), len(bad), l, p)
                return _assemble([(good, _full(upd, len(good), l, p, rows)), (bad, skip)], Bg)
    out = kernel.update(xp, Pp, y, m, **params)
    return _full(out, Bg, l, p, rows)


def _assemble(parts: Sequence[tuple[np.ndarray, StepOutput]], B: int) -> StepOutput:
    if len(parts) == 1 and len(parts[0][0]) == B:
        return parts[0][1]
    fields: dict[str, np.ndarray] = {}
    for name in StepOutput._fields:
        first = getattr(parts[0][1], name)
        arr = np.empty((B,) + np.shape(first)[1:], dtype=np.asarray(first).dtype)
        for idx, o in parts:
            arr[idx] = getattr(o, name)  # a shared (leading 1) value broadcasts to its trials
        fields[name] = arr
    return StepOutput(**fields)


def _groups(obs: np.ndarray) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Trials grouped by their observed rows: ``[(trial indices, observed rows), ...]``."""
    keys = np.packbits(obs, axis=1, bitorder="little")
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = np.reshape(inv, -1)
    out: list[tuple[np.ndarray, np.ndarray | None]] = []
    for g in range(uniq.shape[0]):
        idx = np.flatnonzero(inv == g)
        rows = np.flatnonzero(obs[idx[0]])
        # every row observed: the same arrays (not row-selected copies) as a record without gaps, so
        # that a trial computes with the same memory layout, hence the same bits, in any batch
        out.append((idx, None if rows.size == obs.shape[1] else rows))
    return out


def _nonfinite(out: StepOutput, B: int) -> np.ndarray:
    bad = ~np.all(np.isfinite(out.x), axis=-1)
    Pbad = ~np.all(np.isfinite(out.P), axis=(-1, -2))
    return bad | np.broadcast_to(Pbad, (B,))


@np.errstate(over="ignore", invalid="ignore", divide="ignore")  # checked below: non-finite is a failure
def advance(
    kernel: FilterKernel,
    predictor: Predictor,
    x: np.ndarray,
    P: np.ndarray,
    aux: Any,
    i: int,
    y: np.ndarray,
    u: np.ndarray | None,
    params: dict[str, Any],
    *,
    l: int,
    p: int,
    missing: bool,
    record: bool,
    trial_ids: np.ndarray | None = None,
) -> tuple[StepOutput, Any, dict[int, str]]:
    """One step of every trial: predictor, grouped updates, failure isolation.

    Returns the batched output, the advanced ``aux`` and ``{local trial index: reason}`` of the
    trials that failed at this step (empty unless ``record``; with ``record=False`` a failure
    raises, its message prefixed by the time step and, in a batch, the trial).
    """
    B = x.shape[0]
    k = i + 1

    def label(j: int) -> str:
        return "" if trial_ids is None else f" (trial {int(trial_ids[j])})"

    xp, Pp, m, y, invalid = predictor(x, P, aux, i, y, u)
    failures: dict[int, str] = {}
    valid = np.arange(B)
    if invalid:
        j0 = min(invalid)
        if not record:
            err = invalid[j0]
            raise type(err)(f"{err}{label(j0)}") from None
        failures.update({j: f"{type(e).__name__}: {e}" for j, e in invalid.items()})
        valid = np.setdiff1d(valid, np.fromiter(invalid, dtype=int))
    groups: list[tuple[np.ndarray, np.ndarray | None]]
    if missing:
        groups = [(valid[g], rows) for g, rows in _groups(~np.isnan(y[valid]))] if valid.size else []
    else:
        groups = [(valid, None)] if valid.size else []

    def update_group(idx: np.ndarray, rows: np.ndarray | None) -> StepOutput:
        whole = len(idx) == B
        sel = None if whole else idx
        args = (
            xp if whole else xp[idx],
            _take(Pp, sel),
            y if whole else y[idx],
            _take_matrices(m, sel),
            _take_params(params, sel),
        )
        try:
            return _checked(lambda: _group_update(kernel, *args, rows, l, p))
        except NumericalError as err:
            if len(idx) > 1:  # isolate the failing trial(s): one at a time
                return _assemble(
                    [(np.array([t]), update_group(np.array([j]), rows)) for t, j in enumerate(idx)], len(idx)
                )
            if not record:
                raise _with_prefix(err, k, label(int(idx[0]))) from err
            failures[int(idx[0])] = f"{type(err).__name__}: {err}"
            return _nan_output(kernel, xp[idx], 1, l, p)

    parts = [(idx, update_group(idx, rows)) for idx, rows in groups]
    if invalid:
        bad_idx = np.fromiter(sorted(invalid), dtype=int)
        parts.append((bad_idx, _nan_output(kernel, xp[bad_idx], len(bad_idx), l, p)))
    out = _assemble(parts, B)
    aux, out = predictor.finish(aux, out)
    bad = _nonfinite(out, B)
    if bad.any():
        for j in np.flatnonzero(bad):
            if int(j) in failures:
                continue
            what = "x_hat" if not np.all(np.isfinite(out.x[j])) else "P"
            err = NumericalError(
                f"the estimate diverged: {what} is not finite (overflow; is the system detectable, "
                f"and the input observable?)"
            )
            if not record:
                raise _with_prefix(err, k, label(int(j)))
            failures[int(j)] = f"NumericalError: {err.args[0]}"
    return out, aux, failures


def _checked(f: Callable[[], StepOutput]) -> StepOutput:
    """Run an update; numpy's LinAlgError is numerical trouble too."""
    try:
        return f()
    except np.linalg.LinAlgError as err:
        raise NumericalError(f"linear algebra failed in the update: {err}") from None


def _with_prefix(err: NumericalError, k: int, trial: str) -> NumericalError:
    new = at_step(err, k)
    if trial:
        new.args = (new.args[0].replace(f"at time step k = {k}:", f"at time step k = {k}{trial}:", 1),)
    return new


def _nan_output(kernel: FilterKernel, xp: np.ndarray, Bg: int, l: int, p: int) -> StepOutput:
    nan = np.full((Bg, l), np.nan)
    n = xp.shape[-1]
    return StepOutput(
        x=np.full((Bg, n), np.nan),
        P=np.full((Bg, n, n), np.nan),
        d=np.full((Bg, p), np.nan),
        Pd=np.full((Bg, p, p), np.nan),
        innovation=nan,
        normalized_innovation=nan.copy(),
        n_clipped=np.zeros(Bg, dtype=int),
        S_rank=np.zeros(Bg, dtype=int),
        S_min_eig=np.full(Bg, np.nan),
    )


# ------------------------------------------------------------------------------------------------
class _Store:
    """Preallocated outputs of a run; shared covariance fields are stored once until they differ."""

    def __init__(self, B: int, N: int, n: int, l: int, p: int, keep: Sequence[str]) -> None:
        self.B, self.N = B, N
        shapes = {
            "x": (n,),
            "P": (n, n),
            "d": (p,),
            "Pd": (p, p),
            "innovation": (l,),
            "normalized_innovation": (l,),
            "n_clipped": (),
            "S_rank": (),
            "S_min_eig": (),
        }
        self.keep = tuple(keep)
        self.arrays: dict[str, np.ndarray] = {}
        self.shared: dict[str, bool] = {}
        for name in self.keep:
            int_field = name in ("n_clipped", "S_rank")
            fill = 0 if int_field else np.nan
            dtype = int if int_field else float
            if name in _P_LIKE:
                self.arrays[name] = np.full((N,) + shapes[name], fill, dtype=dtype)
                self.shared[name] = True
            else:
                self.arrays[name] = np.full((B, N) + shapes[name], fill, dtype=dtype)
                self.shared[name] = False

    def _unshare(self, name: str, upto: int) -> None:
        a = self.arrays[name]
        full = np.full((self.B,) + a.shape, 0 if a.dtype.kind == "i" else np.nan, dtype=a.dtype)
        full[:, :upto] = a[None, :upto]
        self.arrays[name] = full
        self.shared[name] = False

    def put(self, i: int, active: np.ndarray, all_active: bool, out: StepOutput) -> None:
        for name in self.keep:
            v = getattr(out, name)
            a = self.arrays[name]
            if self.shared[name]:
                if all_active and np.shape(v)[0] == 1:
                    a[i] = v[0]
                    continue
                self._unshare(name, i)
                a = self.arrays[name]
            if all_active:
                a[:, i] = v
            else:
                a[active, i] = v

    def unshare_all(self, upto: int) -> None:
        for name in self.keep:
            if self.shared[name]:
                self._unshare(name, upto)

    def result_fields(self) -> dict[str, Any]:
        """The result's array fields (None where not kept), as keyword arguments of EstimationResult."""
        out: dict[str, Any] = {name: None for name in RESULT_FIELDS}
        for name in self.keep:
            a = self.arrays[name]
            a.setflags(write=False)  # read-only: the result takes it without a copy
            if self.shared[name]:
                a = np.broadcast_to(a, (self.B,) + a.shape)
            out[name] = a
        return out


def run_batch(
    kernel: FilterKernel,
    predictor: Predictor,
    x0: np.ndarray,
    P0: np.ndarray,
    Y: np.ndarray,
    U: np.ndarray | None,
    params: dict[str, Any],
    *,
    method: str,
    p: int,
    keep: Sequence[str] = RESULT_FIELDS,
    on_failure: str = "record",
    progress: bool = False,
    aux0: Any = None,
    batched: bool = True,
    trial_ids: np.ndarray | None = None,
) -> EstimationResult:
    """Run ``kernel`` over a batch of records (module docstring).

    Parameters
    ----------
    x0 : ndarray, shape (B, n)
    P0 : ndarray, shape (1 | B, n, n)
    Y : ndarray, shape (B, N, l)
        NaN entries are missing rows.
    U : ndarray, shape (B, N, m), optional
    params : dict
        The kernel's options, each a float or an array of shape (B,).
    keep : sequence of str
        The result fields to store (others are ``None`` in the result).
    on_failure : {"record", "raise"}
    batched : bool
        False returns the single trial without the batch axis.
    trial_ids : ndarray of int, optional
        The trial numbers that messages name (default ``0 .. B-1``).
    """
    B, N, l = Y.shape
    n = x0.shape[-1]
    p = p if kernel.uses_input else 0
    store = _Store(B, N, n, l, p, keep)
    record = on_failure == "record"
    missing_at = np.isnan(Y).any(axis=(0, 2)) if N else np.zeros(0, dtype=bool)
    active = np.arange(B)
    failed_step = np.full(B, -1)
    failure = np.full(B, "", dtype=object)
    x, P, aux = x0, P0, aux0
    prm = params
    steps: Any = range(N)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc=method, unit="step")
    for i in steps:
        if active.size == 0:
            break
        all_active = active.size == B
        y = Y[:, i] if all_active else Y[active, i]
        u = None if U is None else (U[:, i] if all_active else U[active, i])
        out, aux, fails = advance(
            kernel,
            predictor,
            x,
            P,
            aux,
            i,
            y,
            u,
            prm,
            l=l,
            p=p,
            missing=bool(missing_at[i]),
            record=record,
            trial_ids=(active if trial_ids is None else trial_ids[active]) if batched else None,
        )
        if fails:
            store.unshare_all(i)
        store.put(i, active, all_active, out)
        x, P = out.x, out.P
        if fails:
            local = np.array(sorted(fails))
            for j in local:
                failed_step[active[j]] = i + 1
                failure[active[j]] = fails[int(j)]
            keep_mask = np.ones(active.size, dtype=bool)
            keep_mask[local] = False
            for name in store.keep:  # the failed trials' rows of this step are NaN
                a = store.arrays[name]
                a[active[local], i] = 0 if a.dtype.kind == "i" else np.nan
            active = active[keep_mask]
            sel = np.flatnonzero(keep_mask)
            x = x[sel]
            P = P if P.shape[0] == 1 else P[sel]
            aux = _take(aux, sel) if aux is not None else None
            prm = {k: (v[sel] if np.ndim(v) == 1 and np.shape(v)[0] == keep_mask.size else v) for k, v in prm.items()}
    fields = store.result_fields()
    res = EstimationResult(method, failed_step=failed_step, failure=failure.astype(str), **fields)
    return res if batched else res.trial(0)
