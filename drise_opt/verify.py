"""Check any estimator's update against the numerical min-max SDP along a run.

At every ``every``-th step of a run, the nominal quantities the estimator's update used (the
prediction ``P^-_k``, ``C_k``, ``R_k`` and, for an estimator of the unknown input, ``G_{k-1}``) are
handed to :class:`drise_opt.sdp.MinimaxProblem` with the given ambiguity sets (any
:class:`~drise_opt.ambiguity.AmbiguitySet`: moment, Wasserstein, KL or a user's set; independent
state / noise sets or one joint set), and the two answers are compared:

* the estimator's gain: the map ``y - C x^- -> x_hat - x^-`` of its update, read off the update
  itself by linearity (:func:`update_gain`; the update must be affine in ``(x^-, y)``, e.g. DRE /
  DRISE with ``eps = 0``: a clipped update is refused at the step where it is not);
* the estimator's covariance ``P_k``;
* the SDP's min-max gain, its worst-case error second moment, the min-max / max-min gap;
* the exact worst-case MSE ``J(K_est)`` of the estimator's gain over the sets
  (:func:`drise_opt.sdp.worst_case`): ``J(K_est) - minimax`` is how far it is from min-max optimal
  (its sub-optimality), and ``tr P_est - J(K_est)`` whether its covariance bounds its own worst case.

The estimator is ``method="dre"`` / ``"drise"`` (the closed forms, built here with the sets), any
:class:`~drise_opt.filters.Estimator` instance (its own update kernel and options), or a user's
update function with the kernel signature of :mod:`drise_opt.filters.common`::

    update(x_pred, P_pred, y, m) -> StepOutput | (x, P)

with ``x_pred`` (1, n), ``P_pred`` (1, n, n), ``y`` (1, l) and ``m`` a
:class:`~drise_opt.filters.StepMatrices` of the step (leading axes of length 1); it returns the
updated estimate (1, n) and covariance (1, n, n). :func:`~drise_opt.filters.predict` is the
prediction used before it (Algorithm 1, Step 1).

Which one-step problem corresponds to which closed form (``papers/derivations/minimax_sdp.md``,
Section 9): DRE is the SDP with ``P = P^-`` and no ``G``; DRISE is the SDP with ``P = P^-`` (the
prior *before* input estimation, independent of ``v_k``) and ``G`` with ``(I - K C) G = 0``.

The epsilon-contamination part (``psi``, ``i_min``) is not an SDP; it is checked separately against
Huber's least-favourable density (``tests/test_ambiguity.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ._validate import positive, positive_int
from .ambiguity import MomentSet
from .ambiguity.protocol import AmbiguitySet, check_set
from .errors import AmbiguitySetError, DimensionError, ParameterRangeError
from .filters import DRE, DRISE, Estimator, dre_update, drise_update
from .filters.common import StepMatrices, predict
from .sdp import MinimaxProblem, worst_case
from .sdp.data import is_moment_set
from .systems import LTVSystem

__all__ = [
    "UpdateFunction",
    "closed_form_update",
    "update_gain",
    "StepCheck",
    "Verification",
    "verify_run",
    "check_step",
]

METHODS = ("dre", "drise")

#: A user's measurement update: ``update(x_pred, P_pred, y, m) -> StepOutput | (x, P)`` (module docstring).
UpdateFunction = Callable[[np.ndarray, np.ndarray, np.ndarray, StepMatrices], Any]

#: Default tolerance of :meth:`Verification.failures` (relative gain, covariance and sub-optimality).
VERIFY_RTOL: float = 1e-5


def _xP(out: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(x, P)`` of an update's output (a StepOutput or a pair), as (1, n) and (1, n, n) arrays."""
    if hasattr(out, "x") and hasattr(out, "P"):
        x, P = out.x, out.P
    elif isinstance(out, tuple) and len(out) == 2:
        x, P = out
    else:
        raise TypeError(f"an update function must return a StepOutput or a pair (x, P), got {type(out).__name__}")
    x = np.asarray(x, dtype=float).reshape(-1, n)
    P = np.asarray(P, dtype=float).reshape(-1, n, n)
    return x, P


