"""A discrete-time nonlinear model built once from CasADi symbols, evaluated with numpy.

A researcher writes the continuous dynamics ``x' = f(x, u, d)`` and the output ``y = h(x)`` with
``casadi.SX`` symbols; :class:`CasadiModel` discretises them (:mod:`.discretization`) into
``x_{k+1} = F(x_k, u_k, d_k)`` and builds, once, ``casadi.Function`` objects for ``f``, ``F``, the
Jacobians of the *discrete* map and the output Jacobian. These are the matrices of the paper's
linear time-varying model, equation (1),

    x_{k+1} = A_k x_k + B_k u_k + G_k d_k + w_k,      y_k = C_k x_k + v_k,

evaluated along a trajectory: ``A_k = dF/dx``, ``B_k = dF/du``, ``G_k = dF/dd`` and ``C_k = dh/dx``
(as used in Section 5, "Experiments", for the kinematic bicycle; see :mod:`.bicycle`).

Every public method takes and returns numpy float arrays (never CasADi ``DM``), and rejects a
wrong shape with :class:`~drise_opt.errors.DimensionError` naming the argument, the expected and the
actual shape. Batched methods evaluate ``N`` samples with ``casadi.Function.map``.
:meth:`CasadiModel.linearize_batch` gives everything one step of an extended filter needs --
``F``, its Jacobians, and ``h`` and ``dh/dx`` at the next state -- from one fused function in one
mapped call that writes straight into numpy arrays (optionally compiled by the C compiler, ``jit``).

Examples
--------
>>> import casadi as ca
>>> import numpy as np
>>> x = ca.SX.sym("x", 2); u = ca.SX.sym("u", 1); d = ca.SX.sym("d", 1)
>>> model = CasadiModel(x, u, d, ca.vertcat(x[1], u[0] + d[0]), dt=0.1, method="euler")
>>> model.discrete(np.array([0.0, 1.0]), np.array([2.0]), np.array([0.0]))
array([0.1, 1.2])
>>> model.jacobians(np.zeros(2), np.zeros(1), np.zeros(1)).A
array([[1. , 0.1],
       [0. , 1. ]])
"""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import NamedTuple

import casadi as ca
import numpy as np

from .._docs import fill_doc
from .._validate import positive
from ..errors import DimensionError, ParameterRangeError
from .discretization import check_method, discretize

__all__ = ["CasadiModel", "ModelJacobians", "ModelFunctions", "ModelLinearization", "jit_options"]

#: Expressions accepted for ``f`` and ``h``: an SX column, or a sequence of scalar SX / numbers.
Expression = ca.SX | Sequence[ca.SX | float]

#: Largest number of cached ``Function.map`` objects (one per batch size and function).
_MAP_CACHE_SIZE = 32


def jit_options() -> dict:
    """``casadi.Function`` options that compile with the system C compiler (``-O2``), with the
    generated source and objects in the temporary directory (not the working directory)."""
    return {
        "jit": True,
        "compiler": "shell",
        "jit_name": "drise_jit",
        "jit_options": {"flags": ["-O2"], "verbose": False, "directory": tempfile.gettempdir().rstrip("/") + "/"},
    }


class ModelJacobians(NamedTuple):
    """Jacobians of the discrete map ``F(x, u, d)`` at one point (paper eq. (1)).

    For a batch, each field gets a leading axis of length ``N``.

    Attributes
    ----------
    A : ndarray, shape (n, n) or (N, n, n)
        ``A_k = dF/dx``, the state matrix of eq. (1).
    B : ndarray, shape (n, m) or (N, n, m)
        ``B_k = dF/du``, the known-input matrix (``m = 0`` columns without known input).
    G : ndarray, shape (n, p) or (N, n, p)
        ``G_k = dF/dd``, the unknown-input matrix.
    """

    A: np.ndarray  #: shape (n, n), dF/dx
    B: np.ndarray  #: shape (n, m), dF/du
    G: np.ndarray  #: shape (n, p), dF/dd


class ModelLinearization(NamedTuple):
    """The discrete map, its Jacobians, and the output map and its Jacobian at the *next* state, at
    ``N`` points (:meth:`CasadiModel.linearize_batch`): one extended-filter prediction."""

    x_next: np.ndarray  #: shape (N, n), F(x, u, d)
    A: np.ndarray  #: shape (N, n, n), dF/dx at (x, u, d)
    B: np.ndarray  #: shape (N, n, m), dF/du at (x, u, d)
    G: np.ndarray  #: shape (N, n, p), dF/dd at (x, u, d)
    y: np.ndarray  #: shape (N, l), h(x_next)
    C: np.ndarray  #: shape (N, l, n), dh/dx at x_next


