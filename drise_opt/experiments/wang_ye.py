"""Wang & Ye (2022)'s published benchmark: an external check of our DRE.

The 2-state system of Sayed (2001), used again by Wang & Ye, "Distributionally robust state
estimation for linear systems subject to uncertainty and outlier", IEEE TSP 70 (2022), Section VI
(setup and published numbers: ``papers/NOTES.md`` of the repository, Section 4.2, "Wang & Ye's
benchmark (the external check)")::

    x_{k+1} = F_k x_k + w_k,        F_k = [[0.9802, 0.0196 + alpha Delta_k], [0, 0.9802]],
    y_k     = H x_k + v_k + o_k,    H = [1, -1],

with ``Delta_k ~ U[-1, 1]`` drawn afresh at every step of the *true* system (the filters use the
nominal ``alpha = 0`` model), ``w_k ~ N(0, Q)`` entering through ``G = I`` (so ``Q`` is simply the
process-noise covariance of the state; nothing here is an *unknown input* in the sense of
:class:`~drise_opt.LTVSystem`'s ``G``), ``v_k ~ N(0, R)``, ``x_0 ~ N(0, I)``, ``x_hat_0 = 0``,
``P_0 = I``, ``T = 1000`` steps, and outliers ``o_k``: with probability ``outlier_prob`` per step,
``+-outlier_size`` (random sign, 100 in the paper) is added to ``y_k``.

Time indexing (matched to the estimators' convention, see :mod:`drise_opt.systems`): the filters
start at time 0 with ``(x_hat_0, P_0)``, which is exactly the prior of ``x_0``; step ``k = 1..T``
predicts with ``A_{k-1}`` and updates with ``y_k``. The true transition from ``x_{k-1}`` to ``x_k``
is ``F_{k-1}``, so the matched filter (TMKF) is the Kalman filter whose ``A`` is the *sequence*
``F_0, ..., F_{T-1}`` (entry ``k`` is the matrix at time ``k``), applied to the clean measurements.
It is then the exact MMSE filter of the realised linear-Gaussian system. No measurement is taken
of ``x_0`` (the first one is ``y_1``); Wang & Ye do not say whether they update with a ``y_0``;
with ``T = 1000`` the difference is a transient of a few steps.

The four methods (:func:`estimate`):

``TMKF``
    Kalman filter with the true ``F_k`` and the clean ``y`` (an oracle lower reference).
``KF``
    Kalman filter of the nominal model (``alpha = 0``) on the contaminated ``y``.
``Huber KF``
    :class:`~drise_opt.DRE` with ``theta2^x = theta2^v = 1`` and ``K = 1.4``: the Masreliez-Martin
    Huber Kalman filter (the special case named in NOTES.md).
``DRE``
    :class:`~drise_opt.DRE` with ``theta2^x = theta2^v = 1.02`` and ``eps = 0.05`` (``K = 1.3984``).

Whitening: with one measurement (``l = 1``) ``S_k`` is a positive scalar, and the symmetric root,
the Cholesky factor of ``S^{-1}`` (the DRE authors' code with their erratum, the transpose,
applied) and the range whitener are all
``1 / sqrt(S_k)``, so the three options give the same estimates. We use ``"cholesky"`` to follow the
authors' code; the tests check that the other two agree.

Random numbers: one :func:`numpy.random.default_rng` per episode, and every episode draws the same
variates in the same order whatever ``alpha`` and ``outlier_prob`` are, so that episodes with the
same seed share ``x_0``, ``w``, ``v``, ``Delta`` and the outlier times and signs across the cases
(common random numbers). :class:`WangYeExperiment` (the experiment protocol of
:mod:`drise_opt.experiments.protocol`; :func:`monte_carlo` is its per-method view) gives episode
``i`` the seed :func:`~drise_opt.experiments.protocol.episode_seed` ``(seed, i) = seed + i``, the
convention the published table ``papers/wang_ye_2022/table.md`` was made with.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..ambiguity import Contamination, MomentSet
from ..errors import ParameterRangeError
from ..filters import DRE, Estimator, KalmanFilter
from ..systems import LTVSystem
from .protocol import ExperimentRun, episode_seed, rmse, run_ids

__all__ = [
    "CASES",
    "F_NOMINAL",
    "METHODS",
    "PUBLISHED",
    "Episode",
    "H",
    "Q",
    "R",
    "WangYeCase",
    "WangYeConfig",
    "WangYeExperiment",
    "episode_rmse",
    "estimate",
    "monte_carlo",
    "nominal_system",
    "simulate_episode",
    "summary",
    "true_system",
]

F_NOMINAL = np.array([[0.9802, 0.0196], [0.0, 0.9802]])  #: F_k with alpha = 0
H = np.array([[1.0, -1.0]])  #: measurement matrix
Q = np.array([[1.9608, 0.0195], [0.0195, 1.9605]])  #: process-noise covariance (G = I)
R = np.array([[1.0]])  #: measurement-noise covariance
for _M in (F_NOMINAL, H, Q, R):
    _M.setflags(write=False)
del _M

METHODS = ("TMKF", "KF", "Huber KF", "DRE")


@dataclass(frozen=True)
class WangYeCase:
    """One row of Wang & Ye's table: the model uncertainty ``alpha`` and the outlier probability."""

    name: str
    alpha: float
    outlier_prob: float


