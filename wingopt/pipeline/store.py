"""Artifact store: atomic, deterministic writes and verified reads of tables and JSON.

Tables are Parquet written with pinned options; JSON is canonical. Each artifact embeds
its seal (class, label tags, unseal policy, ancestry) and the digest of the run that
wrote it (``lockfile.run_digest``) — in the Parquet schema metadata or under the
``_wingopt`` key of a JSON file — so a copied file keeps its seal. Writes go to
a temporary file in the same folder, are re-read and checked, then renamed into place:
an interrupted write leaves no file at the artifact's path.

Path safety: everything wingopt writes or removes in a workspace goes through
:func:`safe_path` (``workspace=`` of the writers, :func:`remove_tree`,
:func:`prepare_workspace`). The workspace folder itself may be a link the user named; a
symbolic link *inside* it, or a path that leads out of it, is refused in one line.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from wingopt.errors import PipelineError, WorkspacePathError
from wingopt.pipeline.hashing import canonical_json, finite_json, json_content_hash, sha256_file, table_content_hash
from wingopt.pipeline.seals import SEAL_CLASSES, Seal

META_KEY = b"wingopt"
JSON_META_KEY = "_wingopt"
#: Key of the run digest (``lockfile.run_digest``: the stage's parameters and inputs) in the
#: embedded record, next to the seal: it binds an artifact to its lock entry and, like the
#: seal, lies outside the content hash.
RUN_KEY = "run"
#: Top-level JSON keys excluded from the content hash, because they differ between
#: identical runs: ``timing`` and any key ending in ``_seconds`` (wall times).
VOLATILE_KEYS = ("timing",)
VOLATILE_SUFFIX = "_seconds"

#: Parquet writer options, pinned so the same table gives the same bytes with one pyarrow.
PARQUET_OPTIONS = dict(compression="zstd", compression_level=3, use_dictionary=False, version="2.6",
                       data_page_version="1.0", row_group_size=1 << 17, write_statistics=False)


#: What wingopt writes at the workspace root: the lockfile, the study record, the unseal
#: ledger, the process lock (files); artifacts, chunk caches and the report (folders).
#: (The names are those of lockfile.LOCK_NAME, study.STUDY_NAME, ledger.FILENAME,
#: proclock.PROCESS_LOCK_NAME and report.render.REPORT_DIR; a test keeps them equal.)
MANAGED_FILES = ("wingopt.lock", "study.json", "unsealed.json", ".wingopt-process")
MANAGED_DIRS = ("artifacts", "cache", "report")


def workspace_path(workspace: Path | str) -> Path:
    """The workspace a user named, as an absolute path: ``~`` expanded, ``.``/``..`` and a
    relative path taken from the current folder, a link at the root kept as named (it is
    resolved where it is used, :func:`safe_path`). Every entry point (CLI, ``Runner``,
    ``start_study``, the report) takes its workspace through here, so a relative
    workspace and an absolute one behave the same everywhere below. An empty path is
    refused: it would make the current folder a study without the user naming it."""
    if workspace is None or not str(workspace).strip():
        raise WorkspacePathError("the workspace path is empty (name a folder, e.g. -w workspace, or -w . for "
                                 "the current folder)")
    return Path(os.path.abspath(Path(workspace).expanduser()))


def safe_path(workspace: Path, target: Path | str, action: str = "write") -> Path:
    """``target`` (inside ``workspace``, given relative to it or as a path under it) as a
    path wingopt may ``action`` (write, remove): the workspace root resolved once (it may
    be a link the user named), then every component below it checked without following
    links. A symbolic link on the way, or a path that leads out of the workspace (``..``
    included), is a :class:`WorkspacePathError`. Returns the checked path."""
    root = Path(os.path.abspath(workspace))
    real = root.resolve()
    full = Path(os.path.abspath(Path(workspace) / target))
    for base in (root, real):
        if full == base or base in full.parents:
            rel = full.relative_to(base)
            break
    else:
        raise WorkspacePathError(f"refusing to {action} {target}: it is outside the workspace {workspace}")
    here = real
    for part in rel.parts:
        here = here / part
        if here.is_symlink():
            raise WorkspacePathError(f"refusing to {action} {root / rel}: {root / here.relative_to(real)} is a "
                                     "symbolic link (wingopt does not follow links inside a workspace; remove it)")
    return real / rel


def linked(workspace: Path, target: Path | str) -> bool:
    """Whether ``target`` is reached through a symbolic link inside the workspace (or lies
    outside it): such a file is not the workspace's own, whatever its bytes."""
    try:
        safe_path(workspace, target, "read")
    except WorkspacePathError:
        return True
    return False


