"""The closed loop: plant -> measurement -> estimator -> controller -> plant.

Time line of :func:`simulate` for ``k = 0 .. T-1`` (``T = steps``)::

    y_k       = h(x_k) + v_k + o_k                   (h = plant.to_estimator, C = I)
    x_hat_k   = x_hat0                       if k = 0
              = estimator.step(y_k, u_{k-1}).x  if k >= 1   (its .d estimates d_{k-1})
    u_k, c_k  = controller(x_hat_k, reference, c_{k-1})
    x_{k+1}   = plant.add_process_noise(plant.step(x_k, u_k + d_k, dt), w_k)

and finally ``y_T`` and one more estimator call give ``x_hat_T`` and the estimate of ``d_{T-1}``.
The controller uses only the estimate; the plant sees ``u_k + d_k``; the estimator sees only the
known ``u_{k-1}``. All noise comes from a :class:`~drise_opt.sim.noise.NoiseRealisation` drawn
before the loop, so different estimators given the same realisation see identical noise.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import positive, positive_int
from ..errors import DimensionError, NumericalError, ParameterRangeError
from ._checks import vector
from .noise import NoiseRealisation, Outliers
from .reference import ReferencePath

__all__ = ["ClosedLoopResult", "simulate"]

_ARRAYS = ("x_plant", "x", "y", "u", "d", "x_hat", "d_hat", "p_trace", "pd_trace")


@dataclass(frozen=True)
class ClosedLoopResult:
    """Stacked arrays of one closed-loop run (read-only), ``T = steps``.

    Attributes
    ----------
    dt : float
        Sampling time [s].
    x_plant : ndarray, shape (T + 1, n_plant)
        True plant states ``x_0 .. x_T`` in the plant's own coordinates.
    x : ndarray, shape (T + 1, 4)
        True states in estimator coordinates ``[p_x, p_y, psi, v]``.
    y : ndarray, shape (T + 1, 4)
        Measurements ``y_0 .. y_T`` (``y_0`` is not given to the estimator).
    u : ndarray, shape (T, 2)
        Known applied controls ``u_0 .. u_{T-1}`` (controller outputs, ``[beta, a]``).
    d : ndarray, shape (T, 2)
        Unknown inputs ``d_0 .. d_{T-1}`` (the plant saw ``u + d``).
    x_hat : ndarray, shape (T + 1, 4)
        Estimates; row 0 is the given initial estimate ``x_hat0``, row k the estimator output at k.
    d_hat : ndarray, shape (T, 2)
        Row i: the estimate of ``d_i`` returned at time ``i + 1``; NaN when not provided.
    p_trace : ndarray, shape (T + 1,)
        ``trace(P_k)``; row 0 and rows without ``P`` are NaN.
    pd_trace : ndarray, shape (T,)
        ``trace(P^d_i)`` aligned with ``d_hat``; NaN when not provided.
    """

    dt: float
    x_plant: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    d: np.ndarray
    x_hat: np.ndarray
    d_hat: np.ndarray
    p_trace: np.ndarray
    pd_trace: np.ndarray

    def __post_init__(self) -> None:
        for name in _ARRAYS:
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        T = self.u.shape[0]
        expect = {
            "x": (T + 1, 4),
            "y": (T + 1, 4),
            "u": (T, 2),
            "d": (T, 2),
            "x_hat": (T + 1, 4),
            "d_hat": (T, 2),
            "p_trace": (T + 1,),
            "pd_trace": (T,),
        }
        for name, shape in expect.items():
            if getattr(self, name).shape != shape:
                raise DimensionError(f"{name} must have shape {shape}, got {getattr(self, name).shape}")
        if self.x_plant.ndim != 2 or self.x_plant.shape[0] != T + 1:
            raise DimensionError(f"x_plant must have shape ({T + 1}, n_plant), got {self.x_plant.shape}")
        object.__setattr__(self, "dt", positive("dt", self.dt))

    @property
    def steps(self) -> int:
        """Number of control steps ``T``."""
        return int(self.u.shape[0])

    @property
    def t(self) -> np.ndarray:
        """Times ``k dt``, shape (T + 1,)."""
        return np.arange(self.steps + 1) * self.dt

    def to_dict(self) -> dict[str, Any]:
        """Copies of the arrays by name, plus ``dt``."""
        out: dict[str, Any] = {name: np.array(getattr(self, name)) for name in _ARRAYS}
        out["dt"] = self.dt
        return out

    def save(self, path: str | Path) -> None:
        """Write the result to an ``.npz`` file (``numpy.savez``).

        Parameters
        ----------
        path : str or pathlib.Path
            Destination file; ``numpy.savez`` appends ``.npz`` when the name has no such suffix.
        """
        d = self.to_dict()
        d["dt"] = np.array(d["dt"])
        np.savez(path, **d)

    @classmethod
    def load(cls, path: str | Path) -> ClosedLoopResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or pathlib.Path
            An ``.npz`` file written by :meth:`save` (the shapes are checked again on reading).
        """
        with np.load(path) as z:
            return cls(dt=float(z["dt"]), **{name: z[name] for name in _ARRAYS})


