"""Compiled Biot-Savart kernels of the half systems (numba): the normal-wash matrices,
and the induced velocities of given circulations without forming their matrices.

For the mirrored surfaces only the right half is stored; for source horseshoe ``j`` the
kernel evaluates both the right horseshoe and its mirror image (nodes ``(x, -y, z)``,
traversed ``M b -> M a`` so that positive circulation still lifts) and returns

* ``sum  = v_right + v_left`` — the influence of ``j`` in a symmetric solution
  (left circulation = right circulation), and
* ``diff = v_right - v_left`` — its influence in an antisymmetric solution.

Fin horseshoes have no image; both outputs hold their plain influence. Legs are computed
once per node and shared by the two horseshoes that meet there. The formulas are
those of :mod:`wingopt.solver.kernels` (same operation order), without ``fastmath``
so that the result does not depend on the SIMD width of the machine. Targets run in
parallel blocks; within a target, sources run in contiguous runs by surface, and so do
the nodes of the legs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from wingopt.solver.kernels import CORE2_FLOOR, FOUR_PI


@njit(cache=True, inline="always")
def _segment(px, py, pz, ax, ay, az, bx, by, bz, c2):
    r1x, r1y, r1z = px - ax, py - ay, pz - az
    r2x, r2y, r2z = px - bx, py - by, pz - bz
    r0x, r0y, r0z = bx - ax, by - ay, bz - az
    cx = r1y * r2z - r1z * r2y
    cy = r1z * r2x - r1x * r2z
    cz = r1x * r2y - r1y * r2x
    i1 = 1.0 / math.sqrt(r1x * r1x + r1y * r1y + r1z * r1z)
    i2 = 1.0 / math.sqrt(r2x * r2x + r2y * r2y + r2z * r2z)
    k = (r0x * r1x + r0y * r1y + r0z * r1z) * i1 - (r0x * r2x + r0y * r2y + r0z * r2z) * i2
    den = (cx * cx + cy * cy + cz * cz) + c2 * (r0x * r0x + r0y * r0y + r0z * r0z)
    f = k / (FOUR_PI * den)
    return cx * f, cy * f, cz * f


@njit(cache=True, inline="always")
def _leg(px, py, pz, ax, ay, az, c2):
    rx, ry, rz = px - ax, py - ay, pz - az
    f = (1.0 + rx / math.sqrt(rx * rx + ry * ry + rz * rz)) / (FOUR_PI * (ry * ry + rz * rz + c2))
    return -rz * f, ry * f


#: Parallel iterations per case: each allocates its scratch once for its block of targets.
_BLOCKS = 16


@njit(cache=True, inline="always")
def _row(b, i, px, py, pz, ts, skip_self, nodes, node_groups, ia, ib, groups, n_mirrored, core2, A, E,
         ly, lz, my, mz, ry_, rz_, qy_, qz_, vx, vy, vz, wx, wy, wz):
    """Velocity at ``p`` (a point of target panel ``i`` on surface ``ts``) per unit
    circulation of every source horseshoe ``j``: ``v`` of the right horseshoe and ``w`` of
    its mirror image (zero for the fin), each [S] by component. The other arrays are
    per-thread scratch of length K (nodes) or S (sources)."""
    S = ia.shape[0]
    for g in range(node_groups.shape[0]):  # nodes in contiguous runs by surface
        c2 = max(core2[b, ts, node_groups[g, 2]], CORE2_FLOOR)
        for k in range(node_groups[g, 0], node_groups[g, 1]):
            nx_, ny_, nz_ = nodes[b, 0, k], nodes[b, 1, k], nodes[b, 2, k]
            ly[k], lz[k] = _leg(px, py, pz, nx_, ny_, nz_, c2)
            my[k], mz[k] = _leg(px, py, pz, nx_, -ny_, nz_, c2)
    # horseshoe = segment + leg(end) - leg(start); image: segment(M e -> M a) + leg(M a) - leg(M e)
    for j in range(S):
        a, e = ia[j], ib[j]
        ry_[j], rz_[j] = ly[e] - ly[a], lz[e] - lz[a]
        qy_[j], qz_[j] = my[a] - my[e], mz[a] - mz[e]
    for j in range(S):
        wx[j], wy[j], wz[j] = 0.0, 0.0, 0.0
    for g in range(groups.shape[0]):
        j0, j1 = groups[g, 0], groups[g, 1]
        c2 = max(core2[b, ts, groups[g, 2]], CORE2_FLOOR)
        for j in range(j0, j1):
            sx, sy, sz = _segment(px, py, pz, A[b, 0, j], A[b, 1, j], A[b, 2, j],
                                  E[b, 0, j], E[b, 1, j], E[b, 2, j], c2)
            vx[j], vy[j], vz[j] = sx, sy + ry_[j], sz + rz_[j]
        if j1 <= n_mirrored:
            for j in range(j0, j1):
                sx, sy, sz = _segment(px, py, pz, E[b, 0, j], -E[b, 1, j], E[b, 2, j],
                                      A[b, 0, j], -A[b, 1, j], A[b, 2, j], c2)
                wx[j], wy[j], wz[j] = sx, sy + qy_[j], sz + qz_[j]
    if skip_self:  # a straight segment induces nothing at its own midpoint
        vx[i], vy[i], vz[i] = 0.0, ry_[i], rz_[i]


@njit(parallel=True, cache=True)
def _assemble(targets, normals, use_normals, skip_self, tsurf, nodes, node_groups, ia, ib, groups, n_mirrored,
              core2, A, E, out_s, out_d):
    """Influence matrices at ``targets[B, P, 3]``, in parallel over blocks of targets.

    A[B, 3, S], E[B, 3, S] : bound-leg start and end points, component-major; nodes[B, 3, K].
    groups[G, 3], node_groups[H, 3] : (first, end, surface) of the contiguous runs of
    sources and of nodes by surface.
    out_s, out_d : [B, P, 1, S] (normal wash) or [B, P, 3, S] (velocity), component-major.
    """
    B, P = targets.shape[0], targets.shape[1]
    K, S = nodes.shape[2], ia.shape[0]
    size = (P + _BLOCKS - 1) // _BLOCKS
    for t in prange(B * _BLOCKS):
        b, blk = t // _BLOCKS, t % _BLOCKS
        ly, lz, my, mz = np.empty(K), np.empty(K), np.empty(K), np.empty(K)
        ry_, rz_, qy_, qz_ = np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        vx, vy, vz, wx, wy, wz = np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        for i in range(min(P, blk * size), min(P, (blk + 1) * size)):
            _row(b, i, targets[b, i, 0], targets[b, i, 1], targets[b, i, 2], tsurf[i], skip_self, nodes, node_groups,
                 ia, ib, groups, n_mirrored, core2, A, E, ly, lz, my, mz, ry_, rz_, qy_, qz_, vx, vy, vz, wx, wy, wz)
            if use_normals:
                nx, ny, nz = normals[b, i, 0], normals[b, i, 1], normals[b, i, 2]
                for j in range(S):
                    vr = vx[j] * nx + vy[j] * ny + vz[j] * nz
                    vl = wx[j] * nx + wy[j] * ny + wz[j] * nz
                    out_s[b, i, 0, j] = vr + vl
                    out_d[b, i, 0, j] = vr - vl
            else:
                for j in range(S):
                    out_s[b, i, 0, j], out_s[b, i, 1, j], out_s[b, i, 2, j] = vx[j] + wx[j], vy[j] + wy[j], vz[j] + wz[j]
                    out_d[b, i, 0, j], out_d[b, i, 1, j], out_d[b, i, 2, j] = vx[j] - wx[j], vy[j] - wy[j], vz[j] - wz[j]


# _induced repeats _assemble's per-block scaffolding on purpose: one kernel with a mode
# switch made the induced velocities 1.5x slower, and numba's parfor pass refuses the
# scratch arrays as a tuple argument of a shared helper (both measured).
@njit(parallel=True, cache=True)
def _induced(targets, tsurf, nodes, node_groups, ia, ib, groups, n_mirrored, core2, A, E, g_s, g_d, v_s, v_d):
    """Velocity at the bound midpoints ``targets[B, P, 3]`` of the circulations
    ``g_s[B, S, ks]`` (symmetric solutions) and ``g_d[B, S, kd]`` (antisymmetric): each
    target's row of the velocity matrices is evaluated and applied at once, never stored.
    v_s[B, P, 3, ks], v_d[B, P, 3, kd] (outputs)."""
    B, P = targets.shape[0], targets.shape[1]
    K, S = nodes.shape[2], ia.shape[0]
    size = (P + _BLOCKS - 1) // _BLOCKS
    for t in prange(B * _BLOCKS):
        b, blk = t // _BLOCKS, t % _BLOCKS
        ly, lz, my, mz = np.empty(K), np.empty(K), np.empty(K), np.empty(K)
        ry_, rz_, qy_, qz_ = np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        vx, vy, vz, wx, wy, wz = np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        i0, i1 = min(P, blk * size), min(P, (blk + 1) * size)
        ks_, kd_ = np.empty((3 * (i1 - i0), S)), np.empty((3 * (i1 - i0), S))  # the block's matrix rows
        for i in range(i0, i1):
            _row(b, i, targets[b, i, 0], targets[b, i, 1], targets[b, i, 2], tsurf[i], True, nodes, node_groups,
                 ia, ib, groups, n_mirrored, core2, A, E, ly, lz, my, mz, ry_, rz_, qy_, qz_, vx, vy, vz, wx, wy, wz)
            r = 3 * (i - i0)
            for j in range(S):
                ks_[r, j], ks_[r + 1, j], ks_[r + 2, j] = vx[j] + wx[j], vy[j] + wy[j], vz[j] + wz[j]
                kd_[r, j], kd_[r + 1, j], kd_[r + 2, j] = vx[j] - wx[j], vy[j] - wy[j], vz[j] - wz[j]
        v_s[b, i0:i1] = np.dot(ks_, g_s[b]).reshape(i1 - i0, 3, g_s.shape[2])
        v_d[b, i0:i1] = np.dot(kd_, g_d[b]).reshape(i1 - i0, 3, g_d.shape[2])


def _node_surface(lattice) -> np.ndarray:
    nsurf = np.zeros(lattice.nodes.shape[1], dtype=np.int64)
    nsurf[lattice.ia] = lattice.surface
    nsurf[lattice.ib] = lattice.surface
    return nsurf


def _source_groups(surface: np.ndarray) -> np.ndarray:
    edges = np.flatnonzero(np.diff(surface)) + 1
    first = np.concatenate([[0], edges])
    end = np.concatenate([edges, [surface.size]])
    return np.stack([first, end, surface[first]], axis=1).astype(np.int64)


def _common_args(lattice):
    surf = lattice.surface.astype(np.int64)
    A = np.ascontiguousarray(lattice.nodes[:, lattice.ia].transpose(0, 2, 1))
    E = np.ascontiguousarray(lattice.nodes[:, lattice.ib].transpose(0, 2, 1))
    node_groups = _source_groups(_node_surface(lattice))
    if np.unique(node_groups[:, 2]).size != node_groups.shape[0]:
        raise ValueError("the nodes of each surface must be contiguous")
    return (surf, np.ascontiguousarray(lattice.nodes.transpose(0, 2, 1)), node_groups, lattice.ia, lattice.ib,
            _source_groups(surf), lattice.n_mirrored, np.ascontiguousarray(lattice.core2), A, E)


def normal_wash_matrices(lattice, args=None):
    """An_s[B, P, P], An_d[B, P, P]: normal velocity at control point i per unit
    circulation of horseshoe j (with image: symmetric / antisymmetric) [1/m].
    ``args``: the lattice's :func:`_common_args`, where the caller has them already."""
    B, P = lattice.cp.shape[:2]
    An_s, An_d = np.empty((B, P, 1, P)), np.empty((B, P, 1, P))
    _assemble(np.ascontiguousarray(lattice.cp), np.ascontiguousarray(lattice.normal), True, False,
              *(args if args is not None else _common_args(lattice)), An_s, An_d)
    return An_s[:, :, 0], An_d[:, :, 0]


