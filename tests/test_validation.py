"""Reference values: analytic or published results with stated tolerances (SPEC section 3)."""

import numpy as np
import pytest

from wingopt.solver import LatticeSettings, SolverConfig, WingBatch, analyse
from wingopt.solver.camber import thin_airfoil_zero_lift_angle


def planar_wing(AR, taper, camber=False, alpha_deg=4.0):
    """Unswept, untwisted, flat-dihedral wing of aspect ratio AR (root chord 1 m)."""
    b = AR * (1 + taper) / 4
    return WingBatch(c_r=1.0, b=b, taper=taper, sweep=0.0, twist=0.0, dihedral=0.0,
                     alpha=np.deg2rad(alpha_deg), V=40.0, camber=camber)


def wing_alone(wing, n_chord=20, n_span=40):
    return analyse(wing, SolverConfig(lattice=LatticeSettings(n_chord, n_span), aircraft=None)).wing_alone


def helmbold(A):
    """Helmbold's lift slope 2 pi A / (2 + sqrt(A^2 + 4)) [1/rad] (elliptic loading)."""
    return 2 * np.pi * A / (2 + np.sqrt(A**2 + 4))


def span_efficiency(co, AR):
    return co.base["CL"][0] ** 2 / (np.pi * AR * co.base["CD"][0])


def richardson(f_coarse, n_coarse, f_fine, n_fine):
    """Extrapolate f(n) = f_inf + C/n (first-order spanwise convergence of the tip)."""
    return f_fine - (f_coarse - f_fine) / (n_fine / n_coarse - 1)


def glauert_lifting_line(AR, taper, n_terms=60):
    """Prandtl lifting line by Glauert's series: (lift slope [1/rad], span efficiency)."""
    theta = np.linspace(1e-3, np.pi / 2, n_terms)
    semi = AR * (1 + taper) / 4
    c = 1 - (1 - taper) * np.cos(theta)
    mu = c * 2 * np.pi / (8 * semi)
    n = 2 * np.arange(n_terms) + 1
    M = np.sin(np.outer(theta, n)) * (mu[:, None] * n[None, :] + np.sin(theta)[:, None])
    A = np.linalg.solve(M, mu * np.sin(theta))
    return np.pi * AR * A[0], 1 / (1 + np.sum(n[1:] * (A[1:] / A[0]) ** 2))


@pytest.mark.parametrize("AR,tol", [(6.0, 0.04), (20.0, 0.02)])
def test_tapered_lift_slope_against_helmbold(AR, tol):
    co = wing_alone(planar_wing(AR, 0.45))
    assert abs(co.d["alpha"]["CL"][0] / helmbold(AR) - 1) < tol


def test_rectangular_plate_against_converged_lattice():
    """A rectangular AR-6 plate sits ~6% below Helmbold; 20x40 is within 1% of converged."""
    w = planar_wing(6.0, 1.0)
    cla_40 = wing_alone(w, 20, 40).d["alpha"]["CL"][0]
    cla_64 = wing_alone(w, 32, 64).d["alpha"]["CL"][0]
    converged = richardson(cla_40, 40, cla_64, 64)
    assert abs(cla_40 / converged - 1) < 0.01
    assert 0.05 < 1 - cla_40 / helmbold(6.0) < 0.08


def test_span_efficiency_of_an_elliptic_like_wing():
    """Taper 0.45: e within 2% of the grid-converged value, which is within 1.5% of lifting line."""
    AR = 6.0
    w = planar_wing(AR, 0.45)
    e_40 = span_efficiency(wing_alone(w, 20, 40), AR)
    e_64 = span_efficiency(wing_alone(w, 32, 64), AR)
    converged = richardson(e_40, 40, e_64, 64)
    assert abs(e_40 / converged - 1) < 0.02
    _, e_ll = glauert_lifting_line(AR, 0.45)
    assert abs(converged / e_ll - 1) < 0.015
    assert 0.97 < converged <= 1.0


def test_grid_convergence_of_the_lift_slope():
    w = planar_wing(8.0, 0.45)
    cla = [wing_alone(w, nc, ns).d["alpha"]["CL"][0] for nc, ns in [(5, 10), (10, 20), (20, 40)]]
    steps = np.abs(np.diff(cla))
    assert steps[1] < 0.6 * steps[0]
    assert steps[1] / cla[-1] < 0.01


def test_naca2412_zero_lift_angle_on_a_high_aspect_ratio_wing():
    assert np.rad2deg(thin_airfoil_zero_lift_angle()) == pytest.approx(-2.077, abs=0.002)
    l0 = {}
    for AR in (30.0, 50.0):
        co = wing_alone(planar_wing(AR, 1.0, camber=True, alpha_deg=0.0))
        l0[AR] = np.rad2deg(-co.base["CL"][0] / co.d["alpha"]["CL"][0])
    assert l0[30.0] == pytest.approx(-2.08, abs=0.2)  # the acceptance tolerance
    assert l0[50.0] == pytest.approx(-2.077, abs=0.03)  # tends to thin-airfoil theory
    assert abs(l0[50.0] + 2.077) < abs(l0[30.0] + 2.077)


def test_camber_enters_through_the_normals_only():
    """Same lattice with and without camber: lift slope equal to 1%, CL(0) > 0 only with camber."""
    flat = wing_alone(planar_wing(10.0, 0.5, camber=False, alpha_deg=0.0), 10, 20)
    cambered = wing_alone(planar_wing(10.0, 0.5, camber=True, alpha_deg=0.0), 10, 20)
    assert abs(flat.base["CL"][0]) < 1e-12
    assert cambered.base["CL"][0] > 0.15
    assert cambered.d["alpha"]["CL"][0] == pytest.approx(flat.d["alpha"]["CL"][0], rel=0.01)
    from wingopt.solver.mesh import build_lattice

    lf = build_lattice(planar_wing(10.0, 0.5, camber=False), LatticeSettings(10, 20))
    lc = build_lattice(planar_wing(10.0, 0.5, camber=True), LatticeSettings(10, 20))
    np.testing.assert_array_equal(lf.nodes, lc.nodes)
    np.testing.assert_array_equal(lf.cp, lc.cp)
    assert np.max(np.abs(lf.normal - lc.normal)) > 0.05


def test_lift_is_nearly_linear_in_alpha_over_the_design_range():
    """Thin-wing theory: CL(alpha) is linear up to the small cos/sin and induced terms."""
    w = WingBatch.from_degrees(c_r=0.9, b=7.0, taper=0.45, sweep=2.0, twist=2.0, dihedral=3.0,
                               alpha=np.linspace(-2.5, 7.5, 5), V=45.0)
    co = wing_alone(w, 10, 20)
    cl, cla = co.base["CL"], co.d["alpha"]["CL"]
    chord_slope = np.diff(cl) / np.diff(w.alpha)
    assert np.max(np.abs(chord_slope / cla.mean() - 1)) < 0.01
    assert np.max(np.abs(cla / cla.mean() - 1)) < 0.01
