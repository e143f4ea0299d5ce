"""The report's section on where the designs go (beyond the paper): the front audit of
every study (``verify.metrics.front_audit``) and, in an acquisition study, the rounds
(``search.rounds``, ``search.acquired``) and the certificate calibrated on the final front
(``search.metrics.target_calibration``)."""

from __future__ import annotations

import numpy as np

from wingopt.report import registry as R
from wingopt.report.plot import Plot, new_figure
from wingopt.report.study import Study
from wingopt.report.table import DASH, Table, count, make_table, num, pct


@R.table("verify")
def front_audit(s: Study) -> Table | None:
    """The front audit (``freeze.audit``): joint coverage, feasibility, bounds and slack at
    the audited front designs beside the frozen ones; None without an audit."""
    v = s.m("verify")
    a = v.get("front_audit")
    if not a:
        return None
    key = a["certificate"]
    sl, fs = a["slack"], v.get("slack", {})
    rel = lambda r: pct(r["relative_median"], 2) if "relative_median" in r else num(r["median"])  # noqa: E731
    rows = [["Designs / runs", f"{a['n']} / {a['points']}", f"{v['n_designs']} / {v['n_runs']}"],
            [f"Joint coverage, {key}", pct(a["joint_coverage"], 1), pct(v["joint_coverage"][key], 1)],
            ["95% binomial band of the nominal level at these runs",
             f"{pct(a['band_95'][0], 1)}–{pct(a['band_95'][1], 1)}", DASH],
            ["Hard-feasible designs", pct(a["hard_feasible"], 1), f"{v['hard_feasible']}/{v['n_designs']}"],
            *[[f"{o} bound met", pct(a["bounds_ok"][o], 1), f"{v['bounds_ok'][o]}/{v['n_designs']}"]
              for o in ("drag", "bending", "directional")],
            *[[f"{o} bound slack, median{' (relative)' if 'relative_median' in sl[o] else ''}", rel(sl[o]),
               rel(fs[o]) if o in fs else DASH] for o in ("drag", "bending", "directional")]]
    note = ("Front designs that were not frozen, drawn uniformly (seeded) after the representatives and frozen "
            "with them, then run through the solver in verify; the paper's 60 runs cannot tell 93% from 97%. "
            "The three runs of a design are not independent, so the band is a guide. Slack: frozen upper bound "
            "minus the realised objective.")
    return make_table("front_audit", "Front audit: the certificate where the designer pushes",
                      "beyond the paper: the front audit", ["Quantity", "Audited front designs", "Frozen designs"],
                      rows, note)


@R.table("search", only="acquisition")
def acquisition_rounds(s: Study) -> Table | None:
    """One row per round (``search.rounds``) and the final target calibration."""
    a = s.m("search").get("acquisition")
    if a is None:
        return None
    rows = []
    for r in a["per_round"]:
        label = "one-shot" if r["round"] == 0 and not r.get("equal_budget_start") else (
            "equal-budget start" if r["round"] == 0 else f"round {r['round']}")
        rows.append([label, count(r["acquired_cases"]), count(r["n_train"]), count(r["n_calibration"]),
                     count(r["feasible"]), count(r["front"]), num(r["hypervolume"]), pct(r["on_support_limit"], 1),
                     num(r["front_width_median"], ".3f"), num(r["global_quantile"], ".3f")])
    t = s.m("search").get("target_calibration")
    note = (f"Budget {a['budget']}: {count(a['acquired_cases'])} cases acquired, {count(a['dropped_training_rows'])} "
            f"training rows dropped first. Rule: {a['rule']}. Hypervolume of the predicted certified front, "
            "normalised by the one-shot front's ranges (reference 1.1); width: median over the front of the mean "
            "certified width in training sd.")
    if t:
        note += (f" Final certificate: calibrated on {t['n']} of the final front's {t['population']} designs "
                 f"(solver runs), per-speed quantiles {', '.join(num(q, '.3f') for q in t['quantiles'])} against "
                 f"the box-calibrated {num(t['calibration_quantile'], '.3f')}; the certified front keeps "
                 f"{t['front_after']} of the other designs.")
    return make_table("acquisition_rounds", "Sequential acquisition, round by round",
                      "beyond the paper: sequential acquisition",
                      ["Round", "Acquired cases", "Training rows", "Calibration rows", "Feasible", "Front",
                       "Hypervolume", "Front on support limit", "Front width", "Global quantile"], rows, note)


@R.figure("search", only="acquisition")
def acquisition_space(s: Study) -> Plot | None:
    """The acquired geometries in the design space (semi-span b, root chord c_r), by
    round, over the training rows and the final certified front."""
    acq = s.table("search.acquired")
    if acq is None:
        return None
    a = acq.to_pydict()
    fig = new_figure(6.4, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    tr = s.table("split.train_features")
    if tr is not None:
        t = tr.to_pydict()
        k = np.random.default_rng(0).choice(len(t["b"]), size=min(3000, len(t["b"])), replace=False)
        ax.scatter(np.asarray(t["b"])[k], np.asarray(t["c_r"])[k], s=3, color="#d0d0d0", label="training rows")
    cand = s.table("search.candidates").to_pydict()
    front = np.asarray(cand["nondominated"], bool)
    ax.scatter(np.asarray(cand["b"])[front], np.asarray(cand["c_r"])[front], s=30, facecolors="none",
               edgecolors="black", lw=0.8, label=f"final certified front ({front.sum()})")
    rounds = np.asarray(a["round"])
    cmap = __import__("matplotlib").colormaps["viridis"]
    for i, r in enumerate(sorted(set(rounds.tolist()))):
        at = (rounds == r) & (np.asarray(a["point"]) == 0)
        ax.scatter(np.asarray(a["b"])[at], np.asarray(a["c_r"])[at], s=14,
                   color=cmap(i / max(1, len(set(rounds.tolist())) - 1)), label=f"round {r} ({at.sum()})")
    ax.set(xlabel="semi-span b [m]", ylabel="root chord c_r [m]", title="Where the solver went")
    ax.legend(loc="upper right", fontsize=7)
    return Plot("acquisition_space", "Acquired geometries by round", "The geometries each round acquired (one "
                "dot per geometry), over a sample of the training rows and the final certified front (rings).", fig)


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("acquisition", "Where the designs go: front audit and sequential acquisition (beyond the paper)",
                    front_audit, acquisition_rounds, acquisition_space)
