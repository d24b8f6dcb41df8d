"""Persistence-gated input and state estimation (PG-ISE): this project's extension, not the paper's.

Derivation, assumptions and reductions: ``papers/derivations/input_vs_outlier.md``.

DRISE's Step 2 (Algorithm 1, lines 5-6) uses the raw innovation, so an outlier along ``F = C G``
passes into ``d_hat`` and ``x*``; clipping that innovation too (``clip_input``) also clips a
genuine input and brings DRE's divergence back. A single step cannot tell the two apart, but time
can: an outlier is isolated, an input change persists. PG-ISE therefore clips a whitened innovation
component only while it has exceeded Huber's threshold for fewer than ``window`` consecutive steps
(with one sign), and once it has persisted for ``window`` steps it is accepted unclipped, and the
state error that clipping it caused during the delay is restored (a fixed-lag re-filtering, below).

Per step ``k`` (prediction ``x^-``, ``P^-`` from Algorithm 1, Step 1, lines 2-3):

1. ``S_g = theta2^x C P^- C^T + theta2^v R`` (the innovation covariance of line 4 in the
   consistent form), ``S_g^{-1} = L_c L_c^T`` (:func:`~drise_opt.linalg.inverse_cholesky`) and,
   with an unknown input, the complete QR ``L_c^T F = [Q_F, Q_perp] [T_F; 0]``; the gate's coordinates
   are ``c = U^T L_c^T (y - C x^-)`` with ``U = [Q_F, Q_perp]`` (``U = I`` without ``G``): unit
   variance under the model, the first ``p`` along the input directions.
2. The input coordinates are tested as a change: ``g = (c - b) / sigma`` with the centre
   ``b = T_F d_c`` (``d_c`` an exponential average of the accepted ``d_hat``, weight
   :data:`CENTRE_WEIGHT`, reset to ``d_hat`` on a release) and ``sigma`` its standard deviation; the
   other coordinates are tested as they are. For each component a signed run length counts the
   consecutive steps with ``|g_j| > K`` and one sign. A component whose run reaches ``window`` is
   *released*: its pending correction ``delta_j`` is added (``x^- += A delta_j``) and it is not
   clipped; the other exceedances are clipped to ``+-K`` (in ``g``).
3. The update itself is DRISE's kernel in the consistent form with ``K = inf`` (no clipping of its
   own; :func:`~drise_opt.filters.drise.drise_update`), or DRE's without an unknown input, applied
   to the gated measurement ``y~ = y - (U^T L_c^T)^{-1} (c - c~)``. It is affine in ``y``:
   ``x = x^- + K_bar (y~ - C x^-)``.
4. ``delta_j`` is the difference between the estimate with component ``j``'s current run accepted
   and the one actually computed, every other clipped value held: ``delta_j <- A delta_j +
   K_bar ((U^T L_c^T)^{-1} e_j (c_j - c~_j) - C A delta_j)`` while the run is clipped, ``0``
   otherwise (it is the exact re-run of the run's steps through the affine update).

``window=1`` releases every exceedance at once, so nothing is ever clipped and the estimator is
DRISE's consistent form with ``K = inf`` (ISE for ``theta = 1``); ``window=None`` never releases.
A step with a missing row is not gated (the trial's run lengths and pending corrections restart).
The covariance recursion is the kernel's (data-independent; it does not see the gate).
"""

from __future__ import annotations

from collections.abc import Sequence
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

#: Weight of the newest accepted input estimate in the gate's input centre (an exponential average).
CENTRE_WEIGHT = 0.2
__all__ = ["PersistenceISE", "ExtendedPersistenceISE", "GatedPredictor", "gate_coordinates", "check_window",
           "centre_width", "centre_estimate", "centre_update"]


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
    return centre[:, :p], centre[:, p:p + p * p].reshape(B, p, p), centre[:, p + p * p:].reshape(B, p, p)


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


def centre_update(centre: np.ndarray, p: int, T_F: np.ndarray, c_acc: np.ndarray, lam: float,
                  recentre: np.ndarray, use: np.ndarray) -> np.ndarray:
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
    Om_n = (a ** 2)[..., None] * Om + (lw ** 2)[:, None, None] * info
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


