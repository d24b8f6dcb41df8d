"""Gradients of a run's RMSE with respect to theta and eps (CasADi AD) against finite differences."""

import numpy as np
import pytest

from drise_opt import DRE, DRISE, Contamination, KalmanFilter, LTVSystem, MomentSet
from drise_opt.ambiguity import WassersteinSet  # noqa: F401  (sets stay importable beside the gradient)
from drise_opt.errors import DimensionError, ParameterRangeError
from drise_opt.filters import WassersteinKalmanFilter
from drise_opt.filters.gradient import loss_gradient
from tests.helpers import random_system, simulate


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(17)
    system = LTVSystem(**random_system(rng, 4, 4, 2))
    X, Y, _, D = simulate(system, 150, rng, d_fn=lambda i: np.array([np.sign(np.sin(0.05 * i)), 0.5]))
    Y = Y + np.where(rng.random(Y.shape) < 0.03, 8.0, 0.0)  # outliers, so that psi clips
    return system, X, Y, D


def _rmse(est, Y, X, field="x"):
    return float(np.sqrt(np.mean(np.sum((getattr(est.run(Y, backend="numpy"), field) - X) ** 2, axis=-1))))


def _drise(system, t2x, t2v=1.0, eps=0.05, **kw):
    return DRISE(
        system, np.zeros(4), np.eye(4), MomentSet(theta2=t2x), MomentSet(theta2=t2v), Contamination(eps=eps), **kw
    )


@pytest.mark.parametrize("kw", [dict(), dict(whitening="range", form="consistent")], ids=["paper", "consistent-range"])
def test_rmse_gradient_in_theta2_matches_central_differences(data, kw):
    system, X, Y, D = data
    t0, v0, h = 1.15, 1.05, 1e-5
    value, g = loss_gradient(_drise(system, t0, v0, **kw), Y, X, wrt=("theta2x", "theta2v"))
    assert value == pytest.approx(_rmse(_drise(system, t0, v0, **kw), Y, X), rel=1e-10)
    fd = (_rmse(_drise(system, t0 + h, v0, **kw), Y, X) - _rmse(_drise(system, t0 - h, v0, **kw), Y, X)) / (2 * h)
    assert g["theta2x"] == pytest.approx(fd, rel=1e-5)
    fd_v = (_rmse(_drise(system, t0, v0 + h, **kw), Y, X) - _rmse(_drise(system, t0, v0 - h, **kw), Y, X)) / (2 * h)
    assert g["theta2v"] == pytest.approx(fd_v, rel=1e-5)


def test_gradient_in_eps_and_of_the_input_rmse(data):
    system, X, Y, D = data
    e0, h = 0.05, 1e-6
    value, g = loss_gradient(_drise(system, 1.1, eps=e0), Y, D, wrt=("eps", "theta2x"), target="d")
    fd = (_rmse(_drise(system, 1.1, eps=e0 + h), Y, D, "d") - _rmse(_drise(system, 1.1, eps=e0 - h), Y, D, "d")) / (
        2 * h
    )
    assert g["eps"] == pytest.approx(fd, rel=1e-5)
    dre = DRE(system, np.zeros(4), np.eye(4), MomentSet(theta2=1.1), contamination=Contamination(eps=e0))
    _, gd = loss_gradient(dre, Y, X, wrt=("eps",))
    dre_p = DRE(system, np.zeros(4), np.eye(4), MomentSet(theta2=1.1), contamination=Contamination(eps=e0 + h))
    dre_m = DRE(system, np.zeros(4), np.eye(4), MomentSet(theta2=1.1), contamination=Contamination(eps=e0 - h))
    assert gd["eps"] == pytest.approx((_rmse(dre_p, Y, X) - _rmse(dre_m, Y, X)) / (2 * h), rel=1e-5)


def test_gradient_refuses_what_it_cannot_differentiate(data):
    system, X, Y, D = data
    with pytest.raises(ParameterRangeError, match="compiled path covers"):
        loss_gradient(WassersteinKalmanFilter(system, np.zeros(4), np.eye(4), radius=0.1), Y, X)
    with pytest.raises(ParameterRangeError, match="wrt must be"):
        loss_gradient(_drise(system, 1.1), Y, X, wrt=("theta3x",))
    with pytest.raises(ParameterRangeError, match="target='d' needs"):
        loss_gradient(KalmanFilter(system, np.zeros(4), np.eye(4)), Y, X, target="d")
    with pytest.raises(ParameterRangeError, match="eps > 0"):
        loss_gradient(_drise(system, 1.1, eps=0.0), Y, X, wrt=("eps",))
    with pytest.raises(ParameterRangeError, match="shared"):
        loss_gradient(_drise(system, np.array([1.1, 1.2])), Y, X)
    with pytest.raises(DimensionError, match="truth must have shape"):
        loss_gradient(_drise(system, 1.1), Y, X[:, :2])
    Ym = Y.copy()
    Ym[3, 0] = np.nan
    with pytest.raises(ParameterRangeError, match="missing rows"):
        loss_gradient(_drise(system, 1.1), Ym, X)
