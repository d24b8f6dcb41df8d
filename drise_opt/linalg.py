"""Small linear-algebra kernels shared by the filters, the SDP and the validators.

Numerical policy (see ``docs`` in the README):

* every covariance leaving a kernel is symmetrised, ``(X + X^T) / 2``;
* singular PSD matrices are handled with Moore-Penrose pseudo-inverses whose rank is decided by
  a *stated* relative tolerance: an eigenvalue ``lam`` counts as zero when
  ``lam <= rank_rtol * scale`` (``scale`` defaults to the largest absolute eigenvalue);
* an eigenvalue below ``-NEG_RTOL * scale`` is *significantly negative*; the caller decides
  whether that is an error (it never is silently clipped here).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .errors import (
    DimensionError,
    NotPositiveDefiniteError,
    NotPSDError,
    SymmetryError,
)

__all__ = [
    "RANK_RTOL",
    "NEG_RTOL",
    "SYM_RTOL",
    "PD_RTOL",
    "RANK_COND_RTOL",
    "symmetrize",
    "symmetrize_expr",
    "psd_sqrt",
    "mT",
    "mv",
    "PSDFactor",
    "first_rows_of_range",
    "canonical_signs",
    "psd_factor",
    "inverse_cholesky",
    "check_shape",
    "as_real_array",
    "check_symmetric_psd",
    "full_column_rank",
    "input_matrix",
    "input_rank",
]

#: Relative tolerance below which an eigenvalue of a PSD matrix is treated as zero.
RANK_RTOL: float = 1e-9
#: Relative tolerance below which a negative eigenvalue is "significant" (not round-off).
NEG_RTOL: float = 1e-8
#: Tolerance of the rank test rank(C_k G_{k-1}) = p (:func:`input_rank`): the p-th singular value
#: of ``C G`` in unit rows of ``C`` and unit columns of ``G`` must exceed it times their sizes.
RANK_COND_RTOL: float = 1e-9
#: Tolerance of the symmetry check on the matrix scaled to a unit diagonal (unit-free).
SYM_RTOL: float = 1e-8
#: A matrix scaled to a unit diagonal is positive definite when its smallest eigenvalue exceeds
#: ``PD_RTOL`` times its size (numerically definite; unit-free: ``diag(1, 1e-8)`` is definite).
PD_RTOL: float = 1e-13


def symmetrize(X: np.ndarray) -> np.ndarray:
    """Return ``(X + X^T) / 2`` (over the last two axes)."""
    return 0.5 * (X + X.swapaxes(-1, -2))


def symmetrize_expr(X: Any) -> Any:
    """Return ``(X + X^T) / 2`` of one 2-D modelling expression (cvxpy, CasADi SX).

    The expression counterpart of :func:`symmetrize` for objects that have ``.T`` but no
    ``swapaxes``; cvxpy reads one triangle of a PSD argument, so its LMIs are kept symmetric.

    Parameters
    ----------
    X : cvxpy.Expression or casadi.SX, shape (d, d)
        A square expression.
    """
    return 0.5 * (X + X.T)


def mT(X: np.ndarray) -> np.ndarray:
    """Transpose over the last two axes (a stack of matrices stays a stack)."""
    return X.swapaxes(-1, -2)


def mv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Matrix-vector product over stacks: ``M`` (..., a, b), ``v`` (..., b) -> (..., a).

    One ``einsum`` for shared (leading axis 1) and per-trial matrices alike: the same arithmetic
    for every row whatever the batch size, so a trial gives the same bits alone and in a batch
    (a BLAS matrix product picks its kernel by size), and faster than broadcast ``matmul``.
    """
    return np.einsum("...ij,...j->...i", M, v)


def psd_sqrt(S: np.ndarray, *, factor: bool = False) -> np.ndarray:
    """Square root of a (stack of) symmetric PSD matrices by eigendecomposition.

    ``S = U diag(lam) U^T`` of the symmetrised input; eigenvalues below zero (the round-off of a
    matrix the caller has checked PSD) count as zero. The symmetric root is the one PSD ``H``
    with ``H H = S``, formed as ``U diag(sqrt(lam)) U^T`` (symmetric to round-off; symmetrise it
    where exact symmetry matters); the factor is ``F = U diag(sqrt(lam))`` with ``F F^T = S``
    (half the work, for sampling). For a rank-aware factorisation use
    :func:`psd_factor`.

    Parameters
    ----------
    S : ndarray, shape (..., d, d)
        Symmetric positive semidefinite matrices.
    factor : bool
        Return the factor ``F`` instead of the symmetric root.
    """
    lam, U = np.linalg.eigh(symmetrize(S))
    F = U * np.sqrt(np.clip(lam, 0.0, None))[..., None, :]
    return F if factor else F @ mT(U)


