"""Compare an acquisition study's verified designs with a one-shot study's
(``wingopt.search.comparison``): realised hypervolume gain, the challenger rule and the
slack ratio. Both workspaces must have run ``verify``; the acquisition study's front
audit supplies claimants.

    python bench/acquisition_compare.py ONE_SHOT_WS ACQUISITION_WS [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from wingopt.search.comparison import Verified, compare_verified

OBJ = ("J_D", "J_B", "J_dir")


def _verified(ws: Path, name: str) -> Verified | None:
    p = ws / "artifacts" / "verify" / f"{name}.parquet"
    if not p.is_file():
        return None
    t = pq.read_table(p).to_pydict()
    return Verified(np.array(t["candidate_id"]), np.column_stack([t[f"{o}_bound"] for o in OBJ]),
                    np.column_stack([t[f"{o}_realised"] for o in OBJ]), np.array(t["hard_feasible"], bool))


def _front_ranges(ws: Path) -> tuple[np.ndarray, np.ndarray]:
    t = pq.read_table(ws / "artifacts" / "search" / "candidates.parquet").to_pydict()
    front = np.array(t["nondominated"], bool)
    J = np.column_stack([np.array(t[o])[front] for o in OBJ])
    span = np.ptp(J, axis=0)
    return J.min(axis=0), np.where(span > 0, span, 1.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("one_shot", type=Path)
    ap.add_argument("acquisition", type=Path)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    one, acq = _verified(a.one_shot, "objectives"), _verified(a.acquisition, "objectives")
    if one is None or acq is None:
        print("error: both workspaces must have run verify (verify/objectives.parquet)", file=sys.stderr)
        return 2
    audit = _verified(a.acquisition, "audit_objectives")
    claimants = acq if audit is None else Verified.of(acq, audit)
    rec = {"one_shot_study": str(a.one_shot), "acquisition_study": str(a.acquisition),
           **compare_verified(one, acq, claimants, *_front_ranges(a.one_shot))}
    text = json.dumps(rec, indent=1, sort_keys=True)
    if a.out:
        a.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
