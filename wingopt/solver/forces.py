"""Kutta-Joukowski panel forces, resultants, root loads and body-axis coefficients."""

from __future__ import annotations

import numpy as np

from wingopt.conventions import G2B


def panel_sum(a):
    """``a[B, N, ...]`` summed over its panels (axis 1) in one fixed order, panel 0 first.

    Each case's sum is a left-to-right accumulation over its own panels, whatever the
    batch size or the memory layout: ``ndarray.sum`` switches to pairwise summation when
    the panel axis is the innermost one (a batch of one case), which changed the last
    bits of the root loads with ``execution.batch_size``. The accumulation is
    the one numpy does for a batch of two or more, so those results are unchanged.
    """
    # ``add.accumulate`` is sequential by definition (each partial sum is an output), so
    # its last slice is exactly the left-to-right loop, at C speed (100x the Python loop)
    return np.add.accumulate(np.asarray(a), axis=1)[:, -1]


def panel_forces(gamma, vel, bound, rho):
    """``F_i = rho Gamma_i (V_i x l_i)`` on each bound leg.

    Parameters
    ----------
    gamma[B, N, k] : circulation of k solutions [m^2/s]
    vel[B, N, k, 3] : total local velocity at the bound-leg midpoints [m/s]
    bound[B, N, 3] : bound-leg vectors [m]
    rho : air density [kg/m^3]

    Returns
    -------
    F_g[B, N, k, 3] : panel forces, geometry frame [N]
    """
    return rho * gamma[..., None] * np.cross(vel, bound[:, :, None, :])


def resultant(F_g, points):
    """Total force and moment about the origin (the wing root quarter chord).

    F_g[B, N, k, 3], points[B, N, 3] -> (F[B, k, 3], M[B, k, 3]) in the geometry frame.
    """
    return panel_sum(F_g), panel_sum(np.cross(points[:, :, None, :], F_g))


def root_loads(F_g, points):
    """Right-half-wing root loads from its signed panel forces (SPEC section 3).

    Returns F_root (force along +z_g, up), M_bend (moment about the x axis through the
    root quarter chord, positive for upward load on the right wing) and M_twist (moment
    about the y axis, positive nose-up) [N, N m], each [B, k].
    """
    x, y, z = (points[:, :, None, c] for c in range(3))
    Fx, Fy, Fz = F_g[..., 0], F_g[..., 1], F_g[..., 2]
    return panel_sum(Fz), panel_sum(y * Fz - z * Fy), panel_sum(z * Fx - x * Fz)


def body_coefficients(F_g, M_g, q, s_ref, c_ref, b_ref):
    """Body-axis coefficients ``CX, CY, CZ, Cl, Cm, Cn`` of F_g, M_g [B, k, 3].

    Forces over ``q S``; rolling and yawing moments over ``q S B``, pitching over
    ``q S c_ref`` (paper Eq. A2). Returns a dict of [B, k] arrays.
    """
    F_b, M_b = F_g @ G2B.T, M_g @ G2B.T
    qs = (q * s_ref)[:, None]
    return {
        "CX": F_b[..., 0] / qs, "CY": F_b[..., 1] / qs, "CZ": F_b[..., 2] / qs,
        "Cl": M_b[..., 0] / (qs * b_ref[:, None]),
        "Cm": M_b[..., 1] / (qs * c_ref[:, None]),
        "Cn": M_b[..., 2] / (qs * b_ref[:, None]),
    }


def wind_lift_drag(F_g, alpha):
    """Lift and drag [B, k] of F_g[B, k, 3] at beta = 0: ``e_D = (cos a, 0, sin a)``, ``e_L = (-sin a, 0, cos a)``."""
    ca, sa = np.cos(alpha)[:, None], np.sin(alpha)[:, None]
    return -sa * F_g[..., 0] + ca * F_g[..., 2], ca * F_g[..., 0] + sa * F_g[..., 2]
