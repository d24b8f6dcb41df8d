"""commonroad's single-track model (``vehicle_dynamics_st``) as one CasADi ``SX`` graph, with RK4.

The right-hand side :func:`single_track_rhs_sx` reproduces commonroad-vehicle-models 3.x,
``vehiclemodels.vehicle_dynamics_st(x, u, p)`` (the single-track model of M. Althoff and
G. Wuersching, "CommonRoad: Vehicle Models", 2020), including what that function does to its inputs:

* ``steering_constraints`` (:func:`steering_constraints_sx`): the steering rate is clipped to
  ``[p.steering.v_min, p.steering.v_max]`` and set to 0 when it pushes the steering angle beyond
  ``p.steering.min`` / ``p.steering.max`` (the angle itself is never clipped);
* ``acceleration_constraints`` (:func:`acceleration_constraints_sx`): ``a`` is clipped to
  ``[-a_max, a_pos]`` with ``a_pos = a_max`` up to ``v_switch`` and ``a_max v_switch / v`` above
  it, and set to 0 when it pushes the speed beyond ``v_min`` / ``v_max``;
* the switch to the kinematic single-track model with the centre of gravity as reference
  (``vehicle_dynamics_ks_cog`` plus commonroad's derivatives of yaw rate and slip angle) for
  ``|v| < 0.1`` m/s.

State, commonroad's order and units (reference point: centre of gravity)::

    x = [s_x, s_y, delta, v, psi, psi_dot, beta]
         0    1    2      3  4    5        6

(position [m], front steering angle [rad], speed [m/s], yaw angle [rad], yaw rate [rad/s], slip
angle at the centre of gravity [rad]); input ``u = [v_delta, a_long]`` (steering rate [rad/s],
longitudinal acceleration [m/s^2]). Every branch is written with ``casadi.if_else`` / ``fmin`` /
``fmax``, so the model is one ``SX`` expression, differentiable by CasADi away from the switches.

:class:`SingleTrackModel` wraps it into ``casadi.Function`` objects: the right-hand side, and the
map ``(x, u) -> x_next`` over one sample ``dt`` by ``substeps`` classical RK4 steps with ``u`` held
(zero-order hold). A batch of ``B`` vehicles is evaluated by ``step.map(B)``
(:meth:`SingleTrackModel.step_batch`, ``casadi.Function.map``; serial, or ``"thread"`` with one
chunk per CPU).
Optionally (``steering_servo_gain``) the first input is a steering-angle command and the steering
rate is produced by the servo of :class:`drise_opt.sim.SingleTrackPlant` inside the ODE.

Accuracy and cost (``benchmarks/bench_single_track.py``; figures in ``benchmarks/README.md``). Over
a 65 s run (1,300 samples of 50 ms: smooth steering, 4.8-18.5 m/s, throttle into the engine limit,
full braking, a steering-rate burst beyond its limit), the end position of the RK4 map differs from
``solve_ivp`` (RK45, rtol 1e-8, atol 1e-10, zero-order hold) by 6.1e-4 m with 1 substep, 6.7e-6 m
with 2, 2.2e-7 m with 4 and 6.4e-9 m with 8 (servo run with the plant test's slip commands:
6.9e-4, 1.9e-5, 8.0e-7, 4.0e-8 m). The default, :data:`DEFAULT_SUBSTEPS` = 4, is chosen for the
low-speed stability margin (next paragraph: stable down to 0.97 m/s, against 1.9 m/s with 2),
since every count is far more accurate than the estimators can resolve; one call from Python with
numpy arrays costs about 40 us, 8x less than ``SingleTrackPlant.step`` (``solve_ivp`` RK45,
rtol 1e-6, about 320 us), most of it argument conversion (``step.map`` costs about 8 us per
vehicle).

Warning: fixed-step RK4 is only stable while ``h |lambda| <= 2.78`` (``h = dt / substeps``). The
lateral eigenvalues of the dynamic branch are ``lambda ~ -216 / v`` [1/s] for the BMW 320i, so
at ``dt = 0.05`` s the scheme diverges below roughly ``3.9 / substeps`` m/s unless the lateral
states are exactly zero (a car that starts from rest or brakes to a stop while steering passes
through this range; commonroad's kinematic branch only takes over below 0.1 m/s, where the dynamic
branch's ``lambda`` is about -2,150 1/s); see :meth:`SingleTrackModel.min_stable_speed`.

Notes
-----
Properties of commonroad's model that are reproduced as they are:

* The switch at ``|v| = 0.1`` m/s is discontinuous. Below it, the position and yaw rates use the
  kinematic slip ``arctan(l_r / l tan(delta))``, not the states ``beta`` and ``psi_dot``. Above it,
  even a kinematically consistent state has ``beta' = -36`` rad/s at ``delta = 0.5``, against 0
  just below (``-0.28`` rad/s at ``delta = 0.1``).
* The kinematic branch's ``beta'`` has ``(tan(delta)^2 l_r / l)^2`` in its denominator where the
  derivative of ``arctan(l_r / l tan(delta))`` has ``(tan(delta) l_r / l)^2``: 1 % too large at
  ``delta = 0.2``, 6 % at 0.5.
* The steering-angle limits act only through the rate (set to 0 at the limit), so the angle may
  pass the limit within a step. Fixed-step RK4 with a constant rate into the limit ends up to
  ``h v_max`` beyond it (1.5 mrad with 4 substeps).
* Speeds down to ``v_min = -13.9`` m/s are allowed, but the dynamic branch is unstable in reverse
  (its ``1 / v`` terms change sign).
"""

