"""Print the solver's validation figures quoted in docs/solver.md.

    python bench/validation_summary.py          (about 2 minutes on 2 cores)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from conftest import random_wings
from test_validation import (glauert_lifting_line, helmbold, planar_wing, richardson,
                             span_efficiency, wing_alone)

from wingopt.solver import SolverConfig, analyse


def main():
    print("lift slope, flat untwisted unswept wings (per rad)")
    for AR, taper in [(6, 0.45), (20, 0.45), (6, 1.0)]:
        row = [wing_alone(planar_wing(AR, taper), nc, ns).d["alpha"]["CL"][0]
               for nc, ns in [(5, 10), (10, 20), (20, 40), (32, 64)]]
        print(f"  AR {AR:>2} taper {taper:.2f}: 5x10 {row[0]:.4f}  10x20 {row[1]:.4f}  20x40 {row[2]:.4f}  "
              f"32x64 {row[3]:.4f}  Helmbold {helmbold(AR):.4f}  20x40/Helmbold {row[2] / helmbold(AR):.4f}  "
              f"lifting line {glauert_lifting_line(AR, taper)[0]:.4f}")
    print("span efficiency CL^2/(pi AR CD), taper 0.45, alpha 4 deg")
    for AR in (6, 10, 20):
        e = {n: span_efficiency(wing_alone(planar_wing(AR, 0.45), n // 2, n), AR) for n in (20, 40, 64)}
        conv = richardson(e[40], 40, e[64], 64)
        print(f"  AR {AR:>2}: 10x20 {e[20]:.4f}  20x40 {e[40]:.4f}  32x64 {e[64]:.4f}  extrapolated {conv:.4f}  "
              f"lifting line {glauert_lifting_line(AR, 0.45)[1]:.4f}")
    print("NACA 2412 zero-lift angle, rectangular untwisted wing (deg)")
    for AR in (20, 30, 50):
        co = wing_alone(planar_wing(AR, 1.0, camber=True, alpha_deg=0.0))
        print(f"  AR {AR}: {np.rad2deg(-co.base['CL'][0] / co.d['alpha']['CL'][0]):.4f}")

    from asb_crosscheck import asb_vlm

    wings = random_wings(20, seed=2024)
    ours = analyse(wings, SolverConfig(aircraft=None)).wing_alone
    runs = [asb_vlm(wings, i).run_with_stability_derivatives(alpha=True, beta=False, p=True, q=True, r=False)
            for i in range(len(wings))]
    theirs = {k: np.array([float(r[k]) for r in runs]) for k in ("CL", "CD", "CLa", "Cma", "Clp", "Cmq")}
    print("AeroSandbox VLM, 20 random wings in the design box, 20 x 40 (ours / theirs - 1)")
    for name, mine, key in [("CL_alpha", ours.d["alpha"]["CL"], "CLa"), ("Cm_alpha", ours.d["alpha"]["Cm"], "Cma"),
                            ("Cl_p", ours.d["p"]["Cl"], "Clp"), ("Cm_q", ours.d["q"]["Cm"], "Cmq")]:
        r = mine / theirs[key] - 1
        print(f"  {name:9s} mean {r.mean():+.4f}  worst {r[np.argmax(np.abs(r))]:+.4f}")
    d = ours.base["CL"] - theirs["CL"]
    print(f"  CL offset (ours - theirs): median {np.median(d):+.5f}, range [{d.min():+.5f}, {d.max():+.5f}]")
    lift = theirs["CL"] >= 0.3
    for name, key in (("CL", "CL"), ("CD", "CD")):
        r = ours.base[key][lift] / theirs[key][lift] - 1
        print(f"  {name} where CL >= 0.3 ({lift.sum()} wings): worst {r[np.argmax(np.abs(r))]:+.4f}")


if __name__ == "__main__":
    main()
