"""The KKT polish of the KL ball's largest-trace member (sdp/kl_polish.py) against independent answers."""

from __future__ import annotations

import numpy as np
import pytest

from drise_opt.ambiguity import KLSet
from drise_opt.errors import NumericalError, SolverFailure
from drise_opt.sdp import sets as sets_module
from drise_opt.sdp.kl_polish import kl_largest_trace_kkt
from drise_opt.sdp.sets import largest_trace_member
from tests.helpers import random_spd


def kl(S, N):
    """Gaussian relative entropy KL(N(0, S) || N(0, N)) with the factor 1/2."""
    d = N.shape[0]
    return 0.5 * (np.trace(np.linalg.solve(N, S)) - d - np.linalg.slogdet(S)[1] + np.linalg.slogdet(N)[1])


@pytest.mark.parametrize("seed,c", [(0, 0.01), (1, 0.1), (2, 0.5), (3, 2.0)])
def test_the_polished_member_is_the_largest_trace_member(seed, c):
    rng = np.random.default_rng(seed)
    N = random_spd(rng, 4, 0.05, 3.0)
    S = largest_trace_member(KLSet(c), N)
    assert kl(S, N) == pytest.approx(c, rel=1e-11)  # on the boundary
    # Levy-Nikoukhah's tilt (a closed form, another formula) is the same matrix to round-off
    V = KLSet(c).least_favourable(N).covariance
    assert np.max(np.abs(S - V)) <= 1e-11 * np.max(np.abs(V))
    # no member on the boundary has a larger trace (random directions, scaled onto the boundary)
    for _ in range(20):
        A = random_spd(rng, 4, 0.05, 3.0)
        lo, hi = 0.0, 1.0
        while kl(N + hi * A, N) < c:
            hi *= 2.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if kl(N + mid * A, N) < c else (lo, mid)
        assert np.trace(N + lo * A) <= np.trace(S) * (1 + 1e-12)


def test_the_polish_improves_the_sdp_and_is_checked_against_its_value(monkeypatch):
    rng = np.random.default_rng(4)
    N = random_spd(rng, 3, 0.1, 2.0)
    V = KLSet(0.2).least_favourable(N).covariance
    bare = {}

    def spy(Nn, c, S0, **kw):
        bare["S0"] = S0
        return kl_largest_trace_kkt(Nn, c, S0, **kw)

    monkeypatch.setattr(sets_module, "kl_largest_trace_kkt", spy)
    S = largest_trace_member(KLSet(0.2), N)
    scale = np.trace(N) / 3
    err_sdp = np.max(np.abs(bare["S0"] * scale - V)) / np.max(np.abs(V))
    err_pol = np.max(np.abs(S - V)) / np.max(np.abs(V))
    assert err_pol < 1e-12 < 1e-9 < err_sdp  # the interior-point matrix alone is not that accurate
    # a polish that lands elsewhere is refused by the SDP's value
    monkeypatch.setattr(sets_module, "kl_largest_trace_kkt", lambda Nn, c, S0, **kw: 1.01 * S0)
    with pytest.raises(SolverFailure, match="KKT polish") as info:
        largest_trace_member(KLSet(0.2), N)
    assert info.value.status == "inconsistent"


def test_a_start_on_the_wrong_side_is_a_numerical_error():
    N = np.diag([1.0, 2.0])
    with pytest.raises(NumericalError, match="Sigma0"):
        kl_largest_trace_kkt(N, 0.1, 0.5 * N)  # inside, below the nominal: no positive multiplier
