"""`wingopt report`: the page and summary of a locked study, built only from its artifacts.

The page itself is rendered in Chromium by tests/test_report_page.py.
"""

import base64
import io
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import AFTER_TRAIN, drop_stages, invoke
from wingopt.pipeline.proclock import WorkspaceLock
from wingopt.pipeline.errors import WorkspaceBusy
from wingopt.report import ReportError, Study, build
from wingopt.report import paper
from wingopt.report import tables as T
from wingopt.report.differences import differences, setting_differences
from wingopt.report.figures import FIGURE_KEYS, planform_outline
from wingopt.report.render import _FIG_ALIAS

FIGURES_ON_PAGE = tuple(_FIG_ALIAS.get(k, k) for k in FIGURE_KEYS)
IMG = re.compile(r'data-figure="([a-z0-9_]+)"><img alt="[^"]*" src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


@pytest.fixture(scope="module")
def reported(smoke, tmp_path_factory) -> Path:
    """A copy of the smoke study with its report written by the CLI."""
    ws = tmp_path_factory.mktemp("report") / "ws"
    shutil.copytree(smoke, ws)
    res = invoke("report", "--workspace", ws)
    assert res.exit_code == 0, res.output
    assert f"{ws / 'report' / 'index.html'}" in res.output.replace("\n", "")
    return ws


def page(ws: Path) -> str:
    return (ws / "report" / "index.html").read_text(encoding="utf-8")


def test_complete_study_has_every_table_and_figure(reported):
    html = page(reported)
    assert sorted(re.findall(r'data-table="([a-z_]+)"', html)) == sorted(T.TABLE_KEYS)
    images = dict(IMG.findall(html))
    assert sorted(images) == sorted(FIGURES_ON_PAGE)
    for key, data in images.items():
        im = Image.open(io.BytesIO(base64.b64decode(data)))
        im.load()
        assert im.format == "PNG" and im.width > 200 and im.height > 100, key
        assert np.asarray(im.convert("L")).std() > 5, f"{key} is blank"
    assert "data-missing" not in html and 'id="incomplete"' not in html


def test_page_is_self_contained(reported):
    html = page(reported)
    assert "<script" not in html
    # every src/href is a data URI or an in-page anchor: nothing to fetch
    refs = re.findall(r'(?:src|href)="([^"]*)"', html)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), [r for r in refs if not r.startswith(("data:", "#"))]
    assert "http://" not in html and "https://" not in html


def test_summary_has_every_table(reported):
    md = (reported / "report" / "summary.md").read_text(encoding="utf-8")
    s = Study.load(reported)
    rep = build(s)
    for t in rep.tables.values():
        assert f"### {t.title} (paper {t.source})" in md
    assert "## Differences from the paper" in md and "## Provenance" in md


def test_same_study_gives_the_same_report(reported):
    before = page(reported)
    assert invoke("report", "--workspace", reported).exit_code == 0
    assert page(reported) == before


def _row(table: T.Table, first: str) -> list[str]:
    return next(r for r in table.rows if r[0] == first)


def test_tables_hold_the_study_metrics_beside_the_paper(reported):
    s = Study.load(reported)
    search, verify, split = s.m("search"), s.m("verify"), s.m("split")

    part = T.partitions(s)
    assert _row(part, "Training")[1:] == [f"{split['sizes']['train']:,}",
                                          f"{100 * split['sizes']['train'] / split['n_cases']:.2f}%", "73,000", "48.67%"]

    scr = T.screening(s)
    for key, name in T.SCREEN_NAMES.items():
        here = {**search["counts"], "nondominated": search["nondominated"],
                "frozen": s.m("freeze")["n_designs"]}[key]
        assert _row(scr, name)[1] == f"{here:,}"
        assert _row(scr, name)[3] == f"{paper.SCREENING[key]:,}"

    bench = T.benchmark(s)
    ens = _row(bench, "Physics ensemble (selected)")
    assert ens[1] == f"{s.m('train')['models']['physics_ensemble']['val_nrmse']:.5f}" and ens[2] == "0.02181"
    assert ens[9] == f"{s.m('evaluate')['nrmse']['physics_ensemble']['id']:.5f}" and ens[10] == "0.02234"

    cov = T.external_coverage(s)
    assert [r[0] for r in cov.rows] == list(T.EXTERNAL_METHOD_NAMES.values())
    g95 = _row(cov, "Global joint 95%")
    n = verify["n_runs"]
    assert g95[1] == f"{round(verify['joint_coverage']['global_joint_95'] * n)}/{n}" and g95[3] == "58/60"
    assert _row(cov, "Raw ensemble 95%")[3] == "10/60"

    con = T.constraints(s)
    assert _row(con, "All hard constraints simultaneously")[1] == f"{verify['constraints']['all']}/{n}"

    sens = T.sensitivity(s)
    assert sens.rows[0][0] == "Mean-only bounds"
    assert {r[0]: (r[1], r[2]) for r in sens.rows} == {
        T._scenario_name(k, v): (f"{v['feasible']:,}", f"{v['nondominated']:,}")
        for k, v in search["sensitivity"].items()}
    baseline = _row(sens, "Global joint 95%")
    assert baseline[1:3] == [f"{search['feasible']:,}", f"{search['nondominated']:,}"]
    assert baseline[3:] == ["2,998", "198"]


