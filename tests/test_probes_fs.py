"""Issue 23, probes of the workspace: symbolic links inside a workspace never make wingopt
write or delete outside it (one path rule, ``store.safe_path``); a first run killed before
any stage completed is resumed with its settings; hints name a command that works, with
the workspace the user typed; a deleted lockfile is reported as such. Toy stages only."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pyarrow as pa
import pytest

from wingopt.pipeline import Definitions, Runner, SealError, TamperError, WorkspacePathError
from wingopt.pipeline import ledger, store
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.contract import ChunkCache
from wingopt.errors import command
from wingopt.pipeline.proclock import PROCESS_LOCK_NAME, WorkspaceLock
from wingopt.pipeline.seals import Seal
from wingopt.pipeline.study import STUDY_NAME, record_study

sys.path.insert(0, str(Path(__file__).parent))
import pipeline_stages as ps
from conftest import invoke

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

T0 = 1_800_000_000.0
VERIFY = ps.stage("verify", "verify", inputs=["gamma.model"], reads_labels=["train"],
                  outputs=[{"name": "results", "kind": "table", "seal": "external-results"}])


def runner(ws, *extra, preset="smoke", overrides=("study.seed=3",), definitions=None, **kw):
    return Runner(ws, preset=preset, overrides=None if overrides is None else list(overrides),
                  definitions=definitions or ps.definitions(*extra), clock=lambda: T0, **kw)


def run_base(ws, *extra):
    r = runner(ws, *extra)
    r.run_all()
    return r


def snapshot(folder: Path) -> dict:
    """Every path under ``folder`` with its bytes (None for a folder)."""
    return {p.relative_to(folder).as_posix(): (None if p.is_dir() else p.read_bytes())
            for p in sorted(folder.rglob("*"))}


@pytest.fixture
def outside(tmp_path) -> Path:
    """A folder outside the workspace, with a file and a subtree that must stay intact."""
    o = tmp_path / "outside"
    (o / "alpha").mkdir(parents=True)
    (o / "alpha" / "keep.txt").write_text("precious")
    (o / "precious.txt").write_text("precious")
    return o


@pytest.fixture
def cli_toys(monkeypatch):
    """The CLI on the toy stages."""
    monkeypatch.setattr("wingopt.pipeline.runner.load_definitions", ps.definitions)


# ------------------------------------------------------------ item 4: symbolic links

def test_process_lock_linked_outside_is_refused_by_run_and_report(tmp_path, outside, cli_toys):
    ws = tmp_path / "ws"
    run_base(ws)
    before = snapshot(outside)
    (ws / PROCESS_LOCK_NAME).unlink(missing_ok=True)
    (ws / PROCESS_LOCK_NAME).symlink_to(outside / "precious.txt")
    for args in (("run", "all"), ("run", "alpha", "--force"), ("report",), ("status",)):
        res = invoke(*args, "-w", ws)
        if args == ("status",):  # status writes nothing: it reads through
            assert res.exit_code == 0, res.output
            continue
        assert res.exit_code == 2, (args, res.output)
        assert f"{ws / PROCESS_LOCK_NAME} is a symbolic link" in " ".join(res.output.split()), res.output
        assert len(res.output.strip().splitlines()) == 1, res.output
    assert snapshot(outside) == before


def test_cache_linked_outside_is_refused_and_the_folder_it_points_to_kept(tmp_path, outside):
    ws = tmp_path / "ws"
    ws.mkdir()
    (ws / "cache").symlink_to(outside)  # cache/alpha would be outside/alpha
    with pytest.raises(WorkspacePathError, match=r"cache is a symbolic link"):
        runner(ws).run("alpha")
    assert (outside / "alpha" / "keep.txt").read_text() == "precious"
    assert not (ws / "wingopt.lock").exists() and not (ws / STUDY_NAME).exists()  # refused before anything ran


@pytest.mark.parametrize("name", ["wingopt.lock", "study.json", "unsealed.json", "artifacts", "artifacts/alpha",
                                  "artifacts/alpha/numbers.parquet", "cache", "cache/alpha", "report"])
def test_any_link_where_wingopt_writes_is_refused_before_a_stage_runs(tmp_path, outside, name):
    ws = tmp_path / "ws"
    run_base(ws)
    target = outside / "copy"
    here = ws / name
    if here.exists():
        here.rename(target)
    else:
        target.mkdir() if "." not in name else target.write_text("[]")
    here.parent.mkdir(parents=True, exist_ok=True)
    here.symlink_to(target)
    before, lock_before = snapshot(outside), (ws / "wingopt.lock").read_bytes()
    with pytest.raises(WorkspacePathError, match=f"{ws / name} is a symbolic link") as exc:
        runner(ws).run("alpha", force=True)
    assert "\n" not in str(exc.value)
    assert snapshot(outside) == before and (ws / "wingopt.lock").read_bytes() == lock_before


def test_every_writer_checks_its_path(tmp_path, outside):
    """The rule holds for each writer on its own, not only through the run's preflight."""
    ws = tmp_path / "ws"
    ws.mkdir()
    for name in ("artifacts", "cache", "report"):
        (ws / name).symlink_to(outside)
    (outside / "study.json").write_text("{}")
    (outside / "ledger.json").write_text('{"unsealed": []}')
    for name, to in (("wingopt.lock", "precious.txt"), (STUDY_NAME, "study.json"), (ledger.FILENAME, "ledger.json")):
        (ws / name).symlink_to(outside / to)
    before = snapshot(outside)
    seal = Seal(artifact="alpha.numbers")
    writes = [
        lambda: store.write_table(pa.table({"x": [1.0]}), ws / "artifacts/alpha/numbers.parquet", seal, workspace=ws),
        lambda: store.write_json({"a": 1}, ws / "artifacts/alpha/metrics.json", seal, workspace=ws),
        lambda: store.write_text_atomic(ws / "report/index.html", "<html>", workspace=ws),
        lambda: lf.save(ws, lf.Lock()),
        lambda: record_study(ws, "smoke", [], T0),
        lambda: ledger.append(ws, ledger.Entry(stage="s", at="t", unsealed={}, after={}, inputs={})),
        lambda: ChunkCache(ws / "cache/alpha/0123", ws),
        lambda: store.remove_tree(ws, "cache/alpha"),
        lambda: store.remove_tree(ws, "report"),
        lambda: store.safe_path(ws, "../outside/precious.txt"),
        lambda: store.safe_path(ws, outside / "precious.txt"),
    ]
    for write in writes:
        with pytest.raises(WorkspacePathError):
            write()
    assert snapshot(outside) == before


