"""External source files (an outside solver's tables) for ``ingest --set ingest.source=DIR``."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from wingopt.pipeline.errors import ConfigError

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
        table = pq.read_table(path) if path.suffix == ".parquet" else pacsv.read_csv(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise ConfigError(f"source {path} cannot be read ({str(exc).splitlines()[0]})") from None
    return table.replace_schema_metadata(None), path
