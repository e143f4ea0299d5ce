"""The tables of the fresh-seed paper-scale studies, generated from their committed locks
and metrics (``lockfiles/seed-<seed>/<preset>/``) for ``docs/paper-scale.md``,
``docs/search.md`` and ``docs/solver.md`` through ``bench/paper_scale_doc.py``.

A fresh-seed comparison is one paper-scale database (a new ``study.seed``, 150,000 cases)
on which each study reads its sealed labels once: the faithful ``paper``, the current
``paper-ext``, ``paper-acq`` (sequential acquisition) on the same solver tables
(``ingest.source``, ``ingest.drag = "induced"``), and ``paper-drag`` (total drag), whose
``generate`` made the tables. ``acquisition-compare.json`` beside them is
``bench/acquisition_compare.py``'s record of ``paper-acq`` against the one-shot
``paper-ext``.
"""

from __future__ import annotations

import json
from pathlib import Path

from wingopt.conventions import method_key

from doc_format import DASH, table
from doc_format import f as _f
from doc_format import n as _n
from doc_format import pct as _pct

#: The fresh seed of the 2026-12-20 comparison.
SEED = 20261221
#: The fresh-seed studies, each committed under ``lockfiles/seed-<SEED>/<preset>/``.
PRESETS = ("paper", "paper-ext", "paper-acq", "paper-drag")
def committed(lockfiles: Path) -> tuple[str, ...]:
    """The fresh-seed studies committed under ``lockfiles`` (``tests/test_reference_lockfiles.py``
    names the ones that must be)."""
    return tuple(p for p in PRESETS if (lockfiles / f"seed-{SEED}" / p / "wingopt.lock").is_file())


#: Column order: (folder under lockfiles/, label).
COLUMNS = (
    ("paper-metrics", "`paper`, seed 20260612 (committed)"),
    ("paper-ext/metrics", "`paper-ext`, seed 20260612 (last round)"),
    (f"seed-{SEED}/paper/metrics", f"`paper`, seed {SEED}"),
    (f"seed-{SEED}/paper-ext/metrics", f"`paper-ext`, seed {SEED}"),
    (f"seed-{SEED}/paper-acq/metrics", f"`paper-acq`, seed {SEED}"),
    (f"seed-{SEED}/paper-drag/metrics", f"`paper-drag`, seed {SEED} (total drag)"),
)
OBJECTIVES = (("drag", "J_D"), ("bending", "J_B"), ("directional", "J_dir"))


def _load(folder: Path) -> dict[str, dict] | None:
    if not folder.is_dir():
        return None
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def _cert(m: dict) -> tuple[str, float]:
    c = m["search"]["certificate"]
    return c["method"], c.get("level", 0.95)


def _key(m: dict) -> str:
    return method_key(*_cert(m))


def _nrmse(m):
    e = m["evaluate"]["nrmse"]["physics_ensemble"]
    return f"{_f(e['id'], 4)} / {_f(e['ood'], 4)}"


def _coverage(m):
    c = m["evaluate"]["coverage"].get(_cert(m)[0])
    if c is None:
        return DASH
    s = f"{_f(c['id'], 4)} / {_f(c['ood'], 4)}"
    return s + (f"; OOD not certifiable {_pct(c['ood_not_certifiable'])}" if "ood_not_certifiable" in c else "")


def _global(m):
    c = m["evaluate"]["coverage"]["global_joint"]
    return f"{_f(c['id'], 4)} / {_f(c['ood'], 4)}"


def _screens(m):
    return f"{_n(m['search']['counts']['all'])} / {_n(m['search']['nondominated'])}"


def _fronts(m):
    r = m["search"]["front_ranges"]
    return (f"{_f(r['J_D'][0], 1)}–{_f(r['J_D'][1], 1)}; {_f(r['J_B'][0] / 1e3, 2)}–{_f(r['J_B'][1] / 1e3, 2)}; "
            f"{_f(r['J_dir'][0], 3)}–{_f(r['J_dir'][1], 3)}")


def _runs(m):
    v = m["verify"]
    b = v["bounds_ok"]
    return f"{v['hard_feasible_runs']}/{v['n_runs']}; {b['drag']}, {b['bending']}, {b['directional']}"


def _joint(m):
    v = m["verify"]
    share = v["joint_coverage"].get(_key(m))
    if share is None:
        return DASH
    return f"{int(round(share * v['n_runs']))}/{v['n_runs']} (`{_key(m)}`)"


def _audit(m):
    a = m["verify"].get("front_audit")
    if not a:
        return DASH
    band = "within" if a["within_band"] else "outside"
    return (f"{_pct(a['joint_coverage'])} of {_n(a['points'])} points at {a['n']} designs "
            f"({band} {_pct(a['band_95'][0])}–{_pct(a['band_95'][1])}); hard-feasible {_pct(a['hard_feasible'])}")


def _slack(m):
    s = m["verify"].get("slack")
    if not s:
        return DASH
    return " / ".join(_pct(s[k]["relative_median"], 2) if "relative_median" in s[k] else DASH
                      for k in ("drag", "bending"))


def _seconds(stage):
    def g(m):
        t = m.get(stage, {}).get("timing", {}).get("seconds")
        return DASH if t is None else f"{t:,.0f}"
    return g


