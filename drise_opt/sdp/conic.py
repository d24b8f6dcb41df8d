"""Re-solve a compiled DPP cvxpy problem by calling Clarabel on cvxpy's own conic data.

A built :class:`~drise_opt.sdp.MinimaxProblem` is first solved through ``cvxpy.Problem.solve``
(cvxpy compiles the DPP problem then). Later solves with new parameter values go through
:class:`DirectClarabel`, which skips cvxpy's per-solve work (parameter checks, the reduction
chain, ``apply_parameters`` with its sparse-matrix re-assembly, solution unpacking: about
1.3 ms per solve at n = l = 4, as much as Clarabel's own time) and gives Clarabel *the same*
data:

* ``c, A, b`` are computed from cvxpy's compiled parameter-to-data map (the condensed tensor
  of ``ParamConeProg``: one sparse mat-vec) with the sparsity pattern cvxpy uses, so Clarabel
  sees bit-for-bit the problem that ``Problem.solve`` would hand it (same settings too);
* the values needed afterwards (a few variables, the dual matrix of one PSD constraint, the
  optimal value) are read straight from Clarabel's ``x`` and ``z``.

The map and the index bookkeeping rely on cvxpy internals (written against cvxpy 1.9), so both
are checked against cvxpy's public API once, in :meth:`DirectClarabel.prepare`, before they are
trusted: the data against what ``Problem.get_problem_data`` returns, and the read-out of one
check solve against ``Problem.unpack_results``. Anything unexpected (a cvxpy version that lays
the data out differently, a non-DPP problem, reduced parameters, an unsupported cone) switches
the object back to ``Problem.solve`` for good, with a ``RuntimeWarning``; the results are then
the same, only slower.

Note that a direct solve does not write into the cvxpy objects: after one, ``problem.value``,
``Variable.value`` and ``Constraint.dual_value`` still hold the last cvxpy solve.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

__all__ = ["BadSetting", "DirectClarabel", "DirectUnavailable", "clarabel_status"]


#: cvxpy options for Clarabel that are not Clarabel settings.
_CVXPY_ONLY = ("use_quad_obj", "accept_unknown")


class BadSetting(TypeError):
    """An unknown Clarabel setting or one of the wrong type (cvxpy raises a TypeError too)."""


class DirectUnavailable(RuntimeError):
    """The direct path cannot be used for this problem (the caller falls back to cvxpy)."""


def clarabel_status(status: object) -> str:
    """cvxpy's status string for a Clarabel ``SolverStatus`` (cvxpy's own table)."""
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    return CLARABEL.STATUS_MAP.get(str(status), cp.SOLVER_ERROR)


def _svec_index(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, column and scale of each entry of Clarabel's ``PSDTriangleConeT`` vector of a
    ``(k, k)`` matrix: the upper triangle by columns, off-diagonal entries times sqrt 2 (divided
    out on reading, as cvxpy does, so that the read-out matches cvxpy's to the last bit)."""
    rows, cols = np.triu_indices(k)
    order = np.lexsort((rows, cols))  # column-major order of the upper triangle
    rows, cols = rows[order], cols[order]
    scale = np.where(rows == cols, 1.0, np.sqrt(2.0))
    return rows, cols, scale


def _svec_to_full(z: np.ndarray, index: tuple[np.ndarray, np.ndarray, np.ndarray], k: int):
    """The full symmetric matrix of a ``PSDTriangleConeT`` vector (see :func:`_svec_index`)."""
    rows, cols, scale = index
    M = np.empty((k, k))
    vals = z / scale
    M[rows, cols] = vals
    M[cols, rows] = vals
    return M


