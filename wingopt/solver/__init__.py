"""Batched vortex-lattice solver: wing alone and the fixed reference aircraft.

``solve(cases)`` takes a table with the eight input columns and returns every output
column; ``analyse(WingBatch)`` exposes all coefficients and derivatives.

The names below are imported on first use (PEP 562 ``__getattr__``), so importing
``wingopt.solver`` (or the CLI) does not load numba, scipy or the kernels until a
solver name is actually used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wingopt.lazy import lazy_exports

#: public name -> the submodule that defines it
_EXPORTS = {
    "GeometryError": "geometry", "LatticeSettings": "geometry", "ReferenceAircraft": "geometry",
    "TailSurface": "geometry", "WingBatch": "geometry",
    "CaseError": "table", "solve": "table", "solve_batch": "table", "validate_cases": "table",
    "Analysis": "vlm", "SolverConfig": "vlm", "analyse": "vlm",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from wingopt.solver.geometry import GeometryError, LatticeSettings, ReferenceAircraft, TailSurface, WingBatch
    from wingopt.solver.table import CaseError, solve, solve_batch, validate_cases
    from wingopt.solver.vlm import Analysis, SolverConfig, analyse

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
