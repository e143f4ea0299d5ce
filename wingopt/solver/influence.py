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
parallel blocks; within a target, sources run in runs along their chordwise rows (whose
bound legs join consecutive nodes), and the nodes of the legs in runs by surface.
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
def _legs(b, px, py, pz, ts, nodes, node_groups, core2, ly, lz, my, mz):
    """Legs of every node at ``p`` (a point of a panel on surface ``ts``): from the node
    (``l``) and from its mirror image (``m``), y and z components [K] (x is zero)."""
    for g in range(node_groups.shape[0]):  # nodes in contiguous runs by surface
        c2 = max(core2[b, ts, node_groups[g, 2]], CORE2_FLOOR)
        for k in range(node_groups[g, 0], node_groups[g, 1]):
            nx_, ny_, nz_ = nodes[b, 0, k], nodes[b, 1, k], nodes[b, 2, k]
            ly[k], lz[k] = _leg(px, py, pz, nx_, ny_, nz_, c2)
            my[k], mz[k] = _leg(px, py, pz, nx_, -ny_, nz_, c2)


# The normal-wash loop is fused: a source's two segments, its legs' difference and its
# projection on the normal in one pass, over runs of sources whose bound legs join
# consecutive nodes (a = j + d, b = a + 1), so that every load is contiguous and nothing
# is stored between the steps. It evaluates exactly the operations of the unfused form
# (horseshoe = segment + leg(b) - leg(a); image: segment(M b -> M a) + leg(M a) - leg(M b);
# zero for the fin), in the same order, so its bits are those of the kernels the
# reference study ran (tests/test_kernels.py pins them).
@njit(cache=True, inline="always")
def _normal_row(b, px, py, pz, ts, nx, ny, nz, runs, n_mirrored, core2, A, E, ly, lz, my, mz, out_s, out_d):
    """Normal wash at ``p`` (normal ``n``) of every source, with image: ``out_s`` = right +
    left, ``out_d`` = right - left [S]."""
    for r in range(runs.shape[0]):
        j0, j1, d = runs[r, 0], runs[r, 1], runs[r, 2] - runs[r, 0]
        c2 = max(core2[b, ts, runs[r, 3]], CORE2_FLOOR)
        if j1 <= n_mirrored:
            for j in range(j0, j1):
                a = j + d
                ax, ay, az, ex, ey, ez = A[b, 0, j], A[b, 1, j], A[b, 2, j], E[b, 0, j], E[b, 1, j], E[b, 2, j]
                sx, sy, sz = _segment(px, py, pz, ax, ay, az, ex, ey, ez, c2)
                tx, ty, tz = _segment(px, py, pz, ex, -ey, ez, ax, -ay, az, c2)
                vr = sx * nx + (sy + (ly[a + 1] - ly[a])) * ny + (sz + (lz[a + 1] - lz[a])) * nz
                vl = tx * nx + (ty + (my[a] - my[a + 1])) * ny + (tz + (mz[a] - mz[a + 1])) * nz
                out_s[j], out_d[j] = vr + vl, vr - vl
        else:
            z = 0.0  # the fin's absent image, projected as the unfused form did (same signed zeros)
            for j in range(j0, j1):
                a = j + d
                sx, sy, sz = _segment(px, py, pz, A[b, 0, j], A[b, 1, j], A[b, 2, j],
                                      E[b, 0, j], E[b, 1, j], E[b, 2, j], c2)
                vr = sx * nx + (sy + (ly[a + 1] - ly[a])) * ny + (sz + (lz[a + 1] - lz[a])) * nz
                vl = z * nx + z * ny + z * nz
                out_s[j], out_d[j] = vr + vl, vr - vl