def _check_protocols(plant: Any, controller: Any, estimator: Any) -> None:
    for attr in ("reset", "step", "to_estimator", "add_process_noise"):
        if not callable(getattr(plant, attr, None)):
            raise TypeError(f"plant must provide a method {attr!r} (see drise_opt.sim.plants.Plant)")
    if not callable(controller):
        raise TypeError("controller must be callable as controller(x_hat, ref, state) -> (u, state)")
    if not callable(getattr(estimator, "step", None)):
        raise TypeError("estimator must provide a method step(y, u) returning an object with .x")


def _optional(out: Any, name: str, shape: tuple[int, ...], k: int) -> np.ndarray | None:
    val = getattr(out, name, None)
    if val is None:
        return None
    a = np.asarray(val, dtype=float)
    if a.size == 0:
        return None
    if a.shape != shape:
        raise DimensionError(f"estimator output .{name} at time step {k} must have shape {shape}, got {a.shape}")
    return a


def _read_estimate(out: Any, k: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    if not hasattr(out, "x"):
        raise TypeError(f"estimator.step(...) at time step {k} returned {type(out).__name__} without .x")
    x = np.asarray(out.x, dtype=float)
    if x.shape != (4,):
        raise DimensionError(f"estimator output .x at time step {k} must have shape (4,), got {x.shape}")
    d = _optional(out, "d", (2,), k)
    P = _optional(out, "P", (4, 4), k)
    Pd = _optional(out, "Pd", (2, 2), k)
    return (
        x.copy(),
        np.full(2, np.nan) if d is None else d.copy(),
        float("nan") if P is None else float(np.trace(P)),
        float("nan") if Pd is None else float(np.trace(Pd)),
    )


def simulate(
    plant: Any,
    controller: Callable[..., tuple[np.ndarray, Any]],
    estimator: Any,
    *,
    reference: ReferencePath,
    x0: ArrayLike,
    steps: int,
    dt: float,
    Qw: ArrayLike | None = None,
    Rv: ArrayLike | None = None,
    d_fn: Callable[[int], ArrayLike] | None = None,
    outliers: Outliers | None = None,
    rng: int | np.random.Generator | None = None,
    noise: NoiseRealisation | None = None,
    x_hat0: ArrayLike | None = None,
    controller_state: Any = None,
    reset_estimator: bool = True,
) -> ClosedLoopResult:
    """Run one closed loop (time line in the module docstring).

    Parameters
    ----------
    plant : Plant
        E.g. :class:`~drise_opt.sim.plants.SingleTrackPlant` (default choice) or
        :class:`~drise_opt.sim.plants.KinematicPlant`.
    controller : callable
        ``controller(x_hat, reference, state) -> (u, state)``, ``u`` of shape (2,); if it has a
        ``dt`` attribute it must equal ``dt``; its initial state is ``controller_state`` or, if None,
        ``controller.initial_state()`` when available.
    estimator : object
        ``estimator.step(y, u)`` (see :mod:`drise_opt.sim.estimators`); with ``wants_truth`` it is
        called as ``step(y, u, truth=x_k)``.
    reference : ReferencePath
        Passed to the controller.
    x0 : array_like, shape (4,) or (n_plant,)
        Initial true state (estimator coordinates or full plant state; see ``plant.reset``).
    steps : int
        Number of control steps ``T >= 1``.
    dt : float
        Sampling time [s].
    Qw, Rv, d_fn, outliers, rng
        Passed to :meth:`NoiseRealisation.draw` when ``noise`` is None. ``rng`` (a seed or a
        Generator) is required then, unless nothing is random (``Qw``, ``Rv``, ``outliers`` all
        None). ``Qw`` is injected as ``plant.add_process_noise`` after each plant step (for the
        single-track plant: added to position, yaw and speed).
    noise : NoiseRealisation, optional
        A realisation drawn once and shared between runs; excludes ``Qw, Rv, d_fn, outliers, rng``.
    x_hat0 : array_like, shape (4,), optional
        The estimate the controller uses at ``k = 0`` (the estimator's prior mean); default the
        true initial state in estimator coordinates.
    controller_state : optional
        Initial controller state.
    reset_estimator : bool
        Call ``estimator.reset()`` (when it has one) before the loop, so that one estimator object
        can drive several runs; its prior mean should equal ``x_hat0``.

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    ParameterRangeError
        Bad ``steps``, ``dt``, conflicting noise options, a controller with another ``dt``.
    DimensionError
        Wrong shapes (``x0``, ``x_hat0``, estimator outputs, control).
    NumericalError
        The plant or the loop produced non-finite values.
    """
    _check_protocols(plant, controller, estimator)
    T = positive_int("steps", steps)
    dt = positive("dt", dt)
    if not isinstance(reference, ReferencePath):
        raise TypeError(f"reference must be a ReferencePath, got {type(reference).__name__}")
    ctrl_dt = getattr(controller, "dt", None)
    if ctrl_dt is not None and not math.isclose(float(ctrl_dt), dt, rel_tol=1e-12):
        raise ParameterRangeError(f"controller.dt = {ctrl_dt} differs from dt = {dt}")
    if noise is not None:
        given = [
            n
            for n, v in (("Qw", Qw), ("Rv", Rv), ("d_fn", d_fn), ("outliers", outliers), ("rng", rng))
            if v is not None
        ]
        if given:
            raise ParameterRangeError(f"give either noise or {', '.join(given)}, not both")
        if not isinstance(noise, NoiseRealisation):
            raise TypeError(f"noise must be a NoiseRealisation, got {type(noise).__name__}")
        if noise.steps != T:
            raise ParameterRangeError(f"noise was drawn for {noise.steps} steps, but steps = {T}")
    else:
        if rng is None:
            if Qw is not None or Rv is not None or outliers is not None:
                raise ParameterRangeError("rng (a seed or Generator) is required when Qw, Rv or outliers is given")
            rng = 0  # nothing random is used
        noise = NoiseRealisation.draw(T, rng=rng, Qw=Qw, Rv=Rv, d_fn=d_fn, outliers=outliers)

    x = plant.reset(x0)
    n_plant = x.shape[0]
    if reset_estimator and callable(getattr(estimator, "reset", None)):
        estimator.reset()
    wants_truth = bool(getattr(estimator, "wants_truth", False))
    cs = controller_state
    initial_state = getattr(controller, "initial_state", None)
    if cs is None and callable(initial_state):
        cs = initial_state()

    X_plant = np.empty((T + 1, n_plant))
    X = np.empty((T + 1, 4))
    Y = np.empty((T + 1, 4))
    U = np.empty((T, 2))
    X_hat = np.empty((T + 1, 4))
    D_hat = np.full((T, 2), np.nan)
    P_tr = np.full(T + 1, np.nan)
    Pd_tr = np.full(T, np.nan)

    X_plant[0] = x
    X[0] = plant.to_estimator(x)
    X_hat[0] = X[0] if x_hat0 is None else vector("x_hat0", x_hat0, 4)
    for k in range(T + 1):
        Y[k] = X[k] + noise.v[k] + noise.outliers[k]
        if k >= 1:
            out = (
                estimator.step(Y[k].copy(), U[k - 1].copy(), truth=X[k].copy())
                if wants_truth
                else estimator.step(Y[k].copy(), U[k - 1].copy())
            )
            X_hat[k], D_hat[k - 1], P_tr[k], Pd_tr[k - 1] = _read_estimate(out, k)
        if k == T:
            break
        if not np.all(np.isfinite(X_hat[k])):
            raise NumericalError(f"estimate x_hat at time step {k} is not finite: {X_hat[k]}")
        u, cs = controller(X_hat[k].copy(), reference, cs)
        u = np.asarray(u, dtype=float)
        if u.shape != (2,):
            raise DimensionError(f"controller output at time step {k} must have shape (2,), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise NumericalError(f"controller output at time step {k} is not finite: {u}")
        U[k] = u
        try:
            x = plant.add_process_noise(plant.step(x, u + noise.d[k], dt), noise.w[k])
        except NumericalError as exc:
            raise NumericalError(f"plant step {k} -> {k + 1}: {exc}") from exc
        X_plant[k + 1] = x
        X[k + 1] = plant.to_estimator(x)

    return ClosedLoopResult(dt, X_plant, X, Y, U, np.array(noise.d), X_hat, D_hat, P_tr, Pd_tr)
