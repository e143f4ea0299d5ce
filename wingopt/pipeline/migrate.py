"""``wingopt lock migrate``: a workspace's lock from an earlier schema to the current one.

Lock schema 1 kept studies current across additions by special cases in the hashing:
a stage's ``added_later`` outputs, inputs and params sections left out of its definition
hash (any prefix of that list counted as current), ``optional`` hashed only where set,
and settings added later left out of the parameter dump at their default. Schema 2 hashes
every definition and every setting as they are; the special cases live here only, frozen
as the data of schema 1 (``wingopt.pipeline.schema1``), to rewrite an old lock
once (as ``dvc`` migrates its lock) instead of being applied on every status.

A migrated entry records ``migrated``: the schema it came from, the parameter hash its
outputs' embedded run digest was made with, and the params sections it lacked. Its
artifacts are not rewritten: the run digest they embed is checked against that recorded
hash (``lockfile.entry_digest``), and the lock refuses a migrated entry whose params do
not hash back to it under schema 1's rules (an edited setting is still caught). An entry
that schema 1 judged stale is migrated unchanged in substance and stays stale.
"""

from __future__ import annotations

import os
from pathlib import Path

from wingopt.errors import LockfileError, PipelineError, first_of
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.hashing import params_hash
from wingopt.pipeline.proclock import WorkspaceLock
from wingopt.pipeline.schema1 import V1_ADDED_LATER, v1_definition_hashes, v2_section
from wingopt.pipeline.store import atomic_write, safe_path

def _recorded_section(lock: lf.Lock, section: str, not_of: str):
    """A params section as another entry of the same lock recorded it (at schema 2), or None."""
    for name, e in sorted(lock.stages.items()):
        if name != not_of and section in e.params:
            return v2_section(section, e.params[section])
    return None


def migrate_entry(entry: lf.Entry, stage, current: dict, lock: lf.Lock | None = None) -> lf.Entry:
    """A schema-1 entry as schema 2 records it. ``stage``: the stage's current definition
    (None: a stage the definitions no longer have; kept as it is, and stale); ``current``:
    the study's current params of the stage (the schema-2 dump). A params section the
    stage gained later is taken from another entry of ``lock`` that recorded it (what the
    study ran with), else from ``current``."""
    if stage is None:
        return entry
    params = {sec: v2_section(sec, vals) for sec, vals in entry.params.items()}
    added = [sec for sec in stage.params if sec not in params and sec in V1_ADDED_LATER.get(stage.name, ())]
    for sec in added:
        recorded = None if lock is None else _recorded_section(lock, sec, entry.stage)
        params[sec] = current[sec] if recorded is None else recorded
    definition = (stage.definition_hash() if entry.definition_hash in v1_definition_hashes(stage)
                  else entry.definition_hash)
    migrated = lf.Migrated(from_schema=1, params_hash=entry.params_hash, added_sections=added)
    return entry.model_copy(update={"params": dict(sorted(params.items())), "params_hash": params_hash(params),
                                    "definition_hash": definition, "migrated": migrated})


def migrate(workspace: Path, definitions, params_of, check) -> tuple[int, Path | None]:
    """Rewrite ``workspace``'s lock at the current schema; ``(entries migrated, backup)``.
    ``params_of(stage)``: the study's current params of a stage; ``check()``: the lock
    check's problems (``Runner.check``, which reads a lock of any schema). A lock already
    at the current schema is left alone (``(0, None)``). Holding the workspace's process
    lock: the schema-1 study must pass its lock check first (else nothing is written);
    the schema-1 lock is kept beside as ``wingopt.lock.v1`` and the new one written
    atomically and checked again; on any failure the schema-1 lock is moved back."""
    path = workspace / lf.LOCK_NAME
    if not path.is_file():
        raise PipelineError(f"no lock to migrate in {workspace}: it has no {lf.LOCK_NAME}")
    with WorkspaceLock(workspace):
        lock = lf.load_file(path)
        if lock.schema_version == lf.SCHEMA_VERSION:
            return 0, None
        _refuse(path, check(), "the study does not match its lock")
        known = {s.name: s for s in definitions.stages}
        stages = {name: migrate_entry(e, known.get(name), params_of(known[name]) if name in known else {}, lock)
                  for name, e in lock.stages.items()}
        try:
            new = lf.Lock(schema_version=lf.SCHEMA_VERSION, stages=stages)
        except ValueError as exc:  # a migrated entry that does not hash back: an edited schema-1 lock
            raise LockfileError(f"{path} cannot be migrated: {str(exc).splitlines()[0]}") from None
        backup = safe_path(workspace, lf.LOCK_NAME + ".v1")
        old = path.read_bytes()
        atomic_write(backup, lambda tmp: tmp.write_bytes(old), workspace=workspace)
        try:
            lf.save(workspace, new)
            _refuse(path, check(), "the migrated lock does not match the study")
        except BaseException:
            os.replace(backup, path)  # byte for byte the schema-1 lock, as it was
            raise
    return len(stages), backup


def _refuse(path: Path, problems: list[str], what: str) -> None:
    if problems:
        raise LockfileError(f"{path} was not migrated (left as it was): {what}: {first_of(problems)}")
