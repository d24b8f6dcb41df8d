"""The paper's vehicle experiment (Section 5) on our simulator: its settings and estimators.

Each estimator drives its *own* closed loop (plant -> measurement -> estimator -> pure pursuit + PI
-> plant) on identical noise and unknown-input realisations. Defaults, and why:

* ``dt = 0.05 s`` (the paper gives none); ``steps = 1300`` covers both signs of the paper's square
  wave ``d_k = sign(sin(0.005 k)) [a_beta, a_a]`` (half period 628 steps);
* plant: commonroad's single-track model, BMW 320i (not the estimators' kinematic model, as CARLA
  was not); ``plant="kinematic"`` is the matched case;
* estimators: the extended KF/ISE/DRE/DRISE on the CasADi kinematic bicycle (RK4), with the paper's
  ``Q = diag(1, 1, 0.01, 0.001)`` and ``R = diag(0.1, 0.1, 0.01, 0.001)``; ``x_hat_0 = x_0``,
  ``P_0 = R``; heading innovations wrapped;
* measurement noise ``v_k ~ N(0, R)`` (the paper's R); no artificial process noise by default (the
  plant/model mismatch plays that role, as in CARLA): ``process_noise_scale`` injects
  ``w_k ~ N(0, scale Q)``. A 1 m standard deviation per 50 ms step (the paper's Q as real noise)
  makes the car jump, so it is used only as the filters' tuning;
* unknown input amplitude ``(0.05 rad, 1 m/s^2)``: the paper's ``(1 rad, 10 m/s^2)`` cannot be
  driven (a 1 rad slip offset exceeds the 0.79 rad the car reaches at full lock; 10 m/s^2 runs
  away from the controller's range) -- ``d_amplitude=PAPER_D_AMPLITUDE`` applies it anyway;
* DRE and DRISE: ``theta2^x = theta2^v = 1.02``, ``eps = 0.05`` (``K = 1.398``), the settings of
  Wang & Ye's (2022) experiments, which the paper says it follows;
* any other estimator of the library by name (``methods``, :mod:`drise_opt.experiments.estimators`:
  the Wasserstein and KL filters and their unknown-input versions with ``radius`` and
  ``tolerance``, the numerical min-max ``SDP`` filter), on the same linearisation;
* outliers off by default; ``outlier_prob`` adds, per step, ``+-outlier_size`` measurement
  standard deviations to every component (random signs).

RMSE definitions: :mod:`drise_opt.experiments.metrics` (heading error wrapped to ``(-pi, pi]``). The
Monte Carlo over runs is :mod:`drise_opt.experiments.vehicle_run`, its tables and figures
:mod:`drise_opt.experiments.vehicle_report`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .._docs import fill_doc
from ..ambiguity import Contamination, MomentSet
from ..errors import ParameterRangeError
from ..models import kinematic_bicycle
from ..sim.estimators import MeasurementOnlyEstimator
from ..sim.noise import DEFAULT_D_AMPLITUDE, PAPER_D_AMPLITUDE, NoiseRealisation, Outliers, SquareWaveInput
from ..sim.plants import KinematicPlant, SingleTrackPlant
from .estimators import check_methods, check_set_parameters, extended_estimators

__all__ = [
    "PAPER_Q",
    "PAPER_R",
    "PAPER_TABLE",
    "METHODS",
    "EXTRA_METHODS",
    "PLANTS",
    "VehicleExperiment",
    "with_paper_input",
]

PAPER_Q = np.diag([1.0, 1.0, 0.01, 0.001])
PAPER_R = np.diag([0.1, 0.1, 0.01, 0.001])
#: The paper's Table 1: method -> (RMSE(x), RMSE(d)).
PAPER_TABLE = {"DRISE": (14.21, 7.48), "ISE": (29.30, 8.40), "DRE": (47.37, math.nan), "KF": (69.23, math.nan)}
METHODS = ("DRISE", "ISE", "DRE", "KF", "measurement only")
#: Optional rows, not in the paper: DRISE with the Step-2 innovation clipped too (``clip_input``).
EXTRA_METHODS = ("DRISE (clip d)",)
PLANTS = ("single-track", "kinematic")


@fill_doc
@dataclass(frozen=True)
class VehicleExperiment:
    """Settings of the vehicle experiment (module docstring for the defaults).

    Attributes
    ----------
    plant : {"single-track", "kinematic"}
        The simulated vehicle (:data:`PLANTS`).
    dt : float
        Sampling time [s].
    steps : int
        Number of steps (>= 2).
    d_amplitude : tuple of float
        Square-wave unknown-input amplitudes ``(a_beta [rad], a_a [m/s^2])``.
    d_omega : float
        Angular frequency of the square wave per step, ``d_k = sign(sin(d_omega k)) d_amplitude``.
    process_noise_scale : float
        Injected process noise ``w_k ~ N(0, scale Q)`` (0: none).
    outlier_prob, outlier_size : float
        Probability of an outlier per step and its size in measurement standard deviations.
    theta2x, theta2v, eps : float
        The moment-set and contamination settings of DRE and DRISE.
    form : {"paper", "consistent"}
        DRISE's form.
    {radius_tolerance}
    {experiment_methods}
    Q, R : ndarray
        The filters' process- and measurement-noise covariances (the paper's by default).
    """

    plant: str = "single-track"
    dt: float = 0.05
    steps: int = 1300
    d_amplitude: tuple[float, float] = DEFAULT_D_AMPLITUDE
    d_omega: float = 0.005
    process_noise_scale: float = 0.0
    outlier_prob: float = 0.0
    outlier_size: float = 10.0
    theta2x: float = 1.02
    theta2v: float = 1.02
    eps: float = 0.05
    form: str = "paper"
    radius: float = 0.1
    tolerance: float = 0.01
    methods: tuple[str, ...] = METHODS
    Q: np.ndarray = field(default_factory=lambda: PAPER_Q.copy(), repr=False)
    R: np.ndarray = field(default_factory=lambda: PAPER_R.copy(), repr=False)

    def __post_init__(self) -> None:
        if self.plant not in PLANTS:
            raise ParameterRangeError(f"plant must be one of {PLANTS}, got {self.plant!r}")
        if not (isinstance(self.steps, int) and self.steps >= 2):
            raise ParameterRangeError(f"steps must be an integer >= 2, got {self.steps!r}")
        if not self.dt > 0:
            raise ParameterRangeError(f"dt must be > 0, got {self.dt}")
        if not 0.0 <= self.outlier_prob <= 1.0:
            raise ParameterRangeError(f"outlier_prob must be in [0, 1], got {self.outlier_prob}")
        if self.process_noise_scale < 0:
            raise ParameterRangeError(f"process_noise_scale must be >= 0, got {self.process_noise_scale}")
        check_methods(self.methods)
        # the sets validate the thetas, eps, the radius and the tolerance
        MomentSet(theta2=self.theta2x), MomentSet(theta2=self.theta2v), Contamination(self.eps)
        check_set_parameters(self.radius, self.tolerance)

    def estimator_factories(self, x0: np.ndarray, *, jit: bool = False) -> dict[str, Callable[[], object]]:
        """Fresh-estimator factories by method name: the extended filters on the kinematic bicycle
        (:func:`~drise_opt.experiments.estimators.extended_estimators`) and the measurement-only
        baseline.

        Parameters
        ----------
        x0 : ndarray, shape (4,) or (B, 4)
            Initial estimate (``P_0 = R``).
        jit : bool
            Compile the model's fused linearisation (:attr:`CasadiModel.jit`); the same numbers.
        """
        model = kinematic_bicycle(dt=self.dt)
        model.jit = jit
        facs = extended_estimators(self, self.methods, model, self.Q, self.R, x0, self.R.copy(), angle_outputs=[2])
        facs["measurement only"] = MeasurementOnlyEstimator
        return {m: facs[m] for m in self.methods}

    def make_plant(self):
        """A new plant of the configured kind."""
        return SingleTrackPlant() if self.plant == "single-track" else KinematicPlant()

    def draw_noise(self, rng: np.random.Generator) -> NoiseRealisation:
        """One realisation of measurement noise, process noise, outliers and unknown input.

        Parameters
        ----------
        rng : numpy.random.Generator
            The run's random stream.
        """
        outliers = None
        if self.outlier_prob > 0:
            outliers = Outliers(self.outlier_prob, tuple(self.outlier_size * np.sqrt(np.diag(self.R))))
        return NoiseRealisation.draw(
            self.steps,
            rng=rng,
            Qw=self.process_noise_scale * self.Q if self.process_noise_scale > 0 else None,
            Rv=self.R,
            d_fn=SquareWaveInput(amplitude=(self.d_amplitude[0], self.d_amplitude[1]), omega=self.d_omega),
            outliers=outliers,
        )


def with_paper_input(config: VehicleExperiment) -> VehicleExperiment:
    """The same experiment with the paper's unknown-input amplitude (1 rad, 10 m/s^2)."""
    return replace(config, d_amplitude=PAPER_D_AMPLITUDE)