from __future__ import annotations

import os
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from .._validate import positive, positive_int
from ..errors import DimensionError, ParameterRangeError
from .discretization import discretize

__all__ = [
    "DEFAULT_SUBSTEPS",
    "LOW_SPEED_SWITCH",
    "SINGLE_TRACK_STATES",
    "SINGLE_TRACK_INPUTS",
    "SingleTrackModel",
    "single_track_rhs_sx",
    "steering_constraints_sx",
    "acceleration_constraints_sx",
    "commonroad_vehicle2",
]

#: RK4 substeps per sample in :class:`SingleTrackModel` (module docstring for the study).
DEFAULT_SUBSTEPS: int = 4
#: Speed [m/s] below which (``|v| < 0.1``, strictly) commonroad uses the kinematic model.
LOW_SPEED_SWITCH: float = 0.1
#: State names, commonroad's order.
SINGLE_TRACK_STATES: tuple[str, ...] = ("s_x", "s_y", "delta", "v", "psi", "psi_dot", "beta")
#: Input names of commonroad's model.
SINGLE_TRACK_INPUTS: tuple[str, ...] = ("v_delta", "a_long")

#: Gravity used by ``vehicle_dynamics_st`` [m/s^2].
_G = 9.81
#: Real stability limit of classical RK4 on ``x' = lambda x`` (``h |lambda| <= 2.785``).
_RK4_STABILITY = 2.785


def commonroad_vehicle2() -> Any:
    """commonroad's parameter set 2 (BMW 320i), ``vehiclemodels.parameters_vehicle2()``.

    Returns
    -------
    vehiclemodels.vehicle_parameters.VehicleParameters
        A fresh object (read from commonroad's YAML files, about 0.1 s).
    """
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    return parameters_vehicle2()


def steering_constraints_sx(delta: ca.SX, v_delta: ca.SX, steering: Any) -> ca.SX:
    """commonroad's ``steering_constraints(steering_angle, steering_velocity, p)`` on SX.

    ``0`` if ``delta <= min`` and ``v_delta <= 0``, or ``delta >= max`` and ``v_delta >= 0``;
    otherwise ``v_delta`` clipped to ``[v_min, v_max]``.

    Parameters
    ----------
    delta, v_delta : casadi.SX (scalar)
        Steering angle [rad] and requested steering rate [rad/s].
    steering : SteeringParameters
        ``p.steering`` (``min``, ``max``, ``v_min``, ``v_max``).

    Returns
    -------
    casadi.SX (scalar)
        The applied steering rate.
    """
    lo, hi = float(steering.min), float(steering.max)
    at_limit = ca.logic_or(ca.logic_and(delta <= lo, v_delta <= 0), ca.logic_and(delta >= hi, v_delta >= 0))
    return ca.if_else(at_limit, 0.0, ca.fmin(ca.fmax(v_delta, float(steering.v_min)), float(steering.v_max)))


