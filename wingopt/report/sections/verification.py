"""The report's verification section: the frozen designs against new solver runs.
Point accuracy per target (Table F1), dimensional accuracy (Table 9), joint coverage
and its misses (Table 10, §4.5.2), the hard constraints (Table 11), the realised
objectives against their frozen bounds (Table 12, §4.5.3–4.5.4) and their figures
(the realised Pareto plot: paper Fig. 26)."""

from __future__ import annotations

import math

import numpy as np

from wingopt.conventions import DECODED, TARGET_COLUMNS, decoding_factors
from wingopt.report import paper
from wingopt.report import registry as R
from wingopt.report.data import designs_by_role, external_bounds, named_ids
from wingopt.report.names import (CONSTRAINT_NAMES, DECODED_NAMES, EXTERNAL_METHOD_NAMES, NAMED_ROLES, ROLE_NAMES,
                                  method_order)
from wingopt.report.plot import COLOURS, Plot, new_figure
from wingopt.report.study import Study
from wingopt.report.table import DASH, Table, make_table, num, pct


#: The paper's digits in Table 9, used for both columns.
DECODED_FORMATS = {"L": ".3f", "D": ".3f", "F_root": ".3f", "M_bend": ".2f", "M_twist": ".4f"}


# ----------------------------------------------------------------------- tables

@R.table("verify")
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
    return make_table("external_targets", "External point accuracy on the new solver runs", "Table F1",
                      ["Target", "Unit", "MAE", "RMSE", "NRMSE", "paper NRMSE", "R²", "paper R²", "Coverage"], rows,
                      note)


@R.table("verify")
def dimensional(s: Study) -> Table:
    rows = []
    for r in s.table("verify.dimensional").to_pylist():
        p = paper.DIMENSIONAL[r["quantity"]]
        f = DECODED_FORMATS[r["quantity"]]
        rows.append([f"{DECODED_NAMES[r['quantity']]} [{r['unit']}]", num(r["mae"], f), num(p[0], f),
                     num(r["rmse"], f), num(p[1], f), pct(r["relative_mae"]), f"{p[2]:.2f}%",
                     pct(r["coverage"]), f"{p[3]:.2f}%"])
    return make_table("dimensional", "External dimensional accuracy", "Table 9",
                      ["Quantity", "MAE", "paper MAE", "RMSE", "paper RMSE", "Relative MAE", "paper rel. MAE",
                       "Coverage", "paper coverage"], rows,
                      "Relative MAE: by the mean absolute solver value. Coverage: the certificate interval decoded "
                      "into dimensional units. The root twist is about a different axis here (see Differences), so "
                      "only its relative figures compare.")


@R.table("verify")
def external_coverage(s: Study) -> Table:
    rows = []
    for r in sorted(s.table("verify.coverage").to_pylist(), key=lambda r: method_order(r["method"])):
        p = paper.EXTERNAL_COVERAGE.get(r["method"])
        rows.append([EXTERNAL_METHOD_NAMES.get(r["method"], r["method"]), f"{r['covered']}/{r['n']}",
                     num(r["joint_coverage"]), f"{p}/{paper.N_RUNS}" if p is not None else DASH,
                     num(p / paper.N_RUNS) if p is not None else DASH, pct(r["marginal_coverage"])])
    return make_table("external_coverage", "Joint coverage over the new solver runs", "Table 10",
                      ["Method", "Covered runs", "Joint coverage", "paper covered", "paper joint",
                       "Marginal (16 outputs)"], rows,
                      f"Paper marginal coverage of the global 95% interval: {paper.MARGINAL_COVERAGE_95:.2%}.")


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


@R.table("verify")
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
    t = make_table("external_misses", "Which targets miss their interval, at which speed, on which side",
                   "Table 10, §4.5.2",
                   ["Method", "Design", "V [m/s]", "Target", "Solver value", "Interval", "Side", "What it means"], rows,
                   "Each (design, speed, target) of the 14 optimisation outputs outside its frozen interval: the runs "
                   "that fail joint coverage in Table 10. Side: unsafe when the solver value lies beyond the bound a "
                   "screen or objective relied on, or is less stable or damped than certified (for CL, either side; "
                   "for the root loads, a magnitude above max(|lo|, |hi|)); safe otherwise. "
                   f"Listed misses on the unsafe side: {n_unsafe}. The paper's two misses of the global 95% interval "
                   "(§4.5.2, the last rows; it states the upper bound only) are both CD at 38 m/s above the upper "
                   "bound.")
    t.paper_rows = set(range(first_paper, len(rows)))
    return t


@R.table("verify")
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
    return make_table("constraints", "Hard-constraint success on the new solver runs", "Table 11",
                      ["Constraint", "Passing runs", "Success", "paper passing", "paper success"], rows, note)


