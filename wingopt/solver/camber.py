"""NACA four-digit mean line (the wing section is NACA 2412 over the whole span)."""

from __future__ import annotations

import numpy as np


def naca4_camber(x_c, m: float = 0.02, p: float = 0.4):
    """Mean-line ordinate ``z_c/c`` at chord fraction ``x_c`` (NACA 2412: m=0.02, p=0.4)."""
    x = np.asarray(x_c, dtype=float)
    fore = m / p**2 * (2 * p * x - x**2)
    aft = m / (1 - p) ** 2 * ((1 - 2 * p) + 2 * p * x - x**2)
    return np.where(x < p, fore, aft)


def naca4_camber_slope(x_c, m: float = 0.02, p: float = 0.4):
    """Mean-line slope ``dz_c/dx`` at chord fraction ``x_c`` (positive: rising aft)."""
    x = np.asarray(x_c, dtype=float)
    return np.where(x < p, 2 * m / p**2 * (p - x), 2 * m / (1 - p) ** 2 * (p - x))


def thin_airfoil_zero_lift_angle(m: float = 0.02, p: float = 0.4, n: int = 20001) -> float:
    """Thin-airfoil zero-lift angle [rad]: ``-1/pi * int_0^pi dz/dx (cos t - 1) dt``."""
    t = np.linspace(0.0, np.pi, n)
    x = 0.5 * (1 - np.cos(t))
    f = naca4_camber_slope(x, m, p) * (np.cos(t) - 1)
    return float(-np.trapezoid(f, t) / np.pi)
