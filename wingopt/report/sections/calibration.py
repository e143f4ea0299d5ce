"""The report's calibration and support section: joint coverage and width of the
paper's four interval methods (Table 6), the spread–error correlation (§4.1), the
conformal quantiles and support scores (§3.8–3.9, §4.2, App. D), their figures, and,
beyond the paper, the shift-aware certificates of a study that fits them
(``calibrate.shift_methods``)."""

from __future__ import annotations

import numpy as np

from wingopt.report import paper
from wingopt.report import registry as R
from wingopt.report.data import coverage_at_95, methods_with_shift
from wingopt.report.names import METHOD_NAMES, PARTITION_NAMES, SHIFT_METHOD_NAMES
from wingopt.report.plot import COLOURS, Plot, new_figure
from wingopt.report.study import Study
from wingopt.report.table import DASH, Table, make_table, num, pct, quantity_table


#: OOD categories chosen by label values: a shift in the outputs that no covariate weighting sees.
LABEL_SELECTED = ("dynamics_sign_boundaries", "extreme_root_loads")


# ----------------------------------------------------------------------- tables

@R.table("evaluate")
def coverage(s: Study) -> Table:
    cov, level = coverage_at_95(s)
    rows = []
    for key, name in METHOD_NAMES.items():
        c, p = cov[key], paper.COVERAGE[key]
        rows.append([name, num(c["id"]), num(p[0]), num(c["ood"]), num(p[1]), num(c["id_width"]), num(p[2]),
                     num(c["ood_width"]), num(p[3])])
    return make_table("coverage", f"Joint coverage and mean normalised width at {level:.0%}", "Table 6",
                      ["Method", "ID coverage", "paper", "OOD coverage", "paper ", "ID width", "paper  ",
                       "OOD width", "paper   "], rows,
                      "Joint coverage of the 14 optimisation outputs; width in units of the training sd. The global "
                      "joint interval is the optimisation certificate; support-Mondrian is a diagnosis.")


@R.table("evaluate")
def spread_error(s: Study) -> Table:
    c = s.m("evaluate")["spread_error_correlation"]
    rows = [[t, num(c["pearson"]["per_target"][t], ".3f"), num(c["spearman"]["per_target"][t], ".3f")]
            for t in c["pearson"]["per_target"]]
    rows.append(["range over targets", "{:.3f} – {:.3f}".format(c["pearson"]["min"], c["pearson"]["max"]),
                 "{:.3f} – {:.3f}".format(c["spearman"]["min"], c["spearman"]["max"])])
    lo, hi = paper.SPREAD_ERROR
    return make_table("spread_error", "Ensemble spread against absolute ID-test error", "§4.1",
                      ["Target", "Pearson", "Spearman"], rows,
                      "Correlation of the member spread with |mean − truth| per target on the sealed ID test "
                      f"(evaluate). "
                      f"Paper: {lo:.3f}–{hi:.3f} (a weak correlation: the spread needs calibration).")


@R.table("calibrate")
def calibration_constants(s: Study) -> Table:
    """The conformal quantiles, the support thresholds and the support scores the paper's
    text states (§3.8, §3.9, §4.2, App. D), beside this study's (calibrate.metrics)."""
    c = s.m("calibrate")
    q, sup = c["quantiles"], c["support"]
    bins = ("best-supported", "second", "third", "most distant")
    rows = [["Global max-score quantile, 90%", num(q.get("global_90"), ".5f"),
             num(paper.QUANTILES["global_90"], ".5f")],
            ["Global max-score quantile, 95% (the certificate's)", num(q.get("global_95"), ".5f"),
             num(paper.QUANTILES["global_95"], ".5f")]]
    rows += [[f"Support-Mondrian 95% quantile, {b} bin", num(v, ".5f"), num(p, ".5f")]
             for b, v, p in zip(bins, q.get("support_95", [None] * 4), paper.SUPPORT_QUANTILES_95)]
    th = c["support_thresholds"]
    rows += [[f"Support threshold: calibration d20 {k}" + (" (the support limit)" if k == "p95" else ""),
              num(th.get(k), ".6f"), num(paper.SUPPORT_THRESHOLDS[k], ".6f")] for k in ("p50", "p80", "p95")]
    ood = sup["ood"]
    far = round(ood["bin_shares"][-1] * ood["n"])
    rows += [["Structured-OOD rows in the most distant support bin",
              f"{far:,} of {ood['n']:,} ({pct(ood['bin_shares'][-1], 1)})",
              f"{paper.OOD_FAR_BIN:,} of {paper.OOD_ROWS:,} ({pct(paper.OOD_FAR_BIN / paper.OOD_ROWS, 1)})"],
             ["Largest d20 of the structured-OOD rows", num(ood["max"], ".3f"), num(paper.SUPPORT_MAX["ood"], ".3f")],
             ["Largest d20 of the calibration rows", num(sup["calibration"]["max"], ".3f"),
              num(paper.SUPPORT_MAX["calibration"], ".3f")]]
    return quantity_table("calibration_constants", "Conformal quantiles and support scores",
                          "§3.8–3.9, §4.2, App. D", rows,
                          "Quantiles of the maximum normalised calibration score over the 14 optimisation outputs (Eq. "
                          "D3); support bins bounded by the calibration d20 percentiles p50, p80 and p95 (the support "
                          "limit of the search). d20: mean distance to the 20 nearest training rows in standardised "
                          "features.")


