"""Thin estimator classes over the pure step kernels.

Each class validates its inputs once (the system, ``x0``, ``P0`` and the options at construction;
``Y`` and ``U`` in :meth:`~Estimator.run`; one ``y`` and ``u`` in :meth:`~Estimator.step`) and then
calls a pure kernel in the loop.

Time convention: the estimator starts at time 0 with ``x_hat_0 = x0`` and ``P_0 = P0``.
``step(y, u)`` takes ``y = y_{k}`` and ``u = u_{k-1}`` and returns ``x_hat_k``, ``P_k`` (and
``d_hat_{k-1}``, ``P^d_{k-1}``). In ``run(Y, U)`` row ``i`` of ``U`` is ``u_i`` and row ``i`` of ``Y``
is ``y_{i+1}``; row ``i`` of the result is ``x_hat_{i+1}, P_{i+1}, d_hat_i, P^d_i``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .._validate import open_unit
from ..ambiguity import Contamination, MomentSet
from ..ambiguity._params import batch_size_of
from ..ambiguity.protocol import AmbiguitySet

if TYPE_CHECKING:
    from typing_extensions import TypeIs

    from ..ambiguity.kl import KLSet
    from ..ambiguity.wasserstein import WassersteinSet
from ..ambiguity.wasserstein import FW_MAX_ITER, FW_TOL
from ..errors import DimensionError, ParameterRangeError
from ..linalg import RANK_RTOL, as_real_array, check_shape, check_symmetric_psd, symmetrize
from ..systems import LTVSystem
from .common import StepMatrices
from .dre import dre_update
from .drise import FORMS, drise_update
from .engine import (
    ON_FAILURE,
    FilterKernel,
    LinearPredictor,
    Predictor,
    _assemble,
    _nan_output,
    _take,
    _take_params,
    advance,
    run_batch,
)
from .ise import ise_update
from .kf import kf_update
from .result import RESULT_FIELDS, EstimationResult, StepOutput
from .robust import WHITENINGS

__all__ = ["Estimator", "KalmanFilter", "ISE", "DRE", "DRISE", "FilterState"]


class _RunInputs(NamedTuple):
    """The checked arguments of :meth:`Estimator.run` (internal: shared by every ``run``)."""

    Y: np.ndarray  #: (B, N, l) measurements with the trial axis
    U: np.ndarray | None  #: (B, N, m) known inputs, or None
    B: int  #: number of trials
    x0: np.ndarray  #: (B, n) initial estimates (a broadcast view)
    keep: tuple[str, ...]  #: result fields to store
    on_failure: str  #: "raise" or "record"
    batched: bool  #: whether the result carries the trial axis


class FilterState:
    """Read-only views of the current estimate that every estimator class exposes."""

    _x: np.ndarray  # (B, n)
    _P: np.ndarray  # (1 | B, n, n)
    _k: int
    _batched: bool

    @property
    def x(self) -> np.ndarray:
        """Current estimate ``x_hat_k``, shape (n,) (or (B, n) for a batched estimator)."""
        return self._x.copy() if self._batched else self._x[0].copy()

    @property
    def P(self) -> np.ndarray:
        """Current error covariance ``P_k``, shape (n, n) (or (B, n, n) for a batched estimator)."""
        if self._batched:
            return np.broadcast_to(self._P, (self._x.shape[0],) + self._P.shape[1:]).copy()
        return self._P[0].copy()

    @property
    def k(self) -> int:
        """Current time step (0 before the first ``step``)."""
        return self._k


def _batch_arg(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` with shape ``shape`` or ``(B,) + shape``, as a float array with a batch axis."""
    arr = as_real_array(name, value)
    if arr.shape == shape:
        return arr[None]
    if arr.ndim == len(shape) + 1 and arr.shape[1:] == shape and arr.shape[0] >= 1:
        return arr
    raise DimensionError(f"{name} must have shape {shape} or (B,) + {shape} for a batch, got {arr.shape}")


