"""Vehicle geometry of the simulator and the slip-angle / steering-angle maps.

The paper's Section 5 uses the kinematic-bicycle slip angle at the centre of gravity as the
steering input, ``beta = arctan(l_r / (l_f + l_r) * tan(delta))`` with ``delta`` the front steering
angle (``alpha_k`` in the paper). Both plants and the controller share the geometry of
commonroad-vehicle-models' parameter set 2 (BMW 320i) by default.
"""

from __future__ import annotations

import copy
import functools
import math

import numpy as np
from numpy.typing import ArrayLike

from ..models.bicycle import L_F_BMW320I, L_R_BMW320I, slip_to_steering, steering_to_slip  # noqa: F401

__all__ = [
    "L_F",
    "L_R",
    "vehicle2_parameters",
    "steering_from_slip",
]

#: Centre of gravity to front / rear axle [m] (BMW 320i): the single source is drise_opt.models.
L_F: float = L_F_BMW320I
L_R: float = L_R_BMW320I


@functools.lru_cache(maxsize=1)
def _vehicle2_cached():
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2

    return parameters_vehicle2()


def vehicle2_parameters():
    """A fresh copy of commonroad's parameter set 2 (BMW 320i).

    The YAML file is read once (about 0.1 s) and cached; every call returns a deep copy so that
    callers may modify their copy.

    Returns
    -------
    vehiclemodels.vehicle_parameters.VehicleParameters
    """
    return copy.deepcopy(_vehicle2_cached())


#: Largest slip-angle magnitude accepted by :func:`steering_from_slip` before clipping [rad].
_BETA_EDGE = 0.5 * math.pi - 1e-9


def steering_from_slip(beta: ArrayLike, l_f: float = L_F, l_r: float = L_R) -> np.ndarray:
    """Front steering angle that produces the kinematic slip angle ``beta``, with ``beta`` clipped.

    :func:`drise_opt.models.slip_to_steering` (``delta = arctan((l_f + l_r) / l_r * tan(beta))``)
    after clipping ``|beta| <= pi/2 - 1e-9`` so that ``tan`` does not change sign (``|delta|`` then
    approaches ``pi / 2``); any steering-angle limit is applied by the caller.

    Parameters
    ----------
    beta : array_like
        Kinematic slip angle(s) at the centre of gravity [rad], any shape.
    l_f : float
        Centre of gravity to front axle [m]; default :data:`L_F` (BMW 320i).
    l_r : float
        Centre of gravity to rear axle [m]; default :data:`L_R` (BMW 320i).

    Returns
    -------
    ndarray
        Front steering angle(s) ``delta`` [rad], the shape of ``beta``.

    Examples
    --------
    >>> from drise_opt.models import steering_to_slip
    >>> round(float(steering_from_slip(steering_to_slip(0.3))), 12)
    0.3
    """
    b = np.clip(np.asarray(beta, dtype=float), -_BETA_EDGE, _BETA_EDGE)
    return slip_to_steering(b, l_f, l_r)