#: The three cases of Wang & Ye's comparison (NOTES.md).
CASES: dict[str, WangYeCase] = {
    "alpha=1, no outliers": WangYeCase("alpha=1, no outliers", 1.0, 0.0),
    "alpha=0, 5% outliers": WangYeCase("alpha=0, 5% outliers", 0.0, 0.05),
    "alpha=1, 5% outliers": WangYeCase("alpha=1, 5% outliers", 1.0, 0.05),
}

#: Wang & Ye's published RMSEs (single episodes, NOTES.md), by case and method.
PUBLISHED: dict[str, dict[str, float]] = {
    "alpha=1, no outliers": {"TMKF": 3.25, "KF": 14.52, "Huber KF": 14.74, "DRE": 9.91},
    "alpha=0, 5% outliers": {"TMKF": 7.64, "KF": 16.14, "Huber KF": 7.70, "DRE": 8.19},
    "alpha=1, 5% outliers": {"TMKF": 3.23, "KF": 21.04, "Huber KF": 16.14, "DRE": 11.72},
}


@dataclass(frozen=True)
class Episode:
    """One simulated episode (arrays are read-only copies).

    Attributes
    ----------
    X : ndarray, shape (T, 2)
        Row ``i`` is ``x_{i+1}``.
    Y : ndarray, shape (T, 1)
        Row ``i`` is ``y_{i+1}`` with outliers.
    Y_clean : ndarray, shape (T, 1)
        Row ``i`` is ``y_{i+1}`` without outliers (what the TMKF sees).
    F : ndarray, shape (T, 2, 2)
        Entry ``k`` is the true ``F_k`` (the transition from ``x_k`` to ``x_{k+1}``).
    x0 : ndarray, shape (2,)
        The true initial state.
    outliers : ndarray of bool, shape (T,)
        Entry ``i`` tells whether ``y_{i+1}`` carries an outlier.
    seed, alpha, outlier_prob, outlier_size
        The arguments that produced the episode.
    """

    X: np.ndarray
    Y: np.ndarray
    Y_clean: np.ndarray
    F: np.ndarray
    x0: np.ndarray
    outliers: np.ndarray
    seed: int
    alpha: float
    outlier_prob: float
    outlier_size: float

    @property
    def T(self) -> int:
        """Number of steps."""
        return self.X.shape[0]