def update_gain(update: UpdateFunction, P_pred: np.ndarray, m: StepMatrices) -> tuple[np.ndarray, np.ndarray]:
    """Gain ``K`` (n, l) and covariance ``P`` (n, n) of an affine update, read off by linearity.

    With ``x^- = 0`` the output for ``y = e_j`` is column ``j`` of the gain (one call per column,
    each with a batch of one).

    Parameters
    ----------
    update : callable
        ``update(x_pred, P_pred, y, m)`` (module docstring).
    P_pred : ndarray, shape (n, n)
        The prediction's covariance ``P^-_k``.
    m : StepMatrices
        The step's matrices (leading axes of length 1).
    """
    n, l = P_pred.shape[0], m.C.shape[-2]
    cols, P = [], None
    for j in range(l):
        x, Pj = _xP(update(np.zeros((1, n)), P_pred[None], np.eye(l)[j][None], m), n)
        cols.append(x[0])
        P = Pj[0] if P is None else P
    assert P is not None  # l >= 1 measurement rows
    return np.stack(cols, axis=1), P


def closed_form_update(
    method: str,
    P_pred: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    G: np.ndarray | None,
    state_set: MomentSet,
    noise_set: MomentSet,
    form: str = "paper",
) -> tuple[np.ndarray, np.ndarray]:
    """Gain ``K`` (shape (n, l)) and covariance of the closed-form update with ``psi`` = identity.

    The update is affine in the measurement: with ``x^- = 0`` the output for ``y = e_j`` is column
    ``j`` of the gain, so the gain is read off the filter's own kernel.
    """
    n, l = P_pred.shape[0], C.shape[0]
    opts: dict[str, Any] = dict(theta2x=state_set.theta2, theta2v=noise_set.theta2)
    m = StepMatrices(A=np.eye(n)[None], Q=np.zeros((1, n, n)), C=C[None], R=R[None], G=None if G is None else G[None])
    # one batched call: trial j sees x^- = 0 and y = e_j, so its output is column j of the gain
    if method == "dre":
        out = dre_update(np.zeros((l, n)), P_pred[None], np.eye(l), m, **opts)
    else:
        out = drise_update(np.zeros((l, n)), P_pred[None], np.eye(l), m, form=form, **opts)
    return out.x.T.copy(), out.P[0]


@dataclass(frozen=True)
class StepCheck:
    """An estimator's update versus the SDP at one step."""

    k: int
    gain_err: float  #: max ``|K_sdp - K_est|``
    gain_rel_err: float  #: ``max |K_sdp - K_est| / max |K_sdp|``
    cov_rel_err: float  #: ``max |P_sdp - P_est| / max |P_sdp|``
    minimax: float  #: SDP min-max value
    maxmin: float  #: SDP max-min value
    gap: float  #: minimax - maxmin
    closed_worst: float  #: exact worst-case MSE J(K_est) of the estimator's gain
    excess: float  #: J(K_est) - minimax (>= 0 up to solver accuracy): sub-optimality
    bound_slack: float  #: tr P_est - J(K_est) (< 0: P_est understates its worst case)
    worst_state_is_theta2: bool  #: SDP worst-case second moment of x equals theta2^x P^- (moment sets)


def _sets_label(state_set: AmbiguitySet, noise_set: AmbiguitySet, joint_set: AmbiguitySet | None) -> str:
    def one(s: AmbiguitySet) -> str:
        if isinstance(s, MomentSet):
            return f"theta1={s.theta1:g}, theta2={s.theta2:g}, theta3={s.theta3:g}"
        return repr(s)

    if joint_set is not None:
        return f"joint set: {one(joint_set)}"
    return f"F_x: {one(state_set)}; F_v: {one(noise_set)}"