@R.table("evaluate", only="shift")
def shift_coverage(s: Study) -> Table | None:
    """The paper's four methods beside the shift-aware ones: ID and OOD joint coverage,
    the share declared not certifiable (counted as misses), widths over finite intervals."""
    methods = methods_with_shift(s)
    if methods is None:
        return None
    cov, level = coverage_at_95(s)
    rows = []
    for key, name in methods.items():
        c = cov[key]
        rows.append([name, num(c["id"]), pct(c.get("id_not_certifiable", 0.0)), num(c["ood"]),
                     pct(c.get("ood_not_certifiable", 0.0)), num(c["id_width"]), num(c["ood_width"])])
    return make_table("shift_coverage", f"Shift-aware certificates beside the paper's methods at {level:.0%}",
                      "beyond the paper: physics priors and shift-aware certificates",
                      ["Method", "ID coverage", "ID not certifiable", "OOD coverage", "OOD not certifiable", "ID width",
                       "OOD width"], rows,
                      "Joint coverage of the 14 optimisation outputs; a point declared not certifiable (infinite "
                      "interval) counts as a miss; widths are over finite intervals, in training sd. The weighted "
                      "certificate is valid under covariate shift (Tibshirani et al., 2019); support-normalised only "
                      "under exchangeability, its width grows with d20.")


@R.table("evaluate", only="shift")
def shift_categories(s: Study) -> Table | None:
    """Per OOD category: coverage (and not-certifiable share) and width of every method."""
    methods = methods_with_shift(s)
    if methods is None:
        return None
    cov = s.m("evaluate")["coverage"]
    rows = []
    for cat in sorted(cov["global_joint"]["ood_category"]):
        label = " (by labels)" if cat in LABEL_SELECTED else ""
        for key, name in methods.items():
            c = cov[key]
            width = c.get("ood_category_width", {}).get(cat)
            rows.append([cat.replace("_", " ") + label, name, num(c["ood_category"][cat]),
                         pct(c.get("ood_category_not_certifiable", {}).get(cat, 0.0)),
                         num(width) if width is not None else DASH])
    return make_table("shift_categories", "Coverage and width per OOD category",
                      "beyond the paper: physics priors and shift-aware certificates",
                      ["Category", "Method", "Joint coverage", "Not certifiable", "OOD width"], rows,
                      "Categories marked 'by labels' are selected by output values (extreme root loads; closeness of "
                      "F_YV, N_beta, N_r to a sign change): a shift in the outputs that no covariate weighting can "
                      "see. There a certificate promises only what its calibration rows' scores say; weighted coverage "
                      "there is not guaranteed. Widths are given for the methods that report them per category.")


# ---------------------------------------------------------------------- figures

@R.figure("evaluate")
def joint_coverage(s: Study) -> Plot:
    cov, level = coverage_at_95(s)
    keys = list(METHOD_NAMES)
    x = np.arange(len(keys))
    fig = new_figure()
    ax = fig.add_subplot()
    for off, subset, j, alpha in ((-0.2, "id", 0, 1.0), (0.2, "ood", 1, 0.55)):
        ax.bar(x + off, [cov[k][subset] for k in keys], width=0.38, color=[COLOURS[k] for k in keys], alpha=alpha)
        ax.scatter(x + off, [paper.COVERAGE[k][j] for k in keys], marker="_", s=300, color="black", zorder=3,
                   label="paper" if subset == "id" else None)
    ax.axhline(level, color="red", ls="--", lw=1, label=f"nominal {level:.0%}")
    ax.set_xticks(x, [METHOD_NAMES[k] for k in keys])
    ax.set(ylim=(0, 1.02), ylabel="joint coverage of the 14 outputs [-]",
           title="Joint coverage, ID test (solid) and structured OOD (pale)")
    ax.legend(loc="upper left")
    return Plot("joint_coverage", "Joint-coverage bars",
                f"Simultaneous coverage at {level:.0%} nominal on the sealed tests; black bars: the paper.", fig)