class ModelFunctions(NamedTuple):
    """The ``casadi.Function`` objects of a model, with named inputs and outputs.

    Useful to embed the model in a CasADi NLP (for example moving-horizon estimation).

    Attributes
    ----------
    f : casadi.Function
        ``(x, u, d) -> xdot``, the continuous dynamics.
    F : casadi.Function
        ``(x, u, d) -> x_next``, the discrete map (the chosen scheme over one ``dt``).
    jacobians : casadi.Function
        ``(x, u, d) -> (A, B, G)``, the Jacobians of ``F``.
    h : casadi.Function
        ``x -> y``, the output map.
    C : casadi.Function
        ``x -> C``, the output Jacobian ``dh/dx``.
    """

    f: ca.Function  #: (x, u, d) -> (xdot), continuous dynamics
    F: ca.Function  #: (x, u, d) -> (x_next), discrete map
    jacobians: ca.Function  #: (x, u, d) -> (A, B, G), Jacobians of the discrete map
    h: ca.Function  #: (x) -> (y), output map
    C: ca.Function  #: (x) -> (C), output Jacobian


class CasadiModel:
    """Discrete-time model ``x_{k+1} = F(x_k, u_k, d_k)``, ``y_k = h(x_k)`` from CasADi symbols.

    Parameters
    ----------
    x : casadi.SX, shape (n, 1)
        State symbols (``casadi.SX.sym``, or a ``vertcat`` of scalar symbols), ``n >= 1``.
    u : casadi.SX, shape (m, 1)
        Known control symbols, ``m >= 0`` (``casadi.SX.sym("u", 0)`` for none).
    d : casadi.SX, shape (p, 1)
        Unknown input symbols, ``p >= 0``.
    f : casadi.SX, shape (n, 1), or sequence of n scalar expressions
        Continuous dynamics ``x' = f(x, u, d)``; may only contain the symbols ``x, u, d``.
    dt : float
        Sampling interval, ``dt > 0``.
    h : casadi.SX, shape (l, 1), or sequence of l scalar expressions, optional
        Output map ``y = h(x)``; may only depend on ``x``. Default: ``y = x`` (all states measured).
    method : {"rk4", "euler"}
        Discretisation scheme (zero-order hold on ``u`` and ``d``), default ``"rk4"``.
    substeps : int
        Number of scheme steps per interval ``dt``, default 1.
    name : str
        Model name, used as prefix of the ``casadi.Function`` names.
    state_names, control_names, input_names, output_names : sequence of str, optional
        Component names. Defaults: the names of the CasADi symbols (``x_0, x_1, ...`` for
        ``SX.sym("x", n)``); outputs default to the state names when ``h`` is omitted and to
        ``y_0, y_1, ...`` otherwise.
    parameters : mapping of str to float, optional
        Physical constants of the model, kept (read-only) for reference.
    jit : bool
        Compile the fused function of :meth:`linearize_batch` with the C compiler (once, on first
        use; about 0.1-1 s). Default False (CasADi's virtual machine). Without a working compiler a
        ``RuntimeWarning`` is issued and the virtual machine is used. Same numbers either way.

    Raises
    ------
    TypeError
        If a symbol or expression is not a ``casadi.SX``.
    DimensionError
        If a symbol is not a column, ``f`` does not have ``n`` rows, or a name list has the wrong length.
    ValueError
        If ``x, u, d`` are not independent pure symbols, ``f`` contains other symbols, ``h`` depends
        on anything but ``x``, or ``method`` is unknown.
    ParameterRangeError
        If ``dt <= 0`` (or is not finite) or ``substeps < 1``.

    Notes
    -----
    All ``casadi.Function`` objects are built in the constructor; ``Function.map`` objects for the
    batched methods are built on first use for a batch size and cached.
    """

    def __init__(
        self,
        x: ca.SX,
        u: ca.SX,
        d: ca.SX,
        f: Expression,
        *,
        dt: float,
        h: Expression | None = None,
        method: str = "rk4",
        substeps: int = 1,
        name: str = "model",
        state_names: Sequence[str] | None = None,
        control_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        parameters: Mapping[str, float] | None = None,
        jit: bool = False,
    ) -> None:
        for arg, sym in (("x", x), ("u", u), ("d", d)):
            _check_symbols(arg, sym)
        if x.numel() == 0:
            raise DimensionError("x must have at least one state, got shape (0, 1)")
        _check_independent(x, u, d)
        self._dt = positive("dt", dt)
        self._method = check_method(method)
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ParameterRangeError(f"substeps must be an integer >= 1, got {substeps!r}")
        self._substeps = int(substeps)
        self._name = str(name)

        n, m, p = x.numel(), u.numel(), d.numel()
        f_expr = _as_column("f", f)
        if f_expr.shape != (n, 1):
            raise DimensionError(f"f must have shape ({n}, 1) (one row per state), got {f_expr.shape}")
        _check_free("f", f_expr, ca.vertcat(x, u, d), "x, u, d")
        if h is None:
            y_expr = x
        else:
            y_expr = _as_column("h", h)
            if y_expr.numel() == 0:
                raise DimensionError("h must have at least one output, got shape (0, 1)")
            _check_free("h", y_expr, x, "the state x")

        xud, io = [x, u, d], ["x", "u", "d"]
        f_fun = ca.Function(f"{self._name}_f", xud, [f_expr], io, ["xdot"])
        x_next = discretize(f_fun, x, u, d, self._dt, self._method, self._substeps)
        F_fun = ca.Function(f"{self._name}_F", xud, [x_next], io, ["x_next"])
        jac_fun = ca.Function(
            f"{self._name}_jacobians",
            xud,
            [ca.jacobian(x_next, x), ca.jacobian(x_next, u), ca.jacobian(x_next, d)],
            io,
            ["A", "B", "G"],
        )
        h_fun = ca.Function(f"{self._name}_h", [x], [y_expr], ["x"], ["y"])
        C_fun = ca.Function(f"{self._name}_C", [x], [ca.jacobian(y_expr, x)], ["x"], ["C"])
        self._functions = ModelFunctions(f_fun, F_fun, jac_fun, h_fun, C_fun)
        # linearize_batch: F, A^T, B^T, G^T, h(F), C(F)^T, dense; a transposed (r, c) block, mapped
        # over N columns, has the memory layout of a C-ordered (N, r, c) array of the blocks
        A_s, B_s, G_s = jac_fun(x, u, d)
        lin_out = [
            x_next,
            ca.densify(A_s.T),
            ca.densify(B_s.T),
            ca.densify(G_s.T),
            h_fun(x_next),
            ca.densify(C_fun(x_next).T),
        ]
        self._lin_args = (xud, lin_out, io, ["x_next", "At", "Bt", "Gt", "y", "Ct"])
        self._lin_fun: ca.Function | None = None
        self.jit = jit
        self._n, self._m, self._p, self._l = n, m, p, y_expr.numel()

        default_out = _symbol_names(x) if h is None else [f"y_{i}" for i in range(self._l)]
        self._state_names = _names("state_names", state_names, _symbol_names(x), n)
        self._control_names = _names("control_names", control_names, _symbol_names(u), m)
        self._input_names = _names("input_names", input_names, _symbol_names(d), p)
        if h is None and output_names is None:
            self._output_names = self._state_names
        else:
            self._output_names = _names("output_names", output_names, default_out, self._l)
        self._parameters = MappingProxyType({str(k): float(v) for k, v in (parameters or {}).items()})
        self._maps: dict[tuple[str, int], ca.Function] = {}

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of states."""
        return self._n

    @property
    def m(self) -> int:
        """Number of known control inputs."""
        return self._m

    @property
    def p(self) -> int:
        """Number of unknown inputs."""
        return self._p

    @property
    def l(self) -> int:  # noqa: E743 - the paper's symbol for the output dimension
        """Number of outputs (measurements)."""
        return self._l

    @property
    def dt(self) -> float:
        """Sampling interval of the discrete map."""
        return self._dt

    @property
    def method(self) -> str:
        """Discretisation scheme, ``"rk4"`` or ``"euler"``."""
        return self._method

    @property
    def substeps(self) -> int:
        """Scheme steps per sampling interval."""
        return self._substeps

    @property
    def name(self) -> str:
        """Model name."""
        return self._name

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the n state components."""
        return self._state_names

    @property
    def control_names(self) -> tuple[str, ...]:
        """Names of the m known control inputs."""
        return self._control_names

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the p unknown inputs."""
        return self._input_names

    @property
    def output_names(self) -> tuple[str, ...]:
        """Names of the l outputs."""
        return self._output_names

    @property
    def parameters(self) -> Mapping[str, float]:
        """Read-only physical constants given at construction."""
        return self._parameters

    @property
    def jit(self) -> bool:
        """Whether :meth:`linearize_batch` uses a C-compiled function (settable; constructor docs)."""
        return self._jit

    @jit.setter
    def jit(self, value: bool) -> None:
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"jit must be a bool, got {type(value).__name__}")
        self._jit = bool(value)
        self._lin_fun = None
        self._maps = {k: v for k, v in getattr(self, "_maps", {}).items() if k[0] != "linearize"}

    @property
    def functions(self) -> ModelFunctions:
        """The underlying ``casadi.Function`` objects (named inputs and outputs)."""
        return self._functions

    def __repr__(self) -> str:
        return (
            f"CasadiModel(name={self._name!r}, n={self._n}, m={self._m}, p={self._p}, l={self._l}, "
            f"dt={self._dt!r}, method={self._method!r}, substeps={self._substeps})"
        )

    # ------------------------------------------------------------------ single point
    @fill_doc
    def f(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Continuous dynamics ``x' = f(x, u, d)``.

        Parameters
        ----------
        {model_point}

        Returns
        -------
        ndarray, shape (n,)
        """
        out = self._functions.f(*self._point(x, u, d))
        return _vec(out)

    @fill_doc
    def discrete(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Discrete map ``x_{k+1} = F(x_k, u_k, d_k)`` (noise-free part of eq. (1)).

        Parameters
        ----------
        {model_point}

        Returns
        -------
        ndarray, shape (n,)
        """
        return _vec(self._functions.F(*self._point(x, u, d)))

    @fill_doc
    def jacobians(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> ModelJacobians:
        """Jacobians ``A = dF/dx``, ``B = dF/du``, ``G = dF/dd`` of the discrete map at ``(x, u, d)``.

        Parameters
        ----------
        {model_point}

        Returns
        -------
        ModelJacobians
            ``A`` shape (n, n), ``B`` shape (n, m), ``G`` shape (n, p).
        """
        A, B, G = self._functions.jacobians(*self._point(x, u, d))
        return ModelJacobians(_mat(A), _mat(B), _mat(G))

    def output(self, x: np.ndarray) -> np.ndarray:
        """Output ``y = h(x)``.

        Parameters
        ----------
        x : ndarray, shape (n,)

        Returns
        -------
        ndarray, shape (l,)
        """
        return _vec(self._functions.h(_vector("x", x, self._n)))

    def output_jacobian(self, x: np.ndarray) -> np.ndarray:
        """Output Jacobian ``C = dh/dx`` at ``x``.

        Parameters
        ----------
        x : ndarray, shape (n,)

        Returns
        -------
        ndarray, shape (l, n)
        """
        return _mat(self._functions.C(_vector("x", x, self._n)))

    # ------------------------------------------------------------------ batches
    @fill_doc
    def f_batch(self, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Continuous dynamics at ``N`` points.

        Parameters
        ----------
        {model_batch}

        Returns
        -------
        ndarray, shape (N, n)
            Row ``i`` is ``f(X[i], U[i], D[i])``.
        """
        return self._state_rows("f", X, U, D)

    @fill_doc
    def discrete_batch(self, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Discrete map at ``N`` points (``casadi.Function.map``).

        Parameters
        ----------
        {model_batch}

        Returns
        -------
        ndarray, shape (N, n)
            Row ``i`` is ``F(X[i], U[i], D[i])``.
        """
        return self._state_rows("F", X, U, D)

    @fill_doc
    def jacobians_batch(self, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> ModelJacobians:
        """Jacobians of the discrete map at ``N`` points.

        Parameters
        ----------
        {model_batch}

        Returns
        -------
        ModelJacobians
            ``A`` shape (N, n, n), ``B`` shape (N, n, m), ``G`` shape (N, n, p).
        """
        args, N = self._batch_args(X, U, D)
        n, m, p = self._n, self._m, self._p
        if N == 0:
            return ModelJacobians(np.zeros((0, n, n)), np.zeros((0, n, m)), np.zeros((0, n, p)))
        A, B, G = self._mapped("jacobians", N)(*args)
        return ModelJacobians(_stack(A, N, n, n), _stack(B, N, n, m), _stack(G, N, n, p))

    def output_batch(self, X: np.ndarray) -> np.ndarray:
        """Output at ``N`` states.

        Parameters
        ----------
        X : ndarray, shape (N, n)

        Returns
        -------
        ndarray, shape (N, l)
        """
        Xa, N = self._states(X)
        if N == 0:
            return np.zeros((0, self._l))
        return _rows(self._mapped("h", N)(Xa.T))

    def output_jacobian_batch(self, X: np.ndarray) -> np.ndarray:
        """Output Jacobians at ``N`` states.

        Parameters
        ----------
        X : ndarray, shape (N, n)

        Returns
        -------
        ndarray, shape (N, l, n)
        """
        Xa, N = self._states(X)
        if N == 0:
            return np.zeros((0, self._l, self._n))
        return _stack(self._mapped("C", N)(Xa.T), N, self._l, self._n)

    @fill_doc
    def linearize_batch(self, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> ModelLinearization:
        """One extended-filter prediction at ``N`` points in one mapped call of a fused function.

        The same numbers as ``discrete_batch``, ``jacobians_batch`` at ``(X, U, D)`` and
        ``output_batch``, ``output_jacobian_batch`` at the next states (tested to the last bit),
        but one ``Function.map`` call whose results are written straight into numpy arrays
        (``casadi.Function.buffer``), and compiled when :attr:`jit` is set.

        Parameters
        ----------
        {model_batch}

        Returns
        -------
        ModelLinearization
            ``x_next = F(X, U, D)`` (N, n); ``A, B, G`` (N, n, n|m|p) at ``(X, U, D)``;
            ``y = h(x_next)`` (N, l) and ``C = dh/dx`` (N, l, n) at ``x_next``.
        """
        args, N = self._batch_args(X, U, D)
        n, m, p, l = self._n, self._m, self._p, self._l
        shapes = ((N, n), (N, n, n), (N, n, m), (N, n, p), (N, l), (N, l, n))
        out = tuple(np.empty(s) for s in shapes)
        if N == 0:
            return ModelLinearization(*out)
        fb, call = self._mapped("linearize", N).buffer()
        keep = [np.ascontiguousarray(a.T) for a in args]  # (N, k) rows: the column-major (k, N) input
        for i, a in enumerate(keep):
            fb.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # casadi's stubs want a size; the binding reads the buffer's
        for i, a in enumerate(out):
            fb.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # casadi's stubs want a size; the binding reads the buffer's
        call()
        if fb.ret() != 0:  # pragma: no cover - the SX functions have no failure mode
            raise RuntimeError(f"casadi evaluation of {self._name}_linearize failed (code {fb.ret()})")
        return ModelLinearization(*out)

    # ------------------------------------------------------------------ helpers
    def _linearization(self) -> ca.Function:
        """The fused function of :meth:`linearize_batch` (built, and compiled if :attr:`jit`, once)."""
        if self._lin_fun is None:
            xud, outs, io, names = self._lin_args
            name = f"{self._name}_linearize"
            fun = None
            if self._jit:
                try:
                    fun = ca.Function(name, xud, outs, io, names, jit_options())
                except Exception as exc:  # no C compiler, or it failed: the virtual machine instead
                    warnings.warn(
                        f"CasADi jit compilation of {name} failed ({exc}); using the (slower) virtual machine",
                        RuntimeWarning,
                        stacklevel=4,
                    )
            self._lin_fun = fun if fun is not None else ca.Function(name, xud, outs, io, names)
        return self._lin_fun

    def _point(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, ...]:
        return (_vector("x", x, self._n), _vector("u", u, self._m), _vector("d", d, self._p))

    def _states(self, X: np.ndarray) -> tuple[np.ndarray, int]:
        """``X`` checked as ``N`` states, shape (N, n), and ``N``."""
        Xa = _matrix("X", X, self._n)
        return Xa, Xa.shape[0]

    def _batch_args(self, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> tuple[tuple[np.ndarray, ...], int]:
        Xa, N = self._states(X)
        Ua = _matrix("U", U, self._m, N)
        Da = _matrix("D", D, self._p, N)
        return (Xa.T, Ua.T, Da.T), N

    def _state_rows(self, which: str, X: np.ndarray, U: np.ndarray, D: np.ndarray) -> np.ndarray:
        """The state-valued function ``which`` (``"f"`` or ``"F"``) at ``N`` points, shape (N, n)."""
        args, N = self._batch_args(X, U, D)
        if N == 0:
            return np.zeros((0, self._n))
        return _rows(self._mapped(which, N)(*args))

    def _mapped(self, which: str, N: int) -> ca.Function:
        key = (which, N)
        fun = self._maps.get(key)
        if fun is None:
            if len(self._maps) >= _MAP_CACHE_SIZE:
                self._maps.clear()
            base = self._linearization() if which == "linearize" else getattr(self._functions, which)
            fun = base.map(N)
            self._maps[key] = fun
        return fun


# ---------------------------------------------------------------------- validation
def _check_symbols(arg: str, sym: object) -> None:
    if not isinstance(sym, ca.SX):
        raise TypeError(f"{arg} must be a casadi.SX column of symbols (casadi.SX.sym), got {type(sym).__name__}")
    if sym.numel() > 0 and sym.size2() != 1:
        raise DimensionError(f"{arg} must be a column of symbols, shape ({sym.numel()}, 1), got {sym.shape}")
    if not sym.is_valid_input():
        raise ValueError(f"{arg} must contain only pure symbols (casadi.SX.sym), not expressions or constants")


def _check_independent(x: ca.SX, u: ca.SX, d: ca.SX) -> None:
    for (na, a), (nb, b) in ((("x", x), ("u", u)), (("x", x), ("d", d)), (("u", u), ("d", d))):
        if a.numel() and b.numel() and ca.depends_on(a, b):
            raise ValueError(f"{na} and {nb} must be independent symbols; they share components")


def _as_column(arg: str, expr: object) -> ca.SX:
    if isinstance(expr, ca.SX):
        out = expr
    elif isinstance(expr, (list, tuple)):
        try:
            out = ca.vertcat(*[ca.SX(e) for e in expr]) if expr else ca.SX(0, 1)
        except (NotImplementedError, TypeError, RuntimeError) as exc:
            raise TypeError(f"{arg} must be a casadi.SX or a sequence of scalar casadi.SX / numbers") from exc
    else:
        raise TypeError(f"{arg} must be a casadi.SX or a sequence of scalar casadi.SX, got {type(expr).__name__}")
    if out.numel() > 0 and out.size2() != 1:
        raise DimensionError(f"{arg} must be a column expression, shape ({out.numel()}, 1), got {out.shape}")
    return out


def _check_free(arg: str, expr: ca.SX, allowed: ca.SX, allowed_desc: str) -> None:
    free = [s for s in ca.symvar(expr) if allowed.numel() == 0 or not ca.depends_on(s, allowed)]
    if free:
        names = ", ".join(s.name() for s in free)
        raise ValueError(f"{arg} may only depend on {allowed_desc}; it also contains the symbols [{names}]")


def _symbol_names(sym: ca.SX) -> list[str]:
    return [sym[i].name() for i in range(sym.numel())]


def _names(arg: str, given: Sequence[str] | None, default: list[str], size: int) -> tuple[str, ...]:
    if given is None:
        return tuple(default)
    if isinstance(given, str):
        raise TypeError(f"{arg} must be a sequence of strings, not a single string")
    names = tuple(str(s) for s in given)
    if len(names) != size:
        raise DimensionError(f"{arg} must have {size} entries, got {len(names)}")
    return names


def _vector(name: str, value: object, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise DimensionError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr


def _matrix(name: str, value: object, cols: int, rows: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != cols or (rows is not None and arr.shape[0] != rows):
        expected = f"({'N' if rows is None else rows}, {cols})"
        hint = "" if rows is None else f" (N = {rows} from X)"
        raise DimensionError(f"{name} must have shape {expected}{hint}, got {arr.shape}")
    return arr


# ---------------------------------------------------------------------- conversion
def _vec(dm: ca.DM) -> np.ndarray:
    return dm.full().ravel()


def _mat(dm: ca.DM) -> np.ndarray:
    return dm.full()


def _rows(dm: ca.DM) -> np.ndarray:
    return np.ascontiguousarray(dm.full().T)


def _stack(dm: ca.DM, N: int, r: int, c: int) -> np.ndarray:
    """``[M_0, M_1, ..., M_{N-1}]`` (shape (r, N c)) from ``Function.map`` -> shape (N, r, c)."""
    return np.ascontiguousarray(dm.full().reshape(r, N, c).transpose(1, 0, 2))
