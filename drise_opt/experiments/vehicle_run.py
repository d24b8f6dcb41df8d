"""The vehicle experiment's Monte Carlo on the batched closed loop, optionally over worker processes.

Run ``r`` draws its realisation from :func:`~drise_opt.experiments.protocol.run_seed` ``(seed, r)``
-- child ``r`` of ``SeedSequence(seed)`` -- shared by all methods (common random numbers, so method
differences are paired). Runs are therefore independent of the batch they are computed in, and any
subset ``runs=range(start, stop)`` can be computed anywhere (a worker process, another machine) and
merged by run index.

The plant is :class:`~drise_opt.sim.batch_plant.BatchPlant` (CasADi RK4, 4 substeps, raised at low
speed); ``SingleTrackPlant(method="casadi", rk4_substeps=4)`` is the same plant for one vehicle (see
:func:`scalar_plant`), the oracle of the batched loop's tests.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import ParameterRangeError
from ..sim.batch_loop import BatchLoopResult, BatchMeasurementOnly, simulate_batch
from ..sim.batch_plant import shared_plant
from ..sim.closed_loop import ClosedLoopResult
from ..sim.controllers import PurePursuitPI
from ..sim.noise import NoiseRealisation
from ..sim.plants import KinematicPlant, SingleTrackPlant
from ..sim.reference import default_reference
from .protocol import ExperimentRun, run_ids, run_seed
from .vehicle import VehicleExperiment

__all__ = [
    "VehicleMonteCarlo",
    "RUN_FIELDS",
    "draw_run_noise",
    "run_experiment",
    "run_table",
    "merge_batches",
    "examples",
    "scalar_plant",
    "PLANT_SUBSTEPS",
]

#: RK4 substeps per sample of the batched plants (the minimum; more at low speed).
PLANT_SUBSTEPS = 4


def draw_run_noise(config: VehicleExperiment, seed: int, run: int) -> NoiseRealisation:
    """Run ``run``'s noise and unknown-input realisation (the same for every method).

    Parameters
    ----------
    config : VehicleExperiment
        The settings.
    seed, run : int
        Master seed and run index (:func:`~drise_opt.experiments.protocol.run_seed`).
    """
    return config.draw_noise(np.random.default_rng(run_seed(seed, run)))


def scalar_plant(config: VehicleExperiment) -> Any:
    """The scalar plant that is the batched plant for one vehicle (for the oracle comparison).

    Parameters
    ----------
    config : VehicleExperiment
        Its ``plant`` names the kind.
    """
    if config.plant == "single-track":
        return SingleTrackPlant(method="casadi", rk4_substeps=PLANT_SUBSTEPS)
    return KinematicPlant(method="casadi", rk4_substeps=PLANT_SUBSTEPS)


def _simulate_chunk(
    config: VehicleExperiment, seed: int, ids: npt.NDArray[np.int_], keep_runs: Sequence[int], progress: bool, jit: bool
) -> BatchLoopResult:
    ref = default_reference()
    x0 = ref.initial_state()
    R = len(ids)
    facs = config.estimator_factories(np.tile(x0, (R, 1)), jit=jit)
    ests = {m: (BatchMeasurementOnly(R) if m == "measurement only" else f()) for m, f in facs.items()}
    plant = shared_plant(config.plant, substeps=PLANT_SUBSTEPS, jit=jit)  # compiled once per process
    noises = [draw_run_noise(config, seed, r) for r in ids]
    return simulate_batch(
        plant,
        PurePursuitPI(dt=config.dt),
        ests,
        reference=ref,
        x0=x0,
        noises=noises,
        dt=config.dt,
        runs=ids,
        x_hat0=x0,
        keep_runs=keep_runs,
        progress=progress,
    )


def merge_batches(parts: Sequence[BatchLoopResult]) -> BatchLoopResult:
    """Concatenate batch results of the same methods along the run axis, sorted by run index.

    Parameters
    ----------
    parts : sequence of BatchLoopResult
        Results of disjoint run ranges.
    """
    if not parts:
        raise ParameterRangeError("nothing to merge")
    methods = parts[0].methods
    if any(p.methods != methods for p in parts):
        raise ParameterRangeError("the parts hold different methods")
    runs = np.concatenate([p.runs for p in parts])
    order = np.argsort(runs, kind="stable")
    if np.unique(runs).size != runs.size:
        raise ParameterRangeError("the parts overlap in their run indices")

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(p, name) for p in parts], axis=1)[:, order]

    ex: dict = {}
    for p in parts:
        ex.update(p.examples)
    return BatchLoopResult(
        methods,
        runs[order],
        parts[0].dt,
        state_rmse=cat("state_rmse"),
        state_components=cat("state_components"),
        input_rmse=cat("input_rmse"),
        input_components=cat("input_components"),
        cross_track_rms=cat("cross_track_rms"),
        failed_step=cat("failed_step"),
        failure=cat("failure"),
        x_error_norm=cat("x_error_norm"),
        d_error_norm=cat("d_error_norm"),
        p_trace=cat("p_trace"),
        examples=ex,
    )


def run_experiment(
    config: VehicleExperiment = VehicleExperiment(),
    runs: int | Iterable[int] = 3,
    seed: int = 0,
    *,
    workers: int = 1,
    keep_runs: Sequence[int] | None = None,
    progress: bool = False,
    jit: bool = True,
) -> ExperimentRun:
    """Monte Carlo of every method's closed loop, all runs and methods in lockstep.

    Parameters
    ----------
    config : VehicleExperiment
        The settings.
    runs : int or iterable of int
        ``R`` (runs ``0..R-1``) or the run indices themselves, e.g. ``range(500, 1000)``.
    seed : int
        Master seed (module docstring).
    workers : int
        Processes to split the runs over (contiguous chunks); 1 computes in this process.
    keep_runs : sequence of int, optional
        Runs whose full trajectories are kept (``extras.examples``); default the first run.
    progress : bool
        Show a progress bar (of the first chunk).
    jit : bool
        Compile the plant (:class:`BatchPlant`) and the estimators' model linearisation
        (:attr:`CasadiModel.jit`) with the C compiler; the same numbers either way.

    Returns
    -------
    ExperimentRun
        ``runs`` is :func:`run_table` of the batch, ``extras`` the
        :class:`~drise_opt.sim.batch_loop.BatchLoopResult` (per-loop arrays and example loops).
    """
    if not isinstance(config, VehicleExperiment):
        raise TypeError(f"config must be a VehicleExperiment, got {type(config).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterRangeError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ParameterRangeError(f"workers must be a positive integer, got {workers!r}")
    ids = run_ids(runs)
    keep = (int(ids[0]),) if keep_runs is None else tuple(int(r) for r in keep_runs)
    n_chunks = min(int(workers), ids.size)
    if n_chunks == 1:
        batch = _simulate_chunk(config, int(seed), ids, keep, progress, jit)
    else:
        chunks = np.array_split(ids, n_chunks)
        with ProcessPoolExecutor(max_workers=n_chunks) as pool:
            futs = [
                pool.submit(_simulate_chunk, config, int(seed), c, keep, progress and i == 0, jit)
                for i, c in enumerate(chunks)
            ]
            batch = merge_batches([f.result() for f in futs])
    return ExperimentRun("vehicle", replace(config, methods=batch.methods), int(seed), run_table(batch), batch)


#: Columns of the vehicle experiment's per-run table (and ``runs.csv``).
RUN_FIELDS = (
    "run",
    "method",
    "rmse_x",
    "rmse_d",
    "rmse_p_x",
    "rmse_p_y",
    "rmse_psi",
    "rmse_v",
    "rmse_d_beta",
    "rmse_d_a",
    "cross_track_rms",
    "failed",
    "failed_step",
    "reason",
)


def run_table(batch: BatchLoopResult) -> Any:
    """One row per run x method (:data:`RUN_FIELDS`, run-major), NaN where a loop failed.

    Parameters
    ----------
    batch : BatchLoopResult
        The batched loop's metrics.
    """
    import pandas as pd

    rows = []
    for r_i, run in enumerate(batch.runs):
        for m_i, m in enumerate(batch.methods):
            comp, dcomp = batch.state_components[m_i, r_i], batch.input_components[m_i, r_i]
            rows.append(
                {
                    "run": int(run),
                    "method": m,
                    "rmse_x": float(batch.state_rmse[m_i, r_i]),
                    "rmse_d": float(batch.input_rmse[m_i, r_i]),
                    **{f"rmse_{c}": float(comp[i]) for i, c in enumerate(("p_x", "p_y", "psi", "v"))},
                    "rmse_d_beta": float(dcomp[0]),
                    "rmse_d_a": float(dcomp[1]),
                    "cross_track_rms": float(batch.cross_track_rms[m_i, r_i]),
                    "failed": bool(batch.failed_step[m_i, r_i] >= 0),
                    "failed_step": int(batch.failed_step[m_i, r_i]),
                    "reason": str(batch.failure[m_i, r_i]),
                }
            )
    return pd.DataFrame(rows, columns=list(RUN_FIELDS))


def examples(result: ExperimentRun) -> dict[str, ClosedLoopResult]:
    """The closed loops of the first kept run, by method (loops that failed are absent).

    Parameters
    ----------
    result : ExperimentRun
        A result of :func:`run_experiment`.
    """
    batch = result.extras
    if batch is None:
        return {}
    first = min((r for (_, r) in batch.examples), default=None)
    return {m: batch.examples[(m, first)] for m in batch.methods if (m, first) in batch.examples}


@dataclass(frozen=True)
class VehicleMonteCarlo:
    """The vehicle experiment under the protocol of :mod:`drise_opt.experiments.protocol`.

    Its config is :class:`~drise_opt.experiments.vehicle.VehicleExperiment` (plant, steps, input
    amplitude, outliers, ``theta2x``, ``theta2v``, ``eps``, methods, ...). Run ``r`` is seeded by
    ``(seed, r)`` only, as in ``drise-opt reproduce``, so a sweep's chunks can go anywhere.

    Parameters
    ----------
    name : str
        The experiment's name in sweep tables and configs.
    """

    name: str = "vehicle"

    def default_config(self) -> VehicleExperiment:
        """The default vehicle experiment."""
        return VehicleExperiment()

    def run(self, config: VehicleExperiment, runs: Iterable[int], seed: int) -> Any:
        """One row per run x method (:data:`RUN_FIELDS`), in this process.

        Parameters
        ----------
        config : VehicleExperiment
            The settings.
        runs : iterable of int
            The run indices.
        seed : int
            Master seed.
        """
        return run_experiment(config, runs=runs, seed=seed, workers=1, keep_runs=()).runs

    def run_experiment(
        self, config: VehicleExperiment, *, runs: int | Iterable[int], seed: int, **options: Any
    ) -> ExperimentRun:
        """:func:`run_experiment` (``options``: ``workers``, ``keep_runs``, ``progress``, ``jit``).

        Parameters
        ----------
        config : VehicleExperiment
            The settings.
        runs : int or iterable of int
            Number of runs or their indices.
        seed : int
            Master seed.
        **options
            Passed on.
        """
        return run_experiment(config, runs=runs, seed=seed, **options)
