"""The report's certified-optimisation section (an optimiser study only; beyond the
paper): the Sobol front against the optimiser's, predicted by the search and, after
``verify``, realised by the solver at both sets of frozen designs."""

from __future__ import annotations

import numpy as np

from wingopt.report import registry as R
from wingopt.report.plot import COLOURS, Plot, new_figure
from wingopt.report.study import Study
from wingopt.report.table import DASH, Table, count, make_table, num, pct


# ----------------------------------------------------------------------- tables

@R.table("search", only="optimiser")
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
    return make_table("optimiser_comparison", "Certified optimisation against the Sobol front",
                      "beyond the paper: the certified optimiser",
                      ["Quantity", "Sobol", "NSGA-II, same budget", f"NSGA-II, {c['budget_multiple']}x"], rows, note)


# ---------------------------------------------------------------------- figures

@R.figure("search", only="optimiser")
def optimiser_fronts(s: Study) -> Plot | None:
    """The Sobol and the optimised fronts in (J_D, J_B): predicted (the certified fronts
    of ``search.sobol_candidates`` and ``search.candidates``, the frozen designs ringed)
    and, after ``verify``, realised (``verify.metrics.comparison``: the solver's objectives
    of both sets of frozen designs, the Sobol designs a realised optimised design dominates
    crossed). None in a faithful study, which has no Sobol front of its own to compare."""
    if s.m("search").get("comparison") is None or s.table("search.sobol_candidates") is None:
        return None
    colour = {"sobol": "#8c8c8c", "optimised": COLOURS["global_joint"]}
    name = {"sobol": "Sobol", "optimised": "NSGA-II"}
    v = s.m("verify").get("comparison") if s.has("verify") else None
    fig = new_figure(9.6 if v else 6.4, 4.2)
    ax = fig.add_subplot(1, 2 if v else 1, 1)
    for key, artifact, frozen in (("sobol", "search.sobol_candidates", "freeze.sobol_designs"),
                                  ("optimised", "search.candidates", "freeze.designs")):
        c = s.table(artifact).to_pydict()
        nd = np.asarray(c["nondominated"], bool)
        D, B = np.asarray(c["J_D"], float)[nd], np.asarray(c["J_B"], float)[nd] * 1e-3
        ax.scatter(D, B, s=12, color=colour[key], label=f"{name[key]} front ({nd.sum():,})", zorder=2)
        f = s.table(frozen) if s.has("freeze") else None
        if f is not None:
            d = f.to_pydict()
            ax.scatter(d["J_D"], np.asarray(d["J_B"], float) * 1e-3, s=60, facecolors="none",
                       edgecolors=colour[key], lw=1.2, label=f"{name[key]} frozen ({f.num_rows})", zorder=3)
    ax.set(xlabel="weighted drag J_D [N]", ylabel="worst root bending J_B [kN m]",
           title="Predicted: certified (conservative) fronts")
    ax.legend(loc="upper right", fontsize=7)
    caption = ("Left: the certified fronts of the Sobol search and of the optimiser (the front freeze takes), "
               "conservative objectives; rings: the frozen designs of each.")
    if v:
        ax2 = fig.add_subplot(1, 2, 2)
        dominated = set(v["sobol_dominated"]["ids"])
        for key in ("sobol", "optimised"):
            r = v[key]
            D, B = np.asarray(r["realised"]["J_D"]), np.asarray(r["realised"]["J_B"]) * 1e-3
            ok = np.asarray(r["realised_hard_feasible"], bool)
            ax2.scatter(D[ok], B[ok], s=22, color=colour[key], label=f"{name[key]} realised ({ok.sum()} feasible)",
                        zorder=2)
            if (~ok).any():
                ax2.scatter(D[~ok], B[~ok], s=22, facecolors="none", edgecolors=colour[key],
                            label=f"{name[key]} realised, infeasible ({(~ok).sum()})", zorder=2)
            if key == "sobol":
                hit = np.isin(r["candidate_id"], sorted(dominated))
                ax2.scatter(D[hit], B[hit], s=70, marker="x", color="red", zorder=3,
                            label=f"Sobol dominated ({hit.sum()}/{len(hit)})")
        ax2.set(xlabel="weighted drag J_D [N]", ylabel="worst root bending J_B [kN m]",
                title="Realised: the solver at the frozen designs")
        ax2.legend(loc="upper right", fontsize=7)
        caption += (" Right: the realised objectives of both sets of frozen designs (new solver runs in this study); "
                    "crosses: Sobol designs that a hard-feasible realised optimised design dominates in all three "
                    "realised objectives.")
    return Plot("optimiser_fronts", "Sobol and optimised fronts, predicted and realised", caption, fig)


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("optimiser", "Certified optimisation against the Sobol front (beyond the paper)",
                    optimiser_comparison, optimiser_fronts)