@njit(parallel=True, cache=True)
def _assemble_normal(targets, normals, tsurf, nodes, node_groups, runs, n_mirrored, core2, A, E, out_s, out_d):
    """Normal-wash matrices at ``targets[B, P, 3]`` (normals ``normals``), in parallel over
    blocks of targets. A[B, 3, S], E[B, 3, S] : bound-leg start and end points,
    component-major; nodes[B, 3, K]. runs[R, 4] : (first, end, first node, surface) of
    the runs of sources; node_groups[H, 3] : (first, end, surface) of the nodes by
    surface. out_s, out_d : [B, P, S]."""
    B, P = targets.shape[0], targets.shape[1]
    K = nodes.shape[2]
    size = (P + _BLOCKS - 1) // _BLOCKS
    for t in prange(B * _BLOCKS):
        b, blk = t // _BLOCKS, t % _BLOCKS
        ly, lz, my, mz = np.empty(K), np.empty(K), np.empty(K), np.empty(K)
        for i in range(min(P, blk * size), min(P, (blk + 1) * size)):
            px, py, pz = targets[b, i, 0], targets[b, i, 1], targets[b, i, 2]
            _legs(b, px, py, pz, tsurf[i], nodes, node_groups, core2, ly, lz, my, mz)
            _normal_row(b, px, py, pz, tsurf[i], normals[b, i, 0], normals[b, i, 1], normals[b, i, 2], runs,
                        n_mirrored, core2, A, E, ly, lz, my, mz, out_s[b, i], out_d[b, i])


@njit(cache=True, inline="always")
def _velocity_row(b, i, px, py, pz, ts, runs, n_mirrored, core2, A, E, ly, lz, my, mz,
                  ry_, rz_, qy_, qz_, vx, vy, vz, wx, wy, wz):
    """Velocity at ``p``, the bound midpoint of panel ``i``, per unit circulation of every
    source: ``v`` of the right horseshoe and ``w`` of its image (zero for the fin), each [S]
    by component. The bound leg of ``i`` contributes nothing at its own midpoint. Not
    fused like :func:`_normal_row`: with six outputs per source numba's fused loop did not
    vectorise and was 13-20% slower (measured); the other arrays are per-thread scratch of
    length S."""
    S = runs[-1, 1]
    for r in range(runs.shape[0]):
        j0, j1, d = runs[r, 0], runs[r, 1], runs[r, 2] - runs[r, 0]
        for j in range(j0, j1):
            a = j + d
            ry_[j], rz_[j] = ly[a + 1] - ly[a], lz[a + 1] - lz[a]
            qy_[j], qz_[j] = my[a] - my[a + 1], mz[a] - mz[a + 1]
    for j in range(S):
        wx[j], wy[j], wz[j] = 0.0, 0.0, 0.0
    for r in range(runs.shape[0]):
        j0, j1 = runs[r, 0], runs[r, 1]
        c2 = max(core2[b, ts, runs[r, 3]], CORE2_FLOOR)
        for j in range(j0, j1):
            sx, sy, sz = _segment(px, py, pz, A[b, 0, j], A[b, 1, j], A[b, 2, j],
                                  E[b, 0, j], E[b, 1, j], E[b, 2, j], c2)
            vx[j], vy[j], vz[j] = sx, sy + ry_[j], sz + rz_[j]
        if j1 <= n_mirrored:
            for j in range(j0, j1):
                sx, sy, sz = _segment(px, py, pz, E[b, 0, j], -E[b, 1, j], E[b, 2, j],
                                      A[b, 0, j], -A[b, 1, j], A[b, 2, j], c2)
                wx[j], wy[j], wz[j] = sx, sy + qy_[j], sz + qz_[j]
    vx[i], vy[i], vz[i] = 0.0, ry_[i], rz_[i]


# _induced repeats the per-block scaffolding of _assemble_normal on purpose (the tests'
# velocity-matrix assembly, tests/reference_influence.py, repeats it too): numba's parfor
# pass refuses the scratch arrays as a tuple argument of a shared helper, and a mode switch
# in one kernel made the induced velocities 1.5x slower (both measured).
@njit(parallel=True, cache=True)
def _induced(targets, tsurf, nodes, node_groups, runs, n_mirrored, core2, A, E, g_s, g_d, v_s, v_d):
    """Velocity at the bound midpoints ``targets[B, P, 3]`` of the circulations
    ``g_s[B, S, ks]`` (symmetric solutions) and ``g_d[B, S, kd]`` (antisymmetric): each
    target's rows of the velocity matrices are evaluated and applied at once, never stored.
    v_s[B, P, 3, ks], v_d[B, P, 3, kd] (outputs)."""
    B, P = targets.shape[0], targets.shape[1]
    K, S = nodes.shape[2], runs[-1, 1]
    size = (P + _BLOCKS - 1) // _BLOCKS
    for t in prange(B * _BLOCKS):
        b, blk = t // _BLOCKS, t % _BLOCKS
        ly, lz, my, mz = np.empty(K), np.empty(K), np.empty(K), np.empty(K)
        ry_, rz_, qy_, qz_ = np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        vx, vy, vz, wx, wy, wz = np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        i0, i1 = min(P, blk * size), min(P, (blk + 1) * size)
        ks_, kd_ = np.empty((3 * (i1 - i0), S)), np.empty((3 * (i1 - i0), S))  # the block's matrix rows
        for i in range(i0, i1):
            px, py, pz = targets[b, i, 0], targets[b, i, 1], targets[b, i, 2]
            _legs(b, px, py, pz, tsurf[i], nodes, node_groups, core2, ly, lz, my, mz)
            _velocity_row(b, i, px, py, pz, tsurf[i], runs, n_mirrored, core2, A, E, ly, lz, my, mz,
                          ry_, rz_, qy_, qz_, vx, vy, vz, wx, wy, wz)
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


