"""The real stages generate -> ingest -> split -> train on the smoke preset, through the CLI."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from wingopt.conventions import FEATURE_COLUMNS, ID_COLUMN, TARGET_COLUMNS
from wingopt.data.splitting import OOD_CATEGORIES
from wingopt.pipeline import Runner, load_definitions, partition_sizes
from wingopt.pipeline.contract import ChunkCache
from wingopt.pipeline.proclock import WorkspaceLock

from conftest import AFTER_TRAIN, drop_stages, invoke

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

SMALL = ["--set", "study.n_cases=600", "--set", "execution.chunk_size=100"]


def content_hashes(ws: Path) -> dict[str, str]:
    lock = json.loads((ws / "wingopt.lock").read_text())
    return {o["artifact"]: o["content_hash"] for e in lock["stages"].values() for o in e["outs"]}


def test_smoke_run_all_writes_every_artifact_and_then_does_nothing(smoke):
    lock = json.loads((smoke / "wingopt.lock").read_text())
    assert list(lock["stages"]) == sorted(s.name for s in load_definitions().stages)  # sorted
    assert len(lock["stages"]["split"]["outs"]) == 13
    for e in lock["stages"].values():
        for o in e["outs"]:
            assert (smoke / o["path"]).is_file()
    res = invoke("run", "all", "--workspace", smoke)
    assert res.exit_code == 0
    assert "everything is up to date" in res.output
    assert "generate: up to date" in res.output
    assert invoke("lock", "check", "--workspace", smoke).exit_code == 0


def test_status_json_reports_states_seals_and_metrics(smoke):
    res = invoke("status", "--workspace", smoke, "--json")
    assert res.exit_code == 0
    doc = json.loads(res.output)
    assert doc["preset"] == "smoke"
    assert [s["state"] for s in doc["stages"]] == ["done"] * len(load_definitions().stages) == ["done"] * 9
    seals = {o["artifact"]: o["seal"] for s in doc["stages"] for o in s["outputs"]}
    assert {a for a, v in seals.items() if v == "sealed-labels"} == \
        {"split.id_test_labels", "split.ood_labels", "split.hidden_labels"}
    assert doc["metrics"]["split"]["sizes"] == partition_sizes(2400)
    assert doc["metrics"]["generate"]["n_cases"] == 2400
    table = invoke("status", "--workspace", smoke)
    assert table.exit_code == 0 and "sealed-labels" in table.output


def test_partitions_are_disjoint_complete_and_stratified(smoke):
    db = pq.read_table(smoke / "artifacts/ingest/database.parquet")
    assert db.column_names == [ID_COLUMN, *FEATURE_COLUMNS, *TARGET_COLUMNS]
    sizes = partition_sizes(db.num_rows)
    seen = []
    for part, n in sizes.items():
        f = pq.read_table(smoke / f"artifacts/split/{part}_features.parquet")
        y = pq.read_table(smoke / f"artifacts/split/{part}_labels.parquet")
        assert f.num_rows == y.num_rows == n
        assert f.column(ID_COLUMN).to_pylist() == y.column(ID_COLUMN).to_pylist()
        assert not set(TARGET_COLUMNS) & set(f.column_names)
        seen += f.column(ID_COLUMN).to_pylist()
    assert sorted(seen) == db.column(ID_COLUMN).to_pylist()
    ood = pq.read_table(smoke / "artifacts/split/ood_features.parquet").column("ood_category").to_pylist()
    assert {c: ood.count(c) for c in OOD_CATEGORIES} == {c: sizes["ood"] // 6 for c in OOD_CATEGORIES}
    # stratification: every ID partition's mean AR, alpha, V within 0.2 robust sd of training's
    feats = {p: pq.read_table(smoke / f"artifacts/split/{p}_features.parquet")
             for p in ("train", "validation", "calibration", "id_test", "hidden")}
    for c in ("AR", "alpha", "V"):
        sd = np.std(feats["train"].column(c).to_numpy())
        for p, t in feats.items():
            assert abs(t.column(c).to_numpy().mean() - feats["train"].column(c).to_numpy().mean()) < 0.2 * sd, (p, c)
    # OOD rows really are extreme: the high-AR category's AR exceeds every training AR quantile 0.9
    f = pq.read_table(smoke / "artifacts/split/ood_features.parquet")
    ar = f.column("AR").to_numpy()[np.array(ood) == "high_aspect_ratio"]
    assert ar.min() > np.quantile(feats["train"].column("AR").to_numpy(), 0.9)


@pytest.mark.slow  # 27 s; `make test-slow` (the suite keeps to 10 minutes on 2 cores)
def test_same_seed_same_hashes_with_another_executor(smoke, tmp_path):
    ws = tmp_path / "dask"
    res = invoke("run", "all", "--workspace", ws, "--preset", "smoke", "--set", "execution.executor=dask",
                 "--set", "execution.workers=2", "--set", "execution.chunk_size=300")
    assert res.exit_code == 0, res.output
    assert content_hashes(ws) == content_hashes(smoke)
    res = invoke("lock", "check", "--workspace", ws, "--against", smoke / "wingopt.lock")
    assert res.exit_code == 0, res.output
    lock = json.loads((ws / "wingopt.lock").read_text())
    assert lock["stages"]["generate"]["resources"]["execution"]["executor"] == "dask"
    # generate and verify really ran on the cluster: two worker processes, neither the stage's own
    for stage, n_workers in (("generate", 2), ("verify", None)):  # verify's two chunks may share a worker
        timing = json.loads((ws / f"artifacts/{stage}/metrics.json").read_text())["timing"]
        assert timing["executor"] == "dask" and timing["stage_pid"] not in timing["solver_pids"], (stage, timing)
        assert n_workers is None or len(timing["solver_pids"]) == n_workers, (stage, timing)


def test_tampered_artifact_named_by_check_and_downstream_runs_refuse(trained):
    path = trained / "artifacts/generate/aero.parquet"
    data = bytearray(path.read_bytes())
    data[100] ^= 0xFF
    path.write_bytes(bytes(data))
    res = invoke("lock", "check", "--workspace", trained)
    assert res.exit_code == 1 and "artifacts/generate/aero.parquet" in res.output
    for stage in ("ingest", "split"):
        res = invoke("run", stage, "--workspace", trained, "--force")
        assert res.exit_code == 2 and ("tampered" in res.output or "modified" in res.output), res.output
    res = invoke("run", "all", "--workspace", trained)
    assert res.exit_code == 2 and "generate" in res.output


def test_changed_parameter_marks_stage_and_descendants_stale(trained):
    st = Runner(trained, preset="smoke", overrides=["ingest.rtol=1e-8"]).states()
    assert [st[n].state for n in ("generate", "ingest", "split")] == ["done", "stale", "stale"]
    assert "ingest.rtol" in st["ingest"].reason
    st = Runner(trained, preset="smoke", overrides=["solver.n_span=14"]).states()
    assert [st[n].state for n in ("generate", "ingest", "split")] == ["stale"] * 3
    res = invoke("run", "split", "--workspace", trained, "--set", "ingest.rtol=1e-8", "--no-deps")
    assert res.exit_code == 2 and "input ingest.database is stale" in res.output and "wingopt run ingest" in res.output
    before = content_hashes(trained)
    res = invoke("run", "split", "--workspace", trained, "--set", "ingest.rtol=1e-8")  # brings ingest up to date
    assert res.exit_code == 0, res.output
    ran = [ln.split(":")[0] for ln in res.output.splitlines() if ": " in ln]
    assert ran == ["generate", "ingest", "split"] and "generate: up to date" in res.output, res.output
    st = Runner(trained).states()
    assert [st[n].state for n in ("generate", "ingest", "split", "train")] == ["done", "done", "done", "done"]
    after = content_hashes(trained)  # rtol only loosens a check: the same database and partitions
    assert {a for a in before if after[a] != before[a]} == {"ingest.metrics"}  # which records rtol


def test_run_stage_on_an_empty_workspace_runs_its_upstream(tmp_path):
    ws = tmp_path / "ws"
    res = invoke("run", "split", "--workspace", ws, "--preset", "smoke", *SMALL, "--no-deps")
    assert res.exit_code == 2 and f"input ingest.database does not exist yet: run `wingopt run ingest -w {ws}` " \
        "first" in " ".join(res.output.split()), res.output
    assert not (ws / "wingopt.lock").exists() and not (ws / "study.json").exists()
    res = invoke("run", "split", "--workspace", ws, "--preset", "smoke", *SMALL)
    assert res.exit_code == 0, res.output
    done = [ln.split(":")[0] for ln in res.output.splitlines() if ": done in " in ln]
    assert done == ["generate", "ingest", "split"], res.output
    assert sorted(json.loads((ws / "wingopt.lock").read_text())["stages"]) == ["generate", "ingest", "split"]
    assert invoke("lock", "check", "--workspace", ws).exit_code == 0


def test_concurrent_run_is_refused(copy):
    with WorkspaceLock(copy):
        res = invoke("run", "all", "--workspace", copy)
    assert res.exit_code == 2 and "in use by another wingopt run" in res.output


def _ingest_dir(smoke, tmp_path, mutate=None, fmt="parquet"):
    src = tmp_path / "external"
    src.mkdir()
    for name in ("inputs", "aero", "dynamics"):
        t = pq.read_table(smoke / f"artifacts/generate/{name}.parquet").replace_schema_metadata(None)
        if mutate:
            t = mutate(name, t)
        if fmt == "csv":
            pacsv.write_csv(t, src / f"{name}.csv")
        else:
            pq.write_table(t, src / f"{name}.parquet")
    return src


def _set(t: pa.Table, col: str, row: int, value) -> pa.Table:
    v = t.column(col).to_numpy().copy()
    v[row] = value
    return t.set_column(t.column_names.index(col), col, pa.array(v))


def test_external_ingest_gives_the_generate_database(smoke, trained, tmp_path):
    src = _ingest_dir(smoke, tmp_path, fmt="csv")
    res = invoke("run", "ingest", "--workspace", trained, "--set", f"ingest.source={src}")
    assert res.exit_code == 0, res.output
    lock = json.loads((trained / "wingopt.lock").read_text())
    deps = lock["stages"]["ingest"]["deps"]
    assert [d["artifact"] for d in deps] == ["source:aero", "source:dynamics", "source:inputs"]
    assert content_hashes(trained)["ingest.database"] == content_hashes(smoke)["ingest.database"]
    # run all with an external source does not need generate
    runner = Runner(trained)
    assert [s.name for s in runner.needed()] == ["ingest", "split", "train", "calibrate", "evaluate", "search",
                                                 "freeze", "verify"]


def test_tornado_adapter_maps_axis_signs(smoke, trained, tmp_path):
    def to_tornado(name, t):
        if name != "dynamics":
            return t
        for c in ("F_ZW", "L_beta", "N_beta"):
            t = t.set_column(t.column_names.index(c), c, pa.array(-t.column(c).to_numpy()))
        return t

    src = _ingest_dir(smoke, tmp_path, to_tornado)
    res = invoke("run", "ingest", "--workspace", trained, "--set", f"ingest.source={src}")
    assert res.exit_code == 0, res.output
    assert content_hashes(trained)["ingest.database"] != content_hashes(smoke)["ingest.database"]
    res = invoke("run", "ingest", "--workspace", trained, "--set", f"ingest.source={src}", "--set", "ingest.format=tornado")
    assert res.exit_code == 0, res.output
    assert content_hashes(trained)["ingest.database"] == content_hashes(smoke)["ingest.database"]
    db = pq.read_table(trained / "artifacts/ingest/database.parquet")
    # body axes: heave damping Z_w < 0 for every wing; dihedral effect L_beta < 0 with dihedral
    assert (db.column("F_ZW").to_numpy() < 0).all()
    dihedral = db.column("dihedral").to_numpy()
    assert (db.column("L_beta").to_numpy()[dihedral > 3] < 0).mean() > 0.95


BAD_TABLES = {
    "nan": (lambda n, t: _set(t, "CD", 7, np.nan) if n == "aero" else t, ["id 7: CD is non-finite"]),
    "missing column": (lambda n, t: t.drop_columns(["N_r"]) if n == "dynamics" else t,
                       ["table 'dynamics': missing column(s) N_r"]),
    "duplicate id": (lambda n, t: _set(t, ID_COLUMN, 12, 11) if n == "inputs" else t,
                     ["id 11: duplicate id in table 'inputs'", "id 12: missing from table 'inputs'"]),
    "out of bounds": (lambda n, t: _set(t, "b", 3, 10.5) if n == "inputs" else t,
                      ["id 3: b = 10.5 outside the design box [5, 10]", "decoder mismatch: L ="]),
    "decoder mismatch": (lambda n, t: _set(t, "M_bend", 21, t.column("M_bend").to_numpy()[21] * (1 + 1e-6))
                         if n == "aero" else t, ["id 21: decoder mismatch: M_bend"]),
}


@pytest.mark.parametrize("case", sorted(BAD_TABLES))
def test_bad_external_tables_are_refused_with_ids_and_nothing_written(smoke, tmp_path, case):
    ws = tmp_path / "ws"
    shutil.copytree(smoke, ws)
    # ingest may run again only before test labels are read, and a source holding sealed
    # cases must be the whole database: this study is taken back to before its split
    drop_stages(ws, "split", *AFTER_TRAIN)
    before = {p: p.read_bytes() for p in ws.rglob("*") if p.is_file()}
    mutate, expected = BAD_TABLES[case]
    src = _ingest_dir(smoke, tmp_path, mutate)
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={src}")
    assert res.exit_code == 2, res.output
    flat = " ".join(res.output.split())
    for e in expected:
        assert e in flat, flat
    after = {p: p.read_bytes() for p in ws.rglob("*") if p.is_file()}
    assert after == before  # study.json included: a refused run records nothing


def test_sigkill_during_generate_leaves_nothing_and_rerun_resumes_to_same_hashes(tmp_path):
    ref = tmp_path / "ref"
    assert invoke("run", "generate", "--workspace", ref, "--preset", "smoke", *SMALL).exit_code == 0
    ws = tmp_path / "killed"
    cmd = [sys.executable, "-m", "wingopt", "run", "generate", "--workspace", str(ws), "--preset", "smoke", *SMALL,
           "--set", "execution.chunk_size=50"]  # default executor: two worker processes
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    cache = ws / "cache" / "generate"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(cache.rglob("chunk-*.parquet"))) < 3:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    # a chunk counts as finished once its record is written (the record goes last: a kill
    # between the two leaves a chunk without one, which the rerun discards and solves again)
    finished = sum(p.with_name(p.name.replace(".parquet", ChunkCache.RECORD)).is_file()
                   for p in cache.rglob("chunk-*.parquet"))
    assert 2 <= finished < 12, finished
    assert not (ws / "artifacts").exists()
    assert not (ws / "wingopt.lock").exists() or "generate" not in json.loads((ws / "wingopt.lock").read_text())["stages"]
    stray = ws / "cache" / "generate" / ".chunk-50-00099.parquet.abc.tmp"  # as a kill mid-write leaves
    stray.parent.mkdir(parents=True, exist_ok=True)
    stray.write_bytes(b"partial")
    res = invoke("run", "generate", "--workspace", ws, "--preset", "smoke", *SMALL,
                 "--set", "execution.executor=inline", "--set", "execution.chunk_size=50")
    assert not stray.exists()
    assert res.exit_code == 0, res.output
    assert f"resuming, {finished} of 12 chunks already solved" in res.output
    assert content_hashes(ws) == content_hashes(ref)
    assert not cache.exists() or not list(cache.rglob("*.parquet"))


def test_source_file_keeps_its_seal(smoke, trained, tmp_path):
    src = _ingest_dir(smoke, tmp_path)
    shutil.copy(smoke / "artifacts/split/hidden_labels.parquet", src / "aero.parquet")
    res = invoke("run", "ingest", "--workspace", trained, "--set", f"ingest.source={src}")
    assert res.exit_code == 2 and "hidden-labels-never-read" in res.output, res.output


def _csv_dir(smoke, tmp_path, edit):
    """Source CSVs as text, so a test can write what a CSV writer would."""
    src = tmp_path / "csv"
    src.mkdir()
    for name in ("inputs", "aero", "dynamics"):
        t = pq.read_table(smoke / f"artifacts/generate/{name}.parquet").slice(0, 40)
        buf = pa.BufferOutputStream()
        pacsv.write_csv(t, buf)
        lines = buf.getvalue().to_pybytes().decode().splitlines()
        (src / f"{name}.csv").write_text("\n".join(edit(name, lines)) + "\n")
    return src


def _pad(line: str) -> str:
    head, rest = line.split(",", 1)
    return f'"{int(head):03d}",{rest}'


CSV_CASES = {
    "empty field": (lambda n, ls: [ls[0]] + [ls[1].rsplit(",", 1)[0] + ","] + ls[2:] if n == "dynamics" else ls,
                    2, "id 0: N_r is missing"),
    "duplicate header": (lambda n, ls: [ls[0] + ',"CL"'] + [ln + ",1" for ln in ls[1:]] if n == "aero" else ls,
                         2, "table 'aero': duplicate column(s) CL"),
    "no rows": (lambda n, ls: ls[:1] if n == "inputs" else ls, 2, "table 'inputs' has no rows"),
    "zero-padded ids in one table": (lambda n, ls: [ls[0]] + [_pad(ln) if n == "inputs" else ln for ln in ls[1:]], 2,
                                     "column 'case_id' has different types across tables (int64, string)"),
    "zero-padded ids": (lambda n, ls: [ls[0]] + [_pad(ln) for ln in ls[1:]], 0, ""),
    "extra empty column": (lambda n, ls: [ls[0] + ',"note"'] + [ln + "," for ln in ls[1:]], 0, ""),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_external_csv_edge_cases(smoke, tmp_path, case):
    ws = tmp_path / "ws"
    shutil.copytree(smoke, ws)
    # ingest may run again only before test labels are read, and a source holding sealed
    # cases must be the whole database: this study is taken back to before its split
    drop_stages(ws, "split", *AFTER_TRAIN)
    edit, code, message = CSV_CASES[case]
    src = _csv_dir(smoke, tmp_path, edit)
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={src}")
    assert res.exit_code == code, res.output
    assert message in " ".join(res.output.split())
    if code == 0:
        db = pq.read_table(ws / "artifacts/ingest/database.parquet")
        assert db.num_rows == 40
        if case == "zero-padded ids":
            assert db.column(ID_COLUMN).to_pylist()[:2] == ["000", "001"]
            res = invoke("run", "split", "--workspace", ws)
            assert res.exit_code == 0, res.output
            train = pq.read_table(ws / "artifacts/split/train_features.parquet")
            assert pa.types.is_string(train.column(ID_COLUMN).type)


def test_near_copy_of_sealed_labels_as_a_source_is_refused(smoke, trained, tmp_path):
    """Reordered columns and rows, an added column, CSV: the column fingerprints still match."""
    src = _ingest_dir(smoke, tmp_path)
    labels = pq.read_table(smoke / "artifacts/split/id_test_labels.parquet")
    shuffled = labels.take(np.random.default_rng(0).permutation(labels.num_rows))
    shuffled = shuffled.select(shuffled.column_names[::-1]).append_column("note", pa.array([1.5] * labels.num_rows))
    (src / "dynamics.parquet").unlink()
    pacsv.write_csv(shuffled, src / "dynamics.csv")
    res = invoke("run", "ingest", "--workspace", trained, "--set", f"ingest.source={src}")
    assert res.exit_code == 2 and "sealed-input-undeclared" in res.output and "split.id_test_labels" in res.output, \
        res.output
