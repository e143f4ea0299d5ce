"""The report's tables: this study's numbers beside the paper's published ones.

Each builder takes a checked :class:`~wingopt.report.study.Study` and returns a
:class:`Table`; the registry ``TABLES`` names the stages each one needs, so an
incomplete study renders the tables it can and lists the others as missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wingopt.report import paper
from wingopt.report.study import Study

DASH = "—"

MODEL_NAMES = {"physics_ensemble": "Physics ensemble", "physics_single": "Physics single", "lightgbm": "LightGBM",
               "compact_mlp": "Compact MLP", "ridge": "Ridge"}
METHOD_NAMES = {"raw": "Raw ensemble", "marginal": "Marginal normalised", "global_joint": "Global joint",
                "support_mondrian": "Support-Mondrian"}
EXTERNAL_METHOD_NAMES = {"raw_95": "Raw ensemble 95%", "global_joint_90": "Global joint 90%",
                         "global_joint_95": "Global joint 95%", "support_mondrian_95": "Support-Mondrian 95%"}
PARTITION_NAMES = {"train": "Training", "validation": "Validation", "calibration": "Calibration",
                   "id_test": "ID test", "hidden": "Hidden candidate pool", "ood": "Structured OOD"}
SCREEN_NAMES = {"lift": "Robust lift at all speeds", "signs": "Derivative signs at all speeds",
                "support": "Support at all speeds", "shear": "Root-shear limit at all speeds",
                "twist": "Root-twist limit at all speeds", "all": "All hard constraints",
                "nondominated": "Nondominated geometries", "frozen": "Frozen representatives"}
CONSTRAINT_NAMES = {"lift": "Lift within the tolerance of W", "signs": "Cm_alpha < 0, Cl_p < 0 and Cm_q < 0",
                    "support": "Input-state support below the frozen limit",
                    "shear": "Root-shear coefficient below its frozen limit",
                    "twist": "Root-twist coefficient below its frozen limit",
                    "all": "All hard constraints simultaneously"}
ROLE_NAMES = {"min_drag": "Minimum drag", "min_bending": "Minimum bending",
              "min_directional": "Best directional compromise", "knee": "Balanced knee", "diverse": "Diverse Pareto"}
NAMED_ROLES = ("min_drag", "min_bending", "min_directional", "knee")
#: The paper's digits in Table 9, used for both columns.
DECODED_FORMATS = {"L": ".3f", "D": ".3f", "F_root": ".3f", "M_bend": ".2f", "M_twist": ".4f"}
DECODED_NAMES = {"L": "Lift", "D": "Drag", "F_root": "Root shear", "M_bend": "Root bending", "M_twist": "Root twist"}


@dataclass
class Table:
    """A rendered table: cells are already formatted strings."""

    key: str
    title: str
    source: str  # the paper's table it mirrors
    columns: list[str]
    rows: list[list[str]]
    note: str = ""
    paper_columns: set[int] = field(default_factory=set)  # indices of columns holding the paper's values
    paper_rows: set[int] = field(default_factory=set)  # indices of rows holding the paper's values


def num(x, fmt: str = ".4f") -> str:
    """``x`` formatted, or a dash when it is absent or not finite."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return DASH
    return format(x, fmt)


def pct(x, digits: int = 2) -> str:
    return DASH if x is None else f"{100 * x:.{digits}f}%"


def count(x) -> str:
    return DASH if x is None else f"{int(x):,}"


def _paper_cols(columns: list[str]) -> set[int]:
    return {i for i, c in enumerate(columns) if c.startswith("paper")}


def _table(key, title, source, columns, rows, note="") -> Table:
    return Table(key, title, source, columns, rows, note, _paper_cols(columns))


# ------------------------------------------------------------------ data and models

def partitions(s: Study) -> Table:
    sizes = s.m("split")["sizes"]
    n = sum(sizes.values())
    rows = [[PARTITION_NAMES[p], count(sizes.get(p)), pct(sizes.get(p, 0) / n), count(paper.PARTITIONS[p]),
             pct(paper.PARTITIONS[p] / paper.N_CASES)] for p in PARTITION_NAMES]
    rows.append(["Total", count(n), pct(1.0), count(paper.N_CASES), pct(1.0)])
    return _table("partitions", "Frozen data partitions", "Table 4",
                  ["Partition", "Rows", "Fraction", "paper rows", "paper fraction"], rows,
                  "Partition sizes scale with the number of cases in the proportions of paper Table 4.")


def benchmark(s: Study) -> Table:
    models, nr = s.m("train")["models"], s.m("evaluate")["nrmse"]
    selected = s.m("train").get("selected")
    rows = []
    for key, name in MODEL_NAMES.items():
        m, p = models[key], paper.BENCHMARK[key]
        here = [m["val_nrmse"], m["boundary"], m["rank"], m["score"], nr[key]["id"], nr[key]["ood"]]
        cells = []
        for h, q in zip(here, p):
            cells += [num(h, ".5f"), num(q, ".5f")]
        rows.append([name + (" (selected)" if key == selected else "")] + cells)
    cols = ["Model"]
    for c in ("Val.", "Boundary", "Rank", "Score", "ID", "OOD"):
        cols += [c, f"paper {c}"]
    return _table("benchmark", "Surrogate benchmark", "Table 5", cols, rows,
                  "NRMSE averaged over the 16 outputs, normalised by the training sd; Boundary: near-boundary "
                  "sign accuracy; Rank: ranking statistic; Score: validation compound (paper Eq. 12). "
                  "ID and OOD are the sealed test partitions, read once by evaluate.")


def coverage_at_95(s: Study) -> tuple[dict[str, dict], float]:
    """evaluate's coverage and width of each method at 95%, the paper's level (at the
    certificate level if 95% was not calibrated), and that level."""
    cov, ev = s.m("evaluate")["coverage"], s.m("evaluate")
    if all("95" in v.get("by_level", {}) for v in cov.values()):
        return {k: v["by_level"]["95"] for k, v in cov.items()}, 0.95
    return cov, ev.get("certificate_level", 0.95)


