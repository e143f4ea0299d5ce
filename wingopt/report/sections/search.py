"""The report's robust three-speed search section: the screening counts (Table 7), the
front's ranges and the frozen limits (§3.10, §4.3, App. G), the Pareto plots, the
directional objective (§4.3, Fig. 18, Eq. E9), the named frozen representatives
(Table 8), their planforms and trim angles (§4.4, Fig. 20), and the sensitivity of the
search to its settings (Table G3)."""

from __future__ import annotations

import numpy as np

from wingopt.report import paper
from wingopt.report import registry as R
from wingopt.report.data import (design_roles, designs_by_role, named_ids, named_lift_error, paper_scenario,
                                 screening_counts)
from wingopt.report.names import (NAMED_ROLES, ROLE_NAMES, ROLE_OBJECTIVES, SCREEN_NAMES, SHORT_ROLES, role_label,
                                  scenario_name, scenario_order)
from wingopt.report.plot import COLOURS, MARKERS, Plot, new_figure
from wingopt.report.study import Study
from wingopt.report.table import DASH, Table, count, make_table, num, num_range, pct, quantity_table


# ----------------------------------------------------------------------- tables

@R.table("search")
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
    return make_table("screening", "Screening counts of the three-speed search", "Table 7",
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


@R.table("search")
def front_and_limits(s: Study) -> Table:
    """The front's objective ranges (§4.3) and the frozen screening limits (§3.10, Eqs. E4–E6,
    App. G) beside this study's (search.metrics)."""
    m = s.m("search")
    fr, lim, loads = m["front_ranges"], m["limits"], m.get("load_limits", {})
    rows = [["J_D on the front, min – max [N]", num_range(fr.get("J_D")), num_range(paper.FRONT_RANGES["J_D"])],
            ["J_B on the front, min – max [kN m]", num_range(fr.get("J_B"), scale=1e-3),
             num_range(paper.FRONT_RANGES["J_B"])],
            ["J_dir on the front, min – max", num_range(fr.get("J_dir"), ".3f"),
             num_range(paper.J_DIR_NAMED, ".3f") + " (named four; the front's range is not stated)"],
            ["Lift tolerance", f"±{lim['lift_tolerance']:.0%} of W", f"±{paper.BASELINE[2]:.0%} of W"],
            ["Support limit d20", num(lim.get("support"), ".6f"), num(paper.SUPPORT_THRESHOLDS["p95"], ".6f")]]
    for q in ("q90", "q95", "q99"):
        here, theirs = loads.get(q, {}), paper.LOAD_LIMITS[q]
        base = " (the baseline)" if float(q[1:]) == paper.BASELINE[3] else ""
        rows.append([f"Root-shear limit C_shear at {q.upper()}{base}", num(here.get("shear"), ".6g"),
                     num(theirs[0], ".6g")])
        rows.append([f"Root-twist limit C_twist at {q.upper()}{base}", num(here.get("twist"), ".6g"),
                     num(theirs[1], ".6g")])
    return quantity_table("front_and_limits", "Front ranges and frozen screening limits",
                          "§3.10, §4.3, Eqs. E4–E6, App. G", rows,
                          "J_D: mission-weighted conservative drag (Eq. E7); J_B: worst conservative root bending (Eq. "
                          "E8); ranges over the nondominated front. Load limits: training percentiles of |C_shear| and "
                          "|C_twist|; C_twist is about a different axis here (see Differences), so its limits do not "
                          "compare.")


@R.table("search")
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
    return quantity_table("directional", "Directional objective: sign coexistence and declared margins",
                          "§4.3, Fig. 18, Eq. E9", rows,
                          "Standard body axes: N_beta > 0 (weathercock stable) and N_r < 0 (yaw damped) are desired. "
                          "J_dir = max_k max(0, τ_β − N_β^L/s_Nβ, τ_r + N_r^U/s_Nr); τ = 0 is the paper's Eq. E9. "
                          "Cn_beta = "
                          "N_beta/(qSB), Cn_r = N_r 2V/(qSB²), B = 2b. Shares: N_beta / N_r / both.")


def _shares(d: dict, fmt: str = "{}", keys=("beta", "r", "both")) -> str:
    names = {"beta": "n_beta", "r": "n_r", "both": "both"} if fmt == "{}" else {}
    return " / ".join(pct(d[fmt.format(names.get(k, k))]) for k in keys)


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


@R.table("freeze")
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
    t = make_table("representatives", "The four named frozen representatives", "Table 8",
                   ["Role", "Study", "ID", "c_r [m]", "2b [m]", "taper", "sweep [deg]", "J_D [N]", "J_B [kN m]",
                    "J_dir"], rows,
                   "Conservative objectives at the certificate level; 2b is the full span. One design may hold "
                   "several roles." + tie_note(s.m("freeze").get("ties", {}), "front designs"))
    t.paper_rows = set(range(1, len(rows), 2))
    return t


@R.table("freeze")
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
    rows.append(["Range of the named four", ""] + [num_range((min(x), max(x))) if x else DASH for x in by_v.values()]
                + ["", f"{paper.TRIM_38['min_drag']:.2f} – {paper.TRIM_38['min_bending']:.2f} at 38 m/s; "
                       f"{num_range(paper.TRIM_RANGE_52)} at 52 m/s"])
    cols = ["Role", "ID"] + [f"α at {v:g} m/s [deg]" for v in speeds] + ["Decreases with speed", "paper α at 38 m/s"]
    err = named_lift_error(s, named)
    note = ("Mean-prediction trim angles (bisection on the aero head's CL) of the frozen operating points. The paper: "
            "the trim angle decreases with speed for all four. Largest worst-case relative lift error of the named "
            f"four's certified lift intervals: {pct(err)} (paper {paper.NAMED_LIFT_ERROR_MAX:.2%}).")
    return make_table("named_trim", "Trim angles of the named representatives", "§4.4, Fig. 20", cols, rows, note)


@R.table("search")
def sensitivity(s: Study) -> Table:
    sens = s.m("search")["sensitivity"]
    rows = []
    for key, v in sorted(sens.items(), key=lambda kv: scenario_order(*kv)):
        p = paper_scenario(s, key, v)
        rows.append([scenario_name(key, v), count(v["feasible"]), count(v["nondominated"]),
                     count(p[0]) if p else DASH, count(p[1]) if p else DASH])
        if key == "directional_margin_0":
            m = s.m("search")
            sc = m["scales"]
            rows.append([f"Directional margin τ = ({sc['tau_beta']:.3g}, {sc['tau_r']:.3g}), the baseline",
                         count(m["feasible"]), count(m["nondominated"]), DASH, DASH])
    return make_table("sensitivity", "Optimisation-setting sensitivity over the same geometries", "Table G3",
                      ["Scenario", "Hard-feasible", "Nondominated", "paper hard-feasible", "paper nondominated"], rows,
                      "The same trim, means and spreads re-screened. The paper's row is shown where its settings "
                      "(interval, lift tolerance, load percentile, support limit) are the scenario's; a dash: the "
                      "paper has no such scenario. The paper's objective is Eq. E9, i.e. τ = 0: its nondominated "
                      "counts compare with the τ = 0 row; every other row here uses the declared directional margin, "
                      "which changes the nondominated count but not the feasible set." + _settings_note(s))


# ---------------------------------------------------------------------- figures

@R.figure("search")
def screening_bars(s: Study) -> Plot:
    m = s.m("search")
    counts = screening_counts(s)
    keys = [k for k in SCREEN_NAMES if k in counts]
    y = np.arange(len(keys))
    fig = new_figure(6.4, 3.6)
    ax = fig.add_subplot()
    ax.barh(y, [counts[k] / m["n_geometries"] for k in keys], color=COLOURS["global_joint"], label="this study")
    ax.scatter([paper.SCREENING[k] / paper.N_GEOMETRIES for k in keys], y, marker="|", s=150, color="black",
               zorder=3, label="paper")
    for yi, k in zip(y, keys):
        ax.text(counts[k] / m["n_geometries"], yi, f" {counts[k]:,}", va="center", fontsize=7)
    ax.set_yticks(y, [SCREEN_NAMES[k] for k in keys])
    ax.invert_yaxis()
    ax.set(xlim=(0, 1.1), xlabel=f"fraction of the {m['n_geometries']:,} geometries [-]", title="Screening counts")
    ax.legend(loc="lower right")
    return Plot("screening_bars", "Screening counts",
                "Geometries passing each screen at every speed (independent counts).", fig)


def _pareto(s: Study, y_key: str, c_key: str, key: str, name: str, title: str, caption: str) -> Plot:
    """Conservative drag against ``y_key``, coloured by ``c_key``: feasible, front, frozen."""
    c = s.table("search.candidates").to_pydict()
    J = {k: np.asarray(c[k], dtype=float) for k in ("J_D", "J_B", "J_dir")}
    scale = {"J_D": 1.0, "J_B": 1e-3, "J_dir": 1.0}
    label = {"J_D": "weighted drag J_D [N]", "J_B": "worst root bending J_B [kN m]",
             "J_dir": "directional deficit J_dir [-]"}
    feas, front = np.asarray(c["feasible"]), np.asarray(c["nondominated"])
    ids = np.asarray(c["candidate_id"])
    frozen = np.isin(ids, list(design_roles(s))) if s.has("freeze") else np.zeros_like(feas)
    fig = new_figure(6.4, 4.2)
    ax = fig.add_subplot()
    ax.scatter(J["J_D"][feas], J[y_key][feas] * scale[y_key], s=6, color="#a6cee3", alpha=0.5,
               label=f"hard-feasible ({feas.sum():,})", rasterized=True)
    sc = ax.scatter(J["J_D"][front], J[y_key][front] * scale[y_key], s=18, c=J[c_key][front] * scale[c_key],
                    cmap="viridis", label=f"nondominated ({front.sum():,})", zorder=2)
    ax.scatter(J["J_D"][frozen], J[y_key][frozen] * scale[y_key], s=60, facecolors="none", edgecolors="black",
               lw=1.2, label=f"frozen ({frozen.sum()})", zorder=3)
    fig.colorbar(sc, ax=ax, label=label[c_key])
    ax.set(xlabel=label["J_D"], ylabel=label[y_key], title=title)
    ax.legend(loc="upper right")
    return Plot(key, name, caption + _flat_note(s, "J_dir"), fig)


@R.figure("search")
def pareto_drag_bending(s: Study) -> Plot:
    return _pareto(s, "J_B", "J_dir", "pareto_drag_bending", "Drag–bending Pareto plot",
                   "Conservative drag versus root bending",
                   "Conservative (certificate) objectives of every hard-feasible geometry; colour: J_dir.")


@R.figure("search")
def pareto_drag_directional(s: Study) -> Plot:
    return _pareto(s, "J_dir", "J_B", "pareto_drag_directional", "Drag–directional Pareto plot",
                   "Conservative drag versus directional deficit",
                   "Conservative drag against the directional deficit; colour: worst root bending.")


def _flat_note(s: Study, objective: str) -> str:
    lo, hi = s.m("search")["front_ranges"][objective]
    return (f" {objective} is {lo:g} on the whole front (see Differences from the paper), so this axis or colour "
            "carries no information here.") if lo == hi else ""


@R.figure("search", "calibrate")
def directional_coexistence(s: Study) -> Plot:
    d, c, p = s.m("search")["directional"], s.m("calibrate")["directional"], paper.DIRECTIONAL
    groups = (("training,\nsigns", [d["train_share_beta_sign"], d["train_share_r_sign"], d["train_share_both_sign"]],
               [p["train_n_beta"], p["train_n_r"], p["train_both"]]),
              ("hidden pool,\ncertified signs", [c["hidden_n_beta_certified"], c["hidden_n_r_certified"],
                                           c["hidden_both_certified"]], [p["hidden_n_beta"], p["hidden_n_r"],
                                                                         p["hidden_both"]]),
              ("training,\ndeclared margins", [d["train_share_beta"], d["train_share_r"], d["train_share_both"]],
               [np.nan] * 3),
              ("front,\ncertified margins", [d["certified_front"]["margin"][k] for k in ("n_beta", "n_r", "both")],
               [np.nan] * 3))
    fig = new_figure(7.2, 3.8)
    ax = fig.add_subplot()
    w, x = 0.27, np.arange(len(groups))
    for i, (name, colour) in enumerate((("N_beta", "#1f77b4"), ("N_r", "#2ca02c"), ("both", "#d62728"))):
        ax.bar(x - w + i * w, [g[1][i] for g in groups], width=w, color=colour, label=name)
        ax.scatter(x - w + i * w, [g[2][i] for g in groups], marker="_", s=200, color="black", zorder=3,
                   label="paper" if i == 0 else None)
    ax.set_xticks(x, [g[0] for g in groups])
    ax.set(ylim=(0, 1.08), ylabel="share [-]", title="Coexistence of the desired N_beta > 0 and N_r < 0")
    ax.legend(ncols=4, loc="upper center", fontsize=7)
    return Plot("directional_coexistence", "Directional sign coexistence",
                "Shares meeting the desired N_beta and N_r (standard axes) alone and together; margins: the declared "
                "τ of J_dir. Black: the paper (Tornado signs in its convention).", fig)


def planform_outline(c_r: float, b: float, taper: float, sweep: float,
                     dihedral: float) -> tuple[np.ndarray, np.ndarray]:
    """Top-view outline (y [m], x aft [m]) of the right half of a trapezoidal wing whose
    quarter-chord line is swept by ``sweep`` [deg] (positive aft), root leading edge at
    the origin; the semi-span ``b`` lies along the dihedral line, so it projects to
    ``b cos(dihedral)``."""
    c_t = taper * c_r
    y_t = b * np.cos(np.radians(dihedral))
    x_qt = c_r / 4 + b * np.tan(np.radians(sweep))  # as the solver's mesh: along the dihedral line
    le_t, te_t = x_qt - c_t / 4, x_qt + 3 * c_t / 4
    return np.array([0.0, y_t, y_t, 0.0, 0.0]), np.array([0.0, le_t, te_t, c_r, 0.0])


@R.figure("freeze")
def planforms(s: Study) -> Plot:
    d = s.table("freeze.designs").to_pylist()
    n = len(d)
    cols = 2
    rows = int(np.ceil(n / cols))
    fig = new_figure(9.0, 0.95 * rows + 0.5)
    half = max(r["b"] for r in d) * 1.02
    deep = max(planform_outline(r["c_r"], r["b"], r["taper"], r["sweep"], r["dihedral"])[1].max() for r in d)
    for i, r in enumerate(d):
        ax = fig.add_subplot(rows, cols, i + 1)
        roles = r["roles"].split("+")
        y, x = planform_outline(r["c_r"], r["b"], r["taper"], r["sweep"], r["dihedral"])
        colour = COLOURS[roles[0]]
        ax.fill(y, -x, color=colour, alpha=0.35)
        ax.plot(y, -x, color=colour, lw=1)
        ax.set(xlim=(0, half), ylim=(-deep - 0.1, 0.1), aspect="equal")
        ax.set_title(f"{r['candidate_id']} ({', '.join(SHORT_ROLES[x] for x in roles)}): 2b = {r['span']:.2f} m, "
                     f"c_r = {r['c_r']:.2f} m, taper {r['taper']:.2f}, sweep {r['sweep']:.1f}°", fontsize=7, loc="left")
        ax.tick_params(labelsize=6)
        ax.grid(False)
    fig.supxlabel("spanwise position y [m] (right half; the wing is symmetric)", fontsize=8)
    fig.supylabel("chordwise x, aft down [m]", fontsize=8)
    return Plot("planforms", "Planforms of the frozen wings",
                "Right halves in top view, all on one true scale; root leading edge at the origin; the semi-span is "
                "projected by the dihedral.", fig)


@R.figure("freeze", "search")
def trim_angles(s: Study) -> Plot:
    op = s.table("freeze.operating_points").to_pydict()
    ids, V, alpha = np.asarray(op["candidate_id"]), np.asarray(op["V"]), np.asarray(op["alpha"])
    roles = design_roles(s)
    fig = new_figure()
    ax = fig.add_subplot()
    for role, cid in named_ids(s).items():
        if roles[cid][0] != role and roles[cid][0] in NAMED_ROLES:
            continue  # one line per design, in the colour of its first role
        k = ids == cid
        order = np.argsort(V[k])
        ax.plot(V[k][order], alpha[k][order], marker=MARKERS[role], color=COLOURS[role],
                label=f"{cid}: {role_label(roles[cid])}")
    lo, hi = s.m("search")["mission"]["alpha_range"]
    for a in (lo, hi):
        ax.axhline(a, color="black", ls=":", lw=0.8)
    ax.text(V.min(), hi, " trim range limit", va="bottom", fontsize=7)
    ax.set(xlabel="speed V [m/s]", ylabel="trim angle of attack α [deg]",
           title="Trim angle of the named representatives")
    ax.legend()
    return Plot("trim_angles", "Trim angle versus speed",
                "Mean-prediction trim (bisection on the aero head's CL); the named designs.", fig)


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("search", "Robust three-speed search",
                    screening, screening_bars, front_and_limits, pareto_drag_bending, pareto_drag_directional,
                    directional, directional_coexistence, representatives, planforms, trim_angles, named_trim,
                    sensitivity)
