"""Directional sign coexistence (paper §4.3, Fig. 18).

How often the training data show weathercock stability (``N_beta > 0``) and yaw damping
(``N_r < 0``), alone and together, and how often the global joint certificate proves
them for unseen candidates (lower bound of ``N_beta`` above zero, upper bound of ``N_r``
below zero). Signs are this project's (``docs/conventions.md``).
"""

from __future__ import annotations

import numpy as np

from wingopt.conventions import TARGET_COLUMNS

N_BETA, N_R = TARGET_COLUMNS.index("N_beta"), TARGET_COLUMNS.index("N_r")


def directional_signs(y_train: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> dict[str, float]:
    """Shares of training rows with each sign, and of candidates certified for it.

    Parameters
    ----------
    y_train : ndarray, shape [n, 16]
        Training labels, ``TARGET_COLUMNS`` order [N m/rad, N m s/rad for N_r].
    lo, hi : ndarray, shape [m, 16]
        Certificate bounds of the candidates (e.g. the hidden pool), same units.

    Returns
    -------
    dict
        ``train_n_beta_positive``, ``train_n_r_negative``, ``train_both``,
        ``hidden_n_beta_certified``, ``hidden_n_r_certified``, ``hidden_both_certified``,
        each a share in [0, 1].
    """
    stable, damped = y_train[:, N_BETA] > 0, y_train[:, N_R] < 0
    stable_c, damped_c = lo[:, N_BETA] > 0, hi[:, N_R] < 0
    return {
        "train_n_beta_positive": float(np.mean(stable)),
        "train_n_r_negative": float(np.mean(damped)),
        "train_both": float(np.mean(stable & damped)),
        "hidden_n_beta_certified": float(np.mean(stable_c)),
        "hidden_n_r_certified": float(np.mean(damped_c)),
        "hidden_both_certified": float(np.mean(stable_c & damped_c)),
    }
