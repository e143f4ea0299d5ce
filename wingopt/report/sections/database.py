"""The report's data section: the database's frozen partitions beside the paper's
(Table 4) and the NACA 2412 section the solver's camber line comes from."""

from __future__ import annotations

import numpy as np

from wingopt.report import paper
from wingopt.report import registry as R
from wingopt.report.names import PARTITION_NAMES
from wingopt.report.plot import COLOURS, Plot, new_figure
from wingopt.report.study import Study
from wingopt.report.table import Table, count, make_table, pct
from wingopt.solver.camber import naca4_camber


# ----------------------------------------------------------------------- tables

@R.table("split")
def partitions(s: Study) -> Table:
    sizes = s.m("split")["sizes"]
    n = sum(sizes.values())
    rows = [[PARTITION_NAMES[p], count(sizes.get(p)), pct(sizes.get(p, 0) / n), count(paper.PARTITIONS[p]),
             pct(paper.PARTITIONS[p] / paper.N_CASES)] for p in PARTITION_NAMES]
    rows.append(["Total", count(n), pct(1.0), count(paper.N_CASES), pct(1.0)])
    return make_table("partitions", "Frozen data partitions", "Table 4",
                      ["Partition", "Rows", "Fraction", "paper rows", "paper fraction"], rows,
                      "Partition sizes scale with the number of cases in the proportions of paper Table 4.")


# ---------------------------------------------------------------------- figures

@R.figure()
def naca2412(s: Study) -> Plot:
    """NACA 2412: the solver's camber line (wingopt.solver.camber) and the standard
    four-digit thickness distribution (12%, closed trailing edge), for display."""
    beta = np.linspace(0.0, np.pi, 201)
    x = 0.5 * (1 - np.cos(beta))
    t = 0.12
    yt = 5 * t * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1036 * x**4)
    yc = naca4_camber(x)
    fig = new_figure(6.4, 1.9)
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


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("data", "Data and partitions",
                    partitions, naca2412)