def gate_coordinates(P_pred: np.ndarray, m: StepMatrices, theta2x: float,
                     theta2v: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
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
    """Step 1 of an estimator followed by the persistence gate (module docstring, items 1, 2 and 4).

    Wraps the estimator's own predictor; the per-trial memory (signed run lengths ``(B, l)`` and
    pending corrections ``(B, l, n)``) is appended to the inner predictor's ``aux``.

    Parameters
    ----------
    inner : Predictor
        The estimator's predictor (linear or extended).
    kernel : FilterKernel
        The update the engine runs after the gate (used for the affine gain ``K_bar``).
    params : dict
        The kernel's options (scalars).
    K : float
        Huber threshold of the gate.
    window : int or None
        Release after this many consecutive exceedances (``None``: never).
    refilter : bool
        Add the pending correction on release (the fixed-lag re-filtering).
    n, l : int
        State and measurement dimensions.
    inner_width : int
        Width of the inner predictor's ``aux`` (0 when it has none).
    theta2x, theta2v : float
        Radii of the gate's innovation covariance.
    p : int
        Dimension of the unknown input (0: none).
    """

    def __init__(self, inner: Predictor, kernel: FilterKernel, params: dict[str, Any], K: float,
                 window: int | None, refilter: bool, n: int, l: int, inner_width: int,
                 theta2x: float, theta2v: float, p: int = 0) -> None:
        self.inner, self.kernel, self.params = inner, kernel, params
        self.p = p
        self.K, self.window, self.refilter = float(K), window, refilter
        self.n, self.l, self.iw = n, l, inner_width
        self.theta2x, self.theta2v = theta2x, theta2v
        self.rank_rtol = float(params.get("rank_rtol", RANK_RTOL))
        self._next: np.ndarray | None = None
        self._n_clipped: np.ndarray | None = None

    # -- memory layout: [inner aux | run lengths (l) | pending corrections (l n) | centre (p + 2 p p)] --
    def _split(self, aux: Any, B: int) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
        n, l, p, iw = self.n, self.l, self.p, self.iw
        if aux is None:
            aux = np.zeros((B, iw + l * (1 + n) + centre_width(p)))
        inner = aux[:, :iw] if iw else None
        run = aux[:, iw:iw + l]
        delta = aux[:, iw + l:iw + l + l * n].reshape(B, l, n)
        centre = aux[:, iw + l + l * n:]
        return inner, run, delta, centre

    def _join(self, inner: Any, run: np.ndarray, delta: np.ndarray, centre: np.ndarray) -> np.ndarray:
        B = run.shape[0]
        parts = ([inner] if self.iw else []) + [run, delta.reshape(B, -1), centre]
        return np.concatenate(parts, axis=1)

    def _gain(self, P_pred: np.ndarray, m: StepMatrices, B: int) -> np.ndarray:
        """``K_bar`` (1 | B, n, l) of the affine update, read off the kernel by linearity."""
        n, l = self.n, self.l
        shared = P_pred.shape[0] == 1 and all(M is None or M.shape[0] == 1 for M in m)
        if shared:
            out = self.kernel.update(np.zeros((l, n)), P_pred, np.eye(l), m, **self.params)
            return mT(out.x)[None]
        rep = lambda M: None if M is None else np.repeat(np.broadcast_to(M, (B,) + M.shape[1:]), l, axis=0)  # noqa: E731
        mm = StepMatrices(*(rep(M) for M in m))
        out = self.kernel.update(np.zeros((B * l, n)), rep(P_pred), np.tile(np.eye(l), (B, 1)), mm, **self.params)
        return mT(out.x.reshape(B, l, n))

    def _bad_trials(self, P_pred: np.ndarray, m: StepMatrices, B: int) -> dict[int, Exception]:
        """The trials whose gate covariance ``S_g`` is not positive definite, with the error that says so."""
        bad: dict[int, Exception] = {}
        for j in range(B):
            sel = np.array([j]) if (P_pred.shape[0] > 1 or any(M is not None and M.shape[0] > 1 for M in m)) else None
            Pj = P_pred if sel is None or P_pred.shape[0] == 1 else P_pred[sel]
            mj = m if sel is None else StepMatrices(*(M if M is None or M.shape[0] == 1 else M[sel] for M in m))
            try:
                gate_coordinates(Pj, mj, self.theta2x, self.theta2v)
            except np.linalg.LinAlgError:
                bad[j] = NumericalError(
                    "the gate's innovation covariance theta2^x C P^- C^T + theta2^v R is not positive definite "
                    "(the error covariance lost definiteness or overflowed)")
        return bad

    # -- the predictor protocol ------------------------------------------------------------------
    def __call__(self, x, P, aux, i, y, u):
        B = x.shape[0]
        inner_aux, run, delta, centre = self._split(aux, B)
        x_pred, P_pred, m, y_upd, invalid = self.inner(x, P, inner_aux, i, y, u)
        K, w, p = self.K, self.window, self.p
        n_clipped = np.zeros(B, dtype=int)
        run_new = np.zeros_like(run)
        delta_new = np.zeros_like(delta)
        gated = np.all(np.isfinite(y_upd), axis=-1)  # a step with a missing row is not gated
        P_fin = np.all(np.isfinite(P_pred), axis=(-1, -2))  # (1 | B,)
        finite = np.broadcast_to(P_fin, (B,)) & np.all(np.isfinite(x_pred), axis=-1)
        if not finite.all():  # a trial whose estimate overflowed: a failure of that trial, as in the engine
            invalid = dict(invalid)
            for j in np.flatnonzero(~finite):
                invalid.setdefault(int(j), NumericalError(
                    "the estimate diverged: x_hat or P is not finite (overflow; is the system detectable, "
                    "and the input observable?)"))
            gated = gated & finite
            x_pred = np.where(finite[:, None], x_pred, 0.0)
            P_pred = np.where(P_fin[:, None, None], P_pred, np.eye(self.n))
        if np.isfinite(K) and gated.any():
            try:
                T, T_inv, T_F = gate_coordinates(P_pred, m, self.theta2x, self.theta2v)
            except np.linalg.LinAlgError:  # a trial's covariance is no longer positive definite
                invalid = dict(invalid)
                invalid.update(self._bad_trials(P_pred, m, B))
                self._pending = (run_new, delta_new, centre)
                self._n_clipped = n_clipped
                return x_pred, P_pred, m, y_upd, invalid
            # centre b and scale s of the gate (item 2): the input coordinates test the change of the
            # input against the centre d_c, with the variance of c - T_F d_c (1 + T_F V T_F^T)
            b = np.zeros((B, self.l))
            scale = np.ones((B, self.l))
            if p:
                d_c, V = centre_estimate(centre, p, self.rank_rtol)
                b[:, :p] = mv(T_F, d_c)
                scale[:, :p] = np.sqrt(1.0 + np.einsum("bij,bjk,bik->bi", np.broadcast_to(T_F, (B, p, p)), V,
                                                       np.broadcast_to(T_F, (B, p, p))))

            def coords(xp: np.ndarray) -> np.ndarray:
                r = np.where(gated[:, None], y_upd - mv(m.C, xp), 0.0)
                return np.where(gated[:, None], mv(T, r), 0.0)

            c = coords(x_pred)
            g = (c - b) / scale
            sgn = np.sign(g) * (np.abs(g) > K)
            cont = (sgn != 0) & (np.sign(run) == sgn)
            run_new = np.where(sgn == 0, 0.0, np.where(cont, run + sgn, sgn))
            released = (np.abs(run_new) >= w) if w is not None else np.zeros_like(sgn, dtype=bool)
            released &= sgn != 0
            if self.refilter and np.any(released & cont):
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
            if held.any():  # pending corrections of the runs still held (item 4)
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
            delta_new = np.where(gated[:, None, None], delta_new, 0.0)
            if p:  # the centre advances with this step's accepted input coordinates (item 9)
                centre = centre_update(centre, p, T_F, (c - e)[:, :p], CENTRE_WEIGHT,
                                       np.any(released[:, :p], axis=-1), gated)
        self._pending = (run_new, delta_new, centre)
        self._n_clipped = n_clipped
        return x_pred, P_pred, m, y_upd, invalid

    def finish(self, aux: Any, out: StepOutput) -> tuple[Any, StepOutput]:
        """Advance the memory: the run lengths and corrections of this step, and the accepted ``d_hat``.

        Parameters
        ----------
        aux : ndarray, shape (B, width)
            The memory the step started from.
        out : StepOutput
            The step's output.
        """
        B = out.x.shape[0]
        inner_aux, _, _, _ = self._split(aux, B)
        inner_aux, out = self.inner.finish(inner_aux, out)
        run_new, delta_new, centre = self._pending
        n_clip = np.asarray(out.n_clipped) + self._n_clipped
        return self._join(inner_aux, run_new, delta_new, centre), out._replace(n_clipped=n_clip)


def _scalar(name: str, v: Any) -> float:
    if np.ndim(v) != 0:
        raise ParameterRangeError(f"{name} must be a scalar for PersistenceISE (per-trial values are not supported), "
                                  f"got shape {np.shape(v)}")
    return float(v)


class PersistenceISE(Estimator):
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
        consecutive steps (default 3); ``1`` never clips, ``None`` never releases.
    state_set, noise_set : MomentSet
        ``theta2^x``, ``theta2^v`` of the covariance recursion (DRISE's consistent form) and of the
        gate's ``S_g``; default 1 (ISE's covariance).
    huber_covariance : bool
        Use the contamination's ``i_min`` in the covariance (Algorithm 1, line 15); default False
        (``i_min = 1``: the covariance of the unclipped update).
    refilter : bool
        On release, restore the state error the run's clipping caused (default True).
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
        window: int | None = 3,
        *,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        huber_covariance: bool = False,
        refilter: bool = True,
        rank_rtol: float = RANK_RTOL,
    ) -> None:
        super().__init__(system, x0, P0)
        self._setup(contamination, window, state_set, noise_set, huber_covariance, refilter, rank_rtol,
                    system.has_unknown_input)
        self._finish_init()

    def _setup(self, contamination, window, state_set, noise_set, huber_covariance, refilter, rank_rtol,
               has_input: bool) -> None:
        for name, v, t in (("contamination", contamination, Contamination), ("state_set", state_set, MomentSet),
                           ("noise_set", noise_set, MomentSet)):
            if not isinstance(v, t):
                raise ArgumentTypeError(f"{name} must be a {t.__name__}, got {type(v).__name__}")
        for name, v in (("huber_covariance", huber_covariance), ("refilter", refilter)):
            if not isinstance(v, bool):
                raise ArgumentTypeError(f"{name} must be a bool, got {type(v).__name__}")
        check_rank_rtol(rank_rtol)
        self.window = check_window(window)
        self.contamination, self.state_set, self.noise_set = contamination, state_set, noise_set
        self.huber_covariance, self.refilter = huber_covariance, refilter
        self._K = _scalar("contamination.K", contamination.K)
        tx = _scalar("state_set.theta2", state_set.theta2)
        tv = _scalar("noise_set.theta2", noise_set.theta2)
        i_min = _scalar("contamination.i_min", contamination.i_min) if huber_covariance else 1.0
        self._thetas = (tx, tv)
        base = dict(theta2x=tx, theta2v=tv, K=np.inf, i_min=i_min, whitening="symmetric", rank_rtol=rank_rtol)
        if has_input:  # Algorithm 1 in the consistent form, unclipped: the gate does the clipping
            self._kernel, self._params = DRISE_KERNEL, dict(base, form="consistent", clip_input=False)
        else:
            self._kernel, self._params = DRE_KERNEL, base

    @property
    def p(self) -> int:
        return self.system.p

    def _inner_width(self) -> int:
        return 0

    def _predictor(self, N: int, k0: int = 0) -> Predictor:
        n, l, _ = self._dims
        return GatedPredictor(super()._predictor(N, k0), self._kernel, self._params, self._K, self.window,
                              self.refilter, n, l, self._inner_width(), *self._thetas, p=self.p)

    def _aux0(self, B: int) -> Any:
        n, l, _ = self._dims
        return np.zeros((B, self._inner_width() + l * (1 + n) + centre_width(self.p)))

    def reset(self) -> None:
        """Return to ``(x0, P0)`` at time 0, with an empty memory."""
        super().reset()
        self._aux = self._aux0(self._x.shape[0])

    def compiled_spec(self) -> None:
        """PG-ISE runs on the numpy path (the gate is not compiled)."""
        return None


class ExtendedPersistenceISE(ExtendedEstimator):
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
    contamination, window, state_set, noise_set, huber_covariance, refilter, rank_rtol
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
        window: int | None = 3,
        *,
        state_set: MomentSet = MomentSet(),
        noise_set: MomentSet = MomentSet(),
        huber_covariance: bool = False,
        refilter: bool = True,
        rank_rtol: float = RANK_RTOL,
        angle_outputs: Sequence[int] = (),
    ) -> None:
        super().__init__(model, Q, R, x0, P0, angle_outputs=angle_outputs)
        self.uses_input = model.p > 0
        PersistenceISE._setup(self, contamination, window, state_set, noise_set,  # type: ignore[arg-type]
                              huber_covariance, refilter, rank_rtol, self.uses_input)
        self._finish_init()

    def _predictor(self, N: int, k0: int = 0) -> Predictor:
        n, l, _ = self._dims
        return GatedPredictor(ExtendedPredictor(self, k0), self._kernel, self._params, self._K, self.window,
                              self.refilter, n, l, 0, *self._thetas, p=self.p)

    def _aux0(self, B: int) -> Any:
        n, l, _ = self._dims
        return np.zeros((B, l * (1 + n) + centre_width(self.p)))
