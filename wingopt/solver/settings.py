"""Settings of the solver: the lattice and the array backend (a preset's ``[solver]``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from wingopt.settingsbase import Strict


class SolverSettings(Strict):
    """The vortex lattice; the defaults are the paper's 20 x 40 (Table 2)."""

    n_chord: int = Field(20, ge=2, le=40)
    n_span: int = Field(40, ge=4, le=80)
    #: numpy (compiled CPU kernels, LAPACK) or torch (float64 tensors, CPU or CUDA). The
    #: backends agree to round-off, not bit for bit, so the choice is a hashed parameter.
    backend: Literal["numpy", "torch"] = "numpy"
    device: Literal["cpu", "cuda"] = "cpu"

    @model_validator(mode="after")
    def _cuda_needs_torch(self):
        from wingopt.solver.devices import resolve_device

        resolve_device(self.backend, self.device, probe=False)  # the machine is asked before a stage runs
        return self
