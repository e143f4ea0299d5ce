"""Stage-by-stage profile of a whole study: wall time, CPU time and peak memory per stage.

Runs ``wingopt run <stage>`` for every stage in order, each in its own process under
``/usr/bin/time -v`` (when present), in a new, empty workspace, and samples the
resident memory of the stage's whole process tree (the main process and its solver
workers) every 0.2 s. Writes ``bench/results/profile-<preset>.json`` and prints a table.

    python bench/study_profile.py --preset paper --workspace /tmp/paper
    python bench/study_profile.py --preset quick --workspace /tmp/quick [--set execution.batch_size=4]

Memory is reported two ways: ``max_rss_mib`` is the largest single process (GNU time's
"Maximum resident set size"), ``tree_rss_mib`` the largest sampled sum over the tree,
which is what the machine must hold.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("generate", "ingest", "split", "train", "calibrate", "evaluate", "search", "freeze", "verify")


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def tree_rss_kib(pid: int) -> int:
    """Resident memory of ``pid`` and all its descendants [KiB]."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        total += _rss_kib(p)
        todo += _children(p)
    return total


class TreeSampler(threading.Thread):
    def __init__(self, pid: int, period: float = 0.2):
        super().__init__(daemon=True)
        self.pid, self.period, self.peak, self._halt = pid, period, 0, threading.Event()

    def run(self):
        while not self._halt.is_set():
            self.peak = max(self.peak, tree_rss_kib(self.pid))
            self._halt.wait(self.period)

    def stop(self):
        self._halt.set()
        self.join()


def _gnu_time(stderr: str) -> dict:
    keys = {"User time (seconds)": "user_s", "System time (seconds)": "sys_s",
            "Maximum resident set size (kbytes)": "max_rss_kib"}
    out = {}
    for line in stderr.splitlines():
        k, _, v = line.strip().partition(": ")
        if k in keys:
            out[keys[k]] = float(v)
    return out


def run_stage(stage: str, workspace: Path, preset: str, sets: list[str]) -> dict:
    cmd = [sys.executable, "-m", "wingopt", "run", stage, "--workspace", str(workspace), "--preset", preset]
    for s in sets:
        cmd += ["--set", s]
    if Path("/usr/bin/time").exists():
        cmd = ["/usr/bin/time", "-v", *cmd]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sampler = TreeSampler(proc.pid)
    sampler.start()
    out, err = proc.communicate()
    sampler.stop()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(f"{stage} failed (exit {proc.returncode}):\n{out[-2000:]}\n{err[-2000:]}")
    row = {"stage": stage, "wall_s": round(wall, 2), "tree_rss_mib": round(sampler.peak / 1024, 1)}
    g = _gnu_time(err)
    if g:
        row.update(user_s=g["user_s"], sys_s=g["sys_s"], max_rss_mib=round(g["max_rss_kib"] / 1024, 1))
    m = re.search(r"done in ([0-9.]+) s", out + err)
    if m:
        row["stage_s"] = float(m.group(1))
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--workspace", type=Path, required=True)
    ap.add_argument("--stages", nargs="*", default=list(STAGES))
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    a.workspace = a.workspace.resolve()
    unknown = [s for s in a.stages if s not in STAGES]
    if not a.stages or unknown:
        sys.exit(f"--stages: give stages from {', '.join(STAGES)} (got {' '.join(a.stages) or 'none'})")
    if a.workspace.exists() and any(a.workspace.iterdir()):
        sys.exit(f"workspace {a.workspace} is not empty: a profile starts from nothing (remove it or name another)")
    rows = []
    t0 = time.perf_counter()
    for stage in a.stages:
        row = run_stage(stage, a.workspace, a.preset, a.sets)
        rows.append(row)
        print(json.dumps(row), flush=True)
    total = time.perf_counter() - t0
    gen = a.workspace / "artifacts/generate/metrics.json"
    timing = json.loads(gen.read_text()).get("timing", {}) if gen.exists() else {}
    result = {
        "preset": a.preset, "sets": a.sets, "workspace": str(a.workspace),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.processor()},
        "stages": rows, "total_wall_s": round(total, 1),
        "generate_cases_per_second": timing.get("cases_per_second"),
        "peak_tree_rss_mib": max(r["tree_rss_mib"] for r in rows),
    }
    out = a.out or ROOT / "bench/results" / f"profile-{a.preset}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print("\n| stage | wall [s] | CPU user+sys [s] | peak RSS, tree [MiB] | largest process [MiB] |")
    print("|---|---:|---:|---:|---:|")
    for r in rows:
        cpu = r.get("user_s", 0) + r.get("sys_s", 0)
        print(f"| {r['stage']} | {r['wall_s']:.1f} | {cpu:.1f} | {r['tree_rss_mib']:.0f} | {r.get('max_rss_mib', float('nan')):.0f} |")
    print(f"| **total** | {total:.1f} | | {result['peak_tree_rss_mib']:.0f} | |")
    print(f"generate: {result['generate_cases_per_second']} cases/s; written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