@R.table("freeze", "verify")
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
    return make_table("named_objectives", "Realised objectives of the named four against their frozen bounds",
                      "Table 12",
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


@R.table("verify")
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
    return make_table("objective_bounds", "Objective bounds per frozen design", "Tables 11–12, §4.5.4",
                      ["Rank", "ID", "Roles", "Drag [N]", "Bending [kN m]", "Directional", "Bounds met",
                       "Hard-feasible", "Nondominated", "Worst lift error"], rows,
                      note + " Cells: realised / frozen upper bound.")


# ---------------------------------------------------------------------- figures

@R.figure("verify")
def external_nrmse(s: Study) -> Plot:
    t = s.table("verify.targets").to_pylist()
    fig = new_figure(7.2, 3.4)
    ax = fig.add_subplot()
    x = np.arange(len(t))
    ax.bar(x, [r["nrmse"] for r in t], color=COLOURS["physics_ensemble"], label="this study")
    ax.scatter(x, [paper.TARGETS[r["target"]][0] for r in t], marker="_", s=200, color="black", zorder=3,
               label="paper")
    ax.set_xticks(x, [r["target"] for r in t], rotation=45, ha="right")
    ax.set(ylabel="NRMSE [sd of the solver outputs]", title="Target-wise external error")
    ax.legend()
    return Plot("external_nrmse", "External NRMSE per target", "NRMSE of each target on the new runs.", fig)


@R.figure("verify", "freeze")
def parity(s: Study) -> Plot:
    truth, mu, lo, hi = external_bounds(s)
    factor = decoding_factors(*(np.asarray(truth[k]) for k in ("q", "S", "b", "mac")))
    ids, V = np.asarray(truth["candidate_id"]), np.asarray(truth["V"])
    units = {"D": "drag D [N]", "M_bend": "root bending M_bend [N m]"}
    panels = [(name, coef, factor[f], units[name]) for name, coef, f in DECODED if name in units]
    fig = new_figure(8.0, 3.8)
    speeds = np.unique(V)
    mid = speeds[len(speeds) // 2]
    named = {}
    for role, cid in named_ids(s).items():
        named.setdefault(cid, role)  # one label per design
    for i, (name, coef, f, label) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1)
        j = TARGET_COLUMNS.index(coef)
        y, p = np.asarray(truth[name]), mu[:, j] * f
        ax.errorbar(y, p, yerr=[p - lo[:, j] * f, hi[:, j] * f - p], fmt="o", ms=3, color=COLOURS["global_joint"],
                    ecolor="#9ecae1", elinewidth=0.8, label="60 runs, certificate interval")
        r = [min(y.min(), p.min()), max(y.max(), p.max())]
        ax.plot(r, r, color="black", lw=0.8, label="identity")
        for cid, role in named.items():
            k = np.flatnonzero((ids == cid) & (V == mid))
            if k.size:
                ax.annotate(str(cid), (y[k[0]], p[k[0]]), xytext=(4, -10), textcoords="offset points", fontsize=7,
                            color=COLOURS[role])
        ax.set(xlabel=f"solver {label}", ylabel=f"predicted {label}")
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle("External parity (labels: the named designs at the middle speed)", fontsize=10)
    return Plot("parity", "External parity plots", "Predicted mean against the new solver outputs.", fig)


@R.figure("verify")
def external_coverage_bars(s: Study) -> Plot:
    t = sorted(s.table("verify.coverage").to_pylist(), key=lambda r: method_order(r["method"]))
    fig = new_figure(6.4, 3.4)
    ax = fig.add_subplot()
    x = np.arange(len(t))
    ax.bar(x, [r["joint_coverage"] for r in t], color=[COLOURS[r["method"].rsplit("_", 1)[0]] for r in t])
    ax.scatter(x, [paper.EXTERNAL_COVERAGE.get(r["method"], np.nan) / paper.N_RUNS for r in t], marker="_", s=300,
               color="black", zorder=3, label="paper")
    for xi, r in zip(x, t):
        ax.text(xi, r["joint_coverage"] + 0.01, f"{r['covered']}/{r['n']}", ha="center", fontsize=8)
    ax.set_xticks(x, [EXTERNAL_METHOD_NAMES.get(r["method"], r["method"]) for r in t], rotation=10)
    ax.set(ylim=(0, 1.08), ylabel="joint coverage of the 14 outputs [-]",
           title=f"Joint coverage over the {t[0]['n'] if t else 0} new solver runs")
    ax.legend(loc="lower right")
    return Plot("external_coverage_bars", "External joint coverage", "Frozen intervals against the new solver runs.",
                fig)


@R.figure("verify", "freeze")
def lift_error(s: Study) -> Plot:
    truth = s.table("verify.truth").to_pydict()
    cert = s.json("freeze.certificate")
    W, tol = cert["limits"]["weight"], cert["limits"]["lift_tolerance"]
    ids, V, L = np.asarray(truth["candidate_id"]), np.asarray(truth["V"]), np.asarray(truth["L"])
    order = list(dict.fromkeys(s.table("freeze.designs").column("candidate_id").to_pylist()))
    fig = new_figure(7.2, 3.4)
    ax = fig.add_subplot()
    speeds = np.unique(V)
    w = 0.8 / len(speeds)
    for i, v in enumerate(speeds):
        e = [100 * (L[(ids == c) & (V == v)][0] - W) / W for c in order]
        ax.bar(np.arange(len(order)) - 0.4 + w * (i + 0.5), e, width=w, label=f"{v:g} m/s")
    for sgn in (-1, 1):
        ax.axhline(sgn * 100 * tol, color="red", ls="--", lw=1)
    ax.set_xticks(range(len(order)), [str(c) for c in order], rotation=60, fontsize=7)
    ax.set(xlabel="frozen design", ylabel="lift error (L − W)/W [%]", title="Lift mismatch on the new solver runs")
    ax.legend(ncols=len(speeds))
    return Plot("lift_error", "Lift error per design and speed", "Dashed: the hard lift tolerance.", fig)


@R.figure("verify")
def realised_vs_bound(s: Study) -> Plot:
    t = s.table("verify.objectives").to_pydict()
    fig = new_figure(9.0, 3.3)
    labels = (("J_D", 1.0, "weighted drag [N]"), ("J_B", 1e-3, "worst bending [kN m]"),
              ("J_dir", 1.0, "directional deficit [-]"))
    for i, (k, f, label) in enumerate(labels):
        ax = fig.add_subplot(1, 3, i + 1)
        b, r = np.asarray(t[f"{k}_bound"]) * f, np.asarray(t[f"{k}_realised"]) * f
        ok = np.asarray(t[f"{k}_ok"])
        ax.scatter(b[ok], r[ok], s=18, color=COLOURS["global_joint"], label="bound met")
        if (~ok).any():
            ax.scatter(b[~ok], r[~ok], s=30, marker="x", color="red", label="bound exceeded")
        lim = [min(b.min(), r.min()), max(b.max(), r.max())]
        pad = 0.05 * (lim[1] - lim[0]) or 0.05
        ax.plot([lim[0] - pad, lim[1] + pad], [lim[0] - pad, lim[1] + pad], color="black", lw=0.8, label="identity")
        ax.set(xlabel=f"frozen bound, {label}", ylabel=f"realised, {label}")
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Realised objectives against the frozen conservative bounds (below the line: bound holds)",
                 fontsize=10)
    return Plot("realised_vs_bound", "Realised versus bound objectives", "All frozen designs.", fig)


