"""CLI start-up time: `wingopt --help`, `wingopt --version` and a one-wing `wingopt solve`.

Each command runs ``--repeat`` times (default 5) as a fresh process of the installed
console script (the ``wingopt`` next to this interpreter, not a pyenv/conda shim, whose
own start-up is not wingopt's), from a temporary directory; prints the minimum and the
median wall time, and the ten slowest imports of ``import wingopt.cli.main``
(``python -X importtime``). The one-wing solve is timed three ways, each run on another
wing (alpha steps by 0.01 deg, so nothing can be answered from a cache):

* ``solve (warm)``: through the warm solver process (:mod:`wingopt.cli.warm`) once it runs;
* ``solve (first call)``: no server running, so the call starts one and waits for it;
* ``solve --no-warm``: the whole solver loaded in the calling process (numba's kernel
  cache on disk is warm).

Targets: `--help` and `--version` under 0.5 s; a warm one-wing solve at most 0.5 s.
The benchmark uses a private socket folder and stops its server at the end. Writes
bench/results/cli_startup.json. This is a benchmark, not a test: the start-up guarantee
that is tested is which modules load (tests/test_startup_imports.py, tests/test_warm_solver.py).

    python bench/cli_startup.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one_wing(i: int) -> list[str]:
    """The i-th benchmark wing (alpha 3 + 0.01 i deg), so that no two runs ask the same case."""
    return ["solve", "--c-r", "0.9", "--b", "7", "--taper", "0.45", "--sweep", "2", "--twist", "2",
            "--dihedral", "3", "--alpha", f"{3 + 0.01 * i:.2f}", "--V", "45"]


SOLVE = one_wing(0)


def console_script() -> list[str]:
    """The wingopt console script of this interpreter's environment, else ``python -m wingopt``."""
    for folder in (Path(sys.executable).parent, Path(sysconfig.get_path("scripts"))):
        if (folder / "wingopt").is_file():
            return [str(folder / "wingopt")]
    found = shutil.which("wingopt")
    return [found] if found else [sys.executable, "-m", "wingopt"]


def timed(argv: list[str], cwd: str, env: dict | None = None) -> float:
    t0 = time.perf_counter()
    res = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t0
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({res.returncode}):\n{res.stderr}")
    return dt


def slowest_imports(cwd: str, n: int = 11) -> list[tuple[str, float]]:
    res = subprocess.run([sys.executable, "-X", "importtime", "-c", "import wingopt.cli.main"],
                         cwd=cwd, capture_output=True, text=True, check=True)
    rows = []
    for line in res.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            _, cumulative, name = line.split("|")
            try:
                rows.append((name.strip(), int(cumulative) / 1e6))
            except ValueError:  # the header line
                continue
    return sorted(rows, key=lambda r: -r[1])[:n]


def stop_servers(run: str) -> None:
    """End the warm solvers of the private folder ``run`` (each exits once its socket is gone)."""
    for sock in Path(run).glob("wingopt-*/solve-*.sock"):
        sock.unlink()
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and subprocess.run(["pgrep", "-f", f"wingopt.cli.warm {run}"],
                                                           capture_output=True).returncode == 0:
        time.sleep(0.1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    exe = console_script()
    results = {}

    def record(label, times):
        results[label] = {"min_s": min(times), "median_s": statistics.median(times), "runs": times}

    with tempfile.TemporaryDirectory(dir="/tmp") as cwd, tempfile.TemporaryDirectory(dir="/tmp") as run:
        env = {**os.environ, "XDG_RUNTIME_DIR": run, "WINGOPT_WARM_SOLVER": "1"}
        timed(exe + ["--version"], cwd, env)  # warm the file cache and numba's kernel cache once
        timed(exe + SOLVE + ["--no-warm"], cwd, env)
        record("--help", [timed(exe + ["--help"], cwd, env) for _ in range(a.repeat)])
        record("--version", [timed(exe + ["--version"], cwd, env) for _ in range(a.repeat)])
        first = []
        for i in range(a.repeat):
            stop_servers(run)
            first.append(timed(exe + one_wing(100 + i), cwd, env))
        record("solve (first call)", first)
        record("solve (warm)", [timed(exe + one_wing(200 + i), cwd, env) for i in range(a.repeat)])
        record("solve --no-warm", [timed(exe + one_wing(300 + i) + ["--no-warm"], cwd, env)
                                   for i in range(a.repeat)])
        stop_servers(run)
        imports = slowest_imports(cwd)
    print(f"wingopt start-up ({' '.join(exe)}, {a.repeat} runs each, {os.cpu_count()} CPUs)")
    print(f"{'command':<20}{'min [s]':>10}{'median [s]':>12}")
    for label, r in results.items():
        print(f"{label:<20}{r['min_s']:>10.3f}{r['median_s']:>12.3f}")
    total = next((sec for name, sec in imports if name == "wingopt.cli.main"), float("nan"))
    print(f"\nimport wingopt.cli.main: {total:.3f} s cumulative; slowest imports (cumulative s):")
    for name, sec in imports:
        if name == "wingopt.cli.main":
            continue
        print(f"  {sec:7.3f}  {name}")
    target = 0.5
    ok = all(results[k]["median_s"] < target for k in ("--help", "--version"))
    warm_ok = results["solve (warm)"]["median_s"] <= target
    print(f"\n--help and --version median under {target} s: {'yes' if ok else 'NO'}")
    print(f"warm one-wing solve median at most {target} s: {'yes' if warm_ok else 'NO'}")
    path = ROOT / "bench" / "results" / "cli_startup.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"command": exe, "repeat": a.repeat, "cpus": os.cpu_count(),
                                "python": platform.python_version(), "machine": platform.machine(),
                                "results": results, "import_cli_main_s": total,
                                "slowest_imports": imports, "target_s": target, "under_target": ok,
                                "warm_solve_under_target": warm_ok},
                               indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