def _mkdirs(workspace: Path, folder: Path) -> None:
    """Create ``folder`` (a path :func:`safe_path` returned) and the folders above it up
    to the workspace root, which is created as named."""
    real = Path(os.path.abspath(workspace)).resolve()
    real.mkdir(parents=True, exist_ok=True)
    here = real
    for part in folder.relative_to(real).parts:
        here = here / part
        if not here.is_dir():
            here.mkdir()


def remove_tree(workspace: Path, target: Path | str) -> None:
    """Remove a file or folder inside the workspace; a link on the way is refused, and
    links inside the folder are removed, never followed."""
    path = safe_path(workspace, target, "remove")
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)  # rmtree removes links, never what they point to
    else:
        path.unlink(missing_ok=True)


def prepare_workspace(workspace: Path) -> None:
    """Before a run (the caller holds the workspace): refuse a symbolic link among the
    paths wingopt writes (``MANAGED_FILES``, ``MANAGED_DIRS`` and everything in those
    folders), before any stage computes; remove the temporary files that writes
    interrupted by a kill left there. Nothing else in the workspace is touched."""
    root = safe_path(workspace, ".")
    for name in MANAGED_FILES:
        safe_path(workspace, name)
    for tmp in root.glob(".*.tmp"):
        if any(tmp.name.startswith(f".{n}.") for n in MANAGED_FILES) and not tmp.is_dir():
            tmp.unlink(missing_ok=True)  # a link is removed, not what it points to
    for name in MANAGED_DIRS:
        top = safe_path(workspace, name)
        for folder, dirs, files in os.walk(top, followlinks=False):
            for entry in dirs + files:
                safe_path(workspace, Path(folder) / entry)
            for f in files:
                if f.startswith(".") and f.endswith(".tmp"):
                    (Path(folder) / f).unlink(missing_ok=True)


@dataclass(frozen=True)
class Written:
    """Record of an artifact on disk."""

    path: str
    sha256: str
    size: int
    content_hash: str


def atomic_write(path: Path, write, *, workspace: Path | None) -> None:
    """Call ``write(tmp)`` on a temporary file next to ``path``, fsync, rename onto ``path``.

    ``workspace``: the workspace ``path`` lies in (checked by :func:`safe_path`); None
    only for a file the user named outside any workspace (``wingopt solve --output``)."""
    if workspace is not None:
        path = safe_path(workspace, path)
        _mkdirs(workspace, path.parent)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        write(Path(tmp))
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)  # the rename itself survives a crash
        finally:
            os.close(dir_fd)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text_atomic(path: Path, text: str, *, workspace: Path) -> None:
    """Write ``text`` at ``path`` inside ``workspace`` (atomic, path-checked)."""
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), workspace=workspace)


def _record(seal: Seal, run: str | None) -> dict:
    """The record an artifact embeds: its seal, and the run digest when one is given."""
    return {**seal.as_meta(), RUN_KEY: run} if run is not None else seal.as_meta()


def write_table(table: pa.Table, path: Path, seal: Seal, run: str | None = None, *, workspace: Path) -> str:
    """Write ``table`` as Parquet with ``seal`` (and the ``run`` digest) embedded; returns
    its content hash."""
    content = table_content_hash(table)
    meta = dict(table.schema.metadata or {})
    meta.pop(b"pandas", None)
    meta[META_KEY] = json.dumps(_record(seal, run), sort_keys=True).encode()
    table = table.replace_schema_metadata(meta)

    def write(tmp: Path):
        pq.write_table(table, tmp, **PARQUET_OPTIONS)
        back = pq.read_table(tmp)
        if table_content_hash(back) != content:
            raise PipelineError(f"artifact {path}: re-read content differs from what was written")

    atomic_write(path, write, workspace=workspace)
    return content


