"""Tornado's axis signs mapped to wingopt's body axes (docs/conventions.md, "Differences from Tornado")."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.compute as pc

#: Tornado's axes are x aft, y right, z up: its Cl, Cn and CZ (and so Cl_beta, Cn_beta,
#: CZ_alpha) have the opposite sign to body axes; p and r flip too, so Cl_p and Cn_r keep
#: theirs. These are the targets built from the flipped coefficients.
TORNADO_FLIPPED = ("F_ZW", "L_beta", "N_beta")


def from_tornado(tables: dict[str, pa.Table]) -> dict[str, pa.Table]:
    """The raw tables (``inputs``, ``aero``, ``dynamics``) with the dynamics table's
    Tornado-convention columns (``TORNADO_FLIPPED``) mapped to body axes: sign flips only,
    as float64; the other tables are returned as they are."""
    dyn = tables["dynamics"]
    for name in TORNADO_FLIPPED:
        if name in dyn.column_names:
            i = dyn.column_names.index(name)
            dyn = dyn.set_column(i, name, pc.negate(dyn.column(name).cast(pa.float64())))
    return {**tables, "dynamics": dyn}
