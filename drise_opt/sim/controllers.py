"""Baseline tracking controller of the closed loop: pure pursuit steering and a PI speed loop.

The controller sees only the ESTIMATE ``x_hat = [p_x, p_y, psi, v]`` (centre of gravity) and
outputs the known control ``u = [beta, a]`` of the paper's model (kinematic slip angle [rad],
longitudinal acceleration [m/s^2]). It is a pure function of ``(x_hat, ref, state)``; the only
memory, the path index (progress hint) and the speed integrator, lives in :class:`ControllerState`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .._validate import nonnegative, positive, real
from ..angles import wrap_angle
from ..errors import ParameterRangeError
from ._checks import vector
from .reference import ReferencePath
from .vehicle import L_F, L_R

__all__ = ["ControllerState", "PurePursuitPI", "pure_pursuit_pi"]

#: Steering-angle limit of commonroad's BMW 320i (parameter set 2) [rad].
_DELTA_MAX_BMW = 1.066


class ControllerState(NamedTuple):
    """Memory of :class:`PurePursuitPI` between calls.

    Attributes
    ----------
    index : int or None
        Nearest path sample at the previous call, the next projection's ``hint``; ``None``
        (default) before the first call: then the whole path is searched.
    integral : float
        Integral of the speed error ``I`` [m]; default 0.
    lateral_integral : float
        Integral of the cross-track error ``J`` [m s]; default 0.
    """

    index: int | None = None  # type: ignore[assignment]  # a field named like tuple.index (public API)
    integral: float = 0.0
    lateral_integral: float = 0.0


@dataclass(frozen=True)
class PurePursuitPI:
    """Pure pursuit (rear-axle geometry) for steering, PI on speed; call it as ``ctrl(x_hat, ref, state)``.

    Steering. From the estimated centre of gravity ``p`` and heading ``psi`` the rear axle is
    ``r = p - l_r [cos psi, sin psi]``. The target is the path point at arc length
    ``s_p + L_d`` with ``s_p`` the projection of ``p`` and ``L_d = max(lookahead_min,
    lookahead_time * |v|)``. With ``alpha`` the angle of ``target - r`` relative to ``psi`` and
    ``l_d = |target - r|``, ``delta = arctan(2 (l_f + l_r) sin(alpha) / l_d)`` (pure pursuit; on a
    circle it has no steady-state error for the kinematic bicycle).
    SATURATION: ``|delta| <= delta_max`` (default the BMW 320i's 1.066 rad), hence
    ``|beta| <= beta_max = arctan(l_r / (l_f + l_r) tan(delta_max))`` (0.79 rad by default).
    Slip angle ``beta_pp = arctan(l_r / (l_f + l_r) tan(delta))``, the paper's Section 5 map.
    Integral action on the cross-track error ``e_y`` (positive left of the path) cancels a
    constant slip-angle offset such as the unknown input: ``J_k = clip(J_{k-1} + e_y dt,
    +-beta_i_max / ki_lateral)``, output ``beta = clip(beta_pp - ki_lateral J_k, +-beta_max)``
    (SATURATION of the integral term at ``beta_i_max``).

    Tuning (defaults, for the single-track plant whose steering RATE is limited to 0.4 rad/s):
    a long lookahead, ``L_d = max(5 m, 0.8 s * v)``, keeps the loop stable with noisy estimates
    (a 3 m + 0.4 s lookahead drives the rate limit into a growing oscillation with the
    measurement-only estimator at the paper's R); without the lateral integral a 0.05 rad slip
    offset leaves about 1.4 m of cross-track error, with ``ki_lateral = 0.02`` about 0.45 m.

    Speed. ``e = v_ref - v_hat`` with ``v_ref`` the path's target speed at ``s_p``;
    ``a = kp e + ki I``, ``I_k = I_{k-1} + e dt``. SATURATION: ``a_min <= a <= a_max``; anti-windup
    by conditional integration (``I`` is frozen while ``a`` is saturated and ``e`` pushes further
    into the saturation).

    Parameters
    ----------
    dt : float
        Sampling time [s] (the closed loop checks it equals its own).
    l_f, l_r : float
        Geometry [m]; default BMW 320i.
    lookahead_min : float
        Minimum lookahead ``L_d`` [m].
    lookahead_time : float
        Lookahead time [s] (``L_d = lookahead_time * |v|`` above the minimum).
    delta_max : float
        Steering-angle limit [rad], ``0 < delta_max < pi/2``.
    kp, ki : float
        PI gains [1/s], [1/s^2].
    a_min, a_max : float
        Acceleration limits [m/s^2], ``a_min < 0 < a_max``.
    search_back, search_ahead : float
        Path window [m] searched around the previous index (see
        :meth:`~drise_opt.sim.reference.ReferencePath.project`).
    ki_lateral : float
        Gain of the cross-track integral [rad / (m s)], ``>= 0`` (0 switches it off).
    beta_i_max : float
        Largest slip angle the integral term may contribute [rad].

    Examples
    --------
    >>> from drise_opt.sim.reference import rounded_rectangle
    >>> ref = rounded_rectangle()
    >>> ctrl = PurePursuitPI(dt=0.05)
    >>> u, state = ctrl(ref.initial_state(), ref, ctrl.initial_state())
    >>> np.round(u, 6).tolist(), state.index
    ([0.0, 0.0], 0)
    """

    dt: float
    l_f: float = L_F
    l_r: float = L_R
    lookahead_min: float = 5.0
    lookahead_time: float = 0.8
    delta_max: float = _DELTA_MAX_BMW
    kp: float = 1.0
    ki: float = 0.3
    a_min: float = -6.0
    a_max: float = 3.0
    search_back: float = 10.0
    search_ahead: float = 30.0
    ki_lateral: float = 0.02
    beta_i_max: float = 0.1

    def __post_init__(self) -> None:
        positive("dt", self.dt)
        nonnegative("l_f", self.l_f)
        positive("l_r", self.l_r)
        positive("lookahead_min", self.lookahead_min)
        nonnegative("lookahead_time", self.lookahead_time)
        d = positive("delta_max", self.delta_max)
        if d >= 0.5 * math.pi:
            raise ParameterRangeError(f"delta_max must be < pi/2, got {d}")
        nonnegative("kp", self.kp)
        nonnegative("ki", self.ki)
        if not real("a_min", self.a_min) < 0.0 < real("a_max", self.a_max):
            raise ParameterRangeError(
                f"acceleration limits must satisfy a_min < 0 < a_max, got a_min={self.a_min}, a_max={self.a_max}"
            )
        nonnegative("search_back", self.search_back)
        positive("search_ahead", self.search_ahead)
        nonnegative("ki_lateral", self.ki_lateral)
        nonnegative("beta_i_max", self.beta_i_max)

    @property
    def beta_max(self) -> float:
        """Largest slip-angle command magnitude [rad]."""
        return math.atan(self.l_r / (self.l_f + self.l_r) * math.tan(self.delta_max))

    def initial_state(self) -> ControllerState:
        """State before the first call (global path search, zero integrator)."""
        return ControllerState()

    def __call__(
        self, x_hat: ArrayLike, ref: ReferencePath, state: ControllerState
    ) -> tuple[np.ndarray, ControllerState]:
        """Control ``u = [beta, a]``, shape (2,), and the next controller state (see class docs)."""
        return pure_pursuit_pi(x_hat, ref, state, self)


def pure_pursuit_pi(
    x_hat: ArrayLike, ref: ReferencePath, state: ControllerState, params: PurePursuitPI
) -> tuple[np.ndarray, ControllerState]:
    """The control law of :class:`PurePursuitPI` as a pure function.

    Parameters
    ----------
    x_hat : array_like, shape (4,)
        Estimated ``[p_x, p_y, psi, v]``.
    ref : ReferencePath
    state : ControllerState
    params : PurePursuitPI

    Returns
    -------
    u : ndarray, shape (2,)
        ``[beta, a]``.
    state : ControllerState
    """
    px, py, psi, v = vector("x_hat", x_hat, 4)
    c = params
    proj = ref.project(np.array([px, py]), state.index, back=c.search_back, ahead=c.search_ahead)
    # steering: pure pursuit from the rear axle
    wheelbase = c.l_f + c.l_r
    rx, ry = px - c.l_r * math.cos(psi), py - c.l_r * math.sin(psi)
    target = ref.point_at(proj.s + max(c.lookahead_min, c.lookahead_time * abs(v)))
    dx, dy = target.x - rx, target.y - ry
    alpha = float(wrap_angle(math.atan2(dy, dx) - psi))
    ld = max(math.hypot(dx, dy), 1e-9)
    delta = math.atan2(2.0 * wheelbase * math.sin(alpha), ld)
    delta = min(max(delta, -c.delta_max), c.delta_max)
    beta = math.atan(c.l_r / wheelbase * math.tan(delta))
    # integral action on the cross-track error (cancels a constant slip-angle offset)
    lat = state.lateral_integral
    if c.ki_lateral > 0.0:
        lat = lat + proj.cross_track * c.dt
        lim = c.beta_i_max / c.ki_lateral
        lat = min(max(lat, -lim), lim)
        beta = beta - c.ki_lateral * lat
        beta = min(max(beta, -c.beta_max), c.beta_max)
    # speed: PI with conditional integration
    e = proj.speed - v
    integral = state.integral + e * c.dt
    a_raw = c.kp * e + c.ki * integral
    a = min(max(a_raw, c.a_min), c.a_max)
    if (a_raw > c.a_max and e > 0.0) or (a_raw < c.a_min and e < 0.0):
        integral = state.integral
    return np.array([beta, a]), ControllerState(proj.index, float(integral), float(lat))
