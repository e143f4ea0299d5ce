"""The six partitions (paper §3.5, Table 4) and the six structured-OOD categories (SPEC §5).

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

from wingopt.conventions import GEOMETRY_COLUMNS, ID_COLUMN

OOD_CATEGORIES = ("high_aspect_ratio", "slender_low_taper_high_span", "geometry_corners", "extreme_alpha_speed",
                  "dynamics_sign_boundaries", "extreme_root_loads")

DRAW_ORDER = ("hidden", "id_test", "calibration", "validation")
STRATA = ("AR", "alpha", "V")
SPLIT_STREAM = 0x5B117  # separates the split's random stream from generate's


def robust_scale(x: np.ndarray) -> tuple[float, float]:
    """Median and 1.4826 x MAD (the standard deviation's robust estimate) of ``x[n]``; never zero."""
    med = float(np.median(x))
    mad = 1.4826 * float(np.median(np.abs(x - med)))
    return med, mad if mad > 0 else (float(np.std(x)) or 1.0)


def robust_z(x: np.ndarray) -> np.ndarray:
    """``(x - median) / (1.4826 MAD)`` of ``x[n]``."""
    med, s = robust_scale(x)
    return (x - med) / s


def ood_scores(col: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Each category's score [n] (higher: more out of distribution), in ``OOD_CATEGORIES`` order."""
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


def assign_ood(col: dict[str, np.ndarray], per_category: int) -> tuple[np.ndarray, dict[str, float]]:
    """Category index per row ``cat[n]`` (-1: not OOD) and each category's score threshold."""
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
    """Stratum of each of ``rows[m]``: the joint quantile bin ``[m]`` of ``STRATA`` among those rows."""
    code = np.zeros(len(rows), dtype=np.int64)
    for c in STRATA:
        x = col[c][rows]
        edges = np.quantile(x, np.linspace(0, 1, bins + 1)[1:-1])
        code = code * bins + np.searchsorted(edges, x, side="right")
    return code


def stratified_draw(pool: np.ndarray, codes: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """``m`` rows of ``pool`` drawn within strata in proportion to their sizes (largest remainder), sorted."""
    strata, counts = np.unique(codes, return_counts=True)
    quota = m * counts / counts.sum()
    take = np.floor(quota).astype(np.int64)
    short = m - take.sum()
    take[np.lexsort((strata, -(quota - take)))[:short]] += 1
    chosen = [pool[codes == s][rng.permutation(c)[:t]] for s, c, t in zip(strata, counts, take)]
    return np.sort(np.concatenate(chosen))


def draw_partitions(col: dict[str, np.ndarray], cat: np.ndarray, sizes: dict[str, int], seed: int,
                    bins: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The rows of every partition and each row's stratum.

    Parameters
    ----------
    col : dict of ndarray
        The database's columns [n].
    cat : ndarray
        ``assign_ood``'s category per row [n]; its OOD rows form the ``ood`` partition.
    sizes : dict
        Rows per partition (``partition_sizes``); training keeps what the draws leave.
    seed, bins : int
        The study seed (with ``SPLIT_STREAM``) and the quantile bins per stratum feature.

    Returns
    -------
    rows : dict of ndarray
        Sorted row indices of each partition.
    codes : ndarray
        Stratum per row [n] (-1 for OOD rows).
    """
    rng = np.random.default_rng([seed, SPLIT_STREAM])
    pool = np.flatnonzero(cat < 0)
    codes = np.full(len(cat), -1, dtype=np.int64)
    codes[pool] = strata_codes(col, pool, bins)
    rows = {"ood": np.flatnonzero(cat >= 0)}
    for part in DRAW_ORDER:
        drawn = stratified_draw(pool, codes[pool], sizes[part], rng)
        rows[part] = drawn
        pool = np.setdiff1d(pool, drawn, assume_unique=True)
    rows["train"] = pool
    return rows, codes
