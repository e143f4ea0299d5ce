"""Stage ``calibrate`` on the smoke study: metrics, recomputation, and what it may read."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import invoke, stage_hashes
from wingopt.calibration.conformal import METHODS, OPT_INDEX, ConformalIntervals
from wingopt.calibration.support import SupportScore
from wingopt.conventions import ID_COLUMN, TARGET_COLUMNS
from wingopt.pipeline import Definitions, load_definitions, partition_sizes
from wingopt.pipeline import seals
from wingopt.stages.split import OOD_CATEGORIES
from wingopt.surrogate.bundle import MODELS, features_matrix, targets_matrix

PARTS = ("train", "validation", "calibration", "id_test", "ood", "hidden")


def art(ws, stage, name):
    p = ws / "artifacts" / stage / name
    return json.loads(p.read_text()) if name.endswith(".json") else pq.read_table(p)


def ensemble(ws, part):
    """Stored ensemble mean and sigma of one partition, in split's row order."""
    preds = art(ws, "train", "predictions.parquet").to_pandas()
    sig = art(ws, "train", "ensemble_sigma.parquet").to_pandas()
    mu = preds[(preds.partition == part) & (preds.model == "physics_ensemble")]
    s = sig[sig.partition == part]
    return mu[list(TARGET_COLUMNS)].to_numpy(), s[list(TARGET_COLUMNS)].to_numpy()


def test_calibrate_metrics_have_every_key_of_the_issue(smoke):
    m = art(smoke, "calibrate", "metrics.json")
    for model in MODELS:
        assert set(m["nrmse"][model]) == {"id", "ood"} and all(v > 0 for v in m["nrmse"][model].values())
        assert set(m["nrmse_ood_category"][model]) == set(OOD_CATEGORIES)
    assert m["nrmse"]["physics_ensemble"]["id"] < m["nrmse"]["ridge"]["id"]
    for method in METHODS:
        c = m["coverage"][method]
        assert {"id", "ood", "id_width", "ood_width"} <= set(c)
        assert 0 <= c["id"] <= 1 and 0 <= c["ood"] <= 1 and c["id_width"] > 0 and c["ood_width"] > 0
        assert set(c["ood_category"]) == set(OOD_CATEGORIES)
    q = m["quantiles"]
    assert 0 < q["global_90"] < q["global_95"] and len(q["support_95"]) == 4
    t = m["support_thresholds"]
    assert set(t) == {"p50", "p80", "p95"} and 0 < t["p50"] < t["p80"] < t["p95"]
    assert set(m["floors"]) == set(TARGET_COLUMNS) and all(v > 0 for v in m["floors"].values())
    sizes = partition_sizes(2400)
    assert m["n"] == {"calibration": sizes["calibration"], "id_test": sizes["id_test"], "ood": sizes["ood"]}
    assert sum(m["calibration_bin_counts"]) == sizes["calibration"]
    assert set(m["directional"]) == {"train_n_beta_positive", "train_n_r_negative", "train_both",
                                     "hidden_n_beta_certified", "hidden_n_r_certified", "hidden_both_certified"}
    assert m["directional"]["train_both"] <= min(m["directional"]["train_n_beta_positive"],
                                                 m["directional"]["train_n_r_negative"])


def test_calibration_is_recomputed_from_the_calibration_partition_alone(smoke):
    """Floors, thresholds and quantiles follow from calibration labels, the stored ensemble
    predictions and the training features, nothing else."""
    stored = art(smoke, "calibrate", "intervals.json")
    mu, sigma = ensemble(smoke, "calibration")
    y = targets_matrix(art(smoke, "split", "calibration_labels.parquet"))
    train_y = targets_matrix(art(smoke, "split", "train_labels.parquet"))
    d = SupportScore().fit(features_matrix(art(smoke, "split", "train_features.parquet"))).score(
        features_matrix(art(smoke, "split", "calibration_features.parquet")))
    ci = ConformalIntervals().conformalize(y, mu, sigma, train_y.std(axis=0), d)
    # the same float64 operations on the same numbers: equal to the last bit
    assert {k: stored[k] for k in ci.to_dict()} == ci.to_dict()
    r = np.abs(y - mu) / (sigma + ci.floors_)
    n = len(y)
    assert stored["global_joint"]["0.95"] == np.sort(r[:, OPT_INDEX].max(axis=1))[math.ceil((n + 1) * 0.95) - 1]


