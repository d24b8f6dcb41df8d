"""The docstring examples of drise_opt.sdp run."""

import doctest

import pytest

import drise_opt.sdp.closed_form
import drise_opt.sdp.problem
import drise_opt.sdp.result


@pytest.mark.parametrize("module", [drise_opt.sdp.problem, drise_opt.sdp.closed_form, drise_opt.sdp.result])
def test_doctests(module):
    out = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert out.failed == 0
