"""Validating raw solver tables (``ingest``, SPEC §4) and assembling the database.

Three tables keyed by ``case_id`` — ``inputs``, ``aero`` (aerodynamics and loads),
``dynamics`` — are checked for: required numeric columns; ids unique in each table and
equal across tables; every value present and finite; inputs inside the design box; the
decoder identities (paper Eq. 8-9) ``L = qS CL``, ``D = qS CD``, ``F_root = qS C_shear``,
``M_bend = qS (2b) C_bend``, ``M_twist = qS c̄ C_twist`` to ``rtol``. Every check reports
every bad id with its reasons; nothing is dropped or altered.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pyarrow as pa

from wingopt.conventions import (AERO_TARGETS, BOUNDS, DECODED, DERIVED_COLUMNS, DIMENSIONAL_COLUMNS,
                                 DYNAMICS_TARGETS, ID_COLUMN, INPUT_COLUMNS, TARGET_COLUMNS, decoding_factors,
                                 derived_features)

#: The columns each raw table must hold (besides ``case_id``).
REQUIRED = {
    "inputs": INPUT_COLUMNS,
    "aero": AERO_TARGETS + DIMENSIONAL_COLUMNS,
    "dynamics": DYNAMICS_TARGETS,
}

#: Size of a coefficient below which the decoder check is absolute (times its dimensional factor).
_COEFF_FLOOR = 1e-3

Reasons = dict[object, list[str]]


def _table_schema_errors(name: str, t: pa.Table, cols: tuple[str, ...]) -> list[str]:
    dup = sorted({c for c in t.column_names if t.column_names.count(c) > 1})
    if dup:
        return [f"table '{name}': duplicate column(s) {', '.join(dup)}"]
    errors = []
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
    return errors


def schema_errors(tables: dict[str, pa.Table]) -> list[str]:
    """What is wrong with the tables' columns (``REQUIRED``, numeric, ids of one kind); empty when nothing is."""
    errors = [e for name, cols in REQUIRED.items() for e in _table_schema_errors(name, tables[name], cols)]
    if errors:
        return errors
    types = {str(tables[n].column(ID_COLUMN).type) for n in REQUIRED}
    if len({"int" if t.startswith(("int", "uint")) else "text" for t in types}) > 1:
        errors.append(f"column '{ID_COLUMN}' has different types across tables ({', '.join(sorted(types))})")
    return errors


def _values(t: pa.Table, c: str) -> np.ndarray:
    return np.asarray(t.column(c).cast(pa.float64()).to_numpy(zero_copy_only=False), dtype=float)


def _id_reasons(ids: dict[str, list]) -> Reasons:
    """Duplicate ids within a table and ids missing from a table."""
    bad: Reasons = defaultdict(list)
    for name, raw in ids.items():
        seen = set()
        for i in raw:
            if i in seen:
                bad[i].append(f"duplicate id in table '{name}'")
            seen.add(i)
    union = set().union(*(set(v) for v in ids.values()))
    for name in ids:
        for i in sorted(union - set(ids[name])):
            bad[i].append(f"missing from table '{name}'")
    return bad


def _aligned(tables: dict[str, pa.Table], ids: dict[str, list], order: list, bad: Reasons) -> dict[str, np.ndarray]:
    """Every required column [n] as float64 in id ``order``; missing and non-finite values reported."""
    cols: dict[str, np.ndarray] = {}
    for name, req in REQUIRED.items():
        t = tables[name]
        pos = {v: k for k, v in enumerate(ids[name])}
        perm = np.array([pos[i] for i in order], dtype=np.int64)
        for c in req:
            v = _values(t, c)[perm]
            cols[c] = v
            for k in np.flatnonzero(~np.isfinite(v)):
                missing = np.isnan(v[k]) and t.column(c).null_count
                bad[order[k]].append(f"{c} is missing" if missing else f"{c} is non-finite ({v[k]!r})")
    return cols


def _bound_reasons(cols: dict[str, np.ndarray], order: list, bad: Reasons) -> None:
    for c in INPUT_COLUMNS:
        lo, hi = BOUNDS[c]
        v = cols[c]
        for k in np.flatnonzero(np.isfinite(v) & ((v < lo) | (v > hi))):
            bad[order[k]].append(f"{c} = {v[k]:.6g} outside the design box [{lo:g}, {hi:g}]")


def _decoder_reasons(cols: dict[str, np.ndarray], order: list, rtol: float, bad: Reasons) -> None:
    """Each dimensional output against its coefficient times its factor (``DECODED``), to ``rtol``."""
    factors = decoding_factors(cols["q"], cols["S"], cols["b"], cols["mac"])
    with np.errstate(invalid="ignore", over="ignore"):
        for dim, coef, factor in DECODED:
            scale = factors[factor]
            decoded = scale * cols[coef]
            tol = rtol * np.maximum(np.abs(decoded), np.abs(cols[dim])) + rtol * _COEFF_FLOOR * np.abs(scale)
            off = np.isfinite(decoded) & np.isfinite(cols[dim]) & ~(np.abs(decoded - cols[dim]) <= tol)
            for k in np.flatnonzero(off):
                bad[order[k]].append(f"decoder mismatch: {dim} = {cols[dim][k]:.9g} but decoded {decoded[k]:.9g} "
                                     f"from {coef}")


def check_tables(tables: dict[str, pa.Table], rtol: float) -> tuple[dict[str, np.ndarray], Reasons]:
    """The tables' columns aligned by id, with the derived features, and the reasons per bad id.

    Parameters
    ----------
    tables : dict of pa.Table
        ``inputs``, ``aero``, ``dynamics``, each with ``case_id`` and its ``REQUIRED``
        columns (``schema_errors`` found nothing).
    rtol : float
        Relative tolerance of the decoder identities.

    Returns
    -------
    cols : dict of ndarray
        Every required column and ``S, AR, mac, q`` [n] in sorted id order, and
        ``case_id[n]``; empty when the ids cannot be aligned.
    bad : dict
        id -> its reasons, in the order found; empty when every case passes.
    """
    ids = {name: tables[name].column(ID_COLUMN).to_pylist() for name in REQUIRED}
    bad = _id_reasons(ids)
    if bad:  # rows cannot be aligned; report these before any value check
        return {}, dict(bad)
    order = sorted(set().union(*(set(v) for v in ids.values())))
    cols = _aligned(tables, ids, order, bad)
    _bound_reasons(cols, order, bad)
    cols.update(derived_features(cols["c_r"], cols["b"], cols["taper"], cols["V"]))
    _decoder_reasons(cols, order, rtol, bad)
    cols[ID_COLUMN] = np.array(order)
    return cols, dict(bad)


def database_table(cols: dict[str, np.ndarray]) -> pa.Table:
    """The database: ``case_id`` (int64 where every id is an integer, else text), the
    inputs, ``DERIVED_COLUMNS`` and the 16 targets, one row per case, in id order."""
    ids = cols[ID_COLUMN]
    id_array = pa.array(ids.tolist(), type=pa.int64()) if ids.dtype.kind in "iu" or \
        all(isinstance(i, int) for i in ids.tolist()) else pa.array([str(i) for i in ids.tolist()])
    return pa.table({ID_COLUMN: id_array, **{c: cols[c] for c in INPUT_COLUMNS + DERIVED_COLUMNS + TARGET_COLUMNS}})
