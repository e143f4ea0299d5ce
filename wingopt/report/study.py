"""The locked study as the report sees it: lock entries, metrics and the artifacts the
report may read, after ``lock check`` has passed.

The report reads only what the lock records and what re-hashes to it. Sealed test and
hidden labels are never read (the report needs none of them); verify's external
results are read here, where no stage can take them as inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa

from wingopt.pipeline import Runner
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import store
from wingopt.pipeline.hashing import sha256_file
from wingopt.errors import PipelineError, command, first_of
from wingopt.pipeline.seals import SEALED_LABELS


class ReportError(PipelineError):
    """The workspace cannot be reported (no lock, a failed lock check)."""


class NotCommitted(KeyError):
    """An artifact of a study known only from its committed lock and metrics, and not
    among the artifact files committed beside them."""


@dataclass
class Study:
    """A checked workspace: its lock, stage states, settings and metrics.

    ``table(artifact)`` and ``json(artifact)`` load a recorded artifact (``None`` when its
    stage has not run); ``missing`` lists the stages without a usable result.
    """

    workspace: Path
    lock: lf.Lock
    preset: str
    overrides: list[str]
    lineage: dict | None
    states: dict[str, str]
    stage_order: list[str]
    metrics: dict[str, dict]
    #: ``search.optimizer`` of the study's settings: an optimiser study's report has the
    #: Sobol/optimised comparison, a faithful one's has not, even before search runs
    optimizer: str = "sobol"
    #: ``calibrate.shift_methods`` of the study's settings: the shift-aware certificates'
    #: tables belong to a study that fits them, even before evaluate runs
    shift_methods: tuple[str, ...] = ()
    #: ``search.acquisition_rounds`` of the study's settings: an acquisition study's report
    #: has the rounds
    acquisition_rounds: int = 0
    #: ``solver.drag`` of the study's settings: a total-drag study's report has the speed polar
    drag: str = "induced"
    #: False for a study known only from its committed lock and metrics
    #: (``Study.committed``): an artifact read is ``NotCommitted`` unless its file is
    #: committed under ``artifact_root`` (and re-hashes to the lock's record)
    artifacts: bool = True
    artifact_root: Path | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    @staticmethod
    def require(workspace: Path) -> None:
        """Refuse a folder that holds no study (before anything is created in it)."""
        if Path(workspace).exists() and not Path(workspace).is_dir():
            raise ReportError(f"no report of {workspace}: it is a file, not a study folder")
        if not (Path(workspace) / lf.LOCK_NAME).is_file():
            if any(p.is_file() for p in (Path(workspace) / "artifacts").glob("*/*")):
                raise ReportError(f"no report of {workspace}: its {lf.LOCK_NAME} is missing, although artifacts are "
                                  f"on disk; restore the lockfile from a backup (`{command('status', workspace)}` "
                                  "says what a rerun would do)")
            raise ReportError(f"no study to report in {workspace}: it has no {lf.LOCK_NAME} "
                              f"(run `{command('run all', workspace)}` first)")

    @classmethod
    def load(cls, workspace: Path) -> "Study":
        workspace = store.workspace_path(workspace)
        cls.require(workspace)
        runner = Runner(workspace)
        problems = runner.check()
        if problems:
            raise ReportError(f"lock check failed, so no report is written: {first_of(problems)}; "
                              f"see `{command('lock check', workspace)}`")
        states = runner.states()
        return cls(workspace=workspace, lock=lf.load(workspace), preset=runner.preset_name,
                   overrides=list(runner.overrides), lineage=runner.lineage,
                   states={k: v.state for k, v in states.items()},
                   stage_order=[s.name for s in runner.definitions.stages], metrics=runner.metrics(),
                   optimizer=runner.preset.search.optimizer,
                   shift_methods=tuple(runner.preset.calibrate.shift_methods),
                   acquisition_rounds=runner.preset.search.acquisition_rounds, drag=runner.preset.solver.drag)

    # ----------------------------------------------------------------- stages

    def has(self, *stages: str) -> bool:
        """Whether every named stage has a locked result (done or stale)."""
        return all(s in self.lock.stages for s in stages)

    @property
    def missing(self) -> list[str]:
        return [s for s in self.stage_order if s not in self.lock.stages]

    @property
    def stale(self) -> list[str]:
        return [s for s in self.stage_order if self.states.get(s) == "stale"]

    def params(self, stage: str, section: str) -> dict | None:
        entry = self.lock.stages.get(stage)
        return None if entry is None else entry.params.get(section)

    def m(self, stage: str) -> dict:
        """A stage's metrics ({} when it has not run)."""
        return self.metrics.get(stage, {})

    # -------------------------------------------------------------- artifacts

    def _record(self, artifact: str) -> lf.Out | None:
        hit = self.lock.outputs().get(artifact)
        if hit is None:
            return None
        out = hit[1]
        if out.seal == SEALED_LABELS:
            raise ReportError(f"the report does not read sealed labels ({artifact})")
        return out

    @classmethod
    def committed(cls, lock_file: Path, metrics_dir: Path, preset: str, title: str,
                  artifact_root: Path | None = None) -> "Study":
        """A study known only from a committed lockfile and its stages' metrics
        (``metrics_dir/<stage>.json``), e.g. ``lockfiles/paper-full-study.lock`` and
        ``lockfiles/paper-metrics/``: the report's items that read artifact tables are
        listed as not available, except those whose artifacts are committed under
        ``artifact_root`` at the lock's relative paths (``artifacts/<stage>/<name>``; each
        read only if its bytes hash to the lock's sha256). ``preset`` is the name the
        study was run with (a label only: what the report needs of the settings is read
        from the lock) and ``title`` stands for the workspace."""
        import json

        from wingopt.pipeline.definitions import load_definitions

        lock = lf.load_file(Path(lock_file))
        metrics = {p.stem: json.loads(p.read_text()) for p in sorted(Path(metrics_dir).glob("*.json"))}
        records = lock.outputs()
        for stage in metrics if artifact_root is not None else ():  # committed with its artifacts: checked too
            rec = records.get(f"{stage}.metrics")
            if rec is None or sha256_file(Path(metrics_dir) / f"{stage}.json") != rec[1].sha256:
                raise ReportError(f"{Path(metrics_dir) / f'{stage}.json'}: not the bytes the lock records for "
                                  f"{stage}.metrics")

        def setting(stage: str, section: str, key: str, default):
            entry = lock.stages.get(stage)
            return (entry.params.get(section) or {}).get(key, default) if entry is not None else default

        return cls(workspace=Path(title), lock=lock, preset=preset, overrides=[], lineage=None,
                   states={k: "done" for k in lock.stages},
                   stage_order=[s.name for s in load_definitions().stages], metrics=metrics,
                   optimizer=setting("search", "search", "optimizer", "sobol"),
                   shift_methods=tuple(setting("calibrate", "calibrate", "shift_methods", ())),
                   acquisition_rounds=setting("search", "search", "acquisition_rounds", 0),
                   drag=setting("generate", "solver", "drag", "induced"), artifacts=False,
                   artifact_root=None if artifact_root is None else Path(artifact_root))

    def _file(self, out: lf.Out) -> Path:
        """Where the artifact's file is: the workspace's, or a committed study's copy
        (``NotCommitted`` when it is not committed; ``ReportError`` when its bytes do not
        hash to the lock's record)."""
        if self.artifacts:
            return self.workspace / out.path
        if self.artifact_root is None:
            raise NotCommitted(out.artifact)
        try:  # under the committed study's folder, without links (the lock is the untrusted input)
            path = store.safe_path(self.artifact_root, out.path, "read")
        except PipelineError:
            raise ReportError(f"{out.path}: the lock's path of {out.artifact} leads out of {self.artifact_root}") from None
        if not path.is_file():
            raise NotCommitted(out.artifact)
        if sha256_file(path) != out.sha256:
            raise ReportError(f"{path}: its sha256 differs from the lock's record of {out.artifact}; "
                              "the committed artifact does not belong to this lock")
        return path

    def _read(self, artifact: str):
        if artifact not in self._cache:
            out = self._record(artifact)
            self._cache[artifact] = None if out is None else store.read_artifact(self._file(out), out.kind)[0]
        return self._cache[artifact]

    def table(self, artifact: str) -> pa.Table | None:
        return self._read(artifact)

    def json(self, artifact: str) -> dict | None:
        return self._read(artifact)