def test_stored_coverage_is_reproduced_by_the_reloaded_intervals(smoke):
    ci = ConformalIntervals.from_dict(art(smoke, "calibrate", "intervals.json"))
    cov = art(smoke, "calibrate", "coverage.parquet").to_pandas()
    sup = art(smoke, "calibrate", "support.parquet").to_pandas()
    s_train = targets_matrix(art(smoke, "split", "train_labels.parquet")).std(axis=0)
    for part, subset in (("id_test", "id_test"), ("ood", "ood")):
        mu, sigma = ensemble(smoke, part)
        y = targets_matrix(art(smoke, "split", f"{part}_labels.parquet"))
        d = sup[sup.partition == part]["d20"].to_numpy()
        assert sup[sup.partition == part][ID_COLUMN].tolist() == art(smoke, "split", f"{part}_features.parquet") \
            .column(ID_COLUMN).to_pylist()
        for method in METHODS:
            lo, hi = ci.predict_interval(mu, sigma, method, 0.95, support=d)
            joint = float(((y >= lo) & (y <= hi))[:, OPT_INDEX].all(axis=1).mean())
            row = cov[(cov.method == method) & (cov.level == 0.95) & (cov.subset == subset) & (cov.scope == "joint")]
            assert row.coverage.item() == joint, (method, part)
            assert row.width.item() == pytest.approx(((hi - lo) / s_train)[:, OPT_INDEX].mean(), rel=1e-12)
    m = art(smoke, "calibrate", "metrics.json")
    assert m["coverage"]["global_joint"]["id"] == cov[(cov.method == "global_joint") & (cov.level == 0.95) &
                                                      (cov.subset == "id_test") & (cov.scope == "joint")].coverage.item()


def test_support_table_covers_every_partition_and_the_evaluation_table_every_model(smoke):
    sup = art(smoke, "calibrate", "support.parquet").to_pandas()
    sizes = partition_sizes(2400)
    assert sup.groupby("partition").size().to_dict() == {p: sizes[p] for p in PARTS}
    assert (sup.d20 > 0).all() and sup.support_bin.between(0, 3).all()
    m = art(smoke, "calibrate", "metrics.json")
    cal = sup[sup.partition == "calibration"].d20
    assert m["support_thresholds"]["p95"] == pytest.approx(np.percentile(cal, 95), rel=1e-15)
    # the structured OOD set sits farther from the training data than the ID test
    assert sup[sup.partition == "ood"].d20.median() > sup[sup.partition == "id_test"].d20.median()
    ev = art(smoke, "calibrate", "evaluation.parquet").to_pandas()
    assert len(ev) == len(MODELS) * (2 + len(OOD_CATEGORIES)) * len(TARGET_COLUMNS)
    e = ev[(ev.model == "ridge") & (ev.subset == "ood")]
    assert e.nrmse.mean() == pytest.approx(m["nrmse"]["ridge"]["ood"], rel=1e-12)


def test_calibrate_declares_and_reads_test_labels_only_after_the_model_lock(smoke):
    d = load_definitions().get("calibrate")
    assert sorted(d.unseals) == ["split.id_test_labels", "split.ood_labels"] and "train.model" in d.inputs
    lock = json.loads((smoke / "wingopt.lock").read_text())
    deps = [x["artifact"] for x in lock["stages"]["calibrate"]["deps"]]
    assert "split.hidden_labels" not in deps and "split.validation_labels" not in deps
    assert "train.model" in deps


