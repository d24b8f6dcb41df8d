"""The built-in linear example and its experiment (``drise-opt demo``; sweepable).

A planar constant-velocity target with an unknown acceleration. State ``x = [p_x, p_y, v_x, v_y]``,
all four measured (``C = I``, like the paper's vehicle experiment), sample time ``dt``. The unknown
input ``d`` is an acceleration that enters through ``G`` (a square wave, the shape of the paper's
``d_k``), so ``rank(C G) = p = 2``. Measurements carry Gaussian noise and, optionally, outliers:
with probability ``outlier_prob`` per step and component, ``+-outlier_size`` standard deviations
are added.

:class:`LinearExperiment` runs every method over a batch of runs, run ``r`` drawn from
:func:`~drise_opt.experiments.protocol.run_rng` ``(seed, r)``; RMSE(x) and RMSE(d) are
:func:`~drise_opt.experiments.protocol.rmse` over the run (``x_hat = C^+ y = y`` for the
measurement-only baseline).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._docs import fill_doc
from ..ambiguity import Contamination, MomentSet
from ..errors import ParameterRangeError
from ..filters.drise import FORMS
from ..systems import LTVSystem
from .estimators import check_methods, check_set_parameters, linear_estimators
from .protocol import RUN_COLUMNS, ExperimentRun, rmse, run_ids, run_rng

__all__ = [
    "LinearScenario",
    "LinearExperiment",
    "linear_target",
    "simulate_linear",
    "simulate_linear_batch",
    "estimators",
    "X0",
    "P0",
]

#: The estimators' initial estimate and covariance (the demo's).
X0 = np.zeros(4)
P0 = np.diag([1.0, 1.0, 0.1, 0.1])


@fill_doc
@dataclass(frozen=True)
class LinearScenario:
    """Parameters of the linear example (defaults are the demo's).

    Attributes
    ----------
    dt : float
        Sampling time [s].
    steps : int
        Number of steps N.
    q_pos, q_vel, r_pos, r_vel : float
        Process- and measurement-noise variances of positions and velocities.
    d_amplitude : tuple of float
        Square-wave acceleration amplitudes [m/s^2].
    d_frequency : float
        ``d_k = sign(sin(d_frequency k)) * d_amplitude``.
    outlier_prob, outlier_size : float
        Probability of an outlier per step and its size in measurement standard deviations.
    theta2x, theta2v, eps : float
        The moment-set and contamination settings of DRE and DRISE.
    form : {"paper", "consistent"}
        DRISE's form (``"consistent"``: a PSD ``S_k`` for every theta).
    {radius_tolerance}
    {experiment_methods}
    """

    dt: float = 0.1
    steps: int = 400
    q_pos: float = 1e-4  #: process-noise variance on positions [m^2]
    q_vel: float = 1e-3  #: process-noise variance on velocities [(m/s)^2]
    r_pos: float = 0.25  #: measurement variance of positions [m^2]
    r_vel: float = 0.04  #: measurement variance of velocities [(m/s)^2]
    d_amplitude: tuple[float, float] = (1.0, 2.0)  #: square-wave acceleration [m/s^2]
    d_frequency: float = 0.05  #: d_k = sign(sin(d_frequency k)) * d_amplitude
    outlier_prob: float = 0.03
    outlier_size: float = 15.0  #: in measurement standard deviations
    theta2x: float = 1.05
    theta2v: float = 1.0
    eps: float = 0.05
    form: str = "paper"  #: DRISE's form (``"consistent"``: PSD ``S_k`` for every theta)
    radius: float = 0.1  #: Wasserstein radius (``WKF``, ``W-DRISE``)
    tolerance: float = 0.01  #: KL tolerance (``KLKF``, ``KL-DRISE``)
    #: estimators by name (:mod:`drise_opt.experiments.estimators`) and ``"measurement only"``
    methods: tuple[str, ...] = ("DRISE", "ISE", "DRE", "KF", "measurement only")

    def __post_init__(self) -> None:
        if not self.dt > 0:
            raise ParameterRangeError(f"dt must be > 0, got {self.dt}")
        if not (isinstance(self.steps, int) and self.steps >= 1):
            raise ParameterRangeError(f"steps must be a positive integer, got {self.steps!r}")
        if not 0.0 <= self.outlier_prob <= 1.0:
            raise ParameterRangeError(f"outlier_prob must be in [0, 1], got {self.outlier_prob}")
        if self.form not in FORMS:
            raise ParameterRangeError(f"form must be one of {FORMS}, got {self.form!r}")
        check_methods(self.methods)
        MomentSet(theta2=self.theta2x), MomentSet(theta2=self.theta2v), Contamination(self.eps)
        check_set_parameters(self.radius, self.tolerance)

    def d(self, k: int) -> np.ndarray:
        """Unknown input d_k, shape (2,).

        Parameters
        ----------
        k : int
            Time step.
        """
        return np.sign(np.sin(self.d_frequency * k)) * np.asarray(self.d_amplitude, dtype=float)


def linear_target(sc: LinearScenario = LinearScenario()) -> LTVSystem:
    """The constant-velocity system of :class:`LinearScenario` with unknown acceleration input.

    Parameters
    ----------
    sc : LinearScenario
        Its ``dt`` and noise variances.
    """
    dt = sc.dt
    A = np.eye(4)
    A[0, 2] = A[1, 3] = dt
    G = np.array([[dt**2 / 2, 0.0], [0.0, dt**2 / 2], [dt, 0.0], [0.0, dt]])
    Q = np.diag([sc.q_pos, sc.q_pos, sc.q_vel, sc.q_vel])
    R = np.diag([sc.r_pos, sc.r_pos, sc.r_vel, sc.r_vel])
    return LTVSystem(A=A, C=np.eye(4), Q=Q, R=R, G=G)


def _noise(sc: LinearScenario, rng: np.random.Generator, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One run's process noise ``W`` and measurement noise with outliers ``V`` (N, 4), drawn in this order."""
    N = sc.steps
    W = rng.multivariate_normal(np.zeros(4), Q, size=N)
    V = rng.multivariate_normal(np.zeros(4), R, size=N)
    hit = rng.random((N, 4)) < sc.outlier_prob
    sign = rng.choice([-1.0, 1.0], size=(N, 4))
    return W, V + hit * sign * sc.outlier_size * np.sqrt(np.diag(R))


def _matrices(sc: LinearScenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    H = linear_target(sc).horizon(0, 1)
    assert H.G is not None  # the linear target has an unknown input
    return H.A[0], H.G[0], H.Q[0], H.R[0]


def simulate_linear(sc: LinearScenario, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simulate one run; returns ``X`` (N, 4) = x_1..x_N, ``Y`` (N, 4) = y_1..y_N, ``D`` (N, 2) = d_0..d_{N-1}.

    Parameters
    ----------
    sc : LinearScenario
        The scenario.
    rng : numpy.random.Generator
        The run's generator (:func:`~drise_opt.experiments.protocol.run_rng`).
    """
    A, G, Q, R = _matrices(sc)
    N = sc.steps
    W, V = _noise(sc, rng, Q, R)
    X = np.empty((N, 4))
    D = np.array([sc.d(k) for k in range(N)])
    x = np.zeros(4)
    for k in range(N):
        x = A @ x + G @ D[k] + W[k]
        X[k] = x
    return X, X + V, D


def simulate_linear_batch(
    sc: LinearScenario, rngs: Iterable[np.random.Generator]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`simulate_linear` for many runs at once: ``X``, ``Y`` (B, N, 4) and ``D`` (B, N, 2).

    Each run draws from its own generator exactly as :func:`simulate_linear` does, and the state
    recursion ``x_{k+1} = A x_k + G d_k + w_k`` runs over the whole batch per step, ``A x_k`` as a
    stacked matrix-vector product (the product one run computes; ``X @ A.T`` would round
    differently), so that a batch equals its runs simulated one at a time to the last bit (tested).

    Parameters
    ----------
    sc : LinearScenario
        The scenario.
    rngs : iterable of numpy.random.Generator
        One generator per run (:func:`~drise_opt.experiments.protocol.run_rng`).
    """
    A, G, Q, R = _matrices(sc)
    N = sc.steps
    draws = [_noise(sc, rng, Q, R) for rng in rngs]
    if not draws:
        raise ParameterRangeError("rngs must hold at least one generator (one per run)")
    W = np.stack([w for w, _ in draws])
    V = np.stack([v for _, v in draws])
    D = np.array([sc.d(k) for k in range(N)])
    X = np.empty((len(draws), N, 4))
    x = np.zeros((len(draws), 4))
    for k in range(N):
        x = np.matmul(A, x[:, :, None])[:, :, 0] + G @ D[k] + W[:, k]  # per-run A @ x, as one run computes it
        X[:, k] = x
    return X, X + V, np.broadcast_to(D, (len(draws), *D.shape)).copy()


def estimators(sc: LinearScenario) -> dict[str, Callable]:
    """Factories ``(system, x0, P0) -> Estimator`` of the scenario's methods (but the
    measurement-only baseline), :func:`~drise_opt.experiments.estimators.linear_estimators`.

    Parameters
    ----------
    sc : LinearScenario
        Its ``methods`` and the parameters they read.
    """
    return linear_estimators(sc, sc.methods)


@dataclass(frozen=True)
class LinearExperiment:
    """The built-in linear example as an experiment (module docstring).

    Its config is :class:`LinearScenario` (every field: noise levels, input amplitude, outlier rate
    and size, ``theta2x``, ``theta2v``, ``eps``, ``steps``). The methods (DRISE, ISE, DRE, KF and
    the measurement-only baseline) see the same realisation and run batched over the runs.

    Parameters
    ----------
    name : str
        The experiment's name in sweep tables and configs.
    """

    name: str = "linear"

    def default_config(self) -> LinearScenario:
        """The demo's scenario."""
        return LinearScenario()

    @fill_doc
    def simulate(
        self, config: LinearScenario, runs: Iterable[int], seed: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``X``, ``Y`` (B, N, 4) and ``D`` (B, N, 2) of the runs.

        Parameters
        ----------
        {linear_runs}
        """
        return simulate_linear_batch(config, (run_rng(seed, r) for r in runs))

    @fill_doc
    def run(self, config: LinearScenario, runs: Iterable[int], seed: int) -> Any:
        """One row per run x method: ``rmse_x``, ``rmse_d`` (NaN without input estimate), failure.

        Parameters
        ----------
        {linear_runs}
        """
        import pandas as pd

        ids = [int(r) for r in runs]
        X, Y, D = self.simulate(config, ids, seed)
        system = linear_target(config)
        rows: list[dict[str, Any]] = []
        for name, make in estimators(config).items():
            res = make(system, X0, P0).run(Y, keep=("x", "d"), on_failure="record")
            ex = rmse(res.x - X)
            ed = rmse(res.d - D) if res.d.shape[-1] else np.full(len(ids), np.nan)
            for i, r in enumerate(ids):
                failed = bool(res.failed_step[i] >= 0)
                rows.append(
                    dict(
                        run=r,
                        method=name,
                        rmse_x=np.nan if failed else float(ex[i]),
                        rmse_d=np.nan if failed else float(ed[i]),
                        failed=failed,
                        reason=str(res.failure[i]),
                    )
                )
        if "measurement only" in config.methods:
            meas = rmse(Y - X)  # x_hat = C^+ y = y (C = I)
            rows += [
                dict(run=r, method="measurement only", rmse_x=float(meas[i]), rmse_d=np.nan, failed=False, reason="")
                for i, r in enumerate(ids)
            ]
        order = {m: i for i, m in enumerate(config.methods)}
        table = pd.DataFrame(rows, columns=list(RUN_COLUMNS))
        return table.sort_values(
            ["method", "run"], key=lambda c: c.map(order) if c.name == "method" else c, kind="stable"
        ).reset_index(drop=True)

    def run_experiment(self, config: LinearScenario, *, runs: Any, seed: int) -> ExperimentRun:
        """:meth:`run` over ``runs`` (a count or run indices) as an :class:`ExperimentRun`.

        Parameters
        ----------
        config : LinearScenario
            The scenario.
        runs : int or iterable of int
            Number of runs or their indices.
        seed : int
            Master seed.
        """
        return ExperimentRun(self.name, config, int(seed), self.run(config, run_ids(runs), seed))