def _check_real(
    name: str, value: object, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterRangeError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterRangeError(f"{name} must be finite, got {v}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ParameterRangeError(f"{name} must be {'>' if lo_open else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise ParameterRangeError(f"{name} must be <= {hi}, got {v}")
    return v


def _check_count(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterRangeError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def nominal_system() -> LTVSystem:
    """The filters' model: ``F`` with ``alpha = 0``, ``H``, ``Q``, ``R`` (no unknown input)."""
    return LTVSystem(A=F_NOMINAL, C=H, Q=Q, R=R)


def true_system(episode: Episode) -> LTVSystem:
    """The realised system of an episode: ``A`` is the sequence ``F_0, ..., F_{T-1}``.

    Step ``k`` of a filter on this system predicts with ``A_{k-1} = F_{k-1}``, the true transition
    from ``x_{k-1}`` to ``x_k``; this is what makes the Kalman filter on it the matched filter.
    """
    if not isinstance(episode, Episode):
        raise TypeError(f"episode must be an Episode, got {type(episode).__name__}")
    return LTVSystem(A=episode.F, C=H, Q=Q, R=R)


def simulate_episode(
    seed: int,
    *,
    alpha: float = 1.0,
    outlier_prob: float = 0.0,
    T: int = 1000,
    outlier_size: float = 100.0,
) -> Episode:
    """Simulate one episode of Wang & Ye's benchmark (a pure function of its arguments).

    Parameters
    ----------
    seed : int
        Seed of :func:`numpy.random.default_rng` (>= 0).
    alpha : float
        Size of the model uncertainty, ``>= 0`` (Wang & Ye: 0 or 1).
    outlier_prob : float
        Probability per step of an outlier, in ``[0, 1]`` (Wang & Ye: 0 or 0.05).
    T : int
        Number of steps (``>= 1``; Wang & Ye: 1000).
    outlier_size : float
        Magnitude of an outlier, ``>= 0`` (Wang & Ye: 100); its sign is random.

    Returns
    -------
    Episode

    Raises
    ------
    ParameterRangeError
        When an argument is outside the range above (the message names it).

    Notes
    -----
    The variates are drawn in a fixed order (``x_0``, ``Delta``, ``w``, ``v``, outlier times,
    outlier signs) and always all of them, so the same seed gives the same noise in every case.

    Examples
    --------
    >>> ep = simulate_episode(0, alpha=1.0, outlier_prob=0.05, T=5)
    >>> ep.X.shape, ep.Y.shape, ep.F.shape
    ((5, 2), (5, 1), (5, 2, 2))
    >>> bool(abs(ep.F[0, 0, 1] - 0.0196) <= 1.0)
    True
    """
    seed = _check_count("seed", seed, 0)
    alpha = _check_real("alpha", alpha, lo=0.0)
    outlier_prob = _check_real("outlier_prob", outlier_prob, lo=0.0, hi=1.0)
    T = _check_count("T", T, 1)
    outlier_size = _check_real("outlier_size", outlier_size, lo=0.0)

    rng = np.random.default_rng(seed)
    x0 = rng.standard_normal(2)  # x_0 ~ N(0, I)
    delta = rng.uniform(-1.0, 1.0, size=T)  # Delta_0 .. Delta_{T-1}
    W = rng.standard_normal((T, 2)) @ np.linalg.cholesky(Q).T  # w_0 .. w_{T-1} ~ N(0, Q)
    V = rng.standard_normal((T, 1)) * math.sqrt(R[0, 0])  # v_1 .. v_T ~ N(0, R)
    hit = rng.random(T) < outlier_prob
    sign = np.where(rng.random(T) < 0.5, -1.0, 1.0)

    F = np.broadcast_to(F_NOMINAL, (T, 2, 2)).copy()
    F[:, 0, 1] += alpha * delta
    X = np.empty((T, 2))
    x = x0
    for k in range(T):
        x = F[k] @ x + W[k]  # x_{k+1}
        X[k] = x
    Y_clean = X @ H.T + V
    Y = Y_clean + (hit * sign * outlier_size)[:, None]
    arrays = [X, Y, Y_clean, F, x0, hit]
    for a in arrays:
        a.setflags(write=False)
    return Episode(X, Y, Y_clean, F, x0, hit, seed, alpha, outlier_prob, outlier_size)


def _filters(episode: Episode, whitening: str) -> dict[str, tuple[Estimator, np.ndarray]]:
    """The four methods of the comparison as ``name -> (estimator, measurements)``."""
    nominal = nominal_system()
    x0, P0 = np.zeros(2), np.eye(2)
    huber = DRE(
        nominal, x0, P0, MomentSet(theta2=1.0), MomentSet(theta2=1.0), Contamination(K=1.4), whitening=whitening
    )
    dre = DRE(
        nominal, x0, P0, MomentSet(theta2=1.02), MomentSet(theta2=1.02), Contamination(eps=0.05), whitening=whitening
    )
    return {
        "TMKF": (KalmanFilter(true_system(episode), x0, P0), episode.Y_clean),
        "KF": (KalmanFilter(nominal, x0, P0), episode.Y),
        "Huber KF": (huber, episode.Y),
        "DRE": (dre, episode.Y),
    }


def estimate(
    episode: Episode, *, whitening: str = "cholesky", methods: tuple[str, ...] = METHODS
) -> dict[str, np.ndarray]:
    """Run the methods of Wang & Ye's comparison on one episode.

    Parameters
    ----------
    episode : Episode
    whitening : {"cholesky", "symmetric", "range"}
        Passed to :class:`~drise_opt.DRE` (identical results here since ``l = 1``).
    methods : tuple of str
        A subset of :data:`METHODS`.

    Returns
    -------
    dict
        ``method -> X_hat`` of shape (T, 2), row ``i`` being ``x_hat_{i+1}``.
    """
    if not isinstance(episode, Episode):
        raise TypeError(f"episode must be an Episode, got {type(episode).__name__}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ParameterRangeError(f"methods must be a non-empty subset of {METHODS}, got {methods!r}")
    filt = _filters(episode, whitening)
    out: dict[str, np.ndarray] = {}
    for m in methods:
        est, Y = filt[m]
        x = est.run(Y).x
        assert x is not None  # run() keeps x by default
        out[m] = x
    return out


def episode_rmse(
    episode: Episode, *, whitening: str = "cholesky", methods: tuple[str, ...] = METHODS
) -> dict[str, float]:
    """RMSE ``sqrt(mean_{k=1..T} ||x_k - x_hat_k||^2)`` of each method on one episode (Wang & Ye)."""
    est = estimate(episode, whitening=whitening, methods=methods)
    return {m: float(rmse(episode.X - Xh)) for m, Xh in est.items()}


@dataclass(frozen=True)
class WangYeConfig:
    """Settings of one case of Wang & Ye's benchmark (the experiment's config).

    Attributes
    ----------
    alpha : float
        Model uncertainty (Wang & Ye: 0 or 1).
    outlier_prob : float
        Outlier probability per step (0 or 0.05).
    T : int
        Steps per episode (1000).
    outlier_size : float
        Outlier magnitude (100).
    whitening : str
        DRE's whitening (identical results here, ``l = 1``).
    methods : tuple of str
        A subset of :data:`METHODS`.
    """

    alpha: float = 1.0
    outlier_prob: float = 0.0
    T: int = 1000
    outlier_size: float = 100.0
    whitening: str = "cholesky"
    methods: tuple[str, ...] = METHODS

    def __post_init__(self) -> None:
        _check_real("alpha", self.alpha, lo=0.0)
        _check_real("outlier_prob", self.outlier_prob, lo=0.0, hi=1.0)
        _check_count("T", self.T, 1)
        _check_real("outlier_size", self.outlier_size, lo=0.0)
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or not self.methods:
            raise ParameterRangeError(f"methods must be a non-empty subset of {METHODS}, got {self.methods!r}")

    @classmethod
    def from_case(cls, case: WangYeCase | str, **settings: Any) -> WangYeConfig:
        """The config of one of :data:`CASES` (a case or its key), with further ``settings``.

        Parameters
        ----------
        case : WangYeCase or str
            A case, or a key of :data:`CASES`.
        **settings
            Other fields (``T``, ``whitening``, ``methods``, ...).
        """
        if isinstance(case, str):
            if case not in CASES:
                raise ParameterRangeError(f"case must be one of {list(CASES)}, got {case!r}")
            case = CASES[case]
        if not isinstance(case, WangYeCase):
            raise TypeError(f"case must be a WangYeCase or a key of CASES, got {type(case).__name__}")
        return cls(alpha=case.alpha, outlier_prob=case.outlier_prob, **settings)


@dataclass(frozen=True)
class WangYeExperiment:
    """Wang & Ye's benchmark under the experiment protocol: one row per episode x method.

    Episode ``r`` is :func:`simulate_episode` with seed ``episode_seed(seed, r) = seed + r``
    (module docstring); ``rmse_x`` is :func:`episode_rmse`, ``rmse_d`` NaN (no unknown input).

    Parameters
    ----------
    name : str
        The experiment's name in sweep tables and configs.
    """

    name: str = "wang-ye"

    def default_config(self) -> WangYeConfig:
        """The case alpha = 1 without outliers."""
        return WangYeConfig()

    def run(self, config: WangYeConfig, runs: Iterable[int], seed: int, *, progress: bool = False) -> Any:
        """Per-episode RMSEs as a table (:data:`~drise_opt.experiments.protocol.RUN_COLUMNS`).

        Parameters
        ----------
        config : WangYeConfig
            The case and settings.
        runs : iterable of int
            Episode indices.
        seed : int
            Master seed (>= 0).
        progress : bool
            Show a tqdm progress bar.
        """
        import pandas as pd

        seed = _check_count("seed", seed, 0)
        it: Any = [int(r) for r in runs]
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(it, desc=f"alpha={config.alpha:g}, outliers={config.outlier_prob:g}", unit="episode")
        rows = []
        for r in it:
            ep = simulate_episode(
                episode_seed(seed, r),
                alpha=config.alpha,
                outlier_prob=config.outlier_prob,
                T=config.T,
                outlier_size=config.outlier_size,
            )
            for m, v in episode_rmse(ep, whitening=config.whitening, methods=config.methods).items():
                rows.append(dict(run=r, method=m, rmse_x=v, rmse_d=np.nan, failed=False, reason=""))
        return pd.DataFrame(rows)

    def run_experiment(self, config: WangYeConfig, *, runs: Any, seed: int, progress: bool = False) -> ExperimentRun:
        """:meth:`run` over ``runs`` (a count or episode indices) as an :class:`ExperimentRun`.

        Parameters
        ----------
        config : WangYeConfig
            The case and settings.
        runs : int or iterable of int
            Number of episodes or their indices.
        seed : int
            Master seed.
        progress : bool
            Show a progress bar.
        """
        return ExperimentRun(self.name, config, int(seed), self.run(config, run_ids(runs), seed, progress=progress))


def monte_carlo(
    case: WangYeCase | str,
    episodes: int = 200,
    *,
    seed: int = 0,
    T: int = 1000,
    whitening: str = "cholesky",
    methods: tuple[str, ...] = METHODS,
    progress: bool = False,
) -> dict[str, np.ndarray]:
    """RMSE of each method over seeded episodes of one case (:class:`WangYeExperiment`, by method).

    Parameters
    ----------
    case : WangYeCase or str
        A case, or a key of :data:`CASES`.
    episodes : int
        Number of episodes (>= 1); episode ``i`` uses seed ``seed + i``.
    seed : int
        First seed (>= 0).
    T : int
        Steps per episode.
    whitening, methods
        As for :func:`estimate`.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    dict
        ``method -> ndarray`` of shape (episodes,), the per-episode RMSEs.
    """
    config = WangYeConfig.from_case(case, T=T, whitening=whitening, methods=tuple(methods))
    episodes = _check_count("episodes", episodes, 1)
    res = WangYeExperiment().run_experiment(config, runs=episodes, seed=seed, progress=progress)
    return {m: res.metric(m) for m in config.methods}


def summary(results: Mapping[str, np.ndarray]) -> dict[str, tuple[float, float, float]]:
    """``method -> (median, 25th percentile, 75th percentile)`` of per-episode RMSEs.

    Parameters
    ----------
    results : mapping
        ``method -> per-episode RMSEs`` (:func:`monte_carlo`).
    """
    quartiles = {m: [float(q) for q in np.percentile(v, [50, 25, 75])] for m, v in results.items()}
    return {m: (med, lo, hi) for m, (med, lo, hi) in quartiles.items()}
