"""Support score ``d20`` (paper Eq. D6): how far a query sits from the training data.

``d20(x) = (1/20) sum_m ||x~ - x~_(m)||_2`` over the 20 nearest training points in the
12-feature space standardised by the training mean and (population) standard deviation.

Exact and deterministic: scipy's ``cKDTree`` returns the true k nearest neighbours with
float64 Euclidean distances sorted ascending, so the mean does not depend on the
number of worker threads or on how queries are chunked. Ties between equally distant
neighbours cannot change the value.

A training point's own score leaves the point out (the 20 nearest *other* training
points), otherwise every training score would include a zero distance.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from scipy.spatial import cKDTree

from wingopt.calibration.arrays import finite_matrix
from wingopt.surrogate.scaling import Standardizer

NEIGHBOURS = 20
#: Queries per cKDTree call: bounds the [chunk, k] distance block held at once.
_CHUNK = 65_536


def _matrix(x, what: str, width: int | None = None) -> np.ndarray:
    return finite_matrix(x, what, width)


class SupportScore:
    """Mean distance to the ``k`` nearest training points, in standardised features.

    >>> s = SupportScore().fit(x_train)        # x_train[n, 12]
    >>> d20 = s.score(x_query, workers=2)       # [m]
    """

    def __init__(self, k: int = NEIGHBOURS):
        if int(k) < 1:
            raise ValueError(f"the support score needs k >= 1 neighbours, got {k}")
        self.k = int(k)

    def fit(self, x_train) -> "SupportScore":
        x = _matrix(x_train, "training features")
        if len(x) < self.k + 1:
            raise ValueError(f"the support score needs more than k = {self.k} training points, got {len(x)}")
        self.scaler_ = Standardizer.fit(x)
        self.tree_ = cKDTree(self.scaler_.transform(x))
        return self

    def score(self, x, workers: int = 1, exclude_self: bool = False) -> np.ndarray:
        """``d_k[m]`` of the queries ``x[m, p]``.

        ``exclude_self``: the queries are the training points themselves, so the first
        (zero-distance) neighbour of each is dropped and the next ``k`` are averaged.
        """
        if not hasattr(self, "tree_"):
            raise RuntimeError("SupportScore.score called before fit")
        z = self.scaler_.transform(_matrix(x, "query features", self.tree_.m))
        k = self.k + 1 if exclude_self else self.k
        out = np.empty(len(z))
        for start in range(0, len(z), _CHUNK):
            d, _ = self.tree_.query(z[start:start + _CHUNK], k=k, workers=workers)
            d = d.reshape(len(d), k)
            out[start:start + _CHUNK] = (d[:, 1:] if exclude_self else d).mean(axis=1)
        return out


def support_thresholds(d_calibration, percentiles=(50.0, 80.0, 95.0)) -> np.ndarray:
    """The calibration percentiles of the support score that bound the support bins."""
    d = np.asarray(d_calibration, dtype=np.float64)
    if d.ndim != 1 or len(d) == 0 or not np.isfinite(d).all():
        raise ValueError("support thresholds need a non-empty 1-D array of finite calibration scores")
    p = np.asarray(percentiles, dtype=np.float64)
    if np.any(np.diff(p) <= 0) or p[0] <= 0 or p[-1] >= 100:
        raise ValueError(f"support percentiles must increase strictly within (0, 100), got {list(percentiles)}")
    return np.percentile(d, p)


def support_bin(d, thresholds) -> np.ndarray:
    """Bin index per score: 0 for ``d <= t_1``, ..., ``len(t)`` for ``d > t_last``."""
    return np.searchsorted(np.asarray(thresholds, dtype=np.float64), np.asarray(d, dtype=np.float64), side="left")


def score_partitions(x: Mapping[str, np.ndarray], k: int = NEIGHBOURS, workers: int = 1, train: str = "train",
                     progress: Callable[[int, int], None] = lambda done, total: None
                     ) -> tuple[SupportScore, dict[str, np.ndarray]]:
    """The support score of every partition against the training one.

    Parameters
    ----------
    x : mapping of str to ndarray, shape [n_p, 12]
        Features of each partition (``FEATURE_COLUMNS`` order); ``x[train]`` is the
        reference set, and its own rows are scored leaving themselves out.
    k : int
        Neighbours averaged.
    workers : int
        cKDTree query threads (never changes the result).

    Returns
    -------
    support : SupportScore
        Fitted on ``x[train]``.
    d : dict of str to ndarray, shape [n_p]
        ``d_k`` of each partition's rows, in the order of ``x`` [standardised units].
    """
    support = SupportScore(k).fit(x[train])
    d = {}
    for i, (part, xp) in enumerate(x.items()):
        progress(i, len(x))
        d[part] = support.score(xp, workers=workers, exclude_self=part == train)
    progress(len(x), len(x))
    return support, d


def support_summary(d: Mapping[str, np.ndarray], thresholds) -> dict[str, dict]:
    """Per partition: ``n``, min, median, 95th percentile and max of ``d``, and the share
    of rows in each support bin (``bin_shares[len(thresholds) + 1]``)."""
    out = {}
    for part, v in d.items():
        b = np.bincount(support_bin(v, thresholds), minlength=len(thresholds) + 1) / len(v)
        out[part] = {"n": len(v), "min": float(v.min()), "p50": float(np.median(v)),
                     "p95": float(np.percentile(v, 95)), "max": float(v.max()), "bin_shares": b.tolist()}
    return out
