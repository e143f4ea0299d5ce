"""Slow tier (`make test-slow`): the quick preset's acceptance (issues 5, 6 and 7).

Runs the whole default study (about 2–3 minutes on 2 cores) and checks what the closing
note reports: the global joint 95% interval covers the ID test within 1.5 points of 95%,
and the support-Mondrian 95% quantiles increase from the best-supported to the most
distant bin, none of them at the order-statistic cap.
"""

import json

import numpy as np
import pytest

from conftest import invoke

pytestmark = pytest.mark.slow


def test_quick_preset_calibration_acceptance(tmp_path):
    ws = tmp_path / "ws"
    res = invoke("run", "all", "--workspace", ws)
    assert res.exit_code == 0, res.output
    cal = json.loads((ws / "artifacts/calibrate/metrics.json").read_text())
    ev = json.loads((ws / "artifacts/evaluate/metrics.json").read_text())
    assert abs(ev["coverage"]["global_joint"]["id"] - 0.95) <= 0.015
    q = cal["quantiles"]["support_95"]
    assert np.all(np.diff(q) > 0), q
    assert not any(cal["quantiles"]["capped"]["support_95"]) and not cal["quantiles"]["capped"]["global_95"]
    # the physics ensemble is the most accurate model on the ID test and on the OOD set
    for key in ("id", "ood"):
        assert min(ev["nrmse"], key=lambda m: ev["nrmse"][m][key]) == "physics_ensemble"
    # issue 6 on the same study: the whole loop, search to verify
    se = json.loads((ws / "artifacts/search/metrics.json").read_text())
    fr = json.loads((ws / "artifacts/freeze/metrics.json").read_text())
    ve = json.loads((ws / "artifacts/verify/metrics.json").read_text())
    assert se["n_geometries"] == 16384 and se["nondominated"] >= 20
    assert len(fr["ids"]) == 20 and ve["n_runs"] == 60
    assert ve["r2_min"] > 0.99 and ve["nrmse_mean"] < 0.05
    assert ve["joint_coverage"]["global_joint_95"] >= 0.9
    assert ve["hard_feasible"] >= 18 and min(ve["bounds_ok"].values()) >= 18
    # the Sobol inputs match the committed reference exactly on any machine
    from pathlib import Path
    ref = json.loads((Path(__file__).parents[1] / "lockfiles" / "quick-full-study.lock").read_text())
    mine = json.loads((ws / "wingopt.lock").read_text())
    pick = lambda lk: {o["artifact"]: o["content_hash"] for o in lk["stages"]["generate"]["outs"]}  # noqa: E731
    assert pick(mine)["generate.inputs"] == pick(ref)["generate.inputs"]
    # issue 7 on the same study: every table and figure, and every F3 row paired with the paper's
    from wingopt.report import Study, build

    rep = build(Study.load(ws))
    assert rep.unavailable == {} and len(rep.tables) == 12 and rep.figure_count == 18
    assert all("—" not in r[3:] for r in rep.tables["sensitivity"].rows)
    res = invoke("report", "--workspace", ws)
    assert res.exit_code == 0 and (ws / "report" / "index.html").stat().st_size > 500_000
