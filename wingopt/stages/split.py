"""Stage ``split`` (SPEC §5, paper §3.5, Table 4): six partitions, six OOD categories.

The rules (OOD category scores, strata, draw order) are :mod:`wingopt.data.splitting`'s;
this stage cuts the database into each partition's feature and label tables.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.conventions import FEATURE_COLUMNS, ID_COLUMN, PARTITIONS, TARGET_COLUMNS
from wingopt.data.splitting import OOD_CATEGORIES, STRATA, assign_ood, draw_partitions
from wingopt.pipeline.contract import Context, stage_contract
from wingopt.pipeline.settings import partition_sizes


#: The stage's contract, derived from its declaration in stages.toml (inputs, parameter
#: sections and outputs are declared there once).
SplitInputs, SplitParams, SplitOutputs = stage_contract("split")


def _summary(col: dict[str, np.ndarray], rows: np.ndarray) -> dict:
    return {c: {"mean": float(col[c][rows].mean()), "min": float(col[c][rows].min()),
                "max": float(col[c][rows].max())} for c in FEATURE_COLUMNS}


def _partition_tables(db: pa.Table, col: dict[str, np.ndarray], rows: dict[str, np.ndarray],
                      cat: np.ndarray) -> dict[str, pa.Table]:
    """``<partition>_features`` (with ``ood_category`` for the OOD rows) and ``<partition>_labels``."""
    out = {}
    id_col = db.column(ID_COLUMN)
    for part in PARTITIONS:
        r = rows[part]
        feats = {ID_COLUMN: id_col.take(r), **{c: col[c][r] for c in FEATURE_COLUMNS}}
        if part == "ood":
            feats["ood_category"] = pa.array([OOD_CATEGORIES[k] for k in cat[r]])
        out[f"{part}_features"] = pa.table(feats)
        out[f"{part}_labels"] = pa.table({ID_COLUMN: id_col.take(r), **{c: col[c][r] for c in TARGET_COLUMNS}})
    return out


def run(inputs: SplitInputs, params: SplitParams, ctx: Context) -> SplitOutputs:
    db = inputs.database
    n = db.num_rows
    sizes = partition_sizes(n)
    col = {c: db.column(c).to_numpy() for c in db.column_names}
    cat, thresholds = assign_ood(col, sizes["ood"] // len(OOD_CATEGORIES))
    ctx.progress("partitioning", 1, 3)
    bins = params.split.strata_bins
    rows, codes = draw_partitions(col, cat, sizes, params.study.seed, bins)
    ctx.progress("partitioning", 2, 3)
    tables = _partition_tables(db, col, rows, cat)
    ctx.progress("partitioning", 3, 3)
    metrics = {
        "n_cases": n,
        "sizes": {p: int(len(rows[p])) for p in PARTITIONS},
        "ood_categories": {name: {"rows": int((cat == k).sum()), "score_threshold": thresholds[name]}
                           for k, name in enumerate(OOD_CATEGORIES)},
        "strata": {"features": list(STRATA), "bins": bins, "count": int(len(np.unique(codes[codes >= 0])))},
        "feature_summary": {p: _summary(col, rows[p]) for p in PARTITIONS},
    }
    return SplitOutputs(**tables, metrics=metrics)
