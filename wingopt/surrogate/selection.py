"""Model-selection metrics on the validation partition (paper Eq. 12, Eq. B9–B12).

* ``NRMSE_j = RMSE_j / s_j,train`` (``nrmse_train_sd``); the score uses its mean over the
  16 targets. Verification normalises by the sd of the external truth instead (paper
  Eq. F3, ``nrmse_truth_sd``): two quantities, two names;
* boundary sign accuracy: for each of the nine sign-sensitive targets, the share of rows
  with ``|y| <= Q_0.10^train(|y|)`` whose predicted sign is right (``np.sign``: an exact
  zero is its own sign), averaged over the targets that have such rows;
* rank quality: the mean of Spearman(CD, CD_hat) and Spearman(|C_bend|, |C_bend_hat|);
* ``S = mean NRMSE + 0.15 (1 - A_boundary) + 0.15 (1 - R_rank)``, lower is better;
* the ensemble is retained when its score is within 5% of the lowest.

The decision is ``Selection``, the schema of the artifact ``train.selection``: what the
stages downstream read (``calibrate``), so that ``train.metrics`` stays for people.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict
from scipy.stats import spearmanr

from wingopt.conventions import ENSEMBLE, SURROGATE_MODELS, TARGET_COLUMNS

SIGN_TARGETS = ("Cm_alpha", "Cl_p", "Cm_q", "F_YV", "F_ZW", "M_alpha", "N_beta", "L_p", "N_r")
BOUNDARY_QUANTILE = 0.10
WEIGHT_BOUNDARY = 0.15
WEIGHT_RANK = 0.15
RETENTION = 0.05
PREFERRED = ENSEMBLE


class Selection(BaseModel):
    """``train.selection``: the model the retention rule selected on validation.

    Read with ``Selection.model_validate(inputs.selection)``; stored as
    ``model_dump(mode="json")``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    selected: Literal[SURROGATE_MODELS]  # type: ignore[valid-type]


