"""Stage ``train`` (SPEC §6; paper §3.6–3.7, App. B, Table 5).

Fits, on the training partition only, the physics-structured dual-head ensemble jointly
with the compact MLP, then ridge and the 16 LightGBM regressors
(``wingopt.surrogate.suite``); scores all five models on the validation partition (paper
Eq. 12) and selects one with the 5% retention rule (``wingopt.surrogate.selection``),
recorded in ``train.selection`` for the stages downstream. It reads train and validation
labels and nothing else; the features of the other partitions are only predicted, so
that evaluation never re-runs training.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.conventions import ID_COLUMN, PARTITIONS, TARGET_COLUMNS
from wingopt.pipeline.contract import Context, stage_contract
from wingopt.errors import ConfigError, PipelineError
from wingopt.stages.partitions import labels
from wingopt.surrogate import selection
from wingopt.surrogate.bundle import Bundle, features_matrix
from wingopt.surrogate.fit import DivergedError, FitConfig, resolve_device
from wingopt.surrogate.suite import FittedSuite, fit_suite


#: The stage's contract, derived from its declaration in stages.toml (inputs, parameter
#: sections and outputs are declared there once).
TrainInputs, TrainParams, TrainOutputs = stage_contract("train")


#: One partition's predictions: case ids, every model's ``y[n, 16]``, the members ``y[M, n, 16]``.
Predicted = tuple[pa.ChunkedArray, dict[str, np.ndarray], np.ndarray]


def _predict(bundle: Bundle, inputs: TrainInputs, xs: dict[str, np.ndarray], ctx: Context) -> dict[str, Predicted]:
    out = {}
    for k, part in enumerate(PARTITIONS):
        ctx.progress("predicting partitions", k, len(PARTITIONS))
        out[part] = (getattr(inputs, f"{part}_features").column(ID_COLUMN), *bundle.predict_all(xs[part]))
    ctx.progress("predicting partitions", len(PARTITIONS), len(PARTITIONS))
    return out


def _target_table(ids: pa.ChunkedArray, y: np.ndarray, **keys: str) -> pa.Table:
    n = len(ids)
    return pa.table({ID_COLUMN: ids, **{k: pa.array([v] * n) for k, v in keys.items()},
                     **{t: y[:, j] for j, t in enumerate(TARGET_COLUMNS)}})


def _prediction_tables(predicted: dict[str, Predicted]) -> tuple[pa.Table, pa.Table]:
    """Point predictions of every model, and the ensemble's member spread (ddof 1), per partition."""
    preds = [_target_table(ids, y, partition=part, model=model)
             for part, (ids, by_model, _) in predicted.items() for model, y in by_model.items()]
    sigmas = [_target_table(ids, members.std(axis=0, ddof=1), partition=part)
              for part, (ids, _, members) in predicted.items()]
    return pa.concat_tables(preds), pa.concat_tables(sigmas)


def _validation_table(evals: dict) -> pa.Table:
    rows = [(m, t, e["nrmse_per_target"][t], e["r2_per_target"][t], e["boundary_per_target"].get(t))
            for m, e in evals.items() for t in TARGET_COLUMNS]
    model, target, nrmse, r2, boundary = zip(*rows)
    return pa.table({"model": pa.array(model), "target": pa.array(target), "nrmse": pa.array(nrmse, pa.float64()),
                     "r2": pa.array(r2, pa.float64()), "boundary_accuracy": pa.array(boundary, pa.float64())})


def _metrics(suite: FittedSuite, config: FitConfig, evals: dict, chosen: str, thresholds: dict,
             y_val: np.ndarray, members_val: np.ndarray, n_train: int) -> dict:
    fit, s_train = suite.networks, suite.bundle.y_scaler.std
    return {
        "models": {m: {k: e[k] for k in ("val_nrmse", "boundary", "rank", "score")} for m, e in evals.items()},
        "selected": chosen,
        "best_model": selection.best_model({m: e["score"] for m, e in evals.items()}),
        "ensemble_retained": chosen == selection.PREFERRED,
        "params_per_member": fit.ensemble.params_per_member(),
        "ensemble_params": sum(q.numel() for q in fit.ensemble.parameters()),
        "compact_params": fit.compact.params_per_member(),
        "members_val_nrmse": [float(selection.nrmse_train_sd(y_val, member, s_train).mean()) for member in members_val],
        "best_epoch": fit.best_epoch,
        "best_val_rmse": {k: fit.history[fit.best_epoch[k] - 1][f"val_rmse_{k}"] for k in fit.best_epoch},
        "boundary_thresholds": thresholds,
        "n_train": n_train, "n_validation": len(y_val),
        "device": config.device, "batch_size": config.batch_size, "epochs": config.epochs,
        "train_seconds": round(suite.train_seconds, 3),
        "timing": {"networks_seconds": round(fit.seconds, 3), "ridge_seconds": round(suite.ridge_seconds, 3),
                   "lightgbm_seconds": round(suite.lightgbm_seconds, 3)},
    }


def run(inputs: TrainInputs, params: TrainParams, ctx: Context) -> TrainOutputs:
    xs = {part: features_matrix(getattr(inputs, f"{part}_features")) for part in PARTITIONS}
    y, y_val = labels(inputs, "train"), labels(inputs, "validation")
    try:
        device = resolve_device(params.train.device)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    config = FitConfig.from_settings(params.train, params.study.seed, device)
    ctx.log(f"training {config.members} dual-head members and the compact MLP on {len(y)} rows "
            f"({config.epochs} epochs, batch {config.batch_size}, {device})")
    try:
        suite = fit_suite(xs["train"], y, xs["validation"], y_val, config, params.train.ridge_alpha, params.lightgbm,
                          threads=ctx.execution.workers, progress=ctx.progress,
                          priors=tuple(params.train.priors), prior_scaling=params.train.prior_scaling)
    except DivergedError as exc:
        raise PipelineError(f"train: {exc}") from None
    predicted = _predict(suite.bundle, inputs, xs, ctx)
    predictions, sigma = _prediction_tables(predicted)
    _, pred_val, members_val = predicted["validation"]
    thresholds, evals = selection.evaluate_models(y_val, pred_val, y, suite.bundle.y_scaler.std)
    try:
        chosen = selection.choose(evals)
    except ValueError as exc:
        raise PipelineError(f"train: {exc}") from None
    history = pa.table({k: [row[k] for row in suite.networks.history] for k in suite.networks.history[0]})
    return TrainOutputs(model=suite.bundle.to_table(), predictions=predictions, ensemble_sigma=sigma,
                        validation=_validation_table(evals), history=history,
                        selection=chosen.model_dump(mode="json"),
                        metrics=_metrics(suite, config, evals, chosen.selected, thresholds, y_val, members_val,
                                         len(y)))