class Estimator(FilterState):
    """Common machinery: validation at the boundary and the shared batched loop.

    A subclass sets ``method`` and, in ``__init__``, ``self._kernel`` (a
    :class:`~drise_opt.filters.engine.FilterKernel`) and ``self._params`` (its options, floats or
    per-trial arrays). ``x0`` of shape (B, n), ``P0`` of shape (B, n, n) or a per-trial parameter
    make the estimator *batched*: it then runs B trials at once.

    Parameters
    ----------
    system : LTVSystem
        The model.
    x0 : ndarray, shape (n,) or (B, n)
        Initial estimate ``x_hat_0``; a leading trial axis batches the estimator.
    P0 : ndarray, shape (n, n) or (B, n, n)
        Initial error covariance ``P_0`` (symmetric PSD).
    """

    method = "estimator"
    _kernel: FilterKernel
    _params: dict[str, Any]

    def __init__(self, system: LTVSystem, x0: np.ndarray, P0: np.ndarray) -> None:
        if not isinstance(system, LTVSystem):
            raise TypeError(f"system must be an LTVSystem, got {type(system).__name__}")
        self.system = system
        self._init_state(system.n, x0, P0)
        self._params = {}

    def _init_state(self, n: int, x0: np.ndarray, P0: np.ndarray) -> None:
        x0 = as_real_array("x0", x0, copy=True)
        P0 = as_real_array("P0", P0, copy=True)
        if x0.ndim <= 1:
            check_shape("x0", x0, (n,))
        xb = _batch_arg("x0", x0, (n,))
        if not np.all(np.isfinite(xb)):
            raise DimensionError("x0 contains NaN or inf")
        if P0.ndim <= 2:
            check_shape("P0", P0, (n, n))
        Pb = _batch_arg("P0", P0, (n, n))
        check_symmetric_psd("P0", Pb if Pb.shape[0] > 1 else Pb[0], index_label="trial")
        self.x0, self.P0 = x0, symmetrize(P0)
        self._x0b, self._P0b = xb, symmetrize(Pb)
        self._state_batched = x0.ndim == 2 or P0.ndim == 3

    @property
    def batch_size(self) -> int | None:
        """Number of trials of a batched estimator (from ``x0``, ``P0`` or per-trial parameters), else ``None``."""
        sizes = {
            a.shape[0] for a, batched in ((self._x0b, self.x0.ndim == 2), (self._P0b, self.P0.ndim == 3)) if batched
        }
        pb = batch_size_of(*self._params.values()) if self._params else None
        if pb is not None:
            sizes.add(pb)
        if len(sizes) > 1:
            raise DimensionError(f"x0, P0 and the per-trial parameters have different batch sizes {sorted(sizes)}")
        return sizes.pop() if sizes else None

    def _finish_init(self) -> None:
        """Check the batch sizes agree and set the state to ``(x0, P0)`` (subclasses call it last)."""
        self.batch_size  # noqa: B018 - validates
        self.reset()

    def reset(self) -> None:
        """Return to ``(x0, P0)`` at time 0."""
        B = self.batch_size
        self._batched = B is not None
        self._x = np.broadcast_to(self._x0b, (B or 1, self._x0b.shape[1])).copy()
        self._P = self._P0b.copy()
        self._k = 0
        self._failed_step = np.full(self._x.shape[0], -1)
        self._failure = np.full(self._x.shape[0], "", dtype=object)

    # -- dimensions and model ----------------------------------------------------------------
    @property
    def p(self) -> int:
        """Dimension of the estimated unknown input (0 for KF and DRE)."""
        return 0

    @property
    def _dims(self) -> tuple[int, int, int]:
        return self.system.n, self.system.l, self.system.m

    @property
    def _has_known_input(self) -> bool:
        return self.system.has_known_input

    def _predictor(self, N: int, k0: int = 0) -> Predictor:
        return LinearPredictor(self.system.horizon(k0, N), self.system.is_time_invariant)

    # -- validation --------------------------------------------------------------------------
    def _check_y(self, Y: Any, name: str, shape: tuple[int, ...]) -> np.ndarray:
        Y = as_real_array(name, Y, missing=True)
        check_shape(name, Y, shape)
        if np.isinf(Y).any():
            raise DimensionError(f"{name} contains inf (NaN marks a missing measurement; inf is not allowed)")
        return Y

    def _check_u(self, U: Any, name: str, shape: tuple[int, ...]) -> np.ndarray | None:
        _, _, m = self._dims
        if U is None:
            if self._has_known_input and m:
                raise DimensionError(
                    f"{name} is required: the system has a known-input matrix B with m = {m} (expected shape {shape})"
                )
            return None
        if not self._has_known_input:
            raise DimensionError(f"{name} was given but the system has no known-input matrix B")
        U = as_real_array(name, U)
        check_shape(name, U, shape)
        if not np.all(np.isfinite(U)):
            raise DimensionError(f"{name} contains NaN or inf")
        return U

    def _records(self, Y: Any, U: Any) -> tuple[np.ndarray, np.ndarray | None, int]:
        """``Y`` (B, N, l) and ``U`` (B, N, m) with the batch axis, and the batch size B."""
        _, l, m = self._dims
        Y = as_real_array("Y", Y, missing=True)
        B_est = self.batch_size
        if Y.ndim == 2:
            N = Y.shape[0]
            Y = self._check_y(Y, "Y", (N, l))[None]
        elif Y.ndim == 3:
            N = Y.shape[1]
            Y = self._check_y(Y, "Y", (Y.shape[0], N, l))
            if B_est is not None and Y.shape[0] != B_est:
                raise DimensionError(
                    f"Y holds {Y.shape[0]} trials but the estimator is batched over {B_est} "
                    f"(x0, P0 or per-trial parameters)"
                )
        else:
            raise DimensionError(f"Y must have shape (N, {l}) or (B, N, {l}) for a batch, got {Y.shape}")
        B = max(Y.shape[0], B_est or 1)
        if U is not None:
            U = as_real_array("U", U)
            if U.ndim == 3:
                if U.shape[0] not in (1, B):
                    raise DimensionError(f"U holds {U.shape[0]} trials, expected {B}")
                U = self._check_u(U, "U", (U.shape[0], N, m))
            else:
                U = self._check_u(U, "U", (N, m))
                U = None if U is None else U[None]
        else:
            self._check_u(None, "U", (N, m))
        Y = np.broadcast_to(Y, (B, N, l))
        U = None if U is None else np.broadcast_to(U, (B, N, m))
        return Y, U, B

    # -- running -----------------------------------------------------------------------------
    def step(self, y: np.ndarray, u: np.ndarray | None = None, *, on_failure: str = "raise") -> StepOutput:
        """Advance one step with ``y = y_{k+1}`` and ``u = u_k``; returns the new estimate.

        Parameters
        ----------
        y : ndarray, shape (l,) (or (B, l) for a batched estimator)
            Measurement; NaN entries are missing rows.
        u : ndarray, shape (m,) (or (B, m)), optional
            Known input (required exactly when the system has ``B``).
        on_failure : {"raise", "record"}
            ``"raise"`` (default): a numerical failure raises. ``"record"``: a trial that fails is
            marked in :attr:`failed_step` / :attr:`failure`, its outputs are NaN, and from then on it
            is skipped (its estimate stays NaN) while the other trials go on -- for closed loops,
            which need the estimate at every step.

        Raises
        ------
        NumericalError
            With ``on_failure="raise"``: with the time step (and the trial of a batch) in the message.
        """
        if on_failure not in ON_FAILURE:
            raise ParameterRangeError(f"on_failure must be one of {ON_FAILURE}, got {on_failure!r}")
        _, l, m = self._dims
        B = self._x.shape[0]
        y = self._check_y(y, "y", (B, l) if self._batched else (l,))
        u = self._check_u(u, "u", (B, m) if self._batched else (m,))
        yb = y if self._batched else y[None]
        ub = None if u is None else (u if self._batched else u[None])
        pred = self._predictor(1, self._k)
        record = on_failure == "record"
        alive = np.flatnonzero(self._failed_step < 0)
        if alive.size == B:
            out, aux, fails = advance(
                self._kernel,
                pred,
                self._x,
                self._P,
                self._aux,
                0,
                yb,
                ub,
                self._params,
                l=l,
                p=self.p,
                missing=bool(np.isnan(yb).any()),
                record=record,
                trial_ids=np.arange(B) if self._batched else None,
            )
        else:  # only with "record": the failed trials are skipped
            out, aux, fails = self._step_alive(pred, alive, yb, ub, l)
        for j, reason in fails.items():
            self._failed_step[alive[j]] = self._k + 1
            self._failure[alive[j]] = reason
        self._x, self._P, self._aux, self._k = out.x, out.P, aux, self._k + 1
        if self._batched:
            return out
        return StepOutput(*(np.asarray(v)[0] for v in out))

    def _step_alive(
        self, pred: Predictor, alive: np.ndarray, yb: np.ndarray, ub: np.ndarray | None, l: int
    ) -> tuple[StepOutput, Any, dict[int, str]]:
        """One step of the trials ``alive`` only; the others get NaN outputs (``on_failure="record"``)."""
        B = self._x.shape[0]

        def take(a: Any) -> Any:
            return _take(a, alive)

        dead = np.setdiff1d(np.arange(B), alive)
        if alive.size:
            sub, aux_sub, fails = advance(
                self._kernel,
                pred,
                self._x[alive],
                take(self._P),
                take(self._aux),
                0,
                yb[alive],
                None if ub is None else ub[alive],
                _take_params(self._params, alive),
                l=l,
                p=self.p,
                missing=bool(np.isnan(yb[alive]).any()),
                record=True,
                trial_ids=alive,
            )
            parts = [(alive, sub)]
        else:
            aux_sub, fails, parts = None, {}, []
        parts.append((dead, _nan_output(self._kernel, self._x[dead], dead.size, l, self.p)))
        out = _assemble(parts, B)
        aux = self._aux
        if aux is not None:
            aux = np.array(aux, dtype=float)
            if aux_sub is not None:
                aux[alive] = aux_sub
        return out, aux, fails

    @property
    def failed_step(self) -> np.ndarray:
        """Per trial, the step at which it failed under ``step(..., on_failure="record")`` (-1: has not), shape (B,)
        (``()`` for an unbatched estimator)."""
        return self._failed_step.copy() if self._batched else self._failed_step[0].copy()

    @property
    def failure(self) -> np.ndarray:
        """Per trial, why it failed under ``step(..., on_failure="record")`` (empty string: it has not)."""
        return self._failure.astype(str) if self._batched else np.asarray(str(self._failure[0]))

    _aux: Any = None  # per-trial state of the predictor (the extended filters' input linearisation point)

    def run(
        self,
        Y: np.ndarray,
        U: np.ndarray | None = None,
        *,
        keep: Sequence[str] | None = None,
        on_failure: str | None = None,
        progress: bool = False,
        backend: str = "auto",
    ) -> EstimationResult:
        """Filter whole records from ``(x0, P0)`` at time 0 (the object's state is not changed).

        Parameters
        ----------
        Y : ndarray, shape (N, l) or (B, N, l)
            Row ``i`` is ``y_{i+1}``; NaN entries are missing. A leading axis holds B trials;
            a single record with a batched estimator is used by every trial.
        U : ndarray, shape (N, m) or (B, N, m), optional
            Row ``i`` is ``u_i``.
        keep : sequence of str, optional
            Result fields to store (default: all of
            :data:`~drise_opt.filters.result.RESULT_FIELDS`); e.g. ``("x", "d")`` for large batches.
        on_failure : {"raise", "record"}, optional
            ``"record"`` (default for a batch): a trial that fails numerically is marked in
            ``failed_step`` / ``failure`` and its rows are NaN, the others go on. ``"raise"``
            (default for a single record): raise, naming the time step (and the trial).
        progress : bool
            Show a tqdm progress bar (numpy path).
        backend : {"auto", "numpy", "compiled"}
            ``"numpy"``: the batched numpy kernels. ``"compiled"``: the whole run as one compiled
            CasADi function (:mod:`drise_opt.filters.compiled`; KF, ISE, DRE, DRISE on records
            without missing rows), native C when a compiler is present. ``"auto"`` uses the
            compiled path where it pays: it applies, a C compiler is present, the run has at
            least :data:`AUTO_COMPILED_MIN_STEPS` trial-steps, and the covariance is not shared
            by a batch of :data:`AUTO_SHARED_MIN_BATCH` or more trials (then the numpy path
            computes it once per step for all of them).

        Returns
        -------
        EstimationResult
            Row ``i`` holds ``x_hat_{i+1}, P_{i+1}, d_hat_i, P^d_i``; batched results have a
            leading trial axis.
        """
        r = self._run_inputs(Y, U, keep, on_failure)
        if backend not in BACKENDS:
            raise ParameterRangeError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if self._use_compiled(backend, r.Y, r.B):
            return self._run_compiled(r.Y, r.U, r.x0, r.keep, r.on_failure, r.batched)
        return self._run_engine(r, progress)

    def _run_inputs(self, Y: Any, U: Any, keep: Sequence[str] | None, on_failure: str | None) -> _RunInputs:
        """The checked arguments of a whole-record run (every estimator's ``run`` starts here)."""
        Yb, Ub, B = self._records(Y, U)
        batched = self.batch_size is not None or np.ndim(Y) == 3
        if on_failure is None:
            on_failure = "record" if batched else "raise"
        if on_failure not in ON_FAILURE:
            raise ParameterRangeError(f"on_failure must be one of {ON_FAILURE}, got {on_failure!r}")
        keep_t = RESULT_FIELDS if keep is None else tuple(keep)
        unknown = [f for f in keep_t if f not in RESULT_FIELDS]
        if unknown or isinstance(keep, str):
            raise ParameterRangeError(f"keep must be a sequence of field names from {RESULT_FIELDS}, got {keep!r}")
        x0 = np.broadcast_to(self._x0b, (B, self._x0b.shape[1]))
        return _RunInputs(Yb, Ub, B, x0, keep_t, on_failure, batched)

    def _run_engine(self, r: _RunInputs, progress: bool) -> EstimationResult:
        """A whole-record run on the shared numpy engine (:func:`~drise_opt.filters.engine.run_batch`)."""
        return run_batch(
            self._kernel,
            self._predictor(r.Y.shape[1]),
            r.x0,
            self._P0b,
            r.Y,
            r.U,
            self._params,
            method=self.method,
            p=self.p,
            keep=r.keep,
            on_failure=r.on_failure,
            progress=progress,
            aux0=self._aux0(r.B),
            batched=r.batched,
        )

    # -- the compiled path ---------------------------------------------------------------------
    def compiled_spec(self) -> Any:
        """The :class:`~drise_opt.filters.compiled.CompiledSpec` of this estimator, or ``None`` when
        the compiled path does not cover it."""
        from .compiled import CompiledSpec

        kind = _COMPILED_KINDS.get(id(self._kernel))
        if kind is None:
            return None
        n, l, m = self._dims
        prm = self._params
        return CompiledSpec(
            kind,
            n,
            l,
            m,
            self.p if kind in ("ISE", "DRISE") else 0,
            whitening=prm.get("whitening", "symmetric"),
            form=prm.get("form", "paper"),
            clip_input=bool(prm.get("clip_input", False)),
            rank_rtol=float(prm.get("rank_rtol", RANK_RTOL)),
        )

    def _use_compiled(self, backend: str, Y: np.ndarray, B: int) -> bool:
        if backend == "numpy":
            return False
        spec = self.compiled_spec()
        has_missing = bool(np.isnan(Y).any())
        if backend == "compiled":
            if spec is None:
                raise ParameterRangeError(
                    f"backend='compiled' does not cover {type(self).__name__} (KF, ISE, DRE and DRISE on an "
                    f"LTVSystem only); use backend='numpy' or 'auto'"
                )
            if has_missing:
                raise ParameterRangeError(
                    "backend='compiled' needs records without missing rows (NaN in Y); use backend='numpy' or 'auto'"
                )
            return True
        from .native import native_available

        if spec is None or has_missing or not native_available() or B * Y.shape[1] < AUTO_COMPILED_MIN_STEPS:
            return False
        shared = self._P0b.shape[0] == 1 and not any(np.ndim(v) for v in self._params.values())
        return not (shared and B >= AUTO_SHARED_MIN_BATCH)

    def _theta(self, B: int) -> np.ndarray:
        prm = self._params
        cols = [
            np.broadcast_to(np.asarray(prm.get(k, d), dtype=float), (B,))
            for k, d in (("theta2x", 1.0), ("theta2v", 1.0), ("K", np.inf), ("i_min", 1.0))
        ]
        theta = np.stack(cols, axis=1)
        return theta[:1] if all(np.ndim(prm.get(k, 0.0)) == 0 for k in ("theta2x", "theta2v", "K", "i_min")) else theta

    def _run_compiled(
        self, Y: np.ndarray, U: np.ndarray | None, x0: np.ndarray, keep: Sequence[str], on_failure: str, batched: bool
    ) -> EstimationResult:
        from .compiled import run_compiled
        from .native import native_available

        B, N, _ = Y.shape
        out = run_compiled(
            self.compiled_spec(),
            self.system.horizon(0, N),
            np.ascontiguousarray(x0),
            self._P0b,
            Y,
            U,
            self._theta(B),
            native=native_available(),
            keep=keep,
        )
        bad = out.pop("bad").any(axis=1)
        fields: dict[str, Any] = {name: out.get(name) for name in RESULT_FIELDS}
        failed_step = np.full(B, -1)
        failure = np.full(B, "", dtype=object)
        if bad.any():  # the numpy path redoes these trials and reports them as it always does
            idx = np.flatnonzero(bad)
            sub = self._subset(idx)
            redo = run_batch(
                sub._kernel,
                sub._predictor(N),
                x0[idx],
                _rows(self._P0b, idx),
                Y[idx],
                None if U is None else U[idx],
                sub._params,
                method=self.method,
                p=self.p,
                keep=keep,
                on_failure=on_failure,
                aux0=None,
                batched=True,
                trial_ids=idx,
            )
            for name in RESULT_FIELDS:
                if fields[name] is not None:
                    fields[name][idx] = getattr(redo, name)
            failed_step[idx] = redo.failed_step
            failure[idx] = redo.failure
        for a in fields.values():
            if a is not None:
                a.setflags(write=False)  # read-only: the result takes it without a copy
        res = EstimationResult(self.method, failed_step=failed_step, failure=failure.astype(str), **fields)
        return res if batched else res.trial(0)

    def _subset(self, idx: np.ndarray) -> Estimator:
        """A shallow copy whose per-trial parameters are restricted to the trials ``idx``."""
        import copy

        sub = copy.copy(self)
        sub._params = {k: (v[idx] if np.ndim(v) == 1 else v) for k, v in self._params.items()}
        return sub

    def _aux0(self, B: int) -> Any:
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(system={self.system!r})"


