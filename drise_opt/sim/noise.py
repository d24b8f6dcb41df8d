"""Noise and unknown-input realisations of the closed loop, drawn ONCE from a seed.

Every random number a closed-loop run needs is drawn up front into a :class:`NoiseRealisation`;
passing the same realisation to several :func:`~drise_opt.sim.closed_loop.simulate` calls makes
different estimators (each driving its own closed loop) see IDENTICAL process noise, measurement
noise, outliers and unknown inputs (common random numbers).

Draw order from ``numpy.random.default_rng(seed)`` (always the same, whichever options are given,
so that e.g. switching outliers on does not change the Gaussian noise):

1. ``z_w``: standard normals, shape (T, 4)      -> ``w_k = L_Q z_w[k]``, ``L_Q L_Q^T = Qw``;
2. ``z_v``: standard normals, shape (T + 1, 4)  -> ``v_k = L_R z_v[k]``, ``L_R L_R^T = Rv``;
3. ``u_o``: uniforms on [0, 1), shape (T + 1, 4) -> outlier events;
4. ``u_s``: uniforms on [0, 1), shape (T + 1, 4) -> outlier signs.

``L`` is the eigen-decomposition factor ``U diag(sqrt(lambda))`` (PSD, possibly singular, matrices
are accepted).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import ArrayLike

from .._validate import positive_int, real
from ..errors import DimensionError, ParameterRangeError
from ..linalg import psd_sqrt
from ._checks import covariance, vector

__all__ = [
    "PAPER_D_AMPLITUDE",
    "DEFAULT_D_AMPLITUDE",
    "SquareWaveInput",
    "Outliers",
    "NoiseRealisation",
]

#: Amplitude of the paper's unknown input ``d_k = sign(sin(0.005 k)) [1, 10]^T`` (rad, m/s^2).
PAPER_D_AMPLITUDE: tuple[float, float] = (1.0, 10.0)
#: Default amplitude of the simulator: the paper's square wave scaled to a slip-angle offset of
#: 0.05 rad and an acceleration offset of 1 m/s^2. The paper's +-1 rad exceeds the largest
#: kinematic slip angle of the car (0.79 rad at full lock, 1.066 rad), so no controller can cancel
#: it and the car circles; +-10 m/s^2 exceeds the baseline controller's authority (and, at speed,
#: the engine limit), so the speed runs away to commonroad's 50.8 m/s and the single-track model
#: spins when the sign flips. With this default and a perfect estimator the baseline controller
#: keeps the single-track car within about 0.5 m (RMS) of the path.
DEFAULT_D_AMPLITUDE: tuple[float, float] = (0.05, 1.0)


@dataclass(frozen=True)
class SquareWaveInput:
    """The paper's unknown input ``d_k = sign(sin(omega k)) * amplitude`` (so ``d_0 = 0``).

    Parameters
    ----------
    amplitude : array_like, shape (2,)
        ``[beta offset [rad], acceleration offset [m/s^2]]``; default :data:`DEFAULT_D_AMPLITUDE`,
        the paper's is :data:`PAPER_D_AMPLITUDE`.
    omega : float
        Angular frequency per step (paper: 0.005, a period of about 1257 steps).

    Examples
    --------
    >>> d = SquareWaveInput((1.0, 10.0))
    >>> d(0).tolist(), d(1).tolist(), d(700).tolist()
    ([0.0, 0.0], [1.0, 10.0], [-1.0, -10.0])
    """

    amplitude: tuple[float, float] = DEFAULT_D_AMPLITUDE
    omega: float = 0.005

    def __post_init__(self) -> None:
        amp = vector("amplitude", self.amplitude, 2)
        object.__setattr__(self, "amplitude", (float(amp[0]), float(amp[1])))
        real("omega", self.omega)

    def __call__(self, k: int) -> np.ndarray:
        """``d_k``, shape (2,)."""
        return np.sign(np.sin(self.omega * k)) * np.asarray(self.amplitude)

    def sequence(self, steps: int) -> np.ndarray:
        """``d_0 .. d_{steps-1}`` at once: the same values as calling it per step.

        Parameters
        ----------
        steps : int
            Number of steps ``T >= 1``.

        Returns
        -------
        ndarray, shape (steps, 2)
            Row ``k`` is ``d_k``.
        """
        k = np.arange(positive_int("steps", steps))
        return np.sign(np.sin(self.omega * k))[:, None] * np.asarray(self.amplitude)[None, :]


@dataclass(frozen=True)
class Outliers:
    """Measurement outliers: with probability ``probability`` per step, ``+-magnitude`` (random
    sign per component) is added to ``y_k``.

    Parameters
    ----------
    probability : float
        In ``[0, 1]``.
    magnitude : array_like, shape (4,)
        Size per measured component (``[p_x, p_y, psi, v]`` units), ``>= 0``.
    per_component : bool
        False (default): one event per step hits all components at once; True: each component
        has its own event.
    """

    probability: float
    magnitude: tuple[float, float, float, float]
    per_component: bool = False

    def __post_init__(self) -> None:
        p = real("probability", self.probability)
        if not 0.0 <= p <= 1.0:
            raise ParameterRangeError(f"probability must be in [0, 1], got {p}")
        m = vector("magnitude", self.magnitude, 4)
        if np.any(m < 0.0):
            raise ParameterRangeError(f"magnitude must be >= 0, got {m.tolist()}")
        object.__setattr__(self, "magnitude", tuple(float(v) for v in m))


@dataclass(frozen=True)
class NoiseRealisation:
    """Everything random (and the unknown input) of one closed-loop run of ``T = steps`` steps.

    Attributes
    ----------
    w : ndarray, shape (T, 4)
        Process noise ``w_k`` (estimator coordinates), added after the plant step ``k -> k+1``.
    v : ndarray, shape (T + 1, 4)
        Gaussian measurement noise ``v_k``, ``k = 0..T``.
    outliers : ndarray, shape (T + 1, 4)
        Outlier part of the measurement noise (zero where no outlier).
    d : ndarray, shape (T, 2)
        Unknown input ``d_k``, ``k = 0..T-1``.

    Notes
    -----
    Build it with :meth:`draw`; the arrays are read-only.
    """

    w: np.ndarray
    v: np.ndarray
    outliers: np.ndarray
    d: np.ndarray
    steps: int = field(init=False)

    def __post_init__(self) -> None:
        w = np.array(self.w, dtype=float)
        if w.ndim != 2 or w.shape[1] != 4 or w.shape[0] < 1:
            raise DimensionError(f"w must have shape (T, 4) with T >= 1, got {w.shape}")
        T = w.shape[0]
        expect = {"w": (T, 4), "v": (T + 1, 4), "outliers": (T + 1, 4), "d": (T, 2)}
        for name, shape in expect.items():
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise DimensionError(f"{name} must have shape {shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ParameterRangeError(f"{name} must be finite")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "steps", T)

    @classmethod
    def draw(
        cls,
        steps: int,
        *,
        rng: int | np.random.Generator,
        Qw: ArrayLike | None = None,
        Rv: ArrayLike | None = None,
        d_fn: Callable[[int], ArrayLike] | None = None,
        outliers: Outliers | None = None,
    ) -> NoiseRealisation:
        """Draw a realisation (see the module docstring for the draw order).

        Parameters
        ----------
        steps : int
            Number of control steps ``T``.
        rng : int or numpy.random.Generator
            A seed (passed to ``numpy.random.default_rng``) or a generator (advanced by the draws).
        Qw : array_like, shape (4, 4), optional
            Process-noise covariance (PSD); None means no process noise.
        Rv : array_like, shape (4, 4), optional
            Measurement-noise covariance (PSD); None means no Gaussian measurement noise.
        d_fn : callable, optional
            ``k -> d_k`` of shape (2,); default ``SquareWaveInput()`` (amplitude
            :data:`DEFAULT_D_AMPLITUDE`). Evaluated for ``k = 0..T-1``.
        outliers : Outliers, optional

        Examples
        --------
        >>> a = NoiseRealisation.draw(5, rng=0, Rv=np.eye(4))
        >>> b = NoiseRealisation.draw(5, rng=0, Rv=np.eye(4), outliers=Outliers(0.5, (1, 1, 0, 0)))
        >>> bool(np.array_equal(a.v, b.v)), a.w.shape, a.v.shape
        (True, (5, 4), (6, 4))
        """
        T = positive_int("steps", steps)
        if isinstance(rng, np.random.Generator):
            gen = rng
        elif isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
            gen = np.random.default_rng(int(rng))
        else:
            raise ParameterRangeError(f"rng must be an integer seed or a numpy Generator, got {rng!r}")
        if outliers is not None and not isinstance(outliers, Outliers):
            raise ParameterRangeError(f"outliers must be an Outliers instance or None, got {outliers!r}")
        z_w = gen.standard_normal((T, 4))
        z_v = gen.standard_normal((T + 1, 4))
        u_o = gen.random((T + 1, 4))
        u_s = gen.random((T + 1, 4))
        w = np.zeros((T, 4)) if Qw is None else z_w @ psd_sqrt(covariance("Qw", Qw, 4), factor=True).T
        v = np.zeros((T + 1, 4)) if Rv is None else z_v @ psd_sqrt(covariance("Rv", Rv, 4), factor=True).T
        o = np.zeros((T + 1, 4))
        if outliers is not None:
            hit = u_o < outliers.probability
            if not outliers.per_component:
                hit = np.repeat(hit[:, :1], 4, axis=1)
            o = np.where(hit, np.where(u_s < 0.5, -1.0, 1.0) * np.asarray(outliers.magnitude), 0.0)
        fn = SquareWaveInput() if d_fn is None else d_fn
        if type(fn) is SquareWaveInput:
            return cls(w, v, o, fn.sequence(T))
        d = np.empty((T, 2))
        for k in range(T):
            dk = np.asarray(fn(k), dtype=float)
            if dk.shape != (2,):
                raise DimensionError(f"d_fn({k}) must have shape (2,), got {dk.shape}")
            d[k] = dk
        return cls(w, v, o, d)

    def to_dict(self) -> dict[str, np.ndarray]:
        """The arrays by name (copies)."""
        return {f.name: np.array(getattr(self, f.name)) for f in fields(self) if f.init}
