"""Symmetric and antisymmetric half systems of one panel subset, and their solutions.

A solution of the whole aircraft is split into a symmetric part (left circulation =
right circulation, fin circulation zero) and an antisymmetric part (left = -right, fin
free). Each part is found from the right-half equations only:

    sym:   An_s[R, R] g_s = rhs_s[R]
    anti:  An_d[RV, RV] [g_a; g_v] = rhs_a[RV]

with R the mirrored panels and V the fin panels of the subset. The velocity field of
the symmetric part is mirror-symmetric, ``v(Mx) = M v(x)``; that of the antisymmetric
part is ``v(Mx) = -M v(x)``. Left-half quantities are therefore never assembled.

Induced velocities at the bound midpoints (for the forces) are evaluated for the
solutions directly (the backend's ``induced``; numpy:
:func:`wingopt.solver.influence.induced_velocity`), never as matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wingopt.conventions import MIRROR
from wingopt.solver.backends import NUMPY


@dataclass(frozen=True)
class HalfSystem:
    """The half systems of the panels ``R`` (mirrored) and ``V`` (fin) of a lattice.

    ``R`` is the panel range ``[0, n_R)`` and ``V`` the range ``[n_R, n_R + n_V)``, so
    every block of the influence matrices is a view, never a copy.
    """

    lattice: object
    R: slice
    V: slice
    An_s: object
    An_d: object
    backend: object = NUMPY

    @classmethod
    def of(cls, lattice, matrices, n_R: int, n_V: int = 0, backend=NUMPY):
        """Half systems of the first ``n_R`` (mirrored) panels and the next ``n_V`` (fin);
        ``matrices`` starts with the normal-wash matrices ``(An_s, An_d, ...)``, arrays of
        ``backend`` (:mod:`wingopt.solver.backends`)."""
        if n_V and n_R != lattice.n_mirrored:
            raise ValueError("fin panels must follow all mirrored panels")
        return cls(lattice, slice(0, n_R), slice(n_R, n_R + n_V), matrices[0], matrices[1], backend)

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
        """g_s[B, nR, k] for rhs[B, nR, k] (numpy in and out, whatever the backend)."""
        be = self.backend
        return be.numpy(be.solve(self.An_s[:, self.R, self.R], be.asarray(rhs)))

    def solve_anti(self, rhs):
        """[g_a; g_v][B, nR + nV, k] for rhs[B, nR + nV, k]."""
        be = self.backend
        return be.numpy(be.solve(self.An_d[:, self.RV, self.RV], be.asarray(rhs)))

    def solve_nested(self, An, n_inner: int, rhs):
        """Solutions of the leading block ``An[:m, :m] x = rhs[:m]`` (m = ``n_inner``) and of
        the whole ``An x = rhs``, from one factorisation of the leading block.

        The trailing unknowns (the tail panels) are eliminated by their Schur complement
        ``S = A_tt - A_tw A_ww^-1 A_wt``: the leading block is solved once for the
        right-hand sides and the ``A_wt`` columns together, then the small ``S`` system.
        Returns ``(x_inner[B, m, k], x[B, n, k])``.
        """
        be, m, k = self.backend, n_inner, rhs.shape[2]
        rhs = be.asarray(rhs)
        A_ww, A_wt, A_tw, A_tt = An[:, :m, :m], An[:, :m, m:], An[:, m:, :m], An[:, m:, m:]
        Z = be.solve(A_ww, be.concat([rhs[:, :m], A_wt], 2))
        X, Y = Z[..., :k], Z[..., k:]
        g_t = be.solve(A_tt - A_tw @ Y, rhs[:, m:] - A_tw @ X)
        return be.numpy(X), be.numpy(be.concat([X - Y @ g_t, g_t], 1))

    def nested_sym(self, n_inner: int, rhs):
        """:meth:`solve_nested` on the symmetric system (rhs[B, nR, k])."""
        return self.solve_nested(self.An_s[:, self.R, self.R], n_inner, rhs)

    def nested_anti(self, n_inner: int, rhs):
        """:meth:`solve_nested` on the antisymmetric system (rhs[B, nR + nV, k])."""
        return self.solve_nested(self.An_d[:, self.RV, self.RV], n_inner, rhs)

    # --- circulation and induced velocity of all panels -----------------------------
    def padded(self, g, rows: slice):
        """A solution over ``rows`` as circulations of all stored panels [B, P, k] (zeros elsewhere)."""
        out = np.zeros((g.shape[0], self.lattice.n_panels, g.shape[2]))
        out[:, rows] = g
        return out

    def velocities(self, g_s=None, g_av=None):
        """Induced velocity at every stored bound midpoint, ``(v_s, v_d)`` [B, P, k, 3]."""
        ref = g_s if g_s is not None else g_av
        empty = np.zeros((ref.shape[0], self.lattice.n_panels, 0))
        gs = self.padded(g_s, self.R) if g_s is not None else empty
        gd = self.padded(g_av, self.RV) if g_av is not None else empty
        return self.backend.induced(self.lattice, gs, gd)

    def expand(self, g_s=None, g_av=None, v_s=None, v_d=None):
        """Circulation and induced velocity of all panels (R, L, V) for a solution.

        g_s[B, nR, k] and/or g_av[B, nR + nV, k]; ``v_s``/``v_d`` [B, P, k, 3] are their
        velocities (:meth:`velocities`) when the caller has evaluated them already.
        Returns gamma[B, N, k], v_ind[B, N, k, 3].
        """
        if (g_s is not None and v_s is None) or (g_av is not None and v_d is None):
            v_s, v_d = self.velocities(g_s, g_av)
        nR, nV = self.n_R, self.n_V
        ref = g_s if g_s is not None else g_av
        B, k = ref.shape[0], ref.shape[2]
        zR = np.zeros((B, nR, k))
        vs_R = vs_V = va_R = va_V = 0.0
        gs, ga, gv = zR, zR, np.zeros((B, nV, k))
        if g_s is not None:
            gs = g_s
            vs_R, vs_V = v_s[:, self.R], v_s[:, self.V]
        if g_av is not None:
            ga, gv = g_av[:, :nR], g_av[:, nR:]
            va_R, va_V = v_d[:, self.R], v_d[:, self.V]
        v_R = np.broadcast_to(vs_R + va_R, (B, nR, k, 3))
        v_L = np.broadcast_to((vs_R - va_R) * MIRROR, (B, nR, k, 3))  # sym mirrors, anti flips
        v_V = np.broadcast_to(vs_V + va_V, (B, nV, k, 3))
        gamma = np.concatenate([gs + ga, gs - ga, gv], 1)
        return gamma, np.concatenate([v_R, v_L, v_V], 1)
