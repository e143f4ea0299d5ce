"""Issue 28, "the lock is the authority": the probes that found holes where an editable
file (``study.json``, the unseal ledger) or a reference lock that records little spoke
instead of the workspace's lock. Each test reproduces its probe first."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from wingopt.pipeline import policy
from wingopt.pipeline.runner import UNSEAL_LEDGER
from wingopt.pipeline.store import META_KEY, PARQUET_OPTIONS

from conftest import drop_lock_entries, invoke

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

LABELS = "artifacts/split/id_test_labels.parquet"


def _lock(ws: Path) -> dict:
    return json.loads((ws / "wingopt.lock").read_text())


def _lock_seed(ws: Path) -> int:
    return _lock(ws)["stages"]["split"]["params"]["study"]["seed"]


def _one_line(output: str) -> bool:
    return len(output.strip().splitlines()) == 1


# ------------------------------------------------ study new --from reads the lock

def test_study_new_from_takes_the_parents_settings_from_its_lock(copy, tmp_path):
    """Probe: the parent's study.json edited to another seed let a child take the
    parent's real seed (the one whose test labels were read)."""
    real = _lock_seed(copy)
    record = json.loads((copy / "study.json").read_text())
    edited = {**record, "overrides": [*record["overrides"], f"study.seed={real + 1}"]}
    (copy / "study.json").write_text(json.dumps(edited))
    for extra in (("--set", f"study.seed={real}"), ()):
        res = invoke("study", "new", tmp_path / "child", "--from", copy, *extra)
        assert res.exit_code == 2 and "disagrees with its lock" in res.output, (extra, res.output)
        assert f"study.seed is {real + 1} in study.json but {real} in wingopt.lock" in " ".join(res.output.split())
        assert _one_line(res.output) and not (tmp_path / "child").exists()
    # study.json restored: the real seed is refused, another one records the lock's seed
    (copy / "study.json").write_text(json.dumps(record))
    res = invoke("study", "new", tmp_path / "child", "--from", copy, "--set", f"study.seed={real}")
    assert res.exit_code == 2 and f"[{policy.RULE_NEW_SEED}]" in res.output, res.output
    res = invoke("study", "new", tmp_path / "child", "--from", copy, "--set", f"study.seed={real + 7}")
    assert res.exit_code == 0, res.output
    parent = json.loads((tmp_path / "child" / "study.json").read_text())["lineage"]["parent"]
    assert parent["seed"] == real and "evaluate" in parent["spent_by"]


# ------------------------------------------ lock check --against compares seals too

def _rewrite_seal(ws: Path, path: str, **changes) -> None:
    """Rewrite only the seal embedded in a Parquet artifact's schema metadata, and fix its
    bytes and its seal in the lock's out record (the deps keep their records)."""
    p = ws / path
    table = pq.read_table(p)
    meta = dict(table.schema.metadata)
    record = {**json.loads(meta[META_KEY]), **changes}
    meta[META_KEY] = json.dumps(record, sort_keys=True).encode()
    pq.write_table(table.replace_schema_metadata(meta), p, **PARQUET_OPTIONS)
    lock = _lock(ws)
    for e in lock["stages"].values():
        for o in e["outs"]:
            if o["path"] == path:
                o.update(sha256=hashlib.sha256(p.read_bytes()).hexdigest(), size=p.stat().st_size,
                         **{k: v for k, v in changes.items() if k in ("seal", "labels", "unseal", "ancestry")})
    (ws / "wingopt.lock").write_text(json.dumps(lock, sort_keys=True, indent=2) + "\n")


def test_lock_check_against_compares_seals_not_only_content(copy, smoke):
    """Probe: test labels rewritten as open (the file's embedded seal and the lock's
    record; the content hash is unchanged) passed `lock check --against` the original."""
    _rewrite_seal(copy, LABELS, seal="open", unseal=None)
    res = invoke("lock", "check", "--workspace", copy, "--against", smoke / "wingopt.lock")
    assert res.exit_code == 1, res.output
    text = " ".join(res.output.split())
    assert "split.id_test_labels: its lock record's seal, unseal differ(s)" in text
    assert "split.id_test_labels: the seal embedded in artifacts/split/id_test_labels.parquet (open" in text


def test_lock_check_against_compares_label_tags_and_ancestry(copy, smoke):
    _rewrite_seal(copy, LABELS, labels=[], ancestry=[])
    res = invoke("lock", "check", "--workspace", copy, "--against", smoke / "wingopt.lock")
    assert res.exit_code == 1 and "labels, ancestry differ(s)" in " ".join(res.output.split()), res.output


