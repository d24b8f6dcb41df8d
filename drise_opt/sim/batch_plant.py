"""Batched plants: B vehicles advanced in lockstep by one CasADi function (``Function.map``).

:class:`BatchPlant` is the vectorised counterpart of :class:`~drise_opt.sim.plants.SingleTrackPlant`
and :class:`~drise_opt.sim.plants.KinematicPlant`. It integrates with fixed-step classical RK4 on
CasADi graphs (optionally compiled by the C compiler, ``jit``), and adds, vectorised, the plant
rules that commonroad's model (:class:`~drise_opt.models.SingleTrackModel`) does not contain:

1. the slip-angle command ``beta`` becomes the steering-angle command
   ``clip(arctan((l_f + l_r) / l_r tan(beta)), p.steering.min, p.steering.max)``;
2. the steering servo ``rate = clip(k_delta (delta_cmd - delta), v_min, v_max)`` inside the ODE
   (``SingleTrackModel(steering_servo_gain=k_delta)``);
3. braking only to a stop: ``a = 0`` while ``a < 0`` and ``v <= 0``, inside the ODE, and the speed
   after the step clamped to ``>= 0`` (unless ``allow_reverse``);
4. the spin guard: a vehicle whose ``|psi_dot|`` exceeds ``max_yaw_rate`` after the step, or whose
   state is not finite, is reported as failed (per vehicle; the others are unaffected).

Stiffness. The dynamic branch's lateral eigenvalues grow like ``1/v`` (about ``-216/v`` 1/s), so
fixed-step RK4 with ``substeps`` steps per sample diverges at low speed. As ``SingleTrackPlant``
with ``method="RK4"``, every vehicle takes ``n = max(substeps, ceil(dt * s(v) / 2))`` steps, ``s(v)``
the plant's stiffness estimate at its speed -- here rounded up to ``substeps * 2^j`` so that only a
few group sizes occur. The choice depends on the vehicle's own state only, so a vehicle's
trajectory does not depend on the other vehicles of the batch.

``SingleTrackPlant(method="casadi")`` and ``KinematicPlant(method="casadi")`` step one vehicle
through the same functions, so the scalar closed loop can be compared with the batched one to
rounding.
"""

from __future__ import annotations

import warnings
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from .._validate import positive, positive_int
from ..errors import DimensionError, ParameterRangeError
from ..models.casadi_model import jit_options
from ..models.single_track import SingleTrackModel
from .vehicle import L_R, steering_from_slip, vehicle2_parameters

__all__ = ["BatchPlant", "PLANT_KINDS"]

PLANT_KINDS = ("single-track", "kinematic")
_MAP_CACHE = 64


def _rk4_expr(f, x: ca.SX, u: ca.SX, h: ca.SX, n: int) -> ca.SX:
    for _ in range(n):
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def _compile(name: str, args: list[ca.SX], out: ca.SX, jit: bool) -> tuple[ca.Function, bool]:
    """``casadi.Function``, compiled by the C compiler when ``jit`` (falls back with a warning)."""
    if jit:
        try:
            return ca.Function(name, args, [out], jit_options()), True
        except Exception as exc:  # no C compiler, or it failed: CasADi's virtual machine instead
            warnings.warn(
                f"CasADi jit compilation of {name} failed ({exc}); using the (slower) virtual machine",
                RuntimeWarning,
                stacklevel=3,
            )
    return ca.Function(name, args, [out]), False


