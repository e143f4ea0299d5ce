"""Issue 30: the numbers the paper's text states stand beside the study's in the report,
every external miss is named with its side, and the headline names its interval method."""

from __future__ import annotations

import copy as copy_module
import json
from pathlib import Path

import pytest

from wingopt.report import Study, build, paper
from wingopt.report import data as D
from wingopt.report import sections
from wingopt.report.differences import differences
from wingopt.report.render import _headline, to_markdown
from wingopt.report.table import Table

LOCKS = Path(__file__).resolve().parents[1] / "lockfiles"


@pytest.fixture(scope="module")
def study(smoke) -> Study:
    return Study.load(smoke)


@pytest.fixture(scope="module")
def summary(study) -> str:
    return to_markdown(build(study))


def _row(table: Table, first: str) -> list[str]:
    return next(r for r in table.rows if r[0] == first)


def test_summary_lists_the_papers_front_ranges_beside_the_studys(study, summary):
    t = sections.search.front_and_limits(study)
    fr = study.m("search")["front_ranges"]
    assert _row(t, "J_D on the front, min – max [N]")[1:] == [f"{fr['J_D'][0]:.2f} – {fr['J_D'][1]:.2f}",
                                                             "29.81 – 105.19"]
    assert _row(t, "J_B on the front, min – max [kN m]")[1:] == [
        f"{fr['J_B'][0] / 1e3:.2f} – {fr['J_B'][1] / 1e3:.2f}", "7.20 – 15.44"]
    loads = study.m("search")["load_limits"]["q95"]
    assert _row(t, "Root-shear limit C_shear at Q95 (the baseline)")[1:] == [f"{loads['shear']:.6g}", "0.465921"]
    assert _row(t, "Root-twist limit C_twist at Q90")[2] == "0.0020535"
    assert "### Front ranges and frozen screening limits (paper §3.10, §4.3, Eqs. E4–E6, App. G)" in summary
    assert "| J_D on the front, min – max [N] | " + f"{fr['J_D'][0]:.2f} – {fr['J_D'][1]:.2f} | 29.81 – 105.19 |" \
        in summary


def test_summary_lists_the_papers_quantiles_and_support_scores_beside_the_studys(study, summary):
    c = study.m("calibrate")
    t = sections.calibration.calibration_constants(study)
    assert _row(t, "Global max-score quantile, 90%")[1:] == [f"{c['quantiles']['global_90']:.5f}", "2.71379"]
    assert _row(t, "Global max-score quantile, 95% (the certificate's)")[1:] == [
        f"{c['quantiles']['global_95']:.5f}", "3.33918"]
    for i, (b, p) in enumerate(zip(("best-supported", "second", "third", "most distant"),
                                   ("2.85234", "3.34180", "3.92571", "5.96246"))):
        assert _row(t, f"Support-Mondrian 95% quantile, {b} bin")[1:] == [f"{c['quantiles']['support_95'][i]:.5f}", p]
    assert _row(t, "Support threshold: calibration d20 p95 (the support limit)")[1:] == [
        f"{c['support_thresholds']['p95']:.6f}", "1.381042"]
    ood = c["support"]["ood"]
    assert _row(t, "Structured-OOD rows in the most distant support bin")[2] == "7,163 of 12,000 (59.7%)"
    assert _row(t, "Structured-OOD rows in the most distant support bin")[1].endswith(f"of {ood['n']:,} "
                                                                                     f"({100 * ood['bin_shares'][-1]:.1f}%)")
    assert _row(t, "Largest d20 of the structured-OOD rows")[1:] == [f"{ood['max']:.3f}", "2.683"]
    assert _row(t, "Largest d20 of the calibration rows")[1:] == [f"{c['support']['calibration']['max']:.3f}", "1.687"]
    assert "| Global max-score quantile, 95% (the certificate's) | " in summary and "| 3.33918 |" in summary
    assert "| 2.683 |" in summary and "| 7,163 of 12,000 (59.7%) |" in summary