def coverage(s: Study) -> Table:
    cov, level = coverage_at_95(s)
    rows = []
    for key, name in METHOD_NAMES.items():
        c, p = cov[key], paper.COVERAGE[key]
        rows.append([name, num(c["id"]), num(p[0]), num(c["ood"]), num(p[1]), num(c["id_width"]), num(p[2]),
                     num(c["ood_width"]), num(p[3])])
    return _table("coverage", f"Joint coverage and mean normalised width at {level:.0%}", "Table 6",
                  ["Method", "ID coverage", "paper", "OOD coverage", "paper ", "ID width", "paper  ",
                   "OOD width", "paper   "], rows,
                  "Joint coverage of the 14 optimisation outputs; width in units of the training sd. The global "
                  "joint interval is the optimisation certificate; support-Mondrian is a diagnosis.")


# ------------------------------------------------------------------------ search

def screening_counts(s: Study) -> dict[str, int]:
    """Geometries passing each screen, nondominated, and frozen (once freeze has run)."""
    m = s.m("search")
    counts = dict(m["counts"], nondominated=m["nondominated"])
    if s.has("freeze"):
        counts["frozen"] = s.m("freeze")["n_designs"]
    return counts


def screening(s: Study) -> Table:
    m = s.m("search")
    n = m["n_geometries"]
    counts = screening_counts(s)
    n_trim = m["counts_trimmed"]["n_trimmed"]
    trimmed = {k: v["count"] for k, v in m["counts_trimmed"].items() if k != "n_trimmed"}
    trimmed.update({k: counts[k] for k in ("nondominated", "frozen") if k in counts})  # all of them trim
    rows = [[SCREEN_NAMES[k], count(counts.get(k)), pct(counts[k] / n) if k in counts else DASH,
             count(trimmed.get(k)), pct(trimmed[k] / n_trim) if k in trimmed and n_trim else DASH,
             count(paper.SCREENING[k]), pct(paper.SCREENING[k] / paper.N_GEOMETRIES)] for k in SCREEN_NAMES]
    note = (f"Of {n:,} scrambled-Sobol geometries (paper: {paper.N_GEOMETRIES:,}). Counts are independent, not "
            f"sequential. {m['untrimmable']:,} geometries cannot be trimmed within the alpha range at some speed "
            f"and fail every screen here; 'among trimmed' counts each screen over the {n_trim:,} geometries that trim "
            "at every speed, the comparable quantity to the paper's counts, in which every geometry passes the sign "
            "screen." + _settings_note(s))
    return _table("screening", "Screening counts of the three-speed search", "Table 7",
                  ["Screen", "Geometries", "Fraction", "Among trimmed", "fraction of trimmed", "paper geometries",
                   "paper fraction"], rows, note)


def _settings_note(s: Study) -> str:
    """Where the study's screening settings differ from the paper's baseline."""
    p = s.params("search", "search") or {}
    here = {"lift tolerance": (p.get("lift_tolerance"), paper.BASELINE[2], "{:.0%}"),
            "load percentile": (p.get("load_percentile"), paper.BASELINE[3], "Q{:g}"),
            "support percentile": (p.get("support_percentile"), paper.SUPPORT_PERCENTILE, "p{:g}"),
            "certificate level": (p.get("level"), paper.BASELINE[1], "{:.0%}")}
    diff = [f"{k} {f.format(a)} (paper {f.format(b)})" for k, (a, b, f) in here.items() if a is not None and a != b]
    return (" This study screens with " + ", ".join(diff) + ".") if diff else ""


def designs_by_role(s: Study) -> dict[str, dict]:
    """The frozen design holding each named role (the first, in freeze's rank order)."""
    d = s.table("freeze.designs").to_pylist()
    out = {}
    for role in NAMED_ROLES:
        hits = [r for r in d if role in r["roles"].split("+")]
        if hits:
            out[role] = hits[0]
    return out


#: The objective of each minimum role.
ROLE_OBJECTIVES = {"min_drag": "J_D", "min_bending": "J_B", "min_directional": "J_dir"}


def _constant_tie(s: Study, role: str) -> str | None:
    """For a minimum role whose objective is constant on the front (freeze's ``ties``): the tie, in words."""
    t = s.m("freeze").get("ties", {}).get(ROLE_OBJECTIVES.get(role, ""), {})
    if not t.get("constant"):
        return None
    return f"{ROLE_OBJECTIVES[role]} is the same for all {t['at_minimum']} front designs"


def tie_note(ties: dict, what: str) -> str:
    """Sentences naming each objective that ties at its minimum (``{objective: {at_minimum | ids, constant}}``)."""
    out = []
    for o, t in ties.items():
        n = t.get("at_minimum", len(t.get("ids", [])))
        if t.get("constant"):
            out.append(f"{o} is constant over the {what}, so no design is its minimum.")
        elif n > 1:
            out.append(f"{o}: {n} of the {what} share its minimum (a tie, broken by the rule in docs/search.md).")
    return (" " + " ".join(out)) if out else ""


def representatives(s: Study) -> Table:
    named = designs_by_role(s)
    rows = []
    for role in NAMED_ROLES:
        p = paper.REPRESENTATIVES[role]
        r = named.get(role)
        tie = _constant_tie(s, role)
        here = ([f"tie: {tie}"] + [DASH] * 7) if r is None and tie else [DASH] * 8 if r is None else [
            str(r["candidate_id"]), num(r["c_r"], ".3f"), num(r["span"], ".3f"), num(r["taper"], ".3f"),
            num(r["sweep"], ".3f"), num(r["J_D"], ".2f"), num(r["J_B"] / 1e3, ".2f"), num(r["J_dir"], ".3f")]
        rows.append([ROLE_NAMES[role], "this study"] + here)
        rows.append(["", "paper", str(p[0])] + [num(v, f) for v, f in zip(p[1:], (".3f",) * 4 + (".2f", ".2f", ".3f"))])
    t = _table("representatives", "The four named frozen representatives", "Table 8",
               ["Role", "Study", "ID", "c_r [m]", "2b [m]", "taper", "sweep [deg]", "J_D [N]", "J_B [kN m]",
                "J_dir"], rows,
               "Conservative objectives at the certificate level; 2b is the full span. One design may hold "
               "several roles." + tie_note(s.m("freeze").get("ties", {}), "front designs"))
    t.paper_rows = set(range(1, len(rows), 2))
    return t