def write_json(obj: dict, path: Path, seal: Seal, run: str | None = None, *, workspace: Path) -> str:
    """Write ``obj`` as canonical JSON with ``seal`` (and the ``run`` digest) under
    ``_wingopt``; returns its content hash."""
    obj = finite_json(dict(obj))
    content = json_content_hash(obj, VOLATILE_KEYS, VOLATILE_SUFFIX)
    doc = dict(obj)
    doc[JSON_META_KEY] = _record(seal, run)

    def write(tmp: Path):
        tmp.write_text(canonical_json(doc), encoding="utf-8")
        back, _, back_content = read_json(tmp)
        if back_content != content:
            raise PipelineError(f"artifact {path}: re-read content differs from what was written")

    atomic_write(path, write, workspace=workspace)
    return content


def describe(path: Path, content_hash: str, root: Path) -> Written:
    return Written(path=path.relative_to(root).as_posix(), sha256=sha256_file(path), size=path.stat().st_size,
                   content_hash=content_hash)


def seal_from_meta(meta, where: Path) -> Seal | None:
    """The seal embedded in an artifact (JSON text, bytes or a parsed dict); None if absent.

    A malformed seal is refused: an artifact that claims a seal must state it exactly.
    """
    if meta is None:
        return None
    if isinstance(meta, bytes | str):
        try:
            meta = json.loads(meta)
        except (ValueError, UnicodeDecodeError):
            raise PipelineError(f"artifact {where}: its embedded seal is not valid JSON") from None

    def strings(key):
        v = meta.get(key) or []
        return isinstance(v, list) and all(isinstance(x, str) for x in v)

    ok = (isinstance(meta, dict) and meta.get("seal") in SEAL_CLASSES and isinstance(meta.get("artifact"), str)
          and strings("labels") and strings("ancestry") and isinstance(meta.get("unseal"), str | None))
    if not ok:
        raise PipelineError(f"artifact {where}: its embedded seal is not one wingopt knows ({str(meta):.80})")
    return Seal(artifact=meta["artifact"], seal=meta["seal"], labels=tuple(meta.get("labels") or ()),
                unseal=meta.get("unseal"), ancestry=tuple(meta.get("ancestry") or ()))


def read_table(path: Path) -> tuple[pa.Table, Seal | None, str]:
    """The table at ``path``, its embedded seal (None if it has none) and its content hash."""
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise PipelineError(f"artifact {path}: cannot be read as Parquet ({str(exc).splitlines()[0]})") from None
    meta = table.schema.metadata or {}
    seal = seal_from_meta(meta.get(META_KEY), path)
    table = table.replace_schema_metadata(None)
    return table, seal, table_content_hash(table)


def read_json(path: Path) -> tuple[dict, Seal | None, str]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise PipelineError(f"artifact {path}: cannot be read as JSON ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise PipelineError(f"artifact {path}: expected a JSON object")
    seal = seal_from_meta(doc.pop(JSON_META_KEY, None), path)
    return doc, seal, json_content_hash(doc, VOLATILE_KEYS, VOLATILE_SUFFIX)


def read_artifact(path: Path, kind: str):
    return read_table(path) if kind == "table" else read_json(path)


def read_run(path: Path, kind: str) -> str | None:
    """The run digest embedded in an artifact (None if it has none or cannot be read)."""
    try:
        if kind == "table":
            record = json.loads((pq.read_schema(path).metadata or {}).get(META_KEY) or b"{}")
        else:
            record = json.loads(path.read_text(encoding="utf-8")).get(JSON_META_KEY)
        value = record.get(RUN_KEY)
    except (pa.ArrowInvalid, OSError, ValueError, AttributeError):
        return None
    return value if isinstance(value, str) else None


def read_seal(path: Path, kind: str) -> Seal | None:
    """Only the embedded seal of an artifact (a Parquet footer read; no data)."""
    if kind == "table":
        try:
            meta = pq.read_schema(path).metadata or {}
        except (pa.ArrowInvalid, OSError):
            return None
        return seal_from_meta(meta.get(META_KEY), path)
    return read_json(path)[1]
