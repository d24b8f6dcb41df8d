"""The one contract every ambiguity set implements (:class:`AmbiguitySet`).

A set is described to the numerical layer (:mod:`drise_opt.sdp`) by two things:

* :meth:`AmbiguitySet.constraints` - the set as cvxpy constraints on the worst-case member's
  moments (:class:`Moments`: its covariance and, for a set with a mean ball, the lifted second
  moment of its mean shift), around a nominal covariance given as a :class:`Nominal`;
* :meth:`AmbiguitySet.least_favourable_cov` - its least-favourable member in closed form or by an
  algorithm, where one exists (``None`` otherwise; the SDP is then the only answer).

Scaling is handled in one place, :class:`Nominal`: the SDPs work in units where the nominal
covariances are divided by a common ``scale`` (their mean variance), and a set whose parameter has
units (a Wasserstein radius) converts it with ``nominal.scale``; sets whose parameters are
unit-free ratios or divergences (moment, KL) ignore it.

The sets themselves and their closed forms live in :mod:`drise_opt.ambiguity`, every cvxpy
*problem* in :mod:`drise_opt.sdp` and every filter in :mod:`drise_opt.filters`: a set only returns
constraints (cvxpy is imported when they are asked for).

:func:`check_set` is the gate every consumer calls: it refuses an object that does not implement
the protocol, and a subclass of a set that changes it (new fields, attributes or methods) without
defining its own :meth:`~AmbiguitySet.constraints` - such an object would otherwise be described,
silently, as its base class.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, fields, is_dataclass
from functools import cached_property
from typing import Any

import numpy as np

from .._validate import positive
from ..errors import AmbiguitySetError, NotPositiveDefiniteError, ParameterRangeError
from ..linalg import psd_sqrt, symmetrize

__all__ = ["AmbiguitySet", "Moments", "Nominal", "check_set", "trusted_closed_form"]


class Nominal:
    """A nominal covariance in the units of the SDP (``caller = scale * matrix``).

    Parameters
    ----------
    matrix : ndarray, shape (d, d)
        The nominal covariance divided by ``scale`` (symmetric PSD).
    scale : float
        ``> 0``: the unit of the problem's covariances (a variance). A set parameter with units
        of a variance (``radius ** 2``) is divided by it; a mean shift ``delta`` of the caller's
        units is ``delta / sqrt(scale)`` here.
    """

    def __init__(self, matrix: np.ndarray, scale: float = 1.0) -> None:
        M = np.asarray(matrix, dtype=float)
        if M.ndim != 2 or M.shape[0] != M.shape[1]:
            raise ParameterRangeError(f"the nominal covariance must be square, got shape {M.shape}")
        self.matrix = symmetrize(M)
        self.scale = positive("scale", scale)

    @property
    def d(self) -> int:
        """Dimension of the nominal."""
        return self.matrix.shape[0]

    @property
    def caller(self) -> np.ndarray:
        """The nominal in the caller's units, ``scale * matrix``."""
        return self.scale * self.matrix

    @cached_property
    def sqrt(self) -> np.ndarray:
        """Symmetric PSD square root of :attr:`matrix` (eigendecomposition)."""
        return symmetrize(psd_sqrt(self.matrix))

    @cached_property
    def inv(self) -> np.ndarray:
        """Inverse of :attr:`matrix`; :class:`NotPositiveDefiniteError` when it is singular."""
        lam = np.linalg.eigvalsh(self.matrix)
        if not lam[0] > 1e-12 * max(lam[-1], np.finfo(float).tiny):
            raise NotPositiveDefiniteError(
                f"this ambiguity set needs a positive definite nominal covariance (eigenvalues "
                f"{lam[0]:.3g} ... {lam[-1]:.3g})"
            )
        return symmetrize(np.linalg.inv(self.matrix))

    @cached_property
    def logdet(self) -> float:
        """``log det`` of :attr:`matrix` (positive definite)."""
        return float(np.linalg.slogdet(self.matrix)[1]) if np.all(np.isfinite(self.inv)) else math.nan


@dataclass(frozen=True)
class Moments:
    """cvxpy handles of the worst-case member a set constrains (units of :class:`Nominal`).

    Attributes
    ----------
    cov : cvxpy expression, shape (d, d)
        The member's covariance ``Sigma`` (symmetric; ``Sigma >= 0`` is imposed by the caller).
    shift : cvxpy expression, shape (d, d), or None
        The lifted second moment ``D`` of the mean shift ``delta = mean - nominal mean`` (the
        relaxation ``D >= delta delta^T``, ``D >= 0`` imposed by the caller), present when the
        problem lets members shift their mean and the set has a mean ball; ``None``: the members
        are mean-free (``delta = 0``).
    """

    cov: Any
    shift: Any = None


