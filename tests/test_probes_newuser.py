"""A new user's paths and messages (issue 28): relative, ``.``, ``..``, ``~`` and linked
workspaces behave like absolute ones; an empty workspace is refused; bad settings, a
moved preset file, a full disk and a file given as a workspace are one-line errors
with hints that work when pasted; a killed run leaves no worker behind.

The shared ``smoke`` study itself is run with a relative workspace from its own folder
(``tests/conftest.py``), so the whole pipeline is exercised with a relative path.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import chdir
from pathlib import Path

import pytest

from conftest import invoke

from wingopt.errors import command, printable, shell_quote

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args, cwd: Path, env: dict | None = None, timeout: int = 300) -> subprocess.CompletedProcess:
    """The real console entry (``python -m wingopt``) in a subprocess from ``cwd``."""
    return subprocess.run([sys.executable, "-m", "wingopt", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


def _one_line_error(res, *needles: str) -> None:
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.output
    for n in needles:
        assert n in lines[0], res.output


# ---------------------------------------------------------------- relative workspaces

def test_the_shared_smoke_study_ran_with_a_relative_workspace(smoke):
    """The conftest study was run as ``-w ws`` from its parent folder: nothing nested."""
    assert (smoke / "wingopt.lock").is_file()
    assert not (smoke / smoke.name).exists() and not (smoke / "ws").exists()
    lock = json.loads((smoke / "wingopt.lock").read_text())
    assert "verify" in lock["stages"]


@pytest.mark.parametrize("form", ["relative", "dot", "dotdot", "tilde", "linked-root"])
def test_every_form_of_a_workspace_path_names_the_same_study(smoke, tmp_path, form):
    """status and lock check (``--against`` a relative lock), and report, give the same
    answers for each way of naming the study folder, from an unrelated folder."""
    import shutil

    home = tmp_path / "home"
    ws = home / "studies" / "ws"
    shutil.copytree(smoke, ws)
    elsewhere = home / "elsewhere"
    elsewhere.mkdir()
    cwd, name, env = {
        "relative": (home, "studies/ws", None),
        "dot": (ws, ".", None),
        "dotdot": (ws / "artifacts", "..", None),
        "tilde": (elsewhere, "~/studies/ws", {"HOME": str(home)}),
        "linked-root": (elsewhere, "link", None),
    }[form]
    if form == "linked-root":
        (elsewhere / "link").symlink_to(ws)
    ref = "~/studies/ws/wingopt.lock" if form == "tilde" else os.path.relpath(ws / "wingopt.lock", cwd)
    check = _cli("lock", "check", "-w", name, "--against", ref, cwd=cwd, env=env)
    assert check.returncode == 0 and "lock check passed" in check.stdout, check.stdout + check.stderr
    if form == "tilde":  # lock compare takes ~ as well
        same = _cli("lock", "compare", name, "~/studies/ws/wingopt.lock", cwd=cwd, env=env)
        assert same.returncode == 0, same.stdout + same.stderr
    status = _cli("status", "--json", "-w", name, cwd=cwd, env=env)
    assert status.returncode == 0, status.stderr
    states = {s["stage"]: s["state"] for s in json.loads(status.stdout)["stages"]}
    assert set(states.values()) == {"done"}, states
    if form in ("relative", "linked-root"):  # the report is the slow one: two forms suffice
        report = _cli("report", "-w", name, cwd=cwd, env=env)
        assert report.returncode == 0, report.stderr
        assert (ws / "report" / "index.html").is_file()
    # nothing was created where the path was typed, nor a nested copy of the workspace
    assert sorted(p.name for p in elsewhere.iterdir()) == (["link"] if form == "linked-root" else [])
    assert not (ws / "studies").exists() and not (ws / "ws").exists()


def test_a_relative_workspace_runs_a_stage_where_it_says(tmp_path):
    """``run generate -w ws`` from a folder: the study is ./ws, not ./ws/ws (the bug)."""
    preset = tmp_path / "tiny.toml"
    preset.write_text('[study]\nn_cases = 300\n[solver]\nn_chord = 4\nn_span = 6\n[execution]\nexecutor = "inline"\n')
    res = _cli("run", "generate", "--preset", "tiny.toml", "-w", "ws", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "ws" / "artifacts" / "generate" / "aero.parquet").is_file()
    assert not (tmp_path / "ws" / "ws").exists()
    assert json.loads((tmp_path / "ws" / "study.json").read_text())["preset"] == str(preset)


def test_an_empty_workspace_path_is_refused(tmp_path):
    with chdir(tmp_path):
        for args in (["run", "all", "-w", ""], ["status", "-w", ""], ["lock", "check", "-w", ""],
                     ["report", "-w", ""], ["study", "new", ""]):
            _one_line_error(invoke(*args), "workspace path is empty")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------- settings

@pytest.mark.parametrize("item, needle", [
    ("train.ridge_alpha=Infinity", "'train.ridge_alpha': Input should be a finite number"),
    ("train.ridge_alpha=NaN", "'train.ridge_alpha': Input should be a finite number"),
    ("search.weight=-Infinity", "'search.weight'"),
    ("calibrate.levels=[0.9, NaN]", "'calibrate.levels.1'"),
    ("search.level=1e400", "'search.level'"),
    ("study.n_cases=99999999999999999999", "'study.n_cases': Input should be less than or equal to 10000000"),
    ("train.ridge_alpha=1e300", "'train.ridge_alpha': Input should be less than or equal to"),
])
def test_non_finite_or_unbounded_settings_are_refused_before_anything_is_written(tmp_path, item, needle):
    ws = tmp_path / "ws"
    _one_line_error(invoke("run", "generate", "--preset", "smoke", "--set", item, "-w", ws), needle)
    assert not ws.exists()


def test_a_preset_section_that_is_not_a_table_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("study = 5\n")
    ws = tmp_path / "ws"
    _one_line_error(invoke("run", "generate", "--preset", bad, "-w", ws), "'study'")
    _one_line_error(invoke("run", "generate", "--preset", bad, "--set", "study.n_cases=400", "-w", ws),
                    "'study' must be a table of settings")
    assert not ws.exists()


# ------------------------------------------------------------------------ messages

def test_a_moved_preset_file_has_a_way_out(tmp_path):
    """Once a study's own preset file is moved, status, lock check and report say how to
    record its new place; ``wingopt study preset`` does, and they work again."""
    mine = tmp_path / "my.toml"
    mine.write_text('[study]\nn_cases = 300\n[solver]\nn_chord = 4\nn_span = 6\n[execution]\nexecutor = "inline"\n')
    ws = tmp_path / "ws"
    assert invoke("run", "generate", "--preset", mine, "-w", ws).exit_code == 0
    moved = tmp_path / "kept" / "mine.toml"
    moved.parent.mkdir()
    mine.rename(moved)
    for args in (["status"], ["lock", "check"], ["report"]):
        res = invoke(*args, "-w", ws)
        _one_line_error(res, str(mine), "study preset NEW_PLACE.toml")
    _one_line_error(invoke("study", "preset", tmp_path / "none.toml", "-w", ws), "not found")
    res = invoke("study", "preset", moved, "-w", ws)
    assert res.exit_code == 0, res.output
    assert json.loads((ws / "study.json").read_text())["preset"] == str(moved)
    status = invoke("status", "--json", "-w", ws)
    assert status.exit_code == 0, status.output
    assert json.loads(status.output)["stages"][0]["state"] == "done"
    assert invoke("lock", "check", "-w", ws).exit_code == 0


def test_a_file_given_as_the_workspace(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("mine\n")
    res = invoke("report", "-w", f)
    _one_line_error(res, "is a file")
    assert "run all" not in res.output  # no hint that cannot work
    _one_line_error(invoke("run", "all", "-w", f), "is a file")
    assert f.read_text() == "mine\n"


@pytest.mark.parametrize("name", ["two\nlines", "tab\there", "it's", "bidi\u202eevil", "plain name"])
def test_hints_name_the_same_folder_when_pasted(name):
    """A hint's ``-w`` argument, as printed (control characters shown escaped), is a shell
    word that names exactly the folder: bash reads the printed text back to the name."""
    hint = command("run all", Path("/tmp") / name)
    assert printable(hint) == hint  # what the terminal shows is what the hint is
    word = hint.split(" -w ", 1)[1]
    back = subprocess.run(["bash", "-c", f"printf %s {word}"], capture_output=True, text=True).stdout
    assert back == f"/tmp/{name}"
    assert shell_quote("plain") == "plain"


def test_a_full_disk_names_the_stage_and_the_workspace(tmp_path, monkeypatch):
    from wingopt.pipeline import store

    real = store.atomic_write

    def full(path, write, *, workspace):
        if "artifacts" in str(path):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, write, workspace=workspace)

    monkeypatch.setattr(store, "atomic_write", full)
    ws = tmp_path / "ws"
    res = invoke("run", "generate", "--preset", "smoke", "--set", "study.n_cases=300", "--set",
                 "execution.executor=inline", "-w", ws)
    _one_line_error(res, "stage generate", str(ws), "No space left on device", "free some space")
    assert not (ws / "artifacts" / "generate" / "aero.parquet").exists()


def test_a_stale_input_hint_never_points_at_a_frozen_stage(copy):
    """After verify, an input made stale by a changed setting cannot be remade: the hint
    says so instead of telling the user to run the frozen stage."""
    res = invoke("run", "evaluate", "--no-deps", "--set", "calibrate.neighbours=5", "-w", copy)
    _one_line_error(res, "is stale", "cannot be remade in this study", "no-upstream-rerun-after-verify")
    assert "run `wingopt run calibrate" not in res.output


# -------------------------------------------------------------------- workers

def _children(pid: int) -> set[int]:
    kids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.add(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux) to list worker processes")
def test_sigkill_of_a_run_leaves_no_worker_behind(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "wingopt", "run", "generate", "--preset", "smoke", "--set",
                             "execution.workers=2", "--set", "execution.chunk_size=20", "-w", tmp_path / "ws"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        workers: set[int] = set()
        while time.time() < deadline and len(workers) < 2:
            workers = {p for p in _children(proc.pid) if "spawn_main" in
                       Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")}
            time.sleep(0.2)
        assert len(workers) >= 2, "the run started no workers"
        time.sleep(1.0)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.time() + 20
        while time.time() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.2)
        left = [p for p in workers if _alive(p)]
        for p in left:
            os.kill(p, signal.SIGKILL)
        assert not left, f"workers {left} outlived the killed run"
    finally:
        if proc.poll() is None:
            proc.kill()