def _predicted(x_pred: np.ndarray, P_pred: np.ndarray, **_: Any) -> tuple[np.ndarray, np.ndarray]:
    """No usable measurement: the prediction itself."""
    return x_pred, P_pred


def _inflated(x_pred: np.ndarray, P_pred: np.ndarray, *, theta2x: Any = 1.0, **_: Any) -> tuple[np.ndarray, np.ndarray]:
    """No usable measurement in DRE/DRISE: ``(x^-, theta2^x P^-)`` (line 11 with nothing to update)."""
    from .common import col

    return x_pred, col(theta2x) * P_pred


def _kf(x_pred: np.ndarray, P_pred: np.ndarray, y: np.ndarray, m: StepMatrices, **_: Any) -> StepOutput:
    return kf_update(x_pred, P_pred, y, m)


KF_KERNEL = FilterKernel(_kf, _predicted)
ISE_KERNEL = FilterKernel(ise_update, _predicted, uses_input=True)
DRE_KERNEL = FilterKernel(dre_update, _inflated)
DRISE_KERNEL = FilterKernel(drise_update, _inflated, uses_input=True)
_COMPILED_KINDS = {id(KF_KERNEL): "KF", id(ISE_KERNEL): "ISE", id(DRE_KERNEL): "DRE", id(DRISE_KERNEL): "DRISE"}

