"""Stage state: whether each stage's recorded result is ``done``, ``stale``, ``missing``,
``unrecorded`` (files on disk, no lock entry) or ``tampered``, judged from the lock, the
files on disk, the definitions and the study's settings; and ``lock check``, which
re-hashes every recorded artifact and, with ``--against``, compares each with a reference
lock's record (content hash and seal), refusing a reference that does not record them all.

The lock is an index, not evidence: every judgement recomputes from the files. A recorded
output is good only if it is a file of this workspace (no link on the way), its bytes
(sha256), its content hash (recomputed from the file), its embedded seal and its embedded
run digest (``lockfile.run_digest``: the entry's parameters and deps) all match the lock;
a dep on a recorded output must name that output's content. Editing any field of an entry
therefore shows as ``tampered``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from wingopt import __version__
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import store
from wingopt.pipeline.definitions import Definitions, StageDef
from wingopt.pipeline.presets import Preset
from wingopt.errors import LockfileError, PipelineError
from wingopt.pipeline.hashing import params_hash, sha256_file
from wingopt.pipeline.inputs import absent_optional
from wingopt.pipeline.outputs import on_disk

#: Why a recorded output no longer matches the lock, as ``states`` and ``check`` say it.
_STATE_REASONS = {"missing": "output {} is missing", "modified": "output {} was modified after it was recorded",
                  "seal": "the lock's seal of {} differs from the file's",
                  "link": "output {} is reached through a symbolic link (or lies outside the workspace)",
                  "content": "the lock's content hash of {} is not the file's",
                  "run": "the lock entry's parameters or inputs are not those {} was made from"}
_CHECK_REASONS = {"missing": "missing (recorded by stage '{}')",
                  "link": "reached through a symbolic link or outside the workspace, not a file of it (stage '{}')",
                  "modified": "sha256 differs from the lock (stage '{}')",
                  "seal": "the seal recorded in the lock differs from the file's (stage '{}')",
                  "content": "the content hash recorded in the lock differs from the file's (stage '{}')",
                  "run": "made from other parameters or inputs than the lock entry of stage '{}' records"}


@dataclass
class StageState:
    name: str
    state: str  # done | stale | missing | unrecorded | tampered
    reason: str = ""
    entry: lf.Entry | None = None


@dataclass
class Comparison:
    """What ``lock check --against`` compared: the artifacts both locks record
    (``compared``), those of this workspace the reference does not record (``absent``),
    and every problem found."""

    compared: list[str]
    absent: list[str]
    problems: list[str]


def _seal_text(meta: dict | None) -> str:
    if meta is None:
        return "none"
    return (f"{meta['seal']}, labels [{', '.join(meta['labels'])}], unseal {meta['unseal'] or '-'}, "
            f"ancestry [{', '.join(meta['ancestry'])}]")


class StageStates:
    """Judges the stages of one workspace under one preset. File hashes are memoised on
    (inode, size, mtime) for the life of the object (one command)."""

    def __init__(self, workspace: Path, definitions: Definitions, preset: Preset):
        self.workspace = Path(workspace)
        self.definitions = definitions
        self.preset = preset
        self._memo: dict[tuple, object] = {}

    # ---------------------------------------------------------------- settings

    def params(self, stage: StageDef) -> dict:
        """The hashed parameter sections of ``stage``."""
        return {s: self.preset.section(s) for s in stage.params}

    def resources(self, stage: StageDef) -> dict:
        """The execution sections of ``stage`` (recorded, not hashed)."""
        return {s: self.preset.section(s) for s in stage.resources}

    def external_dir(self, stage: StageDef) -> Path | None:
        """The external source folder ``stage`` reads instead of its inputs, if one is set."""
        if not stage.external_source:
            return None
        section, key = stage.external_source.split(".")
        value = self.preset.section(section).get(key)
        return Path(value).expanduser().resolve() if value else None

    def input_ids(self, stage: StageDef, lock: lf.Lock | None = None) -> list[str]:
        """Declared inputs, or ``source:`` ids when the stage reads an external folder; with
        ``lock``, less the optional inputs that their producer's recorded run did not write."""
        if self.external_dir(stage) is not None:
            return [f"source:{i.split('.', 1)[1]}" for i in stage.inputs]
        if lock is None:
            return list(stage.inputs)
        return [a for a in stage.inputs if not absent_optional(self.definitions, lock, a)]

    def needed(self) -> list[StageDef]:
        """Stages ``run all`` runs: all of them, except a stage whose every consumer reads
        an external source instead (``generate`` when ``ingest.source`` is set)."""
        stages = self.definitions.stages
        need: set[str] = set()
        for s in reversed(stages):
            prefix = s.name + "."
            consumers = [t for t in stages if any(i.startswith(prefix) for i in t.inputs)]
            if not consumers or any(t.name in need and any(i.startswith(prefix) for i in self.input_ids(t))
                                    for t in consumers):
                need.add(s.name)
        return [s for s in stages if s.name in need]

    def upstream(self, stage: StageDef, handed: Iterable[str] = ()) -> list[StageDef]:
        """The stages whose outputs ``stage`` reads, directly or through others, in order;
        inputs ``handed`` by path and external sources need no stage."""
        handed = set(handed)
        todo = [a for a in self.input_ids(stage) if not a.startswith("source:") and a.split(".", 1)[1] not in handed]
        want: set[str] = set()
        while todo:
            producer = todo.pop().split(".", 1)[0]
            if producer not in want:
                want.add(producer)
                todo += [a for a in self.input_ids(self.definitions.get(producer)) if not a.startswith("source:")]
        return [s for s in self.definitions.stages if s.name in want]

    # ------------------------------------------------------------------- files

    def sha(self, path: Path) -> str:
        """sha256 of a file, memoised on (inode, size, mtime)."""
        st = path.stat()
        key = (str(path), st.st_ino, st.st_size, st.st_mtime_ns)
        if key not in self._memo:
            self._memo[key] = sha256_file(path)
        return self._memo[key]

    def _seal_matches(self, path: Path, o: lf.Out) -> bool:
        key = ("seal", o.sha256, json.dumps(o.as_seal().as_meta(), sort_keys=True))
        if key not in self._memo:
            embedded = store.read_seal(path, o.kind)
            self._memo[key] = embedded is not None and embedded.as_meta() == o.as_seal().as_meta()
        return self._memo[key]

    def content(self, path: Path, kind: str) -> str | None:
        """The content hash recomputed from the file (None if it cannot be read), memoised
        on (inode, size, mtime)."""
        st = path.stat()
        key = ("content", str(path), st.st_ino, st.st_size, st.st_mtime_ns)
        if key not in self._memo:
            try:
                self._memo[key] = store.read_artifact(path, kind)[2]
            except PipelineError:
                self._memo[key] = None
        return self._memo[key]

    def out_problem(self, o: lf.Out, entry: lf.Entry | None = None) -> str | None:
        """``missing``, ``link``, ``modified``, ``seal``, ``content`` or ``run`` when a recorded
        output no longer matches the lock (its file, a file of this workspace, its bytes, its
        embedded seal, its recomputed content hash, the run digest of its ``entry``); None
        when it does."""
        p = self.workspace / o.path
        if not p.is_file():
            return "missing"
        if store.linked(self.workspace, o.path):
            return "link"
        if p.stat().st_size != o.size or self.sha(p) != o.sha256:
            return "modified"
        if not self._seal_matches(p, o):
            return "seal"
        if self.content(p, o.kind) != o.content_hash:
            return "content"
        run = store.read_run(p, o.kind)
        if entry is not None and run is not None and run != lf.entry_digest(entry):
            return "run"  # (an artifact of an older wingopt has no digest)
        return None

    # ------------------------------------------------------------------ states

    def states(self, lock: lf.Lock | None = None) -> dict[str, StageState]:
        """Every stage's state, in definition order (a stage is done only if its upstream is)."""
        lock = lock if lock is not None else lf.load(self.workspace)
        out: dict[str, StageState] = {}
        records = lock.outputs()
        for s in self.definitions.stages:
            out[s.name] = self._state(s, lock, records, out)
        return out

    def _state(self, s: StageDef, lock: lf.Lock, records, known: dict[str, StageState]) -> StageState:
        e = lock.stages.get(s.name)
        if e is None:
            files = on_disk(self.workspace, s)
            if not files:
                return StageState(s.name, "missing", "never run")
            why = ("the lockfile is missing" if not (self.workspace / lf.LOCK_NAME).is_file() else
                   "a run killed while writing, or an edited lock")
            return StageState(s.name, "unrecorded", f"{len(files)} artifact file(s) on disk but no lock entry ({why})")
        for o in e.outs:
            problem = self.out_problem(o, e)
            if problem:
                return StageState(s.name, "tampered", _STATE_REASONS[problem].format(o.path), e)
        if e.definition_hash != s.definition_hash():
            return StageState(s.name, "stale", "its definition in stages.toml changed", e)
        if e.package_version != __version__:
            return StageState(s.name, "stale", f"wingopt {e.package_version} made it; this is {__version__}", e)
        params = self.params(s)
        if params_hash(params) != e.params_hash:
            changed = sorted(f"{sec}.{k}" for sec, vals in params.items() for k, v in vals.items()
                             if e.params.get(sec, {}).get(k, object()) != v)
            return StageState(s.name, "stale", "parameters changed: " + (", ".join(changed) or "sections"), e)
        wanted = self.input_ids(s, lock)
        deps = {d.artifact: d for d in e.deps}
        if sorted(deps) != sorted(wanted):
            return StageState(s.name, "stale", "its inputs changed: " + ", ".join(sorted(set(wanted) ^ set(deps))), e)
        return self._deps_state(s, e, wanted, deps, records, known)

    def _deps_state(self, s: StageDef, e: lf.Entry, wanted, deps, records, known) -> StageState:
        ext = self.external_dir(s)
        for a in wanted:
            d = deps[a]
            if a.startswith("source:"):
                p = Path(d.path)
                if not p.is_file() or self.sha(p) != d.sha256:
                    return StageState(s.name, "stale", f"source file {d.path} changed", e)
                if ext is not None and p.parent != ext:
                    return StageState(s.name, "stale", f"source folder changed to {ext}", e)
                continue
            producer = a.split(".", 1)[0]
            up = known.get(producer)
            if up is None or up.state != "done":
                return StageState(s.name, "stale", f"upstream stage '{producer}' is "
                                  f"{up.state if up else 'missing'}", e)
            rec = records.get(a)
            if rec is not None and rec[1].sha256 == d.sha256 and rec[1].content_hash != d.content_hash:
                return StageState(s.name, "tampered", f"its lock entry records input {a} with the bytes of "
                                  f"{rec[1].path} but another content hash", e)
            if rec is None or rec[1].content_hash != d.content_hash:
                return StageState(s.name, "stale", f"input {a} changed since this stage ran", e)
        return StageState(s.name, "done", "", e)

    # ------------------------------------------------------------------ checks

    def check(self, against: Path | None = None, partial: bool = False) -> list[str]:
        """Problems found re-hashing every recorded artifact: its bytes, its recomputed
        content hash, its embedded seal and run digest, and every dep that names the bytes
        of a recorded output with another content; with ``against`` (another lockfile),
        every problem :meth:`compare` finds as well. Empty when all is well."""
        if against is not None:
            other = lf.load_file(Path(against))  # an unreadable reference: a one-line error first
        if not (self.workspace / lf.LOCK_NAME).is_file():
            raise LockfileError(f"nothing to check: no lockfile in {self.workspace}")
        lock = lf.read(self.workspace)  # any schema: the check only reads (and is migrate's first step)
        problems = []
        for name, e in lock.stages.items():
            for o in e.outs:
                problem = self.out_problem(o, e)
                if problem:
                    problems.append(f"{o.path}: " + _CHECK_REASONS[problem].format(name))
        outs = {o.artifact: o for e in lock.stages.values() for o in e.outs}
        for name, e in lock.stages.items():
            for d in e.deps:
                o = outs.get(d.artifact)
                if o is not None and d.sha256 == o.sha256 and d.content_hash != o.content_hash:
                    problems.append(f"{name}: its dep {d.artifact} records the bytes of {o.path} with another "
                                    "content hash")
        if against is not None:
            problems += self._compare(lock, other, str(against), partial).problems
        return problems

    def compare(self, against: Path, partial: bool = False) -> "Comparison":
        """This workspace's artifacts compared with another lockfile's records (``lock check
        --against``). Each artifact both record must have, recomputed from its file, the
        reference's content hash, and its seal (class, label tags, unseal policy, ancestry)
        must be the reference's both in this lock and embedded in the file. A reference
        vouches only for what it records: an artifact of this workspace that it does not
        record is a problem, unless ``partial`` (then only the common ones are compared,
        and :class:`Comparison` says which). An artifact it records that this workspace
        lacks is always a problem."""
        other = lf.load_file(Path(against))
        return self._compare(lf.read(self.workspace), other, str(against), partial)

    def _compare(self, lock: lf.Lock, other: lf.Lock, name: str, partial: bool) -> "Comparison":
        mine, theirs = lock.outputs(), other.outputs()
        problems = []
        if not theirs:
            problems.append(f"{name} records no artifact: it vouches for nothing")
        absent = sorted(set(mine) - set(theirs))
        if absent and not partial:
            problems += [f"{a}: recorded in this workspace but not in {name}, which therefore does not vouch for it "
                         "(`--partial` compares only the artifacts both record)" for a in absent]
        problems += [f"{a}: in {name} but not in this workspace" for a in sorted(set(theirs) - set(mine))]
        common = sorted(set(mine) & set(theirs))
        for a in common:
            o, ref = mine[a][1], theirs[a][1]
            p = self.workspace / o.path
            actual = self.content(p, o.kind) if p.is_file() else None
            if actual != ref.content_hash:
                problems.append(f"{a}: content hash {(actual or 'unreadable')[:12]} (recomputed from {o.path}) "
                                f"differs from {ref.content_hash[:12]} in {name}")
            want = ref.as_seal().as_meta()
            fields = [f for f in ("seal", "labels", "unseal", "ancestry") if o.as_seal().as_meta()[f] != want[f]]
            if o.kind != ref.kind:
                fields.insert(0, "kind")
            if fields:
                problems.append(f"{a}: its lock record's {', '.join(fields)} differ(s) from {name} "
                                f"({_seal_text(o.as_seal().as_meta())} here, {_seal_text(want)} there)")
            embedded = store.read_seal(p, o.kind) if p.is_file() and not store.linked(self.workspace, o.path) \
                else None
            got = embedded.as_meta() if embedded is not None else None
            if got != want:
                problems.append(f"{a}: the seal embedded in {o.path} ({_seal_text(got)}) differs from {name}'s "
                                f"record ({_seal_text(want)})")
        return Comparison(compared=common, absent=absent, problems=problems)

    def metrics(self) -> dict:
        """Every recorded stage's ``metrics`` JSON, by stage."""
        lock = lf.load(self.workspace)
        out = {}
        for name, e in lock.stages.items():
            for o in e.outs:
                if o.kind == "json" and o.artifact.endswith(".metrics") and (self.workspace / o.path).is_file():
                    out[name], _, _ = store.read_json(self.workspace / o.path)
        return out
