"""Pipeline core on test-only stages: exact lock content, staleness, tampering, seals,
the external-results rule, the process lock, hashing invariances."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from wingopt.pipeline import (ConfigError, Definitions, LockfileError, PipelineError, Runner, SealError, StaleError,
                              TamperError, WorkspaceBusy, load_preset, partition_sizes)
from wingopt.pipeline import policy, seals
from wingopt.pipeline.hashing import json_content_hash, sha256_file, table_content_hash
from wingopt.pipeline.proclock import PROCESS_LOCK_NAME, WorkspaceLock

sys.path.insert(0, str(Path(__file__).parent))
import pipeline_stages as ps

T0 = 1_800_000_000.0  # 2027-01-15T08:00:00Z: a fixed clock makes the lock byte-exact

# The whole lock of the tiny run alpha -> beta -> gamma. Parquet files' sha256 and size
# depend on the pyarrow version (its name is in the footer) and are checked against the
# files themselves; everything else, content hashes included, is pinned.
EXPECTED_LOCK = {'schema_version': 2,
                 'stages': {'alpha': {'definition_hash': '70a286eaf3438b3a58498a102597b1675542ddbda4e4d708bc9ed53ff10d6f4a',
                                      'deps': [],
                                      'finished': '2027-01-15T08:00:00.000Z',
                                      'outs': [{'ancestry': [],
                                                'artifact': 'alpha.metrics',
                                                'content_hash': '11a7bc4ee5438ac97a3f1a09ce0075976011bb1d2ed46758f1c405fe401a084d',
                                                'kind': 'json',
                                                'labels': [],
                                                'path': 'artifacts/alpha/metrics.json',
                                                'seal': 'open',
                                                'sha256': 'af5f838a0323555ade2d9df8d1859ba864bfdf5fb0b075b6382046f805ce232d',
                                                'size': 331,
                                                'unseal': None},
                                               {'ancestry': [],
                                                'artifact': 'alpha.numbers',
                                                'content_hash': 'ac6354c4e7ba33303d2512482fc100bcb1b5b14fee375f3c03b2838084d59dbe',
                                                'kind': 'table',
                                                'labels': ['all'],
                                                'path': 'artifacts/alpha/numbers.parquet',
                                                'seal': 'open',
                                                'sha256': '<file>',
                                                'size': '<file>',
                                                'unseal': None}],
                                      'package_version': '0.1.0',
                                      'params': {'study': {'n_cases': 2400, 'seed': 3}},
                                      'params_hash': '104209fdf55ee156d3c57f9d1d977ad05189867f811badc44abbc8b50ae1ac9e',
                                      'resources': {},
                                      'stage': 'alpha',
                                      'started': '2027-01-15T08:00:00.000Z'},
                            'beta': {'definition_hash': 'be486379caa17298dd4da9e7cc7ab9137c03a37ac34e8cd7be90fdbfdb0a1a45',
                                     'deps': [{'artifact': 'alpha.numbers',
                                               'content_hash': 'ac6354c4e7ba33303d2512482fc100bcb1b5b14fee375f3c03b2838084d59dbe',
                                               'path': 'artifacts/alpha/numbers.parquet',
                                               'sha256': '<file>',
                                               'size': '<file>'}],
                                     'finished': '2027-01-15T08:00:00.000Z',
                                     'outs': [{'ancestry': ['alpha.numbers'],
                                               'artifact': 'beta.hidden_labels',
                                               'content_hash': 'f42050d854335e5c4ecc270539d230c27332fb3c907af9a94598a941010a6e10',
                                               'kind': 'table',
                                               'labels': ['hidden'],
                                               'path': 'artifacts/beta/hidden_labels.parquet',
                                               'seal': 'sealed-labels',
                                               'sha256': '<file>',
                                               'size': '<file>',
                                               'unseal': 'never'},
                                              {'ancestry': ['alpha.numbers'],
                                               'artifact': 'beta.metrics',
                                               'content_hash': 'b69b924194ce12d9cdde64fca4b9e6821469edf106759f995cbd22870b6b8e0a',
                                               'kind': 'json',
                                               'labels': [],
                                               'path': 'artifacts/beta/metrics.json',
                                               'seal': 'open',
                                               'sha256': '0c27d9f8c9ba742d615b32a725e7c24603733e20e15fc9e50b57f75af21cbe85',
                                               'size': 347,
                                               'unseal': None},
                                              {'ancestry': ['alpha.numbers'],
                                               'artifact': 'beta.secret',
                                               'content_hash': '96322b27f6908dfbfe499d1efecd4e7d4fac536978f3fb6d9be1399e7fef4744',
                                               'kind': 'table',
                                               'labels': ['id_test'],
                                               'path': 'artifacts/beta/secret.parquet',
                                               'seal': 'sealed-labels',
                                               'sha256': '<file>',
                                               'size': '<file>',
                                               'unseal': 'after:gamma.model'},
                                              {'ancestry': ['alpha.numbers'],
                                               'artifact': 'beta.train_labels',
                                               'content_hash': 'b1e5019186dd9a96dfcad7c3efd97c2b7ef39a44672a20c5c8945b890a6ab8a5',
                                               'kind': 'table',
                                               'labels': ['train'],
                                               'path': 'artifacts/beta/train_labels.parquet',
                                               'seal': 'open',
                                               'sha256': '<file>',
                                               'size': '<file>',
                                               'unseal': None}],
                                     'package_version': '0.1.0',
                                     'params': {'split': {'strata_bins': 4}},
                                     'params_hash': '2c58fbcaebb1f46157486080ec61019247fbf87adb46aae8f5d9e3281b6e0770',
                                     'resources': {},
                                     'stage': 'beta',
                                     'started': '2027-01-15T08:00:00.000Z'},
                            'gamma': {'definition_hash': 'e5355da13276b93433f50d663652dc97e94382bf9548edc8e27e990ca1c0ff05',
                                      'deps': [{'artifact': 'beta.train_labels',
                                                'content_hash': 'b1e5019186dd9a96dfcad7c3efd97c2b7ef39a44672a20c5c8945b890a6ab8a5',
                                                'path': 'artifacts/beta/train_labels.parquet',
                                                'sha256': '<file>',
                                                'size': '<file>'}],
                                      'finished': '2027-01-15T08:00:00.000Z',
                                      'outs': [{'ancestry': ['alpha.numbers', 'beta.train_labels'],
                                                'artifact': 'gamma.model',
                                                'content_hash': '90c195ea3e9a976d91372e722a94d130bbe27c8ccb8ef6f40bef795e73478c60',
                                                'kind': 'json',
                                                'labels': ['train'],
                                                'path': 'artifacts/gamma/model.json',
                                                'seal': 'open',
                                                'sha256': '8d623d9a2266ee7167a9d8c790ea988bf7b1ef5e7914e061a7e5ea312c566687',
                                                'size': 333,
                                                'unseal': None}],
                                      'package_version': '0.1.0',
                                      'params': {},
                                      'params_hash': 'ca3d163bab055381827226140568f3bef7eaac187cebd76878e0b63e9e442356',
                                      'resources': {},
                                      'stage': 'gamma',
                                      'started': '2027-01-15T08:00:00.000Z'}}}


def runner(ws, *extra, overrides=("study.seed=3",), **kw):
    return Runner(ws, preset="smoke", overrides=list(overrides), definitions=ps.definitions(*extra),
                  clock=lambda: T0, **kw)


def run_base(ws, **kw):
    r = runner(ws, **kw)
    for name in ("alpha", "beta", "gamma"):
        assert r.run(name).ran
    return r


def test_exact_lockfile_of_a_tiny_run(tmp_path):
    run_base(tmp_path)
    text = (tmp_path / "wingopt.lock").read_text()
    lock = json.loads(text)
    for e in lock["stages"].values():
        for o in e["deps"] + e["outs"]:
            if o["path"].endswith(".parquet"):
                assert o["sha256"] == sha256_file(tmp_path / o["path"])
                assert o["size"] == (tmp_path / o["path"]).stat().st_size
                o["sha256"] = o["size"] = "<file>"
    assert lock == EXPECTED_LOCK
    # canonical form: sorted keys, two-space indent, trailing newline
    assert text == json.dumps(json.loads(text), sort_keys=True, indent=2, ensure_ascii=False) + "\n"


def test_rerun_is_a_no_op_and_lock_is_not_rewritten(tmp_path):
    r = run_base(tmp_path)
    before = (tmp_path / "wingopt.lock").stat().st_mtime_ns
    assert [x.ran for x in r.run_all()] == [False, False, False]
    assert (tmp_path / "wingopt.lock").stat().st_mtime_ns == before
    assert {s.state for s in r.states().values()} == {"done"}


def test_changed_parameter_makes_stage_and_descendants_stale(tmp_path):
    run_base(tmp_path)
    st = runner(tmp_path, overrides=["study.seed=3", "split.strata_bins=3"]).states()
    assert st["alpha"].state == "done"
    assert st["beta"].state == "stale" and "split.strata_bins" in st["beta"].reason
    assert st["gamma"].state == "stale" and "beta" in st["gamma"].reason
    st = runner(tmp_path, overrides=["study.seed=4"]).states()
    assert [st[n].state for n in ("alpha", "beta", "gamma")] == ["stale"] * 3
    r = runner(tmp_path, overrides=["study.seed=3", "split.strata_bins=3"])
    with pytest.raises(StaleError, match=f"input beta.train_labels is stale .*run `wingopt run beta -w {tmp_path}` "
                                         "first"):
        r.run("gamma", deps=False)
    # run gamma brings beta up to date first; beta's rerun rewrites train_labels with the
    # same bytes, so gamma is up to date again
    assert [(x.stage, x.ran) for x in r.make("gamma")] == [("alpha", False), ("beta", True), ("gamma", False)]
    assert {x.state for x in r.states().values()} == {"done"}
    assert [x.ran for x in r.run_all()] == [False, False, False]


def test_one_changed_byte_fails_check_and_downstream_runs(tmp_path):
    r = run_base(tmp_path)
    paths = sorted(p for p in (tmp_path / "artifacts").rglob("*") if p.is_file())
    assert len(paths) == 7
    for p in paths:
        original = p.read_bytes()
        data = bytearray(original)
        data[len(data) // 2] ^= 0x01
        p.write_bytes(bytes(data))
        rel = p.relative_to(tmp_path).as_posix()
        problems = r.check()
        assert len(problems) == 1 and problems[0].startswith(rel), problems
        with pytest.raises(TamperError, match=rel.split("/")[1]):
            r.run_all()
        p.write_bytes(original)
    assert r.check() == []
    (tmp_path / "artifacts/alpha/numbers.parquet").write_bytes(b"x" + paths[1].read_bytes()[1:])
    with pytest.raises(TamperError, match="alpha"):
        r.run("beta", force=True)
    with pytest.raises(TamperError, match="stage 'alpha': output artifacts/alpha/numbers.parquet was modified"):
        r.run("gamma", force=True)  # a tampered upstream stops it, as it stops run all
    with pytest.raises(StaleError, match="upstream stage 'alpha' is tampered"):
        r.run("gamma", force=True, deps=False)


def test_sealed_label_input_refused_by_rule(tmp_path):
    run_base(tmp_path)
    cases = [
        (ps.stage("peek", "peek", inputs=["beta.secret"], reads_labels=["id_test"], outputs=[{"name": "out", "kind": "json"}]),
         policy.RULE_UNDECLARED),
        (ps.stage("peek", "peek", inputs=["beta.hidden_labels"], unseals=["beta.hidden_labels"],
                  outputs=[{"name": "out", "kind": "json"}]), policy.RULE_HIDDEN),
        (ps.stage("peek", "peek", inputs=["alpha.numbers"], reads_labels=["train"], outputs=[{"name": "out", "kind": "json"}]),
         policy.RULE_LABEL_ACCESS),
    ]
    for extra, rule in cases:
        with pytest.raises(SealError, match=f"\\[{rule}\\]"):
            runner(tmp_path, extra).run("peek")
    # unsealing without taking the model that unseals: refused by the definitions themselves
    early = ps.stage("peek", "peek", inputs=["beta.secret"], reads_labels=["id_test"], unseals=["beta.secret"],
                     outputs=[{"name": "out", "kind": "json"}])
    with pytest.raises(ValueError, match="does not take gamma.model"):
        ps.definitions(early)
    # ... and by the reader check, should a definition slip through or the model not be locked
    reader = policy.Reader("peek", ("id_test",), ("beta.secret",), ("gamma.model", "beta.secret"))
    secret = seals.Seal("beta.secret", seals.SEALED_LABELS, ("id_test",), "after:gamma.model")
    with pytest.raises(SealError, match=f"\\[{policy.RULE_UNSEAL}\\]"):
        policy.check_read(reader, secret, recorded=["beta.secret"], external=[])
    policy.check_read(reader, secret, recorded=["beta.secret", "gamma.model"], external=[])
    # unsealed once the model is locked and read by the same stage
    ok = ps.stage("peek", "peek", inputs=["gamma.model", "beta.secret"], reads_labels=["train", "id_test"],
                  unseals=["beta.secret"], outputs=[{"name": "out", "kind": "json"}])
    assert runner(tmp_path, ok).run("peek").ran


def test_sealed_artifact_handed_by_path_is_refused(tmp_path):
    run_base(tmp_path)
    copy = tmp_path / "elsewhere" / "innocent.parquet"
    copy.parent.mkdir()
    copy.write_bytes((tmp_path / "artifacts/beta/secret.parquet").read_bytes())
    r = runner(tmp_path)
    with pytest.raises(SealError, match=policy.RULE_UNDECLARED):
        r.run("gamma", {"train_labels": copy})
    # rewritten without its metadata: the content hash still identifies it
    pq.write_table(pq.read_table(copy).replace_schema_metadata(None), copy)
    with pytest.raises(SealError, match=policy.RULE_UNDECLARED):
        r.run("gamma", {"train_labels": copy})
    hidden = tmp_path / "elsewhere" / "h.parquet"
    hidden.write_bytes((tmp_path / "artifacts/beta/hidden_labels.parquet").read_bytes())
    with pytest.raises(SealError, match=policy.RULE_HIDDEN):
        r.run("gamma", {"train_labels": hidden})
    stranger = tmp_path / "elsewhere" / "s.parquet"
    pq.write_table(pa.table({"case_id": [9], "y": [1.0]}), stranger)
    with pytest.raises(SealError, match=policy.RULE_UNRECORDED):
        r.run("gamma", {"train_labels": stranger})
    # an open artifact of the right partition may be handed
    good = tmp_path / "elsewhere" / "t.parquet"
    good.write_bytes((tmp_path / "artifacts/beta/train_labels.parquet").read_bytes())
    assert r.run("gamma", {"train_labels": good}).ran


def test_external_results_freeze_the_study(tmp_path):
    verify = ps.stage("verify", "verify", inputs=["gamma.model"], reads_labels=["train"],
                      outputs=[{"name": "results", "kind": "table", "seal": "external-results"}])
    run_base(tmp_path)
    r = runner(tmp_path, verify)
    assert r.run("verify").ran
    for name in ("alpha", "beta", "gamma", "verify"):
        with pytest.raises(SealError, match=policy.RULE_AFTER_VERIFY):
            r.run(name, force=True)
    handed = tmp_path / "r.parquet"
    handed.write_bytes((tmp_path / "artifacts/verify/results.parquet").read_bytes())
    reader = ps.stage("late", "peek", inputs=["gamma.model"], reads_labels=["train"],
                      outputs=[{"name": "out", "kind": "json"}])
    with pytest.raises(SealError, match=policy.RULE_EXTERNAL):
        runner(tmp_path, verify, reader).run("late", {"model": handed})
    bad = ps.BASE + [verify, ps.stage("late", "peek", inputs=["verify.results"], outputs=[{"name": "o", "kind": "json"}])]
    with pytest.raises(ValueError, match="external results"):
        Definitions.model_validate({"stages": bad})


def test_definitions_refuse_hidden_label_readers():
    bad = ps.BASE + [ps.stage("x", "peek", inputs=["beta.hidden_labels"], reads_labels=["hidden"],
                              outputs=[{"name": "o", "kind": "json"}])]
    with pytest.raises(ValueError, match="never read"):
        Definitions.model_validate({"stages": bad})


def test_second_process_on_the_workspace_is_refused(tmp_path):
    r = runner(tmp_path)
    with WorkspaceLock(tmp_path):
        with pytest.raises(WorkspaceBusy, match=f"pid {os.getpid()}"):
            r.run("alpha")
    assert not (tmp_path / "wingopt.lock").exists()
    assert r.run("alpha").ran


def test_stale_process_lock_is_detected_and_replaced(tmp_path):
    (tmp_path / PROCESS_LOCK_NAME).write_text(json.dumps({"pid": 999999999, "host": "gone", "since": "then"}))
    logs = []
    assert runner(tmp_path, log=logs.append).run("alpha").ran
    assert any("stale workspace lock of pid 999999999" in m for m in logs)
    assert (tmp_path / PROCESS_LOCK_NAME).read_text() == ""


def test_malformed_lockfile_is_refused_in_one_line(tmp_path):
    run_base(tmp_path)
    path = tmp_path / "wingopt.lock"
    lock = json.loads(path.read_text())
    lock["stages"]["alpha"]["outs"][0]["sha256"] = "xyz"
    path.write_text(json.dumps(lock))
    with pytest.raises(LockfileError, match="stages.alpha.outs.0.sha256") as exc:
        runner(tmp_path).states()
    assert "\n" not in str(exc.value)
    path.write_text("{not json")
    with pytest.raises(LockfileError, match="invalid"):
        runner(tmp_path).states()


def test_content_hash_ignores_writer_options_and_chunking(tmp_path):
    t = pa.table({"case_id": np.arange(1000, dtype=np.int64), "x": np.linspace(-1, 1, 1000),
                  "name": [f"w{i}" for i in range(1000)]})
    h = table_content_hash(t)
    chunked = pa.Table.from_batches(t.to_batches(max_chunksize=77))
    assert table_content_hash(chunked) == h
    for i, opts in enumerate([dict(compression="snappy", row_group_size=100), dict(compression="none")]):
        pq.write_table(t, tmp_path / f"{i}.parquet", **opts)
        assert table_content_hash(pq.read_table(tmp_path / f"{i}.parquet")) == h
    assert table_content_hash(t.set_column(1, "x", pa.array(np.linspace(-1, 1, 1000) + 1e-16))) != h
    assert table_content_hash(t.rename_columns(["case_id", "X", "name"])) != h
    assert table_content_hash(pa.table({"v": [0.0]})) == table_content_hash(pa.table({"v": [-0.0]}))
    assert json_content_hash({"a": 1, "timing": 3}, ("timing",)) == json_content_hash({"a": 1}, ("timing",))
    assert json_content_hash({"a": 1}) != json_content_hash({"a": 2})


def test_numeric_list_columns_hash_by_lengths_and_values_not_by_chunks():
    a = pa.table({"v": pa.array([[1.0, 2.0], [3.0]], pa.list_(pa.float64()))})
    same = pa.table({"v": pa.chunked_array([pa.array([[1.0, 2.0]], pa.list_(pa.float64())),
                                            pa.array([[3.0]], pa.list_(pa.float64()))])})
    narrower = pa.table({"v": pa.array([[1.0, 2.0], [3.0]], pa.list_(pa.float32()))})
    assert table_content_hash(a) == table_content_hash(narrower)
    regrouped = pa.table({"v": pa.array([[1.0], [2.0, 3.0]], pa.list_(pa.float64()))})
    changed = pa.table({"v": pa.array([[1.0, 2.0], [3.5]], pa.list_(pa.float64()))})
    assert table_content_hash(a) == table_content_hash(same)
    assert len({table_content_hash(t) for t in (a, regrouped, changed)}) == 3
    assert table_content_hash(a.slice(1)) == table_content_hash(pa.table({"v": pa.array([[3.0]], pa.list_(pa.float64()))}))


def test_overrides_are_validated_in_one_line():
    assert load_preset("smoke", ["study.n_cases=900"]).study.n_cases == 900
    for item, msg in [("study.n_cases=ten", "n_cases"), ("study.nope=1", "unknown parameter 'nope'"),
                      ("nosuch.x=1", "unknown section"), ("seed=1", "section.key"), ("study.seed", "section.key=value"),
                      ("execution.executor=gpu", "executor")]:
        with pytest.raises(ConfigError, match=msg):
            load_preset("smoke", [item])
    with pytest.raises(ConfigError, match="unknown preset 'huge'"):
        load_preset("huge")


def test_partition_sizes_follow_paper_table_3():
    assert partition_sizes(150_000) == {"train": 73_000, "validation": 15_000, "calibration": 15_000,
                                        "id_test": 15_000, "hidden": 20_000, "ood": 12_000}
    assert load_preset("paper").study.n_cases == 150_000
    for n in (300, 2400, 20_000, 77_777):
        s = partition_sizes(n)
        assert sum(s.values()) == n and s["ood"] % 6 == 0
        assert abs(s["validation"] / n - 0.1) < 0.005 and abs(s["hidden"] / n - 2 / 15) < 0.005


def test_split_at_paper_scale_gives_table_3_and_six_disjoint_ood_categories(tmp_path):
    """The split function alone on a synthetic 150,000-row database (no solver)."""
    from wingopt.conventions import BOUNDS, FEATURE_COLUMNS, ID_COLUMN, INPUT_COLUMNS, TARGET_COLUMNS
    from wingopt.pipeline.contract import ChunkCache, Context
    from wingopt.pipeline.settings import ExecutionSettings, SplitSettings, StudySettings
    from wingopt.pipeline.executor import Executor
    from wingopt.stages import split

    rng = np.random.default_rng(1)
    n = 150_000
    cols = {ID_COLUMN: np.arange(n, dtype=np.int64)}
    cols.update({c: rng.uniform(*BOUNDS[c], n) for c in INPUT_COLUMNS})
    cols.update({c: rng.normal(size=n) for c in ("S", "AR", "mac", "q")})
    cols.update({c: rng.normal(size=n) for c in TARGET_COLUMNS})
    db = pa.table({k: cols[k] for k in (ID_COLUMN, *FEATURE_COLUMNS, *TARGET_COLUMNS)})
    result = split.run(split.SplitInputs(database=db),
                       split.SplitParams(study=StudySettings(seed=0), split=SplitSettings(strata_bins=4)),
                       Context("split", ExecutionSettings(), ChunkCache(tmp_path), Executor("inline", 1, "")))
    out = {name: getattr(result, name) for name in split.SplitOutputs.model_fields}
    sizes = {p: out[f"{p}_features"].num_rows for p in split.PARTITIONS}
    assert sizes == {"train": 73_000, "validation": 15_000, "calibration": 15_000, "id_test": 15_000,
                     "ood": 12_000, "hidden": 20_000}
    ids = np.concatenate([out[f"{p}_labels"].column(ID_COLUMN).to_numpy() for p in split.PARTITIONS])
    assert len(np.unique(ids)) == n
    cats = out["ood_features"].column("ood_category").to_pylist()
    assert {c: cats.count(c) for c in split.OOD_CATEGORIES} == {c: 2000 for c in split.OOD_CATEGORIES}
    assert out["metrics"]["sizes"] == sizes
    # quartile strata of AR, alpha, V: each ID partition holds every stratum in proportion
    for p in ("hidden", "id_test", "calibration", "validation"):
        f = out[f"{p}_features"]
        for c in ("AR", "alpha", "V"):
            assert abs(np.mean(f.column(c).to_numpy()) - np.mean(out["train_features"].column(c).to_numpy())) < 0.02 * \
                np.std(cols[c])


def test_seal_edited_in_the_lock_is_caught(tmp_path):
    run_base(tmp_path)
    path = tmp_path / "wingopt.lock"
    lock = json.loads(path.read_text())
    for o in lock["stages"]["beta"]["outs"]:
        if o["artifact"] == "beta.hidden_labels":
            o.update(seal="open", labels=["train"], unseal=None)
        if o["artifact"] == "beta.train_labels":
            o["labels"] = []
    path.write_text(json.dumps(lock))
    r = runner(tmp_path)
    problems = r.check()
    assert len(problems) == 2 and all("seal recorded in the lock differs" in p for p in problems)
    assert r.states()["beta"].state == "tampered"
    with pytest.raises(TamperError, match="seal of artifacts/beta/hidden_labels.parquet differs"):
        r.run("gamma", force=True)
    with pytest.raises(SealError, match=policy.RULE_HIDDEN):  # the file's own seal still speaks
        r.run("gamma", {"train_labels": tmp_path / "artifacts/beta/hidden_labels.parquet"})


def test_changed_seal_in_the_definitions_makes_the_stage_stale(tmp_path):
    run_base(tmp_path)
    stricter = [dict(s) for s in ps.BASE]
    stricter[1] = dict(stricter[1], outputs=[dict(o) for o in stricter[1]["outputs"]])
    stricter[1]["outputs"][0].update(seal="sealed-labels", unseal="never")
    r = Runner(tmp_path, preset="smoke", overrides=["study.seed=3"],
               definitions=Definitions.model_validate({"stages": stricter}), clock=lambda: T0)
    st = r.states()
    assert st["beta"].state == "stale" and "definition in stages.toml changed" in st["beta"].reason
    assert st["gamma"].state == "stale"


def test_handed_file_must_be_the_declared_artifact(tmp_path):
    run_base(tmp_path)
    with pytest.raises(ConfigError, match="is alpha.numbers, not beta.train_labels"):
        runner(tmp_path).run("gamma", {"train_labels": tmp_path / "artifacts/alpha/numbers.parquet"})


def test_definitions_refuse_a_stage_that_drops_labels():
    leaky = ps.BASE + [ps.stage("leak", "peek", inputs=["beta.train_labels"], reads_labels=["train"],
                                outputs=[{"name": "o", "kind": "json", "labels": []}])]
    with pytest.raises(ValueError, match="drops the labels train"):
        Definitions.model_validate({"stages": leaky})


def test_lock_with_inconsistent_params_hash_is_refused(tmp_path):
    run_base(tmp_path)
    path = tmp_path / "wingopt.lock"
    lock = json.loads(path.read_text())
    lock["stages"]["alpha"]["params"]["study"]["seed"] = 99
    path.write_text(json.dumps(lock))
    with pytest.raises(LockfileError, match="params_hash is not the hash of its params"):
        runner(tmp_path).states()


def test_lock_check_without_a_lock_is_an_error(tmp_path):
    with pytest.raises(LockfileError, match="no lockfile"):
        runner(tmp_path).check()


def test_overrides_merge_with_the_recorded_study_unless_a_preset_is_given(tmp_path):
    Runner(tmp_path, preset="smoke", overrides=["study.seed=3", "split.strata_bins=3"],
           definitions=ps.definitions()).run("alpha")
    assert Runner(tmp_path, overrides=["study.seed=5"], definitions=ps.definitions()).overrides == \
        ["study.seed=5", "split.strata_bins=3"]
    assert Runner(tmp_path, preset="smoke", definitions=ps.definitions()).overrides == []
    assert Runner(tmp_path, definitions=ps.definitions()).preset.split.strata_bins == 3


def test_second_process_holding_the_workspace_refuses_a_run(tmp_path):
    import subprocess

    code = ("import sys, time; from pathlib import Path; from wingopt.pipeline.proclock import WorkspaceLock\n"
            "with WorkspaceLock(Path(sys.argv[1])):\n    print('held', flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(WorkspaceBusy, match=f"pid {proc.pid}"):
            runner(tmp_path).run("alpha")
    finally:
        proc.kill()
        proc.wait()
    assert runner(tmp_path).run("alpha").ran  # the kernel released the dead holder's lock


def test_forged_seal_on_a_handed_file_grants_nothing(tmp_path):
    run_base(tmp_path)
    secret = pq.read_table(tmp_path / "artifacts/beta/secret.parquet")
    forged = secret.select(secret.column_names[::-1]).replace_schema_metadata(
        {b"wingopt": json.dumps({"artifact": "beta.train_labels", "seal": "open", "labels": ["train"],
                                 "unseal": None, "ancestry": []}).encode()})
    pq.write_table(forged, tmp_path / "forged.parquet")
    with pytest.raises(SealError, match=policy.RULE_UNRECORDED):
        runner(tmp_path).run("gamma", {"train_labels": tmp_path / "forged.parquet"})


def test_malformed_embedded_seal_is_a_one_line_error(tmp_path):
    run_base(tmp_path)
    for meta in (b"{not json", json.dumps({"artifact": "x", "seal": "open", "labels": 5}).encode(),
                 json.dumps({"artifact": "x", "seal": "sealed"}).encode()):
        pq.write_table(pa.table({"y": [1.0]}).replace_schema_metadata({b"wingopt": meta}), tmp_path / "m.parquet")
        with pytest.raises(PipelineError, match="embedded seal") as exc:
            runner(tmp_path).run("gamma", {"train_labels": tmp_path / "m.parquet"})
        assert "\n" not in str(exc.value)


@pytest.mark.parametrize("edit", ["open the seal", "delete the entry"])
def test_editing_the_lock_does_not_lift_the_verify_freeze(tmp_path, edit):
    verify = ps.stage("verify", "verify", inputs=["gamma.model"], reads_labels=["train"],
                      outputs=[{"name": "results", "kind": "table", "seal": "external-results"}])
    run_base(tmp_path)
    assert runner(tmp_path, verify).run("verify").ran
    path = tmp_path / "wingopt.lock"
    lock = json.loads(path.read_text())
    if edit == "open the seal":
        lock["stages"]["verify"]["outs"][0]["seal"] = "open"
    else:
        del lock["stages"]["verify"]
    path.write_text(json.dumps(lock))
    with pytest.raises(SealError, match=policy.RULE_AFTER_VERIFY):
        runner(tmp_path, verify, overrides=["study.seed=4"]).run("alpha")


def test_changed_function_or_access_in_the_definitions_makes_the_stage_stale(tmp_path):
    run_base(tmp_path)
    for change in ({"function": "pipeline_stages:peek"}, {"reads_labels": ["train", "validation"]}):
        defs = [dict(s) for s in ps.BASE]
        defs[2] = dict(defs[2], **change)
        r = Runner(tmp_path, preset="smoke", overrides=["study.seed=3"],
                   definitions=Definitions.model_validate({"stages": defs}), clock=lambda: T0)
        assert r.states()["gamma"].state == "stale"
        assert r.states()["beta"].state == "done"


@pytest.mark.parametrize("bad, message", [
    (ps.stage("late", "peek", inputs=["gamma.model"], reads_labels=["all"], outputs=[{"name": "o", "kind": "json"}]),
     "only stages up to the partitioner"),
    (ps.stage("again", "peek", inputs=["gamma.model"], declassifies=True, outputs=[{"name": "o", "kind": "json"}]),
     "only one stage may declassify"),
])
def test_definitions_refuse_reading_everything_after_the_partitioner(bad, message):
    with pytest.raises(ValueError, match=message):
        Definitions.model_validate({"stages": ps.BASE + [bad]})


def test_definitions_refuse_an_unseal_condition_that_comes_first():
    defs = [dict(s) for s in ps.BASE]
    defs[1] = dict(defs[1], outputs=[dict(o) for o in defs[1]["outputs"]])
    defs[1]["outputs"][1]["unseal"] = "after:alpha.metrics"
    with pytest.raises(ValueError, match="not made after it"):
        Definitions.model_validate({"stages": defs})


def test_a_crash_while_writing_outputs_leaves_the_stage_missing_and_a_rerun_recovers(tmp_path, monkeypatch):
    from wingopt.pipeline import store

    run_base(tmp_path)
    real = store.write_table
    calls = []

    def crash_on_second(table, path, seal, run=None, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt  # as Ctrl-C between two outputs
        return real(table, path, seal, run, **kw)

    monkeypatch.setattr(store, "write_table", crash_on_second)
    with pytest.raises(KeyboardInterrupt):
        runner(tmp_path).run("beta", force=True)
    monkeypatch.setattr(store, "write_table", real)
    st = runner(tmp_path).states()  # no entry, but its files (one new, the others old) are there
    assert st["beta"].state == "unrecorded" and st["gamma"].state == "stale"
    assert "4 artifact file(s) on disk but no lock entry (a run killed while writing" in st["beta"].reason
    logs = []
    assert [x.ran for x in runner(tmp_path, log=logs.append).run_all()] == [False, True, False]
    assert logs == ["beta: replacing 4 artifact file(s) that no lock entry records"]
    assert {x.state for x in runner(tmp_path).states().values()} == {"done"}


def test_bad_study_record_or_workspace_path_is_refused(tmp_path):
    (tmp_path / "study.json").write_text(json.dumps({"preset": "smoke", "overrides": [1]}))
    with pytest.raises(ConfigError, match="not a valid study record"):
        Runner(tmp_path, definitions=ps.definitions())
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        Runner(f, definitions=ps.definitions())


# ------------------------------------------------ run <stage> brings its upstream up to date

def test_run_on_an_empty_workspace_runs_the_upstream_first(tmp_path):
    with pytest.raises(StaleError, match=f"input beta.train_labels does not exist yet: run `wingopt run beta -w "
                                         f"{tmp_path / 'a'}` first"):
        runner(tmp_path / "a").run("gamma", deps=False)
    assert not (tmp_path / "a" / "wingopt.lock").exists() and not (tmp_path / "a" / "study.json").exists()
    results = runner(tmp_path / "a").make("gamma")
    assert [(x.stage, x.ran) for x in results] == [("alpha", True), ("beta", True), ("gamma", True)]
    # the same lock as running the three stages one by one
    run_base(tmp_path / "b")
    assert (tmp_path / "a" / "wingopt.lock").read_text() == (tmp_path / "b" / "wingopt.lock").read_text()
    assert [(x.stage, x.ran) for x in runner(tmp_path / "a").make("gamma")] == \
        [("alpha", False), ("beta", False), ("gamma", False)]


def test_run_of_a_stage_leaves_its_downstream_and_siblings_alone(tmp_path):
    late = ps.stage("late", "verify", inputs=["gamma.model"], reads_labels=["train"],
                    outputs=[{"name": "results", "kind": "table"}])
    r = runner(tmp_path, late)
    assert [x.stage for x in r.make("beta")] == ["alpha", "beta"]
    assert [s.name for s in r.upstream(r.definitions.get("late"))] == ["alpha", "beta", "gamma"]
    assert [s.name for s in r.upstream(r.definitions.get("late"), handed=["model"])] == []
    st = r.states()
    assert [st[n].state for n in ("alpha", "beta", "gamma", "late")] == ["done", "done", "missing", "missing"]


def test_run_all_until_a_stage_stops_there(tmp_path):
    r = runner(tmp_path)
    assert [(x.stage, x.ran) for x in r.run_all(until="beta")] == [("alpha", True), ("beta", True)]
    assert r.states()["gamma"].state == "missing"
    with pytest.raises(ConfigError, match="unknown stage 'nosuch'"):
        r.run_all(until="nosuch")


def test_a_frozen_upstream_is_never_rerun_by_run_stage(tmp_path):
    verify = ps.stage("verify", "verify", inputs=["gamma.model"], reads_labels=["train"],
                      outputs=[{"name": "results", "kind": "table", "seal": "external-results"}])
    ok = ps.stage("peek", "peek", inputs=["gamma.model", "beta.secret"], reads_labels=["train", "id_test"],
                  unseals=["beta.secret"], outputs=[{"name": "out", "kind": "json"}])
    run_base(tmp_path)
    assert runner(tmp_path, ok).run("peek").ran
    before = (tmp_path / "wingopt.lock").read_bytes()
    # a new seed makes alpha stale: peek's read of the test labels freezes it
    with pytest.raises(SealError, match=f"\\[{policy.RULE_AFTER_TEST}\\] stage 'alpha' may not run again"):
        runner(tmp_path, ok, overrides=["study.seed=4"]).run("peek")
    assert (tmp_path / "wingopt.lock").read_bytes() == before
    assert runner(tmp_path, ok, verify).run("verify").ran
    before = (tmp_path / "wingopt.lock").read_bytes()
    with pytest.raises(SealError, match=f"\\[{policy.RULE_AFTER_VERIFY}\\] stage 'alpha' may not run again"):
        runner(tmp_path, ok, verify, overrides=["study.seed=4"]).run_all(until="gamma")
    assert (tmp_path / "wingopt.lock").read_bytes() == before  # refused before anything ran


def test_run_cli_brings_the_upstream_up_to_date_with_run_all_progress(tmp_path, monkeypatch):
    from conftest import invoke

    monkeypatch.setattr("wingopt.pipeline.runner.load_definitions", ps.definitions)
    ws = tmp_path / "ws"

    def lines(res):  # stdout's lines (the progress bars, on stderr, leave blank lines)
        return [ln for ln in res.output.splitlines() if ln.strip()]

    args = ("--workspace", ws, "--preset", "smoke", "--set", "study.seed=3")
    res = invoke("run", "gamma", *args, "--no-deps")
    assert res.exit_code == 2 and f"input beta.train_labels does not exist yet: run `wingopt run beta -w {ws}` " \
        "first" in " ".join(res.output.split()), res.output
    res = invoke("run", "all", *args, "--until", "beta")
    assert res.exit_code == 0, res.output
    assert [ln.split(":")[0] for ln in lines(res)] == ["alpha", "beta"]
    res = invoke("run", "gamma", *args)
    assert res.exit_code == 0, res.output
    assert lines(res)[:2] == ["alpha: up to date", "beta: up to date"]
    assert lines(res)[2].startswith("gamma: done in")
    res = invoke("run", "gamma", "--workspace", ws)
    assert lines(res) == ["alpha: up to date", "beta: up to date", "gamma: up to date",
                                       "everything is up to date"]
    res = invoke("run", "gamma", "--workspace", ws, "--until", "beta")
    assert res.exit_code == 2 and "--until applies to 'all'" in res.output


# ---------------------------------------------------------------- optional outputs

def test_an_optional_output_is_recorded_only_when_written_and_its_reader_gets_none(tmp_path):
    """``OutputDef.optional`` (issue 22: the Sobol front of an optimiser study only)."""
    from wingopt.pipeline import lockfile as lf
    from wingopt.pipeline import store

    ws = tmp_path / "ws"
    r = runner(ws, *ps.OPTIONAL, overrides=["study.seed=3"])
    assert r.run("reader").ran
    lock = lf.load(ws)
    assert {o.artifact for o in lock.stages["maybe"].outs} == {"maybe.main", "maybe.extra"}
    assert {d.artifact for d in lock.stages["reader"].deps} == {"maybe.main", "maybe.extra"}
    assert store.read_json(ws / "artifacts/reader/seen.json")[0] == {"extra": {"odd": True}}
    # an even seed: the optional output is neither written nor recorded, nor a dep of its reader
    r = runner(ws, *ps.OPTIONAL, overrides=["study.seed=4"])
    assert r.run("reader").ran
    lock = lf.load(ws)
    assert {o.artifact for o in lock.stages["maybe"].outs} == {"maybe.main"}
    assert not (ws / "artifacts/maybe/extra.json").exists()  # the earlier run's file is gone
    assert {d.artifact for d in lock.stages["reader"].deps} == {"maybe.main"}
    assert store.read_json(ws / "artifacts/reader/seen.json")[0] == {"extra": None}
    assert {k: v.state for k, v in r.states().items() if k in ("maybe", "reader")} == {"maybe": "done",
                                                                                        "reader": "done"}
    assert r.check() == []
    # adding optional stages to the definitions leaves the other stages' definition hashes alone
    plain = ps.definitions().get("alpha")
    assert plain.definition_hash() == ps.definitions(*ps.OPTIONAL).get("alpha").definition_hash()


def test_a_required_output_returned_as_none_is_refused(tmp_path):
    bad = [dict(ps.OPTIONAL[0], outputs=[{"name": "main", "kind": "json"}, {"name": "extra", "kind": "json"}])]
    with pytest.raises(PipelineError, match=r"stage 'maybe' output 'extra' is NoneType, declared json"):
        runner(tmp_path / "ws", *bad, overrides=["study.seed=4"]).run("maybe")


# ---------------------------------------------------------------- typed stage contracts

def test_check_contract_refuses_a_contract_that_differs_from_the_declaration(tmp_path):
    from wingopt.pipeline.contract import check_contract, contract_of

    defs = ps.definitions()
    for s in defs.stages:  # the toy stages match their declarations
        check_contract(s, contract_of(s.load_function()))
    renamed = [dict(s) for s in ps.BASE]
    renamed[2] = dict(renamed[2], outputs=[{"name": "weights", "kind": "json"}])
    gamma = Definitions.model_validate({"stages": renamed}).get("gamma")
    with pytest.raises(PipelineError, match=r"stage 'gamma': its outputs contract has \['model'\], stages.toml "
                                            r"declares \['weights'\]"):
        check_contract(gamma, contract_of(ps.fit))
    extra = ps.stage("late", "fit", inputs=["beta.train_labels", "alpha.metrics"], reads_labels=["train"],
                     outputs=[{"name": "model", "kind": "json"}])
    with pytest.raises(PipelineError, match=r"its inputs contract has \['train_labels'\]"):
        check_contract(ps.definitions(extra).get("late"), contract_of(ps.fit))
    other = ps.stage("delta", "make_numbers", params=["split"], outputs=ps.BASE[0]["outputs"])
    with pytest.raises(PipelineError, match=r"its params contract has \['study'\], stages.toml declares \['split'\]"):
        check_contract(ps.definitions(other).get("delta"), contract_of(ps.make_numbers))
    # and a run of such a stage is refused before anything is written
    run_base(tmp_path)
    with pytest.raises(PipelineError, match="its inputs contract"):
        runner(tmp_path, extra).run("late")
    assert "late" not in json.loads((tmp_path / "wingopt.lock").read_text())["stages"]


def test_every_real_stage_matches_its_declaration():
    """Every stage function is annotated with its contract, and the contract's fields are
    the stage's declared inputs, parameter sections and outputs."""
    from wingopt.pipeline import load_definitions
    from wingopt.pipeline.contract import check_contract, contract_of

    for s in load_definitions().stages:
        check_contract(s, contract_of(s.load_function()))


