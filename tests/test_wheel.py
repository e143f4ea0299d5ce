"""wingopt installs and runs as a wheel (issue 19): the stage definitions and presets are
package data, so a non-editable install has everything ``wingopt run`` needs.

The module fixture builds a wheel from this checkout (``pip wheel --no-deps
--no-build-isolation --no-index``: nothing is downloaded), installs it with ``pip install
--no-deps`` into a fresh virtual environment, and the tests run that environment's
``wingopt`` console script from an unrelated temporary directory. The installed
dependencies are reused through a ``.pth`` file in the new environment that lists the
*running* interpreter's site-packages folders: that works whether the tests run inside a
virtual environment or outside one (``--system-site-packages`` would see the base
interpreter's folders, not an active venv's: issue 28). A plain folder line in a ``.pth``
adds the folder to ``sys.path`` without running the ``.pth`` files inside it, so the
running environment's editable install of wingopt is not activated in the new one.

The build runs on a copy of ``pyproject.toml``, ``README.md`` and ``wingopt/`` (setuptools
writes ``build/`` and ``*.egg-info`` next to the sources; the copy keeps them out of the
working tree). The editable install of wingopt in the system site-packages is a
meta-path finder that comes after the normal path search, so the venv's own
site-packages wins; the tests check that (``wingopt.__file__``) rather than assume it,
and an audit hook in the venv records every stage-definition file the real console-script
run opens: all of them must be the installed package's, none the repository's.
"""

import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]

#: A .pth line (run by `site` at start-up of every venv process, workers included) that
#: appends each opened path containing "stagedefs" to $WINGOPT_TEST_OPEN_LOG.
AUDIT_PTH = ('import os, sys; _p = os.environ.get("WINGOPT_TEST_OPEN_LOG"); '
             '_p and sys.addaudithook(lambda ev, args, _p=_p: ev == "open" and isinstance(args[0], (str, os.PathLike)) '
             'and "stagedefs" in os.fspath(args[0]) and open(_p, "a").write(os.fspath(args[0]) + "\\n"))\n')


