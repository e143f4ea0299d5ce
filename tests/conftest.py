import numpy as np
import pytest

from wingopt.conventions import BOUNDS, INPUT_COLUMNS
from wingopt.solver import LatticeSettings, SolverConfig, WingBatch


def random_cases(n: int, seed: int) -> dict[str, np.ndarray]:
    """n cases drawn uniformly from the design box of paper Table 1 (table units)."""
    rng = np.random.default_rng(seed)
    return {c: rng.uniform(*BOUNDS[c], size=n) for c in INPUT_COLUMNS}


def random_wings(n: int, seed: int) -> WingBatch:
    return WingBatch.from_degrees(**random_cases(n, seed))


@pytest.fixture(scope="session")
def small_config():
    """A coarse lattice for property tests (properties hold at any resolution)."""
    return SolverConfig(lattice=LatticeSettings(n_chord=6, n_span=10))