def check_step(
    problem: MinimaxProblem,
    method: str | UpdateFunction,
    P_pred: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    G: np.ndarray | None,
    state_set: AmbiguitySet,
    noise_set: AmbiguitySet,
    form: str = "paper",
    k: int = 0,
    *,
    joint_set: AmbiguitySet | None = None,
    estimate: tuple[np.ndarray, np.ndarray] | None = None,
) -> StepCheck:
    """Compare an update and the SDP for one set of nominal quantities.

    Parameters
    ----------
    problem : MinimaxProblem
        Built for ``(n, l, p)`` (``p = 0`` when ``G`` is ``None``).
    method : {"dre", "drise"} or callable
        A closed form (moment sets) or an update function (module docstring).
    P_pred, C, R, G
        The step's nominal quantities (``G`` is used only when ``problem.p > 0``).
    state_set, noise_set, joint_set : AmbiguitySet
        The sets of the SDP (and of the closed form: its ``theta2``).
    form : str
        DRISE's form (closed form only).
    k : int
        Time step, for the record.
    estimate : (K, P), optional
        The estimator's gain and covariance when already known (otherwise read off ``method``).
    """
    if estimate is not None:
        K_c, P_c = estimate
    elif isinstance(method, str):
        if not (is_moment_set(state_set) and is_moment_set(noise_set)):
            raise AmbiguitySetError(
                f"method={method!r} has closed forms for moment sets only; pass an Estimator "
                f"for {type(state_set).__name__} / {type(noise_set).__name__}"
            )
        K_c, P_c = closed_form_update(method, P_pred, C, R, G, state_set, noise_set, form)
    else:
        n = P_pred.shape[0]
        m = StepMatrices(
            A=np.eye(n)[None], Q=np.zeros((1, n, n)), C=C[None], R=R[None], G=None if G is None else G[None]
        )
        K_c, P_c = update_gain(method, P_pred, m)
    Gs = G if problem.p else None  # the SDP has G iff it was built for an input estimate
    if joint_set is not None:
        res = problem.solve(P_pred, C, R, Gs, joint_set=joint_set)
    else:
        res = problem.solve(P_pred, C, R, Gs, state_set=state_set, noise_set=noise_set)
    scale = max(np.abs(res.posterior_cov).max(), np.finfo(float).tiny)
    wc = worst_case(K_c, P_pred, C, R, state_set, noise_set, joint_set=joint_set)
    is_t2 = False
    if joint_set is None and is_moment_set(state_set):
        second_moment = res.worst_state_cov + np.outer(res.worst_state_shift, res.worst_state_shift)
        is_t2 = bool(np.allclose(second_moment, state_set.theta2 * P_pred, rtol=1e-6, atol=1e-9 * scale))
    return StepCheck(
        k=k,
        gain_err=float(np.abs(res.gain - K_c).max()),
        gain_rel_err=float(np.abs(res.gain - K_c).max() / max(np.abs(res.gain).max(), np.finfo(float).tiny)),
        cov_rel_err=float(np.abs(res.posterior_cov - P_c).max() / scale),
        minimax=float(res.minimax_value),
        maxmin=float(res.maxmin_value),
        gap=float(res.gap),
        closed_worst=float(wc.value),
        excess=float(wc.value - res.minimax_value),
        bound_slack=float(np.trace(P_c) - wc.value),
        worst_state_is_theta2=is_t2,
    )


