"""Issue 28: ``wingopt lock compare A B`` reports, artifact by artifact, equal content
hashes or the largest relative difference of the numeric values."""

import json
import shutil

import numpy as np
import pyarrow as pa
import pytest

from conftest import invoke
from wingopt.pipeline import store
from wingopt.pipeline.compare import compare, open_side
from wingopt.pipeline.hashing import sha256_file

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """One small generate + ingest workspace (tables with case ids, JSON metrics)."""
    ws = tmp_path_factory.mktemp("cmp") / "a"
    res = invoke("run", "ingest", "--workspace", ws, "--preset", "smoke", "--set", "study.n_cases=300",
                 "--set", "execution.executor=inline", "--set", "execution.chunk_size=300")
    assert res.exit_code == 0, res.output
    return ws


def _copy(small, tmp_path):
    ws = tmp_path / "b"
    shutil.copytree(small, ws)
    return ws


def _rewrite(ws, artifact, edit):
    """Replace an artifact by ``edit(content)`` with its seal and run, and record it in the lock."""
    lock = json.loads((ws / "wingopt.lock").read_text())
    out = next(o for e in lock["stages"].values() for o in e["outs"] if o["artifact"] == artifact)
    path = ws / out["path"]
    run = store.read_run(path, out["kind"])
    if out["kind"] == "table":
        table, seal, _ = store.read_table(path)
        out["content_hash"] = store.write_table(edit(table), path, seal, run, workspace=ws)
    else:
        doc, seal, _ = store.read_json(path)
        out["content_hash"] = store.write_json(edit(doc), path, seal, run, workspace=ws)
    out["sha256"], out["size"] = sha256_file(path), path.stat().st_size
    (ws / "wingopt.lock").write_text(json.dumps(lock, indent=2, sort_keys=True) + "\n")


def _scaled(column, factor):
    def edit(t):
        i = t.column_names.index(column)
        return t.set_column(i, column, pa.array(t.column(column).to_numpy() * factor))
    return edit


def test_identical_workspaces_compare_equal(small, tmp_path):
    b = _copy(small, tmp_path)
    res = invoke("lock", "compare", small, b)
    assert res.exit_code == 0, res.output
    assert "artifact(s) have equal content hashes" in res.output
    # a lock file works as a side too: its artifacts lie below its folder
    assert invoke("lock", "compare", small / "wingopt.lock", b).exit_code == 0


def test_a_perturbed_artifact_is_reported_with_its_relative_difference(small, tmp_path):
    b = _copy(small, tmp_path)
    _rewrite(b, "generate.aero", _scaled("F_root", 1 + 1e-12))
    rows = {r.artifact: r for r in compare(open_side(small, "A"), open_side(b, "B"))}
    aero = rows.pop("generate.aero")
    assert aero.status == "differs" and aero.where == "F_root"
    assert 0.9e-12 < aero.max_rel < 1.1e-12, aero
    assert all(r.equal for r in rows.values()), rows
    res = invoke("lock", "compare", small, b)
    assert res.exit_code == 1, res.output
    line = next(ln for ln in res.output.splitlines() if "generate.aero" in ln)
    assert "differs" in line and "1e-12" in line and "F_root" in line, res.output
    assert "1 of" in res.output


def test_rows_are_matched_by_case_id(small, tmp_path):
    b = _copy(small, tmp_path)
    _rewrite(b, "generate.dynamics", lambda t: t.take(pa.array(np.arange(t.num_rows)[::-1])))
    (row,) = [r for r in compare(open_side(small, "A"), open_side(b, "B")) if not r.equal]
    assert (row.artifact, row.status, row.max_rel) == ("generate.dynamics", "differs", 0.0)


def test_json_leaves_are_compared_and_missing_artifacts_listed(small, tmp_path):
    b = _copy(small, tmp_path)
    _rewrite(b, "generate.metrics", lambda d: {**d, "lattice": {**d["lattice"], "n_chord": 8}})
    lock = json.loads((b / "wingopt.lock").read_text())
    del lock["stages"]["ingest"]
    (b / "wingopt.lock").write_text(json.dumps(lock, indent=2, sort_keys=True) + "\n")
    rows = {r.artifact: r for r in compare(open_side(small, "A"), open_side(b, "B"))}
    assert rows["generate.metrics"].where == "lattice.n_chord"
    assert rows["generate.metrics"].max_rel == pytest.approx(2 / 8)
    assert rows["ingest.database"].status == "missing in B"
    res = invoke("lock", "compare", small, b)
    assert res.exit_code == 1 and "missing in B" in res.output, res.output


def test_a_lock_without_its_files_says_the_hashes_differ(small, tmp_path):
    b = _copy(small, tmp_path)
    _rewrite(b, "generate.aero", _scaled("CL", 1 + 1e-9))
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(b / "wingopt.lock", lone / "ref.lock")
    (row,) = [r for r in compare(open_side(small, "A"), open_side(lone / "ref.lock", "B")) if not r.equal]
    assert row.artifact == "generate.aero" and row.max_rel is None and "no file in B" in row.where


@pytest.mark.parametrize("bad", ["nothing-here", "empty-folder", "bad.lock"])
def test_bad_input_is_one_line_exit_2(small, tmp_path, bad):
    (tmp_path / "empty-folder").mkdir()
    (tmp_path / "bad.lock").write_text("{not json")
    res = invoke("lock", "compare", small, tmp_path / bad)
    assert res.exit_code == 2, res.output
    assert res.output.strip().startswith("error:") and len(res.output.strip().splitlines()) == 1, res.output


def test_a_case_id_in_several_rows_is_matched_row_for_row(tmp_path):
    """A long table (one row per member, method or speed) holds each case id several
    times: the k-th row of an id is compared with the k-th row of that id on the other
    side, so a difference in any of them is seen (review: only the last was compared)."""
    import pyarrow.parquet as pq

    from wingopt.conventions import ID_COLUMN
    from wingopt.pipeline.compare import _table_difference

    ids = [1, 1, 2, 2]
    a = pa.table({ID_COLUMN: ids, "y": [1.0, 2.0, 3.0, 4.0]})
    b = pa.table({ID_COLUMN: ids, "y": [1.5, 2.0, 3.0, 4.0]})  # the first row of id 1 differs
    pq.write_table(a, tmp_path / "a.parquet")
    pq.write_table(b, tmp_path / "b.parquet")
    worst, where = _table_difference(tmp_path / "a.parquet", tmp_path / "b.parquet")
    assert where == "y" and worst == pytest.approx(0.5 / 4.0)
    shuffled = b.take(pa.array([2, 0, 3, 1]))  # rows in another order, ids kept in order per id
    pq.write_table(shuffled, tmp_path / "c.parquet")
    assert _table_difference(tmp_path / "b.parquet", tmp_path / "c.parquet")[0] == 0.0
