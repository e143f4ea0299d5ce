"""Stage ``ingest`` (SPEC §4): validate raw solver tables and build the database.

Reads three tables keyed by ``case_id`` — inputs, aerodynamics/loads, dynamics — from
``generate`` or from an external solver's folder (the runner hands either under the same
input names; schema in docs/pipeline.md; the ``tornado`` format maps Tornado's axis signs,
:mod:`wingopt.data.tornado`). The checks are :mod:`wingopt.data.validation`'s, and no two
rows may be the same case under two ids (``rows.TOLERANCE``, docs/pipeline.md "Case
identity"). Any failure refuses the whole ingest with a report of every bad id and its
reasons; nothing is dropped or altered.
"""

from __future__ import annotations


from wingopt.conventions import ID_COLUMN, TARGET_COLUMNS
from wingopt.data.drag import induced_part
from wingopt.data.tornado import from_tornado
from wingopt.data.validation import REQUIRED, check_tables, database_table, schema_errors
from wingopt.pipeline.contract import Context, stage_contract
from wingopt.errors import StageFailed, first_of, printable
from wingopt.pipeline.rows import TOLERANCE, near_pairs, normalise


#: The stage's contract, derived from its declaration in stages.toml (inputs, parameter
#: sections and outputs are declared there once).
IngestInputs, IngestParams, IngestOutputs = stage_contract("ingest")


def _refuse_near_duplicates(cols: dict) -> None:
    """Two rows that are the same case (every input within ``rows.TOLERANCE`` of its box
    width) under two ids would be split into different partitions, one twin's labels
    then standing in for the other's: refused, whatever the ids."""
    n, pair, lower = near_pairs(normalise(cols))
    if n:
        ids = cols[ID_COLUMN].tolist()
        a, b = (printable(repr(ids[k])) for k in pair)
        raise StageFailed(f"ingest refused: {'at least ' if lower else ''}{n} pair(s) of near-identical cases "
                          f"(every input within {TOLERANCE:g} of its design-box range), e.g. ids {a} and {b}; "
                          "a case is one case whatever its id: keep one row of each")


def run(inputs: IngestInputs, params: IngestParams, ctx: Context) -> IngestOutputs:
    p = params.ingest
    tables = {name: getattr(inputs, name) for name in REQUIRED}
    errors = schema_errors(tables)
    if errors:
        raise StageFailed(f"ingest refused: {first_of(errors)}", errors)
    if p.format == "tornado":
        tables = from_tornado(tables)
    if p.drag == "induced":
        tables = induced_part(tables)
    cols, bad = check_tables(tables, p.rtol)
    if bad:
        n = len(set().union(*(set(tables[k].column(ID_COLUMN).to_pylist()) for k in REQUIRED)))
        report = [f"id {i}: {'; '.join(bad[i])}" for i in sorted(bad)]
        raise StageFailed(f"ingest refused: {len(bad)} bad case(s) of {n}; first: {report[0]}", report)
    _refuse_near_duplicates(cols)
    database = database_table(cols)
    metrics = {
        "n_cases": database.num_rows,
        "format": p.format,
        **({"drag": "the induced part (CD_induced) of a total-drag table"} if p.drag == "induced" else {}),
        "source": "external" if p.source else "generate",
        "checks": ["columns", "ids", "finite", "bounds", "decoder"],
        "decoder_rtol": p.rtol,
        "target_ranges": {c: [float(cols[c].min()), float(cols[c].max())] for c in TARGET_COLUMNS},
    }
    return IngestOutputs(database=database, metrics=metrics)
