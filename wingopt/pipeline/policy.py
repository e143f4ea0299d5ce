"""The seal policy: every rule of the information-access protocol (docs/pipeline.md,
"Seals and the information-access rules"), in one place.

* **Definitions** (:func:`check_output_policy`, :func:`check_stage_access`,
  :func:`check_graph`): what ``stages.toml`` may declare; the definition models call them.
* **Reads** (:func:`check_read`, :func:`check_inputs`, :func:`refuse_unrecorded`,
  :func:`source_seals`, :func:`check_source_cases`): whether a stage may read an input,
  however it arrived.
* **Outputs** (:func:`output_seals`, :func:`check_partition_cases`): the labels and
  ancestry an output inherits; sealed cases keep their role in a new partition.
* **Re-runs** (:func:`refuse_rerun`, :func:`redo_hint`, :func:`record_unseal`,
  :func:`spent_by`, :func:`refuse_same_seed`): what may run again once test labels were
  read, designs frozen or results verified; test labels are handed over once.

Each refusal is a ``SealError`` whose message starts with its rule's name.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from wingopt.pipeline import ledger as unseal_ledger
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import rows
from wingopt.pipeline.errors import SealError, command, new_study_command
from wingopt.pipeline.outputs import artifact_path
from wingopt.pipeline.seals import ALL_LABELS, EXTERNAL_RESULTS, FROZEN, OPEN, SEALED_LABELS, Seal

if TYPE_CHECKING:  # the definition models import this module
    import pyarrow as pa

    from wingopt.pipeline.definitions import Definitions, OutputDef, StageDef

#: Rule names, as documented in docs/pipeline.md.
RULE_EXTERNAL = "external-results-are-not-inputs"
RULE_AFTER_VERIFY = "no-upstream-rerun-after-verify"
RULE_AFTER_FREEZE = "no-upstream-rerun-after-freeze"
RULE_NEW_SEED = "new-study-needs-new-seed"
RULE_AFTER_TEST = "no-upstream-rerun-after-test-evaluation"
RULE_LABEL_ACCESS = "label-access"
RULE_HIDDEN = "hidden-labels-never-read"
RULE_UNSEAL = "unseal-after-model-lock"
RULE_UNDECLARED = "sealed-input-undeclared"
RULE_UNRECORDED = "unrecorded-input"
RULE_SEALED_CASES = "sealed-cases-keep-their-role"
RULE_READ_ONCE = "test-labels-read-once"

#: Sealed partitions whose labels no stage may ever declare it reads.
NEVER_READ = ("hidden",)


# ------------------------------------------------------------------ definitions

def check_output_policy(output: OutputDef) -> None:
    """Sealed labels carry an unseal policy (``never`` or ``after:<stage>.<output>``);
    nothing else does. Raises ``ValueError`` (a definition error)."""
    if output.seal == SEALED_LABELS:
        if output.unseal is None or not (output.unseal == "never" or output.unseal.startswith("after:")):
            raise ValueError(f"output '{output.name}': sealed labels need unseal = 'never' or 'after:<stage>.<output>'")
    elif output.unseal is not None:
        raise ValueError(f"output '{output.name}': only sealed-labels outputs take an unseal policy")


def check_stage_access(stage: StageDef) -> None:
    """A stage never declares hidden labels, and unseals only artifacts it takes as inputs."""
    bad = sorted(set(stage.reads_labels) & set(NEVER_READ))
    if bad:
        raise ValueError(f"stage '{stage.name}': labels of {', '.join(bad)} are never read by any stage")
    for u in stage.unseals:
        if u not in stage.inputs:
            raise ValueError(f"stage '{stage.name}': unseals '{u}', which is not one of its inputs")


def check_graph(defs: Definitions) -> None:
    """The seal rules of the whole graph (inputs already refer to earlier outputs):
    external results are never inputs; one declassifying stage (the partitioner), after
    which nobody reads unpartitioned labels; outputs keep their inputs' label tags; an
    unseal condition names a later artifact, which the unsealing stage takes as input."""
    seen: dict[str, OutputDef] = {}
    labels: dict[str, set[str]] = {}
    declassifier = None
    for s in defs.stages:
        for i in s.inputs:
            if seen[i].seal == EXTERNAL_RESULTS:
                raise ValueError(f"stage '{s.name}': input '{i}' is external results, which no stage reads")
        if s.declassifies and declassifier:
            raise ValueError(f"stage '{s.name}': only one stage may declassify ('{declassifier}' does)")
        if ALL_LABELS in s.reads_labels and declassifier:
            raise ValueError(f"stage '{s.name}': only stages up to the partitioner '{declassifier}' may read "
                             "unpartitioned labels ('all')")
        inherited = set().union(*(labels[i] for i in s.inputs)) if s.inputs else set()
        for o in s.outputs:
            declared = set(o.labels) if o.labels is not None else inherited
            if not s.declassifies and not declared >= inherited:
                raise ValueError(f"stage '{s.name}': output '{o.name}' drops the labels "
                                 f"{', '.join(sorted(inherited - declared))} of its inputs; only a "
                                 "declassifying stage (split) may")
            seen[s.artifact(o.name)] = o
            labels[s.artifact(o.name)] = declared
        if s.declassifies:
            declassifier = s.name
    # an unseal condition must name an artifact made after the sealed one (one that the
    # stage defining it later adds is fine: until it exists, the labels stay sealed)
    order = {st.name: k for k, st in enumerate(defs.stages)}
    for k, st in enumerate(defs.stages):
        for o in st.outputs:
            if o.unseal and o.unseal.startswith("after:"):
                target = o.unseal.removeprefix("after:")
                if order.get(target.split(".", 1)[0], k + 1) <= k:
                    raise ValueError(f"stage '{st.name}': output '{o.name}' unseals after {target}, which is "
                                     "not made after it")
    # the model that makes labels readable must be fixed before they are read, so the
    # stage that makes it (train) can never unseal them for itself
    for st in defs.stages:
        for target in unsealed_after(defs, st):
            if target not in st.inputs:
                raise ValueError(f"stage '{st.name}': unseals labels after {target} but does not take "
                                 f"{target}, which unseals them, as an input")


def unsealed_after(defs: Definitions, stage: StageDef) -> list[str]:
    """The artifacts after whose locking ``stage`` unseals labels (``after:<artifact>``)."""
    out = set()
    for u in stage.unseals:
        policy = defs.producer(u).output(u.split(".", 1)[1]).unseal or ""
        if policy.startswith("after:"):
            out.add(policy.removeprefix("after:"))
    return sorted(out)


# ------------------------------------------------------------------------ reads

@dataclass(frozen=True)
class Reader:
    """The reading stage: its name, label access and unseal declarations."""

    stage: str
    reads_labels: tuple[str, ...]
    unseals: tuple[str, ...]
    input_artifacts: tuple[str, ...]


def check_read(reader: Reader, seal: Seal, recorded: Iterable[str], external: Iterable[str]) -> None:
    """Refuse (``SealError``) if ``reader`` may not read the artifact described by ``seal``.

    ``recorded``: artifact ids whose hashes are in the lock and verified.
    ``external``: artifact ids of class external-results anywhere in the lock.
    """
    recorded, external = set(recorded), set(external)
    who = f"stage '{reader.stage}'"
    if seal.seal == EXTERNAL_RESULTS or external & set(seal.ancestry):
        raise SealError(RULE_EXTERNAL, f"{who} may not read {seal.artifact}: it is (or derives from) external "
                                       "verification results, which only the report reads")
    if seal.seal == SEALED_LABELS:
        if seal.unseal == "never":
            raise SealError(RULE_HIDDEN, f"{who} may not read {seal.artifact}: hidden-pool labels are never "
                                         "read by any stage")
        if seal.artifact not in reader.unseals:
            raise SealError(RULE_UNDECLARED, f"{who} may not read {seal.artifact}: sealed labels may be read only "
                                             "by a stage that declares it unseals them")
        if seal.unseal and seal.unseal.startswith("after:"):
            needed = seal.unseal.removeprefix("after:")
            if needed not in recorded or needed not in reader.input_artifacts:
                raise SealError(RULE_UNSEAL, f"{who} may not read {seal.artifact} yet: it is unsealed only after "
                                             f"{needed} is recorded in the lock and read by the same stage")
    allowed = set(reader.reads_labels)
    if ALL_LABELS in allowed:
        return
    extra = sorted(set(seal.labels) - allowed)
    if extra:
        may = ", ".join(sorted(allowed)) or "no"
        raise SealError(RULE_LABEL_ACCESS, f"{who} may read labels of {may} partitions only; {seal.artifact} "
                                           f"carries labels of {', '.join(extra)}")


def check_inputs(stage: StageDef, found: Iterable[Seal], lock: lf.Lock, states: Mapping, handed: bool) -> None:
    """Judge every seal ``found`` for one input of ``stage``; ``handed``: it came by path
    (``--input``). The seals go first, so a file the stage may not read is refused by its
    own rule; then a stage that unseals labels refuses any handed file."""
    records = lock.outputs()
    recorded = {a for a, (prod, _) in records.items() if states.get(prod) and states[prod].state == "done"}
    external = {a for a, (_, o) in records.items() if o.seal == EXTERNAL_RESULTS}
    reader = Reader(stage=stage.name, reads_labels=tuple(stage.reads_labels), unseals=tuple(stage.unseals),
                    input_artifacts=tuple(stage.inputs))
    for seal in found:
        check_read(reader, seal, recorded, external)
    if handed and stage.unseals:
        raise SealError(RULE_UNSEAL, f"stage '{stage.name}' unseals sealed labels, so it reads every input from the "
                                     "lock (--input is refused): the labels judge the recorded model and "
                                     "calibration, not handed files")


def refuse_unrecorded(path: Path, embedded: Seal | None) -> None:
    """A handed file that is none of this workspace's recorded artifacts. Its embedded
    seal could be forged, so it grants nothing; a sealed one is refused by its own rule."""
    if embedded is not None and embedded.seal != OPEN:
        check_read(Reader(stage="(handed file)", reads_labels=(), unseals=(), input_artifacts=()), embedded, (), ())
    raise SealError(RULE_UNRECORDED, f"input {path} is not an artifact recorded in this workspace; "
                                      "external data enters a study through `ingest` only")


def column_fingerprints(table: pa.Table) -> dict[str, str]:
    """Order-free hash of each float column's values: it survives reordered rows and
    columns, added columns and a CSV round trip (not dropped or altered rows)."""
    import numpy as np
    import pyarrow as pa

    out = {}
    for name, col in zip(table.column_names, table.columns):
        if pa.types.is_floating(col.type) and len(col) and not col.null_count:
            v = np.sort(np.asarray(col.to_numpy(), dtype="<f8"))
            out[name] = hashlib.sha256(np.where(v == 0.0, 0.0, v).tobytes()).hexdigest()
    return out


def sealed_fingerprints(workspace: Path, lock: lf.Lock) -> dict[str, Seal]:
    """Fingerprint -> seal, for every float column of the workspace's sealed tables."""
    from wingopt.pipeline import store

    out = {}
    for _, rec in lock.outputs().values():
        path = Path(workspace) / rec.path
        if rec.seal != OPEN and rec.kind == "table" and path.is_file():
            table, _, _ = store.read_table(path)
            ids = [c for c in table.column_names if c == "case_id"]
            for fp in column_fingerprints(table.drop_columns(ids)).values():
                out[fp] = rec.as_seal()
    return out


