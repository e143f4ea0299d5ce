"""The five surrogates fitted on one training partition (paper §3.6–3.7, App. B).

The networks (dual-head ensemble and compact MLP) are trained jointly, then ridge and the
16 LightGBM regressors; all learn standardised targets (training statistics) and end in
one ``Bundle``. ``physics_single`` is member 0 of the ensemble, not a separate fit.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wingopt.surrogate.settings import LightGBMSettings
from wingopt.surrogate.baselines import Ridge, fit_lightgbm
from wingopt.surrogate.bundle import Bundle
from wingopt.surrogate.fit import FitConfig, FitResult, fit_networks
from wingopt.surrogate.priors import PhysicsPrior
from wingopt.surrogate.scaling import Standardizer

#: ``progress(task, done, total)``, as a stage's context hands it down.
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class FittedSuite:
    """Every fitted model, the networks' training record, and the wall times [s]."""

    bundle: Bundle
    networks: FitResult
    ridge_seconds: float
    lightgbm_seconds: float

    @property
    def train_seconds(self) -> float:
        return self.networks.seconds + self.ridge_seconds + self.lightgbm_seconds


def learned_targets(y: np.ndarray, x: np.ndarray, sy: Standardizer, prior: PhysicsPrior | None) -> np.ndarray:
    """What the models learn: the standardised targets, less the prior's offset and divided
    by its ``scale`` (``train.prior_scaling = residual``) when there is one."""
    z = sy.transform(y)
    return z if prior is None else prior.learned(z, x, sy.std)


def fit_suite(x: np.ndarray, y: np.ndarray, x_val: np.ndarray, y_val: np.ndarray, config: FitConfig,
              ridge_alpha: float, lightgbm: LightGBMSettings, threads: int = 1,
              progress: Progress = lambda task, done, total: None, priors=(),
              prior_scaling: str = "label") -> FittedSuite:
    """Fit all five surrogates on the training rows; the validation rows only pick the
    networks' best epochs.

    Parameters
    ----------
    x, x_val : ndarray, shape [n, 12] and [m, 12]
        Training and validation features, ``FEATURE_COLUMNS`` order, table units.
    y, y_val : ndarray, shape [n, 16] and [m, 16]
        Their labels, ``TARGET_COLUMNS`` order, physical units.
    config : FitConfig
        The network run (``FitConfig.from_settings``); its seed also seeds LightGBM.
    ridge_alpha : float
        Ridge penalty on standardised data.
    lightgbm : LightGBMSettings
        The ``[lightgbm]`` section.
    threads : int
        LightGBM threads for fitting and predicting (never changes results).
    priors : sequence of str
        Groups of ``wingopt.surrogate.priors.GROUPS`` (``train.priors``): their
        closed-form baselines are fitted on the training rows and every model learns the
        standardised correction to them. Empty: the paper's models.
    prior_scaling : str
        ``train.prior_scaling``: ``residual`` divides each prior target's correction by its
        training sd (``PhysicsPrior.scale_residuals``); ``label`` keeps the labels' sd.

    Raises
    ------
    DivergedError
        The networks' training loss or validation error stopped being finite.
    """
    sx, sy = Standardizer.fit(x), Standardizer.fit(y)
    prior = PhysicsPrior(priors).fit(x, y) if priors else None
    if prior is not None and prior_scaling == "residual":
        prior.scale_residuals(sy.transform(y), x, sy.std)
    zx, zy, zy_val = sx.transform(x), learned_targets(y, x, sy, prior), learned_targets(y_val, x_val, sy, prior)
    networks = fit_networks(zx, zy, sx.transform(x_val), zy_val, config,
                            progress=lambda done, total: progress("training networks (epochs)", done, total))
    t0 = time.perf_counter()
    ridge = Ridge.fit(zx, zy, ridge_alpha)
    t1 = time.perf_counter()
    boosters = fit_lightgbm(x, zy, lightgbm, config.seed, threads=threads,
                            progress=lambda done, total: progress("fitting LightGBM (targets)", done, total))
    t2 = time.perf_counter()
    bundle = Bundle(x_scaler=sx, y_scaler=sy, ensemble=networks.ensemble, compact=networks.compact, ridge=ridge,
                    lightgbm=boosters, threads=threads, prior=prior)
    return FittedSuite(bundle=bundle, networks=networks, ridge_seconds=t1 - t0, lightgbm_seconds=t2 - t1)


def refit_networks(bundle: Bundle, x: np.ndarray, y: np.ndarray, x_val: np.ndarray, y_val: np.ndarray,
                   config: FitConfig, warm: bool = True,
                   progress: Progress = lambda task, done, total: None) -> tuple[Bundle, FitResult]:
    """The bundle with its two networks trained again on ``x, y`` (sequential acquisition):
    the scalers and the physics prior stay those of ``bundle`` (fitted on the study's
    training rows), ridge and LightGBM are kept; ``warm``: start from its networks' weights,
    else from a fresh seeded initialisation. Returns the new bundle and the fit."""
    zy, zy_val = learned_targets(y, x, bundle.y_scaler, bundle.prior), learned_targets(y_val, x_val, bundle.y_scaler,
                                                                                       bundle.prior)
    fit = fit_networks(bundle.x_scaler.transform(x), zy, bundle.x_scaler.transform(x_val), zy_val, config,
                       progress=lambda done, total: progress("acquisition: training networks (epochs)", done, total),
                       start=(bundle.ensemble, bundle.compact) if warm else None)
    return dataclasses.replace(bundle, ensemble=fit.ensemble, compact=fit.compact), fit