def test_trim_angles_of_the_named_four_beside_the_papers(study, summary):
    t = sections.search.named_trim(study)
    op = study.table("freeze.operating_points").to_pylist()
    drag = D.designs_by_role(study)["min_drag"]["candidate_id"]
    a38 = next(r["alpha"] for r in op if r["candidate_id"] == drag and r["V"] == 38.0)
    assert _row(t, "Minimum drag")[1:3] == [str(drag), f"{a38:.2f}"] and _row(t, "Minimum drag")[-1] == "5.14"
    assert _row(t, "Minimum bending")[-1] == "7.31"
    assert "1.73 – 2.81 at 52 m/s" in _row(t, "Range of the named four")[-1]
    assert "(paper 4.70%)" in t.note and "### Trim angles of the named representatives (paper §4.4, Fig. 20)" in summary


@pytest.mark.parametrize("target,truth,lo,hi,side", [
    ("CD", 0.0201, 0.0180, 0.0200, "unsafe"),      # more drag than J_D's upper bound
    ("CD", 0.0170, 0.0180, 0.0200, "safe"),
    ("Cl_p", -0.40, -0.60, -0.45, "unsafe"),       # less roll damping than the sign screen's bound
    ("Cl_p", -0.70, -0.60, -0.45, "safe"),
    ("Cm_alpha", -0.5, -1.0, -0.6, "unsafe"),
    ("N_beta", 9000.0, 9100.0, 9500.0, "unsafe"),  # J_dir uses N_beta's lower bound
    ("N_beta", 9600.0, 9100.0, 9500.0, "safe"),
    ("N_r", -800.0, -900.0, -850.0, "unsafe"),
    ("N_r", -950.0, -900.0, -850.0, "safe"),
    ("M_alpha", -30000.0, -40000.0, -35000.0, "unsafe"),
    ("C_bend", 0.09, 0.05, 0.08, "unsafe"),        # a magnitude above max(|lo|, |hi|)
    ("C_bend", 0.04, 0.05, 0.08, "safe"),
    ("C_twist", -0.09, -0.08, 0.01, "unsafe"),
    ("CL", 0.71, 0.65, 0.70, "unsafe"),            # the lift screen relies on both bounds
    ("CL", 0.64, 0.65, 0.70, "unsafe"),
])
def test_miss_side(target, truth, lo, hi, side):
    assert sections.verification.miss_side(target, truth, lo, hi)[0] == side


def test_the_seven_group_siblings_cd_miss_on_design_14581_is_unsafe():
    """The committed seven-group sibling (lockfiles/paper-ext-seven/): CD at 38 m/s on design
    14581 lies above its upper bound, the one miss of that design, on the unsafe side."""
    v = json.loads((LOCKS / "paper-ext-seven" / "metrics" / "verify.json").read_text())
    hit = [r for r in v["joint_misses"]["support_normalised_95"] if r["candidate_id"] == 14581]
    assert [(r["target"], r["V"]) for r in hit] == [("CD", 38.0)] and hit[0]["truth"] > hit[0]["hi"]
    side, meaning = sections.verification.miss_side("CD", hit[0]["truth"], hit[0]["lo"], hit[0]["hi"])
    assert side == "unsafe" and "more drag" in meaning
    miss_side = sections.verification.miss_side
    sides = {(r["candidate_id"], r["target"], r["V"]): miss_side(r["target"], r["truth"], r["lo"], r["hi"])[0]
             for r in v["joint_misses"]["support_normalised_95"]}
    assert sides[(13626, "CD", 38.0)] == "safe" and sides[(13550, "N_r", 45.0)] == "safe"
    assert sides[(2475, "Cm_alpha", 38.0)] == "unsafe"


