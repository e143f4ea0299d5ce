"""The warm solver process of `wingopt solve` (wingopt/cli/warm.py): same numbers as the
in-process solve, a client that loads no numerics, one-line errors, and a server that ends
by itself. Each test module run gets its own socket folder and stops its servers."""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from wingopt.cli import warm

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

WING = {"c_r": 0.9, "alpha": 3.0, "sweep": 2.0, "b": 7.0, "twist": 2.0, "taper": 0.45, "dihedral": 3.0, "V": 45.0}
SMALL = ["--n-chord", "4", "--n-span", "8"]


def flags(**change) -> list[str]:
    case = {**WING, **change}
    return [x for k, v in case.items() for x in ("--" + k.replace("_", "-"), repr(v))]


def servers(run: Path) -> list[int]:
    res = subprocess.run(["pgrep", "-f", f"wingopt.cli.warm {run}"], capture_output=True, text=True)
    return [int(p) for p in res.stdout.split()]


def wait_until(condition, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


@pytest.fixture(scope="module")
def run_dir():
    """A short private XDG_RUNTIME_DIR (socket paths are limited to ~100 bytes)."""
    with tempfile.TemporaryDirectory(dir="/tmp", prefix="wo") as run:
        yield Path(run)
        for sock in Path(run).glob("wingopt-*/solve-*.sock"):
            sock.unlink()
        assert wait_until(lambda: not servers(Path(run))), "a warm solver outlived its socket"


def cli(run: Path, *args, keepalive: float = 60.0, env_extra=None) -> subprocess.CompletedProcess:
    env = {**os.environ, "XDG_RUNTIME_DIR": str(run), "WINGOPT_WARM_SOLVER": "1",
           "WINGOPT_WARM_SECONDS": str(keepalive), "COLUMNS": "120", **(env_extra or {})}
    return subprocess.run([sys.executable, "-m", "wingopt", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=300)


def test_warm_and_cold_solves_print_the_same_table(run_dir):
    first = cli(run_dir, "solve", *flags(), *SMALL)
    assert first.returncode == 0, first.stderr
    assert len(servers(run_dir)) == 1, "the first call starts one server"
    warm_out = cli(run_dir, "solve", *flags(), *SMALL)
    cold = cli(run_dir, "solve", *flags(), *SMALL, "--no-warm")
    assert warm_out.returncode == cold.returncode == 0, warm_out.stderr + cold.stderr
    assert warm_out.stdout == cold.stdout == first.stdout
    assert "N_r" in warm_out.stdout and "M_bend" in warm_out.stdout
    assert len(servers(run_dir)) == 1, "later calls reuse the server"


def test_warm_answer_is_bit_identical_to_the_in_process_solve(run_dir, monkeypatch):
    import pyarrow as pa

    from wingopt.solver import LatticeSettings, SolverConfig, solve

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(run_dir))
    case = {**WING, "alpha": 4.123456789012345, "twist": 1.5}
    reply = warm.solve_warm(case, 4, 8, check_bounds=True)
    assert reply is not None and reply["ok"], reply
    here = solve(pa.table({k: [v] for k, v in case.items()}),
                 config=SolverConfig(lattice=LatticeSettings(n_chord=4, n_span=8)))
    from wingopt.conventions import INPUT_COLUMNS, OUTPUT_COLUMNS

    got = {name: values for name, _, values in reply["rows"]}
    assert list(got) == [c for c in INPUT_COLUMNS + OUTPUT_COLUMNS if c in here.column_names]
    assert len(got) >= 20
    for name, values in got.items():
        assert values == here.column(name).to_pylist(), name  # exact, not approximate


def test_warm_client_loads_no_numerics(run_dir):
    assert cli(run_dir, "solve", *flags(), *SMALL).returncode == 0  # the server runs
    code = ("import sys\nfrom wingopt.cli.main import app\n"
            f"try:\n    app({['solve', *flags(alpha=2.5), *SMALL]!r}, standalone_mode=False)\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numpy', 'pyarrow', 'numba', 'scipy', 'torch') if m in sys.modules))")
    env = {**os.environ, "XDG_RUNTIME_DIR": str(run_dir), "WINGOPT_WARM_SOLVER": "1"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "[]"
    assert "case 0" in res.stdout


@pytest.mark.parametrize("change, message", [({"b": 30.0}, "outside"), ({"taper": 5.0}, "outside")])
def test_a_refused_wing_is_the_same_one_line_error_warm_and_cold(run_dir, change, message):
    warm_res = cli(run_dir, "solve", *flags(**change), *SMALL)
    cold_res = cli(run_dir, "solve", *flags(**change), *SMALL, "--no-warm")
    assert warm_res.returncode == cold_res.returncode == 2
    assert warm_res.stderr == cold_res.stderr
    assert len(warm_res.stderr.strip().splitlines()) == 1 and message in warm_res.stderr


def test_outside_the_box_with_the_flag_is_solved_warm(run_dir):
    args = ["solve", *flags(b=12.0, V=100.0), *SMALL, "--allow-outside-bounds"]
    warm_res, cold_res = cli(run_dir, *args), cli(run_dir, *args, "--no-warm")
    assert warm_res.returncode == cold_res.returncode == 0
    assert warm_res.stdout == cold_res.stdout


def test_server_ends_when_idle_and_removes_its_socket():
    with tempfile.TemporaryDirectory(dir="/tmp", prefix="wo") as run:
        run = Path(run)
        assert cli(run, "solve", *flags(), *SMALL, keepalive=1.0).returncode == 0
        socks = list(run.glob("wingopt-*/solve-*.sock"))
        assert len(socks) == 1
        assert wait_until(lambda: not servers(run), 30), "an idle server did not end"
        assert not socks[0].exists()


def test_server_ends_when_its_socket_is_removed():
    with tempfile.TemporaryDirectory(dir="/tmp", prefix="wo") as run:
        run = Path(run)
        assert cli(run, "solve", *flags(), *SMALL).returncode == 0
        assert servers(run)
        next(run.glob("wingopt-*/solve-*.sock")).unlink()
        assert wait_until(lambda: not servers(run), 30)


def test_a_folder_others_can_enter_is_not_used(tmp_path):
    with tempfile.TemporaryDirectory(dir="/tmp", prefix="wo") as run:
        run = Path(run)
        folder = run / f"wingopt-{os.getuid()}"
        folder.mkdir(mode=0o755)
        folder.chmod(0o755)
        res = cli(run, "solve", *flags(), *SMALL, env_extra={"TMPDIR": str(run)})
        assert res.returncode == 0 and "case 0" in res.stdout  # solved in-process
        assert not list(folder.iterdir()) and not servers(run)


def test_switched_off_by_the_environment(tmp_path):
    with tempfile.TemporaryDirectory(dir="/tmp", prefix="wo") as run:
        run = Path(run)
        res = cli(run, "solve", *flags(), *SMALL, env_extra={"WINGOPT_WARM_SOLVER": "0"})
        assert res.returncode == 0 and "case 0" in res.stdout
        assert not list(run.iterdir()) and not servers(run)


def test_a_bad_request_does_not_end_the_server(run_dir):
    assert cli(run_dir, "solve", *flags(), *SMALL).returncode == 0
    path = next(run_dir.glob("wingopt-*/solve-*.sock"))
    reply = warm._ask(path, {"case": {"c_r": "x"}}, 30)
    assert reply["ok"] is None and "error" in reply and warm._usable(reply) is None
    assert warm._ask(path, {"ping": True}, 30) == {"ok": True, "pong": True}
    assert json.loads(json.dumps(reply))  # a plain JSON answer
