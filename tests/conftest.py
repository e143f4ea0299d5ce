import os
import shutil
from contextlib import chdir
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from wingopt.cli.main import app

from wingopt.conventions import BOUNDS, INPUT_COLUMNS
from wingopt.solver import LatticeSettings, SolverConfig, WingBatch

#: Fixtures that run a whole study: a test that uses one (directly or through another
#: fixture) is marked ``integration``, so ``make test-fast`` (``-m "not slow and not
#: integration"``) leaves it out.
STUDY_FIXTURES = {"smoke", "smoke_opt", "smoke_upstream"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if STUDY_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.integration)


#: The suite solves in-process: a test must not leave a warm solver process behind
#: (tests/test_warm_solver.py turns it on, in a private folder, and stops it).
os.environ["WINGOPT_WARM_SOLVER"] = "0"


def random_cases(n: int, seed: int) -> dict[str, np.ndarray]:
    """n cases drawn uniformly from the design box of paper Table 1 (table units)."""
    rng = np.random.default_rng(seed)
    return {c: rng.uniform(*BOUNDS[c], size=n) for c in INPUT_COLUMNS}


def random_wings(n: int, seed: int) -> WingBatch:
    return WingBatch.from_degrees(**random_cases(n, seed))


@pytest.fixture(scope="session")
def small_config():
    """A coarse lattice for property tests (properties hold at any resolution)."""
    return SolverConfig(lattice=LatticeSettings(n_chord=6, n_span=10))


def invoke(*args):
    """The CLI, in-process; every argument is passed as text."""
    return CliRunner().invoke(app, [str(a) for a in args])


#: The stages a smoke, smoke-opt and smoke-acq study share (the presets differ only in
#: ``[search]``): run once, then each study continues from a copy.
SHARED_UPSTREAM = ("generate", "ingest", "split", "train", "calibrate")


@pytest.fixture(scope="session")
def smoke_upstream(tmp_path_factory) -> Path:
    """A smoke study through ``calibrate`` (``run all --until calibrate``), which the smoke,
    smoke-opt and smoke-acq studies continue from copies of (read-only)."""
    base = tmp_path_factory.mktemp("smoke-upstream")
    with chdir(base):
        res = invoke("run", "all", "--workspace", "ws", "--preset", "smoke", "--until", SHARED_UPSTREAM[-1])
    assert res.exit_code == 0, res.output
    return base / "ws"


def continued_study(upstream: Path, folder: Path, preset: str, relative: bool = False) -> Path:
    """A whole study of ``preset`` (``run all``) in ``folder/ws``, continued from a copy of
    ``upstream``: the shared stages must be up to date there (their settings are the
    same), so only the rest runs. ``relative``: run from ``folder`` with ``-w ws``."""
    ws = folder / "ws"
    shutil.copytree(upstream, ws)
    with chdir(folder):
        res = invoke("run", "all", "--workspace", "ws" if relative else ws, "--preset", preset)
    assert res.exit_code == 0, res.output
    reran = [s for s in SHARED_UPSTREAM if f"{s}: up to date" not in res.output]
    assert not reran, f"{preset} reran the shared stages {reran}: {res.output}"
    return ws


@pytest.fixture(scope="session")
def smoke(smoke_upstream, tmp_path_factory) -> Path:
    """One smoke-preset study (``run all``), shared read-only by every test that needs it.
    It is run as a new user would, with a relative workspace (``-w ws``) from its folder
    (issue 28: a relative workspace was nested in itself and every test used absolute
    paths); its first stages were run the same way (``smoke_upstream``)."""
    return continued_study(smoke_upstream, tmp_path_factory.mktemp("smoke"), "smoke", relative=True)


def run_study(tmp_path_factory, preset: str) -> Path:
    """A whole study (``run all``) of a shipped preset in a fresh folder; its workspace."""
    ws = tmp_path_factory.mktemp(preset) / "ws"
    res = invoke("run", "all", "--workspace", ws, "--preset", preset)
    assert res.exit_code == 0, res.output
    return ws


