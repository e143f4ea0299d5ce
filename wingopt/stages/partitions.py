"""Helpers shared by the stages that read split's partition tables."""

from __future__ import annotations

import numpy as np

from wingopt.conventions import ID_COLUMN
from wingopt.pipeline.errors import PipelineError
from wingopt.surrogate.bundle import targets_matrix


def labels(inputs, part: str) -> np.ndarray:
    """``y[n, 16]`` of a labelled partition, checked to be row-aligned with its features."""
    f, y = inputs[f"{part}_features"], inputs[f"{part}_labels"]
    if f.column(ID_COLUMN).to_pylist() != y.column(ID_COLUMN).to_pylist():
        raise PipelineError(f"split.{part}_features and split.{part}_labels do not hold the same case ids in the "
                            "same order")
    return targets_matrix(y)
