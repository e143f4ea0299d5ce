"""``wingopt lock compare A B``: how far apart two studies' artifacts are.

Content hashes say *whether* two artifacts are equal; across CPUs the solver tables
differ in their last bits (docs/pipeline.md, "Reproducibility"), so a mismatch needs a
size. Each side is a workspace (its ``wingopt.lock`` and files) or a lock file (its
artifacts, where present, lie at their recorded paths below the lock's folder). Every
artifact either lock records is reported:

* ``equal``: the same content hash;
* ``differs``: with both files at hand, the largest relative difference of its numeric
  values. Tables: per numeric column ``max |a - b| / max(max |a|, max |b|, tiny)``, rows
  matched by ``case_id`` where both tables have it (else by position); JSON: per numeric
  leaf ``|a - b| / max(|a|, |b|, tiny)``, the volatile ``timing`` block left out. A
  difference that is not numeric (text, columns, rows, keys) is infinite and said;
* ``differs`` without a size where a file is not at hand on one side;
* ``missing in A`` / ``missing in B``: recorded on one side only.

The lock's recorded content hashes are compared, not the files' (``lock check`` says
whether the files still match their lock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from wingopt.conventions import ID_COLUMN
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import store
from wingopt.errors import PipelineError

TINY = np.finfo(float).tiny


@dataclass(frozen=True)
class Side:
    """One side of a comparison: its lock, and the folder its recorded paths are under."""

    name: str
    lock: lf.Lock
    root: Path

    def file(self, rel: str) -> Path | None:
        """The artifact file at ``rel`` under the root, if it is there (never outside the root)."""
        root = self.root.resolve()
        path = (root / rel).resolve()
        if root != path and root not in path.parents:
            return None
        return path if path.is_file() else None


@dataclass(frozen=True)
class Difference:
    artifact: str
    status: str  # "equal", "differs", "missing in A", "missing in B"
    max_rel: float | None = None  # None: equal, missing, or no files to measure
    where: str = ""  # the column or JSON leaf with the largest difference, or why there is no size

    @property
    def equal(self) -> bool:
        return self.status == "equal"


def open_side(arg: str | Path, name: str) -> Side:
    """A workspace folder (with ``wingopt.lock``) or a lock file; anything else a PipelineError."""
    path = Path(arg).expanduser()
    if path.is_dir():
        lock_path = path / lf.LOCK_NAME
        if not lock_path.is_file():
            raise PipelineError(f"{name} {arg}: a folder without a wingopt.lock (not a workspace)")
        root = path
    elif path.is_file():
        lock_path, root = path, path.parent
    else:
        raise PipelineError(f"{name} {arg}: no such workspace or lock file")
    return Side(name, lf.load_file(lock_path), root)


def compare(a: Side, b: Side) -> list[Difference]:
    """One :class:`Difference` per artifact recorded by either side, sorted by artifact."""
    outs_a = {out.artifact: out for _, out in a.lock.outputs().values()}
    outs_b = {out.artifact: out for _, out in b.lock.outputs().values()}
    rows = []
    for art in sorted(outs_a.keys() | outs_b.keys()):
        oa, ob = outs_a.get(art), outs_b.get(art)
        if oa is None or ob is None:
            rows.append(Difference(art, "missing in A" if oa is None else "missing in B"))
            continue
        if oa.content_hash == ob.content_hash:
            rows.append(Difference(art, "equal"))
            continue
        fa, fb = a.file(oa.path), b.file(ob.path)
        if fa is None or fb is None:
            lacking = " and ".join(s.name for s, f in ((a, fa), (b, fb)) if f is None)
            rows.append(Difference(art, "differs", None, f"content hashes differ; no file in {lacking} to measure"))
            continue
        if oa.kind != ob.kind:
            rows.append(Difference(art, "differs", math.inf, f"a {oa.kind} in A, a {ob.kind} in B"))
            continue
        rel, where = (_table_difference(fa, fb) if oa.kind == "table" else _json_difference(fa, fb))
        rows.append(Difference(art, "differs", rel, where))
    return rows


# ------------------------------------------------------------------ tables

def _table_difference(pa_: Path, pb: Path) -> tuple[float, str]:
    ta, tb = store.read_table(pa_)[0], store.read_table(pb)[0]
    notes = []
    cols_a, cols_b = ta.column_names, tb.column_names
    if set(cols_a) != set(cols_b):
        only = sorted(set(cols_a) ^ set(cols_b))
        notes.append(f"columns on one side only: {', '.join(only)}")
    if ID_COLUMN in cols_a and ID_COLUMN in cols_b:
        ta, tb, note = _match_by_id(ta, tb)
        if note:
            notes.append(note)
    elif ta.num_rows != tb.num_rows:
        return math.inf, f"{ta.num_rows} rows in A, {tb.num_rows} in B"
    worst, where = 0.0, ""
    for c in (c for c in cols_a if c in cols_b and c != ID_COLUMN):
        rel = _column_difference(ta.column(c), tb.column(c))
        if rel > worst or (not where and rel == worst and rel > 0):
            worst, where = rel, c
    if notes:
        worst = math.inf
        where = "; ".join(([where] if where else []) + notes)
    return worst, where


def _occurrences(ids: list) -> list[tuple]:
    """Each row's ``(case id, how many rows of that id came before it)``."""
    seen: dict = {}
    out = []
    for v in ids:
        out.append((v, seen.get(v, 0)))
        seen[v] = seen.get(v, 0) + 1
    return out


