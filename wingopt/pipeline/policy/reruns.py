"""What may run again once test labels were read, designs frozen or results verified; test
labels are handed over once."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from wingopt.errors import SealError, command, new_study_command
from wingopt.pipeline import ledger as unseal_ledger
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.outputs import artifact_path
from wingopt.pipeline.policy.declare import unsealed_after
from wingopt.pipeline.policy.rules import (RULE_AFTER_FREEZE, RULE_AFTER_TEST, RULE_AFTER_VERIFY, RULE_NEW_SEED,
                                           RULE_READ_ONCE)
from wingopt.pipeline.seals import EXTERNAL_RESULTS, FROZEN, SEALED_LABELS, Seal

if TYPE_CHECKING:
    from wingopt.pipeline.definitions import Definitions, StageDef

def _written(workspace: Path, lock: lf.Lock, stage: StageDef, outputs) -> bool:
    """Whether ``stage`` has written any of ``outputs`` here: a lock entry or any file."""
    return stage.name in lock.stages or any(artifact_path(workspace, stage.name, o).exists() for o in outputs)


def sealed_writers(defs: Definitions, workspace: Path, seal: str, lock: lf.Lock | None = None) -> list[str]:
    """Stages with outputs of class ``seal`` that have written them here (a lock entry
    or any of the files)."""
    lock = lf.read(workspace) if lock is None else lock
    out = []
    for v in defs.stages:
        outs = [o for o in v.outputs if o.seal == seal]
        if outs and _written(workspace, lock, v, outs):
            out.append(v.name)
    return out


def test_label_readers(defs: Definitions, workspace: Path, lock: lf.Lock | None = None) -> list[str]:
    """Stages that unseal labels ``after:`` a locked artifact and have been handed them
    here: judged from the unseal ledger, the lock and the files, so that deleting one
    of the three does not lift the freeze."""
    lock = lf.read(workspace) if lock is None else lock
    ledger = {e.stage for e in unseal_ledger.load(workspace).unsealed}
    return [v.name for v in defs.stages if unsealed_after(defs, v) and (
        v.name in ledger or _written(workspace, lock, v, v.outputs))]


def spent_by(defs: Definitions, workspace: Path) -> list[str]:
    """Stages that have spent this study's sealed test labels or frozen or verified designs."""
    lock = lf.read(workspace)
    return sorted(set(test_label_readers(defs, workspace, lock)) | set(sealed_writers(defs, workspace, FROZEN, lock))
                  | set(sealed_writers(defs, workspace, EXTERNAL_RESULTS, lock)))


def refuse_same_seed(parent: Path, record: dict, seed: int) -> None:
    """A new study after one that spent its test labels or designs needs another seed:
    the same seed reproduces the same, already-seen test labels."""
    if record["spent_by"] and seed == record["seed"]:
        raise SealError(RULE_NEW_SEED, f"the new study has the seed {seed} of {parent}, whose test labels or designs "
                                       f"{', '.join(record['spent_by'])} have used; the same seed reproduces the "
                                       "same test labels: pass --set study.seed=<new>")


def refuse_rerun(stage: StageDef, defs: Definitions, workspace: Path, lock: lf.Lock) -> None:
    """Refuse to run ``stage`` again when a freeze covers it. Judged from the definitions
    and the files (and the unseal ledger), not only the lock: editing or deleting a lock
    entry does not lift a freeze.

    * After a stage has written external results (``verify``), nothing upstream of it may
      run, nor, once it is recorded in the lock, the stage itself (files without a lock
      entry, from a run killed while writing, let it finish: its inputs are frozen, so it
      can only write the same results).
    * After a stage has written ``frozen`` artifacts (``freeze``), nothing upstream of it
      may run (it may itself, until verification).
    * After a stage has unsealed labels ``after:<artifact>`` (``evaluate``), nothing
      upstream of it may run: a retrained model or retuned calibration judged on the same
      test labels would be test-set reuse. The stage itself may re-run: it reads its
      inputs from the lock only, and they cannot change.
    """
    for seal, rule, itself in ((EXTERNAL_RESULTS, RULE_AFTER_VERIFY, True), (FROZEN, RULE_AFTER_FREEZE, False)):
        for producer in sealed_writers(defs, workspace, seal, lock):
            again = itself and stage.name == producer and producer in lock.stages
            if again or stage.name in defs.ancestors(producer):
                what = ("external verification results" if seal == EXTERNAL_RESULTS else
                        "the frozen designs, bounds and certificate")
                raise SealError(rule, f"stage '{stage.name}' may not run again: '{producer}' has written {what} "
                                      f"for this study; start a new study in a fresh folder "
                                      f"(`{new_study_command(workspace)}`)")
    for v in test_label_readers(defs, workspace, lock):
        if stage.name in defs.ancestors(v):
            raise SealError(RULE_AFTER_TEST, f"stage '{stage.name}' may not run again: '{v}' has read the sealed "
                                             f"labels {', '.join(defs.get(v).unseals)} of this study, which judge "
                                             "its model and calibration once; a new model or calibration needs a "
                                             "new study with a new seed in a fresh workspace "
                                             f"(`{new_study_command(workspace)}`)")


