"""Linear time-varying systems (the paper's equation (1)).

    x_{k+1} = A_k x_k + B_k u_k + G_k d_k + w_k,     w_k ~ (0, Q_k)
    y_k     = C_k x_k + v_k,                           v_k ~ (0, R_k)

Each matrix may be a constant array, a sequence indexed by the time step ``k`` (entry ``k`` is the
matrix at time ``k``) or a callable ``k -> array``. Validation happens once, at the boundary:
constant matrices when the system is built, sequences and callables when the matrices of a horizon
are materialised by :meth:`LTVSystem.horizon` (the filters call it once per ``run``).

Time convention used by every filter: step ``k = i + 1`` of a run uses ``A_i, B_i, G_i, Q_i`` (the
transition from ``i`` to ``i + 1``) and ``C_{i+1}, R_{i+1}`` (the measurement ``y_{i+1}``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from .errors import ArgumentTypeError, DimensionError, ParameterRangeError, RankConditionError
from .linalg import check_symmetric_psd, input_rank, input_rank_message

__all__ = ["LTVSystem", "Horizon", "MatrixSpec"]

MatrixSpec = np.ndarray | Sequence[Any] | Callable[[int], Any]


class Horizon(NamedTuple):
    """Matrices of steps ``k = k0 + 1, ..., k0 + N`` stacked along a leading axis of length N.

    Row ``i`` holds ``A_{k0+i}, B_{k0+i}, G_{k0+i}, Q_{k0+i}`` and ``C_{k0+i+1}, R_{k0+i+1}``.
    ``B`` is ``None`` without known input and ``G`` is ``None`` without unknown input.
    """

    A: np.ndarray  #: (N, n, n)
    B: np.ndarray | None  #: (N, n, m)
    G: np.ndarray | None  #: (N, n, p)
    Q: np.ndarray  #: (N, n, n)
    C: np.ndarray  #: (N, l, n)
    R: np.ndarray  #: (N, l, l)


class _Matrix:
    """One system matrix in one of its three forms, with its expected shape."""

    #: the matrix (constant, (r, c)) or the stack (sequence, (T, r, c)); empty for a callable
    spec: npt.NDArray[np.float64]
    #: the callable ``k -> matrix`` (kind "callable" only)
    fn: Callable[[int], Any] | None

    def __init__(self, name: str, spec: MatrixSpec) -> None:
        self.name = name
        self.fn = None
        if callable(spec):
            self.kind = "callable"
            self.fn = spec
            self.spec = np.empty((0, 0))
        elif isinstance(spec, np.ndarray) and spec.ndim == 2:
            self.kind = "constant"
            self.spec = np.array(spec, dtype=float)
        elif isinstance(spec, np.ndarray) and spec.ndim == 3:
            self.kind = "sequence"
            self.spec = np.array(spec, dtype=float)
        elif isinstance(spec, (list, tuple)):
            arr = np.asarray(spec, dtype=float)
            if arr.ndim == 2:
                self.kind, self.spec = "constant", arr
            elif arr.ndim == 3:
                self.kind, self.spec = "sequence", arr
            else:
                raise DimensionError(
                    f"{name} must be a 2-D matrix, a sequence of matrices or a callable, "
                    f"got an array with {arr.ndim} dimensions"
                )
        else:
            raise DimensionError(
                f"{name} must be an array, a sequence of arrays or a callable k -> array, got {type(spec).__name__}"
            )

    def shape_at(self, k: int) -> tuple[int, ...]:
        """Shape of the matrix (a callable is evaluated at time ``k``)."""
        if self.kind == "callable":
            return tuple(self.at_steps(np.array([k]))[0].shape)
        return tuple(self.spec.shape[-2:])

    def at_steps(self, ks: np.ndarray) -> np.ndarray:
        """Stack the matrices at the times ``ks`` (1-D int array)."""
        if self.kind == "constant":
            return np.broadcast_to(self.spec, (len(ks),) + self.spec.shape)
        if self.kind == "sequence":
            if len(ks) and (ks.max() >= self.spec.shape[0] or ks.min() < 0):
                raise DimensionError(
                    f"{self.name} is a sequence of {self.spec.shape[0]} matrices but time steps "
                    f"{int(ks.min())}..{int(ks.max())} are needed (entry k is the matrix at time k)"
                )
            return self.spec[ks]
        mats = []
        shape0 = None
        for k in ks:
            assert self.fn is not None  # kind == "callable"
            M = np.asarray(self.fn(int(k)), dtype=float)
            if M.ndim != 2:
                raise DimensionError(f"{self.name}(k) must return a 2-D matrix, got shape {M.shape} at time step {k}")
            if shape0 is None:
                shape0 = M.shape
            elif M.shape != shape0:
                raise DimensionError(f"{self.name} at time step {k} must have shape {shape0}, got {M.shape}")
            mats.append(M)
        if not mats:
            return np.zeros((0, 0, 0))
        return np.stack(mats)


@dataclass(frozen=True, init=False)
class LTVSystem:
    """A linear time-varying system with optional known (B) and unknown (G) inputs.

    Parameters
    ----------
    A : array (n, n), sequence of arrays, or callable ``k -> array``
        State transition ``A_k``.
    C : array (l, n), sequence or callable
        Measurement matrix ``C_k``.
    Q : array (n, n), sequence or callable
        Process-noise covariance ``Q_k``, symmetric PSD.
    R : array (l, l), sequence or callable
        Measurement-noise covariance ``R_k``, symmetric positive definite.
    B : array (n, m), sequence or callable, optional
        Known-input matrix ``B_k``.
    G : array (n, p), sequence or callable, optional
        Unknown-input matrix ``G_k``; requires ``rank(C_k G_{k-1}) = p`` (Assumption 2).

    Raises
    ------
    DimensionError, SymmetryError, NotPSDError, NotPositiveDefiniteError, RankConditionError
        All subclasses of :class:`ValueError`; the message names the matrix, the time step and
        the expected versus actual value. Constant matrices are checked here, time-varying ones
        when a horizon is materialised.

    Examples
    --------
    >>> import numpy as np
    >>> sys = LTVSystem(A=np.eye(2), C=np.eye(2), Q=0.1 * np.eye(2), R=np.eye(2), G=np.eye(2))
    >>> sys.n, sys.l, sys.p, sys.m
    (2, 2, 2, 0)

    Equality and hashing are by value: two systems are equal when they have the same matrices
    (``A, C, Q, R`` and the same of ``B``, ``G``) in the same form with the same entries
    (constants and sequences compared exactly), a callable matrix only when it is the same
    function object.
    """

    n: int
    l: int
    m: int
    p: int
    if TYPE_CHECKING:  # set in __init__, not a dataclass field (equality is by _key)
        _mats: dict[str, _Matrix]

    def __init__(
        self,
        A: MatrixSpec,
        C: MatrixSpec,
        Q: MatrixSpec,
        R: MatrixSpec,
        B: MatrixSpec | None = None,
        G: MatrixSpec | None = None,
    ) -> None:
        for name, spec in (("A", A), ("C", C), ("Q", Q), ("R", R), ("B", B), ("G", G)):
            if _is_state_space(spec):  # callable, so it would be taken as k -> matrix
                raise DimensionError(
                    f"{name} is a state-space system ({type(spec).__name__} with attributes A, B, C), "
                    f"not a matrix, sequence or callable k -> matrix; use "
                    f"LTVSystem.from_statespace(sys, Q=..., R=...) to build a system from it"
                )
        mats = {"A": _Matrix("A", A), "C": _Matrix("C", C), "Q": _Matrix("Q", Q), "R": _Matrix("R", R)}
        if B is not None:
            mats["B"] = _Matrix("B", B)
        if G is not None:
            mats["G"] = _Matrix("G", G)
        # dimensions from A (time 0) and C (time 1)
        A_shape = mats["A"].shape_at(0)
        if A_shape[0] != A_shape[1]:
            raise DimensionError(f"A must be square (n, n), got shape {A_shape}")
        n = A_shape[0]
        l = mats["C"].shape_at(1)[0]
        m = mats["B"].shape_at(0)[1] if "B" in mats else 0
        p = mats["G"].shape_at(0)[1] if "G" in mats else 0
        if n == 0 or l == 0:
            raise DimensionError(f"a system needs at least one state and one measurement, got n = {n}, l = {l}")
        if "G" in mats and p == 0:
            raise DimensionError("G has no columns: pass G=None for a system without unknown input")
        if p > l:
            raise RankConditionError(
                f"G has p = {p} columns but only l = {l} measurements: rank(C_k G_(k-1)) = p "
                f"(Assumption 2) needs p <= l"
            )
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "l", l)
        object.__setattr__(self, "m", m)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "_mats", mats)
        # validate whatever is constant now
        for name, mt in mats.items():
            if mt.kind == "constant":
                self._check_one(name, mt.spec[None], None)
        if self.is_time_invariant:
            self.horizon(0, 1)  # the rank condition

    def _key(self) -> tuple[Any, ...]:
        """What equality and the hash compare: per matrix its form and its entries (or the callable)."""
        parts: list[Any] = [self.n, self.l, self.m, self.p]
        for name in sorted(self._mats):
            mt = self._mats[name]
            if mt.kind == "callable":
                parts.append((name, "callable", id(mt.fn)))
            else:  # + 0.0 maps -0.0 to 0.0, so that equal arrays have equal bytes
                parts.append((name, mt.kind, mt.spec.shape, (mt.spec + 0.0).tobytes()))
        return tuple(parts)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LTVSystem):
            return NotImplemented
        if self is other:
            return True
        mine, theirs = self._mats, other._mats
        if (self.n, self.l, self.m, self.p) != (other.n, other.l, other.m, other.p) or mine.keys() != theirs.keys():
            return False
        for name, mt in mine.items():
            ot = theirs[name]
            if mt.kind != ot.kind:
                return False
            if mt.kind == "callable":
                if mt.fn is not ot.fn:
                    return False
            elif not np.array_equal(mt.spec, ot.spec):
                return False
        return True

    def __hash__(self) -> int:
        return hash(self._key())

    @classmethod
    def from_statespace(
        cls,
        sys: Any,
        *,
        Q: MatrixSpec,
        R: MatrixSpec,
        G: MatrixSpec | None = None,
    ) -> LTVSystem:
        """A time-invariant system from a discrete-time state-space model (e.g. python-control's).

        ``x_{k+1} = A x_k + B u_k + G d_k + w_k``, ``y_k = C x_k + v_k`` with ``A, B, C`` of ``sys``
        (duck-typed: any object with attributes ``A, B, C, D, dt``; python-control need not be
        installed). ``B`` is the known-input matrix when ``sys`` has inputs (``m > 0``).

        Parameters
        ----------
        sys : object with ``A, B, C, D, dt``
            Discrete-time model: ``dt`` is a positive sampling time or ``True`` (python-control's
            "discrete, unspecified sampling time"). ``D`` must be zero (``y`` has no feedthrough
            of ``u`` in the paper's model).
        Q, R : array, sequence or callable
            Process- and measurement-noise covariances, as for :class:`LTVSystem`.
        G : array, sequence or callable, optional
            Unknown-input matrix.

        Raises
        ------
        TypeError
            ``sys`` lacks one of the attributes ``A, B, C, D, dt``.
        ParameterRangeError
            ``sys`` is continuous-time (``dt == 0``) or has no timebase (``dt is None``):
            discretise it first (python-control: ``sys.sample(Ts)`` or ``control.c2d(sys, Ts)``).
        DimensionError
            ``D`` is not zero, or a matrix has the wrong shape (as for :class:`LTVSystem`).

        Examples
        --------
        >>> from types import SimpleNamespace
        >>> ss = SimpleNamespace(A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.0], [0.1]], C=[[1.0, 0.0]],
        ...                      D=[[0.0]], dt=0.1)
        >>> sys = LTVSystem.from_statespace(ss, Q=0.01 * np.eye(2), R=[[0.5]])
        >>> sys.n, sys.l, sys.m, sys.p
        (2, 1, 1, 0)
        """
        missing = [a for a in ("A", "B", "C", "D", "dt") if not hasattr(sys, a)]
        if missing:
            raise ArgumentTypeError(
                f"sys must be a state-space model with attributes A, B, C, D and dt, "
                f"{type(sys).__name__} has no {', '.join(missing)}"
            )
        dt = sys.dt
        if isinstance(dt, (bool, np.bool_)):
            discrete = bool(dt)  # python-control: True = discrete, sampling time unspecified
        elif isinstance(dt, (int, float, np.integer, np.floating)):
            discrete = bool(np.isfinite(dt) and dt > 0)
        else:
            discrete = False
        if not discrete:
            kind = (
                "has no timebase (dt = None)"
                if dt is None
                else ("is continuous-time (dt = 0)" if dt == 0 else f"has an invalid sampling time dt = {dt!r}")
            )
            raise ParameterRangeError(
                f"sys {kind}: LTVSystem is discrete-time; discretise it first with a sampling "
                f"time dt > 0 (python-control: sys.sample(dt) or control.c2d(sys, dt))"
            )
        A_, B_, C_, D_ = (np.asarray(getattr(sys, a), dtype=float) for a in ("A", "B", "C", "D"))
        if D_.size and np.any(D_ != 0.0):
            raise DimensionError(
                f"sys.D must be zero (y_k = C x_k + v_k has no feedthrough of u_k), got max |D| = "
                f"{float(np.max(np.abs(D_))):.3g}"
            )
        B_arg = B_ if B_.ndim == 2 and B_.shape[1] > 0 else None
        return cls(A=A_, C=C_, Q=Q, R=R, B=B_arg, G=G)

    @property
    def has_known_input(self) -> bool:
        """True when the system has a known-input matrix B."""
        return self.m > 0 or "B" in self._mats

    @property
    def has_unknown_input(self) -> bool:
        """True when the system has an unknown-input matrix G."""
        return "G" in self._mats

    @property
    def is_time_invariant(self) -> bool:
        """True when every matrix is a constant array."""
        return all(mt.kind == "constant" for mt in self._mats.values())

    def expected_shape(self, name: str) -> tuple[int, int]:
        """Expected shape of matrix ``name``.

        Parameters
        ----------
        name : {"A", "B", "G", "Q", "C", "R"}
            The matrix.
        """
        n, l, m, p = self.n, self.l, self.m, self.p
        return {"A": (n, n), "B": (n, m), "G": (n, p), "Q": (n, n), "C": (l, n), "R": (l, l)}[name]

    def _check_one(self, name: str, stack: np.ndarray, ks: np.ndarray | None) -> None:
        """Validate a stack of matrices; ``ks`` are their time steps (``None``: a constant)."""
        exp = self.expected_shape(name)
        at = "" if ks is None else f" at time step {int(ks[0])}"
        if stack.shape[1:] != exp:
            raise DimensionError(f"{name}{at} must have shape {exp}, got {stack.shape[1:]}")
        if not np.all(np.isfinite(stack)):
            i = int(np.argwhere(~np.all(np.isfinite(stack), axis=(1, 2)))[0, 0])
            at = "" if ks is None else f" at time step {int(ks[i])}"
            raise DimensionError(f"{name}{at} contains NaN or inf")
        if name in ("Q", "R"):
            if ks is None:
                check_symmetric_psd(name, stack[0], definite=(name == "R"))
            elif not _is_broadcast(stack):  # constants were checked at construction
                check_symmetric_psd(
                    name,
                    stack,
                    definite=(name == "R"),
                    index_label="time step",
                    index_offset=int(ks[0]),
                )

    def horizon(self, k0: int, N: int) -> Horizon:
        """Materialise and validate the matrices of steps ``k0 + 1, ..., k0 + N``.

        Row ``i`` holds the transition matrices at time ``k0 + i`` and the measurement matrices at
        time ``k0 + i + 1``. Checks shapes, symmetry/PSD-ness of Q, positive definiteness of R and
        ``rank(C_{k} G_{k-1}) = p`` for every step.

        Parameters
        ----------
        k0 : int
            Time of the first transition (``>= 0``).
        N : int
            Number of steps.
        """
        ks_tr = np.arange(k0, k0 + N)
        ks_me = ks_tr + 1
        out: dict[str, np.ndarray] = {}
        for name, mt in self._mats.items():
            ks = ks_me if name in ("C", "R") else ks_tr
            stack = mt.at_steps(ks)
            if N and mt.kind != "constant":
                self._check_one(name, stack, ks)
            out[name] = stack
        G = out.get("G")
        if G is not None and N:
            ok, sv, tol = input_rank(out["C"], G)  # C_k G_{k-1}, shape (N, l, p): one verdict per step
            bad = np.flatnonzero(~np.atleast_1d(ok))
            if bad.size:
                i = int(bad[0])
                raise RankConditionError(input_rank_message(sv[i], tol[i], self.p, f"time step k = {int(ks_me[i])}"))
        return Horizon(out["A"], out.get("B"), G, out["Q"], out["C"], out["R"])

    def matrices_at(self, k: int) -> Horizon:
        """Matrices of the single step ``k`` (``A_{k-1}, ..., C_k, R_k``), each without the time axis.

        Parameters
        ----------
        k : int
            The step, ``k >= 1``.
        """
        h = self.horizon(k - 1, 1)
        return Horizon(h.A[0], None if h.B is None else h.B[0], None if h.G is None else h.G[0], h.Q[0], h.C[0], h.R[0])


def _is_state_space(spec: object) -> bool:
    """True for a state-space model object (python-control's StateSpace is callable)."""
    return callable(spec) and not isinstance(spec, np.ndarray) and all(hasattr(spec, a) for a in ("A", "B", "C"))


def _is_broadcast(stack: np.ndarray) -> bool:
    """True when ``stack`` is a broadcast view of a single matrix (zero stride on axis 0)."""
    return stack.strides[0] == 0