def acceleration_constraints_sx(v: ca.SX, a: ca.SX, longitudinal: Any) -> ca.SX:
    """commonroad's ``acceleration_constraints(velocity, acceleration, p)`` on SX.

    ``0`` if ``v <= v_min`` and ``a <= 0``, or ``v >= v_max`` and ``a >= 0``; otherwise ``a``
    clipped to ``[-a_max, a_pos]``, ``a_pos = a_max v_switch / v`` for ``v > v_switch`` (engine power
    limit) and ``a_max`` below.

    Parameters
    ----------
    v, a : casadi.SX (scalar)
        Speed [m/s] and requested longitudinal acceleration [m/s^2].
    longitudinal : LongitudinalParameters
        ``p.longitudinal`` (``v_min``, ``v_max``, ``v_switch``, ``a_max``).

    Returns
    -------
    casadi.SX (scalar)
        The applied acceleration.
    """
    a_max, v_switch = float(longitudinal.a_max), float(longitudinal.v_switch)
    # fmax keeps the unselected branch finite (no 1/0) for the value and its derivatives
    pos_limit = ca.if_else(v > v_switch, a_max * v_switch / ca.fmax(v, v_switch), a_max)
    at_limit = ca.logic_or(
        ca.logic_and(v <= float(longitudinal.v_min), a <= 0),
        ca.logic_and(v >= float(longitudinal.v_max), a >= 0),
    )
    return ca.if_else(at_limit, 0.0, ca.fmax(ca.fmin(a, pos_limit), -a_max))


def single_track_rhs_sx(x: ca.SX, u: ca.SX, params: Any = None) -> ca.SX:
    """Right-hand side of ``vehicle_dynamics_st(x, u, p)`` as a CasADi SX expression.

    The same operations as commonroad's Python function, in the same order (so the two agree to
    rounding): input constraints, then the kinematic branch for ``|v| < 0.1`` and the dynamic
    (linear tyres, load transfer) branch otherwise, joined by ``casadi.if_else``.

    Parameters
    ----------
    x : casadi.SX, shape (7, 1)
        ``[s_x, s_y, delta, v, psi, psi_dot, beta]``.
    u : casadi.SX, shape (2, 1)
        ``[v_delta, a_long]`` before the constraints.
    params : VehicleParameters, optional
        commonroad vehicle parameters; default :func:`commonroad_vehicle2` (BMW 320i).

    Returns
    -------
    casadi.SX, shape (7, 1)
        ``x'``.

    Raises
    ------
    DimensionError
        If ``x`` or ``u`` has the wrong shape.
    """
    p = commonroad_vehicle2() if params is None else params
    _check_params(p)
    if not isinstance(x, ca.SX) or x.shape != (7, 1):
        raise DimensionError(f"x must be a casadi.SX of shape (7, 1), got {getattr(x, 'shape', type(x))}")
    if not isinstance(u, ca.SX) or u.shape != (2, 1):
        raise DimensionError(f"u must be a casadi.SX of shape (2, 1), got {getattr(u, 'shape', type(u))}")

    g = _G
    mu = float(p.tire.p_dy1)
    C_Sf = -float(p.tire.p_ky1) / float(p.tire.p_dy1)
    C_Sr = -float(p.tire.p_ky1) / float(p.tire.p_dy1)
    lf, lr, h, m, I = float(p.a), float(p.b), float(p.h_s), float(p.m), float(p.I_z)
    delta, v, psi, psi_dot, beta = x[2], x[3], x[4], x[5], x[6]

    u0 = steering_constraints_sx(delta, u[0], p.steering)
    u1 = acceleration_constraints_sx(v, u[1], p.longitudinal)

    # kinematic branch, |v| < 0.1: vehicle_dynamics_ks_cog plus commonroad's d_beta and dd_psi.
    # (ks_cog applies both constraints again; they are idempotent, so once is the same.)
    lwb = lf + lr
    beta_ks = ca.atan(ca.tan(delta) * lr / lwb)
    d_beta = (lr * u0) / (lwb * ca.cos(delta) ** 2 * (1 + (ca.tan(delta) ** 2 * lr / lwb) ** 2))
    dd_psi = (
        1
        / lwb
        * (
            u1 * ca.cos(beta) * ca.tan(delta)
            - v * ca.sin(beta) * d_beta * ca.tan(delta)
            + v * ca.cos(beta) * u0 / ca.cos(delta) ** 2
        )
    )
    f_ks = ca.vertcat(
        v * ca.cos(beta_ks + psi),
        v * ca.sin(beta_ks + psi),
        u0,
        u1,
        v * ca.cos(beta_ks) * ca.tan(delta) / lwb,
        dd_psi,
        d_beta,
    )

    # dynamic branch; vd = v wherever the branch is selected (guard keeps 1/v finite elsewhere)
    vd = ca.if_else(ca.fabs(v) < LOW_SPEED_SWITCH, LOW_SPEED_SWITCH, v)
    load_f = g * lr - u1 * h  # normal-force factor, front axle
    load_r = g * lf + u1 * h  # rear axle
    f_dyn = ca.vertcat(
        v * ca.cos(beta + psi),
        v * ca.sin(beta + psi),
        u0,
        u1,
        psi_dot,
        -mu * m / (vd * I * (lr + lf)) * (lf**2 * C_Sf * load_f + lr**2 * C_Sr * load_r) * psi_dot
        + mu * m / (I * (lr + lf)) * (lr * C_Sr * load_r - lf * C_Sf * load_f) * beta
        + mu * m / (I * (lr + lf)) * lf * C_Sf * load_f * delta,
        (mu / (vd**2 * (lr + lf)) * (C_Sr * load_r * lr - C_Sf * load_f * lf) - 1) * psi_dot
        - mu / (vd * (lr + lf)) * (C_Sr * load_r + C_Sf * load_f) * beta
        + mu / (vd * (lr + lf)) * (C_Sf * load_f) * delta,
    )
    return ca.if_else(ca.fabs(v) < LOW_SPEED_SWITCH, f_ks, f_dyn)


