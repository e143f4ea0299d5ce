"""The study lockfile (``wingopt.lock`` in the workspace), modelled on ``dvc.lock``.

One entry per stage (its latest successful run): effective parameters and their hash,
execution resources (recorded, not hashed: they do not change results), package version,
``deps`` and ``outs`` as ``{path, sha256, size, ...}`` sorted by path, seal states, start
and end time. Canonical JSON (sorted keys); validated on load; rewritten atomically and
only when it changes. An entry is added only after every output has been written and
re-read.

Schema 2 (``SCHEMA_VERSION``) hashes every stage definition and every setting as it is;
a schema-1 lock (whose hashing had special cases for additions) is read where it is only
compared or reported (``load_file``: committed reference locks), and refused in a
workspace until ``wingopt lock migrate`` rewrites it (``wingopt.pipeline.migrate``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from wingopt.errors import LockfileError, command, first_error
from wingopt.pipeline.hashing import canonical_json, params_hash
from wingopt.pipeline.schema1 import V1_ADDED_LATER, v1_params
from wingopt.pipeline.seals import SEAL_CLASSES, Seal
from wingopt.pipeline.store import write_text_atomic

SCHEMA_VERSION = 2
LOCK_NAME = "wingopt.lock"

_HEX64 = r"^[0-9a-f]{64}$"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Dep(_Strict):
    path: str
    sha256: str = Field(pattern=_HEX64)
    size: int = Field(ge=0)
    content_hash: str = Field(pattern=_HEX64)
    artifact: str


class Out(Dep):
    kind: Literal["table", "json"]
    seal: str
    labels: list[str] = []
    unseal: str | None = None
    ancestry: list[str] = []

    @field_validator("seal")
    @classmethod
    def _known_seal(cls, v):
        if v not in SEAL_CLASSES:
            raise ValueError(f"unknown seal class '{v}'")
        return v

    def as_seal(self) -> Seal:
        return Seal(artifact=self.artifact, seal=self.seal, labels=tuple(self.labels), unseal=self.unseal,
                    ancestry=tuple(self.ancestry))


class Migrated(_Strict):
    """How an entry came from an earlier schema (``wingopt lock migrate``): its outputs
    embed the run digest made with ``params_hash`` (that schema's hash of its params);
    ``added_sections``: params sections it lacked, filled from another entry of the same
    lock that recorded them, else from the study's settings."""
    from_schema: Literal[1]
    params_hash: str = Field(pattern=_HEX64)
    added_sections: list[str] = []


class Entry(_Strict):
    stage: str
    #: hash of the stage's definition in stages.toml (function, inputs, access, seals)
    definition_hash: str = Field(pattern=_HEX64)
    params: dict[str, dict]
    params_hash: str = Field(pattern=_HEX64)
    resources: dict = {}
    package_version: str
    deps: list[Dep]
    outs: list[Out]
    started: str
    finished: str
    migrated: Migrated | None = None

    @field_validator("deps", "outs")
    @classmethod
    def _sorted(cls, v):
        paths = [d.path for d in v]
        if paths != sorted(paths) or len(set(paths)) != len(paths):
            raise ValueError("entries must be unique and sorted by path")
        return v


class Lock(_Strict):
    schema_version: Literal[1, 2] = SCHEMA_VERSION
    stages: dict[str, Entry] = {}

    @model_validator(mode="after")
    def _consistent(self):
        for key, e in self.stages.items():
            if e.stage != key:
                raise ValueError(f"entry '{key}' is recorded as stage '{e.stage}'")
            if params_hash(e.params) != e.params_hash:
                raise ValueError(f"stage '{key}': params_hash is not the hash of its params")
            m = e.migrated
            if m is None:
                continue
            if self.schema_version == 1:
                raise ValueError(f"stage '{key}': a schema-1 lock cannot hold a migrated entry")
            stray = sorted(set(m.added_sections) - set(V1_ADDED_LATER.get(key, ())))
            if stray:
                raise ValueError(f"stage '{key}': {stray[0]} is not a params section schema 1 added to it later")
            if params_hash(v1_params(e.params, m.added_sections)) != m.params_hash:
                raise ValueError(f"stage '{key}': its params do not hash back to the schema-1 hash it was "
                                 "migrated from")
        return self

    def outputs(self) -> dict[str, tuple[str, Out]]:
        """Artifact id -> (producing stage, record)."""
        return {o.artifact: (name, o) for name, e in self.stages.items() for o in e.outs}

    def with_entry(self, entry: Entry) -> "Lock":
        stages = dict(self.stages)
        stages[entry.stage] = entry
        return Lock(schema_version=self.schema_version, stages=dict(sorted(stages.items())))


def run_digest(stage: str, params_hash_: str, deps: list[Dep]) -> str:
    """What binds a lock entry to its outputs: a hash of the stage, its parameter hash and
    every dep record (artifact, path, sha256, size, content hash), in path order. Each
    output embeds it (``store.RUN_KEY``), so an entry whose deps or parameters were edited
    no longer matches its own files."""
    deps = sorted((d.model_dump(mode="json") for d in deps), key=lambda d: d["path"])
    return params_hash({"stage": stage, "params_hash": params_hash_, "deps": deps})


def entry_digest(entry: Entry) -> str:
    """:func:`run_digest` of a recorded entry (of a migrated one: with the parameter hash
    its outputs were made with)."""
    phash = entry.params_hash if entry.migrated is None else entry.migrated.params_hash
    return run_digest(entry.stage, phash, list(entry.deps))


def utc(t: float) -> str:
    """A POSIX time as the lock records it: ``2027-01-15T08:00:00.000Z``."""
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int(t * 1000) % 1000:03d}Z"


