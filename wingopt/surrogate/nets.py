"""The physics-structured dual-head ensemble and the compact MLP (paper §3.6–3.7, Eq. B2–B3).

Members are stacked: every weight has a leading member axis ``M`` and one batched matmul
evaluates all five members at once, which is several times faster on a CPU than five
separate networks and gives the same numbers. Each head is
``in -> 128 -> 128 -> 64 -> out`` with SiLU activations and a LayerNorm after each of the
first two hidden activations; output layers are linear.

Parameter counts (per member): aero head 6->...->9 has 26,761, dynamics head
12->...->7 has 27,399, together 54,160; the compact MLP 12->...->16 has 27,984.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from wingopt.conventions import AERO_TARGETS, DYNAMICS_TARGETS, FEATURE_COLUMNS, SIMILARITY_COLUMNS, TARGET_COLUMNS

HIDDEN = (128, 128, 64)
#: Hidden layers followed by a LayerNorm (the first two).
NORMED = 2

SIM_INDEX = [FEATURE_COLUMNS.index(c) for c in SIMILARITY_COLUMNS]
AERO_INDEX = [TARGET_COLUMNS.index(c) for c in AERO_TARGETS]
DYNAMICS_INDEX = [TARGET_COLUMNS.index(c) for c in DYNAMICS_TARGETS]


class StackedMLP(torch.nn.Module):
    """``members`` independent MLPs of the same widths, evaluated together.

    ``forward(x[B, n_in] or x[M, B, n_in]) -> y[M, B, n_out]``.
    """

    def __init__(self, members: int, n_in: int, n_out: int, generator: torch.Generator,
                 hidden: tuple[int, ...] = HIDDEN, dtype=torch.float32):
        super().__init__()
        self.members = members
        widths = (n_in, *hidden, n_out)
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        self.gains = torch.nn.ParameterList()
        self.shifts = torch.nn.ParameterList()
        for k, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
            # torch.nn.Linear's default: U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights and biases
            bound = 1.0 / math.sqrt(a)
            w = (torch.rand(members, a, b, generator=generator, dtype=torch.float64) * 2 - 1) * bound
            c = (torch.rand(members, 1, b, generator=generator, dtype=torch.float64) * 2 - 1) * bound
            self.weights.append(torch.nn.Parameter(w.to(dtype)))
            self.biases.append(torch.nn.Parameter(c.to(dtype)))
            if k < NORMED:
                self.gains.append(torch.nn.Parameter(torch.ones(members, 1, b, dtype=dtype)))
                self.shifts.append(torch.nn.Parameter(torch.zeros(members, 1, b, dtype=dtype)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x if x.dim() == 3 else x.unsqueeze(0).expand(self.members, -1, -1)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if k == last:
                break
            h = F.silu(h)
            if k < NORMED:
                h = F.layer_norm(h, h.shape[-1:]) * self.gains[k] + self.shifts[k]
        return h

    def params_per_member(self) -> int:
        return sum(p.numel() for p in self.parameters()) // self.members


class DualHeadEnsemble(torch.nn.Module):
    """Aero/load head on the six similarity features, dynamics head on all twelve.

    ``forward(x_full[B, 12]) -> y[M, B, 16]`` in ``TARGET_COLUMNS`` order (standardised).
    """

    def __init__(self, members: int, generator: torch.Generator, dtype=torch.float32):
        super().__init__()
        self.members = members
        self.aero = StackedMLP(members, len(SIMILARITY_COLUMNS), len(AERO_TARGETS), generator, dtype=dtype)
        self.dynamics = StackedMLP(members, len(FEATURE_COLUMNS), len(DYNAMICS_TARGETS), generator, dtype=dtype)
        self.register_buffer("sim_index", torch.tensor(SIM_INDEX), persistent=False)
        self.register_buffer("aero_index", torch.tensor(AERO_INDEX), persistent=False)
        self.register_buffer("dynamics_index", torch.tensor(DYNAMICS_INDEX), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.aero(x.index_select(-1, self.sim_index))
        d = self.dynamics(x)
        out = a.new_empty(a.shape[0], a.shape[1], len(TARGET_COLUMNS))
        out[..., self.aero_index] = a
        out[..., self.dynamics_index] = d
        return out

    def params_per_member(self) -> int:
        return self.aero.params_per_member() + self.dynamics.params_per_member()


def compact_mlp(generator: torch.Generator, dtype=torch.float32) -> StackedMLP:
    """The unrestricted baseline 12 -> 128 -> 128 -> 64 -> 16 (one member)."""
    return StackedMLP(1, len(FEATURE_COLUMNS), len(TARGET_COLUMNS), generator, dtype=dtype)