class DirectClarabel:
    """Clarabel on the cached conic form of one DPP cvxpy problem.

    Parameters
    ----------
    problem : cvxpy.Problem
        A DPP problem whose parameters have no dimension-reducing attributes.
    variables : sequence of cvxpy.Variable
        Variables to read after a solve (:meth:`variables`).
    psd_constraints : sequence of cvxpy constraints
        PSD constraints whose dual matrices are read after a solve (:meth:`duals`).

    Attributes
    ----------
    available : bool or None
        ``None`` until :meth:`prepare` ran, then whether the direct path is in use.
    compiled : bool
        Set by :func:`~drise_opt.sdp.runner.run_problem` after the first (cvxpy) solve.
    last : clarabel.DefaultSolution or None
        Raw solution of the last direct solve.
    """

    def __init__(
        self,
        problem: cp.Problem,
        variables: Sequence[cp.Variable] = (),
        psd_constraints: Sequence[cp.Constraint] = (),
    ) -> None:
        self.problem = problem
        self._vars = list(variables)
        self._psd = list(psd_constraints)
        self.available: bool | None = None
        self.compiled = False  # set by the runner once cvxpy has solved (compiled) the problem
        self.reason = ""
        self.last = None
        self.value = float("nan")
        self._solver = None  # Clarabel solver kept for warm starts (``update``)

    # ------------------------------------------------------------------ setup
    def prepare(self, solver_opts: Mapping[str, Any]) -> bool:
        """Set up the direct path once (``solver_opts``: the Clarabel settings); False if unusable.

        Fetches cvxpy's compilation (``get_problem_data``; cached after the first cvxpy solve),
        builds the parameter map, checks it against cvxpy's data, then solves once directly
        with the Parameters' current values and checks the read-out against
        ``Problem.unpack_results``. Call it only when the Parameters hold values.
        """
        if self.available is not None:
            return self.available
        try:
            self._setup(solver_opts)
            ok = self._verify(solver_opts)
        except BadSetting:  # a bad solver option: cvxpy raises the same TypeError
            raise
        except Exception as exc:
            # an optimisation only: whatever goes wrong, fall back to cvxpy (same numbers)
            self.available, self.reason = False, f"{type(exc).__name__}: {exc}"
            warnings.warn(
                f"direct Clarabel path unavailable ({exc}); solving through cvxpy",
                RuntimeWarning,
                stacklevel=3,
            )
            return False
        if ok is None:  # the check solve did not reach "optimal": try again next time
            return False
        self.available = True
        return True

    def _setup(self, solver_opts: Mapping[str, Any]) -> None:
        from cvxpy.lin_ops.lin_op import CONSTANT_ID

        pr = self.problem
        if not pr.is_dpp():
            raise DirectUnavailable("problem is not DPP")
        data, chain, inv = pr.get_problem_data(cp.CLARABEL, solver_opts=dict(solver_opts))
        self._chain, self._inv = chain, inv
        pp = data.get("param_prob")
        if pp is None:
            raise DirectUnavailable("no parametrised conic program")
        try:
            pp.reduced_A.cache(False)
            tensor = pp.reduced_A.reduced_mat
            indices, indptr, shape = pp.reduced_A.problem_data_index
            qtensor = sp.csr_matrix(pp.q)
            nx = int(pp.x.size)
            id_to_col = dict(pp.param_id_to_col)
            total = int(pp.total_param_size)
            pvars = {v.id: v for v in pp.variables}
            var_cols = dict(pp.var_id_to_col)
            dims = data["dims"]
        except (AttributeError, TypeError, ValueError, KeyError) as exc:
            raise DirectUnavailable(f"unexpected cvxpy internals: {exc!r}") from exc

        # parameters: every column of the map must be one of the problem's own Parameters
        own = {p.id: p for p in pr.parameters()}
        self._params = []
        self._const_col = None
        for pid, col in id_to_col.items():
            if pid == CONSTANT_ID:
                self._const_col = int(col)
            elif pid in own:
                self._params.append((own[pid], int(col), int(own[pid].size)))
            else:
                raise DirectUnavailable("reduced parameters (symmetric/diag/... attributes)")
        if self._const_col is None:
            raise DirectUnavailable("no constant column in the parameter map")
        self._nparam = total + 1
        self._tensor = sp.csr_matrix(tensor)
        self._qtensor = qtensor
        m, ncols = (int(shape[0]), int(shape[1]))
        if ncols != nx + 1:
            raise DirectUnavailable("unexpected data layout")
        nnzA = int(indptr[nx])
        self._m, self._nx, self._nnzA = m, nx, nnzA
        self._A_indices = np.asarray(indices[:nnzA], dtype=np.int64)
        self._A_indptr = np.asarray(indptr[: nx + 1], dtype=np.int64)
        self._b_rows = np.asarray(indices[nnzA:], dtype=np.int64)
        self._P = sp.csc_matrix((nx, nx))
        self._A = None
        self._minimize = isinstance(pr.objective, cp.Minimize)

        # cones (the order cvxpy uses: zero, nonnegative, second order, PSD)
        import clarabel

        if dims.exp or getattr(dims, "p3d", None) or getattr(dims, "pnd", None):
            raise DirectUnavailable("unsupported cone type")
        cones = []
        if dims.zero:
            cones.append(clarabel.ZeroConeT(dims.zero))
        if dims.nonneg:
            cones.append(clarabel.NonnegativeConeT(dims.nonneg))
        cones += [clarabel.SecondOrderConeT(k) for k in dims.soc]
        cones += [clarabel.PSDTriangleConeT(k) for k in dims.psd]
        self._cones = cones

        # read-out: variable columns and PSD cone offsets in z
        self._var_slices = []
        for v in self._vars:
            if v.id not in var_cols or v.id not in pvars:
                raise DirectUnavailable(f"variable {v.name()} not in the conic program")
            size = int(pvars[v.id].size)
            if size == v.size:
                kind = "full"
            elif v.is_symmetric() and v.ndim == 2 and size == v.shape[0] * (v.shape[0] + 1) // 2:
                kind = "sym"
            else:
                raise DirectUnavailable(f"variable {v.name()} has an unexpected layout")
            tri = np.triu_indices(v.shape[0]) if kind == "sym" else None  # cvxpy: row by row
            self._var_slices.append((int(var_cols[v.id]), size, kind, tri))
        psd_in_order = [c for c in pr.constraints if isinstance(c, cp.constraints.PSD)]
        if len(psd_in_order) != len(dims.psd):
            raise DirectUnavailable("PSD cones do not match the PSD constraints")
        start = dims.zero + dims.nonneg + sum(dims.soc)
        offsets = []
        for k in dims.psd:
            offsets.append((start, int(k)))
            start += int(k) * (int(k) + 1) // 2
        self._psd_slices = []
        for c in self._psd:
            j = next(i for i, cc in enumerate(psd_in_order) if cc is c)
            off, k = offsets[j]
            if k != c.args[0].shape[0]:
                raise DirectUnavailable("PSD cone size mismatch")
            self._psd_slices.append((off, k, _svec_index(k)))

        # the map must reproduce the data cvxpy just built from the same parameter values
        q, _, A, b = self._apply()
        same = (
            A.shape == data["A"].shape
            and np.array_equal(A.indptr, sp.csc_matrix(data["A"]).indptr)
            and np.array_equal(A.indices, sp.csc_matrix(data["A"]).indices)
            and np.allclose(A.data, sp.csc_matrix(data["A"]).data, rtol=0, atol=1e-13)
            and np.allclose(b, data["b"], rtol=0, atol=1e-13)
            and np.allclose(q, data["c"], rtol=0, atol=1e-13)
        )
        if not same:
            raise DirectUnavailable("parameter map does not reproduce cvxpy's data")

    # ------------------------------------------------------------------ solving
    def _apply(self, values: Mapping[cp.Parameter, np.ndarray] | None = None):
        pvec = np.zeros(self._nparam)
        pvec[self._const_col] = 1.0
        for par, col, size in self._params:
            v = par.value if values is None or par not in values else values[par]
            pvec[col : col + size] = np.asarray(v, dtype=float).ravel(order="F")
        vals = self._tensor @ pvec
        qd = self._qtensor @ pvec
        if self._A is None:
            self._A = sp.csc_matrix((-vals[: self._nnzA], self._A_indices, self._A_indptr), shape=(self._m, self._nx))
        else:  # same pattern every time: refill the values (Clarabel copies the matrix)
            np.negative(vals[: self._nnzA], out=self._A.data)
        A = self._A
        b = np.zeros(self._m)
        b[self._b_rows] = vals[self._nnzA :]
        return np.asarray(qd[: self._nx], dtype=float), float(qd[self._nx]), A, b

    def solve(
        self,
        settings: Mapping[str, Any],
        warm_start: bool = False,
        values: Mapping[cp.Parameter, np.ndarray] | None = None,
    ) -> tuple[str, float]:
        """Solve once; return ``(cvxpy status, Clarabel solve seconds)``.

        Parameters
        ----------
        settings : mapping
            Clarabel settings, applied as cvxpy does (defaults, ``verbose`` off, then each key).
        warm_start : bool
            Re-use the previous Clarabel object through ``update`` (as cvxpy does).
        values : mapping, optional
            Parameter values to use instead of the Parameters' own ``value`` (which are then
            neither read nor changed; cvxpy's validation of ``Parameter.value`` costs ~0.1 ms
            per parameter).

        Raises
        ------
        BadSetting
            Unknown setting or wrong type (a ``TypeError``, as with cvxpy).
        cvxpy.error.SolverError
            Clarabel raised.
        """
        import clarabel

        if not self.available and self.available is not None:
            raise DirectUnavailable(self.reason)
        q, d, A, b = self._apply(values)
        st = clarabel.DefaultSettings()
        st.verbose = False
        for key, val in settings.items():
            if key in _CVXPY_ONLY:
                continue
            try:  # the same errors as cvxpy's Clarabel interface
                setattr(st, key, val)
            except TypeError as exc:
                raise BadSetting(f"Clarabel: Incorrect type for setting '{key}'.") from exc
            except AttributeError as exc:
                raise BadSetting(f"Clarabel: unrecognized solver setting '{key}'.") from exc
        solver = None
        if warm_start and self._solver is not None and self._solver.is_data_update_allowed():
            try:
                self._solver.update(q=q, A=A, b=b, settings=st)
                solver = self._solver
            except Exception:
                solver = None
        try:
            if solver is None:
                solver = clarabel.DefaultSolver(self._P, q, A, b, self._cones, st)
            sol = solver.solve()
        except Exception as exc:  # Clarabel raises plain exceptions on failure
            raise cp.error.SolverError(f"Clarabel failed: {exc}") from exc
        self._solver = solver if warm_start else None
        self.last = sol
        obj = float(sol.obj_val) + d
        self.value = obj if self._minimize else -obj
        return clarabel_status(sol.status), float(sol.solve_time)

    def _verify(self, solver_opts: Mapping[str, Any]) -> bool | None:
        """One direct solve with the Parameters' values, checked against cvxpy's unpacking.

        Returns None if that solve is not optimal (nothing to compare).
        """
        try:
            status, _ = self.solve(solver_opts)
        except cp.error.SolverError:
            return None
        if status != cp.OPTIMAL:
            return None
        pr = self.problem
        pr.unpack_results(self.last, self._chain, self._inv)
        ok = bool(np.isclose(self.value, pr.value, rtol=1e-12, atol=1e-12))
        for v, got in zip(self._vars, self.variables(), strict=True):
            ok = ok and np.allclose(got, v.value, rtol=1e-10, atol=1e-12)
        for c, got in zip(self._psd, self.duals(), strict=True):
            ok = ok and np.allclose(got, c.dual_value, rtol=1e-10, atol=1e-12)
        if not ok:  # pragma: no cover - depends on the cvxpy version
            raise DirectUnavailable("read-out differs from cvxpy's unpacking")
        return True

    # ------------------------------------------------------------------ read-out
    def variables(self) -> list[np.ndarray]:
        """Values of the requested variables after the last direct solve."""
        assert self.last is not None, "variables() is read after a direct solve"
        x = np.asarray(self.last.x, dtype=np.float64)
        out = []
        for v, (col, size, kind, tri) in zip(self._vars, self._var_slices, strict=True):
            xs = x[col : col + size]
            if kind == "full":
                out.append(xs.reshape(v.shape, order="F") if v.ndim else xs.reshape(()))
            else:
                k = v.shape[0]
                rows, cols = tri
                M = np.empty((k, k))
                M[rows, cols] = xs
                M[cols, rows] = xs
                out.append(M)
        return out

    def duals(self) -> list[np.ndarray]:
        """Dual matrices of the requested PSD constraints after the last direct solve."""
        assert self.last is not None, "duals() is read after a direct solve"
        z = np.asarray(self.last.z, dtype=np.float64)
        return [_svec_to_full(z[off : off + k * (k + 1) // 2], index, k) for off, k, index in self._psd_slices]