# ---------------------------------- lock check --against a reference that records less

def test_lock_check_against_refuses_a_reference_that_records_less(smoke, tmp_path):
    """Probe: a reference recording none or only some of the artifacts passed ("all N
    recorded artifacts match"), having compared nothing."""
    empty = tmp_path / "empty.lock"
    empty.write_text(json.dumps({"schema_version": 1, "stages": {}}))
    res = invoke("lock", "check", "--workspace", smoke, "--against", empty)
    assert res.exit_code == 1 and "records no artifact" in res.output, res.output
    lock = _lock(smoke)
    lock["stages"] = {k: v for k, v in lock["stages"].items() if k in ("generate", "ingest")}
    some = tmp_path / "some.lock"
    some.write_text(json.dumps(lock))
    res = invoke("lock", "check", "--workspace", smoke, "--against", some)
    text = " ".join(res.output.split())
    assert res.exit_code == 1 and "split.id_test_labels: recorded in this workspace but not in" in text, res.output
    assert "generate.aero: recorded" not in text
    # --partial compares the artifacts both record, and says exactly which
    res = invoke("lock", "check", "--workspace", smoke, "--against", some, "--partial")
    text = " ".join(res.output.split())
    assert res.exit_code == 0, res.output
    assert "compared 6 of them" in text and "generate.aero, generate.dynamics, generate.inputs" in text
    assert "not compared (not recorded there): calibrate.intervals" in text
    res = invoke("lock", "check", "--workspace", smoke, "--against", empty, "--partial")
    assert res.exit_code == 1 and "records no artifact" in res.output
    # the whole reference passes
    res = invoke("lock", "check", "--workspace", smoke, "--against", smoke / "wingopt.lock")
    assert res.exit_code == 0 and "content hashes and seals" in res.output, res.output


def test_lock_check_against_an_unreadable_reference_is_a_one_line_error(smoke, tmp_path):
    for text in ("not a lock", '{"stages": 5}', "[1]"):
        ref = tmp_path / "ref.lock"
        ref.write_text(text)
        res = invoke("lock", "check", "--workspace", smoke, "--against", ref)
        assert res.exit_code == 2 and _one_line(res.output) and "error:" in res.output, (text, res.output)
    res = invoke("lock", "check", "--workspace", smoke, "--against", tmp_path / "absent.lock")
    assert res.exit_code == 2 and _one_line(res.output) and "not found" in res.output


# ------------------------------------------- the unseal ledger is not resettable

def test_deleting_the_unseal_ledger_does_not_let_evaluate_read_again(copy):
    """Probe: with unsealed.json removed, `run evaluate --force` read the sealed test
    labels a second time. The lock's evaluate entry records the read."""
    (copy / UNSEAL_LEDGER).unlink()
    before = {p: p.read_bytes() for p in [copy / "wingopt.lock", *sorted((copy / "artifacts/evaluate").iterdir())]}
    res = invoke("run", "evaluate", "--force", "--workspace", copy)
    assert res.exit_code == 2 and f"[{policy.RULE_READ_ONCE}]" in res.output, res.output
    assert _one_line(res.output) and "unsealed.json has no record of it" in " ".join(res.output.split())
    assert {p: p.read_bytes() for p in before} == before and not (copy / UNSEAL_LEDGER).exists()
    # an emptied ledger is no better than a deleted one
    (copy / UNSEAL_LEDGER).write_text(json.dumps({"unsealed": []}))
    res = invoke("run", "evaluate", "--force", "--workspace", copy)
    assert res.exit_code == 2 and f"[{policy.RULE_READ_ONCE}]" in res.output, res.output


def test_deleting_the_ledger_and_the_lock_entry_leaves_the_files_as_the_record(evaluated):
    """An evaluate whose lock entry and ledger entry are both gone, its files kept, may
    not be handed the labels again: nothing says with which inputs it ran."""
    (evaluated / UNSEAL_LEDGER).unlink()
    drop_lock_entries(evaluated, "evaluate")
    res = invoke("run", "evaluate", "--workspace", evaluated)
    assert res.exit_code == 2 and f"[{policy.RULE_READ_ONCE}]" in res.output, res.output
    assert _one_line(res.output) and "artifacts/evaluate/" in res.output
    assert not (evaluated / UNSEAL_LEDGER).exists()


