"""``search.target_calibration`` in a study (preset ``smoke-acq``): the solver runs at the
drawn front designs' trimmed points, the per-speed quantiles of their scores become the
certificate's, freeze's bounds use them, and the certified front is the other front
designs (``wingopt.calibration.target``)."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import continued_study, invoke
from wingopt.calibration.conformal import OPT_INDEX, OPT_TARGETS, conformal_quantile
from wingopt.conventions import INPUT_COLUMNS, TARGET_COLUMNS
from wingopt.pipeline.presets import load_preset
from wingopt.solver.batch import solve_inputs

pytestmark = pytest.mark.integration


def _art(ws, artifact):
    stage, name = artifact.split(".")
    return pq.read_table(ws / "artifacts" / stage / f"{name}.parquet").to_pydict()


@pytest.fixture(scope="module")
def acq(smoke_upstream, tmp_path_factory):
    """A smoke-acq study, continued from the smoke study's shared stages."""
    return continued_study(smoke_upstream, tmp_path_factory.mktemp("smoke-acq"), "smoke-acq")


def test_the_faithful_presets_do_not_calibrate_on_the_target():
    for name in ("smoke", "quick", "paper", "quick-ext", "paper-opt"):
        s = load_preset(name).search
        assert s.target_calibration == 0 and s.model_dump()["target_calibration"] == 0
    assert load_preset("smoke-acq").search.target_calibration == 12
    # paper-acq: quick-acq's design on paper-ext (the paper database and lattice)
    p, base = load_preset("paper-acq"), load_preset("paper-ext")
    assert (p.search.acquisition_rounds, p.search.acquisition_batch, p.search.target_calibration) == (2, 300, 200)
    assert p.search.method == "global_joint" and p.train == base.train and p.calibrate == base.calibrate
    assert p.study == base.study and p.solver == base.solver


def test_smoke_acq_calibrates_on_solver_runs_at_its_front(acq):
    m = json.loads((acq / "artifacts/search/metrics.json").read_text())["target_calibration"]
    cal = _art(acq, "search.target_calibration")
    K = len(load_preset("smoke-acq").search.speeds)
    ids = np.array(cal["candidate_id"])
    assert len(ids) == m["n"] * K == 12 * K and cal["point"] == list(range(K)) * 12
    # the solver's outputs, as a fresh solve of the same inputs (one design)
    s = load_preset("smoke-acq").solver
    x = np.column_stack([cal[c][:K] for c in INPUT_COLUMNS])
    fresh = solve_inputs(x, s.n_chord, s.n_span, 32)
    assert all(np.array_equal(fresh[t], cal[t][:K]) for t in TARGET_COLUMNS)
    # the drawn designs were on the front before, are not on the certified front after
    cand = _art(acq, "search.candidates")
    front = {i for i, f in zip(cand["candidate_id"], cand["nondominated"]) if f}
    assert not front & set(ids) and len(front) == m["front_after"] <= m["front_before"] - 12
    # the quantiles: each speed's conformal quantile of the stored scores
    score = np.array(cal["score"]).reshape(-1, K)
    q = [conformal_quantile(score[:, k], 0.05) for k in range(K)]
    assert m["quantiles"] == q
    cert = json.loads((acq / "artifacts/search/certificate.json").read_text())
    assert cert["target_quantiles"] == q
    frozen_cert = json.loads((acq / "artifacts/freeze/certificate.json").read_text())
    assert frozen_cert["target_quantiles"] == q
    # freeze's certificate bounds: mu -+ q_k (sigma + eps) on the 14 optimisation outputs
    eps = np.array(frozen_cert["floors"])
    b = _art(acq, "freeze.bounds")
    rows = [r for r, (mt, lv) in enumerate(zip(b["method"], b["level"])) if mt == "global_joint" and lv == 0.95]
    opt = {TARGET_COLUMNS[j] for j in OPT_INDEX}
    assert opt == set(OPT_TARGETS)
    for r in rows:
        if b["target"][r] in opt:
            j = TARGET_COLUMNS.index(b["target"][r])
            h = q[b["point"][r]] * (b["sigma"][r] + eps[j])
            assert b["hi"][r] == pytest.approx(b["mu"][r] + h, rel=1e-12, abs=1e-15)
            assert b["lo"][r] == pytest.approx(b["mu"][r] - h, rel=1e-12, abs=1e-15)
    assert (score > 0).all() and m["design_quantile"] == conformal_quantile(score.max(axis=1), 0.05)


def test_target_calibration_needs_the_global_joint_certificate(tmp_path):
    res = invoke("run", "generate", "--workspace", tmp_path / "ws", "--preset", "smoke-ext",
                 "--set", "search.target_calibration=10")
    assert res.exit_code != 0 and "target_calibration replaces the global_joint quantile" in res.output