class AmbiguitySet(ABC):
    """Protocol of an ambiguity set of Gaussians ``N(mean, Sigma)`` around a nominal ``N(m, N)``.

    Implement :meth:`constraints` (required); :meth:`least_favourable_cov` and
    :attr:`has_mean_ball` when they apply. A set is immutable and its parameters are scalars
    (a set with per-trial 1-D parameters is used by the closed-form filters only).

    Examples
    --------
    A user-defined set, the covariances with ``Sigma <= a N`` and ``tr Sigma <= b tr N``:

    >>> import cvxpy as cp
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class TraceCapped(AmbiguitySet):
    ...     a: float = 2.0
    ...     b: float = 1.2
    ...     def constraints(self, moments, nominal):
    ...         S, N = moments.cov, nominal.matrix
    ...         return [S << self.a * N, cp.trace(S) <= self.b * float(np.trace(N))]
    >>> check_set("state_set", TraceCapped()).has_mean_ball
    False
    """

    #: Whether members may shift their mean (then :meth:`constraints` may get a ``shift``).
    has_mean_ball: bool = False

    @abstractmethod
    def constraints(self, moments: Moments, nominal: Nominal) -> list[Any]:
        """The set as cvxpy constraints on ``moments`` around ``nominal`` (both in scaled units).

        Parameters
        ----------
        moments : Moments
            ``moments.cov`` and, when not ``None``, ``moments.shift`` (see :class:`Moments`).
        nominal : Nominal
            The nominal covariance (``nominal.matrix``) and the scale of the units.

        Returns
        -------
        list of cvxpy constraints
            Convex in ``(cov, shift)``. A set with a mean ball must bound ``shift`` when it is
            given; a set without one may ignore it (the caller then fixes ``shift = 0``).
        """

    def least_favourable_cov(self, nominal: np.ndarray, n: int | None = None) -> np.ndarray | None:
        """Covariance of the least-favourable member around ``nominal`` (caller's units), if known.

        Parameters
        ----------
        nominal : ndarray, shape (d, d)
            Nominal covariance.
        n : int, optional
            ``None``: the member of largest trace (the worst case of the estimate that uses no
            new measurement, e.g. the predictor). An int: ``nominal`` is the joint covariance of
            ``(x, y)`` with ``x`` its first ``n`` coordinates, and the member maximises the minimum
            MSE ``mmse(Sigma) = tr(Sigma_xx - Sigma_xy Sigma_yy^{-1} Sigma_yx)``.

        Returns
        -------
        ndarray or None
            ``None`` when the set has no closed form or algorithm (the SDP gives the answer).
        """
        return None

    @property
    def is_nominal(self) -> bool:
        """True when the set holds only the nominal (default: False)."""
        return False

    @property
    def batch_size(self) -> int | None:
        """Number of trials of per-trial parameters (default: None, scalar parameters)."""
        return None


#: Names a subclass may define without changing the set it inherits.
_NEUTRAL = frozenset(
    {
        "__module__",
        "__qualname__",
        "__doc__",
        "__dict__",
        "__weakref__",
        "__annotations__",
        "__dataclass_fields__",
        "__dataclass_params__",
        "__init__",
        "__repr__",
        "__eq__",
        "__hash__",
        "__setattr__",
        "__delattr__",
        "__match_args__",
        "__abstractmethods__",
        "_abc_impl",
        "__slots__",
        "__getstate__",
        "__setstate__",
        "__orig_bases__",
        "__parameters__",
        "__firstlineno__",
        "__static_attributes__",
        "__annotate_func__",
        "__annotations_cache__",
    }
)


def _owner(cls: type, name: str) -> type:
    return next(c for c in cls.__mro__ if name in c.__dict__)


def _field_names(cls: type) -> set[str]:
    return {f.name for f in fields(cls)} if is_dataclass(cls) else set()


def check_set(name: str, obj: object) -> AmbiguitySet:
    """Return ``obj`` if it is a usable ambiguity set; raise :class:`AmbiguitySetError` naming ``name``.

    Refused: an object that is not an :class:`AmbiguitySet`; and a subclass of a set that changes
    it - a new dataclass field, instance attribute, class attribute or method (``__post_init__``
    included) - without defining :meth:`~AmbiguitySet.constraints` itself. Such a subclass (a
    ``MomentSet`` carrying an extra constraint, say) would otherwise be described as its base
    class and its change silently ignored. A plain ``class Mine(MomentSet): pass`` is accepted.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    obj : object
        The candidate set.
    """
    if not isinstance(obj, AmbiguitySet):
        raise AmbiguitySetError(
            f"{name} must be a drise_opt.MomentSet, WassersteinSet, KLSet or another "
            f"drise_opt.ambiguity.AmbiguitySet (a class defining constraints()), got "
            f"{type(obj).__name__}"
        )
    cls = type(obj)
    owner = _owner(cls, "constraints")
    if owner is not cls:
        changed: list[str] = []
        for c in cls.__mro__[: cls.__mro__.index(owner)]:
            changed += [k for k in c.__dict__ if k not in _NEUTRAL]
        if is_dataclass(owner):
            changed += sorted(_field_names(cls) - _field_names(owner))
            if hasattr(obj, "__dict__"):
                changed += sorted(set(vars(obj)) - _field_names(owner) - set(changed))
        if changed:
            raise AmbiguitySetError(
                f"{name}: {cls.__name__} subclasses {owner.__name__} and changes it "
                f"({', '.join(dict.fromkeys(changed))}) without defining its own constraints(); "
                f"it would be described as a plain {owner.__name__} and the change silently "
                f"ignored. Define constraints() (and least_favourable_cov() if it has a closed "
                f"form) on {cls.__name__}"
            )
    return obj


def trusted_closed_form(s: AmbiguitySet) -> bool:
    """True when ``s.least_favourable_cov`` belongs to the class that defines ``s.constraints``.

    A subclass that redefines :meth:`~AmbiguitySet.constraints` but inherits the closed form of
    its base would get the base's least-favourable member, which is not its own: the closed form
    is used only when it is defined on the describing class or below it.
    """
    cls = type(s)
    return issubclass(_owner(cls, "least_favourable_cov"), _owner(cls, "constraints"))
