"""Persistence-gated input and state estimation (PG-ISE): this project's extension, not the paper's.

Derivation, assumptions, reductions and measurements: ``papers/derivations/input_vs_outlier.md``.

DRISE's Step 2 (Algorithm 1, lines 5-6) uses the raw innovation, so an outlier along ``F = C G``
passes into ``d_hat`` and ``x*``; clipping that innovation too (``clip_input``) also clips a
genuine input and brings DRE's divergence back. A single step cannot tell the two apart, but time
can: an outlier is isolated, an input change persists. PG-ISE therefore clips a whitened innovation
component while it is an isolated exceedance of Huber's threshold, and accepts it unclipped once
the exceedance has persisted for ``window`` steps with one sign and, for an input direction, the
hypothesis "the input changed" explains the run (item 3); the state error that clipping caused
during the delay is then restored (a fixed-lag re-filtering, item 5).

Per step ``k`` (prediction ``x^-``, ``P^-`` from Algorithm 1, Step 1, lines 2-3):

1. ``S_g = theta2^x C P^- C^T + theta2^v R`` (the innovation covariance of line 4 in the
   consistent form), ``S_g^{-1} = L_c L_c^T`` (:func:`~drise_opt.linalg.inverse_cholesky`) and,
   with an unknown input, the complete QR ``L_c^T F = [Q_F, Q_perp] [T_F; 0]``; the gate's coordinates
   are ``c = U^T L_c^T (y - C x^-)`` with ``U = [Q_F, Q_perp]`` (``U = I`` without ``G``): unit
   variance under the model, the first ``p`` along the input directions (``T_F M (y - C x^-)``, line 6).
2. The input coordinates are tested as a change: ``g = (c - b) / sigma`` with the centre
   ``b = T_F d_c``, ``d_c`` a discounted weighted least-squares estimate of the input from the
   accepted input coordinates (weight :data:`CENTRE_WEIGHT`; information ``T_F^T T_F``, so a step in
   which an input direction is unobservable adds nothing; :func:`centre_update`) and ``sigma`` the
   standard deviation of ``c - b`` (:func:`centre_estimate`); the other coordinates are tested as they
   are. A signed run length counts the consecutive steps with ``|g_j| > K`` and one sign.
3. A component whose run reaches ``window`` is *released* (not clipped) -- an input component only
   if it is also *confirmed* (``confirm``): in the branch that accepted its run (prediction
   ``x^- + A delta_j``) its coordinate still exceeds ``K`` with the run's sign and differs from the
   run's first value by at most ``consistency * sqrt(2)`` (an input change moves the input to a new
   level; an outlier burst, absorbed by that branch, does not), or the run has lasted ``hold`` steps.
4. The other exceedances are clipped to ``+-K`` (in ``g``); the update is DRISE's kernel in the
   consistent form with ``K = inf`` (:func:`~drise_opt.filters.drise.drise_update`), or DRE's
   without an unknown input, applied to the gated measurement ``y~ = y - (U^T L_c^T)^{-1} (c - c~)``.
   It is affine in ``y``: ``x = x^- + K_bar (y~ - C x^-)``.
5. ``delta_j`` is the difference between the estimate with component ``j``'s current run accepted
   and the one actually computed: ``delta_j <- A delta_j + K_bar ((U^T L_c^T)^{-1} e_j (c_j - c~_j)
   - C A delta_j)`` while the run is clipped, ``0`` otherwise; on release ``x^- += A delta_j``.

``window=1`` releases every exceedance at once, so nothing is ever clipped and the estimator is
DRISE's consistent form with ``K = inf`` (ISE for ``theta = 1``); ``window=None`` never releases.
A step with a missing row is not gated (the trial's run lengths and pending corrections restart).
The covariance recursion is the kernel's (data-independent; it does not see the gate).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..ambiguity import Contamination, MomentSet
from ..errors import ArgumentTypeError, NumericalError, ParameterRangeError
from ..linalg import RANK_RTOL, inverse_cholesky, mT, mv
from ..systems import LTVSystem
from .common import StepMatrices
from .engine import FilterKernel, Predictor
from .estimators import DRE_KERNEL, DRISE_KERNEL, Estimator, check_rank_rtol
from .extended import ExtendedEstimator, ExtendedPredictor
from .result import StepOutput

#: Weight of the newest accepted input coordinates in the gate's input centre (a discounted average).
CENTRE_WEIGHT = 0.2
__all__ = [
    "PersistenceISE",
    "ExtendedPersistenceISE",
    "GatedPredictor",
    "GateSettings",
    "gate_settings",
    "gate_coordinates",
    "check_window",
    "memory_width",
    "centre_width",
    "centre_estimate",
    "centre_update",
]


@dataclass(frozen=True)
class GateSettings:
    """The persistence gate's options, validated (:func:`gate_settings`; module docstring).

    Attributes
    ----------
    K : float
        Huber threshold (``inf``: the gate never acts).
    window : int or None
        Release after this many consecutive exceedances of one sign (``None``: never).
    refilter : bool
        Restore the state error of the delay on release.
    confirm : bool
        Release an input component only when the change hypothesis is confirmed (item 3).
    consistency : float
        Bound of the confirmation, in standard deviations of a difference of two coordinates.
    hold : float
        A run of this many steps is released without confirmation (``inf``: never).
    theta2x, theta2v : float
        Radii of the gate's ``S_g``.
    rank_rtol : float
        Relative eigenvalue tolerance of the centre's pseudo-inverse.
    """

    K: float
    window: int | None
    refilter: bool
    confirm: bool
    consistency: float
    hold: float
    theta2x: float
    theta2v: float
    rank_rtol: float


def _scalar(name: str, v: Any) -> float:
    if np.ndim(v) != 0:
        raise ParameterRangeError(
            f"{name} must be a scalar for PersistenceISE (per-trial values are not supported), got shape {np.shape(v)}"
        )
    return float(v)


def gate_settings(
    contamination: Contamination,
    window: int | None,
    state_set: MomentSet,
    noise_set: MomentSet,
    huber_covariance: bool,
    refilter: bool,
    confirm: bool,
    consistency: float,
    hold: int | None,
    rank_rtol: float,
    has_input: bool,
) -> tuple[GateSettings, FilterKernel, dict[str, Any]]:
    """Validate PG-ISE's options; return the gate's settings, the kernel it feeds and the kernel's options.

    Parameters
    ----------
    contamination : Contamination
        Its ``K`` is the gate's threshold (a scalar).
    window : int or None
        Positive integer, or ``None`` (never release).
    state_set, noise_set : MomentSet
        ``theta2^x``, ``theta2^v`` (scalars).
    huber_covariance : bool
        Use ``i_min`` in the covariance (Algorithm 1, line 15).
    refilter : bool
        Restore the state error of the delay on release.
    confirm : bool
        Confirm the change hypothesis before releasing an input component.
    consistency : float
        Positive bound of the confirmation.
    hold : int or None
        Release a run of this many steps without confirmation; ``None``: ``window + 2``.
    rank_rtol : float
        The kernel's rank tolerance.
    has_input : bool
        With an unknown input the kernel is DRISE's (consistent form), else DRE's.
    """
    for name, v, t in (
        ("contamination", contamination, Contamination),
        ("state_set", state_set, MomentSet),
        ("noise_set", noise_set, MomentSet),
    ):
        if not isinstance(v, t):
            raise ArgumentTypeError(f"{name} must be a {t.__name__}, got {type(v).__name__}")
    for name, flag in (("huber_covariance", huber_covariance), ("refilter", refilter), ("confirm", confirm)):
        if not isinstance(flag, bool):
            raise ArgumentTypeError(f"{name} must be a bool, got {type(flag).__name__}")
    if (
        isinstance(consistency, bool)
        or not isinstance(consistency, (int, float, np.integer, np.floating))
        or not consistency > 0
    ):
        raise ParameterRangeError(f"consistency must be a positive number (standard deviations), got {consistency!r}")
    check_rank_rtol(rank_rtol)
    w = check_window(window)
    if hold is not None and (isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) or hold < 1):
        raise ParameterRangeError(f"hold must be a positive integer or None (window + 2), got {hold!r}")
    hold_steps = float(hold) if hold is not None else (w + 2.0 if w is not None else np.inf)
    tx = _scalar("state_set.theta2", state_set.theta2)
    tv = _scalar("noise_set.theta2", noise_set.theta2)
    i_min = _scalar("contamination.i_min", contamination.i_min) if huber_covariance else 1.0
    settings = GateSettings(
        K=_scalar("contamination.K", contamination.K),
        window=w,
        refilter=refilter,
        confirm=confirm,
        consistency=float(consistency),
        hold=hold_steps,
        theta2x=tx,
        theta2v=tv,
        rank_rtol=float(rank_rtol),
    )
    base: dict[str, Any] = dict(
        theta2x=tx, theta2v=tv, K=np.inf, i_min=i_min, whitening="symmetric", rank_rtol=rank_rtol
    )
    if has_input:  # Algorithm 1 in the consistent form, unclipped: the gate does the clipping
        return settings, DRISE_KERNEL, dict(base, form="consistent", clip_input=False)
    return settings, DRE_KERNEL, base


def memory_width(n: int, l: int, p: int) -> int:
    """Width of the gate's per-trial memory: run lengths, run starts and accepted-run flags (``l``
    each), pending corrections (``l x n``) and the input centre (:func:`centre_width`).

    Parameters
    ----------
    n, l, p : int
        State, measurement and unknown-input dimensions.
    """
    return l * (3 + n) + centre_width(p)


def centre_width(p: int) -> int:
    """Width of the input centre's memory: ``eta`` (p), ``Lambda`` (p x p), ``Omega`` (p x p).

    Parameters
    ----------
    p : int
        Dimension of the unknown input.
    """
    return p + 2 * p * p if p else 0


def _centre_parts(centre: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    B = centre.shape[0]
    return centre[:, :p], centre[:, p : p + p * p].reshape(B, p, p), centre[:, p + p * p :].reshape(B, p, p)


def centre_estimate(centre: np.ndarray, p: int, rank_rtol: float = RANK_RTOL) -> tuple[np.ndarray, np.ndarray]:
    """The centre ``d_c = Lambda^+ eta`` and its covariance ``V = Lambda^+ Omega Lambda^+`` (derivation, step 3).

    ``Lambda`` is a discounted sum of the information ``T_F^T T_F`` of the accepted input coordinates;
    its pseudo-inverse keeps the eigenvalues above ``rank_rtol`` times the largest (a direction in which
    no step carried information has ``d_c = 0`` and ``V = 0`` there: it is tested as a change from 0).

    Parameters
    ----------
    centre : ndarray, shape (B, centre_width(p))
        The memory (``eta``, ``Lambda``, ``Omega``).
    p : int
        Dimension of the unknown input.
    rank_rtol : float
        Relative eigenvalue tolerance of the pseudo-inverse.

    Returns
    -------
    d_c : ndarray, shape (B, p)
    V : ndarray, shape (B, p, p)
    """
    eta, Lam, Om = _centre_parts(centre, p)
    w, U = np.linalg.eigh(0.5 * (Lam + mT(Lam)))
    top = np.max(w, axis=-1, keepdims=True)
    keep = (w > rank_rtol * top) & (w > 0)
    inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    Lp = (U * inv[..., None, :]) @ mT(U)
    return mv(Lp, eta), Lp @ Om @ Lp


def centre_update(
    centre: np.ndarray, p: int, T_F: np.ndarray, c_acc: np.ndarray, lam: float, recentre: np.ndarray, use: np.ndarray
) -> np.ndarray:
    """Advance the input centre by one accepted step (derivation, step 9).

    ``eta <- (1 - lam) eta + lam T_F^T c~``, ``Lambda <- (1 - lam) Lambda + lam T_F^T T_F``,
    ``Omega <- (1 - lam)^2 Omega + lam^2 T_F^T T_F``; on a release the sums restart from this step
    (``lam = 1``); a trial with ``use`` False keeps its centre.

    Parameters
    ----------
    centre : ndarray, shape (B, centre_width(p))
        The memory before the step.
    p : int
        Dimension of the unknown input.
    T_F : ndarray, shape (1 | B, p, p)
        The step's triangular factor (:func:`gate_coordinates`).
    c_acc : ndarray, shape (B, p)
        The accepted (gated) input coordinates ``c~_{1..p} = T_F d_hat``.
    lam : float
        Weight of the newest step (:data:`CENTRE_WEIGHT`).
    recentre : ndarray of bool, shape (B,)
        Trials whose centre restarts from this step.
    use : ndarray of bool, shape (B,)
        Trials whose step carries an accepted input estimate.
    """
    B = centre.shape[0]
    eta, Lam, Om = _centre_parts(centre, p)
    TF = np.broadcast_to(T_F, (B, p, p))
    info = mT(TF) @ TF
    z = mv(mT(TF), c_acc)
    lw = np.where(recentre, 1.0, lam)
    a = (1.0 - lw)[:, None]
    eta_n = a * eta + lw[:, None] * z
    Lam_n = a[..., None] * Lam + lw[:, None, None] * info
    Om_n = (a**2)[..., None] * Om + (lw**2)[:, None, None] * info
    new = np.concatenate([eta_n, Lam_n.reshape(B, -1), Om_n.reshape(B, -1)], axis=1)
    return np.where(use[:, None], new, centre)


def check_window(window: Any) -> int | None:
    """``window`` must be a positive integer or ``None`` (never release).

    Parameters
    ----------
    window : int or None
        The number of consecutive exceedances after which a component is accepted.
    """
    if window is None:
        return None
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ParameterRangeError(f"window must be a positive integer or None (never release), got {window!r}")
    return int(window)


def gate_coordinates(
    P_pred: np.ndarray, m: StepMatrices, theta2x: float, theta2v: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The gate's whitening ``T = U^T L_c^T``, its inverse and ``T_F`` (module docstring, item 1).

    Parameters
    ----------
    P_pred : ndarray, shape (1 | B, n, n)
        Prediction covariance ``P^-_k``.
    m : StepMatrices
        The step's matrices (``C``, ``R`` and, with an unknown input, ``G``).
    theta2x, theta2v : float
        The moment-set radii of ``S_g = theta2^x C P^- C^T + theta2^v R``.

    Returns
    -------
    T, T_inv : ndarray, shape (1 | B, l, l)
        ``c = T (y - C x^-)`` has unit covariance under the model; the first ``p`` rows of ``T``
        span the whitened input directions ``L_c^T C G``.
    T_F : ndarray, shape (1 | B, p, p) or None
        The triangular factor with ``Q_F^T L_c^T C G = T_F`` (positive diagonal), so that the first
        ``p`` coordinates are ``T_F M (y - C x^-)`` (Algorithm 1, line 6, in the consistent form).
    """
    C, R = m.C, m.R
    S = theta2x * (C @ P_pred @ mT(C)) + theta2v * R
    Lc = inverse_cholesky(S)
    W = mT(Lc)
    if m.G is not None and m.G.shape[-1]:
        p = m.G.shape[-1]
        U, Rf = np.linalg.qr(W @ (C @ m.G), mode="complete")
        # one sign convention, so that a component keeps its identity from step to step
        sign = np.ones(U.shape[:-2] + (U.shape[-1],))
        sign[..., :p] = np.where(np.diagonal(Rf, axis1=-2, axis2=-1)[..., :p] < 0, -1.0, 1.0)
        rest = U[..., :, p:]
        idx = np.argmax(np.abs(rest), axis=-2)[..., None, :]
        sign[..., p:] = np.where(np.take_along_axis(rest, idx, axis=-2)[..., 0, :] < 0, -1.0, 1.0)
        U = U * sign[..., None, :]
        T = mT(U) @ W
        T_inv = np.linalg.solve(W, U)  # W^{-1} U, W upper triangular
        T_F = Rf[..., :p, :] * sign[..., :p, None]
        return T, T_inv, T_F
    return W, np.linalg.inv(W), None


