"""Slender-body (Munk) moments of the fixed fuselage, modelled as a prolate spheroid.

A closed body of revolution in potential flow carries no net force, only the Munk
couple ``M = q (k2 - k1) Vol 2 u w / V^2``: nose-up in pitch for alpha > 0 and
nose-away-from-the-wind in yaw, i.e. destabilising in both planes. ``k1, k2`` are
Lamb's apparent-mass factors of the spheroid (axial, transverse).
"""

from __future__ import annotations

import math

import numpy as np


def lamb_factors(length: float, diameter: float) -> tuple[float, float]:
    """Lamb's apparent-mass factors ``(k1, k2)`` of a prolate spheroid."""
    e = math.sqrt(1.0 - (diameter / length) ** 2)
    log = math.log((1 + e) / (1 - e))
    a0 = 2 * (1 - e**2) / e**3 * (0.5 * log - e)
    b0 = 1 / e**2 - (1 - e**2) / (2 * e**3) * log
    return a0 / (2 - a0), b0 / (2 - b0)


def munk_constant(length: float, diameter: float) -> float:
    """``(k2 - k1) Vol`` [m^3] of the spheroid; ``Vol = pi/6 l d^2``."""
    k1, k2 = lamb_factors(length, diameter)
    return (k2 - k1) * math.pi / 6.0 * length * diameter**2


def munk_derivatives(alpha, length: float, diameter: float):
    """Dimensional Munk derivatives per unit dynamic pressure [m^3/rad].

    Returns ``(dM/dalpha, dN/dbeta) / q`` at ``beta = 0``: ``2 K cos(2 alpha)`` (pitch,
    nose-up positive) and ``-2 K cos(alpha)`` (yaw, nose-right positive).
    """
    K = munk_constant(length, diameter)
    return 2 * K * np.cos(2 * alpha), -2 * K * np.cos(alpha)


def munk_moment(alpha, beta, q, length: float, diameter: float):
    """Munk couple in body axes [B, 3] at (alpha, beta) and dynamic pressure q [N m].

    With ``(u, v, w) = (cos a cos b, sin b, sin a cos b)`` the body-axis velocity
    direction: pitch ``M = 2 q K u w`` (nose-up for w > 0), yaw ``N = -2 q K u v``.
    """
    K = munk_constant(length, diameter)
    u, v, w = np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)
    return np.stack([np.zeros_like(u), 2 * q * K * u * w, -2 * q * K * u * v], -1)
