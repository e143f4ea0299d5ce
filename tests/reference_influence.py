"""Reference implementation for the tests: the assembled velocity matrices of the half systems.

The solver never forms the velocity matrices: :func:`wingopt.solver.influence.induced_velocity`
evaluates each target's rows and applies them to the circulations at once. The tests hold
it (and the torch backend) to the assembled matrices ``W @ gamma`` built here, with the
solver's own compiled row kernel (``_legs``, ``_velocity_row``), and pin the matrices'
bits (tests/test_kernels.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from wingopt.solver.influence import _BLOCKS, _common_args, _legs, _velocity_row, normal_wash_matrices


@njit(parallel=True, cache=True)
def _assemble_velocity(targets, tsurf, nodes, node_groups, runs, n_mirrored, core2, A, E, out_s, out_d):
    """Velocity matrices at the bound midpoints ``targets[B, P, 3]``: out_s, out_d
    [B, P, 3, S], component-major (arguments as ``influence._assemble_normal``)."""
    B, P = targets.shape[0], targets.shape[1]
    K, S = nodes.shape[2], runs[-1, 1]
    size = (P + _BLOCKS - 1) // _BLOCKS
    for t in prange(B * _BLOCKS):
        b, blk = t // _BLOCKS, t % _BLOCKS
        ly, lz, my, mz = np.empty(K), np.empty(K), np.empty(K), np.empty(K)
        ry_, rz_, qy_, qz_ = np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        vx, vy, vz, wx, wy, wz = np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S)
        for i in range(min(P, blk * size), min(P, (blk + 1) * size)):
            px, py, pz = targets[b, i, 0], targets[b, i, 1], targets[b, i, 2]
            _legs(b, px, py, pz, tsurf[i], nodes, node_groups, core2, ly, lz, my, mz)
            _velocity_row(b, i, px, py, pz, tsurf[i], runs, n_mirrored, core2, A, E, ly, lz, my, mz,
                          ry_, rz_, qy_, qz_, vx, vy, vz, wx, wy, wz)
            for j in range(S):
                out_s[b, i, 0, j], out_s[b, i, 1, j], out_s[b, i, 2, j] = vx[j] + wx[j], vy[j] + wy[j], vz[j] + wz[j]
                out_d[b, i, 0, j], out_d[b, i, 1, j], out_d[b, i, 2, j] = vx[j] - wx[j], vy[j] - wy[j], vz[j] - wz[j]


def influence_matrices(lattice):
    """Normal-wash at control points and velocity at bound midpoints, sym and anti.

    Returns
    -------
    An_s[B, P, P], An_d[B, P, P] : normal velocity at control point i per unit
        circulation of horseshoe j (with image: symmetric / antisymmetric) [1/m]
    W_s[B, P, 3, P], W_d[B, P, 3, P] : velocity at bound midpoint i, same meaning [1/m]
        (component-major, so that ``W[:, :, c, :] @ gamma`` is a plain matrix product).
        A bound leg contributes nothing at its own midpoint.
    """
    B, P = lattice.cp.shape[:2]
    args = _common_args(lattice)
    An_s, An_d = normal_wash_matrices(lattice, args)
    W_s, W_d = np.empty((B, P, 3, P)), np.empty((B, P, 3, P))
    _assemble_velocity(np.ascontiguousarray(lattice.mid), *args, W_s, W_d)
    return An_s, An_d, W_s, W_d