class BatchPlant:
    """B vehicles of one plant kind, stepped together (module docstring).

    Parameters
    ----------
    kind : {"single-track", "kinematic"}
        commonroad's single-track model (BMW 320i) or the paper's kinematic bicycle.
    params : VehicleParameters, optional
        commonroad parameters (single-track); default parameter set 2 (BMW 320i).
    k_delta : float
        Steering servo gain [1/s] (single-track), as ``SingleTrackPlant``.
    substeps : int
        Minimum RK4 steps per sample (default 4, see :class:`~drise_opt.models.SingleTrackModel`).
    allow_reverse : bool
        Single-track: keep commonroad's reversing (rule 3 off).
    max_yaw_rate : float
        Spin guard [rad/s] (single-track).
    l_r : float
        Kinematic bicycle: centre of gravity to rear axle [m].
    jit : bool
        Compile the step with the C compiler (about 0.7 s once; 5x faster per vehicle). Without a
        working compiler a ``RuntimeWarning`` is issued and CasADi's virtual machine is used
        (same results to rounding).

    Examples
    --------
    >>> plant = BatchPlant(jit=False)
    >>> X = plant.reset(np.array([[0.0, 0.0, 0.0, 10.0], [0.0, 0.0, 0.0, 5.0]]))
    >>> X1, failed = plant.step(X, np.zeros((2, 2)), 0.1)
    >>> np.round(plant.to_estimator(X1), 9).tolist(), failed.tolist()
    ([[1.0, 0.0, 0.0, 10.0], [0.5, 0.0, 0.0, 5.0]], ['', ''])
    """

    def __init__(
        self,
        kind: str = "single-track",
        *,
        params: Any = None,
        k_delta: float = 20.0,
        substeps: int = 4,
        allow_reverse: bool = False,
        max_yaw_rate: float = 20.0,
        l_r: float = L_R,
        jit: bool = True,
    ) -> None:
        if kind not in PLANT_KINDS:
            raise ParameterRangeError(f"kind must be one of {PLANT_KINDS}, got {kind!r}")
        self.kind = kind
        self.k_delta = positive("k_delta", k_delta)
        self.substeps = positive_int("substeps", substeps)
        self.max_yaw_rate = positive("max_yaw_rate", max_yaw_rate)
        self.l_r = positive("l_r", l_r)
        if not isinstance(allow_reverse, bool):
            raise ParameterRangeError(f"allow_reverse must be a bool, got {allow_reverse!r}")
        self.allow_reverse = allow_reverse
        x_sym = ca.SX.sym("x", 7 if kind == "single-track" else 4)
        u_sym = ca.SX.sym("u", 2)
        h_sym = ca.SX.sym("h")
        if kind == "single-track":
            self.params = vehicle2_parameters() if params is None else params
            self._model = SingleTrackModel(self.params, dt=1.0, substeps=1, steering_servo_gain=self.k_delta)
            rhs = self._model.rhs
            stop = not allow_reverse

            def f(x, u):  # u = [delta_cmd, a]; braking only to a stop (rule 3)
                a = ca.if_else(ca.logic_and(u[1] < 0, x[3] <= 0), 0.0, u[1]) if stop else u[1]
                return rhs(x, ca.vertcat(u[0], a))
        else:
            self.params = None
            lr = float(self.l_r)

            def f(x, u):
                return ca.vertcat(
                    x[3] * ca.cos(x[2] + u[0]), x[3] * ca.sin(x[2] + u[0]), x[3] / lr * ca.sin(u[0]), u[1]
                )

        out = _rk4_expr(f, x_sym, u_sym, h_sym, self.substeps)
        self._step, self.jit = _compile(f"batch_plant_{kind.replace('-', '_')}", [x_sym, u_sym, h_sym], out, jit)
        self._maps: dict[int, ca.Function] = {}

    @property
    def n_state(self) -> int:
        """Dimension of the plant state (7: commonroad's order; 4: ``[p_x, p_y, psi, v]``)."""
        return 7 if self.kind == "single-track" else 4

    def __repr__(self) -> str:
        return f"BatchPlant({self.kind!r}, substeps={self.substeps}, jit={self.jit})"

    # -- coordinates ----------------------------------------------------------------------------
    def reset(self, x0: ArrayLike) -> np.ndarray:
        """Initial states, shape (B, n_state), from ``x0`` of shape (B, 4) (estimator coordinates:
        straight steady driving, as ``SingleTrackPlant.reset``) or (B, n_state)."""
        a = np.array(x0, dtype=float)
        if a.ndim != 2 or a.shape[1] not in (4, self.n_state):
            raise DimensionError(f"x0 must have shape (B, 4) or (B, {self.n_state}), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ParameterRangeError("x0 must be finite")
        if a.shape[1] == self.n_state:
            return a
        X = np.zeros((a.shape[0], 7))
        X[:, [0, 1, 4, 3]] = a
        return X

    def to_estimator(self, X: np.ndarray) -> np.ndarray:
        """``[p_x, p_y, psi, v]`` of every vehicle, shape (B, 4)."""
        X = np.asarray(X, dtype=float)
        return X[:, [0, 1, 4, 3]].copy() if self.kind == "single-track" else X.copy()

    def add_process_noise(self, X: np.ndarray, W: np.ndarray) -> np.ndarray:
        """``W`` (B, 4, estimator coordinates) added to position, yaw and speed."""
        X = np.array(X, dtype=float)
        if self.kind == "single-track":
            X[:, [0, 1, 4, 3]] += W
            return X
        return X + W

    # -- dynamics -------------------------------------------------------------------------------
    def steering_command(self, beta: np.ndarray) -> np.ndarray:
        """Steering-angle commands for slip angles ``beta`` (rule 1), same shape."""
        st = self.params.steering
        delta = steering_from_slip(beta, float(self.params.a), float(self.params.b))
        return np.minimum(np.maximum(delta, float(st.min)), float(st.max))

    def substeps_for(self, v: np.ndarray, dt: float) -> np.ndarray:
        """RK4 steps per sample for each speed ``v`` (module docstring), integer array."""
        n = np.full(np.shape(v), self.substeps, dtype=int)
        if self.kind != "single-track":
            return n
        p = self.params
        g, mu = 9.81, float(p.tire.p_dy1)
        c = -float(p.tire.p_ky1) / mu
        va = np.maximum(np.abs(v), 0.1)
        a_beta = mu * c * g / va
        a_yaw = mu * float(p.m) * c * g * float(p.a) * float(p.b) / (va * float(p.I_z))
        need = np.ceil(dt * (self.k_delta + 2.0 * np.maximum(a_beta, a_yaw)) / 2.0)
        ratio = np.maximum(need / self.substeps, 1.0)
        return self.substeps * (2 ** np.ceil(np.log2(ratio)).astype(int))

    def _mapped(self, N: int) -> ca.Function:
        fun = self._maps.get(N)
        if fun is None:
            if len(self._maps) >= _MAP_CACHE:
                self._maps.clear()
            fun = self._maps[N] = self._step.map(N)
        return fun

    def _integrate(self, X: np.ndarray, U: np.ndarray, h: float, calls: int) -> np.ndarray:
        """``calls`` calls of the mapped step (``substeps`` RK4 steps of ``h`` each) for the rows of
        ``X`` (G, n_state), ``U`` (G, 2), through ``Function.buffer``: the (G, k) C-ordered arrays
        are the mapped function's column-major (k, G) arguments, so nothing is converted."""
        G = X.shape[0]
        fb, call = self._mapped(G).buffer()
        a, b = np.array(X, dtype=float, order="C"), np.empty_like(X, dtype=float, order="C")
        Ug = np.ascontiguousarray(U, dtype=float)
        hv = np.full(G, float(h))
        fb.set_arg(1, memoryview(Ug))  # type: ignore[call-arg, arg-type]  # casadi's stubs want a size; the binding reads the buffer's
        fb.set_arg(2, memoryview(hv))  # type: ignore[call-arg, arg-type]  # casadi's stubs want a size; the binding reads the buffer's
        for _ in range(calls):
            fb.set_arg(0, memoryview(a))  # type: ignore[call-arg, arg-type]  # casadi's stubs want a size; the binding reads the buffer's
            fb.set_res(0, memoryview(b))  # type: ignore[call-arg, arg-type]  # casadi's stubs want a size; the binding reads the buffer's
            call()
            a, b = b, a
        return a

    def step(self, X: np.ndarray, U: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance every vehicle by ``dt`` with ``U = [beta, a]`` (B, 2, including ``d``) held.

        Returns
        -------
        X_next : ndarray, shape (B, n_state)
        failed : ndarray of str, shape (B,)
            Empty where the step is fine, else why the vehicle failed (spin guard, non-finite state).
        """
        X = np.asarray(X, dtype=float)
        U = np.asarray(U, dtype=float)
        B = X.shape[0]
        if X.shape != (B, self.n_state) or U.shape != (B, 2):
            raise DimensionError(f"X must have shape (B, {self.n_state}) and U (B, 2), got {X.shape}, {U.shape}")
        dt = positive("dt", dt)
        Uc = U.copy()
        if self.kind == "single-track":
            Uc[:, 0] = self.steering_command(U[:, 0])
        n = self.substeps_for(X[:, 3], dt)
        out = np.empty_like(X)
        for level in np.unique(n):
            idx = np.flatnonzero(n == level)
            out[idx] = self._integrate(X[idx], Uc[idx], dt / int(level), int(level) // self.substeps)
        failed = np.full(B, "", dtype=object)
        finite = np.all(np.isfinite(out), axis=1)
        for j in np.flatnonzero(~finite):
            failed[j] = f"plant state became non-finite: {out[j]}"
        if self.kind == "single-track":
            if not self.allow_reverse:
                out[:, 3] = np.where(out[:, 3] < 0.0, 0.0, out[:, 3])
            spin = finite & (np.abs(out[:, 5]) > self.max_yaw_rate)
            for j in np.flatnonzero(spin):
                failed[j] = (
                    f"yaw rate {out[j, 5]:.3g} rad/s exceeds max_yaw_rate = {self.max_yaw_rate} "
                    f"(the vehicle spun out; speed {out[j, 3]:.3g} m/s)"
                )
        return out, failed.astype(str)


_SHARED: dict[tuple, BatchPlant] = {}


def shared_plant(kind: str, **kwargs: Any) -> BatchPlant:
    """A cached :class:`BatchPlant` (the scalar plants' ``method="casadi"`` uses one per setting)."""
    key = (kind,) + tuple(sorted((k, id(v) if k == "params" else v) for k, v in kwargs.items()))
    plant = _SHARED.get(key)
    if plant is None:
        if len(_SHARED) >= 16:
            _SHARED.clear()
        plant = _SHARED[key] = BatchPlant(kind, **kwargs)
    return plant
