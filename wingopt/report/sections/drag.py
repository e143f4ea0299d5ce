"""The report's section on total drag (beyond the paper; a study with ``solver.drag =
"total"``): the named designs' speed polar from solver runs at trim (``verify.polar``,
``verify.metrics.polar``) and the drag's parts at the verification runs (``verify.truth``)."""

from __future__ import annotations

import numpy as np

from wingopt.conventions import reference_geometry
from wingopt.report import registry as R
from wingopt.report.plot import Plot, new_figure
from wingopt.report.study import Study
from wingopt.report.table import DASH, Table, make_table, num, num_range, pct
from wingopt.search.screening import CANDIDATE as CANDIDATE_COLUMN

#: Published best glide ratios of real sailplanes of 15-25 m span flown near 600 kg, for
#: the plausibility of the polar (docs/solver.md, "Speed polar", gives the sources).
REFERENCE_GLIDE = ("Schleicher ASK 21 (17 m, 17.95 m², 600 kg): 34 at 85 km/h (23.6 m/s), minimum sink 0.65 m/s; "
                   "Schempp-Hirth Duo Discus (20 m, 16.4 m², 700 kg): 45, minimum sink 0.58 m/s at 85 km/h")


def _designs(s: Study) -> dict:
    return {int(i): row for i, row in zip(s.table("freeze.designs").column(CANDIDATE_COLUMN).to_pylist(),
                                          s.table("freeze.designs").to_pylist())}


@R.table("verify", only="drag")
def polar_summary(s: Study) -> Table | None:
    """Best glide ratio and minimum sink of the named designs, with their speeds."""
    polar = s.m("verify").get("polar")
    if not polar:
        return None
    designs = _designs(s)
    rows = []
    for r in polar:
        d = designs[r[CANDIDATE_COLUMN]]
        S, AR, _ = reference_geometry(d["c_r"], d["b"], d["taper"])
        rows.append([r["roles"], num(2 * d["b"], ".2f"), num(float(S), ".2f"), num(float(AR), ".1f"),
                     num(r["best_LD"], ".1f"), num(r["V_best_LD"], ".0f"), num(r["min_sink"], ".3f"),
                     num(r["V_min_sink"], ".0f"), num_range(r["V_attached"], ".0f")])
    note = ("Solver runs at trim (L = W, the mission weight) every 1 m/s from 25 to 60 m/s on the study's lattice; "
            "total drag = induced + wing profile (NeuralFoil section polars, strip by strip) + parasite "
            "(fuselage and tails). Best glide and minimum sink over the trimmed points with no strip beyond the "
            f"section's attached range. Published best glide of real sailplanes near 600 kg: {REFERENCE_GLIDE}.")
    return make_table("polar_summary", "Speed polar of the named designs", "beyond the paper: total drag",
                      ["Design", "Span [m]", "S [m²]", "AR", "Best L/D", "at V [m/s]", "Min sink [m/s]",
                       "at V [m/s]", "Attached range [m/s]"], rows, note)


@R.figure("verify", only="drag")
def speed_polar(s: Study) -> Plot | None:
    """Sink rate and glide ratio against airspeed of the named designs."""
    t = s.table("verify.polar")
    if t is None:
        return None
    p = t.to_pydict()
    ids, V = np.asarray(p[CANDIDATE_COLUMN]), np.asarray(p["V"])
    fig = new_figure(8.0, 3.6)
    ax_s, ax_r = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for cid in dict.fromkeys(ids.tolist()):
        k = ids == cid
        ok = k & np.asarray(p["attached"], bool)
        role = p["roles"][int(np.flatnonzero(k)[0])]
        line, = ax_s.plot(V[ok], -np.asarray(p["sink"])[ok], label=role)
        ax_r.plot(V[ok], np.asarray(p["LD"])[ok], color=line.get_color(), label=role)
    ax_s.set(xlabel="airspeed V [m/s]", ylabel="vertical speed [m/s]", title="Speed polar (sink down)")
    ax_r.set(xlabel="airspeed V [m/s]", ylabel="glide ratio L/D", title="Glide ratio")
    ax_s.legend(fontsize=7)
    for ax in (ax_s, ax_r):
        ax.grid(alpha=0.3)
    return Plot("speed_polar", "Speed polar of the named designs", "Sink rate (plotted downwards) and glide ratio "
                "from solver runs at trim, total drag; points with a strip beyond the section's attached range "
                "are left out.", fig)


@R.table("verify", only="drag")
def drag_parts(s: Study) -> Table | None:
    """The parts of the total drag at the verification runs, by mission speed."""
    t = s.table("verify.truth")
    if t is None or "CD_profile" not in t.column_names:
        return None
    p = {k: np.asarray(v) for k, v in t.to_pydict().items() if k != "roles"}
    rows = []
    for v in sorted(set(p["V"].round(6).tolist())):
        k = np.isclose(p["V"], v)
        share = {c: np.median(p[c][k] / p["CD"][k]) for c in ("CD_induced", "CD_profile", "CD_parasite")}
        rows.append([num(v, ".0f"), str(int(k.sum())), num(float(np.median(p["CD"][k])), ".5f"),
                     *(pct(float(share[c]), 1) for c in share), num(float(np.median(p["D"][k])), ".1f"),
                     str(int((p["strips_beyond"][k] > 0).sum())) if "strips_beyond" in p else DASH])
    note = ("Medians over the frozen designs' verification runs (solver outputs). Shares of the total drag "
            "coefficient; the strips column counts runs with any strip beyond the section's attached range.")
    return make_table("drag_parts", "Total drag and its parts at the mission speeds", "beyond the paper: total drag",
                      ["V [m/s]", "Runs", "CD (total)", "Induced", "Profile", "Parasite", "D [N]",
                       "Runs with strips beyond"], rows, note)


#: The section's items in reading order (each builder declares above it its kind and the stages it needs).
SECTION = R.section("drag", "Total drag and the speed polar (beyond the paper)",
                    polar_summary, speed_polar, drag_parts)
