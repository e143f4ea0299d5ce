"""Issue 28: generate's results do not depend on resource settings, cached chunks are
validated before reuse, and wingopt removes only the cache folders it made."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from conftest import invoke
from wingopt.pipeline.contract import ChunkCache
from wingopt.errors import PipelineError
from wingopt.pipeline.hashing import canonical_json, sha256_file, table_content_hash

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

TINY = ["--preset", "smoke", "--set", "study.n_cases=300", "--set", "execution.executor=inline"]


def _aero_hashes(ws):
    lock = json.loads((ws / "wingopt.lock").read_text())
    return {o["artifact"]: o["content_hash"] for o in lock["stages"]["generate"]["outs"]
            if o["artifact"] != "generate.metrics"}


def test_generate_hashes_do_not_depend_on_batch_size(tmp_path):
    hashes = {}
    for bs in (None, 1, 3):
        ws = tmp_path / f"bs{bs}"
        extra = [] if bs is None else ["--set", f"execution.batch_size={bs}"]
        res = invoke("run", "generate", "--workspace", ws, *TINY, *extra)
        assert res.exit_code == 0, res.output
        hashes[bs] = _aero_hashes(ws)
    assert hashes[1] == hashes[None]
    assert hashes[3] == hashes[None]


def test_solver_outputs_do_not_depend_on_numba_threads_or_batch_companions():
    import numba

    from wingopt.solver.batch import solve_inputs
    from wingopt.stages.generate import sample_box

    x = sample_box(5, 7)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = solve_inputs(x, 4, 6, 5)
        numba.set_num_threads(old)
        many = solve_inputs(x, 4, 6, 5)
    finally:
        numba.set_num_threads(old)
    alone = [solve_inputs(x[i:i + 1], 4, 6, 1) for i in range(len(x))]
    for k in one:
        assert np.array_equal(one[k], many[k]), k
        assert np.array_equal(np.concatenate([a[k] for a in alone]), many[k]), k


# ------------------------------------------------------------------ cached chunks

def _interrupted(ws, monkeypatch, after=2):
    """A generate run stopped after ``after`` chunks were cached; returns the chunk files."""
    real_put = ChunkCache.put
    calls = []

    def put(self, key, table):
        real_put(self, key, table)
        calls.append(key)
        if len(calls) >= after:
            raise KeyboardInterrupt

    monkeypatch.setattr(ChunkCache, "put", put)
    try:  # the CLI turns the interrupt into an exit status
        res = invoke("run", "generate", "--workspace", ws, *TINY, "--set", "execution.chunk_size=75")
        assert res.exit_code != 0, res.output
    except KeyboardInterrupt:
        pass
    monkeypatch.setattr(ChunkCache, "put", real_put)
    chunks = sorted((ws / "cache" / "generate").rglob("chunk-*.parquet"))
    assert len(chunks) == after
    return chunks


def _resume(ws):
    return invoke("run", "generate", "--workspace", ws, *TINY, "--set", "execution.chunk_size=75")


def _with_nan(path):
    t = pq.read_table(path)
    col = t.column("F_root").to_numpy().copy()
    col[3] = np.nan
    return t.set_column(t.column_names.index("F_root"), "F_root", pa.array(col))


def test_a_nan_written_into_a_cached_chunk_is_discarded_and_solved_again(tmp_path, monkeypatch):
    ref = tmp_path / "ref"
    assert invoke("run", "generate", "--workspace", ref, *TINY, "--set", "execution.chunk_size=75").exit_code == 0
    ws = tmp_path / "ws"
    chunks = _interrupted(ws, monkeypatch)
    pq.write_table(_with_nan(chunks[0]), chunks[0])  # as a bit flip or a careless hand would
    res = _resume(ws)
    assert res.exit_code == 0, res.output
    aero = pq.read_table(ws / "artifacts/generate/aero.parquet")
    assert np.all(np.isfinite(aero.column("F_root").to_numpy()))
    assert f"discarded cached chunk {chunks[0].stem}" in res.output, res.output
    assert "resuming, 1 of 4 chunks already solved" in res.output, res.output
    assert _aero_hashes(ws) == _aero_hashes(ref)


@pytest.mark.parametrize("damage", ["nan with a matching record", "a column dropped", "no record"])
def test_a_cached_chunk_that_matches_its_record_but_is_unfit_is_discarded(tmp_path, monkeypatch, damage):
    ws = tmp_path / "ws"
    chunks = _interrupted(ws, monkeypatch)
    record = chunks[0].with_name(chunks[0].stem + ChunkCache.RECORD)
    if damage == "no record":
        record.unlink()
    else:
        t = _with_nan(chunks[0]) if damage.startswith("nan") else pq.read_table(chunks[0]).drop_columns(["F_root"])
        pq.write_table(t, chunks[0])
        record.write_text(canonical_json({"sha256": sha256_file(chunks[0]), "content_hash": table_content_hash(t),
                                          "columns": [[f.name, str(f.type)] for f in t.schema]}))
    res = _resume(ws)
    assert res.exit_code == 0, res.output
    assert f"discarded cached chunk {chunks[0].stem}" in res.output, res.output
    aero = pq.read_table(ws / "artifacts/generate/aero.parquet")
    assert all(np.all(np.isfinite(aero.column(c).to_numpy())) for c in aero.column_names[1:])


def test_a_chunk_that_is_not_finite_is_never_cached_and_never_reaches_an_artifact(tmp_path):
    from wingopt.stages.generate import _refuse_non_finite

    bad = pa.table({"case_id": np.arange(3), "F_root": [1.0, np.inf, 2.0]})
    with pytest.raises(PipelineError, match="not finite"):
        ChunkCache(tmp_path / "c").put("chunk-1-00000", bad)
    assert not list(tmp_path.rglob("*.parquet"))
    with pytest.raises(PipelineError, match=r"case 1, column 'F_root' is not finite"):
        _refuse_non_finite(bad)


# ------------------------------------------------------------------ what wingopt removes

def test_a_completed_stage_removes_only_its_own_cache_folders(tmp_path, monkeypatch):
    ws = tmp_path / "ws"
    _interrupted(ws, monkeypatch)
    stage_dir = ws / "cache" / "generate"
    (hash_dir,) = [p for p in stage_dir.iterdir() if p.is_dir()]
    mine = stage_dir / "notes.txt"
    mine.write_text("my notes")
    (stage_dir / "my-runs").mkdir()
    (stage_dir / "my-runs" / "a.parquet").write_bytes(b"mine")
    res = _resume(ws)
    assert res.exit_code == 0, res.output
    assert mine.read_text() == "my notes"
    assert (stage_dir / "my-runs" / "a.parquet").read_bytes() == b"mine"
    assert not hash_dir.exists()
    # with nothing of the user's left, the stage folder goes too
    mine.unlink()
    (stage_dir / "my-runs" / "a.parquet").unlink()
    (stage_dir / "my-runs").rmdir()
    assert invoke("run", "generate", "--workspace", ws, *TINY, "--set", "execution.chunk_size=75",
                  "--force").exit_code == 0
    assert not stage_dir.exists()


def test_remove_stage_keeps_a_users_file_inside_a_cache_folder(tmp_path):
    ws = tmp_path / "ws"
    cache = ChunkCache(ws / "cache" / "alpha" / "0123456789abcdef", ws)
    cache.put("chunk-1-00000", pa.table({"case_id": np.arange(2), "x": [1.0, 2.0]}))
    (cache.folder / "README").write_text("mine")
    ChunkCache.remove_stage(ws, "alpha")
    assert sorted(p.name for p in cache.folder.iterdir()) == ["README"]
