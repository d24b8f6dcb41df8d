"""Array validators shared by the simulator modules (private; the scalar ones are in
:mod:`drise_opt._validate`).

Every check raises a typed error of :mod:`drise_opt.errors` whose message names the argument,
what was expected and what was given. Nothing is reshaped silently.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import DimensionError, ParameterRangeError
from ..linalg import check_symmetric_psd, symmetrize


def vector(name: str, value: ArrayLike, n: int, *, finite: bool = True) -> np.ndarray:
    """Return ``value`` as a float array of shape ``(n,)`` or raise :class:`DimensionError`."""
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise DimensionError(f"{name} must have shape ({n},), got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ParameterRangeError(f"{name} must be finite, got {a}")
    return a


def covariance(name: str, value: ArrayLike, n: int) -> np.ndarray:
    """Return ``value`` as a symmetric PSD ``(n, n)`` float array (checked, then symmetrised)."""
    a = np.asarray(value, dtype=float)
    if a.shape != (n, n):
        raise DimensionError(f"{name} must have shape ({n}, {n}), got {a.shape}")
    check_symmetric_psd(name, a)
    return symmetrize(a)
