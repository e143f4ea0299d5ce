"""Properties of the solver that hold at any lattice: symmetry, batching, derivatives."""

import numpy as np
import pytest
from conftest import random_wings
from full_lattice import full_coefficients
from reference_influence import influence_matrices

from wingopt.solver import analyse
from wingopt.solver.onset import FlightState
from wingopt.solver.vlm import state_coefficients

COEFS = ("CX", "CY", "CZ", "Cl", "Cm", "Cn", "CL", "CD")


def _rel(a, b):
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))


@pytest.mark.parametrize("whole_aircraft", [False, True])
def test_half_systems_equal_full_solve_in_a_general_state(small_config, whole_aircraft):
    """Sym + antisym half systems reproduce one dense solve of both halves to 1e-10."""
    w = random_wings(3, seed=11)
    state = FlightState(alpha=w.alpha, V=w.V, beta=np.deg2rad([2.0, -3.0, 1.0]),
                        p_hat=np.array([0.02, -0.01, 0.03]), q_hat=np.array([0.01, 0.02, -0.02]),
                        r_hat=np.array([-0.015, 0.01, 0.02]))
    half = state_coefficients(w, state, small_config, whole_aircraft)
    full = full_coefficients(w, state, small_config, whole_aircraft)
    for k in COEFS:
        assert _rel(half[k], full[k]) < 1e-10, k


def test_analyse_base_state_equals_full_solve(small_config):
    w = random_wings(2, seed=5)
    a = analyse(w, small_config)
    full = full_coefficients(w, FlightState(alpha=w.alpha, V=w.V), small_config)
    for k in ("CL", "CD", "Cm", "CX", "CZ"):
        assert _rel(a.wing_alone.base[k], full[k]) < 1e-10, k


def test_lateral_forces_and_moments_vanish_at_zero_beta_and_rates(small_config):
    w = random_wings(4, seed=3)
    a = analyse(w, small_config)
    for co in (a.wing_alone, a.aircraft):
        for k in ("CY", "Cl", "Cn"):
            assert np.max(np.abs(co.base[k])) <= 1e-12, k
        # longitudinal perturbations create no lateral response, and vice versa
        for v in ("alpha", "q"):
            for k in ("CY", "Cl", "Cn"):
                assert np.max(np.abs(co.d[v][k])) <= 1e-12
        for v in ("beta", "p", "r"):
            for k in ("CX", "CZ", "Cm"):
                assert np.max(np.abs(co.d[v][k])) <= 1e-12


def test_batched_equals_one_by_one(small_config):
    w = random_wings(5, seed=8)
    batched = analyse(w, small_config).outputs()
    for i in range(len(w)):
        single = analyse(w.take([i]), small_config).outputs()
        for k, v in single.items():
            np.testing.assert_allclose(batched[k][i], v[0], rtol=1e-13, atol=0, err_msg=k)


def _central_difference(w, config, var, coef, whole_aircraft, h=1e-4):
    def at(s):
        kw = dict(alpha=w.alpha, V=w.V)
        if var == "alpha":
            kw["alpha"] = w.alpha + s
        elif var == "beta":
            kw["beta"] = s
        else:
            kw[var + "_hat"] = s
        return state_coefficients(w, FlightState(**kw), config, whole_aircraft)[coef]

    return (at(h) - at(-h)) / (2 * h)


VARS = ("alpha", "beta", "p", "q", "r")
COEF_NAMES = ("CX", "CY", "CZ", "Cl", "Cm", "Cn")


@pytest.mark.parametrize("whole_aircraft", [False, True])
@pytest.mark.parametrize("var", VARS)
def test_every_derivative_matches_a_resolve_central_difference(small_config, whole_aircraft, var):
    """All body-axis derivatives (and CL, CD w.r.t. alpha) of wing and aircraft, 1e-4 relative."""
    w = random_wings(3, seed=21 + whole_aircraft)
    co = analyse(w, small_config)
    co = co.aircraft if whole_aircraft else co.wing_alone
    names = COEF_NAMES + (("CL", "CD") if var == "alpha" else ())
    checked = 0
    for coef in names:
        exact = co.d[var][coef]
        if np.max(np.abs(exact)) < 1e-9:  # zero by symmetry (asserted elsewhere)
            continue
        fd = _central_difference(w, small_config, var, coef, whole_aircraft)
        assert _rel(exact, fd) < 1e-4, coef
        checked += 1
    assert checked >= 2


def test_circulation_is_linear_in_the_onset(small_config):
    """Gamma(alpha) = cos(alpha) Gamma_x + sin(alpha) Gamma_z exactly (linear system)."""
    from wingopt.solver.halfsystem import HalfSystem
    from wingopt.solver.mesh import build_lattice

    w = random_wings(1, seed=9)
    lat = build_lattice(w, small_config.lattice)
    sys_ = HalfSystem.of(lat, influence_matrices(lat), lat.n_panels)
    unit = lambda d: (lambda x: np.broadcast_to(np.asarray(d, float), x.shape))  # noqa: E731
    gx = sys_.solve_sym(sys_.rhs_of_sym(unit([1, 0, 0]))[..., None])
    gz = sys_.solve_sym(sys_.rhs_of_sym(unit([0, 0, 1]))[..., None])
    for a in np.deg2rad([-2.5, 1.0, 7.5]):
        g = sys_.solve_sym(sys_.rhs_of_sym(unit([np.cos(a), 0, np.sin(a)]))[..., None])
        np.testing.assert_allclose(g, np.cos(a) * gx + np.sin(a) * gz, rtol=0, atol=1e-12 * np.abs(gz).max())
