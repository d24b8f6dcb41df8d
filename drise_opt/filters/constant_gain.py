"""Constant-gain estimators: a filter's stationary gains computed once, then Kalman cost per step.

``SteadyState(estimator)`` solves :func:`~drise_opt.filters.steady_state.steady_state` for the
wrapped estimator (per trial when its parameters are per trial) and then runs

    r   = y - C x^-                                   (x^- = A x + B u, Algorithm 1 Step 1)
    r'  = Lc psi(Lc^{-1} r)  if clip_input, else r      (the extension's Step-2 clipping)
    d   = M r',   s = Pi r'                             (lines 4-6 and 13 with stationary M)
    x   = x^- + K0 r' + Lw psi(W s)                     (line 14 with stationary L S^{-1/2})

with every matrix fixed at the stationary covariance: for the linear filters (KF, ISE, the
Wasserstein and KL filters, DRE/DRISE with ``K = inf``) ``K0`` is the whole gain and the last term
is absent; for clipped DRE ``K0 = 0``, for clipped DRISE ``K0 = G M``. ``P``, ``P^d`` and the
innovation diagnostics are the stationary ones.

Stability (``stability=``): the stationary error dynamics must be Schur -- ``(I - K C) A`` for a
linear filter, and for a clipped one also the dynamics the saturated correction leaves must have
spectral radius at most 1 (``papers/derivations/clipped_drise_stability.md``). ``"raise"`` (the
default) refuses an unstable one with :class:`~drise_opt.filters.steady_state.UnstableSteadyStateError`,
``"warn"`` issues a :class:`SteadyStateStabilityWarning` and builds it anyway, ``"ignore"`` does
neither (the radii are in :attr:`SteadyState.solutions`).

Missing rows: a step with missing rows (NaN in ``y``) is the wrapped filter's own update from the
propagated covariance (its gains for the observed rows); the next complete step returns to the
stationary gains and covariance. ``run`` on records without missing rows uses a dedicated loop over
steps (vectorised over the trials); otherwise, and with ``backend="numpy"``, the shared engine.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..ambiguity.contamination import huber_psi
from ..errors import NumericalError, ParameterRangeError
from ..linalg import RANK_RTOL, mT, mv, psd_factor, symmetrize
from .common import StepMatrices, at_step, vec
from .engine import FilterKernel
from .estimators import Estimator
from .ise import input_estimate
from .result import RESULT_FIELDS, EstimationResult, StepOutput
from .robust import huber_clip
from .steady_state import SS_MAX_ITER, SteadyStateSolution, UnstableSteadyStateError, steady_state

__all__ = ["SteadyState", "ConstantGains", "SteadyStateStabilityWarning", "STABILITY_POLICIES"]

#: Values of ``SteadyState(..., stability=)``.
STABILITY_POLICIES = ("raise", "warn", "ignore")
#: ``run`` backends of :class:`SteadyState`: the dedicated constant-gain loop where it applies, or the shared engine.
SS_BACKENDS = ("auto", "numpy")


class SteadyStateStabilityWarning(RuntimeWarning):
    """A constant-gain filter was built although its stationary error dynamics are not stable."""


@dataclass(frozen=True)
class ConstantGains:
    """The fixed matrices of a constant-gain filter (module docstring), each with a leading axis
    of length 1 (shared) or B (per trial)."""

    K0: np.ndarray  #: (Bp, n, l) linear part of the correction
    M: np.ndarray  #: (Bp, p, l) input gain
    Pi: np.ndarray  #: (Bp, l, l) innovation map ``s = Pi r'``
    Wnu: np.ndarray  #: (Bp, l, l) normalised innovation ``= Wnu r'`` (NaN rows: padding)
    W: np.ndarray | None  #: (Bp, l, l) whitener fed to psi (clipped filters)
    Lw: np.ndarray | None  #: (Bp, n, l) correction of the clipped part
    Lc: np.ndarray | None  #: (Bp, l, l) Cholesky factor of ``C P^- C^T + R`` (clip_input)
    Lci: np.ndarray | None  #: (Bp, l, l) its inverse
    P: np.ndarray  #: (Bp, n, n) stationary covariance
    Pd: np.ndarray  #: (Bp, p, p)
    S_rank: np.ndarray  #: (Bp,)
    S_min_eig: np.ndarray  #: (Bp,)

    def take(self, idx: np.ndarray | None) -> ConstantGains:
        """The gains of the trials ``idx`` (unchanged when shared)."""
        if idx is None or self.P.shape[0] == 1:
            return self
        parts: dict[str, Any] = {}
        for f in self.__dataclass_fields__:
            a = getattr(self, f)
            parts[f] = None if a is None else a[idx]
        return ConstantGains(**parts)

    @property
    def clipped(self) -> bool:
        return self.W is not None

    def step(self, x_pred: np.ndarray, y: np.ndarray, C: np.ndarray, K: Any) -> StepOutput:
        """One constant-gain update of a batch (every row observed)."""
        r = y - mv(C, x_pred)
        n_pre: Any = 0
        if self.Lc is not None:
            assert self.Lci is not None  # set with Lc
            z, n_pre = huber_clip(_apply(self.Lci, r), K)
            r = _apply(self.Lc, z)
        s = _apply(self.Pi, r)
        x = x_pred + _apply(self.K0, r)
        n_clipped: Any = 0
        if self.W is not None:
            assert self.Lw is not None  # set with W
            z, n_clipped = huber_clip(_apply(self.W, s), K)
            x = x + _apply(self.Lw, z)
        B = x.shape[0]
        return StepOutput(
            x=x,
            P=self.P,
            d=_apply(self.M, r),
            Pd=self.Pd,
            innovation=s,
            normalized_innovation=_apply(self.Wnu, r),
            n_clipped=np.broadcast_to(np.asarray(n_clipped + n_pre), (B,)),
            S_rank=self.S_rank,
            S_min_eig=self.S_min_eig,
        )


def _apply(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M v`` for a batch ``v`` (B, k) and ``M`` (1 | B, a, k)."""
    return v @ M[0].T if M.shape[0] == 1 else mv(M, v)


