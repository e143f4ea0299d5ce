"""Sign conventions of a conventional aircraft, and the lattice geometry itself."""

import numpy as np
import pytest
from conftest import random_wings

from wingopt.conventions import reference_geometry
from wingopt.solver import LatticeSettings, SolverConfig, WingBatch, analyse
from wingopt.solver.mesh import HTAIL, VTAIL, WING, build_lattice, trapezoid_corners

CONVENTIONAL = WingBatch.from_degrees(c_r=1.0, b=7.5, taper=0.45, sweep=3.0, twist=2.0, dihedral=4.0,
                                      alpha=3.0, V=45.0)


@pytest.fixture(scope="module")
def conventional():
    return analyse(CONVENTIONAL, SolverConfig(lattice=LatticeSettings(10, 20)))


def test_expected_signs_of_a_conventional_aircraft(conventional):
    wa, ac = conventional.wing_alone, conventional.aircraft
    assert wa.d["alpha"]["Cm"][0] < 0  # Cm_alpha (swept wing about its root quarter chord)
    assert wa.d["p"]["Cl"][0] < 0  # roll damping
    assert wa.d["q"]["Cm"][0] < 0  # pitch damping
    assert ac.d["beta"]["CY"][0] < 0  # side force opposes sideslip
    assert ac.d["beta"]["Cl"][0] < 0  # dihedral effect
    assert ac.d["beta"]["Cn"][0] > 0  # weathercock stability
    assert ac.d["r"]["Cn"][0] < 0  # yaw damping
    assert ac.d["alpha"]["Cm"][0] < wa.d["alpha"]["Cm"][0]  # the tail stabilises in pitch
    assert ac.d["alpha"]["CZ"][0] < 0  # z down: lift grows with alpha


def test_dihedral_effect_grows_with_dihedral():
    w = WingBatch.from_degrees(c_r=1.0, b=7.5, taper=0.45, sweep=0.0, twist=0.0, dihedral=[0.0, 3.0, 6.0],
                               alpha=3.0, V=45.0)
    clb = analyse(w, SolverConfig(lattice=LatticeSettings(6, 12), aircraft=None)).wing_alone.d["beta"]["Cl"]
    assert clb[0] < 0.005 and np.all(np.diff(clb) < 0)


def test_dimensional_outputs_decode_from_coefficients(conventional):
    out = conventional.outputs()
    q, S, mac, B = out["q"], out["S"], out["mac"], 2 * CONVENTIONAL.b
    np.testing.assert_allclose(out["L"], q * S * out["CL"], rtol=1e-14)
    np.testing.assert_allclose(out["D"], q * S * out["CD"], rtol=1e-14)
    np.testing.assert_allclose(out["F_root"], q * S * out["C_shear"], rtol=1e-14)
    np.testing.assert_allclose(out["M_bend"], q * S * B * out["C_bend"], rtol=1e-14)
    np.testing.assert_allclose(out["M_twist"], q * S * mac * out["C_twist"], rtol=1e-14)
    # the right half carries half the lift-ish load, upward, bending the tip up
    assert 0.4 < out["F_root"][0] / out["L"][0] < 0.6
    assert out["M_bend"][0] > 0


def test_reference_geometry_is_the_trapezoid_of_the_lattice():
    """S, AR and mac from the planform itself: the chords at the lattice's own stations
    (leading to trailing edge of the untwisted, flat wing), integrated over the span by
    Simpson's rule (exact for the linear chord and its square), both halves."""
    c_r, b, taper = 1.0, 7.5, 0.45
    S, AR, mac = reference_geometry(c_r, b, taper)
    w = WingBatch.from_degrees(c_r=c_r, b=b, taper=taper, sweep=3.0, twist=0.0, dihedral=0.0, alpha=0.0, V=45.0)
    cor = trapezoid_corners(np.zeros((1, 3)), w.b, w.c_r, w.c_r * w.taper, w.sweep, w.dihedral, w.twist, 1, 40)[0]
    y, chord = cor[0, :, 1], cor[-1, :, 0] - cor[0, :, 0]  # stations [41] and their chords
    h = y[1] - y[0]
    simpson = lambda f: h / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())  # noqa: E731
    area = 2 * simpson(chord)
    assert S == pytest.approx(area, rel=1e-12)
    assert AR == pytest.approx((2 * y[-1]) ** 2 / area, rel=1e-12)
    assert mac == pytest.approx(2 * simpson(chord**2) / area, rel=1e-12)