def test_process_lock_that_is_a_hard_link_or_not_a_file_is_refused(tmp_path, outside):
    ws = tmp_path / "ws"
    ws.mkdir()
    os.link(outside / "precious.txt", ws / PROCESS_LOCK_NAME)
    with pytest.raises(WorkspacePathError, match="hard link"):
        with WorkspaceLock(ws):
            pass
    assert (outside / "precious.txt").read_text() == "precious"
    (ws / PROCESS_LOCK_NAME).unlink()
    os.mkfifo(ws / PROCESS_LOCK_NAME)
    with pytest.raises(WorkspacePathError, match="not a plain file"):
        with WorkspaceLock(ws):
            pass


def test_leftover_cleanup_follows_no_link_and_spares_other_files(tmp_path, outside):
    ws = tmp_path / "ws"
    run_base(ws)
    (outside / ".chunk.abc.tmp").write_text("precious")
    (ws / "notes").symlink_to(outside)  # a link of the user's, where wingopt never writes
    (ws / ".draft.tmp").write_text("the user's")
    left = [ws / ".wingopt.lock.x1.tmp", ws / "artifacts/alpha/.numbers.parquet.x2.tmp"]
    for p in left:
        p.write_text("interrupted write")
    assert runner(ws).run("alpha", force=True).ran
    assert not any(p.exists() for p in left)
    assert (outside / ".chunk.abc.tmp").read_text() == "precious" and (ws / ".draft.tmp").exists()


