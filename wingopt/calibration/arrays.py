"""The one validator of the float arrays the calibration takes: 2-D, of the right width
and length, finite. Every bad array is a ``ValueError`` naming what it is."""

from __future__ import annotations

import numpy as np


def finite_matrix(x, what: str, width: int | None = None, n: int | None = None, non_empty: bool = False,
                  note: str = "") -> np.ndarray:
    """``x`` as a float64 ``[n, width]`` array; ``note`` is added to the shape message
    (e.g. the column order the width refers to)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or (width is not None and x.shape[1] != width) or (non_empty and len(x) == 0):
        want = f"an [n, {width}]" if width is not None else ("a non-empty 2-D" if non_empty else "a 2-D")
        raise ValueError(f"{what} must be {want} array{note}, got shape {x.shape}")
    if n is not None and len(x) != n:
        raise ValueError(f"{what} has {len(x)} rows, expected {n}")
    if not np.isfinite(x).all():
        raise ValueError(f"{what} holds NaN or infinite values")
    return x
