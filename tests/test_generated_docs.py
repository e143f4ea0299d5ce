"""The docs' generated tables equal what ``bench/paper_scale_doc.py`` writes from the
committed studies (issue 30, "Docs that cannot go stale").

``docs/paper-scale.md`` has three generated blocks (``comparison``, ``timings``,
``external``) read from ``lockfiles/``; ``docs/pipeline.md`` has one (``stages``) read from
the stage definitions. Each is marked ``<!-- generated: bench/paper_scale_doc.py NAME -->``
... ``<!-- end generated -->``; regenerate them with ``python bench/paper_scale_doc.py --write``.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "bench" / "paper_scale_doc.py"


def _load():
    spec = importlib.util.spec_from_file_location("paper_scale_doc", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


doc = _load()
PAPER_SCALE = ROOT / "docs" / "paper-scale.md"
PIPELINE = ROOT / "docs" / "pipeline.md"
SEARCH = ROOT / "docs" / "search.md"


def _gens(path: Path, lockfiles: Path | None = None):
    gens = doc.generators(lockfiles or doc.LOCKFILES)
    return gens[{PAPER_SCALE: doc.PAPER_SCALE, PIPELINE: doc.PIPELINE, SEARCH: doc.SEARCH}[path]]


def _edit_one(text: str, line_start: str, old: str, new: str) -> tuple[str, int]:
    """``text`` with ``old`` replaced by ``new`` once, in the one line that starts with
    ``line_start``; returns the text and that line's number (1-based)."""
    lines = text.split("\n")
    hits = [i for i, line in enumerate(lines) if line.startswith(line_start)]
    assert len(hits) == 1, f"expected one line starting {line_start!r}, found {len(hits)}"
    i = hits[0]
    assert lines[i].count(old) == 1, f"{old!r} not once in line {i + 1}: {lines[i]}"
    lines[i] = lines[i].replace(old, new)
    return "\n".join(lines), i + 1


# ----------------------------------------------------------------------------- (a) passes on the committed studies

@pytest.mark.parametrize("path, names", [(PAPER_SCALE, {"comparison", "timings", "external", "fresh-seed"}),
                                         (PIPELINE, {"stages"}),
                                         (SEARCH, {"acquisition-rounds", "acquisition-comparison"})],
                         ids=["paper-scale", "pipeline", "search"])
def test_generated_blocks_equal_the_committed_data(path, names):
    text = path.read_text()
    assert {b[0] for b in doc.blocks(text)} == names
    assert doc.check_text(text, _gens(path), path.name) is None
    assert doc.render(text, _gens(path)) == text


@pytest.mark.integration  # a subprocess that regenerates every committed summary (about 20 s)
def test_check_command_passes():
    r = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr


# ----------------------------------------------------------------------------- (b) fails on a doc with one number edited

@pytest.mark.parametrize("path, table, line_start, old, new", [
    # the faithful study's OOD NRMSE, 0.0959 (lockfiles/paper-metrics/evaluate.json)
    (PAPER_SCALE, "comparison", "| Table 5: ensemble NRMSE", "0.0207 / 0.0959", "0.0207 / 0.0960"),
    # the current preset's 57/60 support-normalised external coverage
    (PAPER_SCALE, "comparison", "| Table 10:", "**57/60**", "**58/60**"),
    # the paper lock's total, 8,721 s
    (PAPER_SCALE, "timings", "| all stages |", "8,721", "8,722"),
    # the weighted-search run's 58/60
    (PAPER_SCALE, "external", "| current preset, search by", "58/60", "59/60"),
    # a stage's function
    (PIPELINE, "stages", "| `train` |", "`wingopt.stages.train:run`", "`wingopt.stages.train:fit`"),
], ids=["nrmse", "coverage", "timing", "external", "stage"])
def test_one_edited_number_is_reported(path, table, line_start, old, new):
    text = path.read_text()
    edited, line = _edit_one(text, line_start, old, new)
    msg = doc.check_text(edited, _gens(path), path.name)
    assert msg is not None
    assert f"table '{table}'" in msg
    assert msg.startswith(f"{path.name}:{line}:")
    assert new in msg and old in msg.split("generated:")[1]
    # --write restores the committed numbers and touches nothing outside the blocks
    assert doc.render(edited, _gens(path)) == text


def test_prose_outside_blocks_is_not_checked_or_rewritten():
    text = PAPER_SCALE.read_text()
    edited, _ = _edit_one(text, "### 3. OOD error:", "0.0595", "0.0596")
    assert doc.check_text(edited, _gens(PAPER_SCALE), "x") is None
    assert doc.render(edited, _gens(PAPER_SCALE)) == edited