# ------------------------------------------------- lock schema 1 -> 2 (lock migrate)

def _as_schema_1(ws: Path, dropped_sections: dict) -> dict:
    """Rewrite a schema-2 study as schema-1 code wrote it: params without the later settings
    at their defaults (and without ``dropped_sections``, sections added to a stage later),
    schema 1's definition hashes, and every artifact embedding the run digest made with
    those params (so each downstream entry's deps follow the rewritten files)."""
    from wingopt.pipeline import lockfile as lf
    from wingopt.pipeline.definitions import load_definitions
    from wingopt.pipeline.hashing import params_hash
    from wingopt.pipeline.schema1 import v1_definition_hash, v1_params
    from wingopt.pipeline.store import JSON_META_KEY

    lock = _lock(ws)
    lock["schema_version"] = 1
    files = {}
    for s in load_definitions().stages:
        e = lock["stages"][s.name]
        e["params"] = v1_params(e["params"], dropped_sections.get(s.name, ()))
        e["params_hash"] = params_hash(e["params"])
        e["definition_hash"] = v1_definition_hash(s)
        for d in e["deps"]:
            d.update(files.get(d["path"], {}))
        run = lf.run_digest(s.name, e["params_hash"], [lf.Dep(**d) for d in e["deps"]])
        for o in e["outs"]:
            p = ws / o["path"]
            if o["kind"] == "table":
                table = pq.read_table(p)
                meta = dict(table.schema.metadata)
                meta[META_KEY] = json.dumps({**json.loads(meta[META_KEY]), "run": run}, sort_keys=True).encode()
                pq.write_table(table.replace_schema_metadata(meta), p, **PARQUET_OPTIONS)
            else:
                doc = json.loads(p.read_text())
                doc[JSON_META_KEY]["run"] = run
                p.write_text(json.dumps(doc, sort_keys=True, indent=2) + "\n")
            files[o["path"]] = {"sha256": hashlib.sha256(p.read_bytes()).hexdigest(), "size": p.stat().st_size}
            o.update(files[o["path"]])
    (ws / "wingopt.lock").write_text(json.dumps(lock, sort_keys=True, indent=2) + "\n")
    return lock


def test_lock_migrate_carries_a_schema_1_study_over_unchanged(copy):
    """A smoke study as schema 1 wrote it (later settings left out at their defaults, the
    search locked before its ``solver`` and ``train`` sections): ``status`` refuses it in
    one line naming ``wingopt lock migrate``; migrated, every stage is done, lock check
    passes, and each entry records the params, params hash and definition hash of the
    schema-2 run it came from; the schema-1 lock is kept beside it."""
    from wingopt.pipeline.rows import study_rows

    v2 = _lock(copy)
    rows = study_rows(copy, "split")
    v1 = _as_schema_1(copy, {"search": ("solver", "train")})
    assert "solver" not in v1["stages"]["search"]["params"] and "drag" not in v1["stages"]["generate"]["params"]["solver"]
    # read as it is where it is only read: lock check, and a child's view of its sealed and verified cases
    res = invoke("lock", "check", "--workspace", copy)
    assert res.exit_code == 0 and "lock check passed" in res.output, res.output
    old = study_rows(copy, "split")
    assert old.roles == rows.roles and old.external == rows.external and len(old.roles) > 0 and len(old.external) > 0
    res = invoke("status", "--workspace", copy)
    assert res.exit_code == 2 and "is lock schema 1" in res.output and "wingopt lock migrate" in res.output
    assert len(res.output.strip().splitlines()) == 1, res.output
    res = invoke("lock", "migrate", "--workspace", copy)
    assert res.exit_code == 0 and "lock check passed" in res.output, res.output
    assert json.loads((copy / "wingopt.lock.v1").read_text()) == v1
    got = _lock(copy)
    assert got["schema_version"] == 2
    for name, e in got["stages"].items():
        for key in ("params", "params_hash", "definition_hash"):
            assert e[key] == v2["stages"][name][key], (name, key)
        assert e["migrated"]["params_hash"] == v1["stages"][name]["params_hash"]
    assert got["stages"]["search"]["migrated"]["added_sections"] == ["solver", "train"]
    res = invoke("status", "--workspace", copy, "--json")
    assert res.exit_code == 0 and {s["state"] for s in json.loads(res.output)["stages"]} == {"done"}, res.output
    res = invoke("lock", "migrate", "--workspace", copy)
    assert res.exit_code == 0 and "nothing to do" in res.output
