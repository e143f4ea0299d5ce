"""Case identities: which solver cases a study has sealed, and which it has verified.

A case is identified by its eight inputs (``conventions.INPUT_COLUMNS``), not by its id or
its label values: a row keeps its identity through renamed ids, reordered rows and
columns, a CSV round trip, dropped or added rows and rewritten metadata. Each input is
put on a grid of 1e-9 of its design-box width, so that a value printed and parsed back
(or nudged below that) is still the same case.

:func:`lineage_rows` reads, for a workspace and every study up its lineage (``study.json``
``lineage.parent.workspace``, walked to the root), the cases of its sealed label tables
with their role (the partition: ``hidden``, ``id_test``, ``ood``), the cases of its
external results, and the cases of the database its partitioner read. The seal policy
(:mod:`wingopt.pipeline.policy`) judges external sources and partitions with them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from wingopt.conventions import BOUNDS, ID_COLUMN, INPUT_COLUMNS
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import store
from wingopt.pipeline.errors import PipelineError
from wingopt.pipeline.seals import EXTERNAL_RESULTS, SEALED_LABELS

#: Grid of a case identity, as a fraction of each input's design-box width.
GRID = 1e-9


def case_keys(table: pa.Table) -> list[bytes] | None:
    """One identity per row (its eight inputs on the grid), or None if the table lacks an
    input column (or holds a non-numeric or missing one)."""
    if not all(c in table.column_names for c in INPUT_COLUMNS):
        return None
    cols = []
    for c in INPUT_COLUMNS:
        col = table.column(c)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)) or col.null_count:
            return None
        lo, hi = BOUNDS[c]
        x = np.asarray(col.to_numpy(), dtype="<f8")
        with np.errstate(invalid="ignore", over="ignore"):
            q = np.rint((x - lo) / ((hi - lo) * GRID))
        cols.append(np.where(np.isfinite(q), np.clip(q, -2.0**62, 2.0**62), 2.0**63 - 1).astype("<i8"))
    if not cols[0].size:
        return []
    grid = np.ascontiguousarray(np.column_stack(cols))
    return grid.view(f"V{grid.shape[1] * 8}").ravel().tolist()


@dataclass
class StudyRows:
    """The cases one study has sealed (identity -> role, and the sealed artifact), verified
    (its external results) and partitioned (the database its partitioner read)."""

    workspace: Path
    roles: dict[bytes, str] = field(default_factory=dict)
    sealed_by: dict[str, str] = field(default_factory=dict)  # role -> sealed artifact
    external: set[bytes] = field(default_factory=set)
    database: frozenset = frozenset()


def _table(workspace: Path, rec: lf.Out) -> pa.Table | None:
    path = workspace / rec.path
    if rec.kind != "table" or not path.is_file():
        return None
    try:
        return store.read_table(path)[0]
    except PipelineError:
        return None


def study_rows(workspace: Path, declassifier: str | None) -> StudyRows:
    """The sealed, verified and partitioned cases recorded in ``workspace``'s lock.
    ``declassifier``: the partitioning stage (its input tables map sealed ids to cases)."""
    workspace = Path(workspace)
    out = StudyRows(workspace=workspace)
    try:
        lock = lf.load(workspace)
    except PipelineError:
        return out
    records = lock.outputs()
    by_id: dict = {}
    entry = lock.stages.get(declassifier) if declassifier else None
    for dep in entry.deps if entry else ():
        t = _table(workspace, records[dep.artifact][1]) if dep.artifact in records else None
        keys = case_keys(t) if t is not None and ID_COLUMN in t.column_names else None
        if keys is not None:
            by_id.update(zip(t.column(ID_COLUMN).to_pylist(), keys))
            out.database = out.database | frozenset(keys)
    for _, rec in records.values():
        if rec.seal not in (SEALED_LABELS, EXTERNAL_RESULTS) or rec.kind != "table":
            continue
        t = _table(workspace, rec)
        if t is None:
            continue
        if rec.seal == EXTERNAL_RESULTS:
            out.external.update(case_keys(t) or ())
        elif ID_COLUMN in t.column_names and len(rec.labels) == 1:
            role = rec.labels[0]
            out.sealed_by[role] = rec.artifact
            out.roles.update((by_id[i], role) for i in t.column(ID_COLUMN).to_pylist() if i in by_id)
    return out


def lineage_workspaces(workspace: Path) -> list[Path]:
    """``workspace`` and every parent study up its lineage that is still on disk (a cycle
    or a damaged ``study.json`` ends the walk)."""
    chain, seen = [], set()
    ws: Path | None = Path(workspace).resolve()
    while ws is not None and ws not in seen and ws.is_dir():
        chain.append(ws)
        seen.add(ws)
        try:
            study = json.loads((ws / "study.json").read_text(encoding="utf-8"))
            parent = ((study.get("lineage") or {}).get("parent") or {}).get("workspace")
        except (OSError, ValueError, AttributeError):
            parent = None
        ws = Path(parent) if isinstance(parent, str) and parent else None
    return chain


def lineage_rows(workspace: Path, declassifier: str | None) -> list[StudyRows]:
    """:func:`study_rows` of ``workspace`` and of every study up its lineage."""
    return [study_rows(ws, declassifier) for ws in lineage_workspaces(workspace)]