def rmse(y: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Per-column root-mean-square error ``sqrt(mean_i (y_ij - pred_ij)^2)``.

    Parameters
    ----------
    y, pred : ndarray, shape [n, p]
        Truth and prediction, in the same (physical) units.

    Returns
    -------
    rmse[p] : ndarray
        In the units of ``y``.
    """
    return np.sqrt(np.mean((y - pred) ** 2, axis=0))


def nrmse_train_sd(y: np.ndarray, pred: np.ndarray, s_train: np.ndarray) -> np.ndarray:
    """NRMSE normalised by the *training* sd: ``RMSE_j / s_j,train`` (paper Eq. B9, Eq. 12, Table 5).

    Used by model selection (validation) and by ``evaluate`` (ID test, OOD).

    Parameters
    ----------
    y, pred : ndarray, shape [n, 16]
        Labels and predictions, physical units, ``TARGET_COLUMNS`` order.
    s_train : ndarray, shape [16]
        Population sd of each target on the training partition (physical units).

    Returns
    -------
    nrmse[16] : ndarray
        Dimensionless.
    """
    return rmse(y, pred) / s_train


def nrmse_truth_sd(y: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """NRMSE normalised by the sd of the *truth itself* (paper Eq. F3, verification):
    ``RMSE_j / sd_j(y)``, the sd with ``ddof = 0`` over the rows given; NaN for a column
    whose truth is constant (no spread to normalise by).

    Parameters
    ----------
    y, pred : ndarray, shape [n, p]
        External truth (e.g. the solver at the frozen operating points) and prediction,
        same units, any number ``p`` of columns.

    Returns
    -------
    nrmse[p] : ndarray
        Dimensionless; NaN where ``sd_j(y) = 0``.
    """
    sd = y.std(axis=0)
    return rmse(y, pred) / np.where(sd > 0, sd, np.nan)


def r2(y: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Per-column coefficient of determination ``1 - SS_res / SS_tot`` (NaN for a constant
    column of ``y``): y, pred [n, p] -> [p], dimensionless."""
    ss_res = np.sum((y - pred) ** 2, axis=0)
    ss_tot = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    return 1.0 - ss_res / np.where(ss_tot > 0, ss_tot, np.nan)


def boundary_thresholds(y_train: np.ndarray) -> dict[str, float]:
    """``Q_0.10`` of the training ``|y|`` of each sign-sensitive target."""
    return {t: float(np.quantile(np.abs(y_train[:, TARGET_COLUMNS.index(t)]), BOUNDARY_QUANTILE))
            for t in SIGN_TARGETS}


def boundary_accuracy(y: np.ndarray, pred: np.ndarray, thresholds: dict[str, float]) -> tuple[float, dict]:
    """Mean over the sign targets of the sign accuracy on their near-zero rows, and each one's."""
    per = {}
    for t, q in thresholds.items():
        j = TARGET_COLUMNS.index(t)
        near = np.abs(y[:, j]) <= q
        per[t] = float(np.mean(np.sign(pred[near, j]) == np.sign(y[near, j]))) if near.any() else float("nan")
    valid = [v for v in per.values() if np.isfinite(v)]
    return (float(np.mean(valid)) if valid else float("nan")), per


def rank_quality(y: np.ndarray, pred: np.ndarray) -> float:
    d, b = TARGET_COLUMNS.index("CD"), TARGET_COLUMNS.index("C_bend")
    return 0.5 * (float(spearmanr(y[:, d], pred[:, d]).statistic)
                  + float(spearmanr(np.abs(y[:, b]), np.abs(pred[:, b])).statistic))


def composite_score(mean_nrmse: float, boundary: float, rank: float) -> float:
    return mean_nrmse + WEIGHT_BOUNDARY * (1.0 - boundary) + WEIGHT_RANK * (1.0 - rank)


def evaluate(y: np.ndarray, pred: np.ndarray, s_train: np.ndarray, thresholds: dict[str, float]) -> dict:
    """Every selection metric of one model's predictions ``pred[n, 16]``."""
    per_target = nrmse_train_sd(y, pred, s_train)
    boundary, per_boundary = boundary_accuracy(y, pred, thresholds)
    rank = rank_quality(y, pred)
    return {"val_nrmse": float(per_target.mean()), "boundary": boundary, "rank": rank,
            "score": composite_score(float(per_target.mean()), boundary, rank),
            "nrmse_per_target": dict(zip(TARGET_COLUMNS, map(float, per_target))),
            "r2_per_target": dict(zip(TARGET_COLUMNS, map(float, r2(y, pred)))),
            "boundary_per_target": per_boundary}


def evaluate_models(y_val: np.ndarray, predictions: Mapping[str, np.ndarray], y_train: np.ndarray,
                    s_train: np.ndarray) -> tuple[dict[str, float], dict[str, dict]]:
    """The boundary thresholds (from the training labels) and every model's ``evaluate``.

    Parameters
    ----------
    y_val : ndarray, shape [n, 16]
        Validation labels, physical units.
    predictions : mapping of str to ndarray, shape [n, 16]
        Each model's validation predictions, physical units.
    y_train : ndarray, shape [m, 16]
        Training labels (for the thresholds ``Q_0.10(|y|)`` only).
    s_train : ndarray, shape [16]
        Training sd of each target.

    Returns
    -------
    thresholds : dict
        ``boundary_thresholds(y_train)``.
    evals : dict
        Per model, ``evaluate(y_val, pred, s_train, thresholds)``.
    """
    thresholds = boundary_thresholds(y_train)
    return thresholds, {m: evaluate(y_val, p, s_train, thresholds) for m, p in predictions.items()}


def choose(evals: Mapping[str, dict]) -> Selection:
    """The retention rule (``select``) on the models' composite scores; ``ValueError``
    if no model has a finite score."""
    return Selection(selected=select({m: e["score"] for m, e in evals.items()}))


def select(scores: dict[str, float], preferred: str = PREFERRED, tolerance: float = RETENTION) -> str:
    """The preferred model if its score is within ``tolerance`` of the lowest, else the lowest.

    Ties of the lowest score go to the name that sorts first, so the choice is deterministic.
    A model whose score is not finite (e.g. a constant prediction has no Spearman rank)
    is never selected.
    """
    best_name = best_model(scores)
    if np.isfinite(scores.get(preferred, np.nan)) and scores[preferred] <= (1.0 + tolerance) * scores[best_name]:
        return preferred
    return best_name


def best_model(scores: dict[str, float]) -> str:
    """The name with the lowest finite score (ties: the name that sorts first)."""
    finite = sorted(k for k, v in scores.items() if np.isfinite(v))
    if not finite:
        raise ValueError("no model has a finite validation score")
    return min(finite, key=lambda k: scores[k])