@dataclass(frozen=True)
class Verification:
    """Per-step checks along a run (arrays over the checked steps) and their summary.

    ``method`` names the estimator (``"dre"``, ``"drise"``, an estimator's ``method`` or an update
    function's name); ``joint_set`` is the joint set of the SDP when one was used.
    """

    method: str
    state_set: AmbiguitySet
    noise_set: AmbiguitySet
    form: str
    k: np.ndarray
    gain_err: np.ndarray
    gain_rel_err: np.ndarray
    cov_rel_err: np.ndarray
    minimax: np.ndarray
    maxmin: np.ndarray
    gap: np.ndarray
    closed_worst: np.ndarray
    excess: np.ndarray
    bound_slack: np.ndarray
    worst_state_is_theta2: np.ndarray
    joint_set: AmbiguitySet | None = None

    @classmethod
    def from_checks(
        cls, method, state_set, noise_set, form, checks: list[StepCheck], joint_set: AmbiguitySet | None = None
    ) -> Verification:
        cols = {f.name: np.array([getattr(c, f.name) for c in checks]) for f in fields(StepCheck)}
        return cls(method, state_set, noise_set, form, **cols, joint_set=joint_set)

    @property
    def _moment_sets(self) -> bool:
        return self.joint_set is None and is_moment_set(self.state_set)

    def summary(self) -> dict[str, Any]:
        """Maxima over the checked steps.

        With no checked step (``steps_checked == 0``, a :class:`Verification` built from no
        checks; :func:`verify_run` refuses an empty run) every statistic is ``nan`` and
        ``worst_state_is_theta2`` is ``None``: nothing was checked, so nothing is asserted. It
        is ``None`` too when the state set is not a moment set (the statement is about ``theta2``).
        """
        if self.k.size == 0:
            nan = float("nan")
            return {
                "steps_checked": 0,
                "max_gain_err": nan,
                "max_gain_rel_err": nan,
                "max_cov_rel_err": nan,
                "max_gap": nan,
                "max_rel_excess": nan,
                "min_rel_bound_slack": nan,
                "worst_state_is_theta2": None,
            }
        return {
            "steps_checked": int(self.k.size),
            "max_gain_err": float(self.gain_err.max()),
            "max_gain_rel_err": float(self.gain_rel_err.max()),
            "max_cov_rel_err": float(self.cov_rel_err.max()),
            "max_gap": float(self.gap.max()),
            "max_rel_excess": float((self.excess / self.minimax).max()),
            "min_rel_bound_slack": float((self.bound_slack / self.closed_worst).min()),
            "worst_state_is_theta2": bool(self.worst_state_is_theta2.all()) if self._moment_sets else None,
        }

    def failures(self, rtol: float = VERIFY_RTOL) -> list[str]:
        """What contradicts "the estimator is the min-max solution", at relative tolerance ``rtol``.

        Checked: the gain and the covariance against the SDP's (``gain_rel_err``,
        ``cov_rel_err``), the sub-optimality ``(J(K_est) - minimax) / minimax`` and the bound
        slack ``(tr P_est - J(K_est)) / J(K_est)`` (its covariance must not understate its own
        worst case). Empty when everything holds (and when nothing was checked).

        Parameters
        ----------
        rtol : float
            ``> 0``.
        """
        rtol = positive("rtol", rtol)
        if self.k.size == 0:
            return []
        s = self.summary()
        found = []
        for key, what in (
            ("max_gain_rel_err", "gain differs from the min-max gain"),
            ("max_cov_rel_err", "covariance differs from the worst-case posterior"),
            ("max_rel_excess", "gain is sub-optimal (J(K_est) above the min-max value)"),
        ):
            if not s[key] <= rtol:
                i = int(
                    np.argmax(
                        {
                            "max_gain_rel_err": self.gain_rel_err,
                            "max_cov_rel_err": self.cov_rel_err,
                            "max_rel_excess": self.excess / self.minimax,
                        }[key]
                    )
                )
                found.append(f"{what}: {key} = {s[key]:.3e} > {rtol:g} (first worst at k = {int(self.k[i])})")
        if not s["min_rel_bound_slack"] >= -rtol:
            found.append(
                f"covariance understates its worst case: min_rel_bound_slack = "
                f"{s['min_rel_bound_slack']:.3e} < -{rtol:g}"
            )
        return found

    @property
    def ok(self) -> bool:
        """True when :meth:`failures` (at :data:`VERIFY_RTOL`) finds nothing."""
        return not self.failures()

    def format(self) -> str:
        """A short plain-text report."""
        s = self.summary()
        name = self.method.upper() if self.method in METHODS else self.method
        if not s["steps_checked"]:
            return f"{name} (form={self.form}) vs min-max SDP: no steps checked"
        fails = self.failures()
        lines = [
            f"{name} (form={self.form}) vs min-max SDP over {s['steps_checked']} steps; "
            + _sets_label(self.state_set, self.noise_set, self.joint_set),
            f"  max |K_sdp - K_closed|                     {s['max_gain_err']:.3e}",
            f"  max |P_sdp - P_closed| / max |P_sdp|        {s['max_cov_rel_err']:.3e}",
            f"  max min-max - max-min gap                  {s['max_gap']:.3e}",
            f"  max (J(K_closed) - minimax) / minimax      {s['max_rel_excess']:.3e}",
            f"  min (tr P_closed - J(K_closed)) / J        {s['min_rel_bound_slack']:.3e}",
            f"  worst-case Sigma_x + dd^T = theta2 P^-     {s['worst_state_is_theta2']}",
            f"  min-max solution at rtol {VERIFY_RTOL:g}:          " + ("yes" if not fails else "NO"),
        ]
        lines += [f"    - {f}" for f in fails]
        return "\n".join(lines)

    def plot(self, axes=None):
        """Per-step gain and covariance discrepancies, the gap and the excess (log scale)."""
        import matplotlib.pyplot as plt

        if axes is None:
            fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        else:
            fig = axes[0].figure
        tiny = 1e-16
        axes[0].semilogy(self.k, self.gain_err + tiny, label="max |K_sdp - K_est|")
        axes[0].semilogy(self.k, self.cov_rel_err + tiny, label="rel. |P_sdp - P_est|")
        axes[0].set_ylabel("estimator vs SDP")
        axes[1].semilogy(self.k, np.abs(self.gap) + tiny, label="min-max - max-min")
        axes[1].semilogy(self.k, np.abs(self.excess) + tiny, label="J(K_est) - min-max")
        axes[1].set_ylabel("values")
        axes[1].set_xlabel("time step k")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize="small")
        name = self.method.upper() if self.method in METHODS else self.method
        axes[0].set_title(f"{name} against the min-max SDP")
        fig.tight_layout()
        return fig