class PSDFactor(NamedTuple):
    """Eigen-factorisation of a (stack of) symmetric PSD matrices with a numerical range.

    ``S = U diag(lam) U^T`` (eigenvalues ascending); ``keep`` marks the eigenvalues counted as
    non-zero, which are a suffix since they are sorted. Every method works on stacks
    (shape (..., l, l)); for a single matrix ``rank`` and ``min_eig`` are Python numbers.
    """

    lam: np.ndarray  #: (..., l) eigenvalues, ascending
    U: np.ndarray  #: (..., l, l) orthonormal eigenvectors (columns)
    keep: np.ndarray  #: (..., l) True for the eigenvalues in the numerical range
    rank: np.ndarray | int  #: (...) number of kept eigenvalues
    min_eig: np.ndarray | float  #: (...) smallest eigenvalue of the symmetrised input, before truncation
    #: (...) smallest eigenvalue of ``S`` in the units of ``ref_diag`` (``D^{-1/2} S D^{-1/2}``), when given
    min_eig_unit: np.ndarray | float | None = None

    def _scaled(self, power: float) -> np.ndarray:
        safe = np.where(self.keep, self.lam, 1.0)
        return np.where(self.keep, safe**power, 0.0)

    def pinv(self) -> np.ndarray:
        """Moore-Penrose pseudo-inverse ``S^+``."""
        return (self.U * self._scaled(-1.0)[..., None, :]) @ mT(self.U)

    def pinv_sqrt(self) -> np.ndarray:
        """Symmetric pseudo-inverse square root ``(S^+)^{1/2}`` (``W W = S^+``)."""
        return (self.U * self._scaled(-0.5)[..., None, :]) @ mT(self.U)

    def whitener(self) -> np.ndarray:
        """``Lambda^{-1/2} U^T`` with zero rows for the dropped eigenvalues, shape (..., l, l).

        The non-zero rows are the last ``rank`` ones: unit-variance coordinates in the range.
        """
        return mT(self.U) * self._scaled(-0.5)[..., :, None]

    def range_whitener(self) -> np.ndarray:
        """``Lambda_r^{-1/2} U_r^T``, shape (r, l), of a single matrix (see :meth:`whitener`)."""
        if self.U.ndim != 2:
            raise DimensionError(
                f"range_whitener() is for a single matrix (U of shape (l, l)), got U of shape {self.U.shape}; "
                "use whitener() on a stack"
            )
        return self.whitener()[self.U.shape[0] - int(self.rank) :]


