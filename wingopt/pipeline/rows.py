"""Case identities: which solver cases a study has sealed, and which it has verified.

A case is identified by its eight inputs (``conventions.INPUT_COLUMNS``), not by its id or
its label values: a row keeps its identity through renamed ids, reordered rows and
columns, a CSV round trip, dropped or added rows and rewritten metadata.

Two cases are *the same case* when every input differs by at most :data:`TOLERANCE` of
its design-box width (max-norm in the box-normalised input space, paper Table 1): a
nudge far below what the solver resolves does not make a new case (docs/pipeline.md,
"Case identity"). :func:`near_pairs` finds such twins within one table, and
:class:`CaseIndex` finds a table's cases among another's (a k-d tree in the max-norm, so
20k-150k rows take well under a second). :func:`case_keys` is the exact identity (each
input on a grid of 1e-9 of its width), used where equality is asked: "exactly the
database the partitioner read".

:func:`lineage_rows` reads, for a workspace and every study up its lineage (``study.json``
``lineage.parent.workspace``, walked to the root; a ``study.parent`` setting points at a
parent that moved), the cases of its sealed label tables with their role (the partition:
``hidden``, ``id_test``, ``ood``), the cases of its external results, and the cases of the
database its partitioner read. A parent that is not where the lineage says is an error
(:class:`LineageError`): the lineage cannot be checked. The seal policy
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
from wingopt.errors import ConfigError, PipelineError, command, printable
from wingopt.pipeline.seals import EXTERNAL_RESULTS, SEALED_LABELS

#: Grid of the exact case identity (:func:`case_keys`), as a fraction of each input's
#: design-box width.
GRID = 1e-9

#: Tolerance of case identity: two cases whose inputs all differ by at most this fraction
#: of their design-box width (max-norm, box-normalised inputs) are the same case for the
#: seals. 1e-6 of the box is 1e-5 deg of alpha, 6e-7 m of root chord, 1.8e-5 m/s of V:
#: far below the solver's sensitivity (such a nudge moves every target by under 1e-5 of
#: its spread over the box, three orders below any surrogate's error), and far above
#: float noise (~1e-15 of the box) and the CSV round trip (docs/pipeline.md).
TOLERANCE = 1e-6

#: Neighbours asked of the k-d tree per case when counting near-identical pairs (a case
#: with more twins than this is counted as this many: the count is then a lower bound).
_NEIGHBOURS = 8


def _columns_ok(table: pa.Table) -> bool:
    if not all(c in table.column_names for c in INPUT_COLUMNS):
        return False
    for c in INPUT_COLUMNS:
        col = table.column(c)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)) or col.null_count:
            return False
    return True


def case_keys(table: pa.Table) -> list[bytes] | None:
    """One exact identity per row (its eight inputs on the grid), or None if the table lacks
    an input column (or holds a non-numeric or missing one)."""
    if not _columns_ok(table):
        return None
    cols = []
    for c in INPUT_COLUMNS:
        col = table.column(c)
        lo, hi = BOUNDS[c]
        x = np.asarray(col.to_numpy(), dtype="<f8")
        with np.errstate(invalid="ignore", over="ignore"):
            q = np.rint((x - lo) / ((hi - lo) * GRID))
        cols.append(np.where(np.isfinite(q), np.clip(q, -2.0**62, 2.0**62), 2.0**63 - 1).astype("<i8"))
    if not cols[0].size:
        return []
    grid = np.ascontiguousarray(np.column_stack(cols))
    return grid.view(f"V{grid.shape[1] * 8}").ravel().tolist()


def normalise(columns) -> np.ndarray:
    """The eight inputs (``columns[c]``: arrays in table units) scaled to the design box,
    [n, 8]: 0 at each lower bound, 1 at each upper bound."""
    return np.column_stack([(np.asarray(columns[c], dtype=float) - BOUNDS[c][0]) / (BOUNDS[c][1] - BOUNDS[c][0])
                            for c in INPUT_COLUMNS]) if len(columns[INPUT_COLUMNS[0]]) else np.empty((0, 8))


def normalised(table: pa.Table) -> np.ndarray | None:
    """:func:`normalise` of a table's input columns, or None (as :func:`case_keys`)."""
    if not _columns_ok(table):
        return None
    return normalise({c: table.column(c).to_numpy() for c in INPUT_COLUMNS})


def _bound() -> float:
    # within TOLERANCE, inclusive (the tree's bound is strict), plus rounding of the scaling
    return TOLERANCE * (1 + 1e-9)