class GatedPredictor:
    """Step 1 of an estimator followed by the persistence gate (module docstring, items 1-3 and 5).

    Wraps the estimator's own predictor; the per-trial memory (:func:`memory_width`: signed run
    lengths, run starts, pending corrections, input centre) is appended to the inner predictor's ``aux``.

    Parameters
    ----------
    inner : Predictor
        The estimator's predictor (linear or extended).
    kernel : FilterKernel
        The update the engine runs after the gate (used for the affine gain ``K_bar``).
    params : dict
        The kernel's options (scalars).
    gate : GateSettings
        The gate's options.
    n, l, p : int
        State, measurement and unknown-input dimensions (``p = 0``: no unknown input).
    inner_width : int
        Width of the inner predictor's ``aux`` (0 when it has none).
    """

    def __init__(
        self,
        inner: Predictor,
        kernel: FilterKernel,
        params: dict[str, Any],
        gate: GateSettings,
        n: int,
        l: int,
        p: int = 0,
        inner_width: int = 0,
    ) -> None:
        self.inner, self.kernel, self.params, self.gate = inner, kernel, params, gate
        self.n, self.l, self.p, self.iw = n, l, p, inner_width
        self._pending: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._n_clipped: np.ndarray = np.zeros(0, dtype=int)

    # -- memory layout: [inner aux | run lengths | run starts | accepted (l each) | corrections (l n) | centre] --
    def _split(self, aux: Any, B: int) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n, l, p, iw = self.n, self.l, self.p, self.iw
        if aux is None:
            aux = np.zeros((B, iw + memory_width(n, l, p)))
        inner = aux[:, :iw] if iw else None
        run = aux[:, iw : iw + l]
        start = aux[:, iw + l : iw + 2 * l]
        acc = aux[:, iw + 2 * l : iw + 3 * l]
        delta = aux[:, iw + 3 * l : iw + 3 * l + l * n].reshape(B, l, n)
        centre = aux[:, iw + 3 * l + l * n :]
        return inner, run, start, acc, delta, centre

    def _join(
        self, inner: Any, run: np.ndarray, start: np.ndarray, acc: np.ndarray, delta: np.ndarray, centre: np.ndarray
    ) -> np.ndarray:
        B = run.shape[0]
        parts = ([inner] if self.iw else []) + [run, start, acc, delta.reshape(B, -1), centre]
        return np.concatenate(parts, axis=1)

    def _gain(self, P_pred: np.ndarray, m: StepMatrices, B: int) -> np.ndarray:
        """``K_bar`` (1 | B, n, l) of the affine update, read off the kernel by linearity."""
        n, l = self.n, self.l
        shared = P_pred.shape[0] == 1 and all(M is None or M.shape[0] == 1 for M in m)
        if shared:
            out = self.kernel.update(np.zeros((l, n)), P_pred, np.eye(l), m, **self.params)
            return mT(out.x)[None]

        def rep(M: np.ndarray) -> np.ndarray:
            return np.repeat(np.broadcast_to(M, (B,) + M.shape[1:]), l, axis=0)

        mm = StepMatrices(
            rep(m.A), rep(m.Q), rep(m.C), rep(m.R), None if m.B is None else rep(m.B), None if m.G is None else rep(m.G)
        )
        out = self.kernel.update(np.zeros((B * l, n)), rep(P_pred), np.tile(np.eye(l), (B, 1)), mm, **self.params)
        return mT(out.x.reshape(B, l, n))

    def _bad_trials(self, P_pred: np.ndarray, m: StepMatrices, B: int) -> dict[int, Exception]:
        """The trials whose gate covariance ``S_g`` is not positive definite, with the error that says so."""
        bad: dict[int, Exception] = {}
        for j in range(B):
            sel = np.array([j]) if (P_pred.shape[0] > 1 or any(M is not None and M.shape[0] > 1 for M in m)) else None
            Pj = P_pred if sel is None or P_pred.shape[0] == 1 else P_pred[sel]
            mj = (
                m
                if sel is None
                else m._replace(**{f: M[sel] for f, M in m._asdict().items() if M is not None and M.shape[0] > 1})
            )
            try:
                gate_coordinates(Pj, mj, self.gate.theta2x, self.gate.theta2v)
            except np.linalg.LinAlgError:
                bad[j] = NumericalError(
                    "the gate's innovation covariance theta2^x C P^- C^T + theta2^v R is not positive definite "
                    "(the error covariance lost definiteness or overflowed)"
                )
        return bad

    # -- the predictor protocol ------------------------------------------------------------------
    def __call__(
        self, x: np.ndarray, P: np.ndarray, aux: Any, i: int, y: np.ndarray, u: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, StepMatrices, np.ndarray, dict[int, Exception]]:
        """Predict (the inner predictor), then gate the measurement (module docstring).

        Parameters
        ----------
        x : ndarray, shape (B, n)
            The estimates ``x_hat_{k-1}``.
        P : ndarray, shape (1 | B, n, n)
            Their covariances.
        aux : ndarray, shape (B, width) or None
            The per-trial memory (``None``: empty).
        i : int
            Row of the record (step ``k = i + 1``).
        y : ndarray, shape (B, l)
            The measurements ``y_k`` (NaN: missing).
        u : ndarray, shape (B, m) or None
            The known inputs ``u_{k-1}``.
        """
        B = x.shape[0]
        inner_aux, run, start, acc, delta, centre = self._split(aux, B)
        x_pred, P_pred, m, y_upd, invalid = self.inner(x, P, inner_aux, i, y, u)
        gate, p, n, l = self.gate, self.p, self.n, self.l
        K, w = gate.K, gate.window
        n_clipped = np.zeros(B, dtype=int)
        run_new = np.zeros_like(run)
        start_new = np.zeros_like(start)
        acc_new = np.zeros_like(acc)
        delta_new = np.zeros_like(delta)
        gated = np.all(np.isfinite(y_upd), axis=-1)  # a step with a missing row is not gated
        P_fin = np.all(np.isfinite(P_pred), axis=(-1, -2))  # (1 | B,)
        finite = np.broadcast_to(P_fin, (B,)) & np.all(np.isfinite(x_pred), axis=-1)
        if not finite.all():  # a trial whose estimate overflowed: a failure of that trial, as in the engine
            invalid = dict(invalid)
            for j in np.flatnonzero(~finite):
                invalid.setdefault(
                    int(j),
                    NumericalError(
                        "the estimate diverged: x_hat or P is not finite (overflow; is the system detectable, "
                        "and the input observable?)"
                    ),
                )
            gated = gated & finite
            x_pred = np.where(finite[:, None], x_pred, 0.0)
            P_pred = np.where(P_fin[:, None, None], P_pred, np.eye(n))
        if np.isfinite(K) and gated.any():
            try:
                T, T_inv, T_F = gate_coordinates(P_pred, m, gate.theta2x, gate.theta2v)
            except np.linalg.LinAlgError:  # a trial's covariance is no longer positive definite
                invalid = dict(invalid)
                invalid.update(self._bad_trials(P_pred, m, B))
                self._pending = (run_new, start_new, acc_new, delta_new, centre)
                self._n_clipped = n_clipped
                return x_pred, P_pred, m, y_upd, invalid
            # centre b and scale s of the gate (item 2): the input coordinates test the change of the
            # input against the centre d_c, with the variance of c - T_F d_c (1 + T_F V T_F^T)
            b = np.zeros((B, l))
            scale = np.ones((B, l))
            if T_F is not None:  # p >= 1
                d_c, V = centre_estimate(centre, p, gate.rank_rtol)
                TF_b = np.broadcast_to(T_F, (B, p, p))
                b[:, :p] = mv(TF_b, d_c)
                scale[:, :p] = np.sqrt(1.0 + np.einsum("bij,bjk,bik->bi", TF_b, V, TF_b))

            def coords(xp: np.ndarray) -> np.ndarray:
                r = np.where(gated[:, None], y_upd - mv(m.C, xp), 0.0)
                return np.where(gated[:, None], mv(T, r), 0.0)

            c = coords(x_pred)
            g = (c - b) / scale
            sgn = np.sign(g) * (np.abs(g) > K)
            cont = (sgn != 0) & (np.sign(run) == sgn)
            run_new = np.where(sgn == 0, 0.0, np.where(cont, run + sgn, sgn))
            start_new = np.where(sgn == 0, 0.0, np.where(cont, start, g))
            released = (np.abs(run_new) >= w) if w is not None else np.zeros_like(sgn, dtype=bool)
            released &= sgn != 0
            # a run already accepted stays accepted; a held input run reaching the window is checked
            check = released & cont & (acc < 0.5)
            check[:, p:] = False
            if gate.confirm and check.any():
                # the change hypothesis: in the branch that accepted component j's run (x^- + A delta_j)
                # the input coordinate j must still stand off the old centre with the run's sign
                A_b = np.broadcast_to(m.A, (B,) + m.A.shape[1:])
                Ad = np.einsum("bij,blj->bli", A_b, delta)
                TC = np.broadcast_to(T @ m.C, (B, l, n))
                shift = np.einsum("bjn,bjn->bj", TC, Ad)
                g_branch = (c - shift - b) / scale
                ok = (sgn * g_branch > K) & (np.abs(g_branch - start) <= gate.consistency * np.sqrt(2.0))
                ok |= np.abs(run_new) >= gate.hold  # a deviation that lasts this long is taken for a change
                released = released & ~(check & ~ok)
            acc_new = np.where(released, 1.0, 0.0)
            if gate.refilter and np.any(released & cont):
                keep = (released & cont)[..., None]
                corr = np.sum(np.where(keep, delta, 0.0), axis=1)  # (B, n): x_raw - x of the released runs
                x_pred = x_pred + mv(m.A, corr)
                c = coords(x_pred)
                g = (c - b) / scale
            clip = (sgn != 0) & ~released & (np.abs(g) > K)
            e = np.where(clip, (g - np.clip(g, -K, K)) * scale, 0.0)  # the clipped-away part of c
            n_clipped = np.count_nonzero(clip, axis=-1)
            if clip.any():
                y_upd = y_upd - mv(T_inv, e)
            held = (sgn != 0) & ~released
            if held.any():  # pending corrections of the runs still held (item 5)
                Kb = self._gain(P_pred, m, B)
                A_b = np.broadcast_to(m.A, (B,) + m.A.shape[1:])
                Ad = np.einsum("bij,blj->bli", A_b, np.where(cont[..., None], delta, 0.0))
                Tinv_b = np.broadcast_to(T_inv, (B,) + T_inv.shape[1:])
                inj = mT(Tinv_b) * e[..., None]  # (B, component, l): column j of T^{-1} times e_j
                C_b = np.broadcast_to(m.C, (B,) + m.C.shape[1:])
                innov = inj - np.einsum("bij,blj->bli", C_b, Ad)
                upd = Ad + np.einsum("bij,blj->bli", np.broadcast_to(Kb, (B,) + Kb.shape[1:]), innov)
                delta_new = np.where(held[..., None], upd, 0.0)
            run_new = np.where(gated[:, None], run_new, 0.0)
            start_new = np.where(gated[:, None], start_new, 0.0)
            acc_new = np.where(gated[:, None], acc_new, 0.0)
            delta_new = np.where(gated[:, None, None], delta_new, 0.0)
            if T_F is not None:  # the centre advances with this step's accepted input coordinates (item 2)
                centre = centre_update(
                    centre, p, T_F, (c - e)[:, :p], CENTRE_WEIGHT, np.any(released[:, :p], axis=-1), gated
                )
        self._pending = (run_new, start_new, acc_new, delta_new, centre)
        self._n_clipped = n_clipped
        return x_pred, P_pred, m, y_upd, invalid

    def finish(self, aux: Any, out: StepOutput) -> tuple[Any, StepOutput]:
        """Advance the memory (run lengths, starts, accepted flags, corrections and centre of this step).

        Parameters
        ----------
        aux : ndarray, shape (B, width)
            The memory the step started from.
        out : StepOutput
            The step's output.
        """
        B = out.x.shape[0]
        inner_aux = self._split(aux, B)[0]
        inner_aux, out = self.inner.finish(inner_aux, out)
        n_clip = np.asarray(out.n_clipped) + self._n_clipped
        if self._pending is None:
            raise RuntimeError("GatedPredictor.finish called before the step's prediction")
        return self._join(inner_aux, *self._pending), out._replace(n_clipped=n_clip)


