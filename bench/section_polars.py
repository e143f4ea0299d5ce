"""NeuralFoil's NACA 2412 profile drag against Debian's XFOIL 6.99 (docs/solver.md,
"Section polars"): per Reynolds number the median and largest relative CD difference over
alpha -4 to 11 deg, one XFOIL process per point.

    python bench/section_polars.py [--model-size xlarge]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.xfoil_reference import xfoil_path, xfoil_point
from wingopt.solver.sections import section_polar

RE = (5e5, 1e6, 2e6, 3e6)
ALPHA = np.arange(-4.0, 12.0, 1.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-size", default="xlarge")
    a = ap.parse_args()
    if xfoil_path() is None:
        print("error: xfoil is not on PATH (apt-get install xfoil)", file=sys.stderr)
        return 2
    print(f"| Re | points | median relative CD difference (NeuralFoil {a.model_size}) | largest |")
    print("|---|---|---|---|")
    errs = []
    for Re in RE:
        ref = np.array([xfoil_point("2412", al, Re)[1] for al in ALPHA])
        cd = section_polar(ALPHA, Re, a.model_size)["CD"]
        e = np.abs(cd - ref) / ref
        errs.append(e)
        print(f"| {Re / 1e6:g} million | {np.isfinite(e).sum()} | {100 * np.nanmedian(e):.2f}% | {100 * np.nanmax(e):.2f}% |")
    e = np.concatenate(errs)
    print(f"| all | {np.isfinite(e).sum()} | {100 * np.nanmedian(e):.2f}% | {100 * np.nanmax(e):.2f}% |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
