"""Onset flow: freestream plus rigid-body rotation, and its derivatives.

The air velocity relative to a point ``x`` of the aircraft (geometry frame, origin at
the rotation centre = wing root quarter chord) is ``U(x) = V_inf - omega_g x x`` with

    V_inf = V (cos a cos b, -sin b, sin a cos b)        (air moves aft, up for a > 0)
    omega_g = (-p, q, -r),  p = p_hat 2V/B,  q = q_hat 2V/c_ref,  r = r_hat 2V/B

(body rates, body axes x forward / z down, rewritten in the geometry frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Perturbation variables of the stability derivatives, in solve order.
SYM_VARS = ("alpha", "q")
ANTI_VARS = ("beta", "p", "r")


@dataclass(frozen=True)
class FlightState:
    """Per-case flight state [B] arrays; angles [rad], rates nondimensional."""

    alpha: np.ndarray
    V: np.ndarray
    beta: np.ndarray | float = 0.0
    p_hat: np.ndarray | float = 0.0
    q_hat: np.ndarray | float = 0.0
    r_hat: np.ndarray | float = 0.0


def _rotation_velocity(points, omega_g):
    """``-omega x x`` for points[B, P, 3] and omega_g[B, 3]."""
    return -np.cross(omega_g[:, None, :], points)


def _omega_per_rate(wing):
    """Body rates per unit nondimensional rate, geometry-frame vectors [B, 3] each."""
    V, span, c_ref = wing.V, wing.b_ref, wing.c_ref
    z = np.zeros_like(V)
    return {
        "p": np.stack([-2 * V / span, z, z], -1),
        "q": np.stack([z, 2 * V / c_ref, z], -1),
        "r": np.stack([z, z, -2 * V / span], -1),
    }


def onset_velocity(points, wing, state: FlightState):
    """Onset velocity U[B, P, 3] at points[B, P, 3] [m/s]."""
    a = np.broadcast_to(state.alpha, wing.V.shape)
    b = np.broadcast_to(state.beta, wing.V.shape)
    V = wing.V
    v_inf = np.stack([V * np.cos(a) * np.cos(b), -V * np.sin(b), V * np.sin(a) * np.cos(b)], -1)
    om = _omega_per_rate(wing)
    omega = sum(om[k] * np.broadcast_to(getattr(state, k + "_hat"), V.shape)[:, None] for k in ("p", "q", "r"))
    return v_inf[:, None, :] + _rotation_velocity(points, omega)


def onset_derivative(points, wing, var: str):
    """dU/d(var)[B, P, 3] at beta = p = q = r = 0 and the case's own alpha.

    ``var`` is ``alpha`` or ``beta`` [per rad] or ``p``, ``q``, ``r`` [per unit
    nondimensional rate].
    """
    V, a = wing.V, wing.alpha
    z = np.zeros_like(V)
    if var == "alpha":
        d = np.stack([-V * np.sin(a), z, V * np.cos(a)], -1)
        return np.broadcast_to(d[:, None, :], points.shape).copy()
    if var == "beta":
        d = np.stack([z, -V, z], -1)
        return np.broadcast_to(d[:, None, :], points.shape).copy()
    return _rotation_velocity(points, _omega_per_rate(wing)[var])
