"""The committed reference studies (lockfiles/) are consistent with themselves.

A reader audits the paper study from its lockfile and the metrics committed beside it
(the data are not committed). These tests hold the two together: every committed
metrics file must hash, as the pipeline hashes it, to the content hash its lockfile
records, so a hand-edited number (or a metrics file from another run) fails here.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wingopt.pipeline import lockfile as lf
from wingopt.pipeline.definitions import load_definitions
from wingopt.pipeline.presets import load_preset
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


#: (lockfile, metrics folder, summary) of every committed paper-scale study: the faithful
#: reference and its siblings on the same solver tables (issues 20-22).
PAPER_STUDIES = [("paper-full-study.lock", "paper-metrics", "paper-report/summary.md"),
                 ("paper-ext/wingopt.lock", "paper-ext/metrics", "paper-ext/summary.md"),
                 # the earlier extended configurations (five, then seven prior groups with the
                 # label-sd scaling), kept for comparison
                 ("paper-ext-five/wingopt.lock", "paper-ext-five/metrics", "paper-ext-five/summary.md"),
                 ("paper-ext-seven/wingopt.lock", "paper-ext-seven/metrics", "paper-ext-seven/summary.md"),
                 # the current paper-ext with search.method = weighted_joint (the search's own
                 # target distribution), reported beside it
                 ("paper-ext-weighted-search/wingopt.lock", "paper-ext-weighted-search/metrics",
                  "paper-ext-weighted-search/summary.md"),
                 ("paper-opt/wingopt.lock", "paper-opt/metrics", "paper-opt/summary.md"),
                 # the fresh-seed comparison (one new database; docs/paper-scale.md, "A fresh seed")
                 *((f"seed-20261221/{p}/wingopt.lock", f"seed-20261221/{p}/metrics", f"seed-20261221/{p}/summary.md")
                   for p in ("paper-drag", "paper", "paper-ext", "paper-acq"))]


@pytest.mark.parametrize("files", PAPER_STUDIES, ids=[s[0] for s in PAPER_STUDIES])
def test_every_committed_paper_study_is_there(files):
    """A committed study whose lock, metrics or summary went missing fails here (the tests
    below would otherwise have nothing to read)."""
    lock_name, metrics_dir, summary = files
    missing = [n for n in (lock_name, summary) if not (LOCKS / n).is_file()]
    missing += [metrics_dir] if not list((LOCKS / metrics_dir).glob("*.json")) else []
    assert missing == [], f"missing from lockfiles/: {missing}"


def summary_hashes(text: str) -> dict[str, str]:
    """``stage.artifact -> content-hash prefix`` from a summary's provenance table."""
    rows = text.split("## Provenance", 1)[1].splitlines()
    out = {}
    for row in rows:
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[1] not in ("State", "missing") and not set(cells[0]) <= {"-", " "}:
            for item in filter(None, (i.strip() for i in cells[3].split(";"))):
                name, h = item.rsplit(" ", 1)
                out[f"{cells[0]}.{name}"] = h
    return out


@pytest.mark.parametrize("lock_name,metrics_dir,summary", PAPER_STUDIES, ids=[s[0] for s in PAPER_STUDIES])
def test_committed_paper_studies_are_one_run(lock_name, metrics_dir, summary):
    """Lock, metrics and summaries of each committed paper-scale study come from one run:
    every metrics file hashes to its lock entry, and the summary's provenance table names
    exactly the lock's content hashes (so its tables were written from those artifacts)."""
    lock = lf.load_file(LOCKS / lock_name)
    outs = lock.outputs()
    # a sibling ingests the solver tables of its seed's generating study (ingest.source):
    # no generate of its own
    generating = ("paper-full-study.lock", "seed-20261221/paper-drag/wingopt.lock")
    expected = STAGES if lock_name in generating else STAGES - {"generate"}
    assert set(lock.stages) == {k.split(".", 1)[0] for k in outs} == expected
    files = sorted((LOCKS / metrics_dir).glob("*.json"))
    assert {p.stem for p in files} == expected
    for p in files:
        assert read_json(p)[2] == outs[f"{p.stem}.metrics"][1].content_hash, p.name
    # the regenerated summary and the one rendered from the artifacts on the day
    for name in (summary, summary.replace("summary.md", "summary-rendered.md")):
        text = (LOCKS / name).read_text()
        listed = summary_hashes(text)
        assert set(listed) == set(outs), name
        for artifact, prefix in listed.items():
            assert outs[artifact][1].content_hash.startswith(prefix), (name, artifact)
        assert "Preset paper" in text, name


def test_paper_reference_acceptance_of_issue_20():
    """The committed faithful paper study: a three-dimensional certified front (J_dir not
    constant), and the external verification hard-feasible 60/60 with bounds 20/20."""
    search = read_json(LOCKS / "paper-metrics/search.json")[0]
    lo, hi = search["front_ranges"]["J_dir"]
    assert hi > lo
    verify = read_json(LOCKS / "paper-metrics/verify.json")[0]
    assert verify["hard_feasible_runs"] == verify["n_runs"] == 60
    assert verify["n_designs"] == 20
    assert all(v == 20 for v in verify["bounds_ok"].values()), verify["bounds_ok"]