def source_seals(local: str, table: pa.Table, matches: Iterable[lf.Out], embedded: Seal | None,
                 sealed: Mapping[str, Seal]) -> list[Seal]:
    """The seals of an external solver's table: open solver output (labels ``all``), plus
    those of any recorded artifact with its bytes or content (``matches``), its embedded
    seal, and any sealed table one of its float columns (``sealed`` fingerprints) comes from."""
    found = [Seal(artifact=f"source:{local}", labels=(ALL_LABELS,))]
    found += [o.as_seal() for o in matches]
    if embedded is not None:
        found.append(embedded)
    return found + [sealed[fp] for fp in column_fingerprints(table).values() if fp in sealed]


def check_source_cases(local: str, table: pa.Table, studies: Iterable[rows.StudyRows]) -> None:
    """An external source table is judged by its cases (their eight inputs), against every
    study of the lineage (``studies``: this workspace's first). A case of any study's
    external results is refused; so is a sealed case (hidden, ID-test or OOD labels),
    unless the table holds exactly that study's database: then the partitioner must give
    every sealed case its sealed role again (:func:`check_partition_cases`). A case is
    the same case within ``rows.TOLERANCE`` of the design box (a nudged copy is no new case)."""
    keys = rows.case_keys(table)
    if not keys:
        return
    mine, points = set(keys), rows.normalised(table)
    for st in studies:
        verified = st.external_near(points)
        if verified:
            raise SealError(RULE_EXTERNAL, f"source table '{local}' holds {verified} case(s) of the external "
                                           f"verification results of the study in {st.workspace}; external results "
                                           "never become training data")
        sealed = st.sealed_near(points)
        if sealed and mine != st.database:
            counts = ", ".join(f"{sealed.count(r)} {r}" for r in sorted(set(sealed)))
            raise SealError(RULE_SEALED_CASES, f"source table '{local}' holds {len(sealed)} sealed case(s) "
                                               f"({counts}) of the study in {st.workspace}, and not exactly that "
                                               "study's database: a sealed case never becomes a training, "
                                               "validation or calibration row (only the whole database, split "
                                               "with the same seed and settings, may be read again)")


