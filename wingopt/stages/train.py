"""Stage ``train`` (SPEC §6; paper §3.5–3.6, App. B, Table 5).

Fits, on the training partition only, the physics-structured dual-head ensemble jointly
with the compact MLP, then ridge and the 16 LightGBM regressors; scores all five models
on the validation partition (paper Eq. 14) and selects one with the 5% retention rule.
It reads train and validation labels and nothing else; the features of the other
partitions are only predicted, so that evaluation (``calibrate``) never re-runs training.
"""

from __future__ import annotations

import time

import pyarrow as pa

from wingopt.conventions import ID_COLUMN, PARTITIONS, TARGET_COLUMNS
from wingopt.pipeline.errors import ConfigError, PipelineError
from wingopt.stages.partitions import labels
from wingopt.surrogate import selection
from wingopt.surrogate.baselines import Ridge, fit_lightgbm
from wingopt.surrogate.bundle import MODELS, Bundle, features_matrix
from wingopt.surrogate.fit import DivergedError, FitConfig, fit_networks, resolve_device
from wingopt.surrogate.scaling import Standardizer

#: Partitions whose features are predicted, in this order.


def _prediction_tables(predicted: dict) -> tuple[pa.Table, pa.Table]:
    """Point predictions of every model, and the ensemble's member spread, per partition."""
    preds, sigmas = [], []
    for part, (ids, by_model, members) in predicted.items():
        n = len(ids)
        for model, y in by_model.items():
            preds.append(pa.table({ID_COLUMN: ids, "partition": pa.array([part] * n), "model": pa.array([model] * n),
                                   **{t: y[:, j] for j, t in enumerate(TARGET_COLUMNS)}}))
        sigma = members.std(axis=0, ddof=1)
        sigmas.append(pa.table({ID_COLUMN: ids, "partition": pa.array([part] * n),
                                **{t: sigma[:, j] for j, t in enumerate(TARGET_COLUMNS)}}))
    return pa.concat_tables(preds), pa.concat_tables(sigmas)


def _validation_table(evals: dict) -> pa.Table:
    rows = [(m, t, e["nrmse_per_target"][t], e["r2_per_target"][t], e["boundary_per_target"].get(t))
            for m, e in evals.items() for t in TARGET_COLUMNS]
    model, target, nrmse, r2, boundary = zip(*rows)
    return pa.table({"model": pa.array(model), "target": pa.array(target), "nrmse": pa.array(nrmse, pa.float64()),
                     "r2": pa.array(r2, pa.float64()), "boundary_accuracy": pa.array(boundary, pa.float64())})


def run(inputs, params, ctx):
    p, seed = params["train"], params["study"]["seed"]
    workers = ctx.resources.get("execution", {}).get("workers", 1)
    xs = {part: features_matrix(inputs[f"{part}_features"]) for part in PARTITIONS}
    x, y = xs["train"], labels(inputs, "train")
    xv, yv = xs["validation"], labels(inputs, "validation")
    sx, sy = Standardizer.fit(x), Standardizer.fit(y)
    try:
        device = resolve_device(p["device"])
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    config = FitConfig(members=p["members"], epochs=p["epochs"], lr=p["lr"], weight_decay=p["weight_decay"],
                       delta=p["smooth_l1_delta"], seed=seed, device=device,
                       batch_size=p["batch_size_cuda"] if device == "cuda" else p["batch_size_cpu"])
    ctx.log(f"training {config.members} dual-head members and the compact MLP on {len(x)} rows "
            f"({config.epochs} epochs, batch {config.batch_size}, {device})")
    try:
        fit = fit_networks(sx.transform(x), sy.transform(y), sx.transform(xv), sy.transform(yv), config,
                           progress=lambda done, total: ctx.progress("training networks (epochs)", done, total))
    except DivergedError as exc:
        raise PipelineError(f"train: {exc}") from None
    t0 = time.perf_counter()
    ridge = Ridge.fit(sx.transform(x), sy.transform(y), p["ridge_alpha"])
    t1 = time.perf_counter()
    boosters = fit_lightgbm(x, sy.transform(y), params["lightgbm"], seed, threads=workers,
                            progress=lambda done, total: ctx.progress("fitting LightGBM (targets)", done, total))
    t2 = time.perf_counter()
    bundle = Bundle(x_scaler=sx, y_scaler=sy, ensemble=fit.ensemble, compact=fit.compact, ridge=ridge,
                    lightgbm=boosters, threads=workers)

    predicted = {}
    for k, part in enumerate(PARTITIONS):
        ctx.progress("predicting partitions", k, len(PARTITIONS))
        predicted[part] = (inputs[f"{part}_features"].column(ID_COLUMN), *bundle.predict_all(xs[part]))
    ctx.progress("predicting partitions", len(PARTITIONS), len(PARTITIONS))
    predictions, sigma = _prediction_tables(predicted)

    _, pv, members_v = predicted["validation"]
    thresholds = selection.boundary_thresholds(y)
    evals = {m: selection.evaluate(yv, pv[m], sy.std, thresholds) for m in MODELS}
    scores = {m: e["score"] for m, e in evals.items()}
    try:
        chosen = selection.select(scores)
    except ValueError as exc:
        raise PipelineError(f"train: {exc}") from None

    metrics = {
        "models": {m: {k: e[k] for k in ("val_nrmse", "boundary", "rank", "score")} for m, e in evals.items()},
        "selected": chosen,
        "best_model": selection.best_model(scores),
        "ensemble_retained": chosen == selection.PREFERRED,
        "params_per_member": fit.ensemble.params_per_member(),
        "ensemble_params": sum(q.numel() for q in fit.ensemble.parameters()),
        "compact_params": fit.compact.params_per_member(),
        "members_val_nrmse": [float(selection.nrmse(yv, members_v[m], sy.std).mean()) for m in range(config.members)],
        "best_epoch": fit.best_epoch,
        "best_val_rmse": {k: fit.history[fit.best_epoch[k] - 1][f"val_rmse_{k}"] for k in fit.best_epoch},
        "boundary_thresholds": thresholds,
        "n_train": len(x), "n_validation": len(xv),
        "device": device, "batch_size": config.batch_size, "epochs": config.epochs,
        "train_seconds": round(fit.seconds + (t2 - t0), 3),
        "timing": {"networks_seconds": round(fit.seconds, 3), "ridge_seconds": round(t1 - t0, 3),
                   "lightgbm_seconds": round(t2 - t1, 3)},
    }
    history = pa.table({k: [row[k] for row in fit.history] for k in fit.history[0]})
    return {"model": bundle.to_table(), "predictions": predictions, "ensemble_sigma": sigma,
            "validation": _validation_table(evals), "history": history, "metrics": metrics}
