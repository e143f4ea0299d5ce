"""Loading a stage's inputs, and judging every seal that speaks for each of them.

An input arrives in one of three ways: recorded in the lock (the file's embedded seal
must equal the record), handed by path (every lock record with its sha256 or content
hash, and its embedded seal, are checked, and it must be the declared artifact), or from
an external source folder (open solver output unless it matches something sealed).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pyarrow as pa

from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import store
from wingopt.pipeline.definitions import Definitions, StageDef
from wingopt.pipeline.errors import ConfigError, SealError, StaleError, TamperError
from wingopt.pipeline.seals import EXTERNAL_RESULTS, RULE_UNRECORDED, RULE_UNSEAL, Reader, Seal, check_read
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

    @cached_property
    def sealed_fingerprints(self) -> dict[str, Seal]:
        """Fingerprint -> seal, for every float column of this workspace's sealed tables
        (read once per stage run, however many source tables are checked)."""
        out = {}
        for _, rec in self.lock.outputs().values():
            path = self.workspace / rec.path
            if rec.seal != "open" and rec.kind == "table" and path.is_file():
                table, _, _ = store.read_table(path)
                for fp in column_fingerprints(table.drop_columns([c for c in table.column_names if c == "case_id"])).values():
                    out[fp] = rec.as_seal()
        return out


def load_inputs(s: StageDef, src: Sources, overrides: dict[str, Path]):
    """Inputs, deps and seals of stage ``s``; every seal found for a file is checked."""
    states, records = src.states, src.lock.outputs()
    recorded_ok = {a for a, (prod, _) in records.items() if states.get(prod) and states[prod].state == "done"}
    external = {a for a, (_, o) in records.items() if o.seal == EXTERNAL_RESULTS}
    reader = Reader(stage=s.name, reads_labels=tuple(s.reads_labels), unseals=tuple(s.unseals),
                    input_artifacts=tuple(s.inputs))
    unknown = sorted(set(overrides) - {i.split(".", 1)[1] for i in s.inputs})
    if unknown:
        raise ConfigError(f"stage '{s.name}' has no input named {', '.join(unknown)} "
                          f"(inputs: {', '.join(i.split('.', 1)[1] for i in s.inputs) or 'none'})")
    ext = src.external_dir
    inputs, deps, seals = {}, [], []
    for a in s.inputs:
        local = a.split(".", 1)[1]
        kind = src.definitions.producer(a).output(local).kind
        if local in overrides:
            obj, found, dep = _read_handed(src, Path(overrides[local]), kind, a, records)
        elif ext is not None:
            obj, found, dep = _read_source(src, ext, local, records)
        else:
            obj, found, dep = _read_recorded(src, a, kind, records, states)
        for seal in found:
            check_read(reader, seal, recorded_ok, external)
        if local in overrides and s.unseals:  # after the seals, so a forbidden file is refused by its own rule
            raise SealError(RULE_UNSEAL, f"stage '{s.name}' unseals sealed labels, so it reads every input from the "
                                         "lock (--input is refused): the labels judge the recorded model and "
                                         "calibration, not handed files")
        if not isinstance(obj, pa.Table if kind == "table" else dict):
            raise ConfigError(f"input '{local}' of stage '{s.name}' must be a {kind}")
        inputs[local] = obj
        deps.append(dep)
        seals.extend(found)
    paths = [d.path for d in deps]
    if len(set(paths)) != len(paths):
        raise ConfigError(f"stage '{s.name}': the same file was given for two inputs")
    return inputs, deps, seals


def _read_recorded(src: Sources, a: str, kind: str, records, states):
    producer = a.split(".", 1)[0]
    st = states[producer]
    if st.state == "missing":
        raise StaleError(f"input {a} does not exist yet: run `wingopt run {producer}` first")
    if st.state == "tampered":
        raise TamperError(f"input {a} cannot be used: stage '{producer}' {st.reason}")
    if st.state == "stale":
        raise StaleError(f"input {a} is stale ({st.reason}): run `wingopt run {producer}` first")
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
        if embedded is not None:  # a sealed copy is refused by its seal's own rule first
            _refuse_if_sealed(embedded)
        raise SealError(RULE_UNRECORDED, f"input {path} is not an artifact recorded in this workspace; "
                                          "external data enters a study through `ingest` only")
    others = sorted({x.artifact for x in found} - {a})
    if others and not any(x.seal != "open" for x in found):
        raise ConfigError(f"input {path} is {others[0]}, not {a}")
    try:
        rel = path.resolve().relative_to(src.workspace.resolve()).as_posix()
    except ValueError:
        rel = path.resolve().as_posix()
    return obj, found, lf.Dep(path=rel, sha256=sha, size=path.stat().st_size, content_hash=content, artifact=a)


def _refuse_if_sealed(seal: Seal) -> None:
    if seal.seal != "open":
        check_read(Reader(stage="(handed file)", reads_labels=(), unseals=(), input_artifacts=()), seal, (), ())


def _read_source(src: Sources, folder: Path, local: str, records):
    """An external solver's table: open, labels ``all``, unless its bytes, content,
    embedded seal or any float column says it holds something this study has sealed."""
    table, path, embedded = read_source(folder, local)
    sha = src.sha(path)
    content = store.table_content_hash(table)
    found = [Seal(artifact=f"source:{local}", labels=("all",))]
    found += [o.as_seal() for o in _matches(records, sha, content)]
    if embedded is not None:
        found.append(embedded)
    sealed = src.sealed_fingerprints
    found += [sealed[fp] for fp in column_fingerprints(table).values() if fp in sealed]
    return table, found, lf.Dep(path=path.as_posix(), sha256=sha, size=path.stat().st_size,
                                content_hash=content, artifact=f"source:{local}")


def column_fingerprints(table: pa.Table) -> dict[str, str]:
    """Order-free hash of each float column's values: it survives reordered rows and
    columns, added columns and a CSV round trip (not dropped or altered rows)."""
    out = {}
    for name, col in zip(table.column_names, table.columns):
        if pa.types.is_floating(col.type) and len(col) and not col.null_count:
            v = np.sort(np.asarray(col.to_numpy(), dtype="<f8"))
            out[name] = hashlib.sha256(np.where(v == 0.0, 0.0, v).tobytes()).hexdigest()
    return out