#: Backends of :meth:`Estimator.run`.
BACKENDS = ("auto", "numpy", "compiled")
#: ``backend="auto"`` compiles runs of at least this many trial-steps (a first build takes seconds).
AUTO_COMPILED_MIN_STEPS = 20_000
#: ... unless the covariance is shared by at least this many trials (numpy computes it once).
AUTO_SHARED_MIN_BATCH = 64


def _rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return a if a.shape[0] == 1 else a[idx]


def robust_options(
    state_set: MomentSet, noise_set: MomentSet, contamination: Contamination, whitening: str, rank_rtol: float
) -> dict[str, Any]:
    """Validate the options of DRE/DRISE and return the keyword arguments of their kernels."""
    for name, v, t in (
        ("state_set", state_set, MomentSet),
        ("noise_set", noise_set, MomentSet),
        ("contamination", contamination, Contamination),
    ):
        if not isinstance(v, t):
            raise TypeError(f"{name} must be a {t.__name__}, got {type(v).__name__}")
    if whitening not in WHITENINGS:
        raise ParameterRangeError(f"whitening must be one of {WHITENINGS}, got {whitening!r}")
    check_rank_rtol(rank_rtol)
    opts: dict[str, Any] = dict(
        theta2x=state_set.theta2,
        theta2v=noise_set.theta2,
        K=contamination.K,
        i_min=contamination.i_min,
        whitening=whitening,
        rank_rtol=rank_rtol,
    )
    batch_size_of(
        opts["theta2x"], opts["theta2v"], opts["K"], names=("state_set.theta2", "noise_set.theta2", "contamination")
    )
    return opts


