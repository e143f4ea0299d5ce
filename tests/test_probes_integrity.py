"""Issue 23, the integrity probes: a forged lockfile, sealed and verified cases entering a
study through ``ingest``, test labels read twice. Each test reproduces a probe first."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from wingopt.conventions import ID_COLUMN
from wingopt.pipeline import policy
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.runner import UNSEAL_LEDGER

from conftest import drop_lock_entries, drop_stages, invoke, write_source

sys.path.insert(0, str(Path(__file__).parent))
from test_pipeline_core import run_base, runner

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

TABLES = ("inputs", "aero", "dynamics")


# ------------------------------------------------------------ a forged lockfile

def _forge(ws: Path, other: Path, fields=("content_hash",), deps=True) -> None:
    """Copy ``fields`` of every output (and dep) record of ``other``'s lock into ``ws``'s."""
    mine, theirs = json.loads((ws / "wingopt.lock").read_text()), json.loads((other / "wingopt.lock").read_text())
    ref = {o["artifact"]: o for e in theirs["stages"].values() for o in e["outs"]}
    for e in mine["stages"].values():
        for o in e["outs"] + (e["deps"] if deps else []):
            o.update({f: ref[o["artifact"]][f] for f in fields if o["artifact"] in ref})
    (ws / "wingopt.lock").write_text(json.dumps(mine, sort_keys=True, indent=2) + "\n")


def test_copied_content_hashes_fail_lock_check_against_the_other_lock(tmp_path):
    ref, ws = tmp_path / "ref", tmp_path / "ws"
    run_base(ref)
    run_base(ws, overrides=("study.seed=4",))  # other numbers: other content
    assert invoke("lock", "check", "--workspace", ws, "--against", ref / "wingopt.lock").exit_code == 1
    _forge(ws, ref)  # outs and deps: every dep still names its upstream's recorded content
    res = invoke("lock", "check", "--workspace", ws, "--against", ref / "wingopt.lock")
    assert res.exit_code == 1 and "content hash recorded in the lock differs from the file's" in res.output
    assert "recomputed from artifacts/alpha/numbers.parquet" in " ".join(res.output.split())
    assert invoke("lock", "check", "--workspace", ws).exit_code == 1
    states = runner(ws, overrides=("study.seed=4",)).states()
    assert states["alpha"].state == "tampered" and "content hash" in states["alpha"].reason
    assert all(st.state != "done" for st in states.values())


def test_edited_deps_of_a_stale_stage_do_not_make_it_done(tmp_path):
    """beta ran on alpha with seed 3; alpha re-run with seed 4; copying alpha's new records
    into beta's deps is caught by the run digest embedded in beta's outputs."""
    run_base(tmp_path)
    r = runner(tmp_path, overrides=("study.seed=4",))
    assert r.run("alpha").ran and r.states()["beta"].state == "stale"
    lock = json.loads((tmp_path / "wingopt.lock").read_text())
    new = {o["artifact"]: o for o in lock["stages"]["alpha"]["outs"]}
    for d in lock["stages"]["beta"]["deps"]:
        d.update({k: new[d["artifact"]][k] for k in ("sha256", "size", "content_hash")})
    (tmp_path / "wingopt.lock").write_text(json.dumps(lock, sort_keys=True, indent=2) + "\n")
    st = r.states()["beta"]
    assert st.state == "tampered" and "parameters or inputs" in st.reason, st
    assert any("made from other parameters or inputs" in p for p in r.check())


def test_a_dep_with_the_bytes_but_not_the_content_of_its_upstream_is_caught(tmp_path):
    r = run_base(tmp_path)
    lock = json.loads((tmp_path / "wingopt.lock").read_text())
    lock["stages"]["gamma"]["deps"][0]["content_hash"] = "0" * 64
    (tmp_path / "wingopt.lock").write_text(json.dumps(lock, sort_keys=True, indent=2) + "\n")
    assert r.states()["gamma"].state == "tampered"
    assert any("records the bytes of artifacts/beta/train_labels.parquet" in p for p in r.check())


def test_digest_and_content_hash_leave_the_content_hashes_alone(tmp_path):
    """The run digest is metadata, outside the content hash (artifacts of earlier wingopt
    versions, without one, are still judged by their bytes, content and seal)."""
    from wingopt.pipeline import store

    r = run_base(tmp_path)
    lock = lf.load(tmp_path)
    for name, e in lock.stages.items():
        for o in e.outs:
            p = tmp_path / o.path
            assert store.read_run(p, o.kind) == lf.entry_digest(e)
            assert store.read_artifact(p, o.kind)[2] == o.content_hash
    assert r.check() == [] and all(st.state == "done" for st in r.states().values())


# --------------------------------------------- sealed and verified cases as a source

def _source(tmp_path: Path, name: str, tables: dict[str, pa.Table], fmt: str = "parquet") -> Path:
    return write_source(tmp_path / name, tables, fmt)


def _generated(ws: Path) -> dict[str, pa.Table]:
    return {n: pq.read_table(ws / f"artifacts/generate/{n}.parquet") for n in TABLES}


def _rows(tables: dict[str, pa.Table], ids) -> dict[str, pa.Table]:
    import pyarrow.compute as pc

    keep = pa.array(sorted(ids))
    return {n: t.filter(pc.is_in(t.column(ID_COLUMN), value_set=keep)) for n, t in tables.items()}


def _ids(ws: Path, partition: str) -> list:
    return pq.read_table(ws / f"artifacts/split/{partition}_features.parquet").column(ID_COLUMN).to_pylist()


@pytest.mark.parametrize("probe", ["hidden", "hidden+1", "hidden-1", "hidden+train", "test+train csv",
                                   "hidden+train tornado"])
def test_sealed_cases_in_a_source_are_refused_in_one_line(smoke, trained, tmp_path, probe):
    hidden, train = _ids(smoke, "hidden"), _ids(smoke, "train")
    ids = {"hidden": hidden, "hidden+1": hidden + train[:1], "hidden-1": hidden[1:],
           "hidden+train": hidden + train[:200], "test+train csv": _ids(smoke, "id_test") + train,
           "hidden+train tornado": hidden + train}[probe]
    src = _source(tmp_path, "src", _rows(_generated(smoke), ids), "csv" if "csv" in probe else "parquet")
    before = (trained / "wingopt.lock").read_bytes()
    fmt = ["--set", "ingest.format=tornado"] if "tornado" in probe else []
    res = invoke("run", "ingest", "--workspace", trained, "--set", f"ingest.source={src}", *fmt)
    assert res.exit_code == 2 and f"[{policy.RULE_SEALED_CASES}]" in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1
    assert ("hidden" if "hidden" in probe else "id_test") in res.output
    assert (trained / "wingopt.lock").read_bytes() == before


def test_the_whole_database_with_the_same_split_keeps_every_role(smoke, trained, tmp_path):
    src = _source(tmp_path, "src", _generated(smoke), "csv")
    res = invoke("run", "all", "--until", "split", "--workspace", trained, "--set", f"ingest.source={src}")
    assert res.exit_code == 0, res.output
    # other split settings do not reproduce the sealed roles: refused at the split
    res = invoke("run", "split", "--workspace", trained, "--set", "split.strata_bins=3")
    assert res.exit_code == 2 and f"[{policy.RULE_SEALED_CASES}]" in res.output, res.output
    assert "does not reproduce the sealed roles" in " ".join(res.output.split())


@pytest.fixture
def child(smoke, tmp_path) -> tuple[Path, Path]:
    """A parent study (a copy of the smoke study) and a new study started from it."""
    parent, ws = tmp_path / "parent", tmp_path / "child"
    shutil.copytree(smoke, parent)
    res = invoke("study", "new", ws, "--from", parent, "--set", "study.seed=11")
    assert res.exit_code == 0, res.output
    return parent, ws


def test_a_child_study_cannot_reshuffle_its_parents_sealed_cases(child, tmp_path):
    parent, ws = child
    src = _source(tmp_path, "src", _generated(parent), "csv")  # the whole database, another seed
    assert invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={src}").exit_code == 0
    res = invoke("run", "split", "--workspace", ws)
    assert res.exit_code == 2 and f"[{policy.RULE_SEALED_CASES}]" in res.output, res.output
    assert str(parent.resolve()) in " ".join(res.output.split())
    part = _rows(_generated(parent), _ids(parent, "hidden") + _ids(parent, "train")[:100])
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={_source(tmp_path, 'p', part)}")
    assert res.exit_code == 2 and f"[{policy.RULE_SEALED_CASES}]" in res.output, res.output


def _truth_tables(ws: Path) -> dict[str, pa.Table]:
    truth = pq.read_table(ws / "artifacts/verify/truth.parquet").replace_schema_metadata(None)
    truth = truth.append_column(ID_COLUMN, pa.array(range(truth.num_rows), pa.int64()))
    gen = _generated(ws)
    return {n: truth.select([ID_COLUMN] + [c for c in gen[n].column_names if c != ID_COLUMN]) for n in TABLES}


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_verification_results_of_the_lineage_never_become_training_data(child, tmp_path, fmt):
    parent, ws = child
    src = _source(tmp_path, "truth", _truth_tables(parent), fmt)  # no metadata: nothing but the cases
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={src}")
    assert res.exit_code == 2 and f"[{policy.RULE_EXTERNAL}]" in res.output, res.output
    assert "verification results" in res.output and len(res.output.strip().splitlines()) == 1
    assert not (ws / "wingopt.lock").exists()
    # the grandchild as well: the lineage is walked to its root
    grand = tmp_path / "grandchild"
    assert invoke("run", "generate", "--workspace", ws, "--set", "study.n_cases=300").exit_code == 0
    assert invoke("study", "new", grand, "--from", ws).exit_code == 0
    res = invoke("run", "ingest", "--workspace", grand, "--set", f"ingest.source={src}")
    assert res.exit_code == 2 and f"[{policy.RULE_EXTERNAL}]" in res.output, res.output


# ---------------------------------------------------------- test labels read once

def test_test_labels_are_handed_over_once(smoke, tmp_path):
    ws = tmp_path / "ws"
    shutil.copytree(smoke, ws)  # verified
    before = {p: p.read_bytes() for p in (ws / "wingopt.lock", ws / UNSEAL_LEDGER)}
    res = invoke("run", "evaluate", "--force", "--workspace", ws)
    assert res.exit_code == 2 and f"[{policy.RULE_READ_ONCE}]" in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1
    assert {p: p.read_bytes() for p in before} == before
    assert len(json.loads((ws / UNSEAL_LEDGER).read_text())["unsealed"]) == 1


def test_an_interrupted_evaluation_may_finish_with_the_same_inputs(smoke, tmp_path):
    """An evaluate that read the labels and never recorded its outputs may finish: its
    inputs are frozen, so it can only write what the first run would have."""
    ws = tmp_path / "ws"
    shutil.copytree(smoke, ws)
    drop_stages(ws, "search", "freeze", "verify")
    drop_lock_entries(ws, "evaluate")
    res = invoke("run", "evaluate", "--workspace", ws)
    assert res.exit_code == 0, res.output
    ledger = json.loads((ws / UNSEAL_LEDGER).read_text())["unsealed"]
    assert [e["stage"] for e in ledger] == ["evaluate", "evaluate"] and ledger[0]["inputs"] == ledger[1]["inputs"]
    # a ledger entry with other inputs: refused
    ledger[0]["inputs"]["calibrate.intervals"] = "0" * 64
    (ws / UNSEAL_LEDGER).write_text(json.dumps({"unsealed": ledger}))
    drop_lock_entries(ws, "evaluate")
    res = invoke("run", "evaluate", "--workspace", ws)
    assert res.exit_code == 2 and f"[{policy.RULE_READ_ONCE}]" in res.output, res.output



def test_a_new_study_refuses_a_parent_whose_lock_was_edited(smoke, tmp_path):
    parent = tmp_path / "parent"
    shutil.copytree(smoke, parent)
    lock = json.loads((parent / "wingopt.lock").read_text())
    lock["stages"]["split"]["outs"][0]["content_hash"] = "0" * 64
    (parent / "wingopt.lock").write_text(json.dumps(lock, sort_keys=True, indent=2) + "\n")
    res = invoke("study", "new", tmp_path / "child", "--from", parent, "--set", "study.seed=11")
    assert res.exit_code == 2 and "does not match its artifacts" in res.output, res.output
    assert not (tmp_path / "child").exists()
    assert invoke("status", "--workspace", parent).exit_code == 0
    assert "tampered" in invoke("status", "--workspace", parent).output