# ---------------------------------------------------------------------- outputs

def check_partition_cases(stage: StageDef, inputs: Mapping, outputs: Mapping, in_seals: Iterable[Seal],
                          studies: Callable[[], Iterable[rows.StudyRows]]) -> None:
    """When the partitioner splits data from an external source, every case some study of
    the lineage has sealed must land in a partition of its sealed role (hidden in hidden,
    ID test in ID test, OOD in OOD): the reuse of a whole database is allowed only when
    the split is reproduced, and that is checked here, not trusted. ``studies`` is called
    only then (reading the lineage's tables)."""
    import pyarrow as pa

    if not stage.declassifies or not any(a.startswith("source:") for x in in_seals for a in x.ancestry):
        return
    studies = [st for st in studies() if st.roles]
    by_id: dict = {}
    for t in inputs.values():
        keys = rows.case_keys(t) if isinstance(t, pa.Table) and rows.ID_COLUMN in t.column_names else None
        if keys:
            by_id.update(zip(t.column(rows.ID_COLUMN).to_pylist(), keys))
    for o in stage.outputs:
        table = outputs.get(o.name)
        if not studies or not o.labels or len(o.labels) != 1 or not isinstance(table, pa.Table) \
                or rows.ID_COLUMN not in table.column_names:
            continue
        for i in table.column(rows.ID_COLUMN).to_pylist():
            for st in studies:
                want = st.roles.get(by_id.get(i))
                if want is not None and want != o.labels[0]:
                    raise SealError(RULE_SEALED_CASES, f"stage '{stage.name}' would put case {i}, sealed as "
                                                       f"{want} ({st.sealed_by[want]}) in the study in "
                                                       f"{st.workspace}, into {stage.artifact(o.name)}: its "
                                                       "split of that database does not reproduce the sealed "
                                                       "roles (same seed and split settings needed)")