def _match_by_id(ta: pa.Table, tb: pa.Table) -> tuple[pa.Table, pa.Table, str]:
    # a case id may stand in several rows (one per member, method or speed): the k-th row
    # of an id in A is matched with the k-th row of that id in B
    ida, idb = _occurrences(ta.column(ID_COLUMN).to_pylist()), _occurrences(tb.column(ID_COLUMN).to_pylist())
    pos_a = {v: i for i, v in enumerate(ida)}
    pos_b = {v: i for i, v in enumerate(idb)}
    common = [v for v in ida if v in pos_b]
    note = ""
    if len(common) != len(ida) or len(common) != len(idb):
        note = f"{len(ida) - len(common)} case(s) only in A, {len(idb) - len(common)} only in B"
    return (ta.take(pa.array([pos_a[v] for v in common], pa.int64())),
            tb.take(pa.array([pos_b[v] for v in common], pa.int64())), note)


def _numeric(col: pa.ChunkedArray) -> np.ndarray | None:
    t = col.type
    if pa.types.is_list(t) or pa.types.is_large_list(t):
        inner = t.value_type
        if pa.types.is_floating(inner) or pa.types.is_integer(inner):
            return np.asarray(pc.list_flatten(col).to_numpy(zero_copy_only=False), dtype=float)
        return None
    if pa.types.is_floating(t) or pa.types.is_integer(t) or pa.types.is_boolean(t):
        return np.asarray(col.to_numpy(zero_copy_only=False), dtype=float)
    return None


def _column_difference(ca: pa.ChunkedArray, cb: pa.ChunkedArray) -> float:
    a, b = _numeric(ca), _numeric(cb)
    if a is None or b is None or a.shape != b.shape:
        return 0.0 if ca.equals(cb) else math.inf
    return _relative(a, b, column=True)


def _relative(a: np.ndarray, b: np.ndarray, column: bool) -> float:
    """max |a - b| over the column's scale (``column``) or elementwise; NaN matches NaN only."""
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    if np.any(nan_a != nan_b):
        return math.inf
    a, b = a[~nan_a], b[~nan_a]
    if a.size == 0:
        return 0.0
    with np.errstate(invalid="ignore", over="ignore"):
        diff = np.abs(a - b)
        diff[a == b] = 0.0  # equal infinities
        if column:
            scale = max(float(np.max(np.abs(a))), float(np.max(np.abs(b))), TINY)
            return float(np.max(diff) / scale)
        return float(np.max(diff / np.maximum(np.maximum(np.abs(a), np.abs(b)), TINY)))


# ------------------------------------------------------------------ JSON

def _json_difference(pa_: Path, pb: Path) -> tuple[float, str]:
    da, db = store.read_json(pa_)[0], store.read_json(pb)[0]
    drop = lambda d: {k: v for k, v in d.items() if k not in store.VOLATILE_KEYS  # noqa: E731
                      and not str(k).endswith(store.VOLATILE_SUFFIX)}
    worst = [0.0, ""]
    _walk(drop(da), drop(db), "", worst)
    return worst[0], worst[1]


def _walk(a, b, path: str, worst: list) -> None:
    def note(rel: float, why: str = ""):
        if rel > worst[0] or (rel == worst[0] and rel > 0 and not worst[1]):
            worst[0], worst[1] = rel, (path or "(top)") + (f" ({why})" if why else "")

    num = lambda v: isinstance(v, int | float) and not isinstance(v, bool)  # noqa: E731
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(a.keys() | b.keys()):
            sub = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                worst[0], worst[1] = math.inf, f"{sub} (only in {'B' if k not in a else 'A'})"
                continue
            _walk(a[k], b[k], sub, worst)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            note(math.inf, f"{len(a)} items in A, {len(b)} in B")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, f"{path}[{i}]", worst)
    elif num(a) and num(b):
        note(_relative(np.array([float(a)]), np.array([float(b)]), column=False))
    elif a != b:
        note(math.inf, "not numeric")