def _on_limit(m):
    a = m["search"].get("acquisition")
    if not a:
        return DASH
    r = a["per_round"]
    return " → ".join(_pct(x["on_support_limit"]) for x in r)


ROWS = (
    ("ensemble NRMSE, ID / OOD (Table 5)", _nrmse),
    ("global joint 95%, ID / OOD coverage (Table 6)", _global),
    ("search certificate", lambda m: f"`{_key(m)}`"),
    ("its ID / OOD coverage (Table 6 rows)", _coverage),
    ("all screens / nondominated (Table 7)", _screens),
    ("front ranges J_D [N]; J_B [kN m]; J_dir", _fronts),
    ("hard-feasible runs; bounds met (drag, bending, directional)", _runs),
    ("the search certificate's joint coverage of the 60 runs (Table 10)", _joint),
    ("front audit: joint coverage (95% binomial band)", _audit),
    ("median bound slack over the realised value at the frozen designs, J_D / J_B", _slack),
    ("front on the support limit (one-shot, equal-budget start, rounds)", _on_limit),
    ("`train` [s]", _seconds("train")),
    ("`search` [s] (with the acquisition rounds)", _seconds("search")),
    ("`verify` [s] (with the front audit)", _seconds("verify")),
)


def _cell(fn, m) -> str:
    try:
        return fn(m)
    except (KeyError, TypeError, IndexError):
        return DASH


def fresh_seed(lockfiles: Path) -> list[str]:
    """The fresh-seed studies beside the committed seed's: one row per quantity."""
    cols = [(label, _load(lockfiles / folder)) for folder, label in COLUMNS]
    cols = [(label, m) for label, m in cols if m is not None]
    rows = [[q, *(_cell(fn, m) for _, m in cols)] for q, fn in ROWS]
    return table(["quantity", *(label for label, _ in cols)], rows)


def acquisition_rounds(lockfiles: Path) -> list[str]:
    """``paper-acq``'s rounds (``search.metrics.acquisition.per_round``)."""
    m = _load(lockfiles / f"seed-{SEED}" / "paper-acq" / "metrics")
    if m is None:
        return [f"*`paper-acq` on seed {SEED} is not committed.*"]
    a = m["search"]["acquisition"]
    rows = []
    for r in a["per_round"]:
        label = "equal-budget start" if r.get("equal_budget_start") else ("one-shot" if r["round"] == 0 else str(r["round"]))
        rows.append([label, _n(r["n_train"]), _n(r["n_calibration"]), _n(r["acquired_cases"]), _n(r["feasible"]),
                     _n(r["front"]), _f(r["hypervolume"], 4), _pct(r["on_support_limit"]),
                     _f(r["front_width_median"], 4), _f(r["global_quantile"], 4), _f(r["support_limit"], 4)])
    return table(["round", "training rows", "calibration rows", "acquired cases", "feasible", "front",
                   "predicted front hypervolume", "front on the support limit", "median certified width at the front",
                   "global 95% quantile", "support limit d20"], rows)


STAGES = ("ingest", "split", "train", "calibrate", "evaluate", "search", "freeze", "verify")


def _stage_seconds(m: dict) -> float:
    return sum(m[s]["timing"]["seconds"] for s in STAGES)


def _cost(lockfiles: Path, one_shot: str) -> str:
    """The acquisition rounds' time (``paper-acq``'s search less the one-shot study's)
    over the one-shot study's wall time: the ``generate`` of its solver tables (the seed's
    one, ``paper-drag``'s) and its own stages, from the stages' ``timing.seconds``."""
    seed = lockfiles / f"seed-{SEED}"
    acq, one, gen = (_load(seed / p / "metrics") for p in ("paper-acq", one_shot, "paper-drag"))
    extra = acq["search"]["timing"]["seconds"] - one["search"]["timing"]["seconds"]
    wall = gen["generate"]["timing"]["seconds"] + _stage_seconds(one)
    return f"{extra:,.0f} s of {wall:,.0f} s ({100 * extra / wall:+.1f}%)"


def acquisition_comparison(lockfiles: Path) -> list[str]:
    """``bench/acquisition_compare.py``'s records against the one-shot studies of the seed,
    and the rounds' cost."""
    rows = []
    for name, label, one_shot in (("acquisition-compare.json", "`paper-ext` (equal budget)", "paper-ext"),
                                  ("acquisition-compare-paper.json", "`paper` (faithful)", "paper")):
        p = lockfiles / f"seed-{SEED}" / name
        if not p.is_file() or _load(lockfiles / f"seed-{SEED}" / one_shot / "metrics") is None:
            continue
        c = json.loads(p.read_text())
        d = c["challengers_realised_dominated"]
        hv = c["realised_hypervolume"]
        rows.append([label, f"{_f(hv['one_shot'], 4)} → {_f(hv['acquisition'], 4)} ({100 * c['realised_hypervolume_gain']:+.1f}%)",
                     f"{d['count']} of {d['of']} ({d['matched']} matched)",
                     ", ".join(_f(c["slack_ratio"][k], 2) for k, _ in OBJECTIVES), _cost(lockfiles, one_shot)])
    return table(["one-shot study", "realised hypervolume of the 20 verified designs",
                  "one-shot designs realised-dominated by their challenger",
                  "median bound slack ratio, acquisition / one-shot (J_D, J_B, J_dir)",
                  "rounds' time over the one-shot study's wall time (its generate and stages)"], rows)