def psd_factor(
    S: np.ndarray,
    *,
    rank_rtol: float = RANK_RTOL,
    scale: float | np.ndarray | None = None,
    ref_diag: np.ndarray | None = None,
) -> PSDFactor:
    """Factor a (stack of) symmetric, nominally PSD matrices on their numerical range.

    Parameters
    ----------
    S : ndarray, shape (..., l, l)
        Symmetric matrices (symmetrised here).
    rank_rtol : float
        Eigenvalues ``<= rank_rtol * scale`` are treated as zero (and negative ones too).
    scale : float or ndarray of shape (...), optional
        Reference magnitude of ``S``; defaults to its largest absolute eigenvalue. Pass a scale
        from the *ingredients* of ``S`` when ``S`` may be exactly zero in theory, so that pure
        round-off is not mistaken for a range. A zero scale keeps the positive eigenvalues.
        Ignored when ``ref_diag`` is given.
    ref_diag : ndarray, shape (..., l), optional
        The diagonal of a positive semidefinite reference for ``S`` (its ingredients, for example
        ``C Sigma^x C^T + Sigma^v``). The rank is then decided in the units in which it is a unit
        diagonal: ``D^{-1/2} S D^{-1/2}`` (``D = diag(ref_diag)``, entries below ``eps`` times the
        largest raised to that floor) has ``r`` eigenvalues above ``rank_rtol * l``, and the ``r``
        largest eigenvalues of ``S`` that are positive are kept. A congruence does not change the
        rank (Sylvester), so the decision is the same whatever the units of each component (for a
        reference ``c I`` it is the rule with ``scale = tr(c I)``).

    Returns
    -------
    PSDFactor
        The caller inspects ``min_eig`` (or ``min_eig_unit``) to decide whether a negative
        eigenvalue is significant.
    """
    lam, U = np.linalg.eigh(symmetrize(S))
    U = canonical_signs(U)
    l = lam.shape[-1]
    min_eig = lam[..., 0] if l else np.full(lam.shape[:-1], np.inf)
    min_eig_unit = None
    if ref_diag is not None and l:
        d = np.abs(np.asarray(ref_diag, dtype=float))
        dmax = np.max(d, axis=-1, keepdims=True)
        sq = np.sqrt(np.maximum(d, np.where(dmax > 0.0, np.finfo(float).eps * dmax, 1.0)))
        lam_n = np.linalg.eigvalsh(symmetrize(S) / (sq[..., :, None] * sq[..., None, :]))
        r = np.count_nonzero(lam_n > rank_rtol * l, axis=-1)
        keep = (np.arange(l) >= (l - r)[..., None]) & (lam > 0.0)
        min_eig_unit = lam_n[..., 0]
    else:
        if scale is None:
            scale = np.max(np.abs(lam), axis=-1) if l else np.zeros(lam.shape[:-1])
        scale = np.asarray(scale, dtype=float)
        keep = lam > (rank_rtol * scale)[..., None]
    rank = np.count_nonzero(keep, axis=-1)
    if S.ndim == 2:
        return PSDFactor(lam, U, keep, int(rank), float(min_eig), None if min_eig_unit is None else float(min_eig_unit))
    return PSDFactor(lam, U, keep, rank, min_eig, min_eig_unit)


def inverse_cholesky(S: np.ndarray) -> np.ndarray:
    """The lower-triangular ``L_c`` with ``L_c L_c^T = S^{-1}`` of a (stack of) positive definite ``S``,
    without forming ``S^{-1}``.

    With ``J`` the reversal permutation and ``J S J = L L^T`` (lower Cholesky):
    ``S^{-1} = (J L^{-T} J)(J L^{-T} J)^T`` and ``J L^{-T} J`` is lower triangular with a positive
    diagonal, hence the Cholesky factor of ``S^{-1}``. Cholesky factors are equivariant under a
    positive diagonal scaling (``T S T`` gives ``T^{-1} L_c``) and accurate in the scaled matrix's
    condition number, so whitening by ``L_c`` is unit-free per component. Raises numpy's
    ``LinAlgError`` when ``S`` is not positive definite.

    Parameters
    ----------
    S : ndarray, shape (..., l, l)
        Symmetric positive definite (symmetrised here).
    """
    Sr = symmetrize(S)[..., ::-1, ::-1]
    # L^{-T} as the inverse of the upper-triangular L^T: LU's partial pivoting then swaps no row, so
    # the inverse is the triangular substitution (exactly triangular)
    LiT = np.linalg.inv(mT(np.linalg.cholesky(Sr)))
    return LiT[..., ::-1, ::-1]


def canonical_signs(U: np.ndarray) -> np.ndarray:
    """Eigenvectors (columns) with the sign that makes each one's largest-magnitude entry positive.

    LAPACK leaves the sign of an eigenvector open; range coordinates (:meth:`PSDFactor.whitener`)
    are reported in this convention so that every implementation gives the same numbers (the
    estimates do not depend on it: Huber's psi is odd).
    """
    idx = np.argmax(np.abs(U), axis=-2)[..., None, :]
    sign = np.where(np.take_along_axis(U, idx, axis=-2) < 0, -1.0, 1.0)
    return U * sign


