"""The section polars (``wingopt.solver.sections``) against Debian's XFOIL 6.99: NACA 2412
profile drag at Re 0.5, 1, 2 and 3 million, alpha -4 to 11 deg (64 points), NeuralFoil
``xlarge`` within a median 2% and at most 7% of XFOIL's (measured: median 1.0%, max 4.7%).

XFOIL is installed by ``.ci/run`` (apt); where it is missing the comparison is skipped with
the reason in the test summary, and with ``WINGOPT_REQUIRE_XFOIL=1`` (set by ``.ci/run``
once the install succeeded) a missing XFOIL fails instead."""

import os

import numpy as np
import pytest

from tests.xfoil_reference import xfoil_path, xfoil_point
from wingopt.solver.sections import section_polar

pytest.importorskip("neuralfoil", reason="NeuralFoil (with AeroSandbox, the dev extra) is not installed")

RE = (5e5, 1e6, 2e6, 3e6)
ALPHA = np.arange(-4.0, 12.0, 1.0)


def _xfoil_or_skip():
    if xfoil_path() is None:
        if os.environ.get("WINGOPT_REQUIRE_XFOIL") == "1":
            pytest.fail("XFOIL is required here (WINGOPT_REQUIRE_XFOIL=1) but `xfoil` is not on PATH")
        pytest.skip("Debian's xfoil is not installed (apt-get install xfoil; .ci/run installs it)")


@pytest.mark.integration
def test_neuralfoil_profile_drag_agrees_with_xfoil():
    _xfoil_or_skip()
    ref = np.array([[xfoil_point("2412", a, Re) for a in ALPHA] for Re in RE])   # [4, 16, (CL, CD)]
    ok = np.isfinite(ref).all(axis=2)
    # all 64 converged here; a point XFOIL does not converge on another machine is left out
    assert ok.sum() >= 60, f"XFOIL converged at only {ok.sum()} of the 64 points"
    A, R = np.meshgrid(ALPHA, RE)
    nf = section_polar(A, R, "xlarge")
    err = (np.abs(nf["CD"] - ref[..., 1]) / ref[..., 1])[ok]
    assert np.median(err) <= 0.02 and err.max() <= 0.07, (np.median(err), err.max())
    # the lift agrees too (attached range): within 0.05 in CL
    assert np.abs(nf["CL"] - ref[..., 0])[ok].max() < 0.05


def test_section_polar_shapes_and_bad_input():
    p = section_polar(np.array([[0.0, 4.0]]), 1e6, "xsmall")
    assert p["CD"].shape == (1, 2) and (p["CD"] > 0).all() and p["CL"][0, 1] > p["CL"][0, 0]
    assert ((0 <= p["confidence"]) & (p["confidence"] <= 1)).all()
    with pytest.raises(ValueError, match="unknown NeuralFoil model size 'huge'"):
        section_polar(0.0, 1e6, "huge")
    with pytest.raises(ValueError, match="positive, finite Reynolds"):
        section_polar(0.0, -1.0)
