"""Plants of the closed-loop simulator: the "real vehicle" that replaces CARLA.

Every plant works in its own state coordinates (``n_state``) and maps them to the ESTIMATOR's
coordinates ``[p_x, p_y, psi, v]`` (centre-of-gravity position [m], yaw angle [rad], speed [m/s]).
The applied control is ``u = [beta, a]`` (kinematic slip angle at the centre of gravity [rad],
longitudinal acceleration [m/s^2]) and already includes the unknown input: the plant is stepped with
``u_k + d_k``. A plant holds no state: :meth:`Plant.step` is a pure function of ``(x, u, dt)``.

* :class:`KinematicPlant` -- the paper's kinematic bicycle (the *matched* case).
* :class:`SingleTrackPlant` -- commonroad's single-track model with linear tyres, load transfer and
  actuator limits, BMW 320i parameters (the DEFAULT plant; the estimator's model is then wrong).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from .._validate import nonnegative, positive, positive_int
from ..errors import DimensionError, NumericalError, ParameterRangeError
from ._checks import vector
from .vehicle import L_F, L_R, steering_from_slip, vehicle2_parameters

__all__ = [
    "Plant",
    "kinematic_rhs",
    "KinematicPlant",
    "SingleTrackPlant",
    "SteeringSaturation",
    "SOLVE_IVP_METHODS",
]

#: Integrators accepted by the plants: scipy's ``solve_ivp`` methods, or ``"RK4"`` (own fixed step).
SOLVE_IVP_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


@runtime_checkable
class Plant(Protocol):
    """What :func:`drise_opt.sim.closed_loop.simulate` needs from a plant.

    Attributes
    ----------
    n_state : int
        Dimension of the plant's own state.
    """

    n_state: int

    def reset(self, x0: ArrayLike) -> np.ndarray:
        """Initial plant state, shape (n_state,).

        Parameters
        ----------
        x0 : array_like, shape (4,) or (n_state,)
            Estimator coordinates ``[p_x, p_y, psi, v]``, or a full plant state (returned as a
            copy).
        """

    def step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Plant state after ``dt`` seconds with ``u`` held constant.

        Parameters
        ----------
        x : ndarray, shape (n_state,)
            Plant state at the start of the step.
        u : ndarray, shape (2,)
            Applied ``[beta, a]`` [rad, m/s^2], the known control plus the unknown input ``u + d``.
        dt : float
            Step length [s], ``> 0``.
        """

    def to_estimator(self, x: np.ndarray) -> np.ndarray:
        """Estimator coordinates ``[p_x, p_y, psi, v]``, shape (4,), of a plant state.

        Parameters
        ----------
        x : ndarray, shape (n_state,)
            Plant state.
        """

    def add_process_noise(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Plant state with the process noise ``w`` added.

        Parameters
        ----------
        x : ndarray, shape (n_state,)
            Plant state.
        w : ndarray, shape (4,)
            Noise in estimator coordinates ``[p_x, p_y, psi, v]``.
        """


def _check_method(method: str) -> str:
    if method not in SOLVE_IVP_METHODS and method not in ("RK4", "casadi"):
        raise ParameterRangeError(f"method must be one of {SOLVE_IVP_METHODS + ('RK4', 'casadi')}, got {method!r}")
    return method


def _check_integrator(plant: Any) -> None:
    """The integration options both plants take: ``method``, ``rtol``, ``atol``, ``rk4_substeps``."""
    _check_method(plant.method)
    positive("rtol", plant.rtol)
    positive("atol", plant.atol)
    positive_int("rk4_substeps", plant.rk4_substeps)


def _casadi_step(plant: Any, kind: str, x: np.ndarray, u: np.ndarray, dt: float, **kwargs: Any) -> np.ndarray:
    """One vehicle through :class:`~drise_opt.sim.batch_plant.BatchPlant` (``method="casadi"``)."""
    from .batch_plant import shared_plant

    core = shared_plant(kind, substeps=plant.rk4_substeps, **kwargs)
    x_next, failed = core.step(x[None], u[None], dt)
    if failed[0]:
        raise NumericalError(str(failed[0]))
    return x_next[0]


def _rk4(f, x: np.ndarray, h: float, n: int) -> np.ndarray:
    """``n`` classical Runge-Kutta steps of size ``h`` for the autonomous ODE ``x' = f(x)``."""
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _integrate(f, x: np.ndarray, dt: float, method: str, rtol: float, atol: float, n_rk4: int):
    """Integrate ``x' = f(x)`` over ``[0, dt]``; raise :class:`NumericalError` on failure."""
    try:
        if method == "RK4":
            x_next = _rk4(f, x, dt / n_rk4, n_rk4)
        else:
            sol = solve_ivp(lambda t, z: f(z), (0.0, dt), x, method=method, rtol=rtol, atol=atol, max_step=dt)
            if sol.status != 0:
                raise NumericalError(f"solve_ivp ({method}) failed over one step: {sol.message}")
            x_next = sol.y[:, -1]
    except (ValueError, OverflowError, ZeroDivisionError) as exc:  # e.g. math.cos(inf)
        raise NumericalError(f"plant dynamics failed while integrating from {x} ({type(exc).__name__}: {exc})") from exc
    if not np.all(np.isfinite(x_next)):
        raise NumericalError(f"plant state became non-finite: {x_next}")
    return x_next


def kinematic_rhs(x: np.ndarray, u: np.ndarray, l_r: float) -> np.ndarray:
    """Right-hand side of the paper's kinematic bicycle at the centre of gravity.

    ``p_x' = v cos(psi + beta)``, ``p_y' = v sin(psi + beta)``, ``psi' = (v / l_r) sin(beta)``,
    ``v' = a``.

    Parameters
    ----------
    x : ndarray, shape (4,)
        ``[p_x, p_y, psi, v]``.
    u : ndarray, shape (2,)
        ``[beta, a]`` (including the unknown input).
    l_r : float
        Centre of gravity to rear axle [m].

    Returns
    -------
    ndarray, shape (4,)
    """
    _, _, psi, v = x
    beta, a = u
    return np.array([v * math.cos(psi + beta), v * math.sin(psi + beta), v / l_r * math.sin(beta), a])


@dataclass(frozen=True)
class KinematicPlant:
    """The paper's kinematic bicycle, integrated exactly (to ``rtol``) over each step.

    The state *is* the estimator's state ``[p_x, p_y, psi, v]`` (``n_state = 4``). No actuator is
    saturated: any ``beta`` and ``a`` are applied as given (the speed may become negative).

    Parameters
    ----------
    l_f, l_r : float
        Centre of gravity to front / rear axle [m]; default BMW 320i. ``l_f`` does not enter the
        dynamics (only the controller's steering geometry) and is kept for symmetry.
    method : str
        ``solve_ivp`` method (``max_step = dt``), ``"RK4"`` (fixed step, ``rk4_substeps`` per dt) or
        ``"casadi"`` (the CasADi RK4 of :class:`~drise_opt.sim.batch_plant.BatchPlant`, ``rk4_substeps``
        per dt: the batched closed loop's plant, one vehicle at a time).
    rtol, atol : float
        ``solve_ivp`` tolerances.
    rk4_substeps : int
        Sub-steps per ``dt`` for ``method="RK4"`` and ``"casadi"``.

    Examples
    --------
    >>> plant = KinematicPlant()
    >>> x = plant.step(plant.reset([0.0, 0.0, 0.0, 10.0]), np.zeros(2), 0.1)
    >>> np.round(x, 9).tolist()
    [1.0, 0.0, 0.0, 10.0]
    """

    l_f: float = L_F
    l_r: float = L_R
    method: str = "RK45"
    rtol: float = 1e-8
    atol: float = 1e-10
    rk4_substeps: int = 4
    n_state: int = field(default=4, init=False)

    def __post_init__(self) -> None:
        nonnegative("l_f", self.l_f)
        positive("l_r", self.l_r)
        _check_integrator(self)

    def reset(self, x0: ArrayLike) -> np.ndarray:
        """Initial state: a float copy of ``x0``.

        Parameters
        ----------
        x0 : array_like, shape (4,)
            ``[p_x, p_y, psi, v]`` [m, m, rad, m/s], finite.
        """
        return vector("x0", x0, 4).copy()

    def step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """State after ``dt`` with ``u`` held constant (zero-order hold).

        Parameters
        ----------
        x : ndarray, shape (4,)
            ``[p_x, p_y, psi, v]`` at the start of the step.
        u : ndarray, shape (2,)
            ``[beta, a]`` [rad, m/s^2], including the unknown input.
        dt : float
            Step length [s], ``> 0``.

        Returns
        -------
        ndarray, shape (4,)

        Raises
        ------
        NumericalError
            If the integration fails or the state becomes non-finite.
        """
        x = vector("x", x, 4)
        u = vector("u", u, 2)
        dt = positive("dt", dt)
        l_r = float(self.l_r)
        if self.method == "casadi":
            return _casadi_step(self, "kinematic", x, u, dt, l_r=l_r)
        return _integrate(
            lambda z: kinematic_rhs(z, u, l_r),
            x,
            dt,
            self.method,
            self.rtol,
            self.atol,
            self.rk4_substeps,
        )

    def to_estimator(self, x: np.ndarray) -> np.ndarray:
        """Identity map (the plant state is already ``[p_x, p_y, psi, v]``), returned as a copy.

        Parameters
        ----------
        x : ndarray, shape (4,)
            Plant state.
        """
        return vector("x", x, 4).copy()

    def add_process_noise(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``x + w``.

        Parameters
        ----------
        x : ndarray, shape (4,)
            Plant state ``[p_x, p_y, psi, v]``.
        w : ndarray, shape (4,)
            Process noise in the same coordinates.
        """
        return vector("x", x, 4) + vector("w", w, 4)


class SteeringSaturation(NamedTuple):
    """How :class:`SingleTrackPlant` saturates a command at a state (for diagnostics).

    All angles in rad, rates in rad/s, accelerations in m/s^2; the steps are those of the class
    docstring of :class:`SingleTrackPlant`.

    Attributes
    ----------
    delta_request : float
        Steering angle that realises the commanded ``beta``, before clipping (step 1).
    delta_command : float
        ``delta_request`` clipped to the steering-angle limits (step 2).
    rate_request : float
        Servo rate ``k_delta * (delta_command - delta)`` at the plant's steering angle ``delta``.
    rate_applied : float
        The rate after the servo's rate limits and commonroad's steering constraints (steps 3-4).
    accel_request : float
        The commanded longitudinal acceleration.
    accel_applied : float
        After commonroad's acceleration constraints at this speed and, without ``allow_reverse``,
        the stop rule (steps 4-5).
    """

    delta_request: float  #: steering angle that realises the commanded beta, before clipping
    delta_command: float  #: after clipping to the steering-angle limits
    rate_request: float  #: ``k_delta * (delta_command - delta)``
    rate_applied: float  #: after commonroad's steering-rate and steering-angle constraints
    accel_request: float  #: commanded longitudinal acceleration
    accel_applied: float  #: after commonroad's acceleration constraints (at this speed)


@dataclass(frozen=True)
class SingleTrackPlant:
    """commonroad's single-track model (``vehicle_dynamics_st``) driven by ``u = [beta, a]``.

    Plant state (commonroad's order, reference point the CENTRE OF GRAVITY -- the model's docstring
    says "reference point: center of mass" and the position rates are ``v cos(psi + beta)``,
    ``v sin(psi + beta)``)::

        [x, y, delta, v, psi, psi_dot, beta_st]
        0  1  2      3  4    5        6

    ``delta`` front steering angle, ``v`` speed of the centre of gravity (magnitude of its velocity),
    ``psi`` yaw angle, ``psi_dot`` yaw rate, ``beta_st`` the *dynamic* slip angle (it differs from
    the kinematic ``beta`` of the command as soon as the tyres slip). The estimator coordinates are
    ``[x, y, psi, v]`` = state entries ``[0, 1, 4, 3]`` (:meth:`to_estimator`).

    Inputs of commonroad's model are the steering RATE and the longitudinal acceleration. A command
    ``u = [beta, a]`` is held over the step and mapped as follows:

    1. ``delta_req = arctan((l_f + l_r) / l_r * tan(beta))`` with ``l_f = p.a``, ``l_r = p.b``
       (:func:`~drise_opt.sim.vehicle.steering_from_slip`);
    2. SATURATION 1: ``delta_cmd = clip(delta_req, p.steering.min, p.steering.max)``
       (+-1.066 rad for the BMW 320i);
    3. steering servo, evaluated continuously inside the ODE:
       ``rate = clip(k_delta * (delta_cmd - delta), p.steering.v_min, p.steering.v_max)``
       (SATURATION 2: +-0.4 rad/s for the BMW 320i, so large steps in beta take seconds);
    4. commonroad itself then applies ``steering_constraints`` (rate limits; rate set to 0 at the
       angle limits) and ``acceleration_constraints`` (SATURATION 3: ``|a| <= a_max = 11.5``,
       ``a <= a_max v_switch / v`` above ``v_switch = 7.319 m/s`` -- 8.4 m/s^2 at 10 m/s --, and
       ``a = 0`` when pushing beyond ``v_max = 50.8`` or ``v_min = -13.9`` m/s);
    5. SATURATION 4 (``allow_reverse=False``, the default): braking only brings the car to a stop,
       ``a = max(a, 0)`` while ``v <= 0``, and the speed after each step is clamped to ``>= 0``.
       commonroad's dynamic branch is unstable for ``v < -0.1`` m/s (its 1/v terms change sign),
       so reversing under a sustained negative acceleration would blow up; ``allow_reverse=True``
       keeps commonroad's behaviour.

    Below ``|v| < 0.1`` m/s commonroad switches to a kinematic model (centre-of-gravity reference),
    so starting from rest is possible; just above it the dynamic branch is stiff (its lateral
    eigenvalues grow like 1/v, roughly -215/v 1/s for this car), which the adaptive ``RK45`` handles
    and ``"RK4"`` handles by raising its number of sub-steps with 1/v.

    Parameters
    ----------
    params : VehicleParameters
        commonroad vehicle parameters; default parameter set 2 (BMW 320i).
    k_delta : float
        Gain of the steering servo [1/s] (time constant ``1 / k_delta`` while not rate limited).
    method : str
        ``solve_ivp`` method (``max_step = dt``), ``"RK4"`` (own fixed step) or ``"casadi"`` (the
        CasADi RK4 of :class:`~drise_opt.sim.batch_plant.BatchPlant`, the batched closed loop's
        plant, one vehicle at a time; the same rules 1-5 and spin guard).
    rtol, atol : float
        ``solve_ivp`` tolerances.
    rk4_substeps : int
        Minimum sub-steps per ``dt`` for ``"RK4"`` and ``"casadi"``; more are taken when the
        speed-dependent stiffness estimate requires (``h * lambda <= 2``; ``"casadi"`` rounds the
        count up to ``rk4_substeps * 2^j``).
    allow_reverse : bool
        See saturation 4.
    max_yaw_rate : float
        Divergence guard [rad/s]: :meth:`step` raises :class:`~drise_opt.errors.NumericalError`
        when ``|psi_dot|`` exceeds it. With linear tyres a car that spins (e.g. hard braking at
        50 m/s in a corner, which the paper's ``d_k`` produces) has an unbounded yaw rate instead
        of sliding; the guard turns that into an error instead of meaningless numbers.

    Examples
    --------
    >>> plant = SingleTrackPlant()
    >>> x = plant.reset([0.0, 0.0, 0.0, 10.0])
    >>> x.tolist()
    [0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
    >>> np.round(plant.to_estimator(plant.step(x, np.zeros(2), 0.1)), 9).tolist()
    [1.0, 0.0, 0.0, 10.0]
    """

    params: Any = field(default_factory=vehicle2_parameters, repr=False)
    k_delta: float = 20.0
    method: str = "RK45"
    rtol: float = 1e-6
    atol: float = 1e-8
    rk4_substeps: int = 1
    allow_reverse: bool = False
    max_yaw_rate: float = 20.0
    n_state: int = field(default=7, init=False)

    def __post_init__(self) -> None:
        positive("k_delta", self.k_delta)
        _check_integrator(self)
        positive("max_yaw_rate", self.max_yaw_rate)
        for name in ("a", "b", "m", "I_z", "h_s"):
            if not hasattr(self.params, name):
                raise ParameterRangeError(f"params must be commonroad VehicleParameters, missing attribute {name!r}")
        positive("params.b (l_r)", self.params.b)

    # -- geometry -----------------------------------------------------------------------------
    @property
    def l_f(self) -> float:
        """Centre of gravity to front axle [m] (``params.a``)."""
        return float(self.params.a)

    @property
    def l_r(self) -> float:
        """Centre of gravity to rear axle [m] (``params.b``)."""
        return float(self.params.b)

    # -- protocol -----------------------------------------------------------------------------
    def reset(self, x0: ArrayLike) -> np.ndarray:
        """Initial plant state, shape (7,).

        Parameters
        ----------
        x0 : array_like, shape (4,) or (7,)
            ``[p_x, p_y, psi, v]`` gives straight, steady driving ``[p_x, p_y, 0, v, psi, 0, 0]``
            (no steering, yaw rate or slip); shape (7,) is taken as a full commonroad state
            (copied).
        """
        a = np.asarray(x0, dtype=float)
        if a.shape == (7,):
            return vector("x0", a, 7).copy()
        if a.shape != (4,):
            raise DimensionError(f"x0 must have shape (4,) or (7,), got {a.shape}")
        a = vector("x0", a, 4)
        return np.array([a[0], a[1], 0.0, a[3], a[2], 0.0, 0.0])

    def steering_command(self, beta: float) -> float:
        """Steering-angle command [rad] for a slip angle (steps 1 and 2 of the class docstring).

        Parameters
        ----------
        beta : float
            Commanded kinematic slip angle [rad].
        """
        st = self.params.steering
        delta = float(steering_from_slip(beta, self.l_f, self.l_r))
        return min(max(delta, float(st.min)), float(st.max))

    def _rate(self, delta_cmd: float, delta: float) -> float:
        st = self.params.steering
        r = self.k_delta * (delta_cmd - delta)
        return min(max(r, float(st.v_min)), float(st.v_max))

    def _stiffness(self, v: float) -> float:
        """Rough upper estimate of the largest lateral eigenvalue magnitude [1/s] at speed ``v``."""
        p = self.params
        g = 9.81
        mu = float(p.tire.p_dy1)
        c = -float(p.tire.p_ky1) / mu
        v = max(abs(v), 0.1)
        a_beta = mu * c * g / v
        a_yaw = mu * float(p.m) * c * g * float(p.a) * float(p.b) / (v * float(p.I_z))
        return self.k_delta + 2.0 * max(a_beta, a_yaw)

    def step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Plant state after ``dt`` with ``u`` held constant.

        Parameters
        ----------
        x : ndarray, shape (7,)
            commonroad state at the start of the step (class docstring).
        u : ndarray, shape (2,)
            ``[beta, a]`` [rad, m/s^2], including the unknown input; saturated as in steps 1-5.
        dt : float
            Step length [s], ``> 0``.

        Returns
        -------
        ndarray, shape (7,)

        Raises
        ------
        NumericalError
            If the integration fails, the state becomes non-finite or ``|psi_dot|`` exceeds
            ``max_yaw_rate``.
        """
        from vehiclemodels.vehicle_dynamics_st import vehicle_dynamics_st

        x = vector("x", x, 7)
        u = vector("u", u, 2)
        dt = positive("dt", dt)
        if self.method == "casadi":
            return _casadi_step(
                self,
                "single-track",
                x,
                u,
                dt,
                params=self.params,
                k_delta=self.k_delta,
                allow_reverse=self.allow_reverse,
                max_yaw_rate=self.max_yaw_rate,
            )
        delta_cmd = self.steering_command(float(u[0]))
        a_cmd = float(u[1])
        p = self.params

        stop = not self.allow_reverse

        def f(z: np.ndarray) -> np.ndarray:
            a = 0.0 if (stop and a_cmd < 0.0 and z[3] <= 0.0) else a_cmd
            return np.asarray(vehicle_dynamics_st(z, [self._rate(delta_cmd, z[2]), a], p))

        n_rk4 = self.rk4_substeps
        if self.method == "RK4":
            n_rk4 = max(n_rk4, math.ceil(dt * self._stiffness(float(x[3])) / 2.0))
        x_next = _integrate(f, x, dt, self.method, self.rtol, self.atol, n_rk4)
        if stop and x_next[3] < 0.0:
            x_next[3] = 0.0
        if abs(x_next[5]) > self.max_yaw_rate:
            raise NumericalError(
                f"yaw rate {x_next[5]:.3g} rad/s exceeds max_yaw_rate = {self.max_yaw_rate} "
                f"(the vehicle spun out; speed {x_next[3]:.3g} m/s)"
            )
        return x_next

    def to_estimator(self, x: np.ndarray) -> np.ndarray:
        """``[p_x, p_y, psi, v]`` = commonroad state entries ``[0, 1, 4, 3]``, shape (4,).

        Parameters
        ----------
        x : ndarray, shape (7,)
            Plant state.
        """
        x = vector("x", x, 7)
        return x[[0, 1, 4, 3]].copy()

    def add_process_noise(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Add ``w = [w_px, w_py, w_psi, w_v]`` to the state entries ``[0, 1, 4, 3]``.

        Steering angle, yaw rate and dynamic slip angle are left unchanged (the noise acts on the
        estimator's coordinates only, as in the paper's model ``x_{k+1} = f(x_k, u_k + d_k) + w_k``).

        Parameters
        ----------
        x : ndarray, shape (7,)
            Plant state (not modified; a copy is returned).
        w : ndarray, shape (4,)
            Process noise in estimator coordinates.
        """
        x = vector("x", x, 7).copy()
        w = vector("w", w, 4)
        x[[0, 1, 4, 3]] += w
        return x

    # -- diagnostics --------------------------------------------------------------------------
    def saturation(self, x: np.ndarray, u: np.ndarray) -> SteeringSaturation:
        """How a command is saturated at a plant state.

        Parameters
        ----------
        x : ndarray, shape (7,)
            Plant state; its steering angle and speed decide the rate and acceleration limits.
        u : ndarray, shape (2,)
            Command ``[beta, a]`` [rad, m/s^2].

        Returns
        -------
        SteeringSaturation
        """
        from vehiclemodels.utils.acceleration_constraints import acceleration_constraints
        from vehiclemodels.utils.steering_constraints import steering_constraints

        x = vector("x", x, 7)
        u = vector("u", u, 2)
        delta_req = float(steering_from_slip(u[0], self.l_f, self.l_r))
        delta_cmd = self.steering_command(float(u[0]))
        rate_req = self.k_delta * (delta_cmd - float(x[2]))
        rate = steering_constraints(float(x[2]), self._rate(delta_cmd, float(x[2])), self.params.steering)
        acc = acceleration_constraints(float(x[3]), float(u[1]), self.params.longitudinal)
        if not self.allow_reverse and acc < 0.0 and x[3] <= 0.0:
            acc = 0.0
        return SteeringSaturation(delta_req, delta_cmd, rate_req, float(rate), float(u[1]), float(acc))
