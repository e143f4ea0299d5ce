"""The runner: orchestration only. It decides which stages run and in what order, and
runs each one: load its declared inputs (``inputs``), let the seal policy judge them
(``policy``), call the pure stage function on its typed contract (``contract``), write
the outputs (``outputs``) and record them in the lockfile (``lockfile``). Stage code
never touches files.

Module layout of ``wingopt.pipeline``: ``study`` (study.json: settings and lineage),
``state`` (done / stale / missing / tampered, ``lock check``), ``policy`` (every seal
rule; ``rows``, the case identities it judges sources by), ``inputs``, ``outputs``,
``contract``, ``lockfile``, ``ledger``, ``store``, ``proclock``, ``status`` (the typed
report of ``wingopt status``).

Workspace layout::

    wingopt.lock             the lockfile (lockfile.py)
    study.json               preset, --set overrides and lineage of this study (study.py)
    unsealed.json            the unseal ledger (ledger.py)
    artifacts/<stage>/...    outputs, one file per declared output (outputs.py)
    cache/<stage>/<hash>/    resumable chunks of a running stage (removed when it ends)
    .wingopt-process         process lock (proclock.py)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from wingopt import __version__
from wingopt.pipeline import ledger as unseal_ledger
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import policy, store
from wingopt.pipeline.contract import ChunkCache, Context, call_stage
from wingopt.pipeline.definitions import Definitions, StageDef, load_definitions
from wingopt.pipeline.presets import Preset, is_preset_file, load_preset
from wingopt.errors import ConfigError, PipelineError, TamperError, command, os_error_message
from wingopt.pipeline.executor import Executor
from wingopt.pipeline.hashing import params_hash
from wingopt.pipeline.inputs import Sources, load_inputs
from wingopt.pipeline.outputs import on_disk, write_outputs
from wingopt.pipeline.proclock import WorkspaceLock
from wingopt.pipeline.seals import EXTERNAL_RESULTS, FROZEN
from wingopt.pipeline.state import StageState, StageStates
from wingopt.pipeline.status import StatusReport, lock_problem, stage_statuses
from wingopt.pipeline.study import STUDY_NAME, read_study, record_settings, settings, start_study

__all__ = ["RunResult", "Runner", "StageState", "STUDY_NAME", "UNSEAL_LEDGER", "read_study", "start_study"]

UNSEAL_LEDGER = unseal_ledger.FILENAME

Progress = Callable[[str, int, int], None]


@dataclass
class RunResult:
    stage: str
    ran: bool
    message: str
    seconds: float = 0.0
    outputs: list[str] = field(default_factory=list)


class Runner:
    """Runs and inspects the stages of one workspace.

    ``preset``/``overrides``: None uses the study's recorded settings (``study.json``;
    the default preset for a new workspace). A run given either records both.
    """

    def __init__(self, workspace: Path, preset: str | None = None, overrides: Iterable[str] | None = None,
                 definitions: Definitions | None = None, progress: Progress | None = None,
                 log: Callable[[str], None] | None = None, clock: Callable[[], float] = time.time):
        self.workspace = store.workspace_path(workspace)
        self.definitions = definitions or load_definitions()
        self.explicit = preset is not None or overrides is not None
        self.preset_name, self.overrides = settings(self.workspace, self.definitions, preset, overrides)
        self.preset: Preset = self._load_preset(preset)
        self.progress = progress or (lambda task, done, total: None)
        self.log = log or (lambda message: None)
        self.clock = clock
        self._judge = StageStates(self.workspace, self.definitions, self.preset)

    def _load_preset(self, given: str | None) -> Preset:
        """The settings; a recorded preset file that has moved since is a one-line error
        that says how to record its new place (``wingopt study preset``)."""
        try:
            return load_preset(self.preset_name, self.overrides)
        except ConfigError:
            if given is None and is_preset_file(self.preset_name) and not Path(self.preset_name).is_file():
                hint = command("study preset NEW_PLACE.toml", self.workspace)
                raise ConfigError(f"the study's preset file {self.preset_name} (recorded in {STUDY_NAME}) is "
                                  f"missing: restore it, or record where it is now with `{hint}`") from None
            raise

    # ------------------------------------------------------- settings and state

    @property
    def lineage(self) -> dict | None:
        """The study's lineage record (``id``, ``created``, ``parent``), if any."""
        return read_study(self.workspace).get("lineage")

    def params(self, stage: StageDef) -> dict:
        return self._judge.params(stage)

    def resources(self, stage: StageDef) -> dict:
        return self._judge.resources(stage)

    def input_ids(self, stage: StageDef) -> list[str]:
        """Declared inputs, or ``source:`` ids when the stage reads an external folder."""
        return self._judge.input_ids(stage)

    def states(self, lock: lf.Lock | None = None) -> dict[str, StageState]:
        return self._judge.states(lock)

    def check(self, against: Path | None = None) -> list[str]:
        """Problems found re-hashing every recorded artifact (``lock check``); empty when all is well."""
        return self._judge.check(against)

    def metrics(self) -> dict:
        return self._judge.metrics()

    def sealed_writers(self, seal: str, lock: lf.Lock | None = None) -> list[str]:
        return policy.sealed_writers(self.definitions, self.workspace, seal, lock)

    def test_label_readers(self, lock: lf.Lock | None = None) -> list[str]:
        return policy.test_label_readers(self.definitions, self.workspace, lock)

    def needed(self) -> list[StageDef]:
        """Stages ``run all`` runs (not ``generate`` when ``ingest.source`` is set)."""
        return self._judge.needed()

    def upstream(self, stage: StageDef, handed: Iterable[str] = ()) -> list[StageDef]:
        """The stages ``stage`` reads from, directly or through others, in order."""
        return self._judge.upstream(stage, handed)

    def status(self, metrics: bool = False) -> StatusReport:
        """Every stage's state, outputs and seals, the study's settings and lineage, the
        unseal ledger and the freezes in force (and every stage's metrics if asked)."""
        stages = stage_statuses(self.states().values())
        try:  # status still shows the stages when the unseal ledger is damaged
            unsealed, problem = [e.model_dump() for e in unseal_ledger.load(self.workspace).unsealed], None
            frozen = self.test_label_readers()
        except PipelineError as exc:
            unsealed, problem, frozen = [], str(exc), []
        sealed = {"frozen": self.sealed_writers(FROZEN), "external_results": self.sealed_writers(EXTERNAL_RESULTS)}
        lock_note = lock_problem(str(self.workspace), stages, (self.workspace / lf.LOCK_NAME).is_file(),
                                 bool(frozen or sealed["frozen"] or sealed["external_results"]))
        return StatusReport(workspace=str(self.workspace), preset=self.preset_name, overrides=list(self.overrides),
                            lineage=self.lineage, stages=stages, sealed_by=sealed, unsealed=unsealed,
                            frozen_by=frozen, ledger_problem=problem, lock_problem=lock_note,
                            metrics=self.metrics() if metrics else {})

    # --------------------------------------------------------------------- runs

    def run_all(self, until: str | None = None) -> list[RunResult]:
        """Every needed stage in order (up to and including ``until``), skipping those that
        are up to date. A tampered artifact stops it: redoing the stage would destroy the
        evidence, so that takes an explicit ``run <stage>``."""
        plan = self.needed()
        if until is not None:
            order = [s.name for s in self.definitions.stages]
            last = order.index(self.definitions.get(until).name)
            plan = [s for s in plan if order.index(s.name) <= last]
        with WorkspaceLock(self.workspace) as wl:
            self._begin(wl)
            results = self._bring_up_to_date(plan)
            self._record_study()
        return results

    def make(self, name: str, input_paths: Mapping[str, Path] | None = None, force: bool = False,
             deps: bool = True) -> list[RunResult]:
        """Run stage ``name`` after bringing its upstream up to date (as ``run all`` would:
        in order, refusing a tampered or frozen upstream); the results of every stage
        considered, the target's last. ``deps=False`` refuses a missing or stale input
        instead. The target is skipped when up to date, unless ``force`` or inputs are
        handed (``input_paths``: output name -> file)."""
        s = self.definitions.get(name)
        handed = dict(input_paths or {})
        with WorkspaceLock(self.workspace) as wl:
            self._begin(wl)
            results = self._bring_up_to_date(self.upstream(s, handed)) if deps else []
            if not force and not handed and self.states()[s.name].state == "done":
                results.append(RunResult(s.name, False, "up to date"))
            else:
                results.append(self._run(s, handed))
            self._record_study()
        return results

    def run(self, name: str, input_paths: Mapping[str, Path] | None = None, force: bool = False,
            deps: bool = True) -> RunResult:
        """:meth:`make`, returning the target stage's result."""
        return self.make(name, input_paths, force, deps)[-1]

    def _bring_up_to_date(self, plan: list[StageDef]) -> list[RunResult]:
        """Run the stages of ``plan`` that are not done, in order. Refused before anything
        runs when one of them is tampered or frozen by the seal policy."""
        states = self.states()
        tampered = [states[s.name] for s in plan if states[s.name].state == "tampered"]
        lock = lf.load(self.workspace)
        if tampered:
            st, ws = tampered[0], self.workspace
            raise TamperError(f"stage '{st.name}': {st.reason}; `{command('lock check', ws)}` lists every mismatch; "
                              + policy.redo_hint(self.definitions.get(st.name), self.definitions, ws, lock))
        for s in plan:
            if states[s.name].state != "done":
                policy.refuse_rerun(s, self.definitions, self.workspace, lock)
        results = []
        for s in plan:  # an upstream rerun that writes the same content leaves a stage done
            done = self.states()[s.name].state == "done"
            results.append(RunResult(s.name, False, "up to date") if done else self._run(s, None))
        return results

    def _begin(self, wl: WorkspaceLock) -> None:
        if wl.stale_record:
            self.log(f"removed a stale workspace lock of pid {wl.stale_record.get('pid', '?')} (its process is gone)")
        store.prepare_workspace(self.workspace)  # no links where we write; leftovers of killed writes go

    def _record_study(self, starting: lf.Lock | None = None) -> None:
        """Record the settings in study.json (``study.record_settings``; ``starting``: the
        lock as a stage starts)."""
        record_settings(self.workspace, self.preset_name, self.overrides, self.clock(), self.explicit, starting)

    def _run(self, s: StageDef, input_paths: Mapping[str, Path] | None) -> RunResult:
        """:meth:`_run_stage`, with an operating-system failure (a full disk, a folder
        made read-only) as one line that names the stage and the workspace."""
        try:
            return self._run_stage(s, input_paths)
        except OSError as exc:
            raise PipelineError(f"stage {s.name} in workspace {self.workspace}: {os_error_message(exc)}") from None

    def _run_stage(self, s: StageDef, input_paths: Mapping[str, Path] | None) -> RunResult:
        lock = lf.load(self.workspace)
        policy.refuse_rerun(s, self.definitions, self.workspace, lock)
        params, resources = self.params(s), self.resources(s)
        phash = params_hash(params)
        started = self.clock()
        src = Sources(self.workspace, self.definitions, lock, self.states(lock), self._judge.external_dir(s),
                      self._judge.sha, stage=s.name, parent=self.preset.study.parent)
        inputs, deps, seals = load_inputs(s, src, dict(input_paths or {}))
        policy.record_unseal(self.workspace, s, self.definitions, seals, deps, self.clock, lock)
        # chunks of another wingopt version are not reused: the code that made them differs
        cache = ChunkCache(self.workspace / "cache" / s.name / params_hash({"p": phash, "v": __version__})[:16],
                           self.workspace)
        ex = self.preset.execution
        executor = Executor(ex.executor, ex.workers, ex.dask_scheduler)
        ctx = Context(stage=s.name, execution=ex, cache=cache, executor=executor, progress=self.progress, log=self.log)
        self._record_study(starting=lock)  # a rerun after a kill resumes these settings
        outputs = call_stage(s, inputs, self.preset, ctx)
        policy.check_partition_cases(s, inputs, outputs, seals, lambda: src.lineage_rows)
        seconds = self.clock() - started
        # The old entry goes first: a kill while outputs are replaced leaves the stage
        # without an entry (unrecorded), never an entry that points at half-replaced files.
        if s.name not in lock.stages and (stray := on_disk(self.workspace, s)):
            self.log(f"{s.name}: replacing {len(stray)} artifact file(s) that no lock entry records")
        if s.name in lock.stages:
            lock = lf.Lock(stages={k: v for k, v in lock.stages.items() if k != s.name})
            lf.save(self.workspace, lock)
        deps = sorted(deps, key=lambda d: d.path)
        outs = write_outputs(self.workspace, s, outputs, policy.output_seals(s, seals), started, seconds,
                             lf.run_digest(s.name, phash, deps))
        entry = lf.Entry(stage=s.name, definition_hash=s.definition_hash(), params=params, params_hash=phash,
                         resources=resources, package_version=__version__, deps=deps,
                         outs=sorted(outs, key=lambda o: o.path), started=lf.utc(started),
                         finished=lf.utc(self.clock()))
        lf.save(self.workspace, lock.with_entry(entry))
        self._record_study()
        ChunkCache.remove_stage(self.workspace, s.name)  # this run's and older chunks, nothing of the user's
        return RunResult(s.name, True, f"done in {seconds:.1f} s", seconds, [o.path for o in outs])
