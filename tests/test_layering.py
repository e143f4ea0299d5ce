"""The package's layering: the domain never imports the pipeline, the stage definitions
load no domain module, and no two modules import each other (directly or round a loop).

Import graph: every ``import``/``from ... import`` at module level (inside ``if``/``try``
blocks and classes too, ``if TYPE_CHECKING:`` included), except the lazy re-export stubs
under ``if TYPE_CHECKING:`` in a package ``__init__`` (they only inform type checkers; at
run time the package imports nothing). Imports inside functions are deferred on purpose
and are not edges; the domain rule below counts them too.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = ("solver", "surrogate", "calibration", "search")


def modules(package: Path) -> dict[str, Path]:
    out = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(package.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imported(path: Path, known: dict, module_level: bool = True) -> set[str]:
    """The modules of ``known`` that ``path`` imports."""
    found: set[str] = set()

    def visit(nodes):
        for n in nodes:
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if not module_level:
                    visit(n.body)
                continue
            if isinstance(n, ast.If) and path.name == "__init__.py" and "TYPE_CHECKING" in ast.unparse(n.test):
                continue
            if isinstance(n, ast.Import):
                found.update(a.name for a in n.names if a.name in known)
            elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                subs = [f"{n.module}.{a.name}" for a in n.names if f"{n.module}.{a.name}" in known]
                found.update(subs)
                if len(subs) < len(n.names) and n.module in known:
                    found.add(n.module)
            for field in ("body", "orelse", "handlers", "finalbody"):
                visit(getattr(n, field, []))

    visit(ast.parse(path.read_text(encoding="utf-8")).body)
    return found


def cycles(package: Path) -> list[list[str]]:
    """The import cycles (strongly connected components of two or more modules)."""
    known = modules(package)
    # a submodule importing its own package is how Python imports it, not a dependency
    graph = {m: {w for w in imported(p, known) if w != m and not m.startswith(w + ".")} for m, p in known.items()}
    index, low, stack, on, found = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return found


def test_no_import_cycle_in_wingopt():
    assert cycles(ROOT / "wingopt") == []


def test_the_cycle_finder_finds_a_cycle(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg import b\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.c import X\n")
    (pkg / "c.py").write_text("import pkg.a\n\ndef f():\n    import pkg.b\n")
    (pkg / "d.py").write_text("def g():\n    from pkg import a\n")  # deferred: no edge
    assert cycles(pkg) == [["pkg.a", "pkg.b", "pkg.c"]]


@pytest.mark.parametrize("domain", DOMAIN)
def test_the_domain_never_imports_the_pipeline(domain):
    known = modules(ROOT / "wingopt")
    offenders = {}
    for path in sorted((ROOT / "wingopt" / domain).rglob("*.py")):
        bad = sorted(m for m in imported(path, known, module_level=False)
                     if m == "wingopt.pipeline" or m.startswith("wingopt.pipeline."))
        if bad:
            offenders[str(path.relative_to(ROOT))] = bad
    assert offenders == {}


def test_the_stage_definitions_load_no_domain_module():
    code = ("import sys, wingopt.pipeline.definitions as d; d.load_definitions(); "
            "print(sorted(m for m in sys.modules if m.split('.')[:2] in "
            f"[['wingopt', p] for p in {list(DOMAIN)!r}]))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert res.stdout.strip() == "[]"
