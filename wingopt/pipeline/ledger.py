"""The unseal ledger (``unsealed.json`` at the workspace root).

One entry per handing-over of sealed labels to a stage, appended *before* the stage
function runs, so that a run which then fails has still read them. Each entry names the
stage, the time, the content hashes of the labels unsealed, of the artifacts that
allowed it (``after:``), and of every input. The runner freezes everything upstream of a
stage that has an entry (docs/pipeline.md, ``no-upstream-rerun-after-test-evaluation``).

The ledger is a file anyone can delete; it is not the only record. A stage's lock entry
names the sealed labels it read among its deps, so the read-once rule consults the lock
as well (:func:`unledgered_reads`): a read the lock records and the ledger does not is
refused, not forgotten.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, ValidationError

from wingopt.pipeline import lockfile as lf
from wingopt.errors import LockfileError, first_error
from wingopt.pipeline.hashing import canonical_json
from wingopt.pipeline.store import write_text_atomic

FILENAME = "unsealed.json"


class Entry(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    stage: str
    at: str
    unsealed: dict[str, str]
    after: dict[str, str]
    inputs: dict[str, str]


class Ledger(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    unsealed: list[Entry] = []


def load(workspace: Path) -> Ledger:
    """The ledger (empty if there is none); a damaged one is a one-line error."""
    path = Path(workspace) / FILENAME
    if not path.is_file():
        return Ledger()
    try:
        return Ledger.model_validate_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise LockfileError(f"{path} cannot be read ({exc})") from None
    except ValidationError as exc:
        raise LockfileError(f"{path} is not a wingopt unseal ledger ({first_error(exc)}); restore it from a backup: "
                            "it records which stages have read sealed test labels") from None


def append(workspace: Path, entry: Entry) -> None:
    """Add ``entry`` (atomic rewrite; the caller holds the workspace lock)."""
    ledger = load(workspace)
    doc = Ledger(unsealed=[*ledger.unsealed, entry]).model_dump(mode="json")
    write_text_atomic(Path(workspace) / FILENAME, canonical_json(doc) + "\n", workspace=workspace)


def unledgered_reads(lock: lf.Lock, entries: list[Entry], artifacts: list[str]) -> list[tuple[str, str]]:
    """Reads of ``artifacts`` (sealed labels) that the lock records and the ledger's
    ``entries`` do not: ``(stage, evidence)`` for every locked stage whose deps name one of
    them while no ledger entry of that stage names it (the ledger was deleted or edited)."""
    out = []
    for name, e in sorted(lock.stages.items()):
        got = sorted({d.artifact for d in e.deps} & set(artifacts))
        ledgered = {a for x in entries if x.stage == name for a in x.unsealed}
        if got and not set(got) <= ledgered:
            out.append((name, f"its entry in {lf.LOCK_NAME}, finished {e.finished}, records "
                              f"{', '.join(got)} among its inputs"))
    return out