def test_a_workspace_that_is_itself_a_link_is_fine(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    r = run_base(tmp_path / "link")
    assert {s.state for s in r.states().values()} == {"done"} and (real / "wingopt.lock").is_file()
    assert r.check() == []


def test_managed_names_are_the_modules_names():
    from wingopt.pipeline.study import STUDY_NAME
    from wingopt.report import REPORT_DIR

    assert store.MANAGED_FILES == (lf.LOCK_NAME, STUDY_NAME, ledger.FILENAME, PROCESS_LOCK_NAME)
    assert "cache" in store.MANAGED_DIRS and "artifacts" in store.MANAGED_DIRS and REPORT_DIR in store.MANAGED_DIRS


# ------------------------------------------------------- item 5: a killed first run

def interrupted_alpha() -> Definitions:
    stages = [dict(s) for s in ps.BASE]
    stages[0] = dict(stages[0], function="pipeline_stages:interrupted")
    return Definitions.model_validate({"stages": stages})


def test_a_first_run_killed_in_its_first_stage_is_resumed_with_its_settings(tmp_path):
    ws = tmp_path / "ws"
    with pytest.raises(KeyboardInterrupt):
        runner(ws, definitions=interrupted_alpha()).run("alpha")
    study = json.loads((ws / STUDY_NAME).read_text())
    assert (study["preset"], study["overrides"]) == ("smoke", ["study.seed=3"])
    again = Runner(ws, definitions=ps.definitions(), clock=lambda: T0)  # no --preset: resumes smoke, not quick
    assert (again.preset_name, again.overrides) == ("smoke", ["study.seed=3"])
    # another explicit preset before any stage is locked: allowed, and recorded at once
    with pytest.raises(KeyboardInterrupt):
        runner(ws, preset="quick", overrides=None, definitions=interrupted_alpha()).run("alpha")
    assert json.loads((ws / STUDY_NAME).read_text())["preset"] == "quick"
    assert runner(ws).run("alpha").ran
    assert lf.load(ws).stages["alpha"].params["study"]["seed"] == 3


def test_a_failed_run_in_a_study_with_locked_stages_records_nothing(tmp_path):
    ws = tmp_path / "ws"
    run_base(ws)
    before = (ws / STUDY_NAME).read_bytes()
    late = ps.stage("late", "interrupted", params=["study"], outputs=ps.BASE[0]["outputs"])
    with pytest.raises(KeyboardInterrupt):
        runner(ws, late, overrides=["study.seed=3", "split.strata_bins=3"]).run("late")
    assert (ws / STUDY_NAME).read_bytes() == before


# ------------------------------------------------------------ item 9: messages

def test_a_tampered_stage_gets_a_hint_that_works(tmp_path):
    ws = tmp_path / "ws"
    r = run_base(ws)
    part = ws / "artifacts/beta/train_labels.parquet"
    good = part.read_bytes()
    part.write_bytes(good[:-1] + b"x")
    with pytest.raises(TamperError, match=f"`wingopt lock check -w {ws}` lists every mismatch; `wingopt run beta "
                                          f"-w {ws}` redoes the stage"):
        r.run_all()
    # verified: run beta would be refused, so the hint says the study is sealed instead
    part.write_bytes(good)
    r = runner(ws, VERIFY)
    assert r.run("verify").ran
    part.write_bytes(good[:-1] + b"x")
    with pytest.raises(TamperError) as exc:
        r.run_all()
    msg = str(exc.value)
    assert "wingopt run beta" not in msg and "cannot be redone in this study" in msg and "restore the original" in msg
    assert f"wingopt study new NEW_FOLDER --from {ws} --set study.seed=<new>" in msg
    with pytest.raises(SealError, match="may not run again"):
        r.run("beta")


def test_status_with_the_lockfile_deleted_says_so(tmp_path, cli_toys):
    ws = tmp_path / "ws"
    run_base(ws)
    (ws / "wingopt.lock").unlink()
    rep = runner(ws).status()
    assert [s.state for s in rep.stages] == ["unrecorded"] * 3
    assert "no lock entry (the lockfile is missing)" in rep.stages[0].reason
    assert "wingopt.lock is missing, but 3 stage(s) (alpha, beta, gamma) have artifact files on disk" in \
        rep.lock_problem and f"`wingopt run all -w {ws}` redoes those stages" in rep.lock_problem
    res = invoke("status", "-w", ws)
    assert res.exit_code == 0 and "unrecorded" in res.output and "wingopt.lock is missing" in res.output
    res = invoke("report", "-w", ws)
    assert res.exit_code == 2 and "its wingopt.lock is missing, although artifacts are on disk" in res.output
    logs = []
    assert [x.ran for x in runner(ws, log=logs.append).run_all()] == [True, True, True]
    assert logs[0] == "alpha: replacing 2 artifact file(s) that no lock entry records"
    assert runner(ws).status().lock_problem is None


def test_a_frozen_study_without_its_lockfile_stays_frozen_and_says_so(tmp_path):
    ws = tmp_path / "ws"
    run_base(ws, VERIFY)
    (ws / "wingopt.lock").unlink()
    r = runner(ws, VERIFY)
    assert "this study is frozen" in r.status().lock_problem
    before = snapshot(ws)
    with pytest.raises(SealError, match="may not run again"):
        r.run_all()
    assert snapshot(ws) == before


def test_hints_name_the_workspace_the_user_typed(tmp_path, cli_toys):
    assert command("run split") == command("run split", "workspace") == "wingopt run split"
    assert command("run split", Path("workspace").absolute()) == "wingopt run split"
    assert command("run split", "my study") == "wingopt run split -w 'my study'"
    ws = tmp_path / "ws"
    res = invoke("run", "gamma", "-w", ws, "--until", "beta")
    assert res.exit_code == 2 and f"`wingopt run all --until beta -w {ws}`" in " ".join(res.output.split())
    res = invoke("report", "-w", ws)
    assert res.exit_code == 2 and f"run `wingopt run all -w {ws}` first" in " ".join(res.output.split())


def test_an_artifact_reached_through_a_link_is_not_the_workspaces_own(tmp_path, outside):
    ws = tmp_path / "ws"
    r = run_base(ws)
    (ws / "artifacts/alpha").rename(outside / "alpha-copy")
    (ws / "artifacts/alpha").symlink_to(outside / "alpha-copy")  # the same bytes, elsewhere
    problems = r.check()
    assert len(problems) == 2 and all("reached through a symbolic link" in p for p in problems), problems
    assert r.states()["alpha"].state == "tampered"
    with pytest.raises(WorkspacePathError, match="is a symbolic link"):
        r.run_all()
