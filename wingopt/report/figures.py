"""The report's figures (matplotlib, object API, Agg canvas: no display, no pyplot state).

Each builder takes a checked :class:`~wingopt.report.study.Study` and returns a
:class:`Plot` (the figure and its caption); ``FIGURES`` names the stages each one needs.
``png(plot)`` renders a figure to PNG bytes with no timestamp, so the same study gives
the same bytes.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.ticker import FuncFormatter, LogLocator
from matplotlib.figure import Figure

from wingopt.conventions import DECODED, TARGET_COLUMNS, decoding_factors
from wingopt.report import paper
from wingopt.report.study import Study
from wingopt.report.tables import (EXTERNAL_METHOD_NAMES, METHOD_NAMES, MODEL_NAMES, NAMED_ROLES, PARTITION_NAMES,
                                   ROLE_NAMES, SCREEN_NAMES, SHIFT_METHOD_NAMES, coverage_at_95, designs_by_role,
                                   method_order, screening_counts)
from wingopt.solver.camber import naca4_camber


DPI = 110
STYLE = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8, "axes.grid": True,
         "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False, "font.family": "DejaVu Sans",
         "svg.hashsalt": "wingopt", "image.cmap": "viridis"}
#: One colour per method, model, partition and role, on every figure.
COLOURS = {"raw": "#8c8c8c", "marginal": "#e1a03c", "global_joint": "#1f77b4", "support_mondrian": "#2ca02c",
           "support_normalised": "#17becf", "weighted_joint": "#9467bd",
           "physics_ensemble": "#1f77b4", "physics_single": "#6baed6", "lightgbm": "#2ca02c",
           "compact_mlp": "#e1a03c", "ridge": "#8c8c8c", "train": "#1f77b4", "validation": "#6baed6",
           "calibration": "#000000", "id_test": "#2ca02c", "hidden": "#9467bd", "ood": "#d62728",
           "min_drag": "#1f77b4", "min_bending": "#d62728", "min_directional": "#2ca02c", "knee": "#9467bd",
           "diverse": "#8c8c8c", "paper": "#000000"}
SHORT_ROLES = {"min_drag": "min drag", "min_bending": "min bending", "min_directional": "best directional",
               "knee": "knee", "diverse": "diverse"}
MARKERS = {"min_drag": "o", "min_bending": "s", "min_directional": "^", "knee": "D"}


@dataclass
class Plot:
    key: str
    title: str
    caption: str
    figure: Figure


def _figure(w: float = 6.4, h: float = 3.8) -> Figure:
    fig = Figure(figsize=(w, h), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _log_labels(axis) -> None:
    """Plain-number labels at 1, 2 and 5 of each decade of a log axis."""
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(FuncFormatter(lambda v, _: ""))


def png(plot: Plot) -> bytes:
    buf = io.BytesIO()
    plot.figure.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def _roles(s: Study) -> dict[int, list[str]]:
    return {int(r["candidate_id"]): r["roles"].split("+") for r in s.table("freeze.designs").to_pylist()}


def _named(s: Study) -> dict[str, int]:
    return {role: int(d["candidate_id"]) for role, d in designs_by_role(s).items()}


def _role_label(roles: list[str]) -> str:
    return " + ".join(ROLE_NAMES[r] for r in roles)


# ------------------------------------------------------------------- surrogates

def history(s: Study) -> Plot:
    h = s.table("train.history").to_pydict()
    fig = _figure()
    ax = fig.add_subplot()
    epochs = np.asarray(h["epoch"])  # numbered from one by train
    for k in sorted(c for c in h if c.startswith("val_rmse_member_")):
        ax.plot(epochs, h[k], color=COLOURS["physics_single"], lw=0.7, alpha=0.6,
                label="ensemble members" if k.endswith("_0") else None)
    ax.plot(epochs, h["val_rmse_physics_ensemble"], color=COLOURS["physics_ensemble"], lw=2, label="physics ensemble")
    ax.plot(epochs, h["val_rmse_compact_mlp"], color=COLOURS["compact_mlp"], lw=2, label="compact MLP")
    for k, ls in (("physics_ensemble", "--"), ("compact_mlp", ":")):
        ax.axhline(paper.FINAL_VALIDATION_RMSE[k], color=COLOURS[k], ls=ls, lw=1,
                   label=f"paper, last {MODEL_NAMES[k].lower()}")
    ax.set_yscale("log")
    _log_labels(ax.yaxis)
    ax.set(xlabel="epoch", ylabel="validation RMSE [standardised targets]", title="Validation history")
    ax.legend(ncols=2)
    return Plot("history", "Validation history",
                "Scaled validation RMSE per epoch; horizontal lines: the paper's last checkpoint.",
                fig)


def benchmark_bars(s: Study) -> Plot:
    nr = s.m("evaluate")["nrmse"]
    keys = list(MODEL_NAMES)
    y = np.arange(len(keys))
    fig = _figure(6.4, 3.6)
    ax = fig.add_subplot()
    for off, subset, j, alpha in ((-0.2, "id", 4, 1.0), (0.2, "ood", 5, 0.55)):
        ax.barh(y + off, [nr[k][subset] for k in keys], height=0.38, color=[COLOURS[k] for k in keys], alpha=alpha,
                label=f"{subset.upper()} test")
        ax.scatter([paper.BENCHMARK[k][j] for k in keys], y + off, marker="|", s=120, color="black", zorder=3,
                   label="paper" if subset == "id" else None)
    ax.set_yticks(y, [MODEL_NAMES[k] for k in keys])
    ax.invert_yaxis()
    ax.set_xscale("log")
    _log_labels(ax.xaxis)
    ax.set(xlabel="mean NRMSE over 16 outputs [-] (log scale)", title="Surrogate benchmark, ID (solid) and OOD (pale)")
    ax.legend(loc="upper right", bbox_to_anchor=(1.0, 0.8))
    return Plot("benchmark_bars", "Model benchmark",
                "Mean NRMSE on the sealed ID and structured-OOD tests; black ticks: the paper's values.", fig)


def ood_heatmap(s: Study) -> Plot:
    cat = s.m("evaluate")["nrmse_ood_category"]
    keys = list(MODEL_NAMES)
    cats = sorted(cat[keys[0]])
    z = np.array([[cat[k][c] for c in cats] for k in keys])
    fig = _figure(7.2, 3.6)
    ax = fig.add_subplot()
    im = ax.imshow(z, norm=LogNorm(vmin=z.min(), vmax=z.max()), cmap="magma_r", aspect="auto")
    for i in range(z.shape[0]):
        for j in range(z.shape[1]):
            ax.text(j, i, f"{z[i, j]:.3f}", ha="center", va="center", fontsize=8,
                    color="white" if z[i, j] > np.sqrt(z.min() * z.max()) else "black")
    ax.set_xticks(range(len(cats)), [c.replace("_", " ") for c in cats], rotation=25, ha="right")
    ax.set_yticks(range(len(keys)), [MODEL_NAMES[k] for k in keys])
    ax.grid(False)
    bar = fig.colorbar(im, ax=ax, label="mean NRMSE [-] (log colour)")
    _log_labels(bar.ax.yaxis)
    ax.set_title("Mean NRMSE per structured-OOD category")
    return Plot("ood_heatmap", "OOD-category heat map", "Mean NRMSE of each model on each OOD category.", fig)


def joint_coverage(s: Study) -> Plot:
    cov, level = coverage_at_95(s)
    keys = list(METHOD_NAMES)
    x = np.arange(len(keys))
    fig = _figure()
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


def coverage_width(s: Study) -> Plot:
    cov, level = coverage_at_95(s)
    fig = _figure()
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


def support_ecdf(s: Study) -> Plot:
    t = s.table("calibrate.support").to_pydict()
    part, d20 = np.asarray(t["partition"]), np.asarray(t["d20"])
    thr = s.m("calibrate")["support_thresholds"]
    fig = _figure()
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


def ood_category_coverage(s: Study) -> Plot:
    cov = s.m("evaluate")["coverage"]
    cats = sorted(cov["global_joint"]["ood_category"])
    x = np.arange(len(cats))
    fig = _figure(7.2, 3.8)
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


def ood_map(s: Study) -> Plot:
    t = s.table("evaluate.ood_map").to_pydict()
    cat, AR, M = np.asarray(t["category"]), np.asarray(t["AR"]), np.abs(np.asarray(t["M_bend"])) * 1e-3
    fig = _figure(6.8, 4.2)
    ax = fig.add_subplot()
    idt = cat == "id_test"
    ax.scatter(AR[idt], M[idt], s=3, color="#c7c7c7", alpha=0.5, label=f"ID test ({idt.sum():,})", rasterized=True)
    palette = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
    for i, c in enumerate(sorted(set(cat.tolist()) - {"id_test"})):
        k = cat == c
        ax.scatter(AR[k], M[k], s=5, color=palette[i % len(palette)], alpha=0.7, label=f"{c.replace('_', ' ')} "
                   f"({k.sum():,})", rasterized=True)
    ax.set_yscale("log")
    ax.set(xlabel="aspect ratio AR [-]", ylabel="|root bending| |M_bend| [kN m] (log)",
           title="Structured-OOD categories in aspect ratio and root bending")
    ax.legend(fontsize=7, markerscale=2.5, loc="lower right")
    return Plot("ood_map", "OOD map", "Every ID-test and structured-OOD row (evaluate.ood_map; paper Fig. 6, whose "
                "categories hold 2,000 rows each).", fig)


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
    fig = _figure(7.2, 3.8)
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


# ------------------------------------------------------------------------ search

def screening_bars(s: Study) -> Plot:
    m = s.m("search")
    counts = screening_counts(s)
    keys = [k for k in SCREEN_NAMES if k in counts]
    y = np.arange(len(keys))
    fig = _figure(6.4, 3.6)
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
    return Plot("screening_bars", "Screening counts", "Geometries passing each screen at every speed (independent counts).",
                fig)


def _pareto(s: Study, y_key: str, c_key: str, key: str, name: str, title: str, caption: str) -> Plot:
    """Conservative drag against ``y_key``, coloured by ``c_key``: feasible, front, frozen."""
    c = s.table("search.candidates").to_pydict()
    J = {k: np.asarray(c[k], dtype=float) for k in ("J_D", "J_B", "J_dir")}
    scale = {"J_D": 1.0, "J_B": 1e-3, "J_dir": 1.0}
    label = {"J_D": "weighted drag J_D [N]", "J_B": "worst root bending J_B [kN m]",
             "J_dir": "directional deficit J_dir [-]"}
    feas, front = np.asarray(c["feasible"]), np.asarray(c["nondominated"])
    ids = np.asarray(c["candidate_id"])
    frozen = np.isin(ids, list(_roles(s))) if s.has("freeze") else np.zeros_like(feas)
    fig = _figure(6.4, 4.2)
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


def pareto_drag_bending(s: Study) -> Plot:
    return _pareto(s, "J_B", "J_dir", "pareto_drag_bending", "Drag–bending Pareto plot",
                   "Conservative drag versus root bending",
                   "Conservative (certificate) objectives of every hard-feasible geometry; colour: J_dir.")


def pareto_drag_directional(s: Study) -> Plot:
    return _pareto(s, "J_dir", "J_B", "pareto_drag_directional", "Drag–directional Pareto plot",
                   "Conservative drag versus directional deficit",
                   "Conservative drag against the directional deficit; colour: worst root bending.")


def _flat_note(s: Study, objective: str) -> str:
    lo, hi = s.m("search")["front_ranges"][objective]
    return (f" {objective} is {lo:g} on the whole front (see Differences from the paper), so this axis or colour "
            "carries no information here.") if lo == hi else ""


# ---------------------------------------------------------------------- freeze

def planform_outline(c_r: float, b: float, taper: float, sweep: float, dihedral: float) -> tuple[np.ndarray, np.ndarray]:
    """Top-view outline (y [m], x aft [m]) of the right half of a trapezoidal wing whose
    quarter-chord line is swept by ``sweep`` [deg] (positive aft), root leading edge at
    the origin; the semi-span ``b`` lies along the dihedral line, so it projects to
    ``b cos(dihedral)``."""
    c_t = taper * c_r
    y_t = b * np.cos(np.radians(dihedral))
    x_qt = c_r / 4 + b * np.tan(np.radians(sweep))  # as the solver's mesh: along the dihedral line
    le_t, te_t = x_qt - c_t / 4, x_qt + 3 * c_t / 4
    return np.array([0.0, y_t, y_t, 0.0, 0.0]), np.array([0.0, le_t, te_t, c_r, 0.0])


def planforms(s: Study) -> Plot:
    d = s.table("freeze.designs").to_pylist()
    n = len(d)
    cols = 2
    rows = int(np.ceil(n / cols))
    fig = _figure(9.0, 0.95 * rows + 0.5)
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


def trim_angles(s: Study) -> Plot:
    op = s.table("freeze.operating_points").to_pydict()
    ids, V, alpha = np.asarray(op["candidate_id"]), np.asarray(op["V"]), np.asarray(op["alpha"])
    roles = _roles(s)
    fig = _figure()
    ax = fig.add_subplot()
    for role, cid in _named(s).items():
        if roles[cid][0] != role and roles[cid][0] in NAMED_ROLES:
            continue  # one line per design, in the colour of its first role
        k = ids == cid
        order = np.argsort(V[k])
        ax.plot(V[k][order], alpha[k][order], marker=MARKERS[role], color=COLOURS[role],
                label=f"{cid}: {_role_label(roles[cid])}")
    lo, hi = s.m("search")["mission"]["alpha_range"]
    for a in (lo, hi):
        ax.axhline(a, color="black", ls=":", lw=0.8)
    ax.text(V.min(), hi, " trim range limit", va="bottom", fontsize=7)
    ax.set(xlabel="speed V [m/s]", ylabel="trim angle of attack α [deg]",
           title="Trim angle of the named representatives")
    ax.legend()
    return Plot("trim_angles", "Trim angle versus speed",
                "Mean-prediction trim (bisection on the aero head's CL); the named designs.", fig)


# ------------------------------------------------------------------------ verify

def _external(s: Study):
    """Truth, predicted mean and certificate bounds at the 60 runs, in (candidate, point) order."""
    truth = s.table("verify.truth").to_pydict()
    bounds = s.table("freeze.bounds").to_pydict()
    cert = s.json("freeze.certificate")["certificate"]
    method, level = cert["method"], cert["level"]
    key = {(c, p): i for i, (c, p) in enumerate(zip(truth["candidate_id"], truth["point"]))}
    n = len(key)
    mu, lo, hi = (np.full((n, len(TARGET_COLUMNS)), np.nan) for _ in range(3))
    for c, p, m, lv, t, a, b, u in zip(bounds["candidate_id"], bounds["point"], bounds["method"], bounds["level"],
                                         bounds["target"], bounds["mu"], bounds["lo"], bounds["hi"]):
        if m == method and abs(lv - level) < 1e-12 and (c, p) in key:
            i, j = key[(c, p)], TARGET_COLUMNS.index(t)
            mu[i, j], lo[i, j], hi[i, j] = a, b, u
    return truth, mu, lo, hi


def parity(s: Study) -> Plot:
    truth, mu, lo, hi = _external(s)
    factor = decoding_factors(*(np.asarray(truth[k]) for k in ("q", "S", "b", "mac")))
    ids, V = np.asarray(truth["candidate_id"]), np.asarray(truth["V"])
    units = {"D": "drag D [N]", "M_bend": "root bending M_bend [N m]"}
    panels = [(name, coef, factor[f], units[name]) for name, coef, f in DECODED if name in units]
    fig = _figure(8.0, 3.8)
    speeds = np.unique(V)
    mid = speeds[len(speeds) // 2]
    named = {}
    for role, cid in _named(s).items():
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


def external_coverage_bars(s: Study) -> Plot:
    t = sorted(s.table("verify.coverage").to_pylist(), key=lambda r: method_order(r["method"]))
    fig = _figure(6.4, 3.4)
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
    return Plot("external_coverage_bars", "External joint coverage", "Frozen intervals against the new solver runs.", fig)


def external_nrmse(s: Study) -> Plot:
    t = s.table("verify.targets").to_pylist()
    fig = _figure(7.2, 3.4)
    ax = fig.add_subplot()
    x = np.arange(len(t))
    ax.bar(x, [r["nrmse"] for r in t], color=COLOURS["physics_ensemble"], label="this study")
    ax.scatter(x, [paper.TARGETS[r["target"]][0] for r in t], marker="_", s=200, color="black", zorder=3,
               label="paper")
    ax.set_xticks(x, [r["target"] for r in t], rotation=45, ha="right")
    ax.set(ylabel="NRMSE [sd of the solver outputs]", title="Target-wise external error")
    ax.legend()
    return Plot("external_nrmse", "External NRMSE per target", "NRMSE of each target on the new runs.", fig)


def lift_error(s: Study) -> Plot:
    truth = s.table("verify.truth").to_pydict()
    cert = s.json("freeze.certificate")
    W, tol = cert["limits"]["weight"], cert["limits"]["lift_tolerance"]
    ids, V, L = np.asarray(truth["candidate_id"]), np.asarray(truth["V"]), np.asarray(truth["L"])
    order = list(dict.fromkeys(s.table("freeze.designs").column("candidate_id").to_pylist()))
    fig = _figure(7.2, 3.4)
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


def realised_vs_bound(s: Study) -> Plot:
    t = s.table("verify.objectives").to_pydict()
    fig = _figure(9.0, 3.3)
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


def realised_pareto(s: Study) -> Plot:
    t = s.table("verify.objectives").to_pydict()
    bD, bB = np.asarray(t["J_D_bound"]), np.asarray(t["J_B_bound"]) * 1e-3
    rD, rB = np.asarray(t["J_D_realised"]), np.asarray(t["J_B_realised"]) * 1e-3
    rdir, nd = np.asarray(t["J_dir_realised"]), np.asarray(t["nondominated"], bool)
    fig = _figure(6.8, 4.4)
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


# ----------------------------------------------------------------------------- optimiser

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
    fig = _figure(9.6 if v else 6.4, 4.2)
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


# ------------------------------------------------------------------------ always

def naca2412(s: Study) -> Plot:
    """NACA 2412: the solver's camber line (wingopt.solver.camber) and the standard
    four-digit thickness distribution (12%, closed trailing edge), for display."""
    beta = np.linspace(0.0, np.pi, 201)
    x = 0.5 * (1 - np.cos(beta))
    t = 0.12
    yt = 5 * t * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1036 * x**4)
    yc = naca4_camber(x)
    fig = _figure(6.4, 1.9)
    ax = fig.add_subplot()
    ax.fill_between(x, yc - yt, yc + yt, color="#c6dbef")
    ax.plot(x, yc + yt, color="black", lw=1)
    ax.plot(x, yc - yt, color="black", lw=1)
    ax.plot(x, yc, color=COLOURS["min_bending"], ls="--", lw=1, label="mean camber line (used by the solver)")
    ax.set(aspect="equal", xlabel="x/c [-]", ylabel="y/c [-]", title="NACA 2412 section over the whole span")
    ax.legend(loc="upper right", fontsize=7)
    return Plot("naca2412", "NACA 2412 section",
                "The vortex lattice uses only the camber line (in the panel normals); the thickness is drawn for "
                "reference.", fig)


#: (builder, stages it needs), in the order of the paper.
FIGURES = (
    (naca2412, ()),
    (history, ("train",)),
    (benchmark_bars, ("evaluate",)),
    (ood_heatmap, ("evaluate",)),
    (ood_map, ("evaluate",)),
    (joint_coverage, ("evaluate",)),
    (coverage_width, ("evaluate",)),
    (support_ecdf, ("calibrate",)),
    (ood_category_coverage, ("evaluate",)),
    (screening_bars, ("search",)),
    (pareto_drag_bending, ("search",)),
    (pareto_drag_directional, ("search",)),
    (directional_coexistence, ("search", "calibrate")),
    (planforms, ("freeze",)),
    (trim_angles, ("freeze", "search")),
    (external_nrmse, ("verify",)),
    (parity, ("verify", "freeze")),
    (external_coverage_bars, ("verify",)),
    (lift_error, ("verify", "freeze")),
    (realised_vs_bound, ("verify",)),
    (realised_pareto, ("verify",)),
    (optimiser_fronts, ("search",)),
)
FIGURE_KEYS = tuple(b.__name__ for b, _ in FIGURES)
#: Figures of an optimiser study only (a builder returns None otherwise).
OPTIMISER_FIGURES = ("optimiser_fronts",)


def style():
    """The report's matplotlib style, as a context (rcParams restored afterwards)."""
    from matplotlib import rc_context

    return rc_context(STYLE)