def sensitivity(s: Study) -> Table:
    sens = s.m("search")["sensitivity"]
    rows = []
    for key, v in sorted(sens.items(), key=lambda kv: _scenario_order(*kv)):
        p = _paper_scenario(s, key, v)
        rows.append([_scenario_name(key, v), count(v["feasible"]), count(v["nondominated"]),
                     count(p[0]) if p else DASH, count(p[1]) if p else DASH])
        if key == "directional_margin_0":
            m = s.m("search")
            sc = m["scales"]
            rows.append([f"Directional margin τ = ({sc['tau_beta']:.3g}, {sc['tau_r']:.3g}), the baseline",
                         count(m["feasible"]), count(m["nondominated"]), DASH, DASH])
    return _table("sensitivity", "Optimisation-setting sensitivity over the same geometries", "Table G3",
                  ["Scenario", "Hard-feasible", "Nondominated", "paper hard-feasible", "paper nondominated"], rows,
                  "The same trim, means and spreads re-screened. The paper's row is shown where its settings "
                  "(interval, lift tolerance, load percentile, support limit) are the scenario's; a dash: the paper "
                  "has no such scenario. The paper's objective is Eq. E9, i.e. τ = 0: its nondominated counts compare "
                  "with the τ = 0 row; every other row here uses the declared directional margin, which changes the "
                  "nondominated count but not the feasible set." + _settings_note(s))


def _paper_scenario(s: Study, key: str, v: dict) -> tuple[int, int] | None:
    """The paper's (feasible, nondominated) of the G3 row with this scenario's settings."""
    p = s.params("search", "search") or {}
    if p.get("support_percentile") != paper.SUPPORT_PERCENTILE:
        return None
    load = float(key[len("load_q"):]) if key.startswith("load_q") else p.get("load_percentile")
    mine = (v["method"], v["level"], v["limits"]["lift_tolerance"], load, v["limits"]["support"] is not None)
    same = lambda a, b: a == b or (isinstance(a, float) and isinstance(b, float) and abs(a - b) < 1e-9)  # noqa: E731
    hits = [k for k, theirs in paper.SENSITIVITY_SETTINGS.items() if all(same(a, b) for a, b in zip(mine, theirs))]
    if not hits:
        return None
    return paper.SENSITIVITY[key if key in hits else hits[0]]


def _scenario_order(key: str, v: dict) -> tuple:
    """Paper G3's order: mean-only, global levels, without support, lift tolerances, loads."""
    lim = v.get("limits", {})
    for i, prefix in enumerate(("mean_only", "global_joint_", "no_support_limit", "lift_tolerance_", "load_q",
                                "directional_margin_")):
        if key.startswith(prefix):
            return (i, v.get("level") or 0.0, lim.get("lift_tolerance", 0.0), lim.get("shear", 0.0), key)
    return (9, key)


def _scenario_name(key: str, v: dict) -> str:
    lim = v.get("limits", {})
    if key == "mean_only":
        return "Mean-only bounds"
    if key == "no_support_limit":
        return f"{v['level']:.0%} without support limit"
    if key.startswith("global_joint_"):
        return f"Global joint {v['level']:.0%}"
    if key.startswith("lift_tolerance_"):
        return f"Lift tolerance {lim.get('lift_tolerance', 0):.0%}"
    if key.startswith("load_q"):
        return f"Load limits Q{key[len('load_q'):]}"
    if key == "directional_margin_0":
        return "Directional margin τ = 0 (paper Eq. E9)"
    return key


def directional(s: Study) -> Table:
    """The directional objective: sign coexistence (paper §4.3, Fig. 18), the declared margins, their
    coefficient forms, and how many front designs J_dir keeps."""
    m, p = s.m("search"), paper.DIRECTIONAL
    d, c = m["directional"], s.m("calibrate").get("directional", {})
    cf, cr = d["certified_feasible"], d["certified_front"]
    rows = [["Training rows with N_beta > 0 / N_r < 0 / both", _shares(d, "train_share_{}_sign"),
             _shares(p, "train_{}", ("n_beta", "n_r", "both"))],
            ["Training rows meeting the declared margins (N_beta ≥ req. / N_r ≤ req. / both)",
             _shares(d, "train_share_{}"), DASH],
            ["Hidden pool certified at the certificate level (signs)",
             _shares(c, "hidden_{}_certified", ("n_beta", "n_r", "both")) if c else DASH,
             _shares(p, "hidden_{}", ("n_beta", "n_r", "both"))],
            ["Hard-feasible geometries certified, margins / signs", _shares(cf["margin"]) + "; " + _shares(cf["sign"]),
             DASH],
            ["Front geometries certified, margins / signs", _shares(cr["margin"]) + "; " + _shares(cr["sign"]), DASH],
            ["Margins τ_β, τ_r [-]", f"{m['scales']['tau_beta']:.4g}, {m['scales']['tau_r']:.4g} ({d['margin']})",
             "0, 0"],
            ["Required N_beta [N m/rad], N_r [N m s/rad]", f"{d['n_beta_required']:.4g}, {d['n_r_required']:.4g}",
             "0, 0"],
            ["Cn_beta, Cn_r of the training rows at those shares", f"{d['train_cn_beta_at_share']:.4g}, "
             f"{d['train_cn_r_at_share']:.4g}", DASH],
            ["Training median Cn_beta, Cn_r", f"{d['train_cn_beta_median']:.4g}, {d['train_cn_r_median']:.4g}", DASH],
            ["Scales s_Nβ, s_Nr", f"{m['scales']['s_n_beta']:.4g}, {m['scales']['s_n_r']:.4g}",
             f"{paper.DIRECTIONAL_SCALES['s_n_beta']:.4g}, {paper.DIRECTIONAL_SCALES['s_n_r']:.4g}"],
            ["J_dir on the front (min – max)", "{:.4g} – {:.4g}".format(*m["front_ranges"]["J_dir"])
             if m["front_ranges"]["J_dir"] else DASH, "{:.3f} – {:.3f} (named four)".format(*paper.J_DIR_NAMED)],
            ["Front designs nondominated only because of J_dir",
             f"{m['front_structure']['nondominated_only_by_J_dir']:,} of {m['nondominated']:,}", DASH]]
    return _table("directional", "Directional objective: sign coexistence and declared margins", "§4.3, Fig. 18, Eq. E9",
                  ["Quantity", "This study", "paper"], rows,
                  "Standard body axes: N_beta > 0 (weathercock stable) and N_r < 0 (yaw damped) are desired. "
                  "J_dir = max_k max(0, τ_β − N_β^L/s_Nβ, τ_r + N_r^U/s_Nr); τ = 0 is the paper's Eq. E9. "
                  "Cn_beta = "
                  "N_beta/(qSB), Cn_r = N_r 2V/(qSB²), B = 2b. Shares: N_beta / N_r / both.")


