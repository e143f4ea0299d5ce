"""Issue 23, items 7-9 (the solver, the CLI boundary and what it prints): each probe of the
hostile-user report, reproduced, answered with a one-line error (exit 2) or handled
correctly, and the neighbours of each hole."""

import errno
import os
import shlex
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pytest
from typer.testing import CliRunner

from wingopt.cli.main import app
from wingopt.pipeline.presets import load_preset
from wingopt.errors import PipelineError, printable
from wingopt.solver import CaseError, GeometryError, LatticeSettings, SolverConfig, WingBatch, solve

runner = CliRunner()
WING = {"c_r": 0.9, "b": 7.0, "taper": 0.45, "sweep": 2.0, "twist": 2.0, "dihedral": 3.0, "alpha": 3.0, "V": 45.0}
SMALL = ["--n-chord", "4", "--n-span", "8"]


def wing_args(**change) -> list[str]:
    args = []
    for k, v in {**WING, **change}.items():
        args += ["--" + k.replace("_", "-"), str(v)]
    return args


def one_line_error(res, *needles) -> str:
    """The run failed with exit 2 and exactly one ``error:`` line, no traceback, no raw control character."""
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    errors = [line for line in res.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, res.output
    for needle in needles:
        assert needle in errors[0], errors[0]
    assert all(ch == "\n" or ch.isprintable() for ch in res.output), repr(res.output)
    return errors[0]


# ------------------------------------------------------------------ 7: tracebacks

@pytest.mark.parametrize("address", ["tcp://host", "host", "tcp://h:99999", "tcp://h:port", "a b:8786", "tcp://:8786"])
def test_malformed_dask_scheduler_is_refused_before_anything_is_saved(tmp_path, address):
    ws = tmp_path / "ws"
    res = runner.invoke(app, ["run", "generate", "-w", str(ws), "--preset", "smoke", "--set",
                              "execution.executor=dask", "--set", f"execution.dask_scheduler={address}"])
    one_line_error(res, "execution.dask_scheduler", "not a Dask scheduler address")
    assert not (ws / "study.json").exists()
    res = runner.invoke(app, ["study", "new", str(tmp_path / "new"), "--set", f"execution.dask_scheduler={address}"])
    one_line_error(res, "not a Dask scheduler address")
    assert not (tmp_path / "new" / "study.json").exists()


@pytest.mark.parametrize("address", ["", "tcp://10.0.0.5:8786", "sched.example.org:8786", "tls://h-1.lan:1",
                                     "tcp://[::1]:8786"])
def test_wellformed_dask_scheduler_addresses_are_accepted(address):
    assert load_preset("smoke", [f"execution.dask_scheduler={address}"]).execution.dask_scheduler == address


@pytest.mark.parametrize("name", ["a[/]b", "a[bold red]b", "[link=x]y[/link]"])
def test_paths_with_rich_markup_are_printed_as_they_are(tmp_path, name):
    ws = tmp_path / name
    res = runner.invoke(app, ["status", "-w", str(ws)])
    assert res.exit_code == 0, res.output
    assert f"wingopt study in {ws} (preset quick)" in res.output.splitlines()
    res = runner.invoke(app, ["lock", "check", "-w", str(ws)])
    assert str(ws) in one_line_error(res, "nothing to check")
    res = runner.invoke(app, ["report", "-w", str(ws)])
    assert str(ws) in one_line_error(res)
    res = runner.invoke(app, ["study", "new", str(ws)])
    assert res.exit_code == 0, res.output
    assert f"in {ws} (preset quick)" in res.output and f"wingopt run all -w {shlex.quote(str(ws))}" in res.output


def test_solve_help_shows_the_units():
    res = runner.invoke(app, ["solve", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    for text in ("Root chord [m].", "Angle of attack [deg].", "Taper ratio c_t/c_r [-].", "Freestream speed [m/s]."):
        assert text in res.output, text


def test_a_path_component_over_255_bytes_is_a_one_line_error(tmp_path):
    ws = tmp_path / ("x" * 300)
    res = runner.invoke(app, ["run", "generate", "-w", str(ws), "--preset", "smoke"])
    one_line_error(res, "File name too long", str(ws))
    res = runner.invoke(app, ["study", "new", str(ws)])
    one_line_error(res, "File name too long")
    assert os.listdir(tmp_path) == []


def test_a_read_only_workspace_is_a_one_line_error(tmp_path, monkeypatch):
    """EROFS (simulated: any mkdir under tmp_path fails as on a read-only mount)."""
    import pathlib

    real = pathlib.Path.mkdir

    def read_only(self, *a, **k):
        if str(self).startswith(str(tmp_path)):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
        return real(self, *a, **k)

    monkeypatch.setattr(pathlib.Path, "mkdir", read_only)
    res = runner.invoke(app, ["run", "generate", "-w", str(tmp_path / "ws"), "--preset", "smoke"])
    one_line_error(res, f"{tmp_path / 'ws'}: Read-only file system")
    res = runner.invoke(app, ["study", "new", str(tmp_path / "ws")])
    one_line_error(res, "Read-only file system")
    assert os.listdir(tmp_path) == []


def test_a_really_read_only_mount_is_a_one_line_error(tmp_path):
    """EROFS from the kernel, where this machine lets the test mount a read-only tmpfs."""
    mnt = tmp_path / "ro"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a read-only file system here")
    try:
        res = subprocess.run([sys.executable, "-m", "wingopt", "run", "generate", "-w", str(mnt), "--preset", "smoke"],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
        errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
        assert len(errors) == 1 and errors[0].endswith(f"{mnt}/.wingopt-process: Read-only file system"), errors
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
def test_proc_self_as_workspace_is_a_one_line_error():
    res = runner.invoke(app, ["run", "generate", "-w", "/proc/self", "--preset", "smoke"])
    one_line_error(res, "/proc/self")
    for command in (["report", "-w"], ["lock", "check", "-w"], ["study", "new"]):
        one_line_error(runner.invoke(app, [*command, "/proc/self"]), "/proc/self")


def test_a_lattice_that_cannot_fit_is_refused_before_anything_is_allocated(monkeypatch):
    import wingopt.solver.vlm as vlm

    def never(*a, **k):
        raise AssertionError("the lattice was built")

    monkeypatch.setattr(vlm, "build_lattice", never)
    res = runner.invoke(app, ["solve", *wing_args(), "--n-chord", "1000000"])
    one_line_error(res, "the lattice 1000000 x 40 needs about", "PB", "memory available")
    with pytest.raises(CaseError, match="needs about"):
        solve({k: [v] for k, v in WING.items()}, config=SolverConfig(lattice=LatticeSettings(1_000_000, 40)))


@pytest.mark.parametrize("flag,value", [("--batch-size", "0"), ("--n-span", "-3"), ("--n-chord", "0")])
def test_solve_counts_below_one_name_the_flag(flag, value):
    res = runner.invoke(app, ["solve", *wing_args(), flag, value])
    one_line_error(res, f"{flag} must be at least 1 (got {value})")


def test_a_study_batch_that_cannot_fit_is_refused_before_it_runs(tmp_path, monkeypatch):
    """Neighbour: ``execution.batch_size`` with the paper lattice (and the workers) against the memory."""
    import wingopt.solver.memory as memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 2 * 10**9)
    ws = tmp_path / "ws"
    res = runner.invoke(app, ["run", "generate", "-w", str(ws), "--preset", "smoke", "--set", "solver.n_chord=20",
                              "--set", "solver.n_span=40", "--set", "execution.batch_size=4096"])
    one_line_error(res, "execution.batch_size = 4096", "needs about 84.7 GB", "2 at once", "2 GB")
    assert not (ws / "artifacts").exists() or not any((ws / "artifacts").rglob("*.parquet"))


def test_memory_estimate_and_sizes():
    from wingopt.solver.geometry import ReferenceAircraft
    from wingopt.solver.memory import MemoryLimitError, batch_bytes, check_fits, size

    paper = LatticeSettings(20, 40)
    assert batch_bytes(1, paper, ReferenceAircraft()) == 3 * 8 * 928**2
    assert batch_bytes(8, paper, None) == 8 * 3 * 8 * 800**2
    assert [size(n) for n in (512, 1.5e3, 2.07e7, 3.8e16)] == ["512 B", "1.5 kB", "20.7 MB", "38 PB"]
    assert check_fits(16, paper, ReferenceAircraft(), copies=2, available=10**10) == 2 * 16 * 3 * 8 * 928**2
    with pytest.raises(MemoryLimitError, match=r"needs about 331 MB for a batch of 16 case\(s\) \(2 at once: 661 MB"):
        check_fits(16, paper, ReferenceAircraft(), copies=2, available=5 * 10**8)


# --------------------------------------------------------------- 8: wrong numbers

@pytest.mark.parametrize("change,column,why", [
    ({"V": 1e200}, "V", "outside what the solver can represent [0.001, 1000]"),
    ({"V": 1e-300}, "V", "outside what the solver can represent [0.001, 1000]"),
    ({"c_r": 1e300}, "c_r", "outside what the solver can represent [0.01, 100]"),
    ({"taper": 1e6}, "taper", "outside what the solver can represent [0.01, 10]"),
    ({"taper": 0.0}, "taper", "must be positive"),
    ({"V": -3.0}, "V", "must be positive"),
    ({"b": 0.01}, "b", "aspect ratio 4b/(c_r (1 + taper)) outside"),
    ({"b": 1e3, "c_r": 0.01}, "b", "aspect ratio"),
    ({"b": 0.05, "c_r": 1.0, "twist": 5.0}, "twist", "warp |twist| c_r / b above 1"),
])
def test_cases_the_solver_cannot_represent_are_refused_even_outside_the_box(change, column, why):
    res = runner.invoke(app, ["solve", *wing_args(**change), *SMALL, "--allow-outside-bounds"])
    one_line_error(res, f"column '{column}'", why)
    assert "nan" not in res.output.lower()
    with pytest.raises(GeometryError, match=column):
        WingBatch.from_degrees(**{**WING, **change})


def test_outside_the_box_but_representable_is_solved():
    res = runner.invoke(app, ["solve", *wing_args(b=12.0, V=100.0, taper=1.0, c_r=2.0), *SMALL,
                              "--allow-outside-bounds"])
    assert res.exit_code == 0, res.output
    assert "nan" not in res.output.lower() and "inf" not in res.output.lower()


def _poison(monkeypatch, column="CL", case=1):
    """Make the solver's ``column`` non-finite for the ``case``-th case of every batch."""
    import wingopt.solver.table as table

    real = table.analyse

    class Poisoned:
        def __init__(self, analysis):
            self.analysis = analysis

        def outputs(self):
            out = self.analysis.outputs()
            if len(out[column]) > case:
                out[column] = out[column].copy()
                out[column][case] = np.nan
            return out

    monkeypatch.setattr(table, "analyse", lambda wing, config: Poisoned(real(wing, config)))


def test_a_non_finite_solver_output_is_refused_naming_case_and_column(monkeypatch, tmp_path):
    _poison(monkeypatch, "N_r", 1)
    cols = {k: np.full(3, v) for k, v in WING.items()}
    with pytest.raises(CaseError, match=r"row 1 \(id 11\): the solver's output 'N_r' is not finite \(nan\)"):
        solve({"id": np.array([10, 11, 12]), **cols}, config=SolverConfig(lattice=LatticeSettings(4, 8)))
    src, dst = tmp_path / "cases.csv", tmp_path / "out.csv"
    pacsv.write_csv(pa.table(cols), src)
    res = runner.invoke(app, ["solve", "-i", str(src), "-o", str(dst), *SMALL])
    one_line_error(res, "row 1", "'N_r' is not finite")
    assert not dst.exists()


def test_a_non_finite_solver_output_never_reaches_an_artifact(monkeypatch, tmp_path):
    """The pipeline path (generate through solver/batch.py), on the inline executor so the poison applies."""
    _poison(monkeypatch, "M_bend", 3)
    ws = tmp_path / "ws"
    res = runner.invoke(app, ["run", "generate", "-w", str(ws), "--preset", "smoke", "--set",
                              "execution.executor=inline"])
    one_line_error(res, "solver, chunk 0", "row 3 (id 3)", "'M_bend' is not finite")
    assert not list(ws.glob("artifacts/generate/*"))
    from wingopt.solver.batch import ChunkTask, solve_chunk

    x = np.array([[WING[c] for c in ("c_r", "alpha", "sweep", "b", "twist", "taper", "dihedral", "V")]] * 5)
    with pytest.raises(PipelineError, match=r"solver, chunk 7: row 3 \(id 103\)"):
        solve_chunk(ChunkTask(7, np.arange(100, 105), x, 4, 8, 5))


# ------------------------------------------------------------ 9: what is echoed

def test_printable_escapes_what_could_drive_the_terminal():
    assert printable("plain é 中 [/]") == "plain é 中 [/]"
    assert printable("a\x1b[2Jb\nc\td\r\x7f\x85\u202e\u200b") == "a\\x1b[2Jb\\nc\\td\\r\\x7f\\x85\\u202e\\u200b"
    assert printable(b"\x00".decode() + "\U000e0041") == "\\x00\\U000e0041"


def test_escape_sequences_in_a_csv_are_shown_escaped(tmp_path):
    src = tmp_path / "evil.csv"
    src.write_bytes(b"id,\x1b[2J\x1b]0;pwned\x07,\x1b[2J\x1b]0;pwned\x07\n1,2,3\n")
    one_line_error(runner.invoke(app, ["solve", "-i", str(src)]),
                   "duplicate column name(s): \\x1b[2J\\x1b]0;pwned\\x07")
    src.write_bytes(b"id,c_r\n\x1b[31m7,0.9\n")
    one_line_error(runner.invoke(app, ["solve", "-i", str(src)]), "missing input column(s)")


def test_a_binary_file_is_a_one_line_error_without_raw_bytes(tmp_path):
    src = tmp_path / "cases.csv"
    src.write_bytes(bytes(range(256)) * 4)
    one_line_error(runner.invoke(app, ["solve", "-i", str(src)]), str(src))
    src = tmp_path / "cases.parquet"
    src.write_bytes(b"PAR1\x1b[2J" + bytes(range(256)))
    one_line_error(runner.invoke(app, ["solve", "-i", str(src)]), "cannot be read")


def test_a_control_character_in_a_workspace_path_is_shown_escaped(tmp_path):
    ws = tmp_path / "a\x1b[31mb"
    res = runner.invoke(app, ["lock", "check", "-w", str(ws)])
    one_line_error(res, "a\\x1b[31mb")


def test_a_search_that_cannot_fit_is_refused_before_it_runs(monkeypatch):
    """Neighbour: ``search.log2_geometries`` (and the speeds) against the memory."""
    import wingopt.solver.memory as memory
    from wingopt.stages.search import check_memory

    settings = load_preset("paper", ["search.log2_geometries=20"]).search
    monkeypatch.setattr(memory, "available_bytes", lambda: 4 * 10**9)
    with pytest.raises(PipelineError, match=r"search: 3,145,728 operating points \(2\*\*search.log2_geometries = "
                                            r"2\*\*20 geometries x 3 speeds\) with 5 ensemble members need about"):
        check_memory(settings, 5)
    check_memory(load_preset("paper").search, 5)  # the paper's 2**14 fit easily