def check_rank_rtol(rank_rtol: Any) -> None:
    """``rank_rtol`` must be a real number in (0, 1)."""
    open_unit("rank_rtol", rank_rtol)


class KalmanFilter(Estimator):
    """Kalman filter on an :class:`~drise_opt.LTVSystem` (an unknown input G is ignored).

    Parameters
    ----------
    system : LTVSystem
        The model (its unknown-input matrix ``G``, if any, is ignored).
    x0 : ndarray, shape (n,) or (B, n)
        Initial estimate ``x_hat_0``; a leading trial axis batches the estimator.
    P0 : ndarray, shape (n, n) or (B, n, n)
        Initial error covariance ``P_0`` (symmetric PSD).

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt import LTVSystem, KalmanFilter
    >>> sys = LTVSystem(A=np.eye(1), C=np.eye(1), Q=np.eye(1), R=np.eye(1))
    >>> kf = KalmanFilter(sys, x0=np.zeros(1), P0=np.eye(1))
    >>> round(float(kf.step(np.array([2.0])).x[0]), 12)  # P^- = 2, gain 2/3
    1.333333333333
    """

    method = "KF"

    def __init__(self, system: LTVSystem, x0: np.ndarray, P0: np.ndarray) -> None:
        super().__init__(system, x0, P0)
        self._kernel = KF_KERNEL
        self._finish_init()


