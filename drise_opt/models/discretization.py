"""Symbolic one-step discretisations of ``x' = f(x, u, d)`` (explicit Euler and classical RK4).

The estimators of the paper work on the discrete-time system of its equation (1),
``x_{k+1} = A_k x_k + B_k u_k + G_k d_k + w_k``. A continuous model is turned into the map
``x_{k+1} = F(x_k, u_k, d_k)`` by one of the schemes below, with ``u`` and ``d`` held constant over
the step (zero-order hold); :class:`~drise_opt.models.CasadiModel` then linearises ``F`` to get
``A_k, B_k, G_k``.

Both schemes act on CasADi ``SX`` expressions, so the resulting map is differentiable by CasADi's
automatic differentiation and is built once.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

from .._validate import positive_int
from ..errors import ParameterRangeError

__all__ = ["METHODS", "check_method", "check_substeps", "euler_step", "rk4_step", "discretize"]

#: ``f(x, u, d) -> x_dot`` on CasADi symbols (a ``casadi.Function`` is such a callable).
Dynamics = Callable[[ca.SX, ca.SX, ca.SX], ca.SX]


def euler_step(f: Dynamics, x: ca.SX, u: ca.SX, d: ca.SX, h: float) -> ca.SX:
    """One explicit Euler step, ``x + h f(x, u, d)``.

    Parameters
    ----------
    f : callable
        Continuous dynamics on CasADi symbols, returning shape (n, 1).
    x : casadi.SX, shape (n, 1)
    u : casadi.SX, shape (m, 1)
    d : casadi.SX, shape (p, 1)
    h : float
        Step length (> 0).

    Returns
    -------
    casadi.SX, shape (n, 1)
    """
    return x + h * f(x, u, d)


def rk4_step(f: Dynamics, x: ca.SX, u: ca.SX, d: ca.SX, h: float) -> ca.SX:
    """One classical fourth-order Runge-Kutta step with ``u`` and ``d`` held over the step.

    ``k1 = f(x)``, ``k2 = f(x + h k1 / 2)``, ``k3 = f(x + h k2 / 2)``, ``k4 = f(x + h k3)``,
    ``x_next = x + h (k1 + 2 k2 + 2 k3 + k4) / 6``. For a linear system ``x' = A x`` this is the
    degree-4 Taylor polynomial of ``exp(A h)``.

    Parameters
    ----------
    f : callable
        Continuous dynamics on CasADi symbols, returning shape (n, 1).
    x, u, d : casadi.SX, shapes (n, 1), (m, 1), (p, 1)
        The state, and the inputs held over the step.
    h : float
        Step length (> 0).

    Returns
    -------
    casadi.SX, shape (n, 1)
    """
    k1 = f(x, u, d)
    k2 = f(x + (h / 2.0) * k1, u, d)
    k3 = f(x + (h / 2.0) * k2, u, d)
    k4 = f(x + h * k3, u, d)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


#: Available schemes, by the name accepted by :class:`~drise_opt.models.CasadiModel`.
METHODS: dict[str, Callable[[Dynamics, ca.SX, ca.SX, ca.SX, float], ca.SX]] = {
    "rk4": rk4_step,
    "euler": euler_step,
}


def check_method(method: object) -> str:
    """Return the normalised (lower-case) scheme name.

    Parameters
    ----------
    method : str
        A key of :data:`METHODS`, in any case.

    Raises
    ------
    ParameterRangeError
        Naming ``method``, the allowed names and the value received (also a ``ValueError``).
    """
    if isinstance(method, str) and method.lower() in METHODS:
        return method.lower()
    allowed = ", ".join(repr(k) for k in METHODS)
    raise ParameterRangeError(f"method must be one of {allowed}, got {method!r}")


def check_substeps(substeps: object) -> int:
    """``substeps`` as a positive int.

    Parameters
    ----------
    substeps : int
        Scheme steps per sampling interval; a bool, a float or a value below 1 raises
        :class:`ParameterRangeError` naming ``substeps``.
    """
    return positive_int("substeps", substeps)


def discretize(f: Dynamics, x: ca.SX, u: ca.SX, d: ca.SX, dt: float, method: str = "rk4", substeps: int = 1) -> ca.SX:
    """Symbolic discrete map ``F(x, u, d)`` over one sampling interval ``dt``.

    The interval is split into ``substeps`` equal steps of the chosen scheme.

    Parameters
    ----------
    f : callable
        Continuous dynamics on CasADi symbols.
    x, u, d : casadi.SX, shapes (n, 1), (m, 1), (p, 1)
    dt : float
        Sampling interval (> 0, validated by the caller).
    method : {"rk4", "euler"}
    substeps : int
        Number of scheme steps per interval (>= 1).

    Returns
    -------
    casadi.SX, shape (n, 1)
        ``x_{k+1}`` as an expression of ``x, u, d``.
    """
    step = METHODS[check_method(method)]
    substeps = check_substeps(substeps)
    h = dt / substeps
    x_next = x
    for _ in range(substeps):
        x_next = step(f, x_next, u, d, h)
    return x_next
