"""Stage ``ingest`` (SPEC §4): validate raw solver tables and build the database.

Reads three tables keyed by ``case_id`` — inputs, aerodynamics/loads, dynamics — from
``generate`` or from an external solver's folder (schema in docs/pipeline.md; the
``tornado`` format maps Tornado's axis signs). Checks: required columns; ids unique in
each table and equal across tables; every value present and finite; inputs inside the
design box; the decoder identities (paper Eq. 9-10) ``L = qS CL``, ``D = qS CD``,
``F_root = qS C_shear``, ``M_bend = qS (2b) C_bend``, ``M_twist = qS c̄ C_twist`` to
``rtol``. Any failure refuses the whole ingest with a report of every bad id and its
reasons; nothing is dropped or altered.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from wingopt.conventions import (AERO_TARGETS, BOUNDS, DERIVED_COLUMNS, DIMENSIONAL_COLUMNS, DYNAMICS_TARGETS,
                                 ID_COLUMN, INPUT_COLUMNS, TARGET_COLUMNS, dynamic_pressure, reference_geometry)
from wingopt.pipeline.errors import StageFailed

REQUIRED = {
    "inputs": INPUT_COLUMNS,
    "aero": AERO_TARGETS + DIMENSIONAL_COLUMNS,
    "dynamics": DYNAMICS_TARGETS,
}

#: Tornado's axes are x aft, y right, z up: its Cl, Cn and CZ (and so Cl_beta, Cn_beta,
#: CZ_alpha) have the opposite sign to body axes; p and r flip too, so Cl_p and Cn_r keep
#: theirs. These are the targets built from the flipped coefficients.
TORNADO_FLIPPED = ("F_ZW", "L_beta", "N_beta")

#: Relative size of a coefficient below which the decoder check is absolute (x qS).
_COEFF_FLOOR = 1e-3


def from_tornado(tables: dict[str, pa.Table]) -> dict[str, pa.Table]:
    """Map a Tornado-convention dynamics table to body axes (sign flips only)."""
    dyn = tables["dynamics"]
    for name in TORNADO_FLIPPED:
        if name in dyn.column_names:
            i = dyn.column_names.index(name)
            dyn = dyn.set_column(i, name, pc.negate(dyn.column(name).cast(pa.float64())))
    return {**tables, "dynamics": dyn}


def _schema_errors(tables: dict[str, pa.Table]) -> list[str]:
    errors = []
    for name, cols in REQUIRED.items():
        t = tables[name]
        dup = sorted({c for c in t.column_names if t.column_names.count(c) > 1})
        if dup:
            errors.append(f"table '{name}': duplicate column(s) {', '.join(dup)}")
            continue
        if t.num_rows == 0:
            errors.append(f"table '{name}' has no rows")
        missing = [c for c in (ID_COLUMN, *cols) if c not in t.column_names]
        if missing:
            errors.append(f"table '{name}': missing column(s) {', '.join(missing)}")
        for c in cols:
            if c in t.column_names:
                typ = t.column(c).type
                if not (pa.types.is_floating(typ) or pa.types.is_integer(typ)):
                    errors.append(f"table '{name}': column '{c}' is not numeric ({typ})")
        if ID_COLUMN in t.column_names:
            typ = t.column(ID_COLUMN).type
            if not (pa.types.is_integer(typ) or pa.types.is_string(typ) or pa.types.is_large_string(typ)):
                errors.append(f"table '{name}': column '{ID_COLUMN}' must hold integers or text ({typ})")
            elif t.column(ID_COLUMN).null_count:
                errors.append(f"table '{name}': column '{ID_COLUMN}' has {t.column(ID_COLUMN).null_count} empty id(s)")
    if errors:
        return errors
    types = {str(tables[n].column(ID_COLUMN).type) for n in REQUIRED}
    if not errors and len({"int" if t.startswith(("int", "uint")) else "text" for t in types}) > 1:
        errors.append(f"column '{ID_COLUMN}' has different types across tables ({', '.join(sorted(types))})")
    return errors


def _values(t: pa.Table, c: str) -> np.ndarray:
    return np.asarray(t.column(c).cast(pa.float64()).to_numpy(zero_copy_only=False), dtype=float)


def check_tables(tables: dict[str, pa.Table], rtol: float) -> tuple[dict, dict[object, list[str]]]:
    """Aligned columns (sorted by id) and the reasons per bad id (empty when all pass)."""
    bad: dict[object, list[str]] = defaultdict(list)
    ids = {}
    for name in REQUIRED:
        raw = tables[name].column(ID_COLUMN).to_pylist()
        ids[name] = raw
        seen = set()
        for i in raw:
            if i in seen:
                bad[i].append(f"duplicate id in table '{name}'")
            seen.add(i)
    union = set().union(*(set(v) for v in ids.values()))
    for name in REQUIRED:
        for i in sorted(union - set(ids[name])):
            bad[i].append(f"missing from table '{name}'")
    if bad:  # rows cannot be aligned; report these before any value check
        return {}, dict(bad)

    order = sorted(union)
    cols: dict[str, np.ndarray] = {}
    for name, req in REQUIRED.items():
        t = tables[name]
        pos = {v: k for k, v in enumerate(ids[name])}
        perm = np.array([pos[i] for i in order], dtype=np.int64)
        for c in req:
            v = _values(t, c)[perm]
            cols[c] = v
            for k in np.flatnonzero(~np.isfinite(v)):
                what = "missing" if np.isnan(v[k]) and t.column(c).null_count else "non-finite"
                bad[order[k]].append(f"{c} is {what} ({v[k]!r})" if what == "non-finite" else f"{c} is missing")
    for c in INPUT_COLUMNS:
        lo, hi = BOUNDS[c]
        v = cols[c]
        for k in np.flatnonzero(np.isfinite(v) & ((v < lo) | (v > hi))):
            bad[order[k]].append(f"{c} = {v[k]:.6g} outside the design box [{lo:g}, {hi:g}]")

    S, AR, mac = reference_geometry(cols["c_r"], cols["b"], cols["taper"])
    q = dynamic_pressure(cols["V"])
    qS = q * S
    identities = (
        ("L", qS, "CL"), ("D", qS, "CD"), ("F_root", qS, "C_shear"),
        ("M_bend", qS * 2.0 * cols["b"], "C_bend"), ("M_twist", qS * mac, "C_twist"),
    )
    with np.errstate(invalid="ignore", over="ignore"):
        for dim, scale, coef in identities:
            decoded = scale * cols[coef]
            tol = rtol * np.maximum(np.abs(decoded), np.abs(cols[dim])) + rtol * _COEFF_FLOOR * np.abs(scale)
            off = np.isfinite(decoded) & np.isfinite(cols[dim]) & ~(np.abs(decoded - cols[dim]) <= tol)
            for k in np.flatnonzero(off):
                bad[order[k]].append(f"decoder mismatch: {dim} = {cols[dim][k]:.9g} but decoded {decoded[k]:.9g} "
                                     f"from {coef}")
    cols.update({"S": S, "AR": AR, "mac": mac, "q": q})
    cols[ID_COLUMN] = np.array(order)
    return cols, dict(bad)


def run(inputs, params, ctx):
    p = params["ingest"]
    tables = {k: inputs[k] for k in REQUIRED}
    errors = _schema_errors(tables)
    if errors:
        raise StageFailed(f"ingest refused: {errors[0]}" + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""),
                          errors)
    if p["format"] == "tornado":
        tables = from_tornado(tables)
    cols, bad = check_tables(tables, p["rtol"])
    if bad:
        n = len(set().union(*(set(tables[k].column(ID_COLUMN).to_pylist()) for k in REQUIRED)))
        report = [f"id {i}: {'; '.join(bad[i])}" for i in sorted(bad)]
        raise StageFailed(f"ingest refused: {len(bad)} bad case(s) of {n}; first: {report[0]}", report)
    ids = cols[ID_COLUMN]
    id_array = pa.array(ids.tolist(), type=pa.int64()) if ids.dtype.kind in "iu" or \
        all(isinstance(i, int) for i in ids.tolist()) else pa.array([str(i) for i in ids.tolist()])
    database = pa.table({ID_COLUMN: id_array,
                         **{c: cols[c] for c in INPUT_COLUMNS + DERIVED_COLUMNS + TARGET_COLUMNS}})
    metrics = {
        "n_cases": database.num_rows,
        "format": p["format"],
        "source": "external" if p["source"] else "generate",
        "checks": ["columns", "ids", "finite", "bounds", "decoder"],
        "decoder_rtol": p["rtol"],
        "target_ranges": {c: [float(cols[c].min()), float(cols[c].max())] for c in TARGET_COLUMNS},
    }
    return {"database": database, "metrics": metrics}