def test_missing_or_unclosed_block_is_reported():
    text = PAPER_SCALE.read_text()
    assert "without a block" in doc.check_text(text.replace("paper_scale_doc.py timings -->", "x -->"),
                                               _gens(PAPER_SCALE), "x")
    start = text.index("<!-- generated: bench/paper_scale_doc.py timings -->")
    end = text.index(doc.END, start) + len(doc.END)
    assert "'timings' missing" in doc.check_text(text[:start] + text[end:], _gens(PAPER_SCALE), "x")
    lines = text.split("\n")
    lines.remove(doc.END)
    with pytest.raises(ValueError):
        doc.blocks("\n".join(lines))


def test_a_changed_metrics_file_is_reported(tmp_path):
    """The blocks follow the committed JSON: a study whose evaluate metrics differ makes
    the committed doc fail its check, naming the comparison table."""
    lockfiles = tmp_path / "lockfiles"
    shutil.copytree(doc.LOCKFILES, lockfiles)
    p = lockfiles / "paper-metrics" / "evaluate.json"
    m = json.loads(p.read_text())
    m["nrmse"]["physics_ensemble"]["ood"] = 0.0901
    p.write_text(json.dumps(m))
    msg = doc.check_text(PAPER_SCALE.read_text(), _gens(PAPER_SCALE, lockfiles), "paper-scale.md")
    assert msg is not None and "table 'comparison'" in msg and "0.0901" in msg


def test_committed_summaries_are_their_regeneration_and_list_the_papers_numbers(tmp_path, monkeypatch):
    """Each committed paper-scale study's ``summary.md`` is what its committed lock and
    metrics give (``Study.committed``); it lists the numbers the paper states beside the
    study's (the conformal quantiles 2.71379 / 3.33918, the far-bin OOD count 7,163 of
    12,000, the maximum support scores 2.683 / 1.687, the front ranges); one edited number
    in it, or in its metrics, is reported."""
    # (that each committed summary is its regeneration, test_check_command_passes checks)
    paper = (ROOT / "lockfiles/paper-report/summary.md").read_text()
    for number in ("2.71379", "3.33918", "7,163", "2.683", "1.687", "29.81", "105.19"):
        assert number in paper, number
    # an edited number in the committed summary is found
    copy = tmp_path / "root"
    shutil.copytree(ROOT / "lockfiles", copy / "lockfiles")
    p = copy / "lockfiles/paper-report/summary.md"
    p.write_text(p.read_text().replace("2,719 hard-feasible", "2,720 hard-feasible", 1))
    monkeypatch.setattr(doc, "ROOT", copy)
    msg = doc.check_summaries(write=False)
    assert msg is not None and msg.startswith("lockfiles/paper-report/summary.md differs")


def test_the_committed_report_pages_hold_the_paper_scale_figures():
    """The committed paper studies' report pages (``--pages``) hold the figures their
    metrics give (not compared byte for byte: the PNGs depend on the machine)."""
    import re

    for out in doc.PAGES:
        html = (ROOT / out).with_name("index.html").read_text()
        figures = set(re.findall(r'data-figure="([a-z0-9_]+)"><img', html))
        assert {"benchmark_bars", "ood_heatmap", "joint_coverage", "screening_bars",
                "directional_coexistence"} <= figures, out


@pytest.mark.parametrize("path, table, folder, stage, edit", [
    (PAPER_SCALE, "fresh-seed", "seed-20261221/paper-acq/metrics", "evaluate",
     lambda m: m["nrmse"]["physics_ensemble"].update(ood=0.5)),
    (SEARCH, "acquisition-rounds", "seed-20261221/paper-acq/metrics", "search",
     lambda m: m["acquisition"]["per_round"][-1].update(acquired_cases=12345)),
], ids=["fresh-seed", "acquisition-rounds"])
def test_the_fresh_seed_tables_follow_their_metrics(tmp_path, path, table, folder, stage, edit):
    """The fresh-seed studies' tables (``bench/fresh_seed_tables.py``) are read from their
    committed metrics: one changed value there makes the committed doc fail its check."""
    lockfiles = tmp_path / "lockfiles"
    shutil.copytree(doc.LOCKFILES, lockfiles)
    p = lockfiles / folder / f"{stage}.json"
    m = json.loads(p.read_text())
    edit(m)
    p.write_text(json.dumps(m))
    msg = doc.check_text(path.read_text(), _gens(path, lockfiles), path.name)
    assert msg is not None and f"table '{table}'" in msg


def test_the_acquisition_comparison_follows_its_record(tmp_path):
    lockfiles = tmp_path / "lockfiles"
    shutil.copytree(doc.LOCKFILES, lockfiles)
    p = lockfiles / "seed-20261221" / "acquisition-compare.json"
    c = json.loads(p.read_text())
    c["challengers_realised_dominated"]["count"] = 21
    p.write_text(json.dumps(c))
    msg = doc.check_text(SEARCH.read_text(), _gens(SEARCH, lockfiles), SEARCH.name)
    assert msg is not None and "table 'acquisition-comparison'" in msg and "21 of 20" in msg