@R.figure("evaluate")
def coverage_width(s: Study) -> Plot:
    cov, level = coverage_at_95(s)
    fig = new_figure()
    ax = fig.add_subplot()
    for k, name in METHOD_NAMES.items():
        c, p = cov[k], paper.COVERAGE[k]
        ax.plot([c["id_width"], c["ood_width"]], [c["id"], c["ood"]], color=COLOURS[k], lw=0.8)
        ax.scatter(c["id_width"], c["id"], color=COLOURS[k], marker="o", s=40, label=f"{name}")
        ax.scatter(c["ood_width"], c["ood"], color=COLOURS[k], marker="s", s=40)
        ax.scatter([p[2], p[3]], [p[0], p[1]], facecolors="none", edgecolors=COLOURS[k], marker="D", s=40)
    ax.scatter([], [], facecolors="none", edgecolors="black", marker="D", label="paper (hollow)")
    ax.set(xlabel="mean normalised interval width [training sd]", ylabel="joint coverage [-]", ylim=(0, 1.02),
           title="Coverage versus width (circles ID, squares OOD)")
    ax.legend(loc="lower right")
    return Plot("coverage_width", "Coverage versus width",
                f"Each method's ID and OOD joint coverage at {level:.0%} against its mean width; hollow diamonds: "
                "the paper (95%).",
                fig)


@R.figure("calibrate")
def support_ecdf(s: Study) -> Plot:
    t = s.table("calibrate.support").to_pydict()
    part, d20 = np.asarray(t["partition"]), np.asarray(t["d20"])
    thr = s.m("calibrate")["support_thresholds"]
    fig = new_figure()
    ax = fig.add_subplot()
    for p, name in PARTITION_NAMES.items():
        v = np.sort(d20[part == p])
        if v.size:
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", color=COLOURS[p], label=f"{name} ({v.size:,})")
    for k, v in sorted(thr.items(), key=lambda kv: kv[1]):
        ax.axvline(v, color="black", ls="--", lw=0.8)
        ax.text(v, 0.02, f" {k}", rotation=90, va="bottom", fontsize=7)
    ax.set(xlabel="support score d20 [standardised feature distance]", ylabel="cumulative fraction [-]",
           title="Support-score ECDF per partition")
    ax.legend(loc="lower right")
    return Plot("support_ecdf", "Support-score ECDF",
                "Empirical distributions of the 20-nearest-neighbour score; dashed: the calibration percentiles that "
                "bound the four support bins.", fig)


@R.figure("evaluate")
def ood_category_coverage(s: Study) -> Plot:
    cov = s.m("evaluate")["coverage"]
    cats = sorted(cov["global_joint"]["ood_category"])
    x = np.arange(len(cats))
    fig = new_figure(7.2, 3.8)
    ax = fig.add_subplot()
    # the paper's four methods, then the shift-aware ones when calibrate fitted them
    methods = {**METHOD_NAMES, **{k: v for k, v in SHIFT_METHOD_NAMES.items() if k in cov}}
    w = 0.8 / len(methods)
    for i, (k, name) in enumerate(methods.items()):
        ax.bar(x - 0.4 + w * (i + 0.5), [cov[k]["ood_category"][c] for c in cats], width=w, color=COLOURS[k],
               label=name)
    ax.axhline(s.m("evaluate").get("certificate_level", 0.95), color="red", ls="--", lw=1)
    ax.set_xticks(x, [c.replace("_", " ") for c in cats], rotation=20, ha="right")
    ax.set(ylim=(0, 1.22), yticks=np.linspace(0, 1, 6), ylabel="joint coverage [-]",
           title="Structured-OOD joint coverage by category")
    ax.legend(ncols=4, loc="upper center")
    return Plot("ood_category_coverage", "OOD coverage by category",
                f"Joint coverage of each OOD category at the certificate level "
                f"({s.m('evaluate').get('certificate_level', 0.95):.0%}, dashed).", fig)


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("calibration", "Calibration and support",
                    coverage, spread_error, calibration_constants, joint_coverage, coverage_width, support_ecdf,
                    ood_category_coverage, shift_coverage, shift_categories)