class ISE(Estimator):
    """Input and state estimation (Algorithm 1, Steps 1-3, then the minimum-variance update).

    Requires an unknown-input matrix ``G`` with ``rank(C_k G_{k-1}) = p``; without ``G`` it is the
    Kalman filter.

    Parameters
    ----------
    system : LTVSystem
        The model with ``G``.
    x0 : ndarray, shape (n,) or (B, n)
        Initial estimate ``x_hat_0``; a leading trial axis batches the estimator.
    P0 : ndarray, shape (n, n) or (B, n, n)
        Initial error covariance ``P_0`` (symmetric PSD).
    rank_rtol : float
        Relative tolerance of the rank decision on ``S`` (rank ``l - p``).
    """

    method = "ISE"

    def __init__(self, system: LTVSystem, x0: np.ndarray, P0: np.ndarray, *, rank_rtol: float = RANK_RTOL) -> None:
        super().__init__(system, x0, P0)
        check_rank_rtol(rank_rtol)
        if system.has_unknown_input:
            self._kernel, self._params = ISE_KERNEL, {"rank_rtol": rank_rtol}
        else:
            self._kernel = KF_KERNEL
        self._finish_init()

    @property
    def p(self) -> int:
        return self.system.p


class DRE(Estimator):
    """Wang & Ye's distributionally robust estimator (Kalman prediction + robust update).

    Parameters
    ----------
    system, x0, P0
        As for :class:`KalmanFilter` (an unknown input G is ignored).
    state_set, noise_set : MomentSet
        Ambiguity sets of the prior and of the measurement noise; the closed form uses ``theta2``
        (``Sigma_x = theta2^x P^-``, ``Sigma_v = theta2^v R``). ``theta1`` and ``theta3`` do not
        enter it (Wang, Wu & Lim show they are inactive for the max-min problem; ``drise_opt.sdp``
        checks that claim). Per-trial ``theta2`` arrays batch the estimator.
    contamination : Contamination
        Epsilon-contamination of the normalised innovation (``K``, ``i_min``; per-trial arrays allowed).
    whitening : {"symmetric", "cholesky", "range"}
        How ``S^{-1/2}`` is formed (see :mod:`drise_opt.filters.robust`).
    rank_rtol : float
        Relative tolerance of the rank decisions.
    """

    method = "DRE"

    def __init__(
        self,
        system: LTVSystem,
        x0: np.ndarray,
        P0: np.ndarray,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        contamination: Contamination = Contamination(),
        *,
        whitening: str = "symmetric",
        rank_rtol: float = RANK_RTOL,
    ) -> None:
        super().__init__(system, x0, P0)
        self._params = robust_options(state_set, noise_set, contamination, whitening, rank_rtol)
        self.state_set, self.noise_set, self.contamination = state_set, noise_set, contamination
        self.whitening = whitening
        self._kernel = DRE_KERNEL
        self._finish_init()