class SingleTrackModel:
    """commonroad's single-track model with a fixed-step RK4 map over one sample.

    Parameters
    ----------
    params : VehicleParameters, optional
        commonroad vehicle parameters; default :func:`commonroad_vehicle2` (BMW 320i).
    dt : float
        Sample time [s] of :attr:`step`, ``> 0``; default 0.05.
    substeps : int
        Classical RK4 steps per sample, ``>= 1``; default :data:`DEFAULT_SUBSTEPS`.
    steering_servo_gain : float, optional
        If given (``k > 0`` [1/s]), the first input is a steering-angle COMMAND ``delta_cmd`` and the
        steering rate given to commonroad is ``clip(k (delta_cmd - delta), v_min, v_max)``, evaluated
        continuously inside the ODE (step 3 of :class:`drise_opt.sim.SingleTrackPlant`, which uses
        ``k = 20``). Default ``None``: the input is commonroad's steering rate.

    Attributes
    ----------
    rhs : casadi.Function
        ``(x[7], u[2]) -> (xdot[7])``.
    step : casadi.Function
        ``(x[7], u[2]) -> (x_next[7])``, ``substeps`` RK4 steps of ``dt / substeps``, ``u`` held.

    Notes
    -----
    The plant-level rules of ``SingleTrackPlant`` (the conversion from the slip-angle command,
    braking only to a stop, the clamp ``v >= 0``, the spin guard) are not part of commonroad's model
    and are not applied here.

    Examples
    --------
    >>> import numpy as np
    >>> model = SingleTrackModel()
    >>> x_next = model.step(np.array([0, 0, 0, 10.0, 0, 0, 0]), np.zeros(2))
    >>> np.round(np.asarray(x_next).ravel(), 12).tolist()
    [0.5, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
    """

    def __init__(
        self,
        params: Any = None,
        *,
        dt: float = 0.05,
        substeps: int = DEFAULT_SUBSTEPS,
        steering_servo_gain: float | None = None,
    ) -> None:
        self.params = commonroad_vehicle2() if params is None else params
        _check_params(self.params)
        self.dt = positive("dt", dt)
        self.substeps = positive_int("substeps", substeps)
        self.steering_servo_gain = (
            None if steering_servo_gain is None else positive("steering_servo_gain", steering_servo_gain)
        )

        x = ca.SX.sym("x", 7)
        u = ca.SX.sym("u", 2)
        u_cr = u
        if self.steering_servo_gain is not None:
            st = self.params.steering
            rate = self.steering_servo_gain * (u[0] - x[2])
            u_cr = ca.vertcat(ca.fmin(ca.fmax(rate, float(st.v_min)), float(st.v_max)), u[1])
        self.rhs = ca.Function(
            "single_track_rhs", [x, u], [single_track_rhs_sx(x, u_cr, self.params)], ["x", "u"], ["xdot"]
        )
        d = ca.SX(0, 1)  # no unknown input: discretize's f(x, u, d) ignores it
        x_next = discretize(lambda xs, us, _: self.rhs(xs, us), x, u, d, self.dt, "rk4", self.substeps)
        self.step = ca.Function("single_track_step", [x, u], [x_next], ["x", "u"], ["x_next"])
        self._maps: dict[tuple[str, int, str], ca.Function] = {}

    @property
    def input_names(self) -> tuple[str, str]:
        """``("v_delta", "a_long")``, or ``("delta_cmd", "a_long")`` with the steering servo."""
        return ("v_delta", "a_long") if self.steering_servo_gain is None else ("delta_cmd", "a_long")

    def __repr__(self) -> str:
        return (
            f"SingleTrackModel(dt={self.dt!r}, substeps={self.substeps}, "
            f"steering_servo_gain={self.steering_servo_gain!r})"
        )

    def step_batch(
        self, batch: int, parallelization: str = "serial", max_num_threads: int | None = None
    ) -> ca.Function:
        """:attr:`step` for ``batch`` vehicles at once, ``step.map(batch, parallelization, ...)``.

        Parameters
        ----------
        batch : int
            Number of vehicles ``B >= 1``.
        parallelization : {"serial", "thread", "unroll"}
            ``casadi.Function.map`` evaluation mode. ``"serial"`` (default) is a loop in CasADi's
            virtual machine; ``"thread"`` splits the batch into ``max_num_threads`` chunks run on
            ``std::thread`` s.
        max_num_threads : int, optional
            Only with ``"thread"``: number of chunks; default ``os.cpu_count()``. (CasADi's own
            default for ``map(B, "thread")`` is one thread per evaluation, about 10x slower than
            serial on a 2-core machine.)

        Returns
        -------
        casadi.Function
            ``(X[7, B], U[2, B]) -> (X_next[7, B])``, column ``i`` is ``step(X[:, i], U[:, i])``.
            Cached per ``(batch, parallelization, max_num_threads)``.
        """
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ParameterRangeError(f"batch must be an integer >= 1, got {batch!r}")
        mode = str(parallelization)
        threads = 0
        if mode == "thread":
            threads = int(max_num_threads) if max_num_threads is not None else (os.cpu_count() or 1)
            if threads < 1:
                raise ParameterRangeError(f"max_num_threads must be >= 1, got {max_num_threads!r}")
        key = ("step", int(batch), f"{mode}{threads}")
        if key not in self._maps:
            if len(self._maps) >= 32:
                self._maps.clear()
            if mode == "thread":
                self._maps[key] = self.step.map(int(batch), mode, threads)
            else:
                self._maps[key] = self.step.map(int(batch), mode)
        return self._maps[key]

    def simulate(self, x0: ArrayLike, inputs: ArrayLike) -> np.ndarray:
        """States ``x_0 .. x_T`` under the inputs ``u_0 .. u_{T-1}`` (``step.mapaccum``).

        Parameters
        ----------
        x0 : array_like, shape (7,)
        inputs : array_like, shape (T, 2)
            One input per sample, held over it.

        Returns
        -------
        ndarray, shape (T + 1, 7)
        """
        x0 = np.asarray(x0, dtype=float)
        U = np.asarray(inputs, dtype=float)
        if x0.shape != (7,):
            raise DimensionError(f"x0 must have shape (7,), got {x0.shape}")
        if U.ndim != 2 or U.shape[1] != 2:
            raise DimensionError(f"inputs must have shape (T, 2), got {U.shape}")
        T = U.shape[0]
        if T == 0:
            return x0[None, :].copy()
        key = ("mapaccum", T, "")
        if key not in self._maps:
            if len(self._maps) >= 32:  # bounded, as CasadiModel's map cache
                self._maps.clear()
            self._maps[key] = self.step.mapaccum(T)
        X = np.asarray(self._maps[key](x0, U.T)).T
        return np.vstack([x0, X])

    def min_stable_speed(self) -> float:
        """Speed [m/s] below which the RK4 map is expected to diverge (dynamic branch).

        The lateral sub-system's eigenvalue of largest magnitude is computed at the given speed
        from the Jacobian of :attr:`rhs` (straight driving, ``a = 0``), and the smallest speed with
        ``(dt / substeps) |lambda| <= 2.785`` (RK4's real stability limit) is returned, searched on
        ``[0.1, 50]`` m/s by bisection. Above about 10 m/s the limit is not binding for
        ``dt = 0.05``.
        """
        x, u = ca.SX.sym("x", 7), ca.SX.sym("u", 2)
        jac = ca.Function("j", [x, u], [ca.jacobian(self.rhs(x, u), x)])
        h = self.dt / self.substeps

        def stable(v: float) -> bool:
            J = np.asarray(jac([0, 0, 0, v, 0, 0, 0], [0, 0]))[np.ix_([5, 6], [5, 6])]
            return h * float(np.max(np.abs(np.linalg.eigvals(J)))) <= _RK4_STABILITY

        lo, hi = LOW_SPEED_SWITCH, 50.0
        if stable(lo):
            return lo
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if stable(mid) else (mid, hi)
        return hi


def _check_params(p: Any) -> None:
    for name in ("a", "b", "h_s", "m", "I_z", "tire", "steering", "longitudinal"):
        if not hasattr(p, name):
            raise ParameterRangeError(f"params must be commonroad VehicleParameters, missing attribute {name!r}")