class _PersistenceGate:
    """The set-up PersistenceISE and ExtendedPersistenceISE share (validation, kernel, gated predictor)."""

    _kernel: FilterKernel
    _params: dict[str, Any]

    def _setup_gate(
        self,
        contamination: Contamination,
        window: int | None,
        state_set: MomentSet,
        noise_set: MomentSet,
        huber_covariance: bool,
        refilter: bool,
        confirm: bool,
        consistency: float,
        hold: int | None,
        rank_rtol: float,
        has_input: bool,
    ) -> None:
        self._gate, self._kernel, self._params = gate_settings(
            contamination,
            window,
            state_set,
            noise_set,
            huber_covariance,
            refilter,
            confirm,
            consistency,
            hold,
            rank_rtol,
            has_input,
        )
        self.window = self._gate.window
        self.contamination, self.state_set, self.noise_set = contamination, state_set, noise_set
        self.huber_covariance, self.refilter, self.confirm = huber_covariance, refilter, confirm
        self.consistency, self.hold = self._gate.consistency, hold

    def _gated(self, inner: Predictor, n: int, l: int, p: int, inner_width: int = 0) -> GatedPredictor:
        return GatedPredictor(inner, self._kernel, self._params, self._gate, n, l, p, inner_width)


class PersistenceISE(_PersistenceGate, Estimator):
    """Persistence-gated input and state estimation (this project's extension; module docstring).

    Parameters
    ----------
    system : LTVSystem
        The model; with ``G`` the input is estimated (``rank(C G) = p``), without it the estimator
        is DRE with the gate.
    x0 : ndarray, shape (n,) or (B, n)
        Initial estimate ``x_hat_0``; a leading trial axis batches the estimator.
    P0 : ndarray, shape (n, n) or (B, n, n)
        Initial error covariance ``P_0`` (symmetric PSD).
    contamination : Contamination
        Its ``K`` is the gate's Huber threshold (default ``eps = 0.05``, ``K = 1.3984``); a scalar.
    window : int or None
        A component is accepted unclipped once it has exceeded ``K`` with one sign for this many
        consecutive steps (default 4); ``1`` never clips, ``None`` never releases.
    state_set, noise_set : MomentSet
        ``theta2^x``, ``theta2^v`` of the covariance recursion (DRISE's consistent form) and of the
        gate's ``S_g``; default 1 (ISE's covariance).
    huber_covariance : bool
        Use the contamination's ``i_min`` in the covariance (Algorithm 1, line 15); default False
        (``i_min = 1``: the covariance of the unclipped update).
    refilter : bool
        On release, restore the state error the run's clipping caused (default True).
    confirm : bool
        Release an input component only when the change hypothesis explains its run (module docstring,
        item 3; default True). ``False`` is the plain run-length rule.
    consistency : float
        Bound of the confirmation in standard deviations (default 3).
    hold : int or None
        A run this long is released without confirmation (default ``None``: ``window + 2``).
    rank_rtol : float
        Relative tolerance of the kernel's rank decisions.
    """

    method = "PG-ISE"

    def __init__(
        self,
        system: LTVSystem,
        x0: np.ndarray,
        P0: np.ndarray,
        contamination: Contamination = Contamination(eps=0.05),
        window: int | None = 4,
        *,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        huber_covariance: bool = False,
        refilter: bool = True,
        confirm: bool = True,
        consistency: float = 3.0,
        hold: int | None = None,
        rank_rtol: float = RANK_RTOL,
    ) -> None:
        super().__init__(system, x0, P0)
        self._setup_gate(
            contamination,
            window,
            state_set,
            noise_set,
            huber_covariance,
            refilter,
            confirm,
            consistency,
            hold,
            rank_rtol,
            system.has_unknown_input,
        )
        self._finish_init()

    @property
    def p(self) -> int:
        """Dimension of the unknown input (0 without ``G``)."""
        return self.system.p

    def _predictor(self, N: int, k0: int = 0) -> Predictor:
        n, l, _ = self._dims
        return self._gated(super()._predictor(N, k0), n, l, self.p)

    def _aux0(self, B: int) -> Any:
        n, l, _ = self._dims
        return np.zeros((B, memory_width(n, l, self.p)))

    def reset(self) -> None:
        """Return to ``(x0, P0)`` at time 0, with an empty memory."""
        super().reset()
        self._aux = self._aux0(self._x.shape[0])

    def compiled_spec(self) -> None:
        """PG-ISE runs on the numpy path (the gate is not compiled)."""
        return None