def redo_hint(stage: StageDef, defs: Definitions, workspace: Path, lock: lf.Lock) -> str:
    """What a refusal over a tampered ``stage`` tells the user to do: the command that
    redoes it, or, when a freeze covers it (that command would be refused), that it
    cannot be redone in this study: restore the original file, or start a new study."""
    try:
        refuse_rerun(stage, defs, workspace, lock)
    except SealError as exc:
        return f"it cannot be redone in this study ({exc}); restore the original file from a backup instead"
    return f"`{command('run ' + stage.name, workspace)}` redoes the stage"


def record_unseal(workspace: Path, stage: StageDef, defs: Definitions, seals: Iterable[Seal], deps: Iterable[lf.Dep],
                  clock: Callable[[], float], lock: lf.Lock) -> None:
    """Before a stage is handed sealed labels, append to the ledger what it unseals and
    with which inputs: even a run that then fails has read them.

    Labels are handed over once. A second time is refused, except to finish a run of the
    same stage that never recorded its outputs in the lock (interrupted or failed) with
    the very inputs the ledger names: it can only write what the first run would have.
    The ledger is not the only record: a read that a lock entry's deps or the stage's files
    on disk show, and the ledger does not, is refused too (a deleted ledger resets nothing)."""
    read = sorted({x.artifact for x in seals if x.seal == SEALED_LABELS and x.artifact in stage.unseals})
    if not read:
        return
    hashes = {d.artifact: d.content_hash for d in deps}
    once = ("test labels judge one model once; a new evaluation needs a new study (a new study.seed) in a fresh "
            "workspace")
    ledger = unseal_ledger.load(workspace).unsealed
    for e in ledger:
        if set(e.unsealed) & set(read) and (e.stage != stage.name or stage.name in lock.stages
                                            or e.inputs != dict(sorted(hashes.items()))):
            raise SealError(RULE_READ_ONCE, f"stage '{stage.name}' may not read {', '.join(sorted(e.unsealed))} "
                                            f"again: '{e.stage}' was handed them at {e.at} ({unseal_ledger.FILENAME}),"
                                            f" and {once}")
    # the lock and the files are the authority: deleting or editing the ledger does not reset it
    evidence = unseal_ledger.unledgered_reads(lock, ledger, read)
    evidence += [(v.name, f"its files are on disk under artifacts/{v.name}/") for v in defs.stages
                 if set(v.unseals) & set(read) and v.name not in lock.stages and v.name not in {e.stage for e in ledger}
                 and _written(workspace, lock, v, v.outputs)]
    for v, why in evidence:
        raise SealError(RULE_READ_ONCE, f"stage '{stage.name}' may not read {', '.join(read)}: '{v}' was handed "
                                        f"them ({why}), but {unseal_ledger.FILENAME} has no record of it (deleted or "
                                        f"edited; the lock and the files keep the record); {once}")
    unseal_ledger.append(workspace, unseal_ledger.Entry(
        stage=stage.name, at=lf.utc(clock()), unsealed={a: hashes[a] for a in read},
        after={a: hashes[a] for a in unsealed_after(defs, stage)}, inputs=dict(sorted(hashes.items()))))