def first_rows_of_range(v: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """Move the last ``rank[b]`` entries of each ``v[b]`` to the front and NaN-pad the rest.

    Turns the output of :meth:`PSDFactor.whitener` applied to a vector (zeros first, the range
    coordinates last) into the compact form of a single matrix's ``range_whitener() @ s``.
    """
    l = v.shape[-1]
    r = np.broadcast_to(np.asarray(rank), v.shape[:-1])
    j = np.arange(l)
    src = np.minimum(l - r[..., None] + j, l - 1)
    out = np.take_along_axis(v, src, axis=-1)
    return np.where(j < r[..., None], out, np.nan)


def as_real_array(name: str, value: object, *, missing: bool = False, copy: bool = False) -> np.ndarray:
    """``value`` as a float array, refusing what would otherwise be silently mis-read.

    Complex values, strings, ragged nestings and other non-numbers raise :class:`DimensionError`
    naming ``name``. With ``missing=True`` (measurements) a numpy masked array's masked entries and
    ``None`` entries become NaN, the documented marker of a missing row; otherwise they are refused.
    A float array is returned as it is unless ``copy`` (large records are not copied).
    """
    if np.ma.isMaskedArray(value):
        if not missing:
            raise DimensionError(f"{name} is a masked array; masks mean missing values only in measurements")
        value = np.ma.filled(np.ma.asarray(value).astype(float), np.nan)
    try:
        arr = np.asarray(value)
    except ValueError as err:  # ragged nesting
        raise DimensionError(f"{name} must be a rectangular array of real numbers ({err})") from None
    if arr.dtype.kind == "c":
        raise DimensionError(f"{name} must be real, got complex values (dtype {arr.dtype})")
    if arr.dtype.kind == "O":
        if any(v is None for v in arr.flat):
            if not missing:
                raise DimensionError(f"{name} contains None (only measurements may have missing entries, as NaN)")
            # element-wise `is None` of an object array (numpy's stubs have no overload for None)
            arr = np.where(np.equal(arr, None), np.nan, arr)  # type: ignore[call-overload]
        try:
            arr = arr.astype(float)
        except (TypeError, ValueError):
            raise DimensionError(f"{name} must contain real numbers, got {arr.dtype} entries") from None
    if arr.dtype.kind not in "biuf":
        raise DimensionError(f"{name} must contain real numbers, got dtype {arr.dtype}")
    return np.array(arr, dtype=float) if copy else np.asarray(arr, dtype=float)


def check_shape(name: str, X: np.ndarray, shape: tuple[int, ...]) -> None:
    """Raise :class:`DimensionError` if ``X.shape != shape``, naming ``name``.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    X : ndarray
        The array to check.
    shape : tuple of int
        The expected shape.
    """
    if X.shape != tuple(shape):
        raise DimensionError(f"{name} must have shape {tuple(shape)}, got {X.shape}")


def check_symmetric_psd(
    name: str,
    X: np.ndarray,
    *,
    definite: bool = False,
    index_label: str = "index",
    index_offset: int = 0,
) -> None:
    """Check that ``X`` (shape (..., d, d)) is symmetric and PSD (or PD when ``definite``).

    Works on a stack of matrices: the error names the first offending index, reported as
    ``f"{index_label} {i + index_offset}"`` (for example ``"time step 12"``). The tolerances are
    :data:`SYM_RTOL`, :data:`NEG_RTOL` and :data:`PD_RTOL`, on the matrix scaled to a unit diagonal.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    X : array_like, shape (..., d, d)
        The matrix or stack of matrices.
    definite : bool
        Require positive definiteness instead of semidefiniteness.
    index_label : str
        What an index of the stack is called in the message.
    index_offset : int
        Added to the reported index (for example the first time step of the stack).

    Raises
    ------
    SymmetryError, NotPSDError, NotPositiveDefiniteError
    """
    X = np.asarray(X, dtype=float)
    if not np.all(np.isfinite(X)):
        idx = _first_bad(~np.all(np.isfinite(X), axis=(-1, -2)))
        raise NotPSDError(f"{name}{_loc(idx, index_label, index_offset)} contains NaN or inf")
    if X.shape[-1] == 0:
        return
    Xn = _unit_free(X)
    asym = np.max(np.abs(Xn - np.swapaxes(Xn, -1, -2)), axis=(-1, -2))
    bad = asym > SYM_RTOL
    if np.any(bad):
        idx = _first_bad(bad)
        a = np.max(np.abs(X - np.swapaxes(X, -1, -2)), axis=(-1, -2))
        a = float(np.asarray(a)[idx]) if np.ndim(a) else float(a)
        raise SymmetryError(
            f"{name}{_loc(idx, index_label, index_offset)} must be symmetric, got max|X - X^T| = {a:.3g} "
            f"(relative to the diagonal: {float(np.asarray(asym)[idx]) if np.ndim(asym) else float(asym):.3g})"
        )
    lam = np.linalg.eigvalsh(symmetrize(Xn))
    lam_min = lam[..., 0]
    if definite:
        bad = lam_min <= PD_RTOL * X.shape[-1]
    else:
        bad = lam_min < -NEG_RTOL * np.maximum(np.max(np.abs(lam), axis=-1), 1.0)
    if np.any(bad):
        idx = _first_bad(bad)
        Xi = X[idx] if idx else X
        v = float(np.linalg.eigvalsh(symmetrize(Xi))[0])
        kind = ("positive definite", NotPositiveDefiniteError) if definite else ("positive semidefinite", NotPSDError)
        raise kind[1](
            f"{name}{_loc(idx, index_label, index_offset)} must be {kind[0]}, got smallest eigenvalue {v:.3g}"
            " (of the matrix scaled to a unit diagonal: "
            f"{float(np.asarray(lam_min)[idx]) if idx else float(lam_min):.3g})"
        )


def _unit_free(X: np.ndarray) -> np.ndarray:
    """``D^{-1/2} X D^{-1/2}`` with ``D`` the diagonal of ``X``: the matrix in units in which every
    component has unit size, so that the checks do not depend on the units of each component.

    A diagonal entry below ``eps`` times the largest counts as that floor (a zero-variance
    component then shows any off-diagonal coupling as a large entry); a negative one keeps its sign
    in the scaled diagonal (-1), so it is caught.
    """
    d = np.diagonal(X, axis1=-2, axis2=-1)
    dmax = np.max(np.abs(d), axis=-1, keepdims=True)
    floor = np.where(dmax > 0.0, np.finfo(float).eps * dmax, 1.0)
    s = np.sqrt(np.maximum(np.abs(d), floor))
    return X / (s[..., :, None] * s[..., None, :])


def _first_bad(mask: np.ndarray) -> tuple[int, ...]:
    mask = np.asarray(mask)
    if mask.ndim == 0:
        return ()
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _loc(idx: tuple[int, ...], index_label: str = "index", index_offset: int = 0) -> str:
    if not idx:
        return ""
    i = idx[0] + index_offset if len(idx) == 1 else idx
    return f" ({index_label} {i})"


def full_column_rank(
    F: np.ndarray, rtol: float = RANK_COND_RTOL, scale: float | np.ndarray | None = None
) -> tuple[np.ndarray | bool, np.ndarray]:
    """Whether ``F`` (shape (..., l, p)) has rank p: its p-th singular value exceeds ``rtol * scale``.

    Parameters
    ----------
    F : ndarray, shape (..., l, p)
    rtol : float
        Relative tolerance.
    scale : float or ndarray of shape (...), optional
        Reference size; defaults to the largest singular value of ``F`` (a test of ``F`` relative
        to itself, which cannot tell a product that cancelled to round-off from a genuine one:
        :func:`input_rank` passes the size of the factors instead).

    Returns
    -------
    ok : bool or ndarray of bool, shape (...)
    sv : ndarray, shape (..., min(l, p))
        The singular values of ``F``, descending.
    """
    l, p = F.shape[-2:]
    sv = np.linalg.svd(F, compute_uv=False)
    if l < p:
        ok = np.zeros(F.shape[:-2], dtype=bool)
    else:
        ref = sv[..., 0] if scale is None else np.asarray(scale, dtype=float)
        ok = sv[..., p - 1] > rtol * np.maximum(ref, np.finfo(float).tiny)
    return (bool(ok) if np.ndim(ok) == 0 else ok), sv


def _unit_vectors(X: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """``X`` with its rows (``axis=-1``) or columns (``axis=-2``) scaled to unit 2-norm (zero ones stay
    zero; pre-scaled by the largest entry so that huge or tiny entries neither overflow nor
    underflow), and a mask of the non-zero ones."""
    with np.errstate(invalid="ignore", over="ignore"):
        big = np.max(np.abs(X), axis=axis, keepdims=True, initial=0.0)
        nz = big > 0.0
        Xs = X / np.where(nz, big, 1.0)
        nrm = np.sqrt(np.sum(Xs * Xs, axis=axis, keepdims=True))
        return Xs / np.where(nz, nrm, 1.0), np.squeeze(nz, axis=axis)


def input_matrix(C: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``C G`` in unit-free form, the matrix the rank test :func:`input_rank` judges.

    Every row of ``C`` and every column of ``G`` is scaled to unit length (zero ones stay zero):
    ``F_n = C_n G_n``.

    Parameters
    ----------
    C : ndarray, shape (..., l, n)
    G : ndarray, shape (..., n, p)

    Returns
    -------
    Fn : ndarray, shape (..., l, p)
    Cn, Gn : ndarray
        The scaled factors (their sizes are the reference of the rank test).
    """
    Cn, _ = _unit_vectors(np.asarray(C, dtype=float), -1)
    Gn, _ = _unit_vectors(np.asarray(G, dtype=float), -2)
    return Cn @ Gn, Cn, Gn


def _spectral_norm(X: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix of a stack (0 for an empty matrix)."""
    if 0 in X.shape[-2:]:
        return np.zeros(X.shape[:-2])
    return np.linalg.svd(X, compute_uv=False)[..., 0]


def input_rank(
    C: np.ndarray, G: np.ndarray, rtol: float = RANK_COND_RTOL
) -> tuple[np.ndarray | bool, np.ndarray, np.ndarray]:
    """The rank test ``rank(C_k G_{k-1}) = p`` (Assumption 2), the one every part of the package uses.

    ``C G`` has numerical rank p when the p-th singular value of ``F_n = C_n G_n`` (unit rows of
    ``C``, unit columns of ``G``, :func:`input_matrix`) exceeds ``rtol * ||C_n||_2 ||G_n||_2``.
    Judging ``C G`` against the size of its *factors*, not against itself, is what tells a product
    that (nearly) cancels -- ``G`` (nearly) in the kernel of ``C``, e.g. ``C G = 5.55e-17`` with
    ``|C| = |G| = 1`` -- from an input that the measurements see. Unit behaviour: the verdict does
    not depend on the units of the measurement components (a row scaling of ``C``) nor on those of
    the input components (a column scaling of ``G``); a change of state units enters through both
    factors and leaves it unchanged only when it is common to every state component (the test
    measures how far the columns of ``G`` are from the kernel of ``C``, an angle in state space).

    Parameters
    ----------
    C : ndarray, shape (..., l, n)
    G : ndarray, shape (..., n, p)
    rtol : float
        The tolerance (default :data:`RANK_COND_RTOL`).

    Returns
    -------
    ok : bool or ndarray of bool, shape (...)
    sv : ndarray, shape (..., min(l, p))
        The singular values of ``F_n``, descending.
    tol : ndarray, shape (...)
        The threshold ``rtol * ||C_n||_2 ||G_n||_2`` they were compared with
        (:func:`input_rank_message` turns both into the text of an error).
    """
    Fn, Cn, Gn = input_matrix(C, G)
    tol = rtol * _spectral_norm(Cn) * _spectral_norm(Gn)
    ok, sv = full_column_rank(Fn, 1.0, tol)
    return ok, sv, tol


def input_rank_message(sv: np.ndarray, tol: float, p: int, where: str) -> str:
    """The error message of a failed :func:`input_rank` for one matrix.

    Parameters
    ----------
    sv : ndarray, shape (min(l, p),)
        Singular values of ``F_n`` (from :func:`input_rank`).
    tol : float
        The threshold they were compared with.
    p : int
        Number of unknown inputs.
    where : str
        Where the test failed, for example ``"time step k = 3"``.
    """
    sv = np.asarray(sv, dtype=float)
    rank = int(np.count_nonzero(sv > tol))
    return (
        f"rank(C_k G_(k-1)) must equal p = {p} (Assumption 2), got rank {rank} at {where} (singular values "
        f"of C G in unit rows of C and unit columns of G: {np.array2string(sv, precision=3)}, threshold "
        f"{float(tol):.3g}: G is (nearly) in the kernel of C, or its columns are (nearly) dependent there)"
    )