def _tree(points: np.ndarray):
    from scipy.spatial import cKDTree  # imported by the stages that compare cases only

    return cKDTree(points)


class CaseIndex:
    """The cases of one table (box-normalised, [m, 8]), to find other cases among them."""

    def __init__(self, points: np.ndarray):
        points = np.asarray(points, dtype=float).reshape(-1, 8)
        self._rows = np.flatnonzero(np.isfinite(points).all(axis=1))
        self._tree = _tree(points[self._rows]) if self._rows.size else None

    def match(self, points: np.ndarray) -> np.ndarray:
        """For each case of ``points`` [n, 8], the row of the index within
        :data:`TOLERANCE` of it (the nearest), or -1."""
        points = np.asarray(points, dtype=float).reshape(-1, 8)
        out = np.full(len(points), -1, dtype=np.int64)
        ok = np.flatnonzero(np.isfinite(points).all(axis=1))
        if self._tree is None or not ok.size:
            return out
        _, idx = self._tree.query(points[ok], k=1, p=np.inf, distance_upper_bound=_bound())
        hit = idx < self._rows.size
        out[ok[hit]] = self._rows[idx[hit]]
        return out


def near_pairs(points: np.ndarray) -> tuple[int, tuple[int, int] | None, bool]:
    """Pairs of rows of ``points`` [n, 8] (box-normalised) that are the same case: their
    number, the first pair (row indices, smaller first) and whether the number is a lower
    bound (some case has more than ``_NEIGHBOURS - 1`` twins)."""
    points = np.asarray(points, dtype=float).reshape(-1, 8)
    rows = np.flatnonzero(np.isfinite(points).all(axis=1))
    if rows.size < 2:
        return 0, None, False
    k = min(_NEIGHBOURS, rows.size)
    dist, idx = _tree(points[rows]).query(points[rows], k=k, p=np.inf, distance_upper_bound=_bound())
    within = np.isfinite(dist) & (idx != np.arange(rows.size)[:, None])
    per_row = within.sum(axis=1)
    if not per_row.any():
        return 0, None, False
    first = int(np.flatnonzero(per_row)[0])
    other = int(idx[first][within[first]].min())
    pair = (int(rows[min(first, other)]), int(rows[max(first, other)]))
    return int(per_row.sum()) // 2, pair, bool((per_row >= k - 1).any() and k == _NEIGHBOURS)


class LineageError(ConfigError):
    """A study of the lineage is not where its child's record says: its sealed and verified
    cases cannot be checked."""


@dataclass
class StudyRows:
    """The cases one study has sealed (identity -> role, and the sealed artifact), verified
    (its external results) and partitioned (the database its partitioner read)."""

    workspace: Path
    roles: dict[bytes, str] = field(default_factory=dict)
    sealed_by: dict[str, str] = field(default_factory=dict)  # role -> sealed artifact
    external: set[bytes] = field(default_factory=set)
    database: frozenset = frozenset()
    #: the sealed cases, box-normalised [m, 8], and the role of each
    sealed_points: np.ndarray = field(default_factory=lambda: np.empty((0, 8)))
    sealed_point_roles: tuple[str, ...] = ()
    #: the cases of the external results, box-normalised [m, 8]
    external_points: np.ndarray = field(default_factory=lambda: np.empty((0, 8)))

    def sealed_near(self, points: np.ndarray) -> list[str]:
        """The sealed role of every case of ``points`` that is the same case
        (:data:`TOLERANCE`) as one this study sealed."""
        if not len(self.sealed_point_roles):
            return []
        if "_sealed_index" not in self.__dict__:
            self._sealed_index = CaseIndex(self.sealed_points)
        return [self.sealed_point_roles[r] for r in self._sealed_index.match(points) if r >= 0]

    def external_near(self, points: np.ndarray) -> int:
        """How many cases of ``points`` are the same case as one of the external results."""
        if not len(self.external_points):
            return 0
        if "_external_index" not in self.__dict__:
            self._external_index = CaseIndex(self.external_points)
        return int((self._external_index.match(points) >= 0).sum())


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
        lock = lf.read(workspace)  # any schema: an ancestor's lock is only read
    except PipelineError:
        return out
    records = lock.outputs()
    by_id: dict = {}
    entry = lock.stages.get(declassifier) if declassifier else None
    for dep in entry.deps if entry else ():
        t = _table(workspace, records[dep.artifact][1]) if dep.artifact in records else None
        keys = case_keys(t) if t is not None and ID_COLUMN in t.column_names else None
        if keys is not None:
            by_id.update(zip(t.column(ID_COLUMN).to_pylist(), zip(keys, normalised(t))))
            out.database = out.database | frozenset(keys)
    sealed_points, sealed_roles, external = [], [], []
    for _, rec in records.values():
        if rec.seal not in (SEALED_LABELS, EXTERNAL_RESULTS) or rec.kind != "table":
            continue
        t = _table(workspace, rec)
        if t is None:
            continue
        if rec.seal == EXTERNAL_RESULTS:
            out.external.update(case_keys(t) or ())
            pts = normalised(t)
            if pts is not None:
                external.append(pts)
        elif ID_COLUMN in t.column_names and len(rec.labels) == 1:
            role = rec.labels[0]
            out.sealed_by[role] = rec.artifact
            for i in t.column(ID_COLUMN).to_pylist():
                if i in by_id:
                    key, point = by_id[i]
                    out.roles[key] = role
                    sealed_points.append(point)
                    sealed_roles.append(role)
    if sealed_points:
        out.sealed_points, out.sealed_point_roles = np.vstack(sealed_points), tuple(sealed_roles)
    if external:
        out.external_points = np.vstack(external)
    return out


