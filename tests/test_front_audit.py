"""The front audit (``freeze.audit``; ``verify.metrics.front_audit``): front designs that
were not frozen, drawn by a seeded rule after the representatives, frozen like them and
run through the solver by ``verify``, so that the certificate is checked on many more
points where the designer pushes than the paper's 60 runs."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.stats import binom

from tests.conftest import invoke
from wingopt.calibration.conformal import OPT_TARGETS as OPT14
from wingopt.pipeline.presets import load_preset
from wingopt.search.frozen import audit_draw
from wingopt.search.verification import ObjectiveCheck, VerifiedSet, binomial_band, bound_slack, front_audit



def _art(ws, artifact):
    stage, name = artifact.split(".")
    return pq.read_table(ws / "artifacts" / stage / f"{name}.parquet").to_pydict()


def _metrics(ws, stage):
    return json.loads((ws / "artifacts" / stage / "metrics.json").read_text())


def test_audit_draw_excludes_the_frozen_designs_and_is_seeded():
    front = np.array([9, 3, 5, 1, 7, 11, 13, 15])
    frozen = np.array([3, 7, 100])
    eligible = [1, 5, 9, 11, 13, 15]
    assert audit_draw(front, frozen, 100, 0) == eligible        # fewer eligible than asked: all of them
    assert audit_draw(front, frozen, 0, 0) == [] and audit_draw(front[:0], frozen, 5, 0) == []
    a = audit_draw(front, frozen, 3, 0)
    # by hand: the generator's choice over the eligible ids in ascending order
    pick = np.random.default_rng(0).choice(6, size=3, replace=False)
    assert a == sorted(eligible[i] for i in pick)
    assert a == audit_draw(front[::-1], frozen, 3, 0)           # the order of the front does not matter
    draws = {tuple(audit_draw(front, frozen, 3, s)) for s in range(20)}
    assert len(draws) > 5 and all(set(d) <= set(eligible) and len(d) == 3 for d in draws)


def _verified(J_bound, J_real, run_ok):
    J_bound, J_real = np.asarray(J_bound, float), np.asarray(J_real, float)
    ok = J_real <= J_bound
    return VerifiedSet(np.arange(len(J_bound)), J_bound, ObjectiveCheck(J_real, ok, np.ones(len(J_bound), bool)),
                       np.asarray(run_ok, bool))


def test_bound_slack_and_front_audit_by_hand():
    v = _verified([[11, 120, 0.5], [22, 230, 0.2], [30, 300, 0.0]],
                  [[10, 100, 0.0], [20, 200, 0.3], [31, 250, 0.0]],
                  [[1, 1], [1, 0], [1, 1]])
    s = bound_slack(v)
    assert s["drag"] == {"objective": "J_D", "median": 1.0, "max": 2.0, "min": -1.0,
                         "relative_median": pytest.approx(0.1)}          # 0.1, 0.1, -1/31
    assert s["bending"]["median"] == 30 and s["bending"]["relative_median"] == pytest.approx(0.2)  # .2 .15 .2
    assert s["directional"]["median"] == pytest.approx(0.0) and "relative_median" not in s["directional"]
    cov = {"method": ["global_joint_95", "raw_95"], "joint_coverage": [5 / 6, 0.5]}
    a = front_audit(v, cov, "global_joint_95", 0.95)
    assert a["n"] == 3 and a["points"] == 6 and a["joint_coverage"] == 5 / 6
    assert a["hard_feasible"] == pytest.approx(2 / 3) and a["hard_feasible_runs"] == pytest.approx(5 / 6)
    assert a["bounds_ok"] == {"drag": pytest.approx(2 / 3), "bending": 1.0, "directional": pytest.approx(2 / 3)}
    assert a["band_95"] == [binom.ppf(0.025, 6, 0.95) / 6, 1.0] and a["within_band"] == (a["band_95"][0] <= 5 / 6)
    # 600 points at 95%: the band the issue quotes (at least 93%)
    lo, hi = binomial_band(600, 0.95)
    assert 0.93 <= lo < 0.95 < hi <= 0.97


def test_the_audit_settings_are_hashed_and_schema_1_left_them_out_at_their_default():
    """Lock schema 2 hashes the audit settings as they are; schema 1 (studies locked before
    the audit existed) left them out at their defaults, which ``wingopt lock migrate`` undoes."""
    from wingopt.pipeline.schema1 import v1_params

    d = load_preset("smoke").freeze.model_dump()
    assert d["audit"] == 200 and d["audit_seed"] == 0
    assert v1_params({"freeze": d}) == {"freeze": {"designs": d["designs"]}}
    assert v1_params({"freeze": {**d, "audit": 50}})["freeze"]["audit"] == 50


def test_smoke_study_audits_its_unfrozen_front(smoke):
    lock = json.loads((smoke / "wingopt.lock").read_text())
    seals = {o["artifact"]: o["seal"] for e in lock["stages"].values() for o in e["outs"]}
    for name in ("audit_designs", "audit_operating_points", "audit_bounds"):
        assert seals[f"freeze.{name}"] == "frozen"
    for name in ("audit_truth", "audit_objectives"):
        assert seals[f"verify.{name}"] == "external-results"
    cand = _art(smoke, "search.candidates")
    front = {i for i, nd in zip(cand["candidate_id"], cand["nondominated"]) if nd}
    frozen = set(_art(smoke, "freeze.designs")["candidate_id"])
    audited = _art(smoke, "freeze.audit_designs")
    fm = _metrics(smoke, "freeze")["audit"]
    assert set(audited["candidate_id"]) <= front - frozen
    assert fm["eligible"] == len(front - frozen) and fm["n"] == min(200, fm["eligible"]) == len(audited["roles"]) > 0
    assert audited["roles"] == ["audit"] * fm["n"]
    # joint coverage of the certificate over the 14 optimisation outputs, from the tables
    truth = _art(smoke, "verify.audit_truth")
    b = _art(smoke, "freeze.audit_bounds")
    key = {(i, p, t): (lo, hi) for i, p, m, lv, t, lo, hi in zip(b["candidate_id"], b["point"], b["method"],
                                                                  b["level"], b["target"], b["lo"], b["hi"])
           if m == "global_joint" and lv == 0.95}
    inside = [all(key[(i, p, t)][0] <= truth[t][r] <= key[(i, p, t)][1] for t in OPT14)
              for r, (i, p) in enumerate(zip(truth["candidate_id"], truth["point"]))]
    m = _metrics(smoke, "verify")["front_audit"]
    assert m["n"] == fm["n"] and m["points"] == 3 * fm["n"] == len(inside)
    assert m["certificate"] == "global_joint_95" and m["joint_coverage"] == pytest.approx(np.mean(inside))
    obj = _art(smoke, "verify.audit_objectives")
    for o, name in (("J_D", "drag"), ("J_B", "bending"), ("J_dir", "directional")):
        assert m["bounds_ok"][name] == pytest.approx(np.mean(obj[f"{o}_ok"]))
        gap = np.array(obj[f"{o}_bound"]) - np.array(obj[f"{o}_realised"])
        assert m["slack"][name]["median"] == pytest.approx(np.median(gap))
    assert m["hard_feasible"] == pytest.approx(np.mean(obj["hard_feasible"]))


@pytest.mark.integration
def test_no_audit_writes_no_audit_artifacts(searched):
    """``freeze.audit = 0``: freeze and verify write no audit tables; front_audit is None."""
    frozen = searched
    res = invoke("run", "freeze", "--workspace", frozen, "--set", "freeze.audit=0")
    assert res.exit_code == 0, res.output
    assert not (frozen / "artifacts/freeze/audit_designs.parquet").exists()
    assert _metrics(frozen, "freeze")["audit"]["n"] == 0
    res = invoke("run", "verify", "--workspace", frozen, "--set", "freeze.audit=0")
    assert res.exit_code == 0, res.output
    assert _metrics(frozen, "verify")["front_audit"] is None
    assert not (frozen / "artifacts/verify/audit_truth.parquet").exists()
