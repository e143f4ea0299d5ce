"""Array backends of the solver's three heavy operations.

The assembly of the normal-wash matrices, the dense solves of the half systems and the
induced velocities at the bound midpoints are where the time goes (O(P^2) and O(P^3)
per case); the lattice, the onset, the forces and the coefficients are O(P) and stay in
numpy whatever the backend.

* ``numpy`` (default): the compiled kernels of :mod:`wingopt.solver.influence` and
  LAPACK through ``numpy.linalg.solve``.
* ``torch``: the same Biot-Savart formulas as float64 tensor expressions, evaluated on
  ``device`` (``cpu`` or ``cuda``) in blocks of targets, and ``torch.linalg.solve``.
  It agrees with numpy to round-off (a test holds it to 1e-10 of each output's scale),
  not bit for bit, which is why the backend is a hashed parameter of the stages.

A backend works on its own arrays (``asarray``/``numpy`` convert at the boundary); the
half systems (:class:`wingopt.solver.halfsystem.HalfSystem`) only slice them, multiply
them with ``@`` and call ``solve`` and ``concat``.
"""

from __future__ import annotations

import numpy as np

from wingopt.solver import influence
from wingopt.solver.devices import resolve_device
from wingopt.solver.kernels import CORE2_FLOOR, FOUR_PI


class NumpyBackend:
    def normal_wash(self, lattice):
        return influence.normal_wash_matrices(lattice)

    def induced(self, lattice, g_s, g_d):
        return influence.induced_velocity(lattice, g_s, g_d)

    def solve(self, A, b):
        return np.linalg.solve(A, b)

    def concat(self, arrays, axis):
        return np.concatenate(arrays, axis)

    def asarray(self, x):
        return x

    def numpy(self, x):
        return x


NUMPY = NumpyBackend()

#: Target-source pairs per case in one block of the torch assembly (T targets x S
#: sources); a block's ~20 float64 temporaries hold 3 B x 250,000 values each (48 MB at
#: B = 8). The block does not depend on B, so neither do the products' shapes.
_PAIRS_PER_CASE = 250_000


class TorchBackend:
    """float64 torch on ``device``; a missing CUDA device is a one-line error."""

    def __init__(self, device: str = "cpu"):
        import torch

        self.torch, self.device = torch, torch.device(resolve_device("torch", device))

    # --- conversions ---------------------------------------------------------------
    def asarray(self, x):
        return self.torch.as_tensor(np.ascontiguousarray(x), dtype=self.torch.float64, device=self.device)

    def numpy(self, x):
        return x.detach().cpu().numpy()

    def solve(self, A, b):
        return self.torch.linalg.solve(A, b)

    def concat(self, arrays, axis):
        return self.torch.cat(arrays, dim=axis)

    # --- kernels -------------------------------------------------------------------
    def _segment(self, p, a, b, c2):
        r0, r1, r2 = b - a, p - a, p - b
        c = self.torch.linalg.cross(r1, r2, dim=-1)
        k = (r0 * r1).sum(-1) / r1.norm(dim=-1) - (r0 * r2).sum(-1) / r2.norm(dim=-1)
        den = (c * c).sum(-1) + c2 * (r0 * r0).sum(-1)
        return c * (k / (FOUR_PI * den))[..., None]

    def _leg(self, p, a, c2):
        r = p - a
        f = (1.0 + r[..., 0] / r.norm(dim=-1)) / (FOUR_PI * (r[..., 1] ** 2 + r[..., 2] ** 2 + c2))
        return self.torch.stack([self.torch.zeros_like(f), -r[..., 2] * f, r[..., 1] * f], -1)

    def _blocks(self, lattice, points, skip_self):
        """Yield ``(t0, t1, s, d)``: the symmetric and antisymmetric velocities [B, T, S, 3]
        at ``points[:, t0:t1]`` per unit circulation of every source and its image."""
        torch = self.torch
        P = points.shape[1]
        pts = self.asarray(points)
        A, E = self.asarray(lattice.nodes[:, lattice.ia]), self.asarray(lattice.nodes[:, lattice.ib])
        M = self.asarray(np.array([1.0, -1.0, 1.0]))
        Am, Em = A * M, E * M
        surf = torch.as_tensor(lattice.surface.astype(np.int64), device=self.device)
        core2 = self.asarray(lattice.core2).clamp_min(CORE2_FLOOR)
        c2_all = core2[:, surf][:, :, surf]  # [B, P(target), S] by (target, source) surface
        nm, S = lattice.n_mirrored, A.shape[1]
        A, E, Am, Em = (x[:, None] for x in (A, E, Am[:, :nm], Em[:, :nm]))  # only mirrored sources have an image
        step = max(1, _PAIRS_PER_CASE // S)
        for t0 in range(0, P, step):
            t1 = min(P, t0 + step)
            p, c2 = pts[:, t0:t1, None], c2_all[:, t0:t1]
            seg = self._segment(p, A, E, c2)
            if skip_self:  # a straight segment induces nothing at its own midpoint
                own = torch.arange(t0, t1, device=self.device)[:, None] == torch.arange(S, device=self.device)
                seg = seg.masked_fill(own[None, :, :, None], 0.0)
            v = seg + self._leg(p, E, c2) - self._leg(p, A, c2)
            cm = c2[:, :, :nm]
            w = self._segment(p, Em, Am, cm) + self._leg(p, Am, cm) - self._leg(p, Em, cm)
            w = torch.nn.functional.pad(w, (0, 0, 0, S - nm))  # the fin has no image
            yield t0, t1, v + w, v - w

    def normal_wash(self, lattice):
        B, P = lattice.cp.shape[:2]
        An_s = self.torch.empty((B, P, P), dtype=self.torch.float64, device=self.device)
        An_d = self.torch.empty_like(An_s)
        n = self.asarray(lattice.normal)
        for t0, t1, s, d in self._blocks(lattice, lattice.cp, skip_self=False):
            nt = n[:, t0:t1, None]
            An_s[:, t0:t1] = (s * nt).sum(-1)
            An_d[:, t0:t1] = (d * nt).sum(-1)
        return An_s, An_d

    def induced(self, lattice, g_s, g_d):
        gs, gd = self.asarray(g_s), self.asarray(g_d)
        B, P = lattice.mid.shape[:2]
        v_s = self.torch.empty((B, P, gs.shape[2], 3), dtype=self.torch.float64, device=self.device)
        v_d = self.torch.empty((B, P, gd.shape[2], 3), dtype=self.torch.float64, device=self.device)
        for t0, t1, s, d in self._blocks(lattice, lattice.mid, skip_self=True):
            v_s[:, t0:t1] = self.torch.einsum("btsc,bsk->btkc", s, gs)
            v_d[:, t0:t1] = self.torch.einsum("btsc,bsk->btkc", d, gd)
        return self.numpy(v_s), self.numpy(v_d)


def backend_of(name: str = "numpy", device: str = "cpu"):
    """The backend of a :class:`~wingopt.solver.vlm.SolverConfig`'s ``backend``/``device``
    (the rules, and their errors, are :func:`~wingopt.solver.devices.resolve_device`'s)."""
    resolved = resolve_device(name, device)
    return NUMPY if name == "numpy" else TorchBackend(resolved)

