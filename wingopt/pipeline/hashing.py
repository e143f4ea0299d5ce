"""Hashes: file bytes, logical table content, canonical JSON, parameters.

The *file* hash (sha256 of the bytes) detects tampering. The *content* hash of a table
depends only on its column names, logical types and values, not on the Parquet writer
version, compression, row-group layout or chunking, so two workspaces built from the
same seed can be compared even when their files differ in irrelevant bytes.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa

_CHUNK = 1 << 20


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(_CHUNK):
            h.update(block)
    return h.hexdigest()


def canonical_json(obj) -> str:
    """JSON with sorted keys, no NaN, fixed separators: the form that is hashed and written."""
    return json.dumps(obj, sort_keys=True, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def params_hash(params: dict) -> str:
    """Hash of a stage's effective parameters (canonical JSON)."""
    return sha256_text(canonical_json(params))


def _column_bytes(col: pa.ChunkedArray) -> bytes:
    arr = col.combine_chunks() if col.num_chunks != 1 else col.chunk(0)
    t = arr.type
    valid = np.ones(len(arr), dtype=np.uint8) if arr.null_count == 0 else \
        np.asarray(arr.is_valid().to_numpy(zero_copy_only=False), dtype=np.uint8)
    if pa.types.is_floating(t) or pa.types.is_integer(t) or pa.types.is_boolean(t):
        width = "<f8" if pa.types.is_floating(t) else ("<i8" if not pa.types.is_boolean(t) else "u1")
        filled = arr.fill_null(0) if arr.null_count else arr
        values = np.asarray(filled.to_numpy(zero_copy_only=False)).astype(width, copy=False)
        if pa.types.is_floating(t):
            values = np.where(values == 0.0, 0.0, values)  # -0.0 and 0.0 hash alike
        return valid.tobytes() + values.tobytes()
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        parts = []
        for v in arr.to_pylist():
            b = b"" if v is None else v.encode("utf-8")
            parts.append(len(b).to_bytes(8, "little") + b)
        return valid.tobytes() + b"".join(parts)
    if (pa.types.is_list(t) or pa.types.is_large_list(t)) and arr.null_count == 0 and \
            (pa.types.is_floating(t.value_type) or pa.types.is_integer(t.value_type)):
        # numeric lists (model tensors): the list lengths, then the flattened values
        lengths = np.diff(np.asarray(arr.offsets.to_numpy(), dtype=np.int64)).astype("<i8")
        return valid.tobytes() + lengths.tobytes() + _column_bytes(pa.chunked_array([arr.flatten()]))
    # any other type (dates, dictionaries, nulls, nested): its values as canonical JSON text
    text = json.dumps([None if v is None else str(v) for v in arr.to_pylist()], ensure_ascii=False)
    return valid.tobytes() + text.encode("utf-8")


def _type_family(t: pa.DataType) -> str:
    if pa.types.is_floating(t):
        return "float"
    if pa.types.is_boolean(t):
        return "bool"
    if pa.types.is_integer(t):
        return "int"
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        return "string"
    if (pa.types.is_list(t) or pa.types.is_large_list(t)) and _type_family(t.value_type) in ("float", "int"):
        return f"list<{_type_family(t.value_type)}>"
    return f"other:{t}"


def table_content_hash(table: pa.Table) -> str:
    """sha256 of the logical table: column names and type families in order, then values.

    Floats are hashed as little-endian float64, integers as int64, strings as
    length-prefixed UTF-8, numeric lists (model tensors) as their lengths then their
    flattened values, each preceded by a validity mask; schema metadata (which carries
    the seal) is not part of the content.
    """
    h = hashlib.sha256()
    h.update(f"wingopt-table-v1 rows={table.num_rows} cols={table.num_columns}\n".encode())
    for name, col in zip(table.column_names, table.columns):
        h.update(f"{name}:{_type_family(col.type)}\n".encode())
        h.update(_column_bytes(col))
    return h.hexdigest()


def json_content_hash(obj: dict, volatile: tuple[str, ...] = (), volatile_suffix: str | None = None) -> str:
    """sha256 of canonical JSON without the ``volatile`` top-level keys, nor those ending
    in ``volatile_suffix`` (e.g. wall times)."""
    kept = {k: v for k, v in obj.items()
            if k not in volatile and not (volatile_suffix and str(k).endswith(volatile_suffix))}
    return sha256_text(canonical_json(kept))


def finite_json(obj):
    """Replace non-finite floats by None and numpy scalars by Python ones, recursively."""
    if isinstance(obj, dict):
        return {str(k): finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
