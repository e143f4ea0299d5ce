"""Issue 28, the identity probes: a case is the same case for the seals when its inputs
are nudged (alpha + 1e-8 deg) or doubled under new ids, and a lineage whose parent moved
is an error, not a silent pass. Each test reproduces a probe first."""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from wingopt.conventions import BOUNDS, ID_COLUMN
from wingopt.pipeline import policy, rows

from conftest import invoke
from conftest import write_source as _source

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

TABLES = ("inputs", "aero", "dynamics")


def _generated(ws: Path) -> dict[str, pa.Table]:
    return {n: pq.read_table(ws / f"artifacts/generate/{n}.parquet").replace_schema_metadata(None) for n in TABLES}


def _rows(tables: dict[str, pa.Table], ids) -> dict[str, pa.Table]:
    keep = pa.array(sorted(ids))
    return {n: t.filter(pc.is_in(t.column(ID_COLUMN), value_set=keep)) for n, t in tables.items()}


def _ids(ws: Path, partition: str) -> list:
    return pq.read_table(ws / f"artifacts/split/{partition}_features.parquet").column(ID_COLUMN).to_pylist()


def _nudged(tables: dict[str, pa.Table], shift: float = 1e-8) -> dict[str, pa.Table]:
    """Every table with alpha moved by ``shift`` deg (inwards at the upper bound)."""
    out = {}
    for n, t in tables.items():
        if "alpha" in t.column_names:
            a = t.column("alpha").to_numpy()
            a = np.where(a + shift <= BOUNDS["alpha"][1], a + shift, a - shift)
            t = t.set_column(t.column_names.index("alpha"), "alpha", pa.array(a))
        out[n] = t
    return out


def _one_line(res) -> str:
    assert len(res.output.strip().splitlines()) == 1, res.output
    return res.output.strip()


@pytest.fixture
def family(smoke, tmp_path) -> tuple[Path, Path]:
    """A parent study (a copy of the smoke study, verified) and a new study started from
    it, in a folder whose name needs quoting for the shell."""
    parent, ws = tmp_path / "parent", tmp_path / "the child"
    shutil.copytree(smoke, parent)
    res = invoke("study", "new", ws, "--from", parent, "--set", "study.seed=11")
    assert res.exit_code == 0, res.output
    return parent, ws


# ------------------------------------------------------------- nudged sealed cases

@pytest.mark.parametrize("role", ["id_test", "hidden"])
def test_a_sealed_row_of_the_parent_nudged_by_1e_8_deg_is_refused(family, tmp_path, role):
    parent, ws = family
    ids = _ids(parent, role)[:40] + _ids(parent, "train")[:200]
    src = _source(tmp_path / "src", _nudged(_rows(_generated(parent), ids)))
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={src}")
    assert res.exit_code == 2, res.output
    line = _one_line(res)
    assert f"[{policy.RULE_SEALED_CASES}]" in line and f"40 {role}" in line, line
    assert not (ws / "wingopt.lock").exists()


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_a_verification_result_nudged_by_1e_8_deg_is_refused(family, tmp_path, fmt):
    parent, ws = family
    truth = pq.read_table(parent / "artifacts/verify/truth.parquet").replace_schema_metadata(None)
    truth = truth.append_column(ID_COLUMN, pa.array(range(truth.num_rows), pa.int64()))
    gen = _generated(parent)
    tables = {n: truth.select([ID_COLUMN] + [c for c in gen[n].column_names if c != ID_COLUMN]) for n in TABLES}
    src = _source(tmp_path / "truth", _nudged(tables), fmt)
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={src}")
    assert res.exit_code == 2, res.output
    line = _one_line(res)
    assert f"[{policy.RULE_EXTERNAL}]" in line and f"holds {truth.num_rows} case(s)" in line, line


def test_a_nudge_beyond_the_tolerance_is_a_new_case(family, tmp_path):
    """The tolerance is declared, not open-ended: 3e-6 of the box away is another case."""
    parent, ws = family
    shift = 3 * rows.TOLERANCE * (BOUNDS["alpha"][1] - BOUNDS["alpha"][0])
    src = _source(tmp_path / "src", _nudged(_rows(_generated(parent), _ids(parent, "hidden")[:40]), shift))
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={src}")
    assert res.exit_code == 0, res.output


# ------------------------------------------------------------ twins in one source

@pytest.mark.parametrize("twin", ["exact", "nudged"])
def test_a_source_holding_every_case_twice_under_new_ids_is_refused(smoke, tmp_path, twin):
    gen = _rows(_generated(smoke), range(400))
    first = {n: t.set_column(0, ID_COLUMN, pa.array(np.arange(t.num_rows) + 10_000)) for n, t in gen.items()}
    second = _nudged(gen) if twin == "nudged" else gen
    second = {n: t.set_column(0, ID_COLUMN, pa.array(np.arange(t.num_rows) + 20_000)) for n, t in second.items()}
    assert all(t.column_names[0] == ID_COLUMN for t in gen.values())
    src = _source(tmp_path / "src", {n: pa.concat_tables([first[n], second[n]]) for n in TABLES})
    ws = tmp_path / "fresh"
    res = invoke("run", "all", "--until", "split", "--workspace", ws, "--preset", "smoke",
                 "--set", f"ingest.source={src}")
    assert res.exit_code == 2, res.output
    line = _one_line(res)
    assert "400 pair(s) of near-identical cases" in line and "ids 10000 and 20000" in line, line
    assert not (ws / "artifacts" / "split").exists()
    # one of each twin is a fine source
    ok = _source(tmp_path / "ok", first)
    res = invoke("run", "all", "--until", "split", "--workspace", ws, "--set", f"ingest.source={ok}")
    assert res.exit_code == 0, res.output