# ----------------------------------------------------------------------------- status

def test_status_is_a_typed_report(tmp_path):
    from wingopt.pipeline.status import StatusReport

    verify = ps.stage("verify", "verify", inputs=["gamma.model"], reads_labels=["train"],
                      outputs=[{"name": "results", "kind": "table", "seal": "external-results"}])
    run_base(tmp_path)
    r = runner(tmp_path, verify)
    rep = r.status()
    assert isinstance(rep, StatusReport) and rep.preset == "smoke" and rep.overrides == ["study.seed=3"]
    assert [(s.stage, s.state) for s in rep.stages] == [("alpha", "done"), ("beta", "done"), ("gamma", "done"),
                                                        ("verify", "missing")]
    beta = {o.artifact: o.seal for o in rep.stages[1].outputs}
    assert beta["beta.secret"] == beta["beta.hidden_labels"] == "sealed-labels"
    assert rep.sealed_by == {"frozen": [], "external_results": []} and rep.metrics == {}
    r.run("verify")
    doc = r.status(metrics=True).as_json()
    assert doc["sealed_by"]["external_results"] == ["verify"]
    assert doc["metrics"]["beta"]["bins"] == 4 and doc["stages"][3]["outputs"][0]["seal"] == "external-results"
    assert json.loads(json.dumps(doc)) == doc  # plain JSON types