def to_text(lock: Lock) -> str:
    d = lock.model_dump(mode="json")
    for e in d["stages"].values():
        if e["migrated"] is None:
            del e["migrated"]  # recorded only for an entry that ``wingopt lock migrate`` carried over
    return canonical_json(d)


def load(workspace: Path) -> Lock:
    """The workspace's lock (empty if there is none); a malformed one, or one of an
    earlier schema, is refused (the latter naming ``wingopt lock migrate``)."""
    lock = read(workspace)
    if lock.schema_version != SCHEMA_VERSION:
        raise LockfileError(f"{workspace / LOCK_NAME} is lock schema {lock.schema_version} (an earlier wingopt); this wingopt "
                            f"writes schema {SCHEMA_VERSION}: run `{command('lock migrate', workspace)}` once "
                            "(the old lock is kept beside it)")
    return lock


def read(workspace: Path) -> Lock:
    """The workspace's lock of any schema, for reading only (its records, seals and
    digests: ``lock check``, a parent's or an ancestor's sealed cases); empty if there is
    none. What runs or judges freshness uses :func:`load`."""
    path = workspace / LOCK_NAME
    return load_file(path) if path.exists() else Lock()


def load_file(path: Path) -> Lock:
    """A lockfile at any path (e.g. a committed reference lock), validated; any schema
    (read to compare or report, never to run)."""
    if not path.is_file():
        raise LockfileError(f"lockfile {path} not found")
    try:
        return Lock.model_validate_json(path.read_text(encoding="utf-8"))
    except ValidationError as exc:
        raise LockfileError(f"lockfile {path} is invalid at {first_error(exc)}") from None
    except (OSError, ValueError) as exc:
        raise LockfileError(f"lockfile {path} cannot be read: {str(exc).splitlines()[0]}") from None


def save(workspace: Path, lock: Lock) -> bool:
    """Write the lock if it changed; returns whether it was written."""
    path = workspace / LOCK_NAME
    text = to_text(lock)
    if path.exists() and path.read_text(encoding="utf-8") == text:
        return False
    write_text_atomic(path, text, workspace=workspace)
    return True
