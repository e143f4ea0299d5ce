"""Commit a finished study's auditable record into ``lockfiles/``: its lock, every stage's
metrics, and the artifact tables its report reads that are small enough for git.

    python bench/commit_study.py WORKSPACE lockfiles/seed-20261222/paper [--max-kb 1024]

Writes ``DEST/wingopt.lock``, ``DEST/metrics/<stage>.json`` and ``DEST/artifacts/<stage>/<file>``
(the lock's own relative paths). Left out: sealed labels (never committed), the database
stages (``generate``, ``ingest``, ``split``: the study's data, hundreds of MB at paper
scale), and any artifact over ``--max-kb``. ``bench/paper_scale_doc.py`` then regenerates
the study's summary from these files (``wingopt.report.study.Study.committed`` reads a
committed artifact only if its bytes hash to the lock's sha256). Refuses a workspace whose
``wingopt lock check`` fails, and a DEST that already holds a different study.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from wingopt.pipeline import Runner
from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.seals import SEALED_LABELS

#: Stages whose artifacts are the study's data, not its results.
DATA_STAGES = ("generate", "ingest", "split")


def plan(lock: lf.Lock, workspace: Path, max_bytes: int) -> tuple[list[lf.Out], list[tuple[str, str]]]:
    """The artifacts to commit, and those left out with why."""
    keep, left = [], []
    for name, (stage, out) in sorted(lock.outputs().items()):
        if name == f"{stage}.metrics":
            continue  # committed as metrics/<stage>.json
        size = (workspace / out.path).stat().st_size
        if out.seal == SEALED_LABELS:
            left.append((name, "sealed labels"))
        elif stage in DATA_STAGES:
            left.append((name, "the study's data"))
        elif size > max_bytes:
            left.append((name, f"{size / 1024:.0f} KB, over the cap"))
        else:
            keep.append(out)
    return keep, left


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workspace", type=Path)
    ap.add_argument("dest", type=Path)
    ap.add_argument("--max-kb", type=int, default=1024, help="largest artifact committed [KB]")
    a = ap.parse_args(argv)
    runner = Runner(a.workspace)
    problems = runner.check()
    if problems:
        print(f"commit_study: lock check of {a.workspace} failed: {problems[0]}", file=sys.stderr)
        return 2
    undone = [f"{k} ({s.state})" for k, s in runner.states().items() if s.state != "done"]
    if undone:
        print(f"commit_study: {a.workspace} is not a finished study: {', '.join(undone)}", file=sys.stderr)
        return 2
    lock = lf.load(a.workspace)
    old = a.dest / lf.LOCK_NAME
    if old.is_file() and old.read_bytes() != (a.workspace / lf.LOCK_NAME).read_bytes():
        print(f"commit_study: {a.dest} holds another study's lock; remove it first", file=sys.stderr)
        return 2
    keep, left = plan(lock, a.workspace, a.max_kb * 1024)
    (a.dest / "metrics").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(a.workspace / lf.LOCK_NAME, old)
    for name, (stage, out) in lock.outputs().items():
        if name == f"{stage}.metrics":
            shutil.copyfile(a.workspace / out.path, a.dest / "metrics" / f"{stage}.json")
    for out in keep:
        target = a.dest / out.path
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(a.workspace / out.path, target)
    size = sum((a.dest / o.path).stat().st_size for o in keep)
    print(json.dumps({"committed": len(keep), "kilobytes": round(size / 1024), "left_out": dict(left)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