def _run(argv, cwd, env, timeout=600):
    res = subprocess.run([str(a) for a in argv], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{' '.join(map(str, argv))} exited {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res


def _seed_numba_cache(checkout: Path, installed: Path) -> None:
    """Copy the checkout's numba cache (the compiled solver kernels, ``__pycache__/*.nb[ic]``)
    next to each installed module whose source is byte-identical, and give that source the
    checkout's modification time: numba keys its cache on the source's (mtime, size) and
    the function's bytecode, so the fresh install reuses the kernels instead of compiling
    them again in every worker (about 25 s of CPU on 2 cores). Where the checkout has no
    cache, or the sources differ, nothing is copied and numba compiles as usual."""
    for index in checkout.rglob("__pycache__/*.nbi"):
        src = index.parent.parent / (index.name.split(".", 1)[0] + ".py")
        dst = installed / src.relative_to(checkout)
        if not (src.is_file() and dst.is_file()) or src.read_bytes() != dst.read_bytes():
            continue
        cache = dst.parent / "__pycache__"
        cache.mkdir(exist_ok=True)
        for f in index.parent.glob(index.name.rsplit(".", 1)[0] + "*.nb[ic]"):
            shutil.copy2(f, cache / f.name)
        st = src.stat()
        os.utime(dst, ns=(st.st_atime_ns, st.st_mtime_ns))


def running_site_packages() -> list[str]:
    """The site-packages folders of the interpreter running the tests (a venv's own when
    the tests run in one), where the dependencies are installed."""
    import site
    import sysconfig

    folders = [*site.getsitepackages(), sysconfig.get_path("purelib"), sysconfig.get_path("platlib")]
    return list(dict.fromkeys(f for f in folders if Path(f).is_dir()))


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv, env, work dir, wheel path, the venv's site-packages) with the wheel installed."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "wingopt", src / "wingopt", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info"))
    dist = base / "dist"
    # no repo on sys.path, no user site, no stage-definition override, nothing fetched
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "WINGOPT_STAGES", "VIRTUAL_ENV")}
    env.update(PYTHONNOUSERSITE="1", PIP_NO_INDEX="1", PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
          "-w", dist, src], cwd=base, env=env)
    wheels = list(dist.glob("wingopt-*.whl"))
    assert len(wheels) == 1, wheels
    venv = base / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=base, env=env)
    py = venv / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], cwd=base, env=env)
                .stdout.strip())
    (site / "_wingopt_test_running_env.pth").write_text("".join(f"{p}\n" for p in running_site_packages()))
    # the running environment's pip, run by the venv's interpreter, installs into the venv
    _run([py, "-m", "pip", "install", "--no-deps", "--no-index", "--ignore-installed", "-q", wheels[0]],
         cwd=base, env=env)
    (site / "_wingopt_test_open_log.pth").write_text(AUDIT_PTH)
    _seed_numba_cache(ROOT / "wingopt", site / "wingopt")
    work = base / "elsewhere"  # unrelated to the repository
    work.mkdir()
    env = {**env, "VIRTUAL_ENV": str(venv), "PATH": f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"}
    return venv, env, work, wheels[0], site


def test_the_wheel_holds_the_stage_definitions_and_presets(installed):
    *_, wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("stages.toml", "presets/smoke.toml", "presets/quick.toml", "presets/paper.toml"):
        assert f"wingopt/stagedefs/{f}" in names, f
    assert not any(n.startswith(("tests/", "stages/", "bench/")) for n in names)


def test_the_venv_imports_the_installed_package_not_the_checkout(installed):
    venv, env, work, _, site = installed
    probe = ("import json, wingopt, importlib.metadata as md; from wingopt.pipeline.definitions import stages_dir; "
             "print(json.dumps([wingopt.__file__, str(stages_dir()), str(md.distribution('wingopt').locate_file(''))]))")
    module, stages, dist = json.loads(_run([venv / "bin/python", "-c", probe], cwd=work, env=env).stdout)
    for path in (module, stages, dist):
        assert Path(path).resolve().is_relative_to(site.resolve()), path
        assert not Path(path).resolve().is_relative_to(ROOT), path


def test_run_all_smoke_from_the_wheel(installed):
    """The venv's console script runs the whole smoke study from an unrelated folder; the
    lock lists every stage, and every definition file it opened is the installed one."""
    venv, env, work, _, site = installed
    log = work / "opened.log"
    ws = work / "ws"
    res = _run([venv / "bin/wingopt", "run", "all", "--preset", "smoke", "--workspace", ws], cwd=work,
               env={**env, "WINGOPT_TEST_OPEN_LOG": str(log)})
    installed_defs = site / "wingopt" / "stagedefs"
    names = [s["name"] for s in tomllib.loads((installed_defs / "stages.toml").read_text())["stage"]]
    lock = json.loads((ws / "wingopt.lock").read_text())
    assert sorted(lock["stages"]) == sorted(names), res.stdout
    opened = {Path(p).resolve() for p in log.read_text().split()}
    assert (installed_defs / "stages.toml").resolve() in opened
    assert (installed_defs / "presets" / "smoke.toml").resolve() in opened
    assert all(p.is_relative_to(installed_defs.resolve()) for p in opened), opened
    check = _run([venv / "bin/wingopt", "lock", "check", "--workspace", ws], cwd=work, env=env)
    assert "lock check passed" in check.stdout


def test_a_preset_file_from_the_wheel(installed):
    """``--preset path/to/my.toml``: a user's file, outside the package, overrides the
    defaults like a shipped preset; the study records its absolute path."""
    venv, env, work, _, _ = installed
    mine = work / "presets" / "my.toml"
    mine.parent.mkdir()
    mine.write_text('description = "a user preset"\n[study]\nn_cases = 300\n'
                    "[solver]\nn_chord = 4\nn_span = 6\n[execution]\nexecutor = \"inline\"\n")
    ws = work / "ws-mine"
    _run([venv / "bin/wingopt", "run", "generate", "--preset", "presets/my.toml", "--workspace", ws], cwd=work,
         env=env)
    lock = json.loads((ws / "wingopt.lock").read_text())
    assert "generate" in lock["stages"]
    study = json.loads((ws / "study.json").read_text())
    assert study["preset"] == str(mine.resolve())
    rows = _run([venv / "bin/python", "-c", f"import pyarrow.parquet as pq; "
                 f"print(pq.read_metadata('{ws}/artifacts/generate/aero.parquet').num_rows)"], cwd=work, env=env)
    assert int(rows.stdout) == 300
    # a missing preset file is a one-line error, not a traceback
    res = subprocess.run([venv / "bin/wingopt", "run", "generate", "--preset", "nope/none.toml", "--workspace",
                          work / "ws-none"], cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "preset file" in res.stderr and "Traceback" not in res.stderr, res.stderr
