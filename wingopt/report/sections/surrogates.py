"""The report's surrogates section: the model benchmark beside the paper's (Table 5),
the validation history (paper Fig. 8), the benchmark bars, the NRMSE per OOD category
and the OOD map (paper Fig. 6)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import LogNorm

from wingopt.report import paper
from wingopt.report import registry as R
from wingopt.report.names import MODEL_NAMES
from wingopt.report.plot import COLOURS, Plot, log_labels, new_figure
from wingopt.report.study import Study
from wingopt.report.table import Table, make_table, num


# ----------------------------------------------------------------------- tables

@R.table("train", "evaluate")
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
    return make_table("benchmark", "Surrogate benchmark", "Table 5", cols, rows,
                      "NRMSE averaged over the 16 outputs, normalised by the training sd; Boundary: near-boundary "
                      "sign accuracy; Rank: ranking statistic; Score: validation compound (paper Eq. 12). "
                      "ID and OOD are the sealed test partitions, read once by evaluate.")


# ---------------------------------------------------------------------- figures

@R.figure("train")
def history(s: Study) -> Plot:
    h = s.table("train.history").to_pydict()
    fig = new_figure()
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
    log_labels(ax.yaxis)
    ax.set(xlabel="epoch", ylabel="validation RMSE [standardised targets]", title="Validation history")
    ax.legend(ncols=2)
    return Plot("history", "Validation history",
                "Scaled validation RMSE per epoch; horizontal lines: the paper's last checkpoint.",
                fig)


@R.figure("evaluate")
def benchmark_bars(s: Study) -> Plot:
    nr = s.m("evaluate")["nrmse"]
    keys = list(MODEL_NAMES)
    y = np.arange(len(keys))
    fig = new_figure(6.4, 3.6)
    ax = fig.add_subplot()
    for off, subset, j, alpha in ((-0.2, "id", 4, 1.0), (0.2, "ood", 5, 0.55)):
        ax.barh(y + off, [nr[k][subset] for k in keys], height=0.38, color=[COLOURS[k] for k in keys], alpha=alpha,
                label=f"{subset.upper()} test")
        ax.scatter([paper.BENCHMARK[k][j] for k in keys], y + off, marker="|", s=120, color="black", zorder=3,
                   label="paper" if subset == "id" else None)
    ax.set_yticks(y, [MODEL_NAMES[k] for k in keys])
    ax.invert_yaxis()
    ax.set_xscale("log")
    log_labels(ax.xaxis)
    ax.set(xlabel="mean NRMSE over 16 outputs [-] (log scale)", title="Surrogate benchmark, ID (solid) and OOD (pale)")
    ax.legend(loc="upper right", bbox_to_anchor=(1.0, 0.8))
    return Plot("benchmark_bars", "Model benchmark",
                "Mean NRMSE on the sealed ID and structured-OOD tests; black ticks: the paper's values.", fig)


@R.figure("evaluate")
def ood_heatmap(s: Study) -> Plot:
    cat = s.m("evaluate")["nrmse_ood_category"]
    keys = list(MODEL_NAMES)
    cats = sorted(cat[keys[0]])
    z = np.array([[cat[k][c] for c in cats] for k in keys])
    fig = new_figure(7.2, 3.6)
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
    log_labels(bar.ax.yaxis)
    ax.set_title("Mean NRMSE per structured-OOD category")
    return Plot("ood_heatmap", "OOD-category heat map", "Mean NRMSE of each model on each OOD category.", fig)


@R.figure("evaluate")
def ood_map(s: Study) -> Plot:
    t = s.table("evaluate.ood_map").to_pydict()
    cat, AR, M = np.asarray(t["category"]), np.asarray(t["AR"]), np.abs(np.asarray(t["M_bend"])) * 1e-3
    fig = new_figure(6.8, 4.2)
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


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("surrogates", "Surrogates",
                    benchmark, history, benchmark_bars, ood_heatmap, ood_map)
