"""Whether a stage may read an input, however it arrived: recorded in the lock, handed by
path or ingested from an external folder, with every seal that speaks for it."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from wingopt.errors import SealError
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import rows
from wingopt.pipeline.policy.rules import (RULE_EXTERNAL, RULE_HIDDEN, RULE_LABEL_ACCESS, RULE_SEALED_CASES,
                                           RULE_UNDECLARED, RULE_UNRECORDED, RULE_UNSEAL)
from wingopt.pipeline.seals import ALL_LABELS, EXTERNAL_RESULTS, OPEN, SEALED_LABELS, Seal

if TYPE_CHECKING:
    import pyarrow as pa

    from wingopt.pipeline.definitions import StageDef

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
