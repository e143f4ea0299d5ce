"""The typed status of a study, as ``Runner.status()`` returns it and ``wingopt status``
renders it (a table, or ``--json``: :meth:`StatusReport.as_json`)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field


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
    """One stage: its state (done | stale | missing | tampered), why, and its recorded outputs."""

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
