"""Symmetric and antisymmetric half systems of one panel subset, and their solutions.

A solution of the whole aircraft is split into a symmetric part (left circulation =
right circulation, fin circulation zero) and an antisymmetric part (left = -right, fin
free). Each part is found from the right-half equations only:

    sym:   An_s[R, R] g_s = rhs_s[R]
    anti:  An_d[RV, RV] [g_a; g_v] = rhs_a[RV]

with R the mirrored panels and V the fin panels of the subset. The velocity field of
the symmetric part is mirror-symmetric, ``v(Mx) = M v(x)``; that of the antisymmetric
part is ``v(Mx) = -M v(x)``. Left-half quantities are therefore never assembled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wingopt.conventions import MIRROR


@dataclass(frozen=True)
class HalfSystem:
    """The half systems of the panels ``R`` (mirrored) and ``V`` (fin) of a lattice.

    ``R`` is the panel range ``[0, n_R)`` and ``V`` the range ``[n_R, n_R + n_V)``, so
    every block of the influence matrices is a view, never a copy.
    """

    lattice: object
    R: slice
    V: slice
    An_s: np.ndarray
    An_d: np.ndarray
    W_s: np.ndarray
    W_d: np.ndarray

    @classmethod
    def of(cls, lattice, matrices, n_R: int, n_V: int = 0):
        """Half systems of the first ``n_R`` (mirrored) panels and the next ``n_V`` (fin)."""
        if n_V and n_R != lattice.n_mirrored:
            raise ValueError("fin panels must follow all mirrored panels")
        An_s, An_d, W_s, W_d = matrices
        return cls(lattice, slice(0, n_R), slice(n_R, n_R + n_V), An_s, An_d, W_s, W_d)

    @property
    def RV(self) -> slice:
        return slice(0, self.V.stop)

    @property
    def n_R(self) -> int:
        return self.R.stop

    @property
    def n_V(self) -> int:
        return self.V.stop - self.V.start

    # --- panel geometry of the whole (R, L, V) set ---------------------------------
    def all_points(self):
        """Bound-leg midpoints and vectors of all panels, ordered (R, L, V): [B, N, 3]."""
        lat = self.lattice
        mR, lR = lat.mid[:, self.R], lat.bound[:, self.R]
        mV, lV = lat.mid[:, self.V], lat.bound[:, self.V]
        return (np.concatenate([mR, mR * MIRROR, mV], 1),
                np.concatenate([lR, -lR * MIRROR, lV], 1))

    def rhs(self, field):
        """Right-hand sides ``-U . n`` for an onset ``field(points) -> U``, split sym/anti.

        Returns rhs_s[B, nR, 1], rhs_a[B, nR + nV, 1].
        """
        lat = self.lattice
        cR, nR = lat.cp[:, self.R], lat.normal[:, self.R]
        bR = -np.sum(field(cR) * nR, -1)
        bL = -np.sum(field(cR * MIRROR) * (nR * MIRROR), -1)
        bV = -np.sum(field(lat.cp[:, self.V]) * lat.normal[:, self.V], -1)
        return (0.5 * (bR + bL))[..., None], np.concatenate([0.5 * (bR - bL), bV], 1)[..., None]

    def rhs_of_sym(self, field):
        """``-U . n`` at the right control points, for a mirror-symmetric field: [B, nR]."""
        lat = self.lattice
        return -np.sum(field(lat.cp[:, self.R]) * lat.normal[:, self.R], -1)

    def rhs_of_anti(self, field):
        """``-U . n`` at the right and fin control points, for an antisymmetric field."""
        lat = self.lattice
        return -np.sum(field(lat.cp[:, self.RV]) * lat.normal[:, self.RV], -1)

    # --- solves ---------------------------------------------------------------------
    def solve_sym(self, rhs):
        """g_s[B, nR, k] for rhs[B, nR, k]."""
        return np.linalg.solve(self.An_s[:, self.R, self.R], rhs)

    def solve_anti(self, rhs):
        """[g_a; g_v][B, nR + nV, k] for rhs[B, nR + nV, k]."""
        return np.linalg.solve(self.An_d[:, self.RV, self.RV], rhs)

    # --- circulation and induced velocity of all panels -----------------------------
    def _apply(self, W, rows, cols, g):
        Wb = W[:, rows, :, cols]  # [B, nT, 3, nS] view; rows of stride P stay BLAS-friendly
        B, nT, _, nS = Wb.shape
        return (Wb.reshape(B, nT * 3, nS) @ g).reshape(B, nT, 3, -1).transpose(0, 1, 3, 2)

    def expand(self, g_s=None, g_av=None):
        """Circulation and induced velocity of all panels (R, L, V) for a solution.

        g_s[B, nR, k] and/or g_av[B, nR + nV, k]. Returns gamma[B, N, k],
        v_ind[B, N, k, 3].
        """
        nR, nV = self.n_R, self.n_V
        ref = g_s if g_s is not None else g_av
        B, k = ref.shape[0], ref.shape[2]
        zR = np.zeros((B, nR, k))
        vs_R = vs_V = va_R = va_V = 0.0
        gs, ga, gv = zR, zR, np.zeros((B, nV, k))
        if g_s is not None:
            gs = g_s
            vs_R = self._apply(self.W_s, self.R, self.R, g_s)
            if nV:
                vs_V = self._apply(self.W_s, self.V, self.R, g_s)
        if g_av is not None:
            ga, gv = g_av[:, :nR], g_av[:, nR:]
            va_R = self._apply(self.W_d, self.R, self.RV, g_av)
            if nV:
                va_V = self._apply(self.W_d, self.V, self.RV, g_av)
        v_R = np.broadcast_to(vs_R + va_R, (B, nR, k, 3))
        v_L = np.broadcast_to((vs_R - va_R) * MIRROR, (B, nR, k, 3))  # sym mirrors, anti flips
        v_V = np.broadcast_to(vs_V + va_V, (B, nV, k, 3))
        gamma = np.concatenate([gs + ga, gs - ga, gv], 1)
        return gamma, np.concatenate([v_R, v_L, v_V], 1)
