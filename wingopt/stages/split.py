"""Stage ``split`` (SPEC §5, paper §3.4, Table 3): six partitions, six OOD categories.

First the structured-OOD set: six disjoint categories of equal size, each taking the
rows with the highest score among those not yet taken, in this order (scores use robust
standardisation ``z = (x - median) / (1.4826 MAD)``):

1. ``high_aspect_ratio``: ``z(AR)``;
2. ``slender_low_taper_high_span``: ``(z(b) - z(c_r) - z(taper)) / 3``;
3. ``geometry_corners``: ``min_k |z_k|`` over the six geometry inputs (every one of
   them far from its median, i.e. near a corner of the box);
4. ``extreme_alpha_speed``: ``hypot(z(alpha), z(V))``;
5. ``dynamics_sign_boundaries``: ``-min(|F_YV|/s, |N_beta|/s, |N_r|/s)``, ``s`` the
   robust scale of each (closest to a sign change);
6. ``extreme_root_loads``: ``max |z|`` of ``C_shear, C_bend, C_twist``.

Ties go to the smaller case id. The remaining rows are stratified by quartile bins
(``strata_bins``) of AR, alpha and V; the hidden pool is drawn first, then ID test,
calibration and validation, and training keeps the rest, each draw proportional to the
strata (largest remainder) and seeded.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.conventions import FEATURE_COLUMNS, GEOMETRY_COLUMNS, ID_COLUMN, PARTITIONS, TARGET_COLUMNS
from wingopt.pipeline.definitions import partition_sizes

OOD_CATEGORIES = ("high_aspect_ratio", "slender_low_taper_high_span", "geometry_corners", "extreme_alpha_speed",
                  "dynamics_sign_boundaries", "extreme_root_loads")

DRAW_ORDER = ("hidden", "id_test", "calibration", "validation")
STRATA = ("AR", "alpha", "V")
_SPLIT_STREAM = 0x5B117  # separates the split's random stream from generate's


def robust_scale(x: np.ndarray) -> tuple[float, float]:
    """Median and 1.4826 x MAD (the standard deviation's robust estimate); never zero."""
    med = float(np.median(x))
    mad = 1.4826 * float(np.median(np.abs(x - med)))
    return med, mad if mad > 0 else (float(np.std(x)) or 1.0)


def robust_z(x: np.ndarray) -> np.ndarray:
    med, s = robust_scale(x)
    return (x - med) / s


def ood_scores(col: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    z = {c: robust_z(col[c]) for c in (*GEOMETRY_COLUMNS, "AR", "alpha", "V", "C_shear", "C_bend", "C_twist")}
    near = [np.abs(col[c]) / robust_scale(np.abs(col[c]))[1] for c in ("F_YV", "N_beta", "N_r")]
    return {
        "high_aspect_ratio": z["AR"],
        "slender_low_taper_high_span": (z["b"] - z["c_r"] - z["taper"]) / 3.0,
        "geometry_corners": np.min(np.abs(np.stack([z[c] for c in GEOMETRY_COLUMNS])), axis=0),
        "extreme_alpha_speed": np.hypot(z["alpha"], z["V"]),
        "dynamics_sign_boundaries": -np.min(np.stack(near), axis=0),
        "extreme_root_loads": np.max(np.abs(np.stack([z[c] for c in ("C_shear", "C_bend", "C_twist")])), axis=0),
    }


def assign_ood(col: dict[str, np.ndarray], per_category: int) -> tuple[np.ndarray, dict]:
    """Category index per row (-1: not OOD) and each category's score threshold."""
    n = len(col[ID_COLUMN])
    cat = np.full(n, -1, dtype=np.int64)
    rank = np.argsort(np.argsort(col[ID_COLUMN], kind="stable"), kind="stable")
    thresholds = {}
    for k, (name, score) in enumerate(ood_scores(col).items()):
        free = np.flatnonzero(cat < 0)
        order = free[np.lexsort((rank[free], -score[free]))][:per_category]
        cat[order] = k
        thresholds[name] = float(score[order].min())
    return cat, thresholds


def strata_codes(col: dict[str, np.ndarray], rows: np.ndarray, bins: int) -> np.ndarray:
    code = np.zeros(len(rows), dtype=np.int64)
    for c in STRATA:
        x = col[c][rows]
        edges = np.quantile(x, np.linspace(0, 1, bins + 1)[1:-1])
        code = code * bins + np.searchsorted(edges, x, side="right")
    return code


def stratified_draw(pool: np.ndarray, codes: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """``m`` rows of ``pool`` drawn within strata in proportion to their sizes."""
    strata, counts = np.unique(codes, return_counts=True)
    quota = m * counts / counts.sum()
    take = np.floor(quota).astype(np.int64)
    short = m - take.sum()
    take[np.lexsort((strata, -(quota - take)))[:short]] += 1
    chosen = [pool[codes == s][rng.permutation(c)[:t]] for s, c, t in zip(strata, counts, take)]
    return np.sort(np.concatenate(chosen))


def _summary(col, rows) -> dict:
    return {c: {"mean": float(col[c][rows].mean()), "min": float(col[c][rows].min()),
                "max": float(col[c][rows].max())} for c in FEATURE_COLUMNS}


def run(inputs, params, ctx):
    db = inputs["database"]
    n = db.num_rows
    sizes = partition_sizes(n)
    col = {c: db.column(c).to_numpy() for c in db.column_names}
    per = sizes["ood"] // len(OOD_CATEGORIES)
    cat, thresholds = assign_ood(col, per)
    ctx.progress("partitioning", 1, 3)

    rng = np.random.default_rng([params["study"]["seed"], _SPLIT_STREAM])
    bins = params["split"]["strata_bins"]
    pool = np.flatnonzero(cat < 0)
    codes_all = np.full(n, -1, dtype=np.int64)
    codes_all[pool] = strata_codes(col, pool, bins)
    rows = {"ood": np.flatnonzero(cat >= 0)}
    for part in DRAW_ORDER:
        drawn = stratified_draw(pool, codes_all[pool], sizes[part], rng)
        rows[part] = drawn
        pool = np.setdiff1d(pool, drawn, assume_unique=True)
    rows["train"] = pool
    ctx.progress("partitioning", 2, 3)

    outputs = {}
    id_col = db.column(ID_COLUMN)
    for part in PARTITIONS:
        r = rows[part]
        feats = {ID_COLUMN: id_col.take(r), **{c: col[c][r] for c in FEATURE_COLUMNS}}
        if part == "ood":
            feats["ood_category"] = pa.array([OOD_CATEGORIES[k] for k in cat[r]])
        outputs[f"{part}_features"] = pa.table(feats)
        outputs[f"{part}_labels"] = pa.table({ID_COLUMN: id_col.take(r), **{c: col[c][r] for c in TARGET_COLUMNS}})
    ctx.progress("partitioning", 3, 3)
    outputs["metrics"] = {
        "n_cases": n,
        "sizes": {p: int(len(rows[p])) for p in PARTITIONS},
        "ood_categories": {name: {"rows": int((cat == k).sum()), "score_threshold": thresholds[name]}
                           for k, name in enumerate(OOD_CATEGORIES)},
        "strata": {"features": list(STRATA), "bins": bins, "count": int(len(np.unique(codes_all[codes_all >= 0])))},
        "feature_summary": {p: _summary(col, rows[p]) for p in PARTITIONS},
    }
    return outputs
