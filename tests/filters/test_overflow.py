"""Issue 11, item 1: silent overflow. An unstable mode that the measurements do not see makes the
recursion overflow; every filter reports it as a NumericalError naming the time step (and the trial
of a batch) -- never a NaN row, never numpy's LinAlgError."""

from __future__ import annotations

import numpy as np
import pytest

import drise_opt as do
from drise_opt.errors import NumericalError

UNSTABLE = dict(A=np.diag([0.5, 1.2]), C=[[1.0, 0.0]], Q=np.eye(2), R=np.eye(1))


def _filters():
    s0 = do.LTVSystem(**UNSTABLE)
    s = do.LTVSystem(**UNSTABLE, G=[[1.0], [0.0]])
    th, c = do.MomentSet(theta2=1.05), do.Contamination(0.05)
    return {
        "KF": do.KalmanFilter(s0, np.zeros(2), np.eye(2)),
        "ISE": do.ISE(s, np.zeros(2), np.eye(2)),
        "DRE": do.DRE(s0, np.zeros(2), np.eye(2), th, contamination=c),
        "DRISE": do.DRISE(s, np.zeros(2), np.eye(2), th, contamination=c),
        "KL": do.KLRobustKalmanFilter(s0, np.zeros(2), np.eye(2), tolerance=0.05),
    }


@pytest.mark.parametrize("name", ["KF", "ISE", "DRE", "DRISE", "KL"])
def test_overflow_of_an_unobserved_unstable_mode_is_named(name):
    est = _filters()[name]
    with pytest.raises(NumericalError, match=r"at time step k = \d+: "):
        est.run(np.zeros((2500, 1)))
    res = est.run(np.zeros((2, 2500, 1)))  # a batch records it per trial
    assert np.all(res.failed_step > 100) and all(f.startswith("NumericalError") for f in res.failure)
    k = res.failed_step[0]
    assert np.all(np.isfinite(res.x[0, : k - 1])) and np.all(np.isnan(res.x[0, k - 1 :]))


@pytest.mark.parametrize("name", ["KF", "DRE", "DRISE"])
def test_all_measurements_missing_on_an_unstable_system(name):
    est = _filters()[name]
    with pytest.raises(NumericalError, match=r"at time step k = \d+: .*not finite"):
        est.run(np.full((2500, 1), np.nan))


def test_random_walk_unobserved_with_inflation_overflows_with_a_named_step():
    """theta2^x = 1.05 inflates the unobserved random walk by 5 % a step (NaN from row 14529 before)."""
    s = do.LTVSystem(A=np.eye(2), C=[[1.0, 0.0]], Q=np.eye(2), R=np.eye(1))
    with pytest.raises(NumericalError, match=r"at time step k = 14\d\d\d: .*not finite"):
        do.DRE(s, np.zeros(2), np.eye(2), do.MomentSet(theta2=1.05)).run(np.zeros((15_000, 1)))


@pytest.mark.parametrize("theta", [1e150, 1e300])
@pytest.mark.parametrize("cls", [do.DRE, do.DRISE])
def test_huge_theta_is_finite_psd_or_a_named_numerical_error(cls, theta):
    """theta2 = 1e150 gave NaN at step 3 (or a misdiagnosed IndefiniteInnovationError)."""
    kw = dict(G=[[1.0], [0.0]]) if cls is do.DRISE else {}
    s = do.LTVSystem(A=0.9 * np.eye(2), C=np.eye(2), Q=np.eye(2), R=np.eye(2), **kw)
    try:
        r = cls(s, np.zeros(2), np.eye(2), do.MomentSet(theta2=theta)).run(np.ones((10, 2)))
    except do.IndefiniteInnovationError:  # pragma: no cover - the misdiagnosis of the issue
        pytest.fail("huge theta2 misread as an indefinite S_k")
    except NumericalError as err:
        assert "at time step k = " in str(err)
        return
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.P))
    assert np.all(np.linalg.eigvalsh(r.P)[:, 0] >= -1e-8 * np.abs(r.P).max())


def test_clip_input_whitening_of_a_lost_covariance_is_a_named_numerical_error():
    """Issue 11, item 9: the clip_input Cholesky raised numpy's LinAlgError."""
    from drise_opt.filters.common import StepMatrices
    from drise_opt.filters.drise import drise_update

    m = StepMatrices(
        A=np.eye(2)[None], Q=np.eye(2)[None], C=np.eye(2)[None], R=np.eye(2)[None], G=np.array([[1.0], [0.0]])[None]
    )
    with pytest.raises(NumericalError, match=r"C P\^- C\^T \+ R \(the whitening of clip_input=True\) is not positive"):
        drise_update(np.zeros((1, 2)), -5.0 * np.eye(2)[None], np.ones((1, 2)), m, K=1.0, clip_input=True)