def test_a_stage_that_gains_an_optional_output_is_stale_and_a_schema_1_lock_is_migrated(tmp_path):
    """Lock schema 2 hashes a definition as it is: a stage that gains an optional output
    (and its reader the input) is stale. A schema-1 lock (definition hashes by schema 1's
    rule, ``optional`` left out where unset) is refused in the workspace, naming ``wingopt
    lock migrate``; migrated, the entries are those a schema-2 run writes, and current."""
    from wingopt.pipeline import lockfile as lf
    from wingopt.pipeline.migrate import migrate
    from wingopt.pipeline.schema1 import v1_definition_hashes

    r = run_base(tmp_path)
    v2 = json.loads((tmp_path / "wingopt.lock").read_text())
    grown = [dict(s) for s in ps.BASE]
    grown[2] = dict(grown[2], inputs=grown[2]["inputs"] + ["beta.extra"],
                    outputs=grown[2]["outputs"] + [{"name": "more", "kind": "json", "optional": True}])
    grown[1] = dict(grown[1], outputs=grown[1]["outputs"] + [{"name": "extra", "kind": "json", "labels": [],
                                                              "optional": True}])
    st = Runner(tmp_path, preset="smoke", overrides=["study.seed=3"],
                definitions=Definitions.model_validate({"stages": grown}), clock=lambda: T0).states()
    assert st["alpha"].state == "done" and st["beta"].state == st["gamma"].state == "stale"
    assert "its definition in stages.toml changed" in st["beta"].reason
    # the same study as schema 1 wrote it (these stages' params have no later settings, so
    # their params hashes, and the run digests the artifacts embed, are schema 1's too)
    v1 = json.loads(json.dumps(v2))
    v1["schema_version"] = 1
    for name, e in v1["stages"].items():
        (e["definition_hash"],) = v1_definition_hashes(r.definitions.get(name))
        assert e["definition_hash"] != v2["stages"][name]["definition_hash"]
    (tmp_path / "wingopt.lock").write_text(json.dumps(v1, sort_keys=True, indent=2) + "\n")
    with pytest.raises(LockfileError, match=r"is lock schema 1 .*run `wingopt lock migrate -w .*` once"):
        runner(tmp_path).states()
    assert lf.load_file(tmp_path / "wingopt.lock").schema_version == 1  # read to compare or report
    # a schema-1 study whose files do not match its lock is not migrated: nothing changes
    victim = tmp_path / v1["stages"]["gamma"]["outs"][0]["path"]
    good = victim.read_bytes()
    victim.write_bytes(good + b" ")
    before = (tmp_path / "wingopt.lock").read_text()
    with pytest.raises(LockfileError, match="was not migrated .left as it was.: the study does not match its lock"):
        migrate(tmp_path, r.definitions, r.params, r.check)
    assert (tmp_path / "wingopt.lock").read_text() == before and not (tmp_path / "wingopt.lock.v1").exists()
    victim.write_bytes(good)
    n, backup = migrate(tmp_path, r.definitions, r.params, r.check)
    assert n == 3 and json.loads(backup.read_text()) == v1
    got = json.loads((tmp_path / "wingopt.lock").read_text())
    for name, e in got["stages"].items():
        assert e.pop("migrated") == {"from_schema": 1, "params_hash": e["params_hash"], "added_sections": []}
    assert got == v2
    assert {s.state for s in runner(tmp_path).states().values()} == {"done"} and runner(tmp_path).check() == []
    assert migrate(tmp_path, r.definitions, r.params, r.check) == (0, None)  # already current: left alone


def test_first_of_several_problems_is_one_line():
    from wingopt.errors import first_of

    assert first_of(["a"]) == "a" and first_of(["a", "b", "c"]) == "a (and 2 more)"