def test_named_representatives_are_the_frozen_roles(reported):
    s = Study.load(reported)
    designs = {r["candidate_id"]: r for r in s.table("freeze.designs").to_pylist()}
    rep = T.representatives(s)
    by_role = dict(zip(T.NAMED_ROLES, rep.rows[0::2]))
    for role, row in by_role.items():
        cid = int(row[2])
        assert role in designs[cid]["roles"].split("+")
        assert row[7] == f"{designs[cid]['J_D']:.2f}" and row[8] == f"{designs[cid]['J_B'] / 1e3:.2f}"
    assert [r[2] for r in rep.rows[1::2]] == [str(paper.REPRESENTATIVES[r][0]) for r in T.NAMED_ROLES]
    bounds = T.objective_bounds(s)
    assert len(bounds.rows) == s.m("freeze")["n_designs"]


def test_differences_come_from_the_configuration(reported):
    s = Study.load(reported)
    solver = s.params("generate", "solver")
    rows = {a: h for a, _, h in differences(s)}
    assert rows["Wing lattice"].startswith(f"{solver['n_chord']} x {solver['n_span']}")
    assert rows["Database size"].startswith(f"{s.m('generate')['n_cases']:,} cases (preset smoke)")
    settings = {k: (h, p) for k, h, p in setting_differences(s)}
    assert settings["study.n_cases"] == (str(s.m("generate")["n_cases"]), "150000")
    assert settings["solver.n_span"] == (str(solver["n_span"]), "40")
    assert "study.seed" not in settings


def test_provenance_lists_every_locked_hash(reported):
    html = page(reported)
    lock = json.loads((reported / "wingopt.lock").read_text())
    for stage, entry in lock["stages"].items():
        assert entry["params_hash"] in html, stage
        for o in entry["outs"]:
            assert o["content_hash"] in html, o["artifact"]


def test_refuses_a_study_whose_lock_check_fails(reported, tmp_path):
    ws = tmp_path / "ws"
    shutil.copytree(reported, ws)
    before = page(ws)
    target = ws / "artifacts" / "search" / "metrics.json"
    target.write_text(target.read_text().replace('"feasible"', '"feasible" ', 1))
    res = invoke("report", "--workspace", ws)
    assert res.exit_code != 0
    line = " ".join(res.output.split())
    assert "lock check failed" in line and "search/metrics.json" in line
    assert page(ws) == before  # the old report is left as it was


def test_refuses_a_folder_without_a_study(tmp_path):
    res = invoke("report", "--workspace", tmp_path / "nothing")
    assert res.exit_code != 0 and "no study to report" in " ".join(res.output.split())
    assert not (tmp_path / "nothing" / "report").exists()


def test_incomplete_study_renders_what_exists_and_names_the_missing_stages(copy):
    drop_stages(copy, *AFTER_TRAIN)
    res = invoke("report", "--workspace", copy)
    assert res.exit_code == 0, res.output
    out = " ".join(res.output.split())
    assert "incomplete study" in out and ", ".join(AFTER_TRAIN) in out
    html = page(copy)
    assert 'id="incomplete"' in html and ", ".join(AFTER_TRAIN) in html
    assert set(re.findall(r'data-table="([a-z_]+)"', html)) == {"partitions"}
    assert set(dict(IMG.findall(html))) == {"naca2412", "history"}
    missing = dict(re.findall(r'data-missing="([a-z0-9_]+)">[^<]*needs stage\(s\) ([a-z, ]+)<', html))
    assert missing["screening"] == "search" and missing["benchmark"] == "evaluate"
    assert missing["parity"] == "verify, freeze"
    assert set(missing) == (set(T.TABLE_KEYS) | set(FIGURES_ON_PAGE)) - {"partitions", "naca2412", "history"}


def test_never_reads_sealed_labels(reported):
    s = Study.load(reported)
    with pytest.raises(ReportError, match="sealed labels"):
        s.table("split.id_test_labels")


def test_waits_for_no_one_while_a_stage_runs(reported):
    with WorkspaceLock(reported):
        with pytest.raises(WorkspaceBusy):
            from wingopt.report import write_report

            write_report(reported)


def test_planform_outline():
    # unswept, no dihedral: tip quarter chord in line with the root's
    y, x = planform_outline(c_r=1.0, b=10.0, taper=0.5, sweep=0.0, dihedral=0.0)
    np.testing.assert_allclose(y, [0, 10, 10, 0, 0])
    np.testing.assert_allclose(x, [0, 0.125, 0.625, 1.0, 0], atol=1e-15)
    # 45 deg quarter-chord sweep moves the tip aft by its projected semi-span;
    # 60 deg dihedral halves that projection
    y, x = planform_outline(c_r=1.0, b=10.0, taper=0.5, sweep=45.0, dihedral=60.0)
    np.testing.assert_allclose(y[1], 5.0)
    np.testing.assert_allclose(x[1:3], [5.125, 5.625])
