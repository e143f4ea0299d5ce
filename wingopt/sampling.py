"""Sampling the design box of paper Table 1: the one place a design point is drawn.

``generate`` samples the eight inputs (``INPUT_COLUMNS``) and the search the six
geometry variables (``GEOMETRY_COLUMNS``); both draw unit-cube points with a seeded
scrambled Sobol (or Latin-hypercube) engine and map them linearly onto ``BOUNDS``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from wingopt.conventions import BOUNDS

SAMPLERS = ("sobol", "lhs")


def design_box_sample(n: int, columns: Sequence[str], seed: int | Sequence[int], sampler: str = "sobol") -> np.ndarray:
    """``n`` points of the design box, one column per name in ``columns``.

    Parameters
    ----------
    n : int
        Number of points (a power of two keeps a Sobol sample balanced; any ``n`` is drawn).
    columns : sequence of str
        Names of ``BOUNDS`` (e.g. ``INPUT_COLUMNS``), in the order of the output columns.
    seed : int or sequence of int
        Seed of ``numpy.random.default_rng`` that scrambles the engine (a sequence such as
        ``[seed, stream]`` gives an independent stream).
    sampler : {"sobol", "lhs"}
        Scrambled Sobol or Latin hypercube.

    Returns
    -------
    x[n, len(columns)] : ndarray
        ``lo + u (hi - lo)`` per column, ``u`` the engine's unit-cube points [column units].
    """
    from scipy.stats import qmc  # imported here: scipy.stats is slow to import

    d = len(columns)
    rng = np.random.default_rng(seed)
    if sampler == "sobol":
        engine = qmc.Sobol(d=d, scramble=True, seed=rng)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # balance warning for n not a power of two
            u = engine.random(n)
    elif sampler == "lhs":
        u = qmc.LatinHypercube(d=d, seed=rng).random(n)
    else:
        raise ValueError(f"unknown sampler '{sampler}' ({', '.join(SAMPLERS)})")
    lo = np.array([BOUNDS[c][0] for c in columns])
    hi = np.array([BOUNDS[c][1] for c in columns])
    return lo + u * (hi - lo)
