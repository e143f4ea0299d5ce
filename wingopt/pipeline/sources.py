"""External source files (an outside solver's tables) for ``ingest --set ingest.source=DIR``."""

from __future__ import annotations

import re
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from wingopt.conventions import ID_COLUMN
from wingopt.errors import ConfigError
from wingopt.pipeline.store import META_KEY, seal_from_meta

SUFFIXES = (".parquet", ".csv")


def read_source(folder: Path, name: str) -> tuple[pa.Table, Path]:
    """The table ``name`` in ``folder``: exactly one of ``name.parquet`` or ``name.csv``."""
    if not folder.is_dir():
        raise ConfigError(f"source folder not found: {folder}")
    found = [folder / f"{name}{s}" for s in SUFFIXES if (folder / f"{name}{s}").is_file()]
    if not found:
        raise ConfigError(f"source folder {folder} has no {name}.parquet or {name}.csv")
    if len(found) > 1:
        raise ConfigError(f"source folder {folder} has both {name}.parquet and {name}.csv; keep one")
    path = found[0]
    try:
        if path.suffix == ".parquet":
            table = pq.read_table(path)
        else:  # ids as text, so "007" stays "007"; plain integers become integers below
            table = pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(column_types={ID_COLUMN: pa.string()}))
    except (pa.ArrowInvalid, OSError) as exc:
        raise ConfigError(f"source {path} cannot be read ({str(exc).splitlines()[0]})") from None
    meta = table.schema.metadata or {}
    embedded = seal_from_meta(meta.get(META_KEY), path)
    table = table.replace_schema_metadata(None)
    if path.suffix == ".csv" and ID_COLUMN in table.column_names:
        table = _integer_ids(table)
    return table, path, embedded


def _integer_ids(table: pa.Table) -> pa.Table:
    ids = table.column(ID_COLUMN).to_pylist()
    # plain decimal integers that fit int64 become integers; anything else stays text
    if ids and all(isinstance(i, str) and re.fullmatch(r"-?(0|[1-9][0-9]{0,17})", i) for i in ids):
        i = table.column_names.index(ID_COLUMN)
        table = table.set_column(i, ID_COLUMN, pa.array([int(v) for v in ids], type=pa.int64()))
    return table