def test_lattice_tip_position_area_and_linear_twist():
    w = random_wings(3, seed=2)
    cor = trapezoid_corners(np.zeros((3, 3)), w.b, w.c_r, w.c_r * w.taper, w.sweep, w.dihedral, w.twist, 20, 40)
    tip_qc = cor[:, 0, -1] + 0.25 * (cor[:, -1, -1] - cor[:, 0, -1])
    np.testing.assert_allclose(tip_qc[:, 1], w.b * np.cos(w.dihedral), rtol=1e-14)
    np.testing.assert_allclose(tip_qc[:, 2], w.b * np.sin(w.dihedral), rtol=1e-14)
    np.testing.assert_allclose(tip_qc[:, 0], w.b * np.tan(w.sweep), rtol=1e-14)
    # section incidence along the span is exactly -twist * eta
    chord_vec = cor[:, -1] - cor[:, 0]  # [B, S+1, 3]
    n0 = np.stack([np.zeros(3), -np.sin(w.dihedral), np.cos(w.dihedral)], -1)
    inc = np.arctan2(-np.einsum("bsk,bk->bs", chord_vec, n0), chord_vec[..., 0])
    np.testing.assert_allclose(inc, -w.twist[:, None] * np.linspace(0, 1, 41)[None], atol=1e-14)
    # planform area projected on the dihedral plane equals S (untwisted check)
    flat = trapezoid_corners(np.zeros((3, 3)), w.b, w.c_r, w.c_r * w.taper, w.sweep, w.dihedral, 0 * w.twist, 20, 40)
    d1, d2 = flat[:, 1:, 1:] - flat[:, :-1, :-1], flat[:, :-1, 1:] - flat[:, 1:, :-1]
    area = 0.5 * np.linalg.norm(np.cross(d1, d2), axis=-1).sum((1, 2))
    np.testing.assert_allclose(2 * area, w.s_ref, rtol=1e-12)


def test_reference_aircraft_lattice_placement():
    w = WingBatch.from_degrees(c_r=0.8, b=6.0, taper=0.4, sweep=0, twist=0, dihedral=0, alpha=0, V=40)
    lat = build_lattice(w, LatticeSettings(4, 8), SolverConfig().aircraft)
    ht, vt = lat.panels(HTAIL), lat.panels(VTAIL)
    assert len(lat.panels(WING)) == 32 and len(ht) == 64 and len(vt) == 64
    assert lat.n_mirrored == 32 + 64
    # tail leading edge 4.05 m from the nose, wing root quarter chord at 1.75 + c_r/4
    x_le_ht = 4.05 - (1.75 + 0.2)
    assert lat.nodes[0, lat.ia[ht], 0].min() == pytest.approx(x_le_ht + 1.95 / 8 / 4, abs=1e-12)
    assert np.all(np.abs(lat.normal[0, vt, 1]) == pytest.approx(1.0))
    assert lat.cp[0, vt, 2].max() < 1.3 and lat.cp[0, vt, 2].min() > 0


@pytest.mark.integration
def test_tail_derivatives_are_smooth_in_span():
    """The wing wake lies in the tail plane; the core keeps the tail's response smooth."""
    b = np.linspace(5.0, 10.0, 41)
    w = WingBatch.from_degrees(c_r=0.9, b=b, taper=0.45, sweep=2.0, twist=0.0, dihedral=0.0, alpha=3.0, V=45.0)
    out = analyse(w).outputs()
    for name in ("M_alpha", "N_beta", "F_YV"):
        v = out[name]
        assert np.max(np.abs(np.diff(v, 2)) / np.abs(v[1:-1])) < 0.01, name


