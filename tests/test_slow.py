"""Slow tier (`make test-slow`): the same properties at the paper lattice."""

import numpy as np
import pytest
from conftest import random_wings
from full_lattice import full_coefficients

from wingopt.solver import SolverConfig
from wingopt.solver.onset import FlightState
from wingopt.solver.vlm import state_coefficients

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("whole_aircraft", [False, True])
def test_half_systems_equal_full_solve_at_the_paper_lattice(whole_aircraft):
    w = random_wings(1, seed=31)
    state = FlightState(alpha=w.alpha, V=w.V, beta=np.deg2rad(2.5), p_hat=0.02, q_hat=-0.01, r_hat=0.015)
    cfg = SolverConfig()
    half = state_coefficients(w, state, cfg, whole_aircraft)
    full = full_coefficients(w, state, cfg, whole_aircraft)
    for k in ("CX", "CY", "CZ", "Cl", "Cm", "Cn", "CL", "CD"):
        assert np.abs(half[k] / full[k] - 1).max() < 1e-10, k