def _source_runs(lattice) -> np.ndarray:
    """(first, end, first node, surface) of the runs of sources whose bound legs join
    consecutive nodes: within a run, source ``j`` goes from node ``ia[j0] + j - j0`` to the
    next one. Every chordwise row of a surface is one run."""
    ia, ib, surf = lattice.ia, lattice.ib, lattice.surface
    if np.any(ib != ia + 1):
        raise ValueError("every bound leg must join consecutive nodes (ib = ia + 1)")
    start = np.ones(ia.size, dtype=bool)
    start[1:] = (ia[1:] != ia[:-1] + 1) | (surf[1:] != surf[:-1])
    first = np.flatnonzero(start)
    end = np.append(first[1:], ia.size)
    return np.stack([first, end, ia[first], surf[first]], axis=1).astype(np.int64)


def _common_args(lattice):
    surf = lattice.surface.astype(np.int64)
    A = np.ascontiguousarray(lattice.nodes[:, lattice.ia].transpose(0, 2, 1))
    E = np.ascontiguousarray(lattice.nodes[:, lattice.ib].transpose(0, 2, 1))
    node_groups = _source_groups(_node_surface(lattice))
    if np.unique(node_groups[:, 2]).size != node_groups.shape[0]:
        raise ValueError("the nodes of each surface must be contiguous")
    return (surf, np.ascontiguousarray(lattice.nodes.transpose(0, 2, 1)), node_groups, _source_runs(lattice),
            lattice.n_mirrored, np.ascontiguousarray(lattice.core2), A, E)


def normal_wash_matrices(lattice, args=None):
    """An_s[B, P, P], An_d[B, P, P]: normal velocity at control point i per unit
    circulation of horseshoe j (with image: symmetric / antisymmetric) [1/m].
    ``args``: the lattice's :func:`_common_args`, where the caller has them already."""
    B, P = lattice.cp.shape[:2]
    An_s, An_d = np.empty((B, P, P)), np.empty((B, P, P))
    _assemble_normal(np.ascontiguousarray(lattice.cp), np.ascontiguousarray(lattice.normal),
                     *(args if args is not None else _common_args(lattice)), An_s, An_d)
    return An_s, An_d


def induced_velocity(lattice, g_s, g_d):
    """Velocity at every bound midpoint of symmetric and antisymmetric solutions.

    g_s[B, P, ks], g_d[B, P, kd]: circulations of the stored (right and fin) panels, zero
    where a solution has no unknown (the fin in a symmetric one). Returns
    v_s[B, P, ks, 3], v_d[B, P, kd, 3] [1/m times circulation]: ``W @ g`` with the
    velocity matrices ``W`` (velocity at bound midpoint i per unit circulation of
    horseshoe j and its image), without forming them; tests/reference_influence.py
    assembles them for the tests.
    """
    B, P = lattice.mid.shape[:2]
    g_s, g_d = np.ascontiguousarray(g_s, dtype=float), np.ascontiguousarray(g_d, dtype=float)
    v_s, v_d = np.empty((B, P, 3, g_s.shape[2])), np.empty((B, P, 3, g_d.shape[2]))
    _induced(np.ascontiguousarray(lattice.mid), *_common_args(lattice), g_s, g_d, v_s, v_d)
    return v_s.transpose(0, 1, 3, 2), v_d.transpose(0, 1, 3, 2)