def _shares(d: dict, fmt: str = "{}", keys=("beta", "r", "both")) -> str:
    names = {"beta": "n_beta", "r": "n_r", "both": "both"} if fmt == "{}" else {}
    return " / ".join(pct(d[fmt.format(names.get(k, k))]) for k in keys)


def spread_error(s: Study) -> Table:
    c = s.m("evaluate")["spread_error_correlation"]
    rows = [[t, num(c["pearson"]["per_target"][t], ".3f"), num(c["spearman"]["per_target"][t], ".3f")]
            for t in c["pearson"]["per_target"]]
    rows.append(["range over targets", "{:.3f} – {:.3f}".format(c["pearson"]["min"], c["pearson"]["max"]),
                 "{:.3f} – {:.3f}".format(c["spearman"]["min"], c["spearman"]["max"])])
    lo, hi = paper.SPREAD_ERROR
    return _table("spread_error", "Ensemble spread against absolute ID-test error", "§4.1",
                  ["Target", "Pearson", "Spearman"], rows,
                  "Correlation of the member spread with |mean − truth| per target on the sealed ID test "
                  f"(evaluate). "
                  f"Paper: {lo:.3f}–{hi:.3f} (a weak correlation: the spread needs calibration).")


# ------------------------------------------------- numbers the paper's text states

def _range(lo_hi, fmt: str = ".2f", scale: float = 1.0) -> str:
    """``"lo – hi"`` of a (min, max) pair, or a dash when it is absent."""
    if not lo_hi or any(v is None for v in lo_hi):
        return DASH
    return f"{format(lo_hi[0] * scale, fmt)} – {format(lo_hi[1] * scale, fmt)}"


