"""The committed reference studies (lockfiles/) are consistent with themselves.

A reader audits the paper study from its lockfile and the metrics committed beside it
(the data are not committed). These tests hold the two together: every committed
metrics file must hash, as the pipeline hashes it, to the content hash its lockfile
records, so a hand-edited number (or a metrics file from another run) fails here.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.definitions import load_definitions, load_preset
from wingopt.pipeline.hashing import json_content_hash
from wingopt.pipeline.store import VOLATILE_KEYS, VOLATILE_SUFFIX, read_json

LOCKS = Path(__file__).resolve().parents[1] / "lockfiles"
STAGES = {st.name for st in load_definitions().stages}


@pytest.mark.parametrize("name", ["quick-full-study.lock", "paper-full-study.lock"])
def test_reference_lock_covers_the_whole_study(name):
    lock = lf.load_file(LOCKS / name)
    assert set(lock.stages) == STAGES
    assert all(len(o.content_hash) == 64 for _, o in lock.outputs().values())


def test_committed_paper_metrics_hash_to_the_lock():
    outs = lf.load_file(LOCKS / "paper-full-study.lock").outputs()
    files = sorted((LOCKS / "paper-metrics").glob("*.json"))
    assert {p.stem for p in files} == STAGES
    for p in files:
        assert read_json(p)[2] == outs[f"{p.stem}.metrics"][1].content_hash, p.name


def test_a_changed_metric_no_longer_matches():
    outs = lf.load_file(LOCKS / "paper-full-study.lock").outputs()
    obj = read_json(LOCKS / "paper-metrics" / "generate.json")[0]
    obj["n_cases"] += 1
    assert json_content_hash(obj, VOLATILE_KEYS, VOLATILE_SUFFIX) != outs["generate.metrics"][1].content_hash


@pytest.mark.parametrize("name", ["paper-profile.json", "paper-reproduction-profile.json",
                                  "paper-reproduction-2-profile.json"])
def test_paper_profiles_cover_every_stage_under_the_memory_target(name):
    prof = json.loads((LOCKS / name).read_text())
    assert prof["preset"] == "paper" and {s["stage"] for s in prof["stages"]} == STAGES
    assert prof["total_wall_s"] == pytest.approx(sum(s["wall_s"] for s in prof["stages"]), abs=1.0)
    assert max(s["tree_rss_mib"] for s in prof["stages"]) < 8 * 1024  # issue 8: under 8 GiB
    gen = next(s for s in prof["stages"] if s["stage"] == "generate")
    assert prof["generate_cases_per_second"] == pytest.approx(load_preset("paper").study.n_cases / gen["stage_s"],
                                                                 rel=0.01)
