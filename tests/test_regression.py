"""Pinned regression values (not references): any numerical change to the solver shows here.

Produced by this solver at the paper lattice (20 x 40 per semi-span, tails 8 x 8) with the
reference aircraft; re-pin only for an intended change, and say why in the commit. The
reference quantities S, AR, mac and q are not pinned: they are derived here from first
principles (chord integrals of the trapezoid, the ISA atmosphere).
"""

import numpy as np
import pytest

from wingopt.solver import WingBatch, analyse

WINGS = dict(c_r=[0.9, 1.15], b=[7.0, 9.5], taper=[0.45, 0.32], sweep=[2.0, 4.8], twist=[2.0, 4.5],
             dihedral=[3.0, 5.5], alpha=[3.0, -1.5], V=[45.0, 52.0])

PINNED = {
    'CL': [0.4158729510126234, -0.12654128793336994],
    'CD': [0.002669404138853416, 0.0006221664345970161],
    'Cm': [-0.11625925134761221, 0.024099108223941814],
    'Cm_alpha': [-0.9985056828739602, -2.1573666842859],
    'Cl_p': [-0.6743134722526808, -0.6524855355750196],
    'Cm_q': [-1.9883066726346137, -5.213423185620684],
    'F_YV': [-104.52653043329691, -129.5634693841058],
    'F_ZW': [-1366.711854408964, -2454.273606633618],
    'M_alpha': [-16522.085487732398, -49889.50101979392],
    'L_beta': [-10087.62334539639, -42151.75418202731],
    'N_beta': [8883.130566869093, 14529.566261824333],
    'L_p': [-14815.377102866234, -48134.01947614352],
    'N_r': [-898.7618125621633, -979.7913404501728],
    'C_shear': [0.20772135870247685, -0.06325710590651594],
    'C_bend': [0.041894284998820114, -0.020320618217729115],
    'C_twist': [-0.05812962567380609, 0.012049554111970881],
    'L': [4192.52056983992, -2689.1514580903927],
    'D': [26.910939348443122, 13.221769764603899],
    'F_root': [2094.0916379262094, -1344.2880293162161],
    'M_bend': [5912.8565987293805, -8204.904494312384],
    'M_twist': [-400.71608031788236, 211.54773650757497],
}


@pytest.fixture(scope="module")
def outputs():
    return analyse(WingBatch.from_degrees(**WINGS)).outputs()


@pytest.mark.parametrize("name", sorted(PINNED))
def test_pinned_output(outputs, name):
    np.testing.assert_allclose(outputs[name], PINNED[name], rtol=1e-10, atol=0)


def _chord_integrals(c_r: float, b: float, taper: float) -> tuple[float, float]:
    """``int_0^b c dy`` [m^2] and ``int_0^b c^2 dy`` [m^3] of one half wing whose chord falls
    linearly from ``c_r`` at the root to ``taper c_r`` at ``y = b``, by 3-point Gauss-Legendre
    quadrature (exact for polynomials up to degree 5)."""
    t, w = np.polynomial.legendre.leggauss(3)
    y = 0.5 * b * (t + 1.0)
    c = c_r + (taper * c_r - c_r) * y / b
    return 0.5 * b * float(np.sum(w * c)), 0.5 * b * float(np.sum(w * c * c))


def _isa_density(h: float) -> float:
    """ISA troposphere density [kg/m^3] at geopotential altitude ``h`` [m]."""
    T0, lapse, g0, R, rho0 = 288.15, 0.0065, 9.80665, 287.05287, 1.225
    return rho0 * (1.0 - lapse * h / T0) ** (g0 / (R * lapse) - 1.0)


def test_reference_quantities_from_first_principles(outputs):
    """S = both halves' chord integral, mac = (2/S) int c^2 dy, AR = span^2 / S with span 2b,
    and q = rho V^2 / 2 in the ISA atmosphere at 1200 m (the paper's recovered density
    differs from the ISA formula by 8e-6 relative)."""
    for i in range(2):
        c_r, b, taper, V = (WINGS[k][i] for k in ("c_r", "b", "taper", "V"))
        area_half, second_moment = _chord_integrals(c_r, b, taper)
        S = 2.0 * area_half
        assert outputs["S"][i] == pytest.approx(S, rel=1e-14)
        assert outputs["mac"][i] == pytest.approx(2.0 * second_moment / S, rel=1e-14)
        assert outputs["AR"][i] == pytest.approx((2.0 * b) ** 2 / S, rel=1e-14)
        assert outputs["q"][i] == pytest.approx(0.5 * _isa_density(1200.0) * V**2, rel=1e-5)
