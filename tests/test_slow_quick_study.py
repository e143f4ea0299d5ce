"""Slow tier (`make test-slow`): the quick preset's calibration acceptance (issue 5).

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
