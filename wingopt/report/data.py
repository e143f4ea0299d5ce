"""The report's data layer: what the sections' tables and figures read from the study's
locked metrics and artifacts, as plain numbers, rows and arrays (no formatting).

Each function takes a checked :class:`~wingopt.report.study.Study`; it raises
``KeyError`` or the like where the artifacts lack what it needs, and the renderer lists
the item as missing.
"""

from __future__ import annotations

import numpy as np

from wingopt.conventions import TARGET_COLUMNS
from wingopt.report import paper
from wingopt.report.names import METHOD_NAMES, NAMED_ROLES, SHIFT_METHOD_NAMES
from wingopt.report.study import Study


# ------------------------------------------------------------------ calibration

def coverage_at_95(s: Study) -> tuple[dict[str, dict], float]:
    """evaluate's coverage and width of each method at 95%, the paper's level (at the
    certificate level if 95% was not calibrated), and that level."""
    cov, ev = s.m("evaluate")["coverage"], s.m("evaluate")
    if all("95" in v.get("by_level", {}) for v in cov.values()):
        return {k: v["by_level"]["95"] for k, v in cov.items()}, 0.95
    return cov, ev.get("certificate_level", 0.95)


def fitted_shift_methods(s: Study) -> list[str]:
    """The shift-aware certificates that evaluate has coverage of (``calibrate.shift_methods``)."""
    return [k for k in SHIFT_METHOD_NAMES if k in s.m("evaluate")["coverage"]]


def methods_with_shift(s: Study) -> dict[str, str] | None:
    """Key -> name of the paper's interval methods and then the fitted shift-aware ones,
    or None when evaluate has none of the latter."""
    shift = fitted_shift_methods(s)
    return {**METHOD_NAMES, **{k: SHIFT_METHOD_NAMES[k] for k in shift}} if shift else None


# ----------------------------------------------------------------------- search

def screening_counts(s: Study) -> dict[str, int]:
    """Geometries passing each screen, nondominated, and frozen (once freeze has run)."""
    m = s.m("search")
    counts = dict(m["counts"], nondominated=m["nondominated"])
    if s.has("freeze"):
        counts["frozen"] = s.m("freeze")["n_designs"]
    return counts


def paper_scenario(s: Study, key: str, v: dict) -> tuple[int, int] | None:
    """The paper's (feasible, nondominated) of the G3 row with this scenario's settings."""
    p = s.params("search", "search") or {}
    if p.get("support_percentile") != paper.SUPPORT_PERCENTILE:
        return None
    load = float(key[len("load_q"):]) if key.startswith("load_q") else p.get("load_percentile")
    mine = (v["method"], v["level"], v["limits"]["lift_tolerance"], load, v["limits"]["support"] is not None)
    same = lambda a, b: a == b or (isinstance(a, float) and isinstance(b, float) and abs(a - b) < 1e-9)  # noqa: E731
    hits = [k for k, theirs in paper.SENSITIVITY_SETTINGS.items() if all(same(a, b) for a, b in zip(mine, theirs))]
    if not hits:
        return None
    return paper.SENSITIVITY[key if key in hits else hits[0]]


# ----------------------------------------------------------------------- freeze

def designs_by_role(s: Study) -> dict[str, dict]:
    """The frozen design holding each named role (the first, in freeze's rank order)."""
    d = s.table("freeze.designs").to_pylist()
    out = {}
    for role in NAMED_ROLES:
        hits = [r for r in d if role in r["roles"].split("+")]
        if hits:
            out[role] = hits[0]
    return out


def design_roles(s: Study) -> dict[int, list[str]]:
    """The roles of every frozen design, by candidate id, in freeze's order of roles."""
    return {int(r["candidate_id"]): r["roles"].split("+") for r in s.table("freeze.designs").to_pylist()}


def named_ids(s: Study) -> dict[str, int]:
    """The candidate id of the frozen design holding each named role."""
    return {role: int(d["candidate_id"]) for role, d in designs_by_role(s).items()}


def named_lift_error(s: Study, named: dict) -> float | None:
    """max over the named four's operating points of max(|q S CL^L - W|, |q S CL^U - W|) / W,
    from freeze's bounds of its certificate (None when it has none for CL)."""
    cert = s.json("freeze.certificate")["certificate"]
    ids = {d["candidate_id"] for d in named.values()}
    qs = {(r["candidate_id"], r["point"]): r["q"] * r["S"] for r in s.table("freeze.operating_points").to_pylist()}
    w = s.m("search")["limits"]["weight"]
    errs = [max(abs(qs[(r["candidate_id"], r["point"])] * r[k] - w) for k in ("lo", "hi")) / w
            for r in s.table("freeze.bounds").to_pylist()
            if r["target"] == "CL" and r["candidate_id"] in ids and r["method"] == cert["method"]
            and abs(r["level"] - cert["level"]) < 1e-9]
    return max(errs) if errs else None


# ----------------------------------------------------------------------- verify

def external_bounds(s: Study):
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
