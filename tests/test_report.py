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
from wingopt.errors import WorkspaceBusy
from wingopt.report import ReportError, Study, build
from wingopt.report import data as D
from wingopt.report import names as N
from wingopt.report import paper
from wingopt.report import sections
from wingopt.report.differences import differences, setting_differences
from wingopt.report.render import source_label
from wingopt.report.sections import (ACQUISITION_FIGURES, ACQUISITION_TABLES, DRAG_FIGURES, DRAG_TABLES, FIGURE_KEYS,
                                     OPTIMISER_FIGURES, OPTIMISER_TABLES, SHIFT_TABLES, TABLE_KEYS)
from wingopt.report.sections.optimiser import optimiser_fronts
from wingopt.report.sections.search import planform_outline
from wingopt.report.table import DASH, Table

#: a faithful study's page: every figure and table but the optimiser's (issue 22)
FIGURES_ON_PAGE = tuple(k for k in FIGURE_KEYS if k not in OPTIMISER_FIGURES + ACQUISITION_FIGURES + DRAG_FIGURES)
TABLES_ON_PAGE = tuple(k for k in TABLE_KEYS
                       if k not in OPTIMISER_TABLES + SHIFT_TABLES + ACQUISITION_TABLES + DRAG_TABLES)
IMG = re.compile(r'data-figure="([a-z0-9_]+)"><img alt="[^"]*" src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


def reported_copy(study: Path, tmp_path_factory, name: str) -> Path:
    """A copy of ``study`` with its report written by the CLI."""
    ws = tmp_path_factory.mktemp(name) / "ws"
    shutil.copytree(study, ws)
    res = invoke("report", "--workspace", ws)
    assert res.exit_code == 0, res.output
    assert f"{ws / 'report' / 'index.html'}" in res.output.replace("\n", "")
    return ws


@pytest.fixture(scope="module")
def reported(smoke, tmp_path_factory) -> Path:
    """A copy of the smoke study with its report written by the CLI."""
    return reported_copy(smoke, tmp_path_factory, "report")


def page(ws: Path) -> str:
    return (ws / "report" / "index.html").read_text(encoding="utf-8")


def test_complete_study_has_every_table_and_figure(reported):
    html = page(reported)
    assert sorted(re.findall(r'data-table="([a-z_]+)"', html)) == sorted(TABLES_ON_PAGE)
    images = dict(IMG.findall(html))
    assert sorted(images) == sorted(FIGURES_ON_PAGE)
    assert 'id="optimiser"' not in html and "Certified optimisation" not in html  # a faithful study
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
        assert f"### {t.title} ({source_label(t.source)})" in md
    assert "## Differences from the paper" in md and "## Provenance" in md


def test_same_study_gives_the_same_report(reported):
    md = reported / "report" / "summary.md"
    before, before_md = page(reported), md.read_bytes()
    assert invoke("report", "--workspace", reported).exit_code == 0
    assert page(reported) == before and md.read_bytes() == before_md


def _row(table: Table, first: str) -> list[str]:
    return next(r for r in table.rows if r[0] == first)


def test_tables_hold_the_study_metrics_beside_the_paper(reported):
    s = Study.load(reported)
    search, verify, split = s.m("search"), s.m("verify"), s.m("split")

    part = sections.database.partitions(s)
    assert _row(part, "Training")[1:] == [f"{split['sizes']['train']:,}",
                                          f"{100 * split['sizes']['train'] / split['n_cases']:.2f}%", "73,000", "48.67%"]

    scr = sections.search.screening(s)
    for key, name in N.SCREEN_NAMES.items():
        here = {**search["counts"], "nondominated": search["nondominated"],
                "frozen": s.m("freeze")["n_designs"]}[key]
        assert _row(scr, name)[1] == f"{here:,}"
        assert _row(scr, name)[5] == f"{paper.SCREENING[key]:,}"
    # Table 7 among the geometries that trim at every speed, recomputed from the candidates
    cand = s.table("search.candidates").to_pandas()
    trimmed = cand[cand.trimmed]
    for key in ("lift", "signs", "support", "shear", "twist"):
        n_pass = int(trimmed[f"pass_{key}"].sum())
        assert _row(scr, N.SCREEN_NAMES[key])[3:5] == [f"{n_pass:,}", f"{100 * n_pass / len(trimmed):.2f}%"]
    assert _row(scr, N.SCREEN_NAMES["all"])[3] == f"{int(trimmed.feasible.sum()):,}"

    d = sections.search.directional(s)
    assert _row(d, "Front designs nondominated only because of J_dir")[1] == (
        f"{search['front_structure']['nondominated_only_by_J_dir']:,} of {search['nondominated']:,}")
    assert _row(d, "Training rows with N_beta > 0 / N_r < 0 / both")[2] == "24.63% / 73.66% / 0.64%"
    se = sections.calibration.spread_error(s)
    c = s.m("evaluate")["spread_error_correlation"]["pearson"]
    assert _row(se, "CD")[1] == f"{c['per_target']['CD']:.3f}" and "0.067" in se.note

    bench = sections.surrogates.benchmark(s)
    models, nr = s.m("train")["models"], s.m("evaluate")["nrmse"]
    for key, name in N.MODEL_NAMES.items():
        row = _row(bench, name + (" (selected)" if key == s.m("train")["selected"] else ""))
        m = models[key]
        assert row[1::2] == [f"{v:.5f}" for v in (m["val_nrmse"], m["boundary"], m["rank"], m["score"],
                                                  nr[key]["id"], nr[key]["ood"])]
    # the paper's Table 5, typed here independently of paper.py
    assert _row(bench, "Physics ensemble (selected)")[2::2] == ["0.02181", "0.93250", "0.99976", "0.03197",
                                                                "0.02234", "0.05951"]
    assert _row(bench, "Ridge")[2::2] == ["0.24585", "0.80464", "0.99656", "0.27567", "0.24662", "0.35830"]

    cov = sections.calibration.coverage(s)
    levels = s.m("evaluate")["coverage"]
    for key, name in N.METHOD_NAMES.items():
        c = levels[key]["by_level"]["95"]
        assert _row(cov, name)[1::2] == [f"{c[k]:.4f}" for k in ("id", "ood", "id_width", "ood_width")]
    assert _row(cov, "Global joint")[2::2] == ["0.9471", "0.7381", "0.1733", "0.2316"]
    assert _row(cov, "Support-Mondrian")[2::2] == ["0.9497", "0.9108", "0.1763", "0.3599"]

    dim = sections.verification.dimensional(s)
    for r in s.table("verify.dimensional").to_pylist():
        row = _row(dim, f"{N.DECODED_NAMES[r['quantity']]} [{r['unit']}]")
        f = sections.verification.DECODED_FORMATS[r["quantity"]]
        assert [row[1], row[3], row[5], row[7]] == [f"{r['mae']:{f}}", f"{r['rmse']:{f}}",
                                                    f"{100 * r['relative_mae']:.2f}%", f"{100 * r['coverage']:.2f}%"]
    assert _row(dim, "Drag [N]")[2::2] == ["0.726", "1.215", "1.33%", "96.67%"]
    assert _row(dim, "Root bending [N m]")[2::2] == ["81.75", "113.09", "0.82%", "100.00%"]
    assert _row(dim, "Lift [N]")[2] == "35.336"

    targets = sections.verification.external_targets(s)
    for r in s.table("verify.targets").to_pylist():
        row = _row(targets, r["target"])
        assert (row[4], row[6]) == (f"{r['nrmse']:.4f}", f"{r['r2']:.5f}")
    assert _row(targets, "CD")[5::2] == ["0.0357", "0.99873"]
    assert _row(targets, "L_beta")[5::2] == ["0.0135", "0.99982"]

    cov = sections.verification.external_coverage(s)
    assert [r[0] for r in cov.rows] == list(N.EXTERNAL_METHOD_NAMES.values())
    g95 = _row(cov, "Global joint 95%")
    n = verify["n_runs"]
    assert g95[1] == f"{round(verify['joint_coverage']['global_joint_95'] * n)}/{n}" and g95[3] == "58/60"
    assert _row(cov, "Raw ensemble 95%")[3] == "10/60"

    con = sections.verification.constraints(s)
    assert _row(con, "All hard constraints simultaneously")[1] == f"{verify['constraints']['all']}/{n}"

    sens = sections.search.sensitivity(s)
    # the smoke preset screens at +-15% lift (the paper: 5%), with sensitivity at 12/15/20%
    assert [r[0] for r in sens.rows] == [
        "Mean-only bounds", "Global joint 90%", "Global joint 95%", "95% without support limit",
        "Lift tolerance 12%", "Lift tolerance 15%", "Lift tolerance 20%",
        "Load limits Q90", "Load limits Q95", "Load limits Q99", "Directional margin τ = 0 (paper Eq. E9)",
        f"Directional margin τ = ({search['scales']['tau_beta']:.3g}, {search['scales']['tau_r']:.3g}), the baseline"]
    by_key = {"Mean-only bounds": "mean_only", "Global joint 90%": "global_joint_90",
              "Global joint 95%": "global_joint_95", "95% without support limit": "no_support_limit",
              "Lift tolerance 12%": "lift_tolerance_12", "Lift tolerance 15%": "lift_tolerance_15",
              "Lift tolerance 20%": "lift_tolerance_20", "Load limits Q90": "load_q90",
              "Load limits Q95": "load_q95", "Load limits Q99": "load_q99",
              "Directional margin τ = 0 (paper Eq. E9)": "directional_margin_0"}
    for r in sens.rows[:-1]:
        v = search["sensitivity"][by_key[r[0]]]
        assert r[1:3] == [f"{v['feasible']:,}", f"{v['nondominated']:,}"]
    baseline = _row(sens, "Global joint 95%")
    assert baseline[1:3] == [f"{search['feasible']:,}", f"{search['nondominated']:,}"]
    # no paper row has a 15% lift tolerance, so no scenario is paired with the paper's
    assert all(r[3:] == [DASH, DASH] for r in sens.rows)
    assert "lift tolerance 15% (paper 5%)" in sens.note and "lift tolerance 15% (paper 5%)" in scr.note


def test_sensitivity_pairs_the_paper_row_with_the_same_settings():
    """At the paper's baseline settings every F3 row pairs with its own paper row."""
    from wingopt.report.data import paper_scenario

    class Fake:
        def params(self, stage, section):
            return {"method": "global_joint", "level": 0.95, "lift_tolerance": 0.05, "load_percentile": 95.0,
                    "support_percentile": 95.0}

    lim = lambda t, sup=1.9: {"lift_tolerance": t, "support": sup}  # noqa: E731
    cases = {"mean_only": ("mean", None, lim(0.05)), "global_joint_90": ("global_joint", 0.9, lim(0.05)),
             "global_joint_95": ("global_joint", 0.95, lim(0.05)),
             "no_support_limit": ("global_joint", 0.95, lim(0.05, None)),
             "lift_tolerance_3": ("global_joint", 0.95, lim(0.03)), "lift_tolerance_7": ("global_joint", 0.95, lim(0.07)),
             "load_q90": ("global_joint", 0.95, lim(0.05)), "load_q99": ("global_joint", 0.95, lim(0.05))}
    expected = {"mean_only": (9409, 363), "global_joint_90": (5736, 271), "global_joint_95": (2998, 198),
                "no_support_limit": (3077, 200), "lift_tolerance_3": (40, 24), "lift_tolerance_7": (7078, 294),
                "load_q90": (2170, 166), "load_q99": (4031, 201), "directional_margin_0": (2998, 198)}
    cases["directional_margin_0"] = ("global_joint", 0.95, lim(0.05))  # tau = 0: the paper's own objective
    for key, (method, level, limits) in cases.items():
        assert paper_scenario(Fake(), key, {"method": method, "level": level, "limits": limits}) == expected[key]
    # a scenario at a tolerance the paper did not run has no paper row
    assert paper_scenario(Fake(), "lift_tolerance_4", {"method": "global_joint", "level": 0.95,
                                                       "limits": lim(0.04)}) is None


def test_figures_draw_the_study_data(reported):
    from wingopt.conventions import TARGET_COLUMNS
    from wingopt.report.plot import style

    s = Study.load(reported)
    with style():
        hist = sections.surrogates.history(s)
    epochs = s.table("train.history").column("epoch").to_pylist()
    line = next(ln for ln in hist.figure.axes[0].get_lines() if ln.get_label() == "physics ensemble")
    np.testing.assert_array_equal(line.get_xdata(), epochs)
    assert epochs[0] == 1
    np.testing.assert_array_equal(line.get_ydata(), s.table("train.history").column("val_rmse_physics_ensemble"))
    # the parity plot's predictions: the frozen certificate means, decoded; their error is verify's
    truth, mu, lo, hi = D.external_bounds(s)
    dim = {r["quantity"]: r for r in s.table("verify.dimensional").to_pylist()}
    q, S, b = (np.asarray(truth[k]) for k in ("q", "S", "b"))
    j_d, j_b = TARGET_COLUMNS.index("CD"), TARGET_COLUMNS.index("C_bend")
    np.testing.assert_allclose(np.abs(mu[:, j_d] * q * S - np.asarray(truth["D"])).mean(), dim["D"]["mae"], rtol=1e-12)
    np.testing.assert_allclose(np.abs(mu[:, j_b] * q * S * 2 * b - np.asarray(truth["M_bend"])).mean(),
                               dim["M_bend"]["mae"], rtol=1e-12)
    assert np.all(lo <= mu) and np.all(mu <= hi)


def test_named_representatives_are_the_frozen_roles(reported):
    s = Study.load(reported)
    designs = {r["candidate_id"]: r for r in s.table("freeze.designs").to_pylist()}
    rep = sections.search.representatives(s)
    by_role = dict(zip(N.NAMED_ROLES, rep.rows[0::2]))
    for role, row in by_role.items():
        cid = int(row[2])
        assert role in designs[cid]["roles"].split("+")
        assert row[7] == f"{designs[cid]['J_D']:.2f}" and row[8] == f"{designs[cid]['J_B'] / 1e3:.2f}"
    assert [r[2] for r in rep.rows[1::2]] == ["3055", "12349", "16074", "6996"]
    assert rep.rows[1][3:] == ["0.702", "19.863", "0.400", "2.194", "29.81", "14.03", "1.561"]
    assert rep.paper_rows == {1, 3, 5, 7}
    named = sections.verification.named_objectives(s)
    assert named.rows[0][5:] == ["3055", "27.15 / 29.81", "13.38 / 14.03", "1.363 / 1.561"]
    obj = {r["candidate_id"]: r for r in s.table("verify.objectives").to_pylist()}
    for row in named.rows:
        r = obj[int(row[1])]
        assert row[2] == f"{r['J_D_realised']:.2f} / {r['J_D_bound']:.2f}"
    bounds = sections.verification.objective_bounds(s)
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
    assert set(missing) == (set(TABLES_ON_PAGE) | set(FIGURES_ON_PAGE)) - {"partitions", "naca2412", "history"}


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
    # 45 deg quarter-chord sweep moves the tip aft by b tan(45) = b, as in the solver's
    # mesh (sweep measured along the dihedral line); 60 deg dihedral halves the
    # projected span only
    y, x = planform_outline(c_r=1.0, b=10.0, taper=0.5, sweep=45.0, dihedral=60.0)
    np.testing.assert_allclose(y[1], 5.0)
    np.testing.assert_allclose(x[1:3], [10.125, 10.625])


def test_stale_stages_are_shown_and_named(copy):
    """A changed setting makes freeze stale: the report still shows its locked results
    and says so."""
    study = json.loads((copy / "study.json").read_text())
    study["overrides"] = ["freeze.designs=5"]
    (copy / "study.json").write_text(json.dumps(study))
    res = invoke("report", "--workspace", copy)
    assert res.exit_code == 0, res.output
    html = page(copy)
    note = re.search(r'<div class="warn" id="incomplete">([^<]*)</div>', html).group(1)
    assert "Stale stage(s) freeze" in note and "not run" not in note
    assert 'data-table="representatives"' in html and "data-missing" not in html


def test_an_item_its_artifacts_cannot_build_is_listed_not_raised(reported):
    s = Study.load(reported)
    del s.metrics["search"]["counts"]  # as if written by a wingopt without that metric
    rep = build(s)
    assert rep.unavailable["screening"].startswith("cannot be built from this study's artifacts (KeyError")
    assert "screening" not in rep.tables and "sensitivity" in rep.tables


# ------------------------------------------------------------ optimiser study (issue 22)

@pytest.fixture(scope="module")
def reported_opt(smoke_opt, tmp_path_factory) -> Path:
    """A copy of the smoke-opt study with its report written by the CLI."""
    return reported_copy(smoke_opt, tmp_path_factory, "report-opt")


def test_optimiser_study_adds_the_front_comparison_predicted_and_realised(reported_opt):
    html = page(reported_opt)
    assert sorted(re.findall(r'data-table="([a-z_]+)"', html)) == sorted(set(TABLE_KEYS) - set(SHIFT_TABLES)
                                                                           - set(ACQUISITION_TABLES)
                                                                           - set(DRAG_TABLES))
    images = dict(IMG.findall(html))
    assert sorted(images) == sorted(set(FIGURE_KEYS) - set(ACQUISITION_FIGURES) - set(DRAG_FIGURES))
    assert 'id="optimiser"' in html and "data-missing" not in html
    im = Image.open(io.BytesIO(base64.b64decode(images["optimiser_fronts"])))
    assert im.width > 800 and np.asarray(im.convert("L")).std() > 5  # two panels: predicted and realised

    s = Study.load(reported_opt)
    rep = build(s)
    c, v = s.m("search")["comparison"], s.m("verify")["comparison"]
    rows = {r[0]: r[1:] for r in rep.tables["optimiser_comparison"].rows}
    assert rows["Predicted: surrogate evaluations"] == [f"{c['evaluations'][k]:,}"
                                                       for k in ("sobol", "optimised", "optimised_4x")]
    assert rows["Predicted: hypervolume (reference 1.1)"] == [f"{c['hypervolume'][k]:.4f}"
                                                              for k in ("sobol", "optimised", "optimised_4x")]
    d, o = v["sobol_dominated"], v["optimised"]
    assert rows["Realised: designs dominated by the other set"][0] == f"{d['count']}/20"
    assert rows["Realised: hard-feasible runs"] == [f"{v['sobol']['hard_feasible_runs']}/60", DASH,
                                                    f"{o['hard_feasible_runs']}/60"]
    assert rows["Realised: drag bound met"][2] == f"{o['bounds_ok']['drag']}/20"
    # the figure's realised panel draws the verified designs of both sets
    plot = optimiser_fronts(s)
    left, right = plot.figure.axes[:2]
    assert sum(len(p.get_offsets()) for p in right.collections) >= 40
    n_front = sum(s.table(a).column("nondominated").to_numpy().sum()
                  for a in ("search.candidates", "search.sobol_candidates"))
    assert len(left.collections[0].get_offsets()) + len(left.collections[2].get_offsets()) == n_front
    md = (reported_opt / "report" / "summary.md").read_text(encoding="utf-8")
    assert "## Certified optimisation against the Sobol front (beyond the paper)" in md


# ------------------------------------------------------------ the sections' registries

SECTION_HTML = re.compile(r'<section id="([a-z_]+)"><h2>[^<]*</h2>(.*?)</section>', re.S)
ITEM = re.compile(r'data-(?:table|figure|missing)="([a-z0-9_]+)"')


@pytest.mark.integration  # its studies come through request.getfixturevalue, which the auto-marking cannot see
@pytest.mark.parametrize("name", ["reported", "reported_opt"])
def test_each_section_shows_its_registry_in_the_order_it_declares(name, request):
    """The page's sections, in the order of ``sections.SECTIONS``, each with the items its
    module's registry declares for the study, in that order (the summary's headings too)."""
    ws = request.getfixturevalue(name)
    s = Study.load(ws)
    expected = [(sec.anchor, [i.key for i in sec.items if i.applies(s)]) for sec in sections.SECTIONS]
    expected = [(anchor, keys) for anchor, keys in expected if keys]
    shown = [(anchor, ITEM.findall(body)) for anchor, body in SECTION_HTML.findall(page(ws))]
    assert [(anchor, keys) for anchor, keys in shown if keys] == expected
    md = (ws / "report" / "summary.md").read_text(encoding="utf-8")
    titles = {sec.anchor: sec.title for sec in sections.SECTIONS}
    headings = re.findall(r"^## (.+)$", md, re.M)
    assert [h for h in headings if h in titles.values()] == [titles[anchor] for anchor, _ in expected]


def test_an_item_added_to_a_section_registry_is_shown_in_its_place(reported, monkeypatch):
    """The renderer shows what the sections declare: one more table in one section's
    registry is on the page and in the summary, where that registry puts it."""
    import dataclasses

    from wingopt.report import registry, render
    from wingopt.report.table import make_table

    def extra_table(s):
        return make_table("extra_table", "An extra table", "beyond the paper: a test", ["Quantity", "Value"],
                          [["n", "1"]])

    sec = sections.calibration.SECTION
    items = (sec.items[0], registry.item(registry.table("evaluate")(extra_table)), *sec.items[1:])
    monkeypatch.setattr(render, "SECTIONS", tuple(dataclasses.replace(x, items=items) if x is sec else x
                                                  for x in sections.SECTIONS))
    rep = build(Study.load(reported))
    body = dict(SECTION_HTML.findall(render.to_html(rep)))["calibration"]
    assert ITEM.findall(body)[:3] == ["coverage", "extra_table", "spread_error"]
    assert "### An extra table (beyond the paper: a test)" in render.to_markdown(rep)


def test_section_registries_name_each_item_once():
    items = [i for sec in sections.SECTIONS for i in sec.items]
    assert len({i.key for i in items}) == len(items)
    assert {i.kind for i in items} == {"table", "figure"} and {i.only for i in items} == {"", "optimiser", "shift",
                                                                                              "acquisition", "drag"}
    assert sorted(TABLE_KEYS + FIGURE_KEYS) == sorted(i.key for i in items)


def test_no_report_module_exceeds_450_lines():
    import wingopt.report

    root = Path(wingopt.report.__file__).parent
    lines = {str(p.relative_to(root)): len(p.read_text(encoding="utf-8").splitlines()) for p in root.rglob("*.py")}
    assert "sections/search.py" in lines
    assert all(n <= 450 for n in lines.values()), {p: n for p, n in lines.items() if n > 450}


def _commit_study():
    """``bench/commit_study.py`` as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("commit_study", Path(__file__).parents[1] / "bench" / "commit_study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_committed_study_reports_from_its_committed_artifact_tables(smoke, tmp_path, capsys):
    """A study known from its committed lock, metrics and small artifact tables
    (``bench/commit_study.py``) reports every table the workspace does, value for value;
    without the artifacts those items are listed as not available; an edited artifact is
    refused by its sha256, not read."""
    dest = tmp_path / "committed"
    assert _commit_study().main([str(smoke), str(dest)]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["left_out"]["split.ood_labels"] == "sealed labels"
    assert not any((dest / "artifacts" / s).exists() for s in ("generate", "ingest", "split"))
    full = build(Study.load(smoke))
    mine = build(Study.committed(dest / "wingopt.lock", dest / "metrics", "smoke", "smoke", artifact_root=dest))
    assert mine.unavailable == {} and mine.figure_count == full.figure_count
    assert {k: t.rows for k, t in mine.tables.items()} == {k: t.rows for k, t in full.tables.items()}
    bare = build(Study.committed(dest / "wingopt.lock", dest / "metrics", "smoke", "smoke"))
    assert {"representatives", "named_trim", "external_targets", "named_objectives"} <= set(bare.unavailable)
    designs = dest / "artifacts" / "freeze" / "designs.parquet"
    good = designs.read_bytes()
    designs.write_bytes(good[:-1] + b"\0")
    with pytest.raises(ReportError, match="sha256 differs"):
        build(Study.committed(dest / "wingopt.lock", dest / "metrics", "smoke", "smoke", artifact_root=dest))
    designs.write_bytes(good)
    # so are committed metrics that are not the lock's bytes, and a lock path that leads out of the folder
    search = dest / "metrics" / "search.json"
    search.write_text(search.read_text().replace('"nondominated":', '"nondominated": 1, "x":', 1))
    with pytest.raises(ReportError, match="not the bytes the lock records for search.metrics"):
        Study.committed(dest / "wingopt.lock", dest / "metrics", "smoke", "smoke", artifact_root=dest)
    shutil.copyfile(smoke / "artifacts" / "search" / "metrics.json", search)
    lock = json.loads((dest / "wingopt.lock").read_text())
    for o in lock["stages"]["freeze"]["outs"]:
        if o["artifact"] == "freeze.designs":
            o["path"] = "../outside/designs.parquet"
    lock["stages"]["freeze"]["outs"].sort(key=lambda o: o["path"])
    (dest / "wingopt.lock").write_text(json.dumps(lock))
    with pytest.raises(ReportError, match="leads out of"):
        build(Study.committed(dest / "wingopt.lock", dest / "metrics", "smoke", "smoke", artifact_root=dest))
    # a destination that holds another study's lock is refused
    other = tmp_path / "other"
    other.mkdir()
    (other / "wingopt.lock").write_text("{}")
    assert _commit_study().main([str(smoke), str(other)]) == 2
