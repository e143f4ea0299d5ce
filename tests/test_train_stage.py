"""Stage ``train`` on the smoke study: artifacts, metrics, reload, and what it may read."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import invoke, stage_hashes
from wingopt.conventions import ID_COLUMN, TARGET_COLUMNS
from wingopt.pipeline import Definitions, Runner, SealError, load_definitions, partition_sizes
from wingopt.pipeline import policy
from wingopt.surrogate import selection
from wingopt.surrogate.bundle import MODELS, Bundle, features_matrix, targets_matrix

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

PARTS = ("train", "validation", "calibration", "id_test", "ood", "hidden")


def metrics(ws):
    return json.loads((ws / "artifacts/train/metrics.json").read_text())


def test_train_writes_all_models_metrics_and_predictions(smoke):
    m = metrics(smoke)
    assert set(m["models"]) == set(MODELS)
    for name, row in m["models"].items():
        assert set(row) == {"val_nrmse", "boundary", "rank", "score"}
        assert all(np.isfinite(v) for v in row.values()), name
    assert m["selected"] in MODELS
    assert m["params_per_member"] == 54_160 and m["compact_params"] == 27_984
    assert m["train_seconds"] > 0 and m["device"] == "cpu"
    # the 15 short epochs of smoke training already put the ensemble far ahead of ridge
    assert m["models"]["physics_ensemble"]["val_nrmse"] < 0.5 * m["models"]["ridge"]["val_nrmse"]
    sizes = partition_sizes(2400)
    preds = pq.read_table(smoke / "artifacts/train/predictions.parquet")
    assert preds.column_names == [ID_COLUMN, "partition", "model", *TARGET_COLUMNS]
    parts = preds.column("partition").to_numpy(zero_copy_only=False)
    models = preds.column("model").to_numpy(zero_copy_only=False)
    for part in PARTS:
        for model in MODELS:
            assert ((parts == part) & (models == model)).sum() == sizes[part]
    sigma = pq.read_table(smoke / "artifacts/train/ensemble_sigma.parquet")
    assert sigma.num_rows == sum(sizes.values())
    s = np.column_stack([sigma.column(t).to_numpy() for t in TARGET_COLUMNS])
    assert (s > 0).all() and np.isfinite(s).all()
    hist = pq.read_table(smoke / "artifacts/train/history.parquet")
    assert hist.column("epoch").to_pylist() == list(range(1, m["epochs"] + 1))
    assert pq.read_table(smoke / "artifacts/train/validation.parquet").num_rows == 5 * 16


def test_selection_artifact_holds_the_decision_and_calibrate_reads_it(smoke):
    """The decision downstream stages act on is train.selection (its own schema), not a
    metrics key: calibrate takes it as an input and never train.metrics."""
    stored = json.loads((smoke / "artifacts/train/selection.json").read_text())
    assert stored.pop("_wingopt")["artifact"] == "train.selection"  # the store's seal record, not content
    assert stored == {"selected": metrics(smoke)["selected"]}
    assert selection.Selection.model_validate(stored).selected in MODELS
    # the 5% retention rule, recomputed from the stored scores
    scores = {k: v["score"] for k, v in metrics(smoke)["models"].items()}
    best = min(scores.values())
    want = "physics_ensemble" if scores["physics_ensemble"] <= 1.05 * best else min(scores, key=scores.get)
    assert stored["selected"] == want
    with pytest.raises(ValueError):
        selection.Selection.model_validate({"selected": "gpr"})
    with pytest.raises(ValueError):
        selection.Selection.model_validate({**stored, "score": 0.1})
    deps = load_definitions().get("calibrate").inputs
    assert "train.selection" in deps and "train.metrics" not in deps
    for stage in load_definitions().stages:
        assert "train.metrics" not in stage.inputs, stage.name


def test_reloaded_model_reproduces_stored_predictions_and_validation_scores(smoke):
    bundle = Bundle.from_table(pq.read_table(smoke / "artifacts/train/model.parquet"))
    feats = pq.read_table(smoke / "artifacts/split/validation_features.parquet")
    labels = pq.read_table(smoke / "artifacts/split/validation_labels.parquet")
    train = targets_matrix(pq.read_table(smoke / "artifacts/split/train_labels.parquet"))
    preds = pq.read_table(smoke / "artifacts/train/predictions.parquet").to_pandas()
    x, y = features_matrix(feats), targets_matrix(labels)
    m = metrics(smoke)
    for model in MODELS:
        stored = preds[(preds.partition == "validation") & (preds.model == model)]
        assert stored[ID_COLUMN].tolist() == feats.column(ID_COLUMN).to_pylist()
        p = stored[list(TARGET_COLUMNS)].to_numpy()
        assert np.array_equal(p, bundle.predict(x, model)), model
        # the selection metrics come from validation predictions and training statistics only
        e = selection.evaluate(y, p, train.std(axis=0), selection.boundary_thresholds(train))
        assert e["score"] == pytest.approx(m["models"][model]["score"], rel=1e-12)


def test_train_declares_and_reads_only_train_and_validation_labels(smoke):
    lock = json.loads((smoke / "wingopt.lock").read_text())
    deps = [d["artifact"] for d in lock["stages"]["train"]["deps"]]
    assert sorted(a for a in deps if a.endswith("_labels")) == ["split.train_labels", "split.validation_labels"]
    assert load_definitions().get("train").reads_labels == ["train", "validation"]
    outs = {o["artifact"]: o for o in lock["stages"]["train"]["outs"]}
    assert outs["train.model"]["labels"] == ["train", "validation"]


@pytest.mark.parametrize("handed, rule", [("id_test_labels", policy.RULE_UNDECLARED),
                                          ("ood_labels", policy.RULE_UNDECLARED),
                                          ("hidden_labels", policy.RULE_HIDDEN)])
def test_train_handed_sealed_labels_is_refused_by_rule(trained, handed, rule):
    before = (trained / "wingopt.lock").read_bytes()
    res = invoke("run", "train", "--workspace", trained, "--input",
                 f"validation_labels={trained / 'artifacts/split' / (handed + '.parquet')}")
    assert res.exit_code == 2 and rule in res.output, res.output
    assert (trained / "wingopt.lock").read_bytes() == before


def _with_train(**changes) -> Definitions:
    d = load_definitions()
    stages = [s.model_dump() for s in d.stages]
    for s in stages:
        if s["name"] == "train":
            for k, v in changes.items():
                s[k] = v(s[k]) if callable(v) else v
    return Definitions.model_validate({"stages": stages})


def test_a_train_that_declares_test_labels_is_refused(trained):
    peek = _with_train(inputs=lambda i: i + ["split.id_test_labels"], reads_labels=["train", "validation", "id_test"])
    with pytest.raises(SealError, match=f"\\[{policy.RULE_UNDECLARED}\\]"):
        Runner(trained, definitions=peek).run("train", force=True)
    # declaring that it unseals them is refused outright: train cannot take its own model
    with pytest.raises(ValueError, match="does not take train.model"):
        _with_train(inputs=lambda i: i + ["split.id_test_labels"], reads_labels=["train", "validation", "id_test"],
                    unseals=["split.id_test_labels"])
    with pytest.raises(ValueError, match="never read"):
        _with_train(inputs=lambda i: i + ["split.hidden_labels"], reads_labels=["train", "validation", "hidden"])


def test_changed_train_parameter_makes_only_train_stale(smoke, trained):
    st = Runner(trained, preset="smoke", overrides=["train.epochs=3"]).states()
    assert [st[n].state for n in ("generate", "ingest", "split", "train")] == ["done", "done", "done", "stale"]
    assert "train.epochs" in st["train"].reason
    # the CPU's batch size on the GPU too, so that only the arithmetic differs from the smoke study
    res = invoke("run", "train", "--workspace", trained, "--set", "train.device=cuda",
                 "--set", "train.batch_size_cuda=256")
    import torch
    if not torch.cuda.is_available():
        assert res.exit_code == 2 and "no CUDA device" in res.output
    else:  # on a GPU: it trains there, and agrees with the CPU run
        assert res.exit_code == 0, res.output
        gpu, cpu = metrics(trained), metrics(smoke)
        assert gpu["device"] == "cuda" and gpu["batch_size"] == 256
        for name in ("lightgbm", "ridge"):  # not torch models: the device does not touch them
            assert gpu["models"][name]["val_nrmse"] == cpu["models"][name]["val_nrmse"], name
        # same initial weights, batches and bootstrap draws (CPU generators); float32 on
        # the GPU vs the CPU: validation NRMSE within 10% after the 15 smoke epochs
        for name in ("physics_ensemble", "physics_single", "compact_mlp"):
            assert gpu["models"][name]["val_nrmse"] == pytest.approx(cpu["models"][name]["val_nrmse"], rel=0.10), name
    res = invoke("run", "train", "--workspace", trained, "--set", "train.epochs=0")
    assert res.exit_code == 2 and "train.epochs" in res.output


def test_worker_count_does_not_change_any_train_hash(smoke, trained):
    """``execution.workers`` (LightGBM threads) is a resource, not a parameter: it must not
    change results."""
    res = invoke("run", "train", "--workspace", trained, "--set", "execution.workers=1", "--force")
    assert res.exit_code == 0, res.output
    assert stage_hashes(trained, "train") == stage_hashes(smoke, "train")
    lock = json.loads((trained / "wingopt.lock").read_text())
    assert lock["stages"]["train"]["resources"]["execution"]["workers"] == 1