def test_half_wing_loads_are_consistent_with_the_whole_wing(conventional):
    """Right-half root loads against whole-wing resultants (symmetric flight)."""
    out, wa = conventional.outputs(), conventional.wing_alone
    q, S = out["q"][0], out["S"][0]
    # normal force of the whole wing along z_g (body -CZ), half of it through the right root
    assert out["F_root"][0] == pytest.approx(-0.5 * q * S * wa.base["CZ"][0], rel=1e-12)
    # the right half's pitching moment about the root c/4 is half the wing's
    assert 2 * out["C_twist"][0] == pytest.approx(wa.base["Cm"][0], rel=1e-12)
    # lift acts aft of the root quarter chord of a swept wing: nose-down twist at the root
    assert out["M_twist"][0] < 0


def _munk_constant_by_quadrature(length: float, diameter: float) -> float:
    """``(k2 - k1) Vol`` [m^3] of a prolate spheroid from the potential-flow integrals of
    Lamb (Hydrodynamics, §373), evaluated numerically: semi-axes ``a = l/2``, ``r = d/2``,
    ``alpha0 = a r^2 int_0^inf dl / ((a^2 + l)^(3/2) (r^2 + l))``,
    ``beta0 = a r^2 int_0^inf dl / ((a^2 + l)^(1/2) (r^2 + l)^2)``,
    ``k1 = alpha0 / (2 - alpha0)``, ``k2 = beta0 / (2 - beta0)``, ``Vol = 4/3 pi a r^2``."""
    from scipy.integrate import quad

    a, r = length / 2, diameter / 2
    alpha0 = a * r**2 * quad(lambda t: 1 / ((a**2 + t) ** 1.5 * (r**2 + t)), 0, np.inf, epsabs=0, epsrel=1e-12)[0]
    beta0 = a * r**2 * quad(lambda t: 1 / ((a**2 + t) ** 0.5 * (r**2 + t) ** 2), 0, np.inf, epsabs=0, epsrel=1e-12)[0]
    assert alpha0 + 2 * beta0 == pytest.approx(2.0, rel=1e-9)  # Lamb's identity: a check on the quadrature
    return (beta0 / (2 - beta0) - alpha0 / (2 - alpha0)) * 4 / 3 * np.pi * a * r**2


def test_fuselage_adds_its_munk_moments_and_nothing_else():
    from dataclasses import replace

    from wingopt.solver.fuselage import lamb_factors, munk_constant

    k1, k2 = lamb_factors(6.0, 0.5)
    assert (k1, k2) == pytest.approx((0.01553, 0.96987), abs=2e-5)
    cfg = SolverConfig(lattice=LatticeSettings(6, 10))
    slim = replace(cfg, aircraft=replace(cfg.aircraft, fuselage_diameter=1e-6))
    w = CONVENTIONAL
    full, none = analyse(w, cfg).aircraft, analyse(w, slim).aircraft
    K = _munk_constant_by_quadrature(6.0, 0.5)
    assert munk_constant(6.0, 0.5) == pytest.approx(K, rel=1e-9)
    # slender-body theory (k2 - k1 -> 1): the couple is q Vol sin(2 alpha), within 5% at l/d = 12
    assert K == pytest.approx(np.pi / 6 * 6.0 * 0.5**2, rel=0.05)
    S, c, B = w.s_ref[0], w.c_ref[0], w.b_ref[0]
    assert full.d["alpha"]["Cm"][0] - none.d["alpha"]["Cm"][0] == pytest.approx(
        2 * K * np.cos(2 * w.alpha[0]) / (S * c), rel=1e-6)  # destabilising: positive
    assert full.d["beta"]["Cn"][0] - none.d["beta"]["Cn"][0] == pytest.approx(
        -2 * K * np.cos(w.alpha[0]) / (S * B), rel=1e-6)  # destabilising: negative
    for v, k in (("beta", "CY"), ("p", "Cl"), ("r", "Cn"), ("alpha", "CZ")):
        assert full.d[v][k][0] == none.d[v][k][0]


def test_reference_aircraft_refuses_a_fin_outside_the_plane_of_symmetry():
    from wingopt.solver import GeometryError, ReferenceAircraft, TailSurface

    with pytest.raises(GeometryError, match="plane of symmetry"):
        ReferenceAircraft(vtail=TailSurface(1.95, 1.0, 1.3, 4.05, 1.9, 80.0))
    with pytest.raises(GeometryError, match="horizontal tail"):
        ReferenceAircraft(htail=TailSurface(1.95, 0.6, 1.0, 4.05, 1.9, 90.0))