def induced_velocity(lattice, g_s, g_d):
    """Velocity at every bound midpoint of symmetric and antisymmetric solutions.

    g_s[B, P, ks], g_d[B, P, kd]: circulations of the stored (right and fin) panels, zero
    where a solution has no unknown (the fin in a symmetric one). Returns
    v_s[B, P, ks, 3], v_d[B, P, kd, 3] [1/m times circulation]: ``W @ g`` with the
    matrices of :func:`influence_matrices`, without forming them.
    """
    B, P = lattice.mid.shape[:2]
    g_s, g_d = np.ascontiguousarray(g_s, dtype=float), np.ascontiguousarray(g_d, dtype=float)
    v_s, v_d = np.empty((B, P, 3, g_s.shape[2])), np.empty((B, P, 3, g_d.shape[2]))
    _induced(np.ascontiguousarray(lattice.mid), *_common_args(lattice), g_s, g_d, v_s, v_d)
    return v_s.transpose(0, 1, 3, 2), v_d.transpose(0, 1, 3, 2)


def influence_matrices(lattice):
    """Normal-wash at control points and velocity at bound midpoints, sym and anti.

    Returns
    -------
    An_s[B, P, P], An_d[B, P, P] : normal velocity at control point i per unit
        circulation of horseshoe j (with image: symmetric / antisymmetric) [1/m]
    W_s[B, P, 3, P], W_d[B, P, 3, P] : velocity at bound midpoint i, same meaning [1/m]
        (component-major, so that ``W[:, :, c, :] @ gamma`` is a plain matrix product).
        A bound leg contributes nothing at its own midpoint. The solver applies these
        without forming them (:func:`induced_velocity`); they are kept for the tests.
    """
    B, P = lattice.cp.shape[:2]
    args = _common_args(lattice)
    An_s, An_d = normal_wash_matrices(lattice, args)
    W_s, W_d = np.empty((B, P, 3, P)), np.empty((B, P, 3, P))
    _assemble(np.ascontiguousarray(lattice.mid), np.ascontiguousarray(lattice.normal), False, True, *args, W_s, W_d)
    return An_s, An_d, W_s, W_d
