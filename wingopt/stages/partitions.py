"""Helpers shared by the stages that read split's partitions and train's predictions."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.conventions import ENSEMBLE, ID_COLUMN
from wingopt.pipeline.contract import StageInputs
from wingopt.errors import PipelineError
from wingopt.surrogate.bundle import targets_matrix


def labels(inputs: StageInputs, part: str) -> np.ndarray:
    """``y[n, 16]`` of a labelled partition (the ``<part>_features`` and ``<part>_labels``
    fields of a stage's inputs), checked to be row-aligned with its features."""
    f, y = getattr(inputs, f"{part}_features"), getattr(inputs, f"{part}_labels")
    if f.column(ID_COLUMN).to_pylist() != y.column(ID_COLUMN).to_pylist():
        raise PipelineError(f"split.{part}_features and split.{part}_labels do not hold the same case ids in the "
                            "same order")
    return targets_matrix(y)


def group_rows(table: pa.Table, keys: tuple[str, ...]) -> dict[tuple, np.ndarray]:
    """Row indices of each combination of the ``keys`` columns, in stored order; the keys
    are the columns' values as Python objects."""
    names, code = [], np.zeros(table.num_rows, dtype=np.int64)
    for k in keys:  # one integer code per key combination
        if table.column(k).null_count:
            raise PipelineError(f"column {k} holds missing values")
        values, inverse = np.unique(table.column(k).to_numpy(zero_copy_only=False), return_inverse=True)
        names.append(values)
        code = code * len(values) + inverse
    order = np.argsort(code, kind="stable")  # stable: rows keep their stored order
    out = {}
    for rows in np.split(order, np.flatnonzero(np.diff(code[order])) + 1) if len(order) else []:
        c, key = int(code[rows[0]]), []
        for values in reversed(names):
            c, r = divmod(c, len(values))
            key.append(values[r].item() if isinstance(values[r], np.generic) else values[r])
        out[tuple(reversed(key))] = rows
    return out


class StoredPredictions:
    """``train.predictions`` and ``train.ensemble_sigma`` as ``[n, 16]`` matrices per
    partition (and model), checked to hold each partition's cases in split's order.

    ``ids``: the case ids of each partition whose rows are used, from split's features.
    """

    def __init__(self, predictions: pa.Table, sigma: pa.Table, ids: dict[str, list]):
        self.ids = ids
        self._pred = self._index(predictions, ("partition", "model"), "train.predictions")
        self._sigma = self._index(sigma, ("partition",), "train.ensemble_sigma")

    def _index(self, table: pa.Table, keys: tuple[str, ...], what: str) -> dict:
        case = table.column(ID_COLUMN).to_numpy(zero_copy_only=False)
        y = targets_matrix(table)
        out = {}
        for key, rows in group_rows(table, keys).items():
            expected = self.ids.get(key[0])
            if expected is not None and case[rows].tolist() != expected:
                raise PipelineError(f"{what} does not hold the cases of partition {key[0]} in split's order")
            out[key] = y[rows]
        return out

    def mean(self, part: str, model: str = ENSEMBLE) -> np.ndarray:
        try:
            return self._pred[(part, model)]
        except KeyError:
            raise PipelineError(f"train.predictions holds no {model} predictions of partition {part}") from None

    def sigma(self, part: str) -> np.ndarray:
        try:
            return self._sigma[(part,)]
        except KeyError:
            raise PipelineError(f"train.ensemble_sigma holds no rows of partition {part}") from None


