"""The labels and ancestry an output inherits; sealed cases keep their role in a new partition."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING

from wingopt.errors import SealError
from wingopt.pipeline import rows
from wingopt.pipeline.policy.rules import RULE_SEALED_CASES
from wingopt.pipeline.seals import Seal

if TYPE_CHECKING:
    from wingopt.pipeline.definitions import StageDef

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