def require_or_skip(modules: tuple[str, ...], what: str) -> None:
    """Import ``modules`` or skip the test module with the reason; where CI sets
    ``WINGOPT_REQUIRE_AEROSANDBOX=1`` a missing or broken one fails the suite instead."""
    import importlib
    import os

    for name in modules:
        if os.environ.get("WINGOPT_REQUIRE_AEROSANDBOX") == "1":
            try:
                importlib.import_module(name)
            except Exception as exc:
                pytest.fail(f"WINGOPT_REQUIRE_AEROSANDBOX=1 but {name} cannot be imported ({exc!r}): install it "
                            "with `pip install -e .[dev]`", pytrace=False)
        else:
            pytest.importorskip(name, reason=f"{name} is not installed (pip install -e .[dev]): {what} did not run")


@pytest.fixture(scope="session")
def smoke_opt(smoke_upstream, tmp_path_factory) -> Path:
    """One smoke-opt study (``run all``: the smoke preset with the certified NSGA-II
    search), shared read-only by every test that needs it; continued from the smoke
    study's shared stages."""
    return continued_study(smoke_upstream, tmp_path_factory.mktemp("smoke-opt"), "smoke-opt")


@pytest.fixture
def copy(smoke, tmp_path) -> Path:
    """A private copy of the smoke study that a test may change."""
    ws = tmp_path / "ws"
    shutil.copytree(smoke, ws)
    return ws


def stage_hashes(ws: Path, stage: str) -> dict[str, str]:
    """Content hash of every output of ``stage`` as the workspace's lock records it."""
    import json

    lock = json.loads((ws / "wingopt.lock").read_text())
    return {o["artifact"]: o["content_hash"] for o in lock["stages"][stage]["outs"]}


def drop_lock_entries(ws: Path, *names: str) -> None:
    """Remove stages' lock entries only (their files and ledger entries stay)."""
    from wingopt.pipeline import lockfile as lf

    lock = lf.load(ws)
    lf.save(ws, lf.Lock(stages={k: v for k, v in lock.stages.items() if k not in names}))


def drop_stages(ws: Path, *names: str) -> None:
    """Remove stages' lock entries, artifacts and unseal-ledger entries, as if they had
    never run."""
    import json

    from wingopt.pipeline.runner import UNSEAL_LEDGER

    drop_lock_entries(ws, *names)
    for name in names:
        shutil.rmtree(ws / "artifacts" / name, ignore_errors=True)
    ledger = ws / UNSEAL_LEDGER
    if ledger.is_file():
        kept = [e for e in json.loads(ledger.read_text())["unsealed"] if e["stage"] not in names]
        ledger.write_text(json.dumps({"unsealed": kept})) if kept else ledger.unlink()


#: The stages of the smoke study after ``evaluate``, and after ``train``.
AFTER_EVALUATE = ("search", "freeze", "verify")
AFTER_TRAIN = ("calibrate", "evaluate", *AFTER_EVALUATE)


@pytest.fixture
def trained(copy) -> Path:
    """A private copy of the smoke study before any test label was read (through
    ``train``): upstream stages may still be re-run in it."""
    drop_stages(copy, *AFTER_TRAIN)
    return copy


@pytest.fixture
def calibrated(copy) -> Path:
    """A private copy of the smoke study through ``calibrate``, before ``evaluate`` has
    read the test labels."""
    drop_stages(copy, "evaluate", *AFTER_EVALUATE)
    return copy


@pytest.fixture
def evaluated(copy) -> Path:
    """A private copy of the smoke study through ``evaluate``, before the search."""
    drop_stages(copy, *AFTER_EVALUATE)
    return copy


@pytest.fixture
def searched(copy) -> Path:
    """A private copy of the smoke study through ``search``, before anything is frozen."""
    drop_stages(copy, "freeze", "verify")
    return copy


@pytest.fixture
def frozen(copy) -> Path:
    """A private copy of the smoke study through ``freeze``, before verification."""
    drop_stages(copy, "verify")
    return copy


def write_source(folder: Path, tables: dict, fmt: str = "parquet") -> Path:
    """An external-source folder (one ``<name>.parquet`` or ``.csv`` per table, without the
    tables' embedded metadata, as another solver would write it) for ``ingest.source``."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    folder.mkdir()
    for n, t in tables.items():
        t = t.replace_schema_metadata(None)
        pacsv.write_csv(t, folder / f"{n}.csv") if fmt == "csv" else pq.write_table(t, folder / f"{n}.parquet")
    return folder