def test_every_listed_miss_carries_its_side(study):
    s = copy_module.copy(study)
    s.metrics = copy_module.deepcopy(study.metrics)
    s._cache = study._cache
    s.metrics["verify"]["joint_misses"] = {"global_joint_95": [
        {"V": 38.0, "candidate_id": 14581, "target": "CD", "truth": 0.0201, "lo": 0.0180, "hi": 0.0200},
        {"V": 45.0, "candidate_id": 13626, "target": "Cl_p", "truth": -0.70, "lo": -0.60, "hi": -0.45}]}
    t = sections.verification.external_misses(s)
    assert t.columns[6] == "Side"
    cd = next(r for r in t.rows if r[1] == "14581")
    clp = next(r for r in t.rows if r[1] == "13626")
    assert cd[6] == "unsafe" and "above the upper bound" in cd[7]
    assert clp[6] == "safe" and "below the lower bound" in clp[7]
    assert "Listed misses on the unsafe side: 1." in t.note
    # the paper's two misses (§4.5.2) are listed as paper rows, both CD at 38 m/s above the upper bound
    theirs = [t.rows[i] for i in sorted(t.paper_rows)]
    assert [(r[1], r[3], r[6]) for r in theirs] == [("12349", "CD", "unsafe"), ("16074", "CD", "unsafe")]
    assert all(r[6] in ("safe", "unsafe") for r in sections.verification.external_misses(study).rows if r[1].isdigit())


def test_headline_names_the_interval_method(study):
    rep = build(study)
    labels = dict(rep.headline)
    assert not any(k.startswith("Certificate joint coverage") for k in labels)
    assert "Global joint coverage (95%), the search's certificate" in labels
    # a search certified by another method: the global joint interval is not called the search's certificate
    s = copy_module.copy(study)
    s.metrics = copy_module.deepcopy(study.metrics)
    s.metrics["search"]["certificate"] = {"method": "support_normalised", "level": 0.95}
    g = s.metrics["evaluate"]["coverage"]["global_joint"]
    s.metrics["evaluate"]["coverage"]["support_normalised"] = {**copy_module.deepcopy(g), "ood": 0.9052,
                                                               "by_level": {"95": {**g["by_level"]["95"], "ood": 0.9052}}
                                                               if "by_level" in g else {}}
    if "by_level" not in g:
        del s.metrics["evaluate"]["coverage"]["support_normalised"]["by_level"]
    items = dict(_headline(type("R", (), {"study": s})()))
    assert "Global joint coverage (95%)" in items
    assert items["Search certificate joint coverage (Support-normalised, 95%)"].endswith("OOD 90.52%")


def test_differences_state_the_papers_directional_signs(study):
    rows = {a: p for a, p, _ in differences(study)}
    d = rows["Directional objective"]
    assert "Eq. E9" in d and "penalises N_β^L < 0" in d and "wants N_β > 0" in d
    assert "Tornado's signs" not in d
    # Tornado's internals are attributed to docs/conventions.md, not to the paper
    for aspect in ("Axes and lateral signs", "Directional stability", "Root shear", "Root twist moment",
                   "Root bending arms", "Twist on a tapered wing", "Stability derivatives"):
        assert "per docs/conventions.md" in rows[aspect], aspect
    assert "Desired signs N_beta > 0 and N_r < 0" in rows["Directional stability"]


def test_paper_constants_match_the_seed():
    """Every number added for issue 30 appears in the paper's LaTeX source as written."""
    seed = Path(__file__).resolve().parents[1].parent / "shared" / "seed" / "000_387cd23dcf9c983c.txt"
    if not seed.is_file():
        pytest.skip("the paper's source is not beside this checkout")
    text = seed.read_text(encoding="utf-8")
    for s in ("29.81 and 105.19", "7.20 and 15.44", "2.71379 and 3.33918", "2.85234, 3.34180, 3.92571, and 5.96246",
              "1.195406, 1.283027, and 1.381042", "7,163", "2.683", "1.687", "(0.438288,0.0020535)",
              "(0.465921,0.0022071)", "(0.502253,0.0025068)", "5.14$^\\circ$", "7.31$^\\circ$", "1.73--2.81",
              "4.70\\%", "5.0\\times10^{-10}", "96.67\\% coverage", "0.0199305", "0.0196182", "0.0196731",
              "0.0196406", "0.274 for candidate 12349", "13595 became dominated by candidate 8371"):
        assert s in text, s
    assert paper.QUANTILES == {"global_90": 2.71379, "global_95": 3.33918}
    assert paper.FRONT_RANGES == {"J_D": (29.81, 105.19), "J_B": (7.20, 15.44)}