class ExtendedPersistenceISE(_PersistenceGate, ExtendedEstimator):
    """PG-ISE on the linearisation of a nonlinear model (:mod:`drise_opt.filters.extended`).

    The extended filters' predictor linearises the model at each trial's estimate (unknown input
    at 0) and the gate works on its effective measurement; with a linear model this is
    :class:`PersistenceISE` (tested).

    Parameters
    ----------
    model
        Discrete nonlinear model (``CasadiModel`` interface); with ``p >= 1`` the input is estimated.
    Q : ndarray, shape (n, n)
        Process-noise covariance.
    R : ndarray, shape (l, l)
        Measurement-noise covariance.
    x0 : ndarray, shape (n,) or (B, n)
        Initial estimate.
    P0 : ndarray, shape (n, n) or (B, n, n)
        Initial error covariance.
    contamination, window, state_set, noise_set, huber_covariance, refilter, confirm, consistency, hold, rank_rtol
        As for :class:`PersistenceISE`.
    angle_outputs : sequence of int
        Output indices that are angles (their innovations are wrapped).
    """

    method = "PG-ISE"

    def __init__(
        self,
        model: Any,
        Q: np.ndarray,
        R: np.ndarray,
        x0: np.ndarray,
        P0: np.ndarray,
        contamination: Contamination = Contamination(eps=0.05),
        window: int | None = 4,
        *,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        huber_covariance: bool = False,
        refilter: bool = True,
        confirm: bool = True,
        consistency: float = 3.0,
        hold: int | None = None,
        rank_rtol: float = RANK_RTOL,
        angle_outputs: Sequence[int] = (),
    ) -> None:
        super().__init__(model, Q, R, x0, P0, angle_outputs=angle_outputs)
        self.uses_input = model.p > 0
        self._setup_gate(
            contamination,
            window,
            state_set,
            noise_set,
            huber_covariance,
            refilter,
            confirm,
            consistency,
            hold,
            rank_rtol,
            self.uses_input,
        )
        self._finish_init()

    def _predictor(self, N: int, k0: int = 0) -> Predictor:
        n, l, _ = self._dims
        return self._gated(ExtendedPredictor(self, k0), n, l, self.p)

    def _aux0(self, B: int) -> Any:
        n, l, _ = self._dims
        return np.zeros((B, memory_width(n, l, self.p)))