@pytest.mark.parametrize("handed, rule", [("hidden_labels", seals.RULE_HIDDEN)])
def test_calibrate_handed_hidden_labels_is_refused(copy, handed, rule):
    before = (copy / "wingopt.lock").read_bytes()
    res = invoke("run", "calibrate", "--workspace", copy, "--input",
                 f"calibration_labels={copy / 'artifacts/split' / (handed + '.parquet')}")
    assert res.exit_code == 2 and rule in res.output, res.output
    assert (copy / "wingopt.lock").read_bytes() == before


def test_calibrate_handed_test_labels_as_calibration_labels_is_refused(copy):
    """The stage may read ID-test labels, but not in place of the calibration labels."""
    before = (copy / "wingopt.lock").read_bytes()
    res = invoke("run", "calibrate", "--workspace", copy, "--input",
                 f"calibration_labels={copy / 'artifacts/split/id_test_labels.parquet'}")
    assert res.exit_code == 2 and "is split.id_test_labels, not split.calibration_labels" in res.output, res.output
    assert (copy / "wingopt.lock").read_bytes() == before


def test_test_labels_stay_sealed_until_the_trained_models_are_locked(copy):
    """With train stale (a changed parameter, not yet rerun), its model is not a locked
    artifact, so calibrate may not unseal the test labels; nothing is written."""
    before = (copy / "wingopt.lock").read_bytes()
    listing = sorted(p.name for p in (copy / "artifacts/calibrate").iterdir())
    res = invoke("run", "calibrate", "--workspace", copy, "--set", "train.epochs=3", "--force")
    assert res.exit_code == 2 and seals.RULE_UNSEAL in res.output, res.output
    assert (copy / "wingopt.lock").read_bytes() == before
    assert sorted(p.name for p in (copy / "artifacts/calibrate").iterdir()) == listing
    # a calibrate that could unseal without taking the model is refused by the definitions
    stages = [s.model_dump() for s in load_definitions().stages]
    for s in stages:
        if s["name"] == "calibrate":
            s["inputs"] = [i for i in s["inputs"] if i != "train.model"]
    with pytest.raises(ValueError, match="does not take train.model"):
        Definitions.model_validate({"stages": stages})


def test_worker_count_does_not_change_any_calibrate_hash(smoke, copy):
    res = invoke("run", "calibrate", "--workspace", copy, "--set", "execution.workers=1", "--force")
    assert res.exit_code == 0, res.output
    assert stage_hashes(copy, "calibrate") == stage_hashes(smoke, "calibrate")


def test_bad_calibrate_parameters_are_one_line_errors(copy):
    res = invoke("run", "calibrate", "--workspace", copy, "--set", "calibrate.certificate_level=0.99")
    assert res.exit_code == 2 and "certificate_level" in res.output and len(res.output.strip().splitlines()) == 1
    res = invoke("run", "calibrate", "--workspace", copy, "--set", "calibrate.support_percentiles=[80,50]")
    assert res.exit_code == 2 and "increase strictly" in res.output


def test_no_retrain_after_the_test_labels_were_read(copy):
    """Test labels are used once: after calibrate, train and everything upstream of it are
    frozen in this workspace (a new model needs a new study); calibrate itself may re-run."""
    before = (copy / "wingopt.lock").read_bytes()
    for args in (("run", "train", "--force"), ("run", "generate", "--force"),
                 ("run", "all", "--set", "train.epochs=3")):
        res = invoke(*args, "--workspace", copy)
        assert res.exit_code == 2 and seals.RULE_AFTER_TEST in res.output, (args, res.output)
        assert "fresh workspace" in res.output
    assert (copy / "wingopt.lock").read_bytes() == before
    # judged from the files too: deleting calibrate's lock entry does not lift it
    from wingopt.pipeline import lockfile as lf
    lock = lf.load(copy)
    lf.save(copy, lf.Lock(stages={k: v for k, v in lock.stages.items() if k != "calibrate"}))
    res = invoke("run", "train", "--force", "--workspace", copy)
    assert res.exit_code == 2 and seals.RULE_AFTER_TEST in res.output
