"""Every ``run`` checks its arguments the same way: the time-varying estimators and the
constant-gain ``SteadyState`` share one preamble (``Estimator._run_inputs``), so a bad ``keep`` or
``on_failure`` is refused alike, ``keep=`` stores the same fields and the default failure policy
(raise for one record, record for a batch) is the same on either path."""

from __future__ import annotations

import numpy as np
import pytest

import drise_opt as do
from drise_opt.errors import NumericalError, ParameterRangeError
from drise_opt.filters import SteadyState
from drise_opt.filters.result import RESULT_FIELDS


def _system() -> do.LTVSystem:
    A = np.array([[1.0, 0.1], [0.0, 0.9]])
    return do.LTVSystem(A=A, C=np.eye(2), Q=0.01 * np.eye(2), R=0.1 * np.eye(2), G=np.array([[0.0], [0.1]]))


def _estimators() -> dict[str, do.Estimator]:
    s = _system()
    x0, P0 = np.zeros(2), np.eye(2)
    kf = do.KalmanFilter(s, x0, P0)
    drise = do.DRISE(s, x0, P0, do.MomentSet(theta2=1.05), contamination=do.Contamination(eps=0.05))
    return {"KF": kf, "DRISE": drise, "SteadyState(KF)": SteadyState(do.KalmanFilter(s, x0, P0))}


ESTIMATORS = list(_estimators())


def _records(B: int | None = None) -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.standard_normal((30, 2) if B is None else (B, 30, 2))


@pytest.mark.parametrize("name", ESTIMATORS)
@pytest.mark.parametrize(
    "keep,match",
    [("x", "keep must be a sequence of field names"), (("x", "Q"), "keep must be a sequence of field names")],
)
def test_a_bad_keep_is_refused_alike(name, keep, match):
    with pytest.raises(ParameterRangeError, match=match):
        _estimators()[name].run(_records(), keep=keep)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_a_bad_on_failure_is_refused_alike(name):
    with pytest.raises(ParameterRangeError, match="on_failure must be one of"):
        _estimators()[name].run(_records(), on_failure="skip")


@pytest.mark.parametrize("name", ESTIMATORS)
@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_keep_stores_only_the_fields_asked_for(name, backend):
    est = _estimators()[name]
    res = est.run(_records(4), keep=("x",), backend=backend)
    assert res.x.shape == (4, 30, 2)
    full = est.run(_records(4), backend=backend)
    np.testing.assert_array_equal(res.x, full.x)
    for field in set(RESULT_FIELDS) - {"x"}:
        assert getattr(res, field, None) is None or field in ("failed_step", "failure"), field


@pytest.mark.parametrize("name", ESTIMATORS)
@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_the_default_failure_policy_raises_for_one_record_and_records_in_a_batch(name, backend):
    est = _estimators()[name]
    Y = _records(3)
    Y[1, 10:] = 1.7e308  # trial 1's estimate overflows a few steps later
    res = est.run(Y, backend=backend)
    assert res.failed_step.tolist()[0] == -1 and res.failed_step.tolist()[2] == -1
    assert res.failed_step[1] > 0 and res.failure[1]
    with pytest.raises(NumericalError):
        est.run(Y[1], backend=backend)
