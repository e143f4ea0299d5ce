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
    #: "induced": ``CD`` and ``D`` are the lattice's induced drag (the paper); "total": plus
    #: the wing's profile drag from the NACA 2412's section polars and the declared
    #: parasite drag of the fuselage and tails (beyond the paper; docs/solver.md, "Total drag")
    drag: Literal["induced", "total"] = "induced"
    #: NeuralFoil's model size for the section polars (used with ``drag = "total"``)
    section_model: Literal["xxsmall", "xsmall", "small", "medium", "large", "xlarge", "xxlarge",
                           "xxxlarge"] = "xlarge"

    @model_validator(mode="after")
    def _cuda_needs_torch(self):
        from wingopt.solver.devices import resolve_device

        resolve_device(self.backend, self.device, probe=False)  # the machine is asked before a stage runs
        return self

    @property
    def drag_columns(self) -> tuple[str, ...]:
        """The drag's parts these settings add to the solver's outputs (none for the induced drag)."""
        from wingopt.solver.drag import DRAG_COLUMNS

        return DRAG_COLUMNS if self.drag == "total" else ()

    @property
    def columns(self) -> tuple[str, ...]:
        """The solver output columns a stage solving with these settings gets."""
        from wingopt.solver.batch import SOLVED_COLUMNS

        return SOLVED_COLUMNS + self.drag_columns