Method = str | Estimator | UpdateFunction


def _as_update(method: Any, system: LTVSystem) -> tuple[UpdateFunction, str, int]:
    """An Estimator or a function as ``(update, name, p)``."""
    if isinstance(method, Estimator):
        if method.system is not system:
            raise ParameterRangeError(
                "method: the estimator must have been built on the system given to verify_run "
                "(its update options belong to that system)"
            )
        if method.batch_size is not None:
            raise ParameterRangeError("method: give verify_run an estimator of one trial (scalar parameters)")
        kernel, params = method._kernel, dict(method._params)

        def update(x_pred, P_pred, y, m):
            return kernel.update(x_pred, P_pred, y, m, **params)

        return update, str(method.method), int(method.p)
    if callable(method):
        return method, getattr(method, "__name__", type(method).__name__), -1
    raise ParameterRangeError(
        f"method must be one of {METHODS}, an Estimator instance or an update function "
        f"update(x_pred, P_pred, y, m), got {method!r}"
    )


def verify_run(
    system: LTVSystem,
    x0: np.ndarray,
    P0: np.ndarray,
    Y: np.ndarray,
    U: np.ndarray | None = None,
    *,
    method: Method = "dre",
    state_set: AmbiguitySet = MomentSet(),
    noise_set: AmbiguitySet = MomentSet(),
    joint_set: AmbiguitySet | None = None,
    form: str = "paper",
    every: int = 1,
    unknown_input: bool | None = None,
    progress: bool = False,
) -> Verification:
    """Run an estimator on ``Y`` and check every ``every``-th step against the min-max SDP.

    Parameters
    ----------
    system : LTVSystem
        For ``method="drise"`` it must have an unknown input ``G``.
    x0, P0, Y, U
        As for the filters' ``run`` (``Y`` without missing entries, except for ``"dre"`` /
        ``"drise"``, which run through their estimator classes).
    method : {"dre", "drise"}, Estimator or callable
        ``"dre"`` / ``"drise"``: the closed forms with ``eps = 0`` and these (moment) sets. An
        :class:`~drise_opt.filters.Estimator` built on ``system`` (its own update and options,
        e.g. a ``WassersteinKalmanFilter``), or a user's update function
        ``update(x_pred, P_pred, y, m) -> StepOutput | (x, P)`` (module docstring); both are run
        here, with :func:`~drise_opt.filters.predict` before each update.
    state_set, noise_set : AmbiguitySet
        The SDP's sets on the state (around ``P^-_k``) and the noise (around ``R_k``), any
        protocol sets; for ``"dre"`` / ``"drise"`` also the closed form's (moment sets).
    joint_set : AmbiguitySet, optional
        A set on the joint law of ``(x_k, y_k)`` instead (the sets above keep their defaults).
    form : {"paper", "consistent"}
        DRISE's form.
    every : int
        Check every ``every``-th step (the SDP costs a few ms per step).
    unknown_input : bool, optional
        Whether the SDP has the unbiasedness constraint ``(I - K C) G = 0``. Default: for an
        estimator, whether it estimates the input (``p > 0``); for a function, whether the
        system has ``G``.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Verification
        Its :meth:`~Verification.failures` / :attr:`~Verification.ok` say whether the estimator
        is the min-max solution along the run.
    """
    if isinstance(method, str) and method not in METHODS:
        raise ParameterRangeError(
            f"method must be one of {METHODS}, an Estimator instance or an update function, got {method!r}"
        )
    every = positive_int("every", every)
    if method == "drise" and not system.has_unknown_input:
        raise DimensionError("method='drise' needs a system with an unknown input G")
    if np.ndim(Y) != 2 or np.shape(Y)[0] == 0:
        raise DimensionError(
            f"Y must be a 2-D array of shape (N, l) with N >= 1 measurements to verify, got shape {np.shape(Y)}"
        )
    for name, s in (("state_set", state_set), ("noise_set", noise_set)):
        check_set(name, s)
    if joint_set is not None:
        check_set("joint_set", joint_set)
    if isinstance(method, str):
        return _verify_closed_form(system, x0, P0, Y, U, method, state_set, noise_set, form, every, progress)
    update, name, p_est = _as_update(method, system)
    if unknown_input is None:
        unknown_input = p_est > 0 if p_est >= 0 else system.has_unknown_input
    if unknown_input and not system.has_unknown_input:
        raise DimensionError("unknown_input=True needs a system with an unknown input G")
    Y = np.asarray(Y, dtype=float)
    if Y.shape[1] != system.l or not np.all(np.isfinite(Y)):
        raise DimensionError(
            f"Y must have shape (N, {system.l}) without NaN or inf here, got shape {Y.shape}"
            + ("" if Y.shape[1] != system.l else " with non-finite entries")
        )
    N, n = Y.shape[0], system.n
    if system.has_known_input and U is None:
        raise DimensionError(f"U of shape ({N}, {system.m}) is required: the system has B")
    H = system.horizon(0, N)
    p = system.p if unknown_input else 0
    problem = MinimaxProblem(
        n,
        system.l,
        p,
        state_set if joint_set is None else MomentSet(),
        noise_set if joint_set is None else MomentSet(),
        joint_set=joint_set,
    )
    steps = range(N)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc="SDP checks", unit="step")
    x, P = np.asarray(x0, dtype=float)[None], np.asarray(P0, dtype=float)[None]
    checks = []
    for i in steps:
        G = None if H.G is None else H.G[i]
        m = StepMatrices(
            A=H.A[i][None],
            Q=H.Q[i][None],
            C=H.C[i][None],
            R=H.R[i][None],
            B=None if H.B is None else H.B[i][None],
            G=None if G is None else G[None],
        )
        u = None if U is None else np.asarray(U, dtype=float)[i][None]
        x_pred, P_pred = predict(x, P, m, u)
        x_new, P_new = _xP(update(x_pred, P_pred, Y[i][None], m), n)
        if i % every == 0:
            K, Pk = update_gain(update, P_pred[0], m)
            s = Y[i] - H.C[i] @ x_pred[0]
            affine = x_pred[0] + K @ s
            if not np.allclose(x_new[0], affine, rtol=1e-8, atol=1e-10 * max(1.0, np.abs(affine).max())):
                raise ParameterRangeError(
                    f"method {name}: the update is not affine in the measurement at k = {i + 1} "
                    f"(x differs from x^- + K (y - C x^-) by {np.abs(x_new[0] - affine).max():.3g}); "
                    "verify an estimator without clipping (eps = 0)"
                )
            checks.append(
                check_step(
                    problem,
                    name,
                    P_pred[0],
                    H.C[i],
                    H.R[i],
                    G if p else None,
                    state_set,
                    noise_set,
                    form,
                    k=i + 1,
                    joint_set=joint_set,
                    estimate=(K, Pk),
                )
            )
        x, P = x_new, P_new
    return Verification.from_checks(name, state_set, noise_set, form, checks, joint_set=joint_set)