def output_seals(stage: StageDef, in_seals: Iterable[Seal]) -> dict[str, Seal]:
    """Each output's seal: its declared class and unseal policy, the union of its inputs'
    label tags (unless declared) and every artifact it derives from."""
    in_seals = list(in_seals)
    labels = tuple(sorted({t for x in in_seals for t in x.labels}))
    ancestry = tuple(sorted({x.artifact for x in in_seals} | {a for x in in_seals for a in x.ancestry}))
    return {o.name: Seal(artifact=stage.artifact(o.name), seal=o.seal,
                         labels=tuple(sorted(o.labels)) if o.labels is not None else labels,
                         unseal=o.unseal, ancestry=ancestry) for o in stage.outputs}


# ---------------------------------------------------------------------- re-runs

def _written(workspace: Path, lock: lf.Lock, stage: StageDef, outputs) -> bool:
    """Whether ``stage`` has written any of ``outputs`` here: a lock entry or any file."""
    return stage.name in lock.stages or any(artifact_path(workspace, stage.name, o).exists() for o in outputs)


def sealed_writers(defs: Definitions, workspace: Path, seal: str, lock: lf.Lock | None = None) -> list[str]:
    """Stages with outputs of class ``seal`` that have written them here (a lock entry
    or any of the files)."""
    lock = lf.load(workspace) if lock is None else lock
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
    lock = lf.load(workspace) if lock is None else lock
    ledger = {e.stage for e in unseal_ledger.load(workspace).unsealed}
    return [v.name for v in defs.stages if unsealed_after(defs, v) and (
        v.name in ledger or _written(workspace, lock, v, v.outputs))]


def spent_by(defs: Definitions, workspace: Path) -> list[str]:
    """Stages that have spent this study's sealed test labels or frozen or verified designs."""
    lock = lf.load(workspace)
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
    # the lock and the files are the authority: deleting or editing the ledger does not reset it (issue 28)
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
