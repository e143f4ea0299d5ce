"""Biot-Savart kernels of straight vortex filaments (unit circulation), reference form.

These broadcasting numpy functions are the readable statement of the physics; the
production assembly (:mod:`wingopt.solver.influence`) evaluates the same formulas in a
compiled loop, and a test checks that both agree to round-off.

A horseshoe ``(a, b)`` is the semi-infinite leg from +infinity (+x, body-fixed) to ``a``,
the bound leg ``a -> b`` and the leg from ``b`` to +infinity. Positive circulation on a
right-wing panel with ``b`` outboard of ``a`` gives lift.

Every kernel takes ``core2`` (broadcastable to ``p[..., 0]``), the squared radius of a vortex core: the singular
``1/d^2`` factor (``d`` = distance from the filament line) becomes ``1/(d^2 + core2)``.
A point on a filament's own line therefore gets exactly zero from it.
"""

from __future__ import annotations

import numpy as np

FOUR_PI = 4.0 * np.pi
#: Floor of the squared core radius (1 nm): only turns 0/0 into 0 on a filament's own line.
CORE2_FLOOR = 1e-18


def segment_velocity(p, a, b, core2=0.0):
    """Velocity at ``p[..., 3]`` induced by the unit-strength segment ``a -> b`` [1/m].

    ``v = (r1 x r2) (r0 . (r1/|r1| - r2/|r2|)) / (4 pi (|r1 x r2|^2 + core2 |r0|^2))``
    with ``r0 = b - a``, ``r1 = p - a``, ``r2 = p - b``.
    """
    r0, r1, r2 = b - a, p - a, p - b
    c = np.cross(r1, r2)
    n1 = np.linalg.norm(r1, axis=-1, keepdims=True)
    n2 = np.linalg.norm(r2, axis=-1, keepdims=True)
    k = np.sum(r0 * (r1 / n1 - r2 / n2), axis=-1, keepdims=True)
    c2 = np.maximum(np.asarray(core2, dtype=float), CORE2_FLOOR)[..., None]
    den = np.sum(c * c, axis=-1, keepdims=True) + c2 * np.sum(r0 * r0, axis=-1, keepdims=True)
    return c * k / (FOUR_PI * den)


def leg_velocity(p, a, core2=0.0):
    """Velocity at ``p`` induced by the unit semi-infinite leg from ``a`` to +infinity along +x.

    ``v = (x_hat x r)(1 + r_x/|r|) / (4 pi (r_y^2 + r_z^2 + core2))`` with ``r = p - a``.
    """
    r = p - a
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    f = (1.0 + rx / np.linalg.norm(r, axis=-1)) / (FOUR_PI * (ry * ry + rz * rz + np.maximum(core2, CORE2_FLOOR)))
    return np.stack([np.zeros_like(f), -rz * f, ry * f], axis=-1)


def horseshoe_velocity(p, a, b, core2=0.0):
    """Velocity at ``p`` of the unit horseshoe ``(+inf -> a -> b -> +inf)`` [1/m]."""
    return segment_velocity(p, a, b, core2) + leg_velocity(p, b, core2) - leg_velocity(p, a, core2)