def _verify_closed_form(system, x0, P0, Y, U, method, state_set, noise_set, form, every, progress):
    """``method="dre"`` / ``"drise"``: the estimator classes' run, then the SDP at its priors."""
    for name, s in (("state_set", state_set), ("noise_set", noise_set)):
        if not is_moment_set(s):
            raise ParameterRangeError(
                f"{name}: method={method!r} is the moment-set closed form; give another set's "
                f"estimator (e.g. DRISE(..., state_set=...)) as method="
            )
    if method == "dre":
        res = DRE(system, x0, P0, state_set, noise_set).run(Y, U)
    else:
        res = DRISE(system, x0, P0, state_set, noise_set, form=form).run(Y, U)
    N = res.n_steps
    H = system.horizon(0, N)
    p = system.p if method == "drise" else 0
    problem = MinimaxProblem(system.n, system.l, p, state_set, noise_set)
    steps = range(0, N, every)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc="SDP checks", unit="step")
    checks = []
    for i in steps:
        P_prev = P0 if i == 0 else res.P[i - 1]
        m = StepMatrices(A=H.A[i][None], Q=H.Q[i][None], C=H.C[i][None], R=H.R[i][None])
        P_pred = predict(np.zeros((1, system.n)), P_prev[None], m)[1][0]
        G = None if H.G is None else H.G[i]
        checks.append(check_step(problem, method, P_pred, H.C[i], H.R[i], G, state_set, noise_set, form, k=i + 1))
    return Verification.from_checks(method, state_set, noise_set, form, checks)