def test_smoke_acq_acquires_at_equal_budget_and_freezes_on_its_final_calibration(acq):
    s = load_preset("smoke-acq").search
    K = len(s.speeds)
    m = json.loads((acq / "artifacts/search/metrics.json").read_text())["acquisition"]
    got = _art(acq, "search.acquired")
    budget = s.acquisition_rounds * s.acquisition_batch * K
    # equal budget: as many training cases dropped as acquired, and the whole budget spent
    assert m["dropped_training_rows"] == budget == m["acquired_cases"] == len(got["round"])
    assert sorted(set(got["round"])) == [1, 2]
    per_round = [set(i for i, r in zip(got["candidate_id"], got["round"]) if r == k) for k in (1, 2)]
    assert all(len(p) == s.acquisition_batch for p in per_round) and not per_round[0] & per_round[1]
    # one role per geometry, as declared
    role = {}
    for i, r in zip(got["candidate_id"], got["role"]):
        assert role.setdefault(i, r) == r and r in ("train", "calibration")
    # the solver's outputs at the first acquired geometry, solved again
    sv = load_preset("smoke-acq").solver
    x = np.column_stack([got[c][:K] for c in INPUT_COLUMNS])
    fresh = solve_inputs(x, sv.n_chord, sv.n_span, 32)
    assert all(np.array_equal(fresh[t], got[t][:K]) for t in TARGET_COLUMNS)
    rounds = _art(acq, "search.rounds")
    assert rounds["round"] == [0, 0, 1, 2] and rounds["equal_budget_start"] == [False, True, False, False]
    n_train = rounds["n_train"]
    n_cal_rows = sum(1 for r in got["role"] if r == "calibration")
    assert n_train[-1] - n_train[1] == budget - n_cal_rows and n_train[1] == n_train[0] - budget
    # freeze decided with the final calibration, not calibrate's
    final = json.loads((acq / "artifacts/search/acquisition_intervals.json").read_text())
    frozen_cert = json.loads((acq / "artifacts/freeze/certificate.json").read_text())
    calibrated = json.loads((acq / "artifacts/calibrate/intervals.json").read_text())
    assert frozen_cert["floors"] == final["floors"] != calibrated["floors"]
    assert _art(acq, "search.acquisition_model") != _art(acq, "train.model")


def test_status_shows_the_rounds(acq):
    res = invoke("status", "--workspace", acq)
    assert res.exit_code == 0, res.output
    rounds = _art(acq, "search.rounds")
    line = next(x for x in res.output.splitlines() if x.startswith("acquisition in search"))
    assert f"{max(rounds['round'])} rounds, {sum(rounds['acquired_cases'])} solver cases acquired" in line
    assert f"2: {rounds['front'][-1]}" in line


@pytest.mark.slow
def test_smoke_acq_reruns_to_the_same_hashes(acq, tmp_path):
    """A second smoke-acq study with the same seed: every artifact's content hash equal."""
    ws = tmp_path / "again"
    res = invoke("run", "all", "--workspace", ws, "--preset", "smoke-acq")
    assert res.exit_code == 0, res.output
    res = invoke("lock", "check", "--workspace", ws, "--against", acq / "wingopt.lock")
    assert res.exit_code == 0, res.output


def test_acquisition_needs_the_target_calibration(tmp_path):
    res = invoke("run", "generate", "--workspace", tmp_path / "ws", "--preset", "smoke",
                 "--set", "search.acquisition_rounds=2")
    assert res.exit_code != 0 and "search.acquisition_rounds needs search.target_calibration > 0" in res.output
    assert not (tmp_path / "ws" / "artifacts").exists()


def test_a_target_calibration_larger_than_the_front_is_one_line(evaluated):
    res = invoke("run", "search", "--workspace", evaluated, "--set", "search.target_calibration=5000")
    assert res.exit_code != 0
    assert "search.target_calibration: the population holds" in res.output and "leave none to certify" in res.output
    assert not (evaluated / "artifacts" / "search").exists() or not any((evaluated / "artifacts" / "search").iterdir())


def test_the_comparison_script_reads_two_studies(smoke, acq, tmp_path, capsys):
    """bench/acquisition_compare.py on the faithful smoke study and smoke-acq: the record
    of wingopt.search.comparison, written where asked."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "acquisition_compare.py"
    spec = importlib.util.spec_from_file_location("acquisition_compare", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "cmp.json"
    assert mod.main([str(smoke), str(acq), "--out", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert rec["one_shot_study"] == str(smoke) and rec["hard_feasible"]["one_shot"] <= 20
    ch = rec["challengers_realised_dominated"]
    assert 0 <= ch["count"] <= ch["matched"] <= ch["of"] == 20
    hv = rec["realised_hypervolume"]
    assert rec["realised_hypervolume_gain"] == pytest.approx(hv["acquisition"] / hv["one_shot"] - 1)
    assert set(rec["slack_ratio"]) == {"drag", "bending", "directional"}
    assert mod.main([str(tmp_path), str(acq)]) == 2      # a folder without verify: refused
