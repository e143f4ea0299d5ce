"""Stages ``calibrate`` and ``evaluate`` on the smoke study: metrics, recomputation, and
what each may read."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from scipy.stats import norm

from conftest import drop_lock_entries, invoke, stage_hashes
from wingopt.calibration.conformal import METHODS
from wingopt.conventions import ID_COLUMN, TARGET_COLUMNS
from wingopt.pipeline import Definitions, PipelineError, load_definitions, partition_sizes
from wingopt.pipeline import policy
from wingopt.pipeline.runner import UNSEAL_LEDGER
from wingopt.stages.partitions import StoredPredictions
from wingopt.data.splitting import OOD_CATEGORIES
from wingopt.surrogate.bundle import MODELS, features_matrix, targets_matrix

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

PARTS = ("train", "validation", "calibration", "id_test", "ood", "hidden")


def art(ws, stage, name):
    p = ws / "artifacts" / stage / name
    return json.loads(p.read_text()) if name.endswith(".json") else pq.read_table(p)


def stored(ws, part, model="physics_ensemble"):
    """Stored point predictions of one model and the ensemble sigma of one partition."""
    preds = art(ws, "train", "predictions.parquet").to_pandas()
    sig = art(ws, "train", "ensemble_sigma.parquet").to_pandas()
    mu = preds[(preds.partition == part) & (preds.model == model)]
    s = sig[sig.partition == part]
    return mu[list(TARGET_COLUMNS)].to_numpy(), s[list(TARGET_COLUMNS)].to_numpy()


def y_of(ws, part):
    return targets_matrix(art(ws, "split", f"{part}_labels.parquet"))


# ----------------------------------------------------------------- calibrate

def test_calibrate_metrics(smoke):
    m = art(smoke, "calibrate", "metrics.json")
    q = m["quantiles"]
    assert 0 < q["global_90"] < q["global_95"] and len(q["support_95"]) == 4
    t = m["support_thresholds"]
    assert set(t) == {"p50", "p80", "p95"} and 0 < t["p50"] < t["p80"] < t["p95"]
    assert set(m["floors"]) == set(TARGET_COLUMNS) and all(v > 0 for v in m["floors"].values())
    n = partition_sizes(2400)["calibration"]
    assert m["n_calibration"] == n == sum(m["calibration_bin_counts"])
    # the cap flags follow the bin counts: even the largest of n scores covers only n/(n+1),
    # below 0.95 for n < 19; smoke's most distant bin is that small
    assert q["capped"]["support_95"] == [c < 19 for c in m["calibration_bin_counts"]]
    assert q["capped"]["global_95"] is False and q["capped"]["support_95"][-1] is True
    assert set(m["directional"]) == {"train_n_beta_positive", "train_n_r_negative", "train_both",
                                     "hidden_n_beta_certified", "hidden_n_r_certified", "hidden_both_certified"}
    y = y_of(smoke, "train")
    nb, nr = y[:, TARGET_COLUMNS.index("N_beta")], y[:, TARGET_COLUMNS.index("N_r")]
    assert m["directional"]["train_both"] == float(np.mean((nb > 0) & (nr < 0)))
    assert m["certificate"]["method"] == "global_joint" and len(m["certificate"]["targets"]) == 14


def kth_smallest(scores, n_plus_one_times_level: int) -> float:
    """``R_(k)`` with ``k = min(ceil((n + 1) level), n)``, the ceiling given by the caller."""
    return float(np.sort(scores)[min(n_plus_one_times_level, len(scores)) - 1])


def brute_d20(train, query, exclude_self):
    """Mean distance to the 20 nearest training points in training-standardised features."""
    mean, std = train.mean(axis=0), train.std(axis=0)
    a, b = (train - mean) / std, (query - mean) / std
    dist = np.sort(np.sqrt(((b[:, None, :] - a[None, :, :]) ** 2).sum(axis=2)), axis=1)
    return dist[:, 1:21].mean(axis=1) if exclude_self else dist[:, :20].mean(axis=1)


def test_calibration_is_recomputed_from_the_calibration_partition_alone(smoke):
    """Floors, thresholds and quantiles from paper App. D, written out here: they follow
    from the calibration labels, the stored ensemble predictions and the training
    features, nothing else."""
    intervals = art(smoke, "calibrate", "intervals.json")
    mu, sigma = stored(smoke, "calibration")
    y = y_of(smoke, "calibration")
    n = len(y)
    x_train = features_matrix(art(smoke, "split", "train_features.parquet"))
    x_cal = features_matrix(art(smoke, "split", "calibration_features.parquet"))
    sup = art(smoke, "calibrate", "support.parquet").to_pandas()
    d = sup[sup.partition == "calibration"].d20.to_numpy()
    assert np.allclose(d, brute_d20(x_train, x_cal, False), rtol=1e-12, atol=0)  # Eq. D6
    d_train = sup[sup.partition == "train"].d20.to_numpy()
    assert np.allclose(d_train, brute_d20(x_train, x_train, True), rtol=1e-12, atol=0)
    # Eq. D7: eps_j = max(Q_0.10 of the calibration sigma, 1% of the training sd)
    eps = np.maximum(np.quantile(sigma, 0.10, axis=0), 0.01 * y_of(smoke, "train").std(axis=0))
    assert np.allclose(intervals["floors"], eps, rtol=1e-15, atol=0)
    r = np.abs(y - mu) / (sigma + eps)                                      # Eq. D1
    opt = [j for j, t in enumerate(TARGET_COLUMNS) if t not in ("Cm", "L_beta")]
    joint = r[:, opt].max(axis=1)                                           # Eq. D2
    t = np.percentile(d, [50, 80, 95])
    assert np.allclose(intervals["support_thresholds"], t, rtol=1e-15, atol=0)
    b = (d > t[0]).astype(int) + (d > t[1]) + (d > t[2])                   # bin 0: d <= p50, ...
    assert intervals["bin_counts"] == np.bincount(b, minlength=4).tolist() and intervals["n_calibration"] == n
    for level in (0.90, 0.95):
        k = math.ceil(round((n + 1) * level, 9))                           # Eq. D3
        key = repr(level)
        assert intervals["global_joint"][key] == pytest.approx(kth_smallest(joint, k), rel=1e-14)
        assert intervals["marginal"][key] == pytest.approx([kth_smallest(r[:, j], k) for j in range(16)], rel=1e-14)
        per_bin = [kth_smallest(joint[b == i], math.ceil(round(((b == i).sum() + 1) * level, 9))) for i in range(4)]
        assert intervals["support_mondrian"][key] == pytest.approx(per_bin, rel=1e-14)
    assert intervals["certificate_level"] == 0.95 and intervals["neighbours"] == 20


def test_calibrate_reads_no_test_labels_so_its_outputs_carry_none(smoke):
    """Structural, not by the code's good manners: calibrate is never handed ID-test, OOD
    or hidden labels, so the intervals search will read carry no test labels."""
    lock = json.loads((smoke / "wingopt.lock").read_text())
    tags = {o["artifact"]: set(o["labels"]) for e in lock["stages"].values() for o in e["outs"]}
    deps = {x["artifact"] for x in lock["stages"]["calibrate"]["deps"]}
    assert {a for a in deps if tags[a]} >= {"split.train_labels", "split.calibration_labels", "train.model"}
    for a in deps:  # the label tags of every input, as recorded by its producer
        assert not {"id_test", "ood", "hidden", "all"} & tags[a], a
    for o in lock["stages"]["calibrate"]["outs"]:
        assert set(o["labels"]) == {"train", "validation", "calibration"}, o
    assert {"id_test", "ood"} <= set(tags["evaluate.metrics"])  # while evaluate's do carry them


def test_support_table_covers_every_partition(smoke):
    sup = art(smoke, "calibrate", "support.parquet").to_pandas()
    sizes = partition_sizes(2400)
    assert sup.groupby("partition").size().to_dict() == {p: sizes[p] for p in PARTS}
    for p in PARTS:
        assert sup[sup.partition == p][ID_COLUMN].tolist() == \
            art(smoke, "split", f"{p}_features.parquet").column(ID_COLUMN).to_pylist()
    assert (sup.d20 > 0).all() and sup.support_bin.between(0, 3).all()
    m = art(smoke, "calibrate", "metrics.json")
    assert m["support_thresholds"]["p95"] == pytest.approx(np.percentile(sup[sup.partition == "calibration"].d20, 95),
                                                           rel=1e-15)
    # the structured OOD set sits farther from the training data than the ID test
    assert sup[sup.partition == "ood"].d20.median() > sup[sup.partition == "id_test"].d20.median()


# ------------------------------------------------------------------ evaluate

def test_evaluate_metrics_have_every_key_of_the_issue(smoke):
    m = art(smoke, "evaluate", "metrics.json")
    for model in MODELS:
        assert set(m["nrmse"][model]) == {"id", "ood"} and all(v > 0 for v in m["nrmse"][model].values())
        assert set(m["nrmse_ood_category"][model]) == set(OOD_CATEGORIES)
    assert m["nrmse"]["physics_ensemble"]["id"] < m["nrmse"]["ridge"]["id"]
    for method in METHODS:
        c = m["coverage"][method]
        assert {"id", "ood", "id_width", "ood_width"} <= set(c)
        assert 0 <= c["id"] <= 1 and 0 <= c["ood"] <= 1 and c["id_width"] > 0 and c["ood_width"] > 0
        assert set(c["ood_category"]) == set(OOD_CATEGORIES)
    cal = art(smoke, "calibrate", "metrics.json")
    for k in ("quantiles", "support_thresholds", "floors"):
        assert m[k] == cal[k]  # the calibration these coverages belong to
    sizes = partition_sizes(2400)
    assert m["n"] == {"calibration": sizes["calibration"], "id_test": sizes["id_test"], "ood": sizes["ood"]}


def test_point_accuracy_is_recomputed_from_stored_predictions_and_labels(smoke):
    ev = art(smoke, "evaluate", "evaluation.parquet").to_pandas()
    assert len(ev) == len(MODELS) * (2 + len(OOD_CATEGORIES)) * len(TARGET_COLUMNS)
    m = art(smoke, "evaluate", "metrics.json")
    s_train = y_of(smoke, "train").std(axis=0)
    cats = np.asarray(art(smoke, "split", "ood_features.parquet").column("ood_category").to_pylist())
    for model in ("ridge", "lightgbm"):  # not the ensemble: checks the model key of every row too
        for part, key in (("id_test", "id"), ("ood", "ood")):
            p, _ = stored(smoke, part, model)
            y = y_of(smoke, part)
            per = np.sqrt(((y - p) ** 2).mean(axis=0)) / s_train
            assert m["nrmse"][model][key] == pytest.approx(per.mean(), rel=1e-12)
            rows = ev[(ev.model == model) & (ev.subset == part)]
            assert rows.target.tolist() == list(TARGET_COLUMNS)
            assert np.allclose(rows.nrmse.to_numpy(), per, rtol=1e-12)
            r2 = 1 - ((y - p) ** 2).sum(axis=0) / ((y - y.mean(axis=0)) ** 2).sum(axis=0)
            assert np.allclose(rows.r2.to_numpy(), r2, rtol=1e-12)
            assert m["r2_min"][model][key] == pytest.approx(r2.min(), rel=1e-12)
            assert (rows.n == len(y)).all()
            per_target = m["nrmse_per_target"][model][key]  # committed with the metrics, target by target
            assert set(per_target) == set(TARGET_COLUMNS)  # (JSON keys are stored sorted)
            assert np.allclose([per_target[t] for t in TARGET_COLUMNS], per, rtol=1e-12)
        p, _ = stored(smoke, "ood", model)
        y = y_of(smoke, "ood")
        for cat in OOD_CATEGORIES:
            sel = cats == cat
            want = (np.sqrt(((y[sel] - p[sel]) ** 2).mean(axis=0)) / s_train).mean()
            assert m["nrmse_ood_category"][model][cat] == pytest.approx(want, rel=1e-12)
            got = m["nrmse_per_target"][model]["ood_category"][cat]
            assert np.allclose([got[t] for t in TARGET_COLUMNS],
                               np.sqrt(((y[sel] - p[sel]) ** 2).mean(axis=0)) / s_train, rtol=1e-12)
            assert (ev[(ev.model == model) & (ev.subset == f"ood:{cat}")].n == sel.sum()).all()


def half_widths(intervals: dict, sigma, d, method: str, level: float) -> np.ndarray:
    """``h[n, 16]`` of the four methods from their formulas (docs/calibration.md) and the
    stored multipliers; Cm and L_beta keep their marginal interval under every conformal one."""
    key = repr(level)
    if method == "raw":
        return norm.ppf(0.5 + level / 2) * sigma
    q = np.tile(np.asarray(intervals["marginal"][key]), (len(sigma), 1))
    opt = [j for j, t in enumerate(TARGET_COLUMNS) if t not in ("Cm", "L_beta")]
    if method == "global_joint":
        q[:, opt] = intervals["global_joint"][key]
    elif method == "support_mondrian":
        t = intervals["support_thresholds"]
        b = (d > t[0]).astype(int) + (d > t[1]) + (d > t[2])
        q[:, opt] = np.asarray(intervals["support_mondrian"][key])[b][:, None]
    return q * (sigma + np.asarray(intervals["floors"]))


def test_stored_coverage_follows_from_the_interval_formulas(smoke):
    intervals = art(smoke, "calibrate", "intervals.json")
    cov = art(smoke, "evaluate", "coverage.parquet").to_pandas()
    sup = art(smoke, "calibrate", "support.parquet").to_pandas()
    s_train = y_of(smoke, "train").std(axis=0)
    m = art(smoke, "evaluate", "metrics.json")
    cats = np.asarray(art(smoke, "split", "ood_features.parquet").column("ood_category").to_pylist())
    opt = [j for j, t in enumerate(TARGET_COLUMNS) if t not in ("Cm", "L_beta")]
    for part in ("id_test", "ood"):
        mu, sigma = stored(smoke, part)
        y = y_of(smoke, part)
        d = sup[sup.partition == part]["d20"].to_numpy()
        for method in METHODS:
            for level in (0.90, 0.95):
                h = half_widths(intervals, sigma, d, method, level)
                inside = np.abs(y - mu) <= h
                # rows within 1e-12 of a bound may fall either way in floating point
                edge = np.isclose(np.abs(y - mu), h, rtol=1e-12, atol=0)
                row = cov[(cov.method == method) & (cov.level == level) & (cov.subset == part)]
                joint = row[row.scope == "joint"]
                slack = edge[:, opt].any(axis=1).mean()
                assert abs(joint.coverage.item() - inside[:, opt].all(axis=1).mean()) <= slack, (method, part)
                assert joint.width.item() == pytest.approx((2 * h / s_train)[:, opt].mean(), rel=1e-12)
                marginal = row[row.scope == "marginal"].coverage.item()
                assert abs(marginal - inside[:, opt].mean()) <= edge[:, opt].mean()  # the 14, not 16
                per = row.set_index("scope").loc[list(TARGET_COLUMNS)]
                assert np.all(np.abs(per.coverage.to_numpy() - inside.mean(axis=0)) <= edge.mean(axis=0))
                assert np.allclose(per.width.to_numpy(), (2 * h / s_train).mean(axis=0), rtol=1e-12)
                if part == "ood" and level == 0.95:
                    for cat in OOD_CATEGORIES:
                        sel = cats == cat
                        want = inside[sel][:, opt].all(axis=1).mean()
                        got = m["coverage"][method]["ood_category"][cat]
                        assert abs(got - want) <= edge[sel][:, opt].any(axis=1).mean()
    c = cov[(cov.method == "global_joint") & (cov.level == 0.95) & (cov.subset == "id_test") & (cov.scope == "joint")]
    assert m["coverage"]["global_joint"]["id"] == c.coverage.item()


# ------------------------------------------------------- what each may read

@pytest.mark.parametrize("stage, local", [("calibrate", "calibration_labels"), ("evaluate", "id_test_labels")])
def test_hidden_labels_handed_to_either_stage_are_refused(calibrated, stage, local):
    before = (calibrated / "wingopt.lock").read_bytes()
    res = invoke("run", stage, "--workspace", calibrated, "--force", "--input",
                 f"{local}={calibrated / 'artifacts/split/hidden_labels.parquet'}")
    assert res.exit_code == 2 and policy.RULE_HIDDEN in res.output, res.output
    assert (calibrated / "wingopt.lock").read_bytes() == before
    assert not (calibrated / UNSEAL_LEDGER).exists()


def test_a_stage_declaring_hidden_labels_is_refused_by_the_definitions():
    for name in ("calibrate", "evaluate"):
        stages = [s.model_dump() for s in load_definitions().stages]
        for s in stages:
            if s["name"] == name:
                s["inputs"].append("split.hidden_labels")
                s["reads_labels"].append("hidden")
        with pytest.raises(ValueError, match="never read"):
            Definitions.model_validate({"stages": stages})


def test_evaluate_reads_every_input_from_the_lock(calibrated):
    """A stage that unseals labels takes no handed files: the labels judge the recorded
    model and calibration, not, say, a stale or swapped copy."""
    before = (calibrated / "wingopt.lock").read_bytes()
    for local, path in (("ood_labels", "split/id_test_labels.parquet"), ("intervals", "calibrate/intervals.json")):
        res = invoke("run", "evaluate", "--workspace", calibrated, "--input",
                     f"{local}={calibrated / 'artifacts' / path}")
        assert res.exit_code == 2 and policy.RULE_UNSEAL in res.output and "--input is refused" in res.output
    assert (calibrated / "wingopt.lock").read_bytes() == before
    assert not (calibrated / UNSEAL_LEDGER).exists()


def test_test_labels_cannot_stand_in_for_calibration_labels(calibrated):
    before = (calibrated / "wingopt.lock").read_bytes()
    res = invoke("run", "calibrate", "--workspace", calibrated, "--force", "--input",
                 f"calibration_labels={calibrated / 'artifacts/split/id_test_labels.parquet'}")
    assert res.exit_code == 2 and policy.RULE_UNDECLARED in res.output, res.output
    assert (calibrated / "wingopt.lock").read_bytes() == before


def test_test_labels_stay_sealed_until_the_trained_models_are_locked(calibrated):
    """With train stale (a changed parameter, not yet re-run: ``--no-deps``), its model is
    not a locked artifact, so evaluate may not unseal the test labels; nothing is written."""
    before = (calibrated / "wingopt.lock").read_bytes()
    res = invoke("run", "evaluate", "--no-deps", "--workspace", calibrated, "--set", "train.epochs=3")
    assert res.exit_code == 2 and policy.RULE_UNSEAL in res.output, res.output
    assert (calibrated / "wingopt.lock").read_bytes() == before
    assert not (calibrated / "artifacts/evaluate").exists() and not (calibrated / UNSEAL_LEDGER).exists()
    # a stage that could unseal them without taking the model is refused by the definitions
    stages = [s.model_dump() for s in load_definitions().stages]
    for s in stages:
        if s["name"] == "evaluate":
            s["inputs"].remove("train.model")
    with pytest.raises(ValueError, match="does not take train.model"):
        Definitions.model_validate({"stages": stages})


def test_nothing_upstream_reruns_after_the_test_labels_were_read(evaluated):
    """Test labels judge one model and one calibration, once: after evaluate, calibrate,
    train and everything upstream are frozen in this workspace, and evaluate itself is not
    handed them again."""
    before = (evaluated / "wingopt.lock").read_bytes()
    for args in (("run", "train", "--force"), ("run", "calibrate", "--set", "calibrate.floor_fraction=0.02"),
                 ("run", "split", "--force"), ("run", "ingest", "--force"), ("run", "generate", "--force"),
                 ("run", "all", "--set", "train.epochs=3")):
        res = invoke(*args, "--workspace", evaluated)
        assert res.exit_code == 2 and policy.RULE_AFTER_TEST in res.output, (args, res.output)
        assert "fresh workspace" in res.output
    assert (evaluated / "wingopt.lock").read_bytes() == before
    res = invoke("run", "evaluate", "--force", "--workspace", evaluated)
    assert res.exit_code == 2 and policy.RULE_READ_ONCE in res.output, res.output
    assert (evaluated / "wingopt.lock").read_bytes() == before
    # the unseal ledger alone keeps the freeze: deleting evaluate's entry and files does not lift it
    drop_lock_entries(evaluated, "evaluate")
    import shutil
    shutil.rmtree(evaluated / "artifacts/evaluate")
    res = invoke("run", "calibrate", "--force", "--workspace", evaluated)
    assert res.exit_code == 2 and policy.RULE_AFTER_TEST in res.output
    ledger = json.loads((evaluated / UNSEAL_LEDGER).read_text())["unsealed"]
    assert [e["stage"] for e in ledger] == ["evaluate"]
    assert set(ledger[0]["unsealed"]) == {"split.id_test_labels", "split.ood_labels"}
    assert ledger[0]["after"]["train.model"] == stage_hashes(evaluated, "train")["train.model"]
    assert ledger[0]["inputs"]["calibrate.intervals"] == stage_hashes(evaluated, "calibrate")["calibrate.intervals"]


def test_the_freeze_holds_on_any_one_of_ledger_lock_entry_and_files(evaluated):
    (evaluated / UNSEAL_LEDGER).unlink()  # lock entry and files remain
    res = invoke("run", "train", "--force", "--workspace", evaluated)
    assert res.exit_code == 2 and policy.RULE_AFTER_TEST in res.output
    drop_lock_entries(evaluated, "evaluate")  # files remain
    res = invoke("run", "train", "--force", "--workspace", evaluated)
    assert res.exit_code == 2 and policy.RULE_AFTER_TEST in res.output
    assert "frozen" in invoke("status", "--workspace", evaluated).output


@pytest.mark.parametrize("text", ["not json", '{"unsealed": 5}', "[1]", '{"unsealed": [{}]}'])
def test_a_damaged_ledger_is_a_one_line_refusal_and_status_warns(evaluated, text):
    (evaluated / UNSEAL_LEDGER).write_text(text)
    res = invoke("run", "evaluate", "--force", "--workspace", evaluated)
    assert res.exit_code == 2 and "unseal ledger" in res.output and len(res.output.strip().splitlines()) == 1
    res = invoke("run", "train", "--force", "--workspace", evaluated)
    assert res.exit_code == 2 and "unseal ledger" in res.output
    status = invoke("status", "--workspace", evaluated)
    assert status.exit_code == 0 and "warning" in status.output and "unseal ledger" in status.output
    assert (evaluated / UNSEAL_LEDGER).read_text() == text  # nothing rewritten


def test_a_failed_evaluation_still_counts_as_reading_the_labels(calibrated, monkeypatch):
    import functools

    import wingopt.stages.evaluate as ev

    @functools.wraps(ev.run)  # the same typed contract as the stage it replaces
    def boom(inputs, params, ctx):
        raise PipelineError("evaluate: failed after reading its inputs")

    monkeypatch.setattr(ev, "run", boom)
    res = invoke("run", "evaluate", "--workspace", calibrated)
    assert res.exit_code != 0 and "failed after reading" in res.output
    assert not (calibrated / "artifacts/evaluate").exists()
    res = invoke("run", "train", "--force", "--workspace", calibrated)
    assert res.exit_code == 2 and policy.RULE_AFTER_TEST in res.output


def test_worker_count_does_not_change_any_calibrate_hash(smoke, calibrated):
    res = invoke("run", "calibrate", "--workspace", calibrated, "--set", "execution.workers=1", "--force")
    assert res.exit_code == 0, res.output
    assert stage_hashes(calibrated, "calibrate") == stage_hashes(smoke, "calibrate")


def test_bad_calibrate_parameters_are_one_line_errors(calibrated):
    for item, words in (("calibrate.certificate_level=0.99", "certificate_level"),
                        ("calibrate.support_percentiles=[80,50]", "increase strictly"),
                        ("calibrate.floor_fraction=0", "floor_fraction")):
        res = invoke("run", "calibrate", "--workspace", calibrated, "--set", item)
        assert res.exit_code == 2 and words in res.output and len(res.output.strip().splitlines()) == 1, res.output


def test_misaligned_support_and_integer_ids_are_handled():
    from wingopt.stages.evaluate import _support
    sup = pa.table({ID_COLUMN: pa.array([7, 3, 9, 4], pa.int64()), "partition": ["ood", "id_test", "ood", "id_test"],
                    "d20": [1.0, 2.0, 3.0, 4.0]})
    assert _support(sup, "ood", [7, 9]).tolist() == [1.0, 3.0]
    with pytest.raises(PipelineError, match="not hold the cases of partition ood in split's order"):
        _support(sup, "ood", [9, 7])
    with pytest.raises(PipelineError, match="no rows of partition hidden"):
        _support(sup, "hidden", [1])
    from wingopt.stages.partitions import group_rows
    g = group_rows(sup, (ID_COLUMN,))
    assert g[(7,)].tolist() == [0] and isinstance(next(iter(g))[0], int)
    with pytest.raises(PipelineError, match="missing values"):
        group_rows(pa.table({"partition": ["a", None]}), ("partition",))


def test_misaligned_predictions_are_refused():
    ids = ["a", "b", "c"]
    table = pa.table({ID_COLUMN: ["a", "c", "b"], "partition": ["id_test"] * 3, "model": ["ridge"] * 3,
                      **{t: [0.0, 1.0, 2.0] for t in TARGET_COLUMNS}})
    sigma = pa.table({ID_COLUMN: ids, "partition": ["id_test"] * 3, **{t: [1.0] * 3 for t in TARGET_COLUMNS}})
    with pytest.raises(PipelineError, match="train.predictions does not hold the cases of partition id_test"):
        StoredPredictions(table, sigma, {"id_test": ids})
    ok = StoredPredictions(table.sort_by(ID_COLUMN), sigma, {"id_test": ids})
    assert ok.mean("id_test", "ridge")[:, 0].tolist() == [0.0, 2.0, 1.0]
    with pytest.raises(PipelineError, match="no physics_ensemble predictions"):
        ok.mean("id_test")


def test_status_shows_who_read_the_test_labels(smoke):
    doc = json.loads(invoke("status", "--workspace", smoke, "--json").output)
    assert [e["stage"] for e in doc["unsealed"]] == ["evaluate"]
    assert doc["unsealed"][0]["after"]["train.model"] == stage_hashes(smoke, "train")["train.model"]
    assert set(doc["metrics"]) >= {"calibrate", "evaluate"}
    table = invoke("status", "--workspace", smoke).output
    assert "read by evaluate" in table and "frozen" in table
