"""Batched vortex-lattice solver: wing alone and the fixed reference aircraft.

``solve(cases)`` takes a table with the eight input columns and returns every output
column; ``analyse(WingBatch)`` exposes all coefficients and derivatives.
"""

from wingopt.solver.geometry import GeometryError, LatticeSettings, ReferenceAircraft, TailSurface, WingBatch
from wingopt.solver.table import CaseError, solve, solve_batch, validate_cases
from wingopt.solver.vlm import Analysis, SolverConfig, analyse

__all__ = [
    "Analysis", "CaseError", "GeometryError", "LatticeSettings", "ReferenceAircraft", "SolverConfig",
    "TailSurface", "WingBatch", "analyse", "solve", "solve_batch", "validate_cases",
]