# ------------------------------------------------------------------------------------------------
def _robust_parts(
    params: dict[str, Any], H: Any, P_pred: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """``K0, Pi, W, Lw, Lc`` of clipped DRE/DRISE at the stationary ``P^-`` (the formulas of
    :func:`~drise_opt.filters.drise_update` / :func:`~drise_opt.filters.dre_update`, Algorithm 1
    lines 4-15, evaluated once)."""
    C, R, G = H.C, H.R, H.G
    n, l = C.shape[1], C.shape[0]
    tx0, tv0 = float(params.get("theta2x", 1.0)), float(params.get("theta2v", 1.0))
    whitening, rank_rtol = params.get("whitening", "symmetric"), float(params.get("rank_rtol", RANK_RTOL))
    Lc = None
    if G is None or "form" not in params:  # DRE (lines 11-15 without G)
        Sx, Sv = tx0 * P_pred, tv0 * R
        L = Sx @ C.T
        S = C @ L + Sv
        K0, Pi = np.zeros((n, l)), np.eye(l)
        scale = float(np.trace(C @ Sx @ C.T) + np.trace(Sv))
    else:
        if params.get("form", "paper") == "consistent":
            P_nom, R_nom, tx, tv = tx0 * P_pred, tv0 * R, 1.0, 1.0
        else:
            P_nom, R_nom, tx, tv = P_pred, R, tx0, tv0
        if params.get("clip_input", False):
            Lc = np.linalg.cholesky(C @ P_nom @ C.T + R_nom)
        ie = input_estimate(np.zeros(n), P_nom, np.zeros(l), C, R_nom, G)  # lines 4-10
        Sx, Sv = tx * ie.P_star, tv * R_nom  # line 11
        L = Sx @ C.T - G @ (ie.M @ Sv)
        FM = C @ G @ ie.M
        Pi = np.eye(l) - FM
        CPC = C @ P_nom @ C.T
        S = tx * (Pi @ CPC @ Pi.T) + tv * (Pi @ R_nom @ Pi.T) + (tx - tv) * (FM @ R_nom @ FM.T)  # line 12
        K0 = G @ ie.M
        scale = float(np.trace(tx * CPC) + np.trace(tv * R_nom))
    fac = psd_factor(S, rank_rtol=rank_rtol, scale=scale)
    if whitening == "symmetric":
        W = fac.pinv_sqrt()
        Lw = L @ W
    elif whitening == "range":
        W = fac.whitener()
        Lw = L @ W.T
    else:  # cholesky
        if fac.rank < l:
            raise NumericalError(
                f'whitening="cholesky" needs a positive definite stationary S, but it has rank '
                f'{fac.rank} < {l}; use whitening="symmetric" or "range"'
            )
        Lcw = np.linalg.cholesky(symmetrize(fac.pinv()))
        W, Lw = Lcw.T, L @ Lcw
    return K0, Pi, W, Lw, Lc


def _gains_of(est: Any, sol: SteadyStateSolution, params: dict[str, Any]) -> dict[str, Any]:
    """The constant gains of one trial, checked against the linear gain read off the kernel."""
    H = est.system.matrices_at(1)
    n, l, p = H.C.shape[1], H.C.shape[0], est.p
    lin = dict(params)
    if "K" in lin:
        lin["K"] = np.inf
    if sol.noise is not None:
        lin["fixed"] = sol.noise
    from .steady_state import _probe

    out = _probe(est._kernel, lin, H, sol.P_pred, n, l)
    Sig = np.asarray(out.innovation).T
    Wnu = np.asarray(out.normalized_innovation).T
    g: dict[str, Any] = dict(
        K0=sol.gain,
        M=sol.input_gain,
        Pi=Sig,
        Wnu=Wnu,
        W=None,
        Lw=None,
        Lc=None,
        Lci=None,
        P=sol.P,
        Pd=sol.Pd if p else np.zeros((0, 0)),
        S_rank=np.asarray(np.asarray(out.S_rank).reshape(-1)[0]),
        S_min_eig=np.asarray(np.asarray(out.S_min_eig, dtype=float).reshape(-1)[0]),
    )
    if np.isfinite(params.get("K", np.inf)):
        K0, Pi, W, Lw, Lc = _robust_parts(params, H, sol.P_pred)
        total = K0 + Lw @ W @ Pi
        err = float(np.abs(total - sol.gain).max()) / max(float(np.abs(sol.gain).max()), 1e-300)
        if not err < 1e-7:  # pragma: no cover - guards the formulas against the kernels
            raise NumericalError(f"the constant clipped gains disagree with the filter's own update ({err:.3g})")
        g.update(K0=K0, Pi=Pi, W=W, Lw=Lw)
        if Lc is not None:
            g.update(Lc=Lc, Lci=np.linalg.inv(Lc))
    return g


def _stack(gs: list[dict[str, Any]]) -> ConstantGains:
    parts: dict[str, Any] = {k: (None if gs[0][k] is None else np.stack([np.asarray(g[k]) for g in gs])) for k in gs[0]}
    return ConstantGains(**parts)


class _Kernel:
    """The constant-gain update for the shared engine (missing rows: the wrapped filter's update)."""

    def __init__(self, gains: ConstantGains, base: FilterKernel, l: int) -> None:
        self.gains, self.base, self.l = gains, base, l

    def update(
        self,
        x_pred: np.ndarray,
        P_pred: np.ndarray,
        y: np.ndarray,
        m: StepMatrices,
        *,
        _trial: Any = None,
        **base_params: Any,
    ) -> StepOutput:
        if y.shape[-1] < self.l:
            return self.base.update(x_pred, P_pred, y, m, **base_params)
        return self.gains.take(_trial).step(x_pred, y, m.C[0], base_params.get("K", np.inf))

    def no_update(
        self, x_pred: np.ndarray, P_pred: np.ndarray, *, _trial: Any = None, **base_params: Any
    ) -> tuple[np.ndarray, np.ndarray]:
        return self.base.no_update(x_pred, P_pred, **base_params)


class SteadyState(Estimator):
    """A constant-gain version of ``estimator`` (module docstring), batched like every estimator.

    Parameters
    ----------
    estimator : Estimator
        KF, ISE, DRE, DRISE (both forms, any whitening, ``clip_input``), the Wasserstein and KL
        filters or their DRISE variants, on a time-invariant :class:`~drise_opt.LTVSystem`.
        Per-trial parameters give per-trial gains (one stationary solve per trial).
    stability : {"raise", "warn", "ignore"}
        What to do when the stationary error dynamics are not stable (module docstring).
    solver, tol, max_iter
        Passed to :func:`~drise_opt.filters.steady_state.steady_state`.

    Attributes
    ----------
    solutions : tuple of SteadyStateSolution
        One per distinct trial (one when the parameters are shared).

    Examples
    --------
    >>> import numpy as np
    >>> from drise_opt import LTVSystem, KalmanFilter
    >>> sys = LTVSystem(A=np.eye(1), C=np.eye(1), Q=np.eye(1), R=np.eye(1))
    >>> ss = SteadyState(KalmanFilter(sys, np.zeros(1), np.eye(1)))
    >>> round(float(ss.solutions[0].gain[0, 0]), 6)          # (sqrt(5) - 1) / 2, the golden ratio
    0.618034
    """

    def __init__(
        self,
        estimator: Estimator,
        *,
        stability: str = "raise",
        solver: str = "auto",
        tol: float | None = None,
        max_iter: int = SS_MAX_ITER,
    ) -> None:
        if not isinstance(estimator, Estimator) or not hasattr(estimator, "system"):
            raise TypeError(
                f"estimator must be a drise_opt estimator on an LTVSystem (the extended filters "
                f"re-linearise along the trajectory and have no steady state), got "
                f"{type(estimator).__name__}"
            )
        if stability not in STABILITY_POLICIES:
            raise ParameterRangeError(f"stability must be one of {STABILITY_POLICIES}, got {stability!r}")
        super().__init__(estimator.system, estimator.x0, estimator.P0)
        self.estimator, self.stability = estimator, stability
        self.method = f"SS-{estimator.method}"
        base = estimator._params
        B = estimator.batch_size
        per_trial = any(isinstance(v, np.ndarray) and v.ndim == 1 for v in base.values())
        trials = range(B) if (per_trial and B) else range(1)
        sols, gains = [], []
        for b in trials:
            prm = {k: (v[b] if isinstance(v, np.ndarray) and v.ndim == 1 else v) for k, v in base.items()}
            one = copy.copy(estimator)
            one._params = prm
            sol = steady_state(one, solver=solver, tol=tol, max_iter=max_iter)
            self._check_stability(sol, b if per_trial else None)
            sols.append(sol)
            gains.append(_gains_of(one, sol, prm))
        self.solutions: tuple[SteadyStateSolution, ...] = tuple(sols)
        self.gains = _stack(gains)
        self._base_kernel = estimator._kernel
        k = _Kernel(self.gains, estimator._kernel, estimator.system.l)
        self._kernel = FilterKernel(k.update, k.no_update, uses_input=estimator._kernel.uses_input)
        self._params = dict(base)
        if per_trial and B:
            self._params["_trial"] = np.arange(B)
        self._finish_init()

    def _check_stability(self, sol: SteadyStateSolution, trial: int | None) -> None:
        what = ""
        if not sol.is_schur:
            what = (
                f"the stationary error dynamics (I - K C) A have spectral radius {sol.spectral_radius:.6g} (not Schur)"
            )
        elif not sol.saturation_is_stable:
            what = (
                f"the dynamics the saturated (clipped) correction leaves have spectral radius "
                f"{sol.saturated_radius:.6g} > 1: one outlier that saturates psi is never recovered from "
                f"(papers/derivations/clipped_drise_stability.md)"
            )
        if not what:
            return
        at = "" if trial is None else f" (trial {trial})"
        msg = f"constant-gain {sol.method}{at}: {what}"
        if self.stability == "raise":
            raise UnstableSteadyStateError(f"{msg}; pass stability='warn' or 'ignore' to build it anyway")
        if self.stability == "warn":
            warnings.warn(msg, SteadyStateStabilityWarning, stacklevel=3)

    @property
    def p(self) -> int:
        return self.estimator.p

    # -- running -----------------------------------------------------------------------------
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
        """Filter whole records with the constant gains (as :meth:`Estimator.run`).

        Parameters
        ----------
        Y, U, keep, on_failure, progress
            As for :meth:`~drise_opt.filters.Estimator.run`.
        backend : {"auto", "numpy"}
            ``"auto"``: the dedicated constant-gain loop when no row is missing, else the shared
            engine; ``"numpy"``: always the shared engine (the reference for the loop).
        """
        if backend not in SS_BACKENDS:
            raise ParameterRangeError(
                f"backend must be one of {SS_BACKENDS} for a constant-gain filter, got {backend!r}"
            )
        r = self._run_inputs(Y, U, keep, on_failure)
        if backend == "auto" and not np.isnan(r.Y).any():
            return self._run_constant(r.Y, r.U, np.array(r.x0), r.keep, r.on_failure == "record", r.batched)
        return self._run_engine(r, progress)

    def _run_constant(
        self, Y: np.ndarray, U: np.ndarray | None, x0: np.ndarray, keep: Sequence[str], record: bool, batched: bool
    ) -> EstimationResult:
        H = self.system.matrices_at(1)
        A, Bm, C = H.A, H.B, H.C
        B, N, _ = Y.shape
        n = A.shape[0]
        g = self.gains
        if g.P.shape[0] > 1 and g.P.shape[0] != B:  # pragma: no cover - batch sizes were validated
            raise ParameterRangeError("per-trial gains and the batch size differ")
        Kth = self._params.get("K", np.inf)
        X = np.empty((B, N, n))
        x = x0
        with np.errstate(over="ignore", invalid="ignore"):
            if not g.clipped and g.Lc is None:
                # x_{i+1} = (I - K C) A x_i + (I - K C) B u_i + K y_{i+1}
                I_KC = np.eye(n) - g.K0 @ C
                Phi = I_KC @ A
                KY = _apply_seq(g.K0, Y)
                if U is not None:
                    KY = KY + _apply_seq(I_KC @ Bm, U)
                if Phi.shape[0] == 1 and B == 1:
                    x1, P1, KY1, X1 = x[0].copy(), Phi[0], KY[0], X[0]
                    for i in range(N):
                        x1 = P1.dot(x1) + KY1[i]
                        X1[i] = x1
                elif Phi.shape[0] == 1:
                    PhiT = Phi[0].T
                    for i in range(N):
                        x = x @ PhiT + KY[:, i]
                        X[:, i] = x
                else:
                    for i in range(N):
                        x = mv(Phi, x) + KY[:, i]
                        X[:, i] = x
            elif g.Lc is None and g.P.shape[0] == 1 and np.ndim(Kth) == 0:
                # one set of matrices: with Y' = Y - C B U (the part of y - C x^- known in advance),
                # x_{i+1} = (A - K0 C A) x_i + [B u_i + K0 y'_{i+1}] + Lw psi(W Pi y'_{i+1} - W Pi C A x_i)
                assert g.W is not None and g.Lw is not None  # clipped (the first branch took the rest)
                K0, WPi, Lw = g.K0[0], g.W[0] @ g.Pi[0], g.Lw[0]
                Ye = Y if U is None or Bm is None else Y - U @ (C @ Bm).T
                KY = Ye @ K0.T if U is None or Bm is None else Ye @ K0.T + U @ Bm.T
                WY = Ye @ WPi.T
                T = np.vstack([A - K0 @ C @ A, WPi @ C @ A])
                Kf = float(Kth)
                if B == 1:  # 1-D vectors: the cheapest numpy calls
                    x1, KY1, WY1, X1, LwT = x[0].copy(), KY[0], WY[0], X[0], Lw
                    for i in range(N):
                        v = T.dot(x1)
                        z = WY1[i] - v[n:]
                        np.maximum(z, -Kf, out=z)
                        np.minimum(z, Kf, out=z)
                        x1 = v[:n] + KY1[i] + LwT.dot(z)
                        X1[i] = x1
                else:
                    TT, LwT = T.T, Lw.T
                    for i in range(N):
                        v = x @ TT
                        z = WY[:, i] - v[:, n:]
                        np.maximum(z, -Kf, out=z)
                        np.minimum(z, Kf, out=z)
                        x = v[:, :n] + KY[:, i] + z @ LwT
                        X[:, i] = x
            else:
                AT, CT = A.T, C.T
                BU = None if U is None or Bm is None else U @ Bm.T
                for i in range(N):
                    xp = x @ AT if BU is None else x @ AT + BU[:, i]
                    x = g.step(xp, Y[:, i], C, Kth).x if g.Lc is not None else _clipped(g, xp, Y[:, i] - xp @ CT, Kth)
                    X[:, i] = x
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged trial is reported, not warned about
            return self._assemble(X, x0, Y, U, keep, record, batched, H)

    def _assemble(
        self,
        X: np.ndarray,
        x0: np.ndarray,
        Y: np.ndarray,
        U: np.ndarray | None,
        keep: Sequence[str],
        record: bool,
        batched: bool,
        H: Any,
    ) -> EstimationResult:
        B, N, _ = X.shape
        failed_step = np.full(B, -1)
        failure = np.full(B, "", dtype=object)
        bad = ~np.all(np.isfinite(X), axis=-1)
        if bad.any():
            for b in np.flatnonzero(bad.any(axis=1)):
                i = int(np.argmax(bad[b]))
                err = NumericalError(
                    "the estimate diverged: x_hat is not finite (overflow; is the system detectable, "
                    "and the input observable?)"
                )
                if not record:
                    new = at_step(err, i + 1)
                    if batched:
                        new.args = (new.args[0].replace(f"k = {i + 1}:", f"k = {i + 1} (trial {b}):", 1),)
                    raise new
                failed_step[b], failure[b] = i + 1, f"NumericalError: {err.args[0]}"
                X[b, i:] = np.nan
        Xprev = np.concatenate([x0[:, None, :], X[:, :-1]], axis=1)
        Xp = Xprev @ H.A.T if U is None else Xprev @ H.A.T + U @ H.B.T
        g = self.gains
        Kth = self._params.get("K", np.inf)
        Rr = Y - Xp @ H.C.T
        n_pre = 0
        if g.Lc is not None:
            assert g.Lci is not None  # set with Lc
            z = _apply_seq(g.Lci, Rr)
            Kc = _per_trial(Kth, B)[:, None, None]
            n_pre = np.count_nonzero(np.abs(z) > Kc, axis=-1)
            Rr = _apply_seq(g.Lc, huber_psi(z, Kc))
        fields: dict[str, Any] = {name: None for name in RESULT_FIELDS}
        fields["x"] = X
        S = _apply_seq(g.Pi, Rr)
        if "innovation" in keep:
            fields["innovation"] = S
        if "normalized_innovation" in keep:
            fields["normalized_innovation"] = _apply_seq(g.Wnu, Rr)
        if "d" in keep:
            fields["d"] = _apply_seq(g.M, Rr)
        if "n_clipped" in keep:
            nc = np.zeros((B, N), dtype=int) + n_pre
            if g.W is not None:  # clipped
                Kc = _per_trial(Kth, B)[:, None, None]
                nc = nc + np.count_nonzero(np.abs(_apply_seq(g.W, S)) > Kc, axis=-1)
            fields["n_clipped"] = nc
        for name in ("P", "Pd", "S_rank", "S_min_eig"):
            if name in keep:
                v = getattr(g, name)  # (Bp, ...)
                arr = np.broadcast_to(v[:, None], (v.shape[0], N) + v.shape[1:])
                arr = np.broadcast_to(arr, (B,) + arr.shape[1:])
                if bad.any():
                    arr = np.array(arr, dtype=float if name != "S_rank" else int)
                    for b in np.flatnonzero(failed_step > 0):
                        arr[b, failed_step[b] - 1 :] = 0 if name == "S_rank" else np.nan
                fields[name] = arr
        for name in RESULT_FIELDS:
            a = fields[name]
            if a is None:
                continue
            if name not in keep:
                fields[name] = None
                continue
            if name not in ("P", "Pd", "S_rank", "S_min_eig") and bad.any():
                a = np.array(a, dtype=float if name != "n_clipped" else int)
                for b in np.flatnonzero(failed_step > 0):
                    a[b, failed_step[b] - 1 :] = 0 if name == "n_clipped" else np.nan
                fields[name] = a
            if fields[name].flags.writeable:
                fields[name].setflags(write=False)
        res = EstimationResult(self.method, failed_step=failed_step, failure=failure.astype(str), **fields)
        return res if batched else res.trial(0)


def _clipped(g: ConstantGains, xp: np.ndarray, r: np.ndarray, K: Any) -> np.ndarray:
    """``x^- + K0 r + Lw psi(W Pi r)`` (the clipped constant-gain correction)."""
    assert g.W is not None and g.Lw is not None  # only called for clipped gains
    z = huber_psi(_apply(g.W, _apply(g.Pi, r)), vec(K))
    return xp + _apply(g.K0, r) + _apply(g.Lw, z)


def _apply_seq(M: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``M v`` along a record ``V`` (B, N, k) with ``M`` (1 | B, a, k)."""
    return V @ M[0].T if M.shape[0] == 1 else V @ mT(M)


def _per_trial(K: Any, B: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(K, dtype=float).reshape(-1), (B,)) if np.ndim(K) else np.full(B, float(K))