def test_paper_opt_realised_comparison_follows_from_its_own_objectives():
    """The committed paper-opt sibling (issue 22): every dominance count of
    ``verify.metrics.comparison`` recomputed from the frozen bounds and realised objectives
    it lists, for the frozen representatives and for the challengers."""
    c = read_json(LOCKS / "paper-opt/metrics/verify.json")[0]["comparison"]
    J = lambda rec, kind: np.column_stack([rec[kind][o] for o in ("J_D", "J_B", "J_dir")])  # noqa: E731
    dom = lambda a, b: bool((a <= b).all() and (a < b).any())  # noqa: E731

    def dominated(ref, new, feasible):
        return [int(i) for i, r in zip(ref["candidate_id"], J(ref, "realised"))
                if any(dom(n, r) for n, f in zip(J(new, "realised"), feasible) if f)]

    s, o, ch = c["sobol"], c["optimised"], c["challengers"]
    assert dominated(s, o, o["realised_hard_feasible"]) == c["sobol_dominated"]["ids"]
    pred = [int(i) for i, r in zip(s["candidate_id"], J(s, "bound")) if any(dom(n, r) for n in J(o, "bound"))]
    assert pred == c["predicted"]["sobol_dominated"]["ids"]
    # each Sobol design against its own challenger only
    row = {i: k for k, i in enumerate(ch["candidate_id"])}
    real, claimed = [], []
    for k, sid in enumerate(s["candidate_id"]):
        cid = ch["pairs"][str(sid)]
        if cid is None:
            continue
        r = row[cid]
        claimed += [sid] if dom(J(ch, "bound")[r], J(s, "bound")[k]) else []
        real += [sid] if ch["realised_hard_feasible"][r] and dom(J(ch, "realised")[r], J(s, "realised")[k]) else []
    assert claimed == ch["sobol_dominated_predicted"]["ids"] and real == ch["sobol_dominated"]["ids"]
    # the figures the closing note of issue 22 quotes
    assert (c["predicted"]["sobol_dominated"]["count"], c["sobol_dominated"]["count"]) == (6, 5)
    assert (ch["sobol_dominated_predicted"]["count"], ch["sobol_dominated"]["count"]) == (19, 12)
    assert ch["hard_feasible"] == ch["designs"] == 19 and ch["covered"]


@pytest.mark.parametrize("lock_name,preset", [("paper-full-study.lock", "paper"), ("paper-ext/wingopt.lock", "paper-ext"),
                                               ("paper-opt/wingopt.lock", "paper-opt")])
def test_committed_paper_studies_record_their_presets_settings(lock_name, preset):
    """Every settings section a committed (lock schema 1) study's stages recorded equals
    what its preset gives now under schema 1's rules (``schema1.v1_params``: a setting added
    later left out at its default), a sibling's ``ingest.source`` aside; and schema 1's
    frozen definition rule (``schema1.v1_definition_hashes``) accepts each entry's
    definition hash under today's stage definitions, so ``wingopt lock migrate`` would carry
    such a study over as current."""
    from wingopt.pipeline.definitions import load_definitions
    from wingopt.pipeline.schema1 import v1_definition_hashes, v1_params

    lock = json.loads((LOCKS / lock_name).read_text())
    assert lock["schema_version"] == 1
    p, defs = load_preset(preset), load_definitions()
    for stage, entry in lock["stages"].items():
        assert entry["definition_hash"] in v1_definition_hashes(defs.get(stage)), stage
        for section, recorded in entry["params"].items():
            now = v1_params({section: p.section(section)})[section]
            if section == "ingest":
                recorded, now = {**recorded, "source": ""}, {**now, "source": ""}
            assert recorded == now, (stage, section)


def test_migrating_the_committed_quick_lock_gives_the_entries_a_schema_2_run_records(tmp_path):
    """``migrate_entry`` on the committed schema-1 quick study (``lockfiles/quick-full-study.lock``,
    written by the schema-1 code): each entry's params become what the quick preset dumps
    now (the later settings at their defaults filled in), its definition hash today's, and
    it keeps the schema-1 params hash its artifacts' run digests were made with; the lock
    refuses a migrated entry whose params were edited afterwards."""
    from wingopt.errors import LockfileError
    from wingopt.pipeline import lockfile as lf
    from wingopt.pipeline.definitions import load_definitions
    from wingopt.pipeline.hashing import params_hash
    from wingopt.pipeline.migrate import migrate_entry

    old = lf.load_file(LOCKS / "quick-full-study.lock")
    p, defs = load_preset("quick"), load_definitions()
    new = {}
    for name, e in old.stages.items():
        s = defs.get(name)
        now = {sec: p.section(sec) for sec in s.params}
        m = migrate_entry(e, s, now)
        assert m.params == now and m.params_hash == params_hash(now) and m.definition_hash == s.definition_hash()
        assert m.migrated.params_hash == e.params_hash and lf.entry_digest(m) == lf.entry_digest(e)
        new[name] = m
    assert any(new[n].params_hash != old.stages[n].params_hash for n in new)  # later settings entered
    doc = json.loads(lf.to_text(lf.Lock(schema_version=2, stages=new)))
    freeze = doc["stages"]["freeze"]
    freeze["params"]["freeze"]["audit"] = 7
    freeze["params_hash"] = params_hash(freeze["params"])
    forged = tmp_path / "forged.lock"
    forged.write_text(json.dumps(doc))
    with pytest.raises(LockfileError, match="do not hash back to the schema-1 hash"):
        lf.load_file(forged)
    # nor may a migrated entry name a section schema 1 did not add to it, or sit in a schema-1 lock
    doc = json.loads(lf.to_text(lf.Lock(schema_version=2, stages=new)))
    doc["stages"]["train"]["migrated"]["added_sections"] = ["study"]
    forged.write_text(json.dumps(doc))
    with pytest.raises(LockfileError, match="study is not a params section schema 1 added to it later"):
        lf.load_file(forged)
    doc = json.loads(lf.to_text(lf.Lock(schema_version=2, stages=new)))
    doc["schema_version"] = 1
    forged.write_text(json.dumps(doc))
    with pytest.raises(LockfileError, match="a schema-1 lock cannot hold a migrated entry"):
        lf.load_file(forged)