def test_near_pairs_counts_pairs_and_finds_one_fast():
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(50_000, 8))
    assert rows.near_pairs(x) == (0, None, False)
    twins = np.vstack([x, x + 0.5 * rows.TOLERANCE])
    n, pair, lower = rows.near_pairs(twins)
    assert (n, pair, lower) == (50_000, (0, 50_000), False)
    idx = rows.CaseIndex(x)
    assert (idx.match(x + 0.99 * rows.TOLERANCE) == np.arange(len(x))).all()
    assert (idx.match(x + 1.01 * rows.TOLERANCE) == -1).all()


# ------------------------------------------------------------- a parent that moved

def test_a_moved_parent_is_an_error_and_the_new_place_can_be_given(family, tmp_path):
    parent, ws = family
    recorded = str(parent.resolve())
    moved = tmp_path / "moved parent"
    parent.rename(moved)
    sealed = _source(tmp_path / "sealed", _rows(_generated(moved), _ids(moved, "hidden")))  # the exact rows
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={sealed}")
    assert res.exit_code == 2, res.output
    line = _one_line(res)
    assert f"recorded at {recorded}" in line and "cannot be checked" in line, line
    hint = f"wingopt run ingest --set study.parent=NEW_FOLDER -w {shlex.quote(str(ws.resolve()))}"
    assert hint in line and "'" in hint, line
    assert not (ws / "wingopt.lock").exists()
    # pointed at the new place: the parent's sealed rows are found there
    at = f"study.parent={moved.resolve()}"
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={sealed}", "--set", at)
    assert res.exit_code == 2 and f"[{policy.RULE_SEALED_CASES}]" in _one_line(res), res.output
    # pointed at another study: refused, not trusted
    other = tmp_path / "other"
    assert invoke("run", "generate", "--workspace", other, "--preset", "smoke", "--set", "study.n_cases=300").exit_code == 0
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={sealed}",
                 "--set", f"study.parent={other.resolve()}")
    assert res.exit_code == 2 and "another study" in _one_line(res), res.output
    # and an open source goes through with the pointer, which the study records for the split
    train = _source(tmp_path / "train", _rows(_generated(moved), _ids(moved, "train")))
    res = invoke("run", "ingest", "--workspace", ws, "--set", f"ingest.source={train}", "--set", at)
    assert res.exit_code == 0, res.output
    assert at in json.loads((ws / "study.json").read_text())["overrides"]
    res = invoke("run", "split", "--workspace", ws)
    assert res.exit_code == 0, res.output


def test_a_relative_parent_pointer_is_made_absolute_from_the_current_folder(family, tmp_path):
    """``--set study.parent=moved`` is taken from the current folder, as ``ingest.source``
    and ``-w`` are (the recorded setting is absolute); a relative value given to the
    settings model directly (no CLI) is refused."""
    from contextlib import chdir

    from wingopt.pipeline.presets import load_preset
    from wingopt.errors import ConfigError

    _, ws = family
    with chdir(tmp_path):
        res = invoke("run", "ingest", "--workspace", ws, "--set", "study.parent=moved")
    assert res.exit_code == 0, res.output  # this ingest needs no lineage: the pointer is only recorded
    assert f"study.parent={tmp_path / 'moved'}" in json.loads((ws / "study.json").read_text())["overrides"]
    with pytest.raises(ConfigError, match="absolute path"):
        load_preset("smoke", ["study.parent=moved"])


def test_a_new_study_does_not_inherit_its_parents_pointer_to_its_own_parent(smoke, tmp_path):
    """``study.parent`` says where a study's parent is; a study made ``--from`` it follows
    the study itself, so the pointer is not copied with the other settings (review: the
    child then compared the grandparent's lineage and failed)."""
    parent = tmp_path / "parent"
    shutil.copytree(smoke, parent)
    record = json.loads((parent / "study.json").read_text())
    record["overrides"] = [*record.get("overrides", []), f"study.parent={tmp_path / 'grandparent'}"]
    (parent / "study.json").write_text(json.dumps(record))
    child = tmp_path / "child"
    res = invoke("study", "new", child, "--from", parent, "--set", "study.seed=11")
    assert res.exit_code == 0, res.output
    overrides = json.loads((child / "study.json").read_text())["overrides"]
    assert not any(o.startswith("study.parent=") for o in overrides), overrides
    assert "study.seed=11" in overrides


def test_the_hint_for_a_moved_ancestor_runs_nothing_that_reads_test_labels(tmp_path):
    """For a study up the lineage, the hint records the pointer through ``run ingest``
    (up to date, it runs nothing; ingest reads no sealed label), never ``run all``, which
    would run the ancestor's pending stages and spend its test labels (review)."""
    from wingopt.pipeline.rows import _hint

    assert "run ingest --set study.parent=NEW_FOLDER" in _hint(tmp_path / "p", first=False, stage="ingest")
    assert "run all" not in _hint(tmp_path / "p", first=False, stage="split")
    assert "run split --set study.parent=NEW_FOLDER" in _hint(tmp_path / "c", first=True, stage="split")