def calibration_constants(s: Study) -> Table:
    """The conformal quantiles, the support thresholds and the support scores the paper's
    text states (§3.8, §3.9, §4.2, App. D), beside this study's (calibrate.metrics)."""
    c = s.m("calibrate")
    q, sup = c["quantiles"], c["support"]
    bins = ("best-supported", "second", "third", "most distant")
    rows = [["Global max-score quantile, 90%", num(q.get("global_90"), ".5f"), num(paper.QUANTILES["global_90"], ".5f")],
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
    return _table("calibration_constants", "Conformal quantiles and support scores", "§3.8–3.9, §4.2, App. D",
                  ["Quantity", "This study", "paper"], rows,
                  "Quantiles of the maximum normalised calibration score over the 14 optimisation outputs (Eq. D3); "
                  "support bins bounded by the calibration d20 percentiles p50, p80 and p95 (the support limit of "
                  "the search). d20: mean distance to the 20 nearest training rows in standardised features.")


def front_and_limits(s: Study) -> Table:
    """The front's objective ranges (§4.3) and the frozen screening limits (§3.10, Eqs. E4–E6,
    App. G) beside this study's (search.metrics)."""
    m = s.m("search")
    fr, lim, loads = m["front_ranges"], m["limits"], m.get("load_limits", {})
    rows = [["J_D on the front, min – max [N]", _range(fr.get("J_D")), _range(paper.FRONT_RANGES["J_D"])],
            ["J_B on the front, min – max [kN m]", _range(fr.get("J_B"), scale=1e-3), _range(paper.FRONT_RANGES["J_B"])],
            ["J_dir on the front, min – max", _range(fr.get("J_dir"), ".3f"),
             _range(paper.J_DIR_NAMED, ".3f") + " (named four; the front's range is not stated)"],
            ["Lift tolerance", f"±{lim['lift_tolerance']:.0%} of W", f"±{paper.BASELINE[2]:.0%} of W"],
            ["Support limit d20", num(lim.get("support"), ".6f"), num(paper.SUPPORT_THRESHOLDS["p95"], ".6f")]]
    for q in ("q90", "q95", "q99"):
        here, theirs = loads.get(q, {}), paper.LOAD_LIMITS[q]
        base = " (the baseline)" if float(q[1:]) == paper.BASELINE[3] else ""
        rows.append([f"Root-shear limit C_shear at {q.upper()}{base}", num(here.get("shear"), ".6g"),
                     num(theirs[0], ".6g")])
        rows.append([f"Root-twist limit C_twist at {q.upper()}{base}", num(here.get("twist"), ".6g"),
                     num(theirs[1], ".6g")])
    return _table("front_and_limits", "Front ranges and frozen screening limits", "§3.10, §4.3, Eqs. E4–E6, App. G",
                  ["Quantity", "This study", "paper"], rows,
                  "J_D: mission-weighted conservative drag (Eq. E7); J_B: worst conservative root bending (Eq. E8); "
                  "ranges over the nondominated front. Load limits: training percentiles of |C_shear| and |C_twist|; "
                  "C_twist is about a different axis here (see Differences), so its limits do not compare.")


def named_trim(s: Study) -> Table:
    """Trim angles of the named four at each speed and the worst relative lift error of their
    certified lift intervals (§4.4, Fig. 20), from freeze's operating points."""
    op = s.table("freeze.operating_points").to_pylist()
    named = designs_by_role(s)
    speeds = sorted({r["V"] for r in op})
    alpha = {(r["candidate_id"], r["V"]): r["alpha"] for r in op}
    rows = []
    for role in NAMED_ROLES:
        d = named.get(role)
        cid = d["candidate_id"] if d else None
        a = [alpha.get((cid, v)) for v in speeds]
        decreasing = all(x is not None for x in a) and all(x > y for x, y in zip(a, a[1:]))
        p38 = paper.TRIM_38.get(role)
        rows.append([ROLE_NAMES[role], DASH if cid is None else str(cid)] + [num(x, ".2f") for x in a]
                    + ["yes" if decreasing else "no", num(p38, ".2f")])
    by_v = {v: [alpha[(d["candidate_id"], v)] for d in named.values() if (d["candidate_id"], v) in alpha]
            for v in speeds}
    rows.append(["Range of the named four", ""] + [_range((min(x), max(x))) if x else DASH for x in by_v.values()]
                + ["", f"{paper.TRIM_38['min_drag']:.2f} – {paper.TRIM_38['min_bending']:.2f} at 38 m/s; "
                       f"{_range(paper.TRIM_RANGE_52)} at 52 m/s"])
    cols = ["Role", "ID"] + [f"α at {v:g} m/s [deg]" for v in speeds] + ["Decreases with speed", "paper α at 38 m/s"]
    err = _named_lift_error(s, named)
    note = ("Mean-prediction trim angles (bisection on the aero head's CL) of the frozen operating points. The paper: "
            "the trim angle decreases with speed for all four. Largest worst-case relative lift error of the named "
            f"four's certified lift intervals: {pct(err)} (paper {paper.NAMED_LIFT_ERROR_MAX:.2%}).")
    return _table("named_trim", "Trim angles of the named representatives", "§4.4, Fig. 20", cols, rows, note)


def _named_lift_error(s: Study, named: dict) -> float | None:
    """max over the named four's operating points of max(|q S CL^L - W|, |q S CL^U - W|) / W,
    from freeze's bounds of its certificate (None when it has none for CL)."""
    cert = s.json("freeze.certificate")["certificate"]
    ids = {d["candidate_id"] for d in named.values()}
    qs = {(r["candidate_id"], r["point"]): r["q"] * r["S"] for r in s.table("freeze.operating_points").to_pylist()}
    w = s.m("search")["limits"]["weight"]
    errs = [max(abs(qs[(r["candidate_id"], r["point"])] * r[k] - w) for k in ("lo", "hi")) / w
            for r in s.table("freeze.bounds").to_pylist()
            if r["target"] == "CL" and r["candidate_id"] in ids and r["method"] == cert["method"]
            and abs(r["level"] - cert["level"]) < 1e-9]
    return max(errs) if errs else None


# ------------------------------------------------------------------------ verify

def method_order(key: str) -> tuple[int, str]:
    """The paper's order of the frozen interval methods (Table 10)."""
    names = list(EXTERNAL_METHOD_NAMES)
    return (names.index(key) if key in names else len(names), key)


def external_targets(s: Study) -> Table:
    t = s.table("verify.targets").to_pylist()
    rows = [[r["target"], r["unit"], num(r["mae"], ".4g"), num(r["rmse"], ".4g"), num(r["nrmse"], ".4f"),
             num(paper.TARGETS[r["target"]][0], ".4f"), num(r["r2"], ".5f"), num(paper.TARGETS[r["target"]][1], ".5f"),
             pct(r["coverage"])] for r in t]
    m, p = s.m("verify"), paper.TARGETS_SUMMARY
    note = (f"NRMSE by the sd of the new solver outputs. Mean NRMSE {m['nrmse_mean']:.4f} (paper {p['nrmse_mean']}), "
            f"median {m['nrmse_median']:.4f} (paper {p['nrmse_median']}), minimum R² {m['r2_min']:.5f} "
            f"(paper {p['r2_min']}), mean R² {m.get('r2_mean', float('nan')):.5f} (paper {p['r2_mean']}). Coverage: "
            f"the certificate interval, per target; smallest {pct(min(r['coverage'] for r in t))} (paper, global "
            f"95%: {paper.TARGET_COVERAGE_MIN:.2%}).")
    return _table("external_targets", "External point accuracy on the new solver runs", "Table F1",
                  ["Target", "Unit", "MAE", "RMSE", "NRMSE", "paper NRMSE", "R²", "paper R²", "Coverage"], rows, note)


def dimensional(s: Study) -> Table:
    rows = []
    for r in s.table("verify.dimensional").to_pylist():
        p = paper.DIMENSIONAL[r["quantity"]]
        f = DECODED_FORMATS[r["quantity"]]
        rows.append([f"{DECODED_NAMES[r['quantity']]} [{r['unit']}]", num(r["mae"], f), num(p[0], f),
                     num(r["rmse"], f), num(p[1], f), pct(r["relative_mae"]), f"{p[2]:.2f}%",
                     pct(r["coverage"]), f"{p[3]:.2f}%"])
    return _table("dimensional", "External dimensional accuracy", "Table 9",
                  ["Quantity", "MAE", "paper MAE", "RMSE", "paper RMSE", "Relative MAE", "paper rel. MAE",
                   "Coverage", "paper coverage"], rows,
                  "Relative MAE: by the mean absolute solver value. Coverage: the certificate interval decoded into "
                  "dimensional units. The root twist is about a different axis here (see Differences), so only its "
                  "relative figures compare.")


def external_coverage(s: Study) -> Table:
    rows = []
    for r in sorted(s.table("verify.coverage").to_pylist(), key=lambda r: method_order(r["method"])):
        p = paper.EXTERNAL_COVERAGE.get(r["method"])
        rows.append([EXTERNAL_METHOD_NAMES.get(r["method"], r["method"]), f"{r['covered']}/{r['n']}",
                     num(r["joint_coverage"]), f"{p}/{paper.N_RUNS}" if p is not None else DASH,
                     num(p / paper.N_RUNS) if p is not None else DASH, pct(r["marginal_coverage"])])
    return _table("external_coverage", "Joint coverage over the new solver runs", "Table 10",
                  ["Method", "Covered runs", "Joint coverage", "paper covered", "paper joint", "Marginal (16 outputs)"],
                  rows, f"Paper marginal coverage of the global 95% interval: {paper.MARGINAL_COVERAGE_95:.2%}.")


#: A method with more misses than this is summarised per target and speed.
MISSES_LISTED = 12

#: Which side of its certified interval a solver value may fall on without making the
#: certificate's decision unsafe, per optimisation output:
#: "upper": a value above the upper bound is unsafe. CD (J_D uses its upper bound), the
#: sign screens' Cm_alpha, Cl_p, Cm_q (upper bound < 0), N_r (J_dir uses its upper bound),
#: and F_YV, F_ZW, M_alpha, L_p, whose stable or damped sign is negative (docs/conventions.md).
#: "lower": N_beta (J_dir uses its lower bound; N_beta > 0 is weathercock stable).
#: "magnitude": the root loads, bounded by max(|lo|, |hi|) (Eq. C6): unsafe when |value| exceeds it.
#: "both": CL, whose lift screen needs the whole interval inside the ±tolerance band.
SAFE_SIDES = {"CL": "both", "CD": "upper", "Cm_alpha": "upper", "Cl_p": "upper", "Cm_q": "upper",
              "F_YV": "upper", "F_ZW": "upper", "M_alpha": "upper", "N_beta": "lower", "L_p": "upper",
              "N_r": "upper", "C_shear": "magnitude", "C_bend": "magnitude", "C_twist": "magnitude"}
_BEYOND = {"CD": "more drag than certified", "Cm_alpha": "less pitch-stable than the sign screen's bound",
           "Cl_p": "less roll damping than the sign screen's bound", "Cm_q": "less pitch damping than the sign "
           "screen's bound", "N_r": "less yaw damping than J_dir's bound", "N_beta": "less weathercock stability "
           "than J_dir's bound", "F_YV": "less side-force damping than certified", "F_ZW": "less heave damping "
           "than certified", "M_alpha": "less pitch-stable than certified", "L_p": "less roll damping than certified"}
_WITHIN = {"CD": "less drag than certified", "N_beta": "more weathercock-stable than certified"}


def miss_side(target: str, truth: float, lo: float, hi: float) -> tuple[str, str]:
    """("safe" | "unsafe", what the miss means) of a solver value outside [lo, hi]."""
    kind = SAFE_SIDES.get(target)
    above = truth > hi
    if kind == "both":
        return "unsafe", ("above" if above else "below") + " the lift interval the screen relied on"
    if kind == "magnitude":
        if abs(truth) > max(abs(lo), abs(hi)):
            return "unsafe", "larger magnitude than the certified bound"
        return "safe", "magnitude within the certified bound"
    if kind is None:
        return DASH, "not an optimisation output"
    unsafe = above if kind == "upper" else not above
    where = "above the upper bound" if above else "below the lower bound"
    if unsafe:
        return "unsafe", f"{where}: {_BEYOND.get(target, 'worse than certified')}"
    return "safe", f"{where}: {_WITHIN.get(target, 'more stable or damped than certified')}"


def external_misses(s: Study) -> Table:
    misses = s.m("verify")["joint_misses"]
    rows = []
    n_unsafe = 0
    for k in sorted(misses, key=method_order):
        name = EXTERNAL_METHOD_NAMES.get(k, k)
        sides = [miss_side(r["target"], r["truth"], r["lo"], r["hi"]) for r in misses[k]]
        if len(misses[k]) > MISSES_LISTED:  # e.g. the raw spread: counted per target and speed, not listed
            by = sorted({(r["target"], r["V"]) for r in misses[k]})
            unsafe = sum(1 for side, _ in sides if side == "unsafe")
            rows.append([name, f"{len({r['candidate_id'] for r in misses[k]})} designs", DASH,
                         "; ".join(f"{t} at {v:g}: {sum(1 for r in misses[k] if (r['target'], r['V']) == (t, v))}"
                                   for t, v in by), f"{len(misses[k])} misses", DASH,
                         f"{unsafe} unsafe, {len(misses[k]) - unsafe} safe", DASH])
            continue
        n_unsafe += sum(1 for side, _ in sides if side == "unsafe")
        rows += [[name, str(r["candidate_id"]), f"{r['V']:g}", r["target"], f"{r['truth']:.5g}",
                  f"[{r['lo']:.5g}, {r['hi']:.5g}]", side, meaning] for r, (side, meaning) in zip(misses[k], sides)]
    if not rows:
        rows = [["every method", DASH, DASH, "none", DASH, DASH, DASH, DASH]]
    first_paper = len(rows)
    for cid, v, target, truth, hi in paper.GLOBAL_95_MISSES:
        side, meaning = miss_side(target, truth, -math.inf, hi)
        rows.append(["paper: Global joint 95%", str(cid), f"{v:g}", target, f"{truth:.6g}", f"upper bound {hi:.6g}",
                     side, meaning])
    t = _table("external_misses", "Which targets miss their interval, at which speed, on which side", "Table 10, §4.5.2",
               ["Method", "Design", "V [m/s]", "Target", "Solver value", "Interval", "Side", "What it means"], rows,
               "Each (design, speed, target) of the 14 optimisation outputs outside its frozen interval: the runs "
               "that fail joint coverage in Table 10. Side: unsafe when the solver value lies beyond the bound a "
               "screen or objective relied on, or is less stable or damped than certified (for CL, either side; "
               "for the root loads, a magnitude above max(|lo|, |hi|)); safe otherwise. "
               f"Listed misses on the unsafe side: {n_unsafe}. The paper's two misses of the global 95% interval "
               "(§4.5.2, the last rows; it states the upper bound only) are both CD at 38 m/s above the upper bound.")
    t.paper_rows = set(range(first_paper, len(rows)))
    return t


def constraints(s: Study) -> Table:
    tol = s.json("freeze.certificate")["limits"]["lift_tolerance"] if s.has("freeze") else None
    rows = []
    for r in s.table("verify.constraints").to_pylist():
        name = CONSTRAINT_NAMES[r["constraint"]]
        if r["constraint"] == "lift" and tol is not None:
            name = f"Lift within ±{tol:.0%} of W"
        p = paper.CONSTRAINTS[r["constraint"]]
        rows.append([name, f"{r['passing']}/{r['n']}", pct(r["success"], 1), f"{p}/{paper.N_RUNS}",
                     pct(p / paper.N_RUNS, 1)])
    note = (f"Largest lift mismatch {s.m('verify')['lift_error_max']:.2%} of W (paper {paper.LIFT_ERROR_MAX:.2%}). "
            "Support is the frozen input-state criterion, checked before the solver runs. Largest absolute "
            f"difference between the solver's inputs and the frozen operating points: "
            f"{num(s.m('verify').get('input_mismatch_max'), '.2g')} (paper {paper.INPUT_MISMATCH_MAX:.1e}).")
    return _table("constraints", "Hard-constraint success on the new solver runs", "Table 11",
                  ["Constraint", "Passing runs", "Success", "paper passing", "paper success"], rows, note)


def named_objectives(s: Study) -> Table:
    obj = {r["candidate_id"]: r for r in s.table("verify.objectives").to_pylist()}
    named = designs_by_role(s)
    rows = []
    for role in NAMED_ROLES:
        d = named.get(role)
        r = obj.get(d["candidate_id"]) if d else None
        pd_, pb, pj = paper.OBJECTIVES[role]
        here = [DASH] * 4 if r is None else [
            str(r["candidate_id"]), f"{r['J_D_realised']:.2f} / {r['J_D_bound']:.2f}",
            f"{r['J_B_realised'] / 1e3:.2f} / {r['J_B_bound'] / 1e3:.2f}",
            f"{r['J_dir_realised']:.3f} / {r['J_dir_bound']:.3f}"]
        rows.append([ROLE_NAMES[role]] + here + [str(paper.REPRESENTATIVES[role][0]), f"{pd_[0]:.2f} / {pd_[1]:.2f}",
                                                 f"{pb[0]:.2f} / {pb[1]:.2f}", f"{pj[0]:.3f} / {pj[1]:.3f}"])
    return _table("named_objectives", "Realised objectives of the named four against their frozen bounds", "Table 12",
                  ["Role", "ID", "Drag [N]", "Bending [kN m]", "Directional", "paper ID", "paper drag",
                   "paper bending", "paper directional"], rows, "Each cell: realised / frozen upper bound."
                  + _realised_minima_note(s.m("verify")))


def _realised_min(v: dict, objective: str) -> str:
    """``"0.397 (design 5647)"`` from verify's realised minima, or a dash."""
    r = v.get("realised_minima", {}).get(objective)
    if not isinstance(r, dict):
        return DASH
    return f"{r['value']:.3f} (design{'s' if len(r['ids']) > 1 else ''} {', '.join(map(str, r['ids']))})"


def _realised_minima_note(v: dict) -> str:
    """Where each objective is realised smallest among the frozen designs, ties as ties."""
    parts = []
    for o, r in v.get("realised_minima", {}).items():
        if not isinstance(r, dict):
            continue
        if r["constant"]:
            parts.append(f"{o} is realised {r['value']:.4g} by every frozen design (a tie, no minimum)")
        elif r["tie"]:
            parts.append(f"{o} is realised smallest ({r['value']:.4g}) by {len(r['ids'])} tied designs")
        else:
            parts.append(f"{o} is realised smallest by {r['ids'][0]}")
    return (" Realised: " + "; ".join(parts) + ".") if parts else ""


def objective_bounds(s: Study) -> Table:
    rows = []
    yes = lambda b: "yes" if b else "NO"  # noqa: E731
    for r in s.table("verify.objectives").to_pylist():
        roles = ", ".join(ROLE_NAMES[x] for x in r["roles"].split("+"))
        rows.append([str(r["rank"]), str(r["candidate_id"]), roles,
                     f"{r['J_D_realised']:.2f} / {r['J_D_bound']:.2f}",
                     f"{r['J_B_realised'] / 1e3:.3f} / {r['J_B_bound'] / 1e3:.3f}",
                     f"{r['J_dir_realised']:.3f} / {r['J_dir_bound']:.3f}",
                     yes(r["J_D_ok"] and r["J_B_ok"] and r["J_dir_ok"]), yes(r["hard_feasible"]),
                     yes(r["nondominated"]), pct(r["lift_error_max"])])
    m = s.m("verify")
    ok = m["bounds_ok"]
    note = (f"Bounds met: drag {ok['drag']}/{m['n_designs']}, bending {ok['bending']}/{m['n_designs']}, directional "
            f"{ok['directional']}/{m['n_designs']} (paper {paper.BOUNDS_OK['drag']}/{paper.N_DESIGNS} each); realised "
            f"nondominated {m['nondominated']}/{m['n_designs']} (paper {paper.NONDOMINATED}/{paper.N_DESIGNS}: "
            f"{paper.REALISED_DOMINATED[0]} is dominated by {paper.REALISED_DOMINATED[1]}, §4.5.4). Smallest realised "
            f"J_dir: {_realised_min(m, 'J_dir')} (paper {paper.REALISED_J_DIR_MIN[1]:.3f}, design "
            f"{paper.REALISED_J_DIR_MIN[0]}, §4.5.3).")
    return _table("objective_bounds", "Objective bounds per frozen design", "Tables 11–12, §4.5.4",
                  ["Rank", "ID", "Roles", "Drag [N]", "Bending [kN m]", "Directional", "Bounds met",
                   "Hard-feasible", "Nondominated", "Worst lift error"], rows,
                  note + " Cells: realised / frozen upper bound.")


# ------------------------- beyond the paper: physics priors and shift-aware certificates

#: The shift-aware certificates of ``calibrate.shift_methods`` (wingopt.calibration.shift).
SHIFT_METHOD_NAMES = {"support_normalised": "Support-normalised", "weighted_joint": "Weighted joint"}
#: OOD categories chosen by label values: a shift in the outputs that no covariate weighting sees.
LABEL_SELECTED = ("dynamics_sign_boundaries", "extreme_root_loads")


def _shift_methods(s: Study) -> list[str]:
    return [k for k in SHIFT_METHOD_NAMES if k in s.m("evaluate")["coverage"]]


def shift_coverage(s: Study) -> Table | None:
    """The paper's four methods beside the shift-aware ones: ID and OOD joint coverage,
    the share declared not certifiable (counted as misses), widths over finite intervals."""
    shift = _shift_methods(s)
    if not shift:
        return None
    cov, level = coverage_at_95(s)
    rows = []
    for key, name in {**METHOD_NAMES, **{k: SHIFT_METHOD_NAMES[k] for k in shift}}.items():
        c = cov[key]
        rows.append([name, num(c["id"]), pct(c.get("id_not_certifiable", 0.0)), num(c["ood"]),
                     pct(c.get("ood_not_certifiable", 0.0)), num(c["id_width"]), num(c["ood_width"])])
    return _table("shift_coverage", f"Shift-aware certificates beside the paper's methods at {level:.0%}",
                  "beyond the paper: physics priors and shift-aware certificates",
                  ["Method", "ID coverage", "ID not certifiable", "OOD coverage", "OOD not certifiable", "ID width",
                   "OOD width"], rows,
                  "Joint coverage of the 14 optimisation outputs; a point declared not certifiable (infinite "
                  "interval) counts as a miss; widths are over finite intervals, in training sd. The weighted "
                  "certificate is valid under covariate shift (Tibshirani et al., 2019); support-normalised only "
                  "under exchangeability, its width grows with d20.")


def shift_categories(s: Study) -> Table | None:
    """Per OOD category: coverage (and not-certifiable share) and width of every method."""
    shift = _shift_methods(s)
    if not shift:
        return None
    cov = s.m("evaluate")["coverage"]
    methods = {**METHOD_NAMES, **{k: SHIFT_METHOD_NAMES[k] for k in shift}}
    rows = []
    for cat in sorted(cov["global_joint"]["ood_category"]):
        label = " (by labels)" if cat in LABEL_SELECTED else ""
        for key, name in methods.items():
            c = cov[key]
            width = c.get("ood_category_width", {}).get(cat)
            rows.append([cat.replace("_", " ") + label, name, num(c["ood_category"][cat]),
                         pct(c.get("ood_category_not_certifiable", {}).get(cat, 0.0)),
                         num(width) if width is not None else DASH])
    return _table("shift_categories", "Coverage and width per OOD category", "beyond the paper: physics priors and shift-aware certificates",
                  ["Category", "Method", "Joint coverage", "Not certifiable", "OOD width"], rows,
                  "Categories marked 'by labels' are selected by output values (extreme root loads; closeness of "
                  "F_YV, N_beta, N_r to a sign change): a shift in the outputs that no covariate weighting can "
                  "see. There a certificate promises only what its calibration rows' scores say; weighted "
                  "coverage there is not guaranteed. Widths are given for the methods that report them per category.")


# ----------------------------------------------------------------------------- optimiser

def optimiser_comparison(s: Study) -> Table | None:
    """The Sobol and the optimised fronts, predicted (``search.metrics.comparison``) and,
    after ``verify``, realised (``verify.metrics.comparison``); None in a faithful study
    (``search.optimizer = "sobol"``), which has neither."""
    c = s.m("search").get("comparison")
    if c is None:
        return None
    runs = ("sobol", "optimised", "optimised_4x")
    gain = {"sobol": None, **c["hypervolume_gain"]}
    rows = [["Predicted: surrogate evaluations", *(count(c["evaluations"][k]) for k in runs)],
            ["Predicted: hard-feasible geometries", *(count(c["feasible"][k]) for k in runs)],
            ["Predicted: nondominated geometries", *(count(c["nondominated"][k]) for k in runs)],
            [f"Predicted: hypervolume (reference {c['reference_point']:g})",
             *(num(c["hypervolume"][k]) for k in runs)],
            ["Predicted: hypervolume gain over Sobol", DASH, *(DASH if gain[k] is None else f"{100 * gain[k]:+.1f}%"
                                                              for k in runs[1:])],
            ["Predicted: share of the Sobol front dominated", DASH, pct(c["dominated_share_same_budget"], 1),
             pct(c["dominated_share"], 1)]]
    v = s.m("verify").get("comparison")
    note = (f"Objectives normalised by the Sobol front's range; {c['budget_multiple']}x: the optimised front that "
            f"freeze takes. Front d20 at most {num(c['front_d20_max'])} against the support limit "
            f"{num(c['support_limit'])}.")
    if v is not None:
        o, b = v["sobol"], v["optimised"]
        frac = lambda a, n: f"{a}/{n}"  # noqa: E731
        for label, key in (("hard-feasible designs", "hard_feasible"), ("hard-feasible runs", "hard_feasible_runs")):
            n = "designs" if key == "hard_feasible" else "runs"
            rows.append([f"Realised: {label}", frac(o[key], o[n]), DASH, frac(b[key], b[n])])
        for obj in ("drag", "bending", "directional"):
            rows.append([f"Realised: {obj} bound met", frac(o["bounds_ok"][obj], o["designs"]), DASH,
                         frac(b["bounds_ok"][obj], b["designs"])])
        d, e = v["sobol_dominated"], v["optimised_dominated"]
        pd, pe = v["predicted"]["sobol_dominated"], v["predicted"]["optimised_dominated"]
        rows.append(["Frozen bounds: designs dominated by the other set", frac(pd["count"], pd["of"]), DASH,
                     frac(pe["count"], pe["of"])])
        rows.append(["Realised: designs dominated by the other set", frac(d["count"], d["of"]), DASH,
                     frac(e["count"], e["of"])])
        ch = v.get("challengers")
        if ch is not None:
            cp, cr = ch["sobol_dominated_predicted"], ch["sobol_dominated"]
            rows.append(["Challengers: Sobol designs dominated, frozen bounds / realised",
                         f"{frac(cp['count'], cp['of'])} / {frac(cr['count'], cr['of'])}", DASH,
                         f"{ch['designs']} challengers, {frac(ch['hard_feasible'], ch['designs'])} hard-feasible"])
        note += (f" Realised: the frozen designs of each front verified by the solver in this study; "
                 f"{d['count']} of the {d['of']} Sobol designs ({pct(d['share'], 0)}) are dominated by a "
                 "hard-feasible realised optimised design (the optimiser's target is at least half); optimised bounds "
                 + ("all met." if v["acceptance"]["optimised_covered"] else "NOT all met."))
        if ch is not None:
            note += (" Challengers: for each frozen Sobol design, the optimised front design that dominates its "
                     "frozen bounds by the widest margin, verified by the solver too; realised, a challenger "
                     "dominates only when it is hard-feasible at every speed.")
    return _table("optimiser_comparison", "Certified optimisation against the Sobol front",
                  "beyond the paper: the certified optimiser",
                  ["Quantity", "Sobol", "NSGA-II, same budget", f"NSGA-II, {c['budget_multiple']}x"], rows, note)


#: builder -> the stages it needs, in the order of the paper.
TABLES = {
    partitions: ("split",),
    benchmark: ("train", "evaluate"),
    coverage: ("evaluate",),
    spread_error: ("evaluate",),
    calibration_constants: ("calibrate",),
    screening: ("search",),
    front_and_limits: ("search",),
    representatives: ("freeze",),
    named_trim: ("freeze",),
    directional: ("search",),
    sensitivity: ("search",),
    external_targets: ("verify",),
    dimensional: ("verify",),
    shift_coverage: ("evaluate",),
    shift_categories: ("evaluate",),
    external_coverage: ("verify",),
    external_misses: ("verify",),
    constraints: ("verify",),
    named_objectives: ("freeze", "verify"),
    objective_bounds: ("verify",),
    optimiser_comparison: ("search",),
}
#: Tables of an optimiser study only (a builder returns None otherwise).
OPTIMISER_TABLES = ("optimiser_comparison",)
#: Tables of a study with ``calibrate.shift_methods`` only.
SHIFT_TABLES = ("shift_coverage", "shift_categories")

#: Table keys and titles, for tests and the page's contents, without a study.
TABLE_KEYS = tuple(b.__name__ for b in TABLES)
