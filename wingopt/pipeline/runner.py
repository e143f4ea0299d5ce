"""The runner: loads a stage's declared inputs, checks them, calls the pure stage
function, saves and records its outputs. Stage code never touches files.

Workspace layout::

    wingopt.lock             the lockfile (lockfile.py)
    study.json               preset and --set overrides of this study
    artifacts/<stage>/...    outputs, one file per declared output
    cache/<stage>/<hash>/    resumable chunks of a running stage (removed when it ends)
    .wingopt-process         process lock (proclock.py)
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from wingopt import __version__
from wingopt.pipeline import ledger as unseal_ledger
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import store
from wingopt.pipeline.definitions import (DEFAULT_PRESET, Definitions, Preset, StageDef, is_preset_file, load_definitions,
                                          load_preset, merge_overrides)
from wingopt.pipeline.errors import ConfigError, LockfileError, PipelineError, SealError, TamperError
from wingopt.pipeline.executor import Executor
from wingopt.pipeline.hashing import canonical_json, params_hash, sha256_file
from wingopt.pipeline.contract import ChunkCache, Context, call_stage
from wingopt.pipeline.inputs import Sources, load_inputs
from wingopt.pipeline.proclock import WorkspaceLock
from wingopt.pipeline.seals import (EXTERNAL_RESULTS, FROZEN, RULE_AFTER_FREEZE, RULE_AFTER_TEST, RULE_AFTER_VERIFY,
                                   RULE_NEW_SEED, SEALED_LABELS, Seal)

STUDY_NAME = "study.json"
EXTENSION = {"table": ".parquet", "json": ".json"}

Progress = Callable[[str, int, int], None]


UNSEAL_LEDGER = unseal_ledger.FILENAME


def _utc(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int(t * 1000) % 1000:03d}Z"


@dataclass
class StageState:
    name: str
    state: str  # done | stale | missing | tampered
    reason: str = ""
    entry: lf.Entry | None = None


@dataclass
class RunResult:
    stage: str
    ran: bool
    message: str
    seconds: float = 0.0
    outputs: list[str] = field(default_factory=list)


def read_study(workspace: Path) -> dict:
    """``study.json`` of a workspace (``{}`` when there is none); a damaged one is refused."""
    path = Path(workspace) / STUDY_NAME
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        data = None
    ok = isinstance(data, dict) and isinstance(data.get("preset", ""), str) and \
        isinstance(data.get("overrides", []), list) and all(isinstance(x, str) for x in data.get("overrides", [])) \
        and isinstance(data.get("lineage") or {}, dict)
    if not ok:
        raise ConfigError(f"{path} is not a valid study record; delete it or pass --preset")
    return data


def start_study(workspace: Path, preset: str | None = None, overrides: Iterable[str] | None = None,
                parent: Path | None = None, clock: Callable[[], float] = time.time) -> dict:
    """Begin a new study (a new lineage) in an empty ``workspace``; returns its record.

    With ``parent``, the new study starts from the parent's preset and overrides (those
    given here win) and records where it came from. If the parent has spent its sealed
    test labels or frozen or verified designs, the new study must use another
    ``study.seed``: the same seed would reproduce the same, already-seen test labels.
    """
    ws = Path(workspace)
    if ws.exists() and (not ws.is_dir() or any(ws.iterdir())):
        raise ConfigError(f"{ws} is not an empty folder: a new study needs a fresh workspace")
    parent_record, base = None, []
    if parent is not None:
        if not (Path(parent) / lf.LOCK_NAME).is_file():
            raise ConfigError(f"--from {parent}: no study there (no {lf.LOCK_NAME})")
        old = Runner(Path(parent))
        preset = preset or old.preset_name
        base = old.overrides if preset == old.preset_name else []
        spent = sorted(set(old.test_label_readers()) | set(old.sealed_writers(FROZEN)) |
                       set(old.sealed_writers(EXTERNAL_RESULTS)))
        parent_record = {"workspace": str(Path(parent).resolve()), "lineage": (old.lineage or {}).get("id"),
                         "lock_sha256": sha256_file(Path(parent) / lf.LOCK_NAME),
                         "seed": old.preset.study.seed, "spent_by": spent}
    preset = absolute_preset(preset) or DEFAULT_PRESET
    merged = merge_overrides(base, overrides or [])
    settings = load_preset(preset, merged)  # refuses bad settings before anything is written
    if parent_record and parent_record["spent_by"] and settings.study.seed == parent_record["seed"]:
        raise SealError(RULE_NEW_SEED, f"the new study has the seed {settings.study.seed} of {parent}, whose test "
                                       f"labels or designs {', '.join(parent_record['spent_by'])} have used; the "
                                       "same seed reproduces the same test labels: pass --set study.seed=<new>")
    record = {"preset": preset, "overrides": merged,
              "lineage": new_lineage(preset, merged, parent_record, clock())}
    ws.mkdir(parents=True, exist_ok=True)
    store.write_text_atomic(ws / STUDY_NAME, canonical_json(record))
    return record


def absolute_preset(preset: str | None) -> str | None:
    """A preset file given by path is recorded by its absolute path (the study does not
    depend on the directory it is run from); shipped presets by name."""
    if preset and is_preset_file(preset):
        return str(Path(preset).expanduser().resolve())
    return preset


def new_lineage(preset: str, overrides: list[str], parent: dict | None, now: float) -> dict:
    """A lineage record: an id from the settings, the parent and the time of creation."""
    created = _utc(now)
    ident = params_hash({"preset": preset, "overrides": overrides, "parent": parent, "created": created})[:16]
    return {"id": ident, "created": created, "parent": parent}


class Runner:
    """Runs and inspects the stages of one workspace.

    ``preset``/``overrides``: None uses the study's recorded settings (``study.json``;
    the default preset for a new workspace). A run given either records both.
    """

    def __init__(self, workspace: Path, preset: str | None = None, overrides: Iterable[str] | None = None,
                 definitions: Definitions | None = None, progress: Progress | None = None,
                 log: Callable[[str], None] | None = None, clock: Callable[[], float] = time.time):
        self.workspace = Path(workspace)
        self.definitions = definitions or load_definitions()
        recorded = self._recorded_study()
        self.explicit = preset is not None or overrides is not None
        self.preset_name = absolute_preset(preset) or recorded.get("preset", DEFAULT_PRESET)
        base = [] if preset is not None else list(recorded.get("overrides", []))
        self.overrides = merge_overrides(base, [self._absolute_source(o) for o in overrides or []])
        self.preset: Preset = load_preset(self.preset_name, self.overrides)
        self.progress = progress or (lambda task, done, total: None)
        self.log = log or (lambda message: None)
        self.clock = clock
        self._memo: dict[tuple, object] = {}

    # ------------------------------------------------------------------ settings

    def _absolute_source(self, item: str) -> str:
        """``--set`` of an external-source folder, made absolute so the study does not
        depend on the directory it is run from."""
        key, _, value = item.partition("=")
        sources = {s.external_source for s in self.definitions.stages if s.external_source}
        if key.strip() in sources and value:
            return f"{key.strip()}={Path(value).expanduser().resolve()}"
        return item

    def _recorded_study(self) -> dict:
        if self.workspace.exists() and not self.workspace.is_dir():
            raise ConfigError(f"workspace {self.workspace} is a file, not a folder")
        return read_study(self.workspace)

    def _record_study(self) -> None:
        """Write the study's settings; its lineage is kept, or begun on a first record."""
        lineage = read_study(self.workspace).get("lineage") or new_lineage(self.preset_name, self.overrides, None,
                                                                          self.clock())
        text = canonical_json({"preset": self.preset_name, "overrides": self.overrides, "lineage": lineage})
        path = self.workspace / STUDY_NAME
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            store.write_text_atomic(path, text)

    @property
    def lineage(self) -> dict | None:
        """The study's lineage record (``id``, ``created``, ``parent``), if any."""
        return self._recorded_study().get("lineage")

    def params(self, stage: StageDef) -> dict:
        return {s: self.preset.section(s) for s in stage.params}

    def resources(self, stage: StageDef) -> dict:
        return {s: self.preset.section(s) for s in stage.resources}

    def _external_dir(self, stage: StageDef) -> Path | None:
        if not stage.external_source:
            return None
        section, key = stage.external_source.split(".")
        value = self.preset.section(section).get(key)
        return Path(value).expanduser().resolve() if value else None

    def input_ids(self, stage: StageDef) -> list[str]:
        """Declared inputs, or ``source:`` ids when the stage reads an external folder."""
        if self._external_dir(stage) is not None:
            return [f"source:{i.split('.', 1)[1]}" for i in stage.inputs]
        return list(stage.inputs)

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

    # -------------------------------------------------------------------- state

    def _seal_matches(self, path: Path, o: lf.Out) -> bool:
        key = ("seal", o.sha256, json.dumps(o.as_seal().as_meta(), sort_keys=True))
        if key not in self._memo:
            embedded = store.read_seal(path, o.kind)
            self._memo[key] = embedded is not None and embedded.as_meta() == o.as_seal().as_meta()
        return self._memo[key]

    def _sha(self, path: Path) -> str:
        """sha256 of a file, memoised on (inode, size, mtime) within this runner."""
        st = path.stat()
        key = (str(path), st.st_ino, st.st_size, st.st_mtime_ns)
        if key not in self._memo:
            self._memo[key] = sha256_file(path)
        return self._memo[key]

    def _out_problem(self, o: lf.Out) -> str | None:
        """``missing``, ``modified`` or ``seal`` when a recorded output no longer matches
        the lock (its file, its bytes, its embedded seal); None when it does."""
        p = self.workspace / o.path
        if not p.is_file():
            return "missing"
        if p.stat().st_size != o.size or self._sha(p) != o.sha256:
            return "modified"
        if not self._seal_matches(p, o):
            return "seal"
        return None

    def _path(self, stage: str, output) -> Path:
        return self.workspace / "artifacts" / stage / f"{output.name}{EXTENSION[output.kind]}"

    def states(self, lock: lf.Lock | None = None) -> dict[str, StageState]:
        lock = lock if lock is not None else lf.load(self.workspace)
        out: dict[str, StageState] = {}
        records = lock.outputs()
        for s in self.definitions.stages:
            out[s.name] = self._state(s, lock, records, out)
        return out

    def _state(self, s: StageDef, lock: lf.Lock, records, known: dict[str, StageState]) -> StageState:
        e = lock.stages.get(s.name)
        if e is None:
            return StageState(s.name, "missing", "never run")
        reasons = {"missing": "output {} is missing", "modified": "output {} was modified after it was recorded",
                   "seal": "the lock's seal of {} differs from the file's"}
        for o in e.outs:
            problem = self._out_problem(o)
            if problem:
                return StageState(s.name, "tampered", reasons[problem].format(o.path), e)
        if e.definition_hash != s.definition_hash():
            return StageState(s.name, "stale", "its definition in stages.toml changed", e)
        if e.package_version != __version__:
            return StageState(s.name, "stale", f"wingopt {e.package_version} made it; this is {__version__}", e)
        params = self.params(s)
        if params_hash(params) != e.params_hash:
            changed = sorted(f"{sec}.{k}" for sec, vals in params.items() for k, v in vals.items()
                             if e.params.get(sec, {}).get(k, object()) != v)
            return StageState(s.name, "stale", "parameters changed: " + (", ".join(changed) or "sections"), e)
        wanted = self.input_ids(s)
        deps = {d.artifact: d for d in e.deps}
        if sorted(deps) != sorted(wanted):
            return StageState(s.name, "stale", "its inputs changed: " + ", ".join(sorted(set(wanted) ^ set(deps))), e)
        ext = self._external_dir(s)
        for a in wanted:
            d = deps[a]
            if a.startswith("source:"):
                p = Path(d.path)
                if not p.is_file() or self._sha(p) != d.sha256:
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
            if rec is None or rec[1].content_hash != d.content_hash:
                return StageState(s.name, "stale", f"input {a} changed since this stage ran", e)
        return StageState(s.name, "done", "", e)

    # --------------------------------------------------------------------- runs

    def run_all(self) -> list[RunResult]:
        """Every needed stage in order, skipping those that are up to date. A tampered
        artifact stops it: redoing the stage would destroy the evidence, so that takes an
        explicit ``run <stage>``."""
        results = []
        with WorkspaceLock(self.workspace) as wl:
            self._begin(wl)
            needed = self.needed()
            names = {s.name for s in needed}
            tampered = [st for st in self.states().values() if st.state == "tampered" and st.name in names]
            if tampered:
                st = tampered[0]
                raise TamperError(f"stage '{st.name}': {st.reason}; `wingopt lock check` lists every mismatch, "
                                  f"`wingopt run {st.name}` redoes the stage")
            for s in needed:
                if self.states()[s.name].state == "done":
                    results.append(RunResult(s.name, False, "up to date"))
                    continue
                results.append(self._run(s, None))
            if self.explicit or not (self.workspace / STUDY_NAME).is_file():
                self._record_study()
        return results

    def run(self, name: str, input_paths: Mapping[str, Path] | None = None, force: bool = False) -> RunResult:
        """Run one stage; an up-to-date stage is skipped unless ``force`` or inputs are handed."""
        s = self.definitions.get(name)
        with WorkspaceLock(self.workspace) as wl:
            self._begin(wl)
            if not force and not input_paths and self.states()[s.name].state == "done":
                if self.explicit:
                    self._record_study()
                return RunResult(s.name, False, "up to date")
            return self._run(s, input_paths)

    def _begin(self, wl: WorkspaceLock) -> None:
        if wl.stale_record:
            self.log(f"removed a stale workspace lock of pid {wl.stale_record.get('pid', '?')} (its process is gone)")
        # temporary files of writes that a kill interrupted (we hold the workspace)
        for tmp in self.workspace.glob("**/.*.tmp"):
            tmp.unlink(missing_ok=True)

    def _run(self, s: StageDef, input_paths: Mapping[str, Path] | None) -> RunResult:
        lock = lf.load(self.workspace)
        self._refuse_after_verify(s, lock)
        self._refuse_after_test_evaluation(s, lock)
        params, resources = self.params(s), self.resources(s)
        phash = params_hash(params)
        started = self.clock()
        inputs, deps, seals = load_inputs(s, Sources(self.workspace, self.definitions, lock, self.states(lock),
                                                     self._external_dir(s), self._sha), dict(input_paths or {}))
        self._record_unseal(s, seals, deps)
        # chunks of another wingopt version are not reused: the code that made them differs
        cache = ChunkCache(self.workspace / "cache" / s.name / params_hash({"p": phash, "v": __version__})[:16])
        ex = self.preset.execution
        ctx = Context(stage=s.name, execution=ex, cache=cache,
                      executor=Executor(ex.executor, ex.workers, ex.dask_scheduler), progress=self.progress, log=self.log)
        outputs = call_stage(s, inputs, self.preset, ctx)
        seconds = self.clock() - started
        # The old entry goes first: a kill while outputs are replaced leaves the stage
        # missing, never an entry that points at half-replaced files.
        if s.name in lock.stages:
            lock = lf.Lock(stages={k: v for k, v in lock.stages.items() if k != s.name})
            lf.save(self.workspace, lock)
        outs = self._write_outputs(s, outputs, seals, started, seconds)
        entry = lf.Entry(stage=s.name, definition_hash=s.definition_hash(), params=params, params_hash=phash, resources=resources,
                         package_version=__version__, deps=sorted(deps, key=lambda d: d.path),
                         outs=sorted(outs, key=lambda o: o.path), started=_utc(started), finished=_utc(self.clock()))
        lf.save(self.workspace, lock.with_entry(entry))
        if self.explicit or not (self.workspace / STUDY_NAME).is_file():
            self._record_study()
        shutil.rmtree(self.workspace / "cache" / s.name, ignore_errors=True)  # this run's and older chunks
        return RunResult(s.name, True, f"done in {seconds:.1f} s", seconds, [o.path for o in outs])

    def _refuse_after_verify(self, s: StageDef, lock: lf.Lock) -> None:
        """Judged from the definitions and the files, not only the lock: editing or
        deleting a lock entry does not lift the freeze.

        After a stage has written external results (``verify``), nothing upstream of it
        may run, nor, once it is recorded in the lock, the stage itself; after a stage has
        written ``frozen`` artifacts (``freeze``), nothing upstream of it may run (it may
        itself, until verification).
        """
        for seal, rule, itself in ((EXTERNAL_RESULTS, RULE_AFTER_VERIFY, True), (FROZEN, RULE_AFTER_FREEZE, False)):
            for producer in self.sealed_writers(seal, lock):
                # the producer is refused once it is recorded; files without a lock entry
                # (a run killed while writing) let it finish: its inputs are frozen, so it
                # can only write the same results again
                again = itself and s.name == producer and producer in lock.stages
                if again or s.name in self.definitions.ancestors(producer):
                    what = ("external verification results" if seal == EXTERNAL_RESULTS else
                            "the frozen designs, bounds and certificate")
                    raise SealError(rule, f"stage '{s.name}' may not run again: '{producer}' has written {what} "
                                          "for this study; start a new study (`wingopt study new`) in a fresh "
                                          "workspace")

    def sealed_writers(self, seal: str, lock: lf.Lock | None = None) -> list[str]:
        """Stages with outputs of class ``seal`` that have written them here (a lock entry
        or any of the files)."""
        lock = lf.load(self.workspace) if lock is None else lock
        out = []
        for v in self.definitions.stages:
            outs = [o for o in v.outputs if o.seal == seal]
            if outs and (v.name in lock.stages or any(self._path(v.name, o).exists() for o in outs)):
                out.append(v.name)
        return out

    def _refuse_after_test_evaluation(self, s: StageDef, lock: lf.Lock) -> None:
        """Sealed test labels are used once. After a stage has unsealed labels whose policy
        is ``after:<stage>.<output>`` (``evaluate`` reading the ID-test and OOD labels once
        ``train.model`` is locked), nothing upstream of that stage may run again here: a
        retrained model or a retuned calibration judged on the same test labels would be
        test-set reuse. The stage itself may re-run: it reads its inputs from the lock only,
        and they cannot change."""
        for v in self.test_label_readers(lock):
            if s.name in self.definitions.ancestors(v):
                raise SealError(RULE_AFTER_TEST, f"stage '{s.name}' may not run again: '{v}' has read the sealed "
                                                 f"labels {', '.join(self.definitions.get(v).unseals)} of this study, "
                                                 "which judge its model and calibration once; a new model or "
                                                 "calibration needs a new study (a new study.seed) in a fresh "
                                                 "workspace")

    def test_label_readers(self, lock: lf.Lock | None = None) -> list[str]:
        """Stages that unseal labels ``after:`` a locked artifact and have been handed them
        here: judged from the unseal ledger, the lock and the files, so that deleting one
        of the three does not lift the freeze."""
        lock = lf.load(self.workspace) if lock is None else lock
        ledger = {e.stage for e in unseal_ledger.load(self.workspace).unsealed}
        return [v.name for v in self.definitions.stages if self.definitions.unsealed_after(v) and (
            v.name in ledger or v.name in lock.stages or any(self._path(v.name, o).exists() for o in v.outputs))]

    def _record_unseal(self, s: StageDef, seals: list[Seal], deps) -> None:
        """Before a stage is handed sealed labels, append to the ledger what it unseals and
        with which inputs: even a run that then fails has read them."""
        read = sorted({x.artifact for x in seals if x.seal == SEALED_LABELS and x.artifact in s.unseals})
        if not read:
            return
        hashes = {d.artifact: d.content_hash for d in deps}
        unseal_ledger.append(self.workspace, unseal_ledger.Entry(
            stage=s.name, at=_utc(self.clock()), unsealed={a: hashes[a] for a in read},
            after={a: hashes[a] for a in self.definitions.unsealed_after(s)}, inputs=dict(sorted(hashes.items()))))

    def _write_outputs(self, s: StageDef, outputs, in_seals: list[Seal], started: float, seconds: float):
        labels = sorted({t for x in in_seals for t in x.labels})
        ancestry = tuple(sorted({x.artifact for x in in_seals} | {a for x in in_seals for a in x.ancestry}))
        outs = []
        for o in s.outputs:
            seal = Seal(artifact=s.artifact(o.name), seal=o.seal,
                        labels=tuple(sorted(o.labels)) if o.labels is not None else tuple(labels),
                        unseal=o.unseal, ancestry=ancestry)
            path = self._path(s.name, o)
            obj = outputs[o.name]
            if o.kind == "table":
                content = store.write_table(obj, path, seal)
            else:
                if o.name == "metrics":
                    obj = dict(obj)
                    timing = dict(obj.get("timing", {}))
                    timing.update({"started": _utc(started), "seconds": round(seconds, 3)})
                    obj["timing"] = timing
                content = store.write_json(obj, path, seal)
            w = store.describe(path, content, self.workspace)
            outs.append(lf.Out(path=w.path, sha256=w.sha256, size=w.size, content_hash=w.content_hash,
                               artifact=seal.artifact, kind=o.kind, seal=seal.seal, labels=list(seal.labels),
                               unseal=seal.unseal, ancestry=list(seal.ancestry)))
        return outs

    # ------------------------------------------------------------------- checks

    def check(self, against: Path | None = None) -> list[str]:
        """Problems found re-hashing every recorded artifact (and comparing content hashes
        with another lockfile ``against``); empty when all is well."""
        if not (self.workspace / lf.LOCK_NAME).is_file():
            raise LockfileError(f"nothing to check: no lockfile in {self.workspace}")
        lock = lf.load(self.workspace)
        problems = []
        reasons = {"missing": "missing (recorded by stage '{}')", "modified": "sha256 differs from the lock (stage '{}')",
                   "seal": "the seal recorded in the lock differs from the file's (stage '{}')"}
        for name, e in lock.stages.items():
            for o in e.outs:
                problem = self._out_problem(o)
                if problem:
                    problems.append(f"{o.path}: " + reasons[problem].format(name))
        if against is not None:
            other = lf.load_file(Path(against))
            mine = lock.outputs()
            for a, (_, o) in sorted(other.outputs().items()):
                if a not in mine:
                    problems.append(f"{a}: in {against} but not in this workspace")
                elif mine[a][1].content_hash != o.content_hash:
                    problems.append(f"{a}: content hash {mine[a][1].content_hash[:12]} differs from "
                                    f"{o.content_hash[:12]} in {against}")
        return problems

    def metrics(self) -> dict:
        lock = lf.load(self.workspace)
        out = {}
        for name, e in lock.stages.items():
            for o in e.outs:
                if o.kind == "json" and o.artifact.endswith(".metrics") and (self.workspace / o.path).is_file():
                    out[name], _, _ = store.read_json(self.workspace / o.path)
        return out