@R.figure("verify")
def realised_pareto(s: Study) -> Plot:
    t = s.table("verify.objectives").to_pydict()
    bD, bB = np.asarray(t["J_D_bound"]), np.asarray(t["J_B_bound"]) * 1e-3
    rD, rB = np.asarray(t["J_D_realised"]), np.asarray(t["J_B_realised"]) * 1e-3
    rdir, nd = np.asarray(t["J_dir_realised"]), np.asarray(t["nondominated"], bool)
    fig = new_figure(6.8, 4.4)
    ax = fig.add_subplot()
    for i in range(len(bD)):
        ax.plot([bD[i], rD[i]], [bB[i], rB[i]], color="#bbbbbb", lw=0.7, zorder=1)
    ax.scatter(bD, bB, s=34, facecolors="none", edgecolors="black", lw=0.8, label="frozen bound")
    sc = ax.scatter(rD, rB, s=30, c=rdir, cmap="viridis", zorder=2, label="realised")
    if (~nd).any():
        ax.scatter(rD[~nd], rB[~nd], s=90, marker="x", color="red", zorder=3, label=f"dominated ({(~nd).sum()})")
        for i in np.flatnonzero(~nd):
            ax.annotate(str(t["candidate_id"][i]), (rD[i], rB[i]), xytext=(5, 4), textcoords="offset points",
                        fontsize=7, color="red")
    fig.colorbar(sc, ax=ax, label="realised directional deficit J_dir [-]")
    ax.set(xlabel="weighted drag J_D [N]", ylabel="worst root bending J_B [kN m]",
           title=f"Externally realised objectives: {nd.sum()}/{len(nd)} nondominated (paper "
                 f"{paper.NONDOMINATED}/{paper.N_DESIGNS})")
    ax.legend(loc="upper right", fontsize=7)
    return Plot("realised_pareto", "Externally realised Pareto plot",
                "Each frozen design's conservative bound (hollow) and its realised objectives (filled, colour J_dir), "
                "joined; crosses: dominated among the frozen designs in all three realised objectives.", fig)


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("verification", "Verification on new solver runs",
                    external_targets, external_nrmse, dimensional, parity, external_coverage, external_coverage_bars,
                    external_misses, constraints, lift_error, named_objectives, objective_bounds, realised_vs_bound,
                    realised_pareto)
