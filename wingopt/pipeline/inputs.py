"""Loading a stage's inputs, and finding every seal that speaks for each of them (the
policy, :mod:`wingopt.pipeline.policy`, judges them).

An input arrives in one of three ways: recorded in the lock (the file's embedded seal
must equal the record), handed by path (every lock record with its sha256 or content
hash, and its embedded seal, speak for it, and it must be the declared artifact), or from
an external source folder (open solver output unless it matches something sealed; its
cases are judged against the sealed and verified cases of the whole lineage,
:mod:`wingopt.pipeline.rows`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import pyarrow as pa

from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import policy
from wingopt.pipeline import rows
from wingopt.pipeline import store
from wingopt.pipeline.definitions import Definitions, StageDef
from wingopt.errors import ConfigError, StaleError, TamperError, command
from wingopt.pipeline.seals import Seal
from wingopt.pipeline.sources import read_source


@dataclass(frozen=True)
class Sources:
    """Where a stage's inputs may come from (the runner builds it under the process lock)."""

    workspace: Path
    definitions: Definitions
    lock: lf.Lock
    states: dict
    external_dir: Path | None
    sha: Callable[[Path], str]
    #: the stage that reads (named in a lineage error's hint) and where its parent study
    #: is now, if it moved (``study.parent``; empty: where ``study.json`` records it)
    stage: str | None = None
    parent: str = ""

    @cached_property
    def sealed_fingerprints(self) -> dict[str, Seal]:
        """Fingerprint -> seal of this workspace's sealed tables (read once per stage run,
        however many source tables are checked)."""
        return policy.sealed_fingerprints(self.workspace, self.lock)

    @cached_property
    def lineage_rows(self) -> list[rows.StudyRows]:
        """The sealed, verified and partitioned cases of this study and of every study up
        its lineage (read once per stage run, only when a source or a partition needs them)."""
        declassifier = next((x.name for x in self.definitions.stages if x.declassifies), None)
        return rows.lineage_rows(self.workspace, declassifier, self.parent or None, self.stage)


def absent_optional(defs: Definitions, lock: lf.Lock, artifact: str) -> bool:
    """Whether ``artifact`` is an optional output (``OutputDef.optional``) that its
    producer's recorded run did not write: its consumers get None and no dep for it."""
    producer, local = artifact.split(".", 1)
    e = lock.stages.get(producer)
    return (defs.producer(artifact).output(local).optional and e is not None
            and all(o.artifact != artifact for o in e.outs))


def load_inputs(s: StageDef, src: Sources, overrides: dict[str, Path]):
    """Inputs, deps and seals of stage ``s``; every seal found for a file is checked. An
    optional input its producer did not write (``absent_optional``) arrives as None."""
    states, records = src.states, src.lock.outputs()
    unknown = sorted(set(overrides) - {i.split(".", 1)[1] for i in s.inputs})
    if unknown:
        raise ConfigError(f"stage '{s.name}' has no input named {', '.join(unknown)} "
                          f"(inputs: {', '.join(i.split('.', 1)[1] for i in s.inputs) or 'none'})")
    ext = src.external_dir
    inputs, deps, seals = {}, [], []
    for a in s.inputs:
        local = a.split(".", 1)[1]
        kind = src.definitions.producer(a).output(local).kind
        if local not in overrides and ext is None and absent_optional(src.definitions, src.lock, a):
            inputs[local] = None
            continue
        if local in overrides:
            obj, found, dep = _read_handed(src, Path(overrides[local]), kind, a, records)
        elif ext is not None:
            obj, found, dep = _read_source(src, ext, local, records)
        else:
            obj, found, dep = _read_recorded(src, a, kind, records, states)
        policy.check_inputs(s, found, src.lock, states, handed=local in overrides)
        if ext is not None and local not in overrides and isinstance(obj, pa.Table):
            policy.check_source_cases(local, obj, src.lineage_rows)
        if not isinstance(obj, pa.Table if kind == "table" else dict):
            raise ConfigError(f"input '{local}' of stage '{s.name}' must be a {kind}")
        inputs[local] = obj
        deps.append(dep)
        seals.extend(found)
    paths = [d.path for d in deps]
    if len(set(paths)) != len(paths):
        raise ConfigError(f"stage '{s.name}': the same file was given for two inputs")
    return inputs, deps, seals