def _is_distance_set(s: object) -> TypeIs[WassersteinSet | KLSet]:
    from ..ambiguity.kl import KLSet
    from ..ambiguity.wasserstein import WassersteinSet

    return isinstance(s, (WassersteinSet, KLSet))


class DRISE(Estimator):
    """Distributionally robust input and state estimation (the paper's Algorithm 1).

    Parameters
    ----------
    system, x0, P0
        As for :class:`ISE`; without ``G`` DRISE is :class:`DRE` with the same options.
    state_set, noise_set, contamination, whitening, rank_rtol
        As for :class:`DRE`.
    form : {"paper", "consistent"}
        ``"paper"``: Algorithm 1 exactly (``S_k`` indefinite when ``theta2^x < theta2^v``, which
        raises :class:`~drise_opt.errors.IndefiniteInnovationError`). ``"consistent"``: inflate
        ``P^-`` and ``R`` before input estimation so ``S_k`` is PSD for every theta
        (see :mod:`drise_opt.filters.drise`).
    clip_input : bool
        Extension, not in the paper: also clip the innovation used for unknown-input estimation
        (Step 2), so outliers along ``C G`` do not reach ``d_hat`` (:func:`drise_update`).
    tol, max_iter
        Frank-Wolfe options, used with ``state_set=WassersteinSet(...)`` only.

    Notes
    -----
    ``state_set`` may also be a :class:`~drise_opt.ambiguity.WassersteinSet` (Wasserstein-DRISE)
    or a :class:`~drise_opt.ambiguity.KLSet` (KL-DRISE): Algorithm 1, Steps 1-3 (lines 2-10), then
    that set's robust update of the post-input prior ``(x*, P*)`` with the innovation
    ``s = y - C x*`` (line 13) whose noise is correlated with ``e*`` (``E[e* v^T] = -G M R``); see
    :mod:`drise_opt.filters.drise_sets`. Radius / tolerance 0 is :class:`ISE`; without ``G`` it is
    :class:`~drise_opt.WassersteinKalmanFilter` / :class:`~drise_opt.KLRobustKalmanFilter`. The
    KL variant tilts the *prior* ``P*`` (Levy & Nikoukhah), which is not the one-step posterior
    saddle point of a KL ball on the joint law; both are checked against
    :class:`~drise_opt.SDPRobustFilter` (``joint_set=`` / ``prior_set=``) along a run.
    ``noise_set``, ``contamination``, ``whitening``, ``form`` and ``clip_input`` must keep their
    defaults with these sets (:class:`~drise_opt.errors.ParameterRangeError`).
    """

    state_set: AmbiguitySet  #: a MomentSet, or a WassersteinSet / KLSet (the distance-set variants)

    method = "DRISE"

    def __init__(
        self,
        system: LTVSystem,
        x0: np.ndarray,
        P0: np.ndarray,
        state_set: MomentSet | WassersteinSet | KLSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        contamination: Contamination = Contamination(),
        *,
        whitening: str = "symmetric",
        form: str = "paper",
        rank_rtol: float = RANK_RTOL,
        clip_input: bool = False,
        tol: float = FW_TOL,
        max_iter: int = FW_MAX_ITER,
    ) -> None:
        super().__init__(system, x0, P0)
        if _is_distance_set(state_set):
            self._init_distance_set(
                state_set, noise_set, contamination, whitening, form, rank_rtol, clip_input, tol, max_iter
            )
            return
        opts = robust_options(state_set, noise_set, contamination, whitening, rank_rtol)
        if not isinstance(clip_input, bool):
            raise TypeError(f"clip_input must be a bool, got {type(clip_input).__name__}")
        if form not in FORMS:
            raise ParameterRangeError(f"form must be one of {FORMS}, got {form!r}")
        self.state_set, self.noise_set, self.contamination = state_set, noise_set, contamination
        self.whitening, self.form, self.clip_input = whitening, form, clip_input
        if system.has_unknown_input:
            self._kernel, self._params = DRISE_KERNEL, dict(opts, form=form, clip_input=clip_input)
        else:
            self._kernel, self._params = DRE_KERNEL, opts
        self._finish_init()

    @property
    def p(self) -> int:
        return self.system.p

    def _init_distance_set(
        self,
        state_set: WassersteinSet | KLSet,
        noise_set: MomentSet,
        contamination: Contamination,
        whitening: str,
        form: str,
        rank_rtol: float,
        clip_input: bool,
        tol: float,
        max_iter: int,
    ) -> None:
        """Wasserstein-DRISE / KL-DRISE (:mod:`drise_opt.filters.drise_sets`): Steps 1-3, then the set's update."""
        from ..ambiguity.wasserstein import WassersteinSet
        from .drise_sets import KL_DRISE_KERNEL, WASSERSTEIN_DRISE_KERNEL, check_fw_options
        from .kl import KL_KERNEL
        from .wasserstein import WASSERSTEIN_KERNEL

        what = type(state_set).__name__
        for name, v, default in (
            ("noise_set", noise_set, MomentSet()),
            ("contamination", contamination, Contamination()),
            ("whitening", whitening, "symmetric"),
            ("form", form, "paper"),
            ("clip_input", clip_input, False),
        ):
            if v != default:
                raise ParameterRangeError(
                    f"{name} must keep its default with state_set={what}: the {what} update is the robust "
                    f"update of the joint of (e*, s) and has no separate noise set, clipping or form"
                )
        check_rank_rtol(rank_rtol)
        self.state_set, self.noise_set, self.contamination = state_set, noise_set, contamination
        self.whitening, self.form, self.clip_input = whitening, form, clip_input
        if isinstance(state_set, WassersteinSet):
            check_fw_options(tol, max_iter)
            self.method = "W-DRISE"
            params = dict(radius=state_set.radius, tol=float(tol), max_iter=int(max_iter))
            if self.system.has_unknown_input:
                self._kernel, self._params = WASSERSTEIN_DRISE_KERNEL, dict(params, rank_rtol=rank_rtol)
            else:  # the Wasserstein Kalman filter's kernel (radius as there, Frank-Wolfe)
                self._kernel, self._params = (
                    WASSERSTEIN_KERNEL,
                    dict(params, algorithm="frank-wolfe", sdp=None, sdp_form="sqrt"),
                )
        else:
            self.method = "KL-DRISE"
            params = dict(tolerance=state_set.tolerance)
            if self.system.has_unknown_input:
                self._kernel, self._params = KL_DRISE_KERNEL, dict(params, rank_rtol=rank_rtol)
            else:
                self._kernel, self._params = KL_KERNEL, params
        self._finish_init()
