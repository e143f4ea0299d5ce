"""The typed status of a study, as ``Runner.status()`` returns it and ``wingopt status``
renders it (a table, or ``--json``: :meth:`StatusReport.as_json`)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field

from wingopt.errors import command


@dataclass(frozen=True)
class OutputStatus:
    """One recorded output of a stage."""

    artifact: str
    path: str
    sha256: str
    content_hash: str
    seal: str
    labels: list[str]


@dataclass(frozen=True)
class StageStatus:
    """One stage: its state (done | stale | missing | unrecorded | tampered), why, and its
    recorded outputs (``unrecorded``: its artifact files are on disk, but the lock has no
    entry for them)."""

    stage: str
    state: str
    reason: str
    params_hash: str | None
    finished: str | None
    outputs: list[OutputStatus]


@dataclass(frozen=True)
class StatusReport:
    """A study at a glance.

    ``sealed_by``: the stages that have written ``frozen`` artifacts and external results
    (keys ``frozen``, ``external_results``); ``unsealed``: the unseal ledger's entries;
    ``frozen_by``: the stages whose reading of sealed test labels freezes their upstream;
    ``ledger_problem``: why the ledger could not be read (status still shows the stages);
    ``lock_problem``: set when the lockfile is missing although artifact files are on disk;
    ``metrics``: every stage's metrics, when asked for.
    """

    workspace: str
    preset: str
    overrides: list[str]
    lineage: dict | None
    stages: list[StageStatus]
    sealed_by: dict[str, list[str]]
    unsealed: list[dict]
    frozen_by: list[str]
    ledger_problem: str | None
    lock_problem: str | None = None
    metrics: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        """The report as plain JSON types (what ``wingopt status --json`` prints)."""
        return asdict(self)


def stage_statuses(states: Iterable) -> list[StageStatus]:
    """The rows of the report from the stages' ``StageState`` (in definition order)."""
    rows = []
    for st in states:
        e = st.entry
        outs = [OutputStatus(artifact=o.artifact, path=o.path, sha256=o.sha256, content_hash=o.content_hash,
                             seal=o.seal, labels=list(o.labels)) for o in (e.outs if e else [])]
        rows.append(StageStatus(stage=st.name, state=st.state, reason=st.reason,
                                params_hash=e.params_hash if e else None, finished=e.finished if e else None,
                                outputs=outs))
    return rows


def lock_problem(workspace: str, rows: Iterable[StageStatus], lock_exists: bool, frozen: bool) -> str | None:
    """What ``status`` says when the lockfile is missing but stages have artifact files
    on disk (``unrecorded``): not "never run", and what to do (``frozen``: a freeze,
    judged from the files, refuses to redo the stages)."""
    unrecorded = [r.stage for r in rows if r.state == "unrecorded"]
    if lock_exists or not unrecorded:
        return None
    redo = (f"this study is frozen (judged from the files), so `{command('run all', workspace)}` is refused"
            if frozen else f"`{command('run all', workspace)}` redoes those stages and replaces their files")
    return (f"the lockfile wingopt.lock is missing, but {len(unrecorded)} stage(s) ({', '.join(unrecorded)}) have "
            f"artifact files on disk: restore the lockfile from a backup to use them; {redo}")