def _run_first(src: Sources, producer: str) -> str:
    """What to do about a missing or stale input of ``producer``: run it first, or, where
    a seal freezes it (that command would be refused), say so and point to a new study."""
    from wingopt.errors import SealError

    try:
        policy.refuse_rerun(src.definitions.get(producer), src.definitions, src.workspace, src.lock)
    except SealError as exc:
        return f"it cannot be remade in this study ({exc})"
    return f"run `{command('run ' + producer, src.workspace)}` first"


def _read_recorded(src: Sources, a: str, kind: str, records, states):
    producer = a.split(".", 1)[0]
    st = states[producer]
    first = _run_first(src, producer)
    if st.state == "missing":
        raise StaleError(f"input {a} does not exist yet: {first}")
    if st.state == "unrecorded":
        raise StaleError(f"input {a} is not recorded in the lock ({st.reason}): {first}")
    if st.state == "tampered":
        raise TamperError(f"input {a} cannot be used: stage '{producer}' {st.reason}")
    if st.state == "stale":
        raise StaleError(f"input {a} is stale ({st.reason}): {first}")
    _, rec = records[a]
    path = src.workspace / rec.path
    obj, embedded, content = store.read_artifact(path, kind)
    if src.sha(path) != rec.sha256 or content != rec.content_hash:
        raise TamperError(f"input {rec.path} changed while being read")
    if embedded is None or embedded.as_meta() != rec.as_seal().as_meta():
        raise TamperError(f"input {rec.path}: the seal in the file differs from the lock's record")
    return obj, [rec.as_seal()], lf.Dep(path=rec.path, sha256=rec.sha256, size=rec.size,
                                        content_hash=rec.content_hash, artifact=a)


def _matches(records, sha: str, content: str | None) -> list[lf.Out]:
    return [o for _, o in records.values() if o.sha256 == sha or (content is not None and o.content_hash == content)]


def _read_handed(src: Sources, path: Path, kind: str, a: str, records):
    """A file handed by path. It must be one of this workspace's recorded artifacts (same
    bytes or same content): an embedded seal alone could be forged, so it may only add
    restrictions. Every seal that speaks for the file is checked, and it must be the
    declared artifact."""
    if not path.is_file():
        raise ConfigError(f"input file not found: {path}")
    sha = src.sha(path)
    by_sha = _matches(records, sha, None)
    # a recognised file is read as what it is, so its seal is judged before its kind
    obj, embedded, content = store.read_artifact(path, by_sha[0].kind if by_sha else kind)
    known = _matches(records, sha, content)
    found = [o.as_seal() for o in known] + ([embedded] if embedded is not None else [])
    if not known:
        policy.refuse_unrecorded(path, embedded)
    others = sorted({x.artifact for x in found} - {a})
    if others and not any(x.seal != "open" for x in found):
        raise ConfigError(f"input {path} is {others[0]}, not {a}")
    try:
        rel = path.resolve().relative_to(src.workspace.resolve()).as_posix()
    except ValueError:
        rel = path.resolve().as_posix()
    return obj, found, lf.Dep(path=rel, sha256=sha, size=path.stat().st_size, content_hash=content, artifact=a)


def _read_source(src: Sources, folder: Path, local: str, records):
    """An external solver's table: open, labels ``all``, unless its bytes, content,
    embedded seal or any float column says it holds something this study has sealed."""
    table, path, embedded = read_source(folder, local)
    sha = src.sha(path)
    content = store.table_content_hash(table)
    found = policy.source_seals(local, table, _matches(records, sha, content), embedded, src.sealed_fingerprints)
    return table, found, lf.Dep(path=path.as_posix(), sha256=sha, size=path.stat().st_size,
                                content_hash=content, artifact=f"source:{local}")
