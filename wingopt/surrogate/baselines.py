"""Baselines on the same splits (paper §3.7, App. B): ridge and 16 LightGBM regressors.

Both learn standardised targets (training-partition statistics), like the networks, so
every model is scored on the same footing. Ridge takes standardised inputs; LightGBM
takes the raw features, since trees do not depend on the scale of a feature.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wingopt.surrogate.settings import LightGBMSettings


@dataclass(frozen=True)
class Ridge:
    """Multi-output ridge ``y = x W + c`` fitted on standardised data.

    ``coef[12, 16]``, ``intercept[16]``; the penalty ``alpha ||W||^2`` does not touch
    the intercept.
    """

    coef: np.ndarray
    intercept: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, alpha: float) -> "Ridge":
        xm, ym = x.mean(axis=0), y.mean(axis=0)
        xc, yc = x - xm, y - ym
        coef = np.linalg.solve(xc.T @ xc + alpha * np.eye(x.shape[1]), xc.T @ yc)
        return cls(coef=coef, intercept=ym - xm @ coef)

    def predict(self, x: np.ndarray) -> np.ndarray:
        return x @ self.coef + self.intercept


def lightgbm_params(settings: LightGBMSettings, seed: int, threads: int) -> dict:
    """LightGBM's parameter dict from the ``[lightgbm]`` settings, made deterministic."""
    return {
        "objective": "regression",
        "learning_rate": settings.learning_rate,
        "num_leaves": settings.num_leaves,
        "min_child_samples": settings.min_child_samples,
        "feature_fraction": settings.feature_fraction,
        "lambda_l2": settings.lambda_l2,
        "seed": seed,
        "deterministic": True,
        "force_col_wise": True,
        "num_threads": threads,
        "verbosity": -1,
    }


def fit_lightgbm(x: np.ndarray, y: np.ndarray, settings: LightGBMSettings, seed: int, threads: int = 1,
                 progress: Callable[[int, int], None] = lambda done, total: None) -> list[str]:
    """One booster per target column of ``y``; returns their model texts.

    Parameters
    ----------
    x : ndarray, shape [n, 12]
        Raw features (trees do not depend on a feature's scale).
    y : ndarray, shape [n, p]
        Standardised targets; target ``j`` uses seed ``seed + j``.
    settings : LightGBMSettings
        The ``[lightgbm]`` section (a plain dict of the same keys is validated into one).
    threads : int
        LightGBM threads; results do not depend on it (``deterministic``).
    """
    import lightgbm as lgb

    settings = LightGBMSettings.model_validate(settings)
    texts = []
    for j in range(y.shape[1]):
        booster = lgb.train(lightgbm_params(settings, seed + j, threads), lgb.Dataset(x, y[:, j], free_raw_data=True),
                            num_boost_round=settings.n_trees)
        texts.append(model_text(booster))
        progress(j + 1, y.shape[1])
    return texts


def model_text(booster) -> str:
    """The booster's model text without its ``[num_threads: N]`` line: the trees do not
    depend on the thread count (``deterministic``), so neither does the stored model."""
    return "\n".join(line for line in booster.model_to_string().split("\n")
                     if not line.startswith("[num_threads:"))


def predict_lightgbm(texts: list[str], x: np.ndarray, threads: int = 1) -> np.ndarray:
    """Predictions ``[n, n_targets]``; rows are independent, so ``threads`` never changes them."""
    import lightgbm as lgb

    return np.stack([lgb.Booster(model_str=t).predict(x, num_threads=threads) for t in texts], axis=1)
