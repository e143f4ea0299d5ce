"""The CLI starts without loading the heavy libraries: ``wingopt --help`` and
``wingopt --version`` must not pay for torch, scipy, numba, matplotlib or lightgbm
(each is imported by the command that uses it). Checked on ``sys.modules`` in a fresh
interpreter, which is robust where a timing test is not; ``bench/cli_startup.py`` times it.
"""

import json
import subprocess
import sys

import pytest

#: imported only by the commands that need them, never at start-up
HEAVY = ("torch", "scipy", "scipy.stats", "numba", "matplotlib", "lightgbm", "wingopt.solver.vlm", "wingopt.solver.influence",
         "wingopt.surrogate", "wingopt.report")


def _loaded_after(code: str) -> list[str]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    loaded = set(json.loads(res.stdout.strip().splitlines()[-1]))
    return sorted(m for m in HEAVY if m in loaded)


def test_importing_the_cli_loads_no_heavy_library():
    assert _loaded_after("import wingopt.cli.main") == []


@pytest.mark.parametrize("argv", [["--help"], ["--version"]])
def test_help_and_version_load_no_heavy_library(argv):
    code = ("import sys\nfrom wingopt.cli.main import app\n"
            f"sys.argv = ['wingopt', *{argv!r}]\n"
            "try:\n    app()\nexcept SystemExit as e:\n    assert e.code in (0, None), e.code\n")
    assert _loaded_after(code) == []


def test_lazy_package_exports_all_resolve():
    """``wingopt.solver`` and ``wingopt.pipeline`` re-export their names lazily; every
    name in ``__all__`` must still resolve (a renamed or moved name fails here)."""
    import wingopt.pipeline
    import wingopt.solver

    for pkg in (wingopt.solver, wingopt.pipeline):
        for name in pkg.__all__:
            assert getattr(pkg, name) is not None, f"{pkg.__name__}.{name}"
        with pytest.raises(AttributeError):
            pkg.no_such_name


def test_importing_the_packages_loads_no_heavy_library():
    assert _loaded_after("import wingopt, wingopt.solver, wingopt.pipeline") == []