def _pointer(overrides) -> str | None:
    """The last ``study.parent=PATH`` of a study's recorded overrides."""
    found = None
    for item in overrides if isinstance(overrides, list) else ():
        key, eq, value = item.partition("=") if isinstance(item, str) else ("", "", "")
        if eq and key.strip() == "study.parent":
            found = value or None
    return found


def _read_study(ws: Path) -> dict:
    try:
        study = json.loads((ws / "study.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return study if isinstance(study, dict) else {}


def _hint(ws: Path, first: bool, stage: str | None) -> str:
    # for a study up the lineage, the stage whose run records the setting and reads no
    # sealed label: up to date, it runs nothing (study.parent is not hashed); `run all`
    # would run the ancestor's pending stages, evaluate's read of its test labels included
    run = f"run {stage}" if first and stage else "run ingest"
    return f"`{command(f'{run} --set study.parent=NEW_FOLDER', ws)}`"


def lineage_workspaces(workspace: Path, parent: str | Path | None = None, stage: str | None = None) -> list[Path]:
    """``workspace`` and every parent study up its lineage (a cycle ends the walk).

    Each parent is looked for where its child's ``study.json`` records it
    (``lineage.parent.workspace``), or where the child's ``study.parent`` setting points
    (``parent`` for ``workspace`` itself: the setting it runs with; its recorded overrides
    for a study up the lineage). A parent that is not there (no folder, no lock), or a
    folder holding another study, is a :class:`LineageError` naming the recorded path and
    the command that points at the new place (``stage``: the stage that asks)."""
    chain, seen = [], set()
    ws = Path(workspace).resolve()
    pointer = str(parent) if parent else None
    while ws not in seen:
        chain.append(ws)
        seen.add(ws)
        study = _read_study(ws)
        lineage = study.get("lineage") if isinstance(study.get("lineage"), dict) else {}
        record = lineage.get("parent") if isinstance(lineage.get("parent"), dict) else {}
        recorded = record.get("workspace")
        if len(chain) > 1:
            pointer = _pointer(study.get("overrides"))
        if not (isinstance(recorded, str) and recorded):
            break
        target = Path(pointer).expanduser().resolve() if pointer else Path(recorded)
        where = f"recorded at {printable(recorded)}" + (f" (study.parent={printable(pointer)})" if pointer else "")
        why = None
        if not (target / lf.LOCK_NAME).is_file():
            why = "is not there (no folder)" if not target.is_dir() else f"is not there (no {lf.LOCK_NAME})"
        else:
            want, found = record.get("lineage"), _read_study(target).get("lineage")
            got = found.get("id") if isinstance(found, dict) else None
            if want and got != want:
                why = f"is another study there (lineage {got}, not {want})"
        if why:
            raise LineageError(f"the parent study of {ws}, {where}, {why}: the sealed and verified cases of the "
                               "lineage cannot be checked; if it moved, point at its new place with "
                               f"{_hint(ws, len(chain) == 1, stage)}")
        ws = target.resolve()
    return chain


def lineage_rows(workspace: Path, declassifier: str | None, parent: str | Path | None = None,
                 stage: str | None = None) -> list[StudyRows]:
    """:func:`study_rows` of ``workspace`` and of every study up its lineage
    (:func:`lineage_workspaces`)."""
    return [study_rows(ws, declassifier) for ws in lineage_workspaces(workspace, parent, stage)]
