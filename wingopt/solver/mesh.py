"""Lattice construction: panel corners, horseshoe nodes, control points and normals.

Only the *right* half of each mirrored surface (wing, horizontal tail) is meshed; its
left image is implied by ``conventions.MIRROR`` and handled by the kernels. The fin lies
in the plane of symmetry and is meshed once. Panels are ordered surface by surface,
chordwise row by row (index ``i * n_span + k``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wingopt.solver.camber import naca4_camber_slope
from wingopt.solver.geometry import LatticeSettings, ReferenceAircraft, TailSurface, WingBatch

WING, HTAIL, VTAIL = 0, 1, 2


@dataclass(frozen=True)
class Lattice:
    """Horseshoe lattice of a batch of aircraft (geometry frame, origin at wing root c/4).

    Attributes
    ----------
    cp[B, P, 3] : control points (3/4 chord of each panel, spanwise middle) [m]
    normal[B, P, 3] : unit normals, tilted by the camber slope where cambered [-]
    mid[B, P, 3] : bound-leg midpoints, where Kutta-Joukowski forces act [m]
    bound[B, P, 3] : bound-leg vectors ``node_b - node_a`` [m]
    nodes[B, K, 3] : bound-leg end points; each emits a semi-infinite leg to +x [m]
    ia[P], ib[P] : node indices of each horseshoe's bound leg (a -> b)
    surface[P] : WING, HTAIL or VTAIL
    n_mirrored : panels [0, n_mirrored) have a mirror image; the rest (the fin) do not
    core2[B, 3, 3] : squared vortex-core radius by (target surface, source surface) [m^2]
    """

    cp: np.ndarray
    normal: np.ndarray
    mid: np.ndarray
    bound: np.ndarray
    nodes: np.ndarray
    ia: np.ndarray
    ib: np.ndarray
    surface: np.ndarray
    n_mirrored: int
    core2: np.ndarray

    @property
    def n_panels(self) -> int:
        return self.cp.shape[1]

    def panels(self, surface: int) -> np.ndarray:
        """Indices of the panels of one surface."""
        return np.flatnonzero(self.surface == surface)


def trapezoid_corners(root_qc, span, c_root, c_tip, sweep, dihedral, washout, n_chord, n_span):
    """Corner grid of a linearly tapered, swept, twisted surface.

    Stations are evenly spaced along the dihedral line ``s = eta * span``; the
    quarter-chord point of station eta is ``root_qc + (s tan sweep, s cos G, s sin G)``;
    each section has chord ``c(eta)`` and is rotated nose-down by ``washout * eta``
    about its own quarter chord (twist exactly linear in span).

    Parameters
    ----------
    root_qc[B, 3] : root quarter-chord point [m]
    span, c_root, c_tip, sweep, dihedral, washout : [B] arrays ([m], [rad])

    Returns
    -------
    corners[B, n_chord+1, n_span+1, 3] : ndarray [m]
    """
    eta = np.linspace(0.0, 1.0, n_span + 1)[None, :]  # [1, S]
    xi = np.linspace(0.0, 1.0, n_chord + 1)[None, :, None]  # [1, C, 1]
    s = span[:, None] * eta
    chord = c_root[:, None] + (c_tip - c_root)[:, None] * eta
    inc = -washout[:, None] * eta  # section incidence, positive nose-up
    cg, sg = np.cos(dihedral)[:, None], np.sin(dihedral)[:, None]
    qc = np.stack([s * np.tan(sweep)[:, None], s * cg, s * sg], axis=-1) + root_qc[:, None, :]  # [B, S, 3]
    # chord direction after incidence: cos(inc) x - sin(inc) n0, with n0 = (0, -sin G, cos G)
    cdir = np.stack([np.cos(inc), np.sin(inc) * sg, -np.sin(inc) * cg], axis=-1)  # [B, S, 3]
    d = (xi - 0.25) * chord[:, None, :]  # [B, C, S]
    return qc[:, None, :, :] + d[..., None] * cdir[:, None, :, :]


def panel_points(corners, camber_slope=None):
    """Bound legs, control points and normals of a corner grid.

    Parameters
    ----------
    corners[B, C+1, S+1, 3] : corner grid [m]
    camber_slope[C] : mean-line slope at the control-point chord fractions, or None

    Returns
    -------
    nodes[B, C, S+1, 3], cp[B, C*S, 3], normal[B, C*S, 3], mid[B, C*S, 3], bound[B, C*S, 3]
    """
    front, back = corners[:, :-1], corners[:, 1:]
    nodes = front + 0.25 * (back - front)
    c34 = front + 0.75 * (back - front)
    cp = 0.5 * (c34[:, :, :-1] + c34[:, :, 1:])
    na, nb = nodes[:, :, :-1], nodes[:, :, 1:]
    mid, bound = 0.5 * (na + nb), nb - na
    d1 = corners[:, 1:, 1:] - corners[:, :-1, :-1]
    d2 = corners[:, :-1, 1:] - corners[:, 1:, :-1]
    n_flat = np.cross(d1, d2)
    n_flat /= np.linalg.norm(n_flat, axis=-1, keepdims=True)
    if camber_slope is not None:
        t = (back[:, :, :-1] + back[:, :, 1:]) - (front[:, :, :-1] + front[:, :, 1:])
        t -= np.sum(t * n_flat, axis=-1, keepdims=True) * n_flat
        t /= np.linalg.norm(t, axis=-1, keepdims=True)
        delta = np.arctan(camber_slope)[None, :, None, None]
        n_flat = np.cos(delta) * n_flat - np.sin(delta) * t
    B = corners.shape[0]
    flat = lambda a: a.reshape(B, -1, 3)  # noqa: E731
    return nodes, flat(cp), flat(n_flat), flat(mid), flat(bound)


def _tail_corners(tail: TailSurface, wing: WingBatch, aircraft: ReferenceAircraft):
    n = len(wing)
    x_root_qc = tail.x_le + 0.25 * tail.root_chord - (aircraft.wing_x_le + 0.25 * wing.c_r)
    root = np.stack([x_root_qc, np.zeros(n), np.full(n, tail.z - aircraft.wing_z)], axis=-1)  # z measured up
    f = lambda v: np.full(n, float(v))  # noqa: E731
    return trapezoid_corners(root, f(tail.span), f(tail.root_chord), f(tail.tip_chord),
                             f(np.deg2rad(tail.sweep_qc_deg)), f(np.deg2rad(tail.dihedral_deg)), f(0.0),
                             tail.n_chord, tail.n_span)


def build_lattice(wing: WingBatch, settings: LatticeSettings = LatticeSettings(),
                  aircraft: ReferenceAircraft | None = None) -> Lattice:
    """Lattice of the wing alone (``aircraft=None``) or of the reference aircraft."""
    n = len(wing)
    nc, ns = settings.n_chord, settings.n_span
    corners = trapezoid_corners(np.zeros((n, 3)), wing.b, wing.c_r, wing.c_r * wing.taper,
                                wing.sweep, wing.dihedral, wing.twist, nc, ns)
    slope = naca4_camber_slope((np.arange(nc) + 0.75) / nc) if wing.camber else None
    parts = [(WING, corners, slope)]
    if aircraft is not None:
        parts.append((HTAIL, _tail_corners(aircraft.htail, wing, aircraft), None))
        parts.append((VTAIL, _tail_corners(aircraft.vtail, wing, aircraft), None))
    cps, normals, mids, bounds, nodes, ia, ib, surf = [], [], [], [], [], [], [], []
    offset = 0
    for sid, cor, slp in parts:
        nod, cp, nrm, mid, bnd = panel_points(cor, slp)
        C, S1 = nod.shape[1], nod.shape[2]
        idx = offset + np.arange(C * S1).reshape(C, S1)
        ia.append(idx[:, :-1].ravel())
        ib.append(idx[:, 1:].ravel())
        nodes.append(nod.reshape(n, -1, 3))
        cps.append(cp), normals.append(nrm), mids.append(mid), bounds.append(bnd)
        surf.append(np.full(cp.shape[1], sid))
        offset += C * S1
    core2 = np.zeros((n, 3, 3))
    # wing wake legs pass through the tail plane; see LatticeSettings.wake_core_fraction
    dy = wing.b * np.cos(wing.dihedral) / ns
    core2[:, HTAIL, WING] = core2[:, VTAIL, WING] = (settings.wake_core_fraction * dy) ** 2
    surface = np.concatenate(surf)
    return Lattice(cp=np.concatenate(cps, 1), normal=np.concatenate(normals, 1), mid=np.concatenate(mids, 1),
                   bound=np.concatenate(bounds, 1), nodes=np.concatenate(nodes, 1),
                   ia=np.concatenate(ia).astype(np.int64), ib=np.concatenate(ib).astype(np.int64),
                   surface=surface, n_mirrored=int(np.sum(surface != VTAIL)), core2=core2)
