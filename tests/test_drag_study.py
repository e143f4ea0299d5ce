"""A study on total drag (preset ``smoke-drag``, beyond the paper): generate writes the
drag's parts beside the total ``CD`` and ``D``, the surrogate's aero head has its drag
head, the search minimises and verify checks the total drag; the faithful presets are
unchanged."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.conftest import invoke, run_study
from wingopt.conventions import INPUT_COLUMNS, dynamic_pressure
from wingopt.pipeline.presets import load_preset
from wingopt.solver.batch import solve_inputs
from wingopt.solver.drag import DRAG_COLUMNS

pytest.importorskip("neuralfoil", reason="the total drag needs NeuralFoil (pip install 'wingopt[drag]')")
pytestmark = pytest.mark.integration


def _art(ws, artifact):
    stage, name = artifact.split(".")
    return pq.read_table(ws / "artifacts" / stage / f"{name}.parquet")


@pytest.fixture(scope="module")
def drag_study(tmp_path_factory):
    return run_study(tmp_path_factory, "smoke-drag")


def test_the_faithful_presets_keep_the_induced_drag():
    for name in ("smoke", "quick", "paper", "quick-ext", "quick-acq"):
        p = load_preset(name)
        assert p.solver.drag == "induced" and p.train.aero_inputs == "similarity"
        assert p.solver.model_dump()["drag"] == "induced" and p.train.model_dump()["aero_inputs"] == "similarity"
    for name in ("smoke-drag", "quick-drag", "paper-drag"):
        p, base = load_preset(name), load_preset(name.removesuffix("-drag"))
        assert p.solver.drag == "total" and p.train.aero_inputs == "viscous"
        assert p.solver.n_span == base.solver.n_span and p.search == base.search and p.study == base.study


def test_generate_writes_the_total_drag_and_its_parts(drag_study):
    aero = _art(drag_study, "generate.aero").to_pydict()
    inputs = _art(drag_study, "generate.inputs").to_pydict()
    assert all(c in aero for c in DRAG_COLUMNS)
    cd = np.array(aero["CD"])
    parts = sum(np.array(aero[c]) for c in ("CD_induced", "CD_profile", "CD_parasite"))
    np.testing.assert_allclose(cd, parts, rtol=1e-14)
    assert np.all(np.array(aero["CD_profile"]) > 0.004) and np.all(np.array(aero["CD_parasite"]) > 0.002)
    # a fresh solve of the first cases: the same table
    s = load_preset("smoke-drag").solver
    x = np.column_stack([inputs[c][:8] for c in INPUT_COLUMNS])
    fresh = solve_inputs(x, s.n_chord, s.n_span, 8, drag="total")
    for c in ("CD", "D", *DRAG_COLUMNS):
        np.testing.assert_array_equal(fresh[c], aero[c][:8], err_msg=c)
    # the database's CD is the total: the surrogate learns it
    db = _art(drag_study, "ingest.database").to_pydict()
    assert np.array_equal(np.array(db["CD"]), cd[np.argsort(aero["case_id"])])


def test_the_surrogate_has_its_drag_head(drag_study):
    from wingopt.surrogate.bundle import Bundle

    bundle = Bundle.from_table(_art(drag_study, "train.model"))
    assert bundle.ensemble.aero_inputs == "viscous" and bundle.ensemble.drag is not None
    again = Bundle.from_table(bundle.to_table())
    feats = _art(drag_study, "split.validation_features").to_pydict()
    from wingopt.conventions import FEATURE_COLUMNS

    X = np.column_stack([feats[c][:64] for c in FEATURE_COLUMNS])
    np.testing.assert_array_equal(bundle.members(X), again.members(X))
    # the aero head alone gives the members' aero targets, drag head included
    from wingopt.surrogate.nets import AERO_INDEX

    np.testing.assert_allclose(bundle.aero_members(X), bundle.members(X)[..., AERO_INDEX], rtol=1e-6, atol=1e-9)
    metrics = json.loads((drag_study / "artifacts/train/metrics.json").read_text())
    assert metrics["models"]["physics_ensemble"]["rank"] > 0.95  # the CD ranking (0.75 without the drag head)


def test_verify_checks_the_total_drag(drag_study):
    truth = _art(drag_study, "verify.truth").to_pydict()
    assert all(c in truth for c in DRAG_COLUMNS)
    cd, cdi = np.array(truth["CD"]), np.array(truth["CD_induced"])
    assert np.all(cd > 2 * cdi)  # at 38-52 m/s the profile and parasite drag outweigh the induced
    q = dynamic_pressure(np.array(truth["V"]))
    np.testing.assert_allclose(truth["D"], q * np.array(truth["S"]) * cd, rtol=1e-13)
    m = json.loads((drag_study / "artifacts/verify/metrics.json").read_text())
    assert m["bounds_ok"]["drag"] == m["n_designs"] and m["joint_coverage"]["global_joint_95"] >= 0.9
    # J_D is on the total drag: each design's realised J_D is the speed-weighted total D
    objectives = _art(drag_study, "verify.objectives").to_pydict()
    w = np.array(load_preset("smoke-drag").search.speed_weights)
    ids, D = np.array(truth["candidate_id"]), np.array(truth["D"])
    for cid, J in zip(objectives["candidate_id"], objectives["J_D_realised"]):
        assert J == pytest.approx(float(D[ids == cid] @ w), rel=1e-12)


def test_verify_writes_the_speed_polar_of_the_named_designs(drag_study):
    """The polar's points are trimmed by the solver (L = W to 1e-6), its glide ratio and
    sink rate are W / D and V D / W, and the named designs' best glide and minimum sink lie
    in the range of real sailplanes near 600 kg (ASK 21: 34 and 0.65 m/s; Duo Discus, 700 kg:
    45 and 0.58 m/s; docs/solver.md), widened for the smoke lattice: L/D 25-55, sink 0.5-1.5 m/s."""
    from wingopt.conventions import reference_geometry
    from wingopt.solver.polar import POLAR_SPEEDS

    polar = _art(drag_study, "verify.polar").to_pydict()
    designs = _art(drag_study, "freeze.designs").to_pydict()
    W = json.loads((drag_study / "artifacts/freeze/certificate.json").read_text())["mission"]["weight"]
    named = [i for i, r in zip(designs["candidate_id"], designs["roles"]) if r in ("min_drag", "min_bending",
                                                                                     "min_directional", "knee")]
    assert list(dict.fromkeys(polar["candidate_id"])) == named
    assert len(polar["V"]) == len(named) * len(POLAR_SPEEDS)
    row = {c: designs[c][designs["candidate_id"].index(named[0])] for c in designs}
    S, _, _ = reference_geometry(row["c_r"], row["b"], row["taper"])
    k = [i for i, c in enumerate(polar["candidate_id"]) if c == named[0] and polar["attached"][i]]
    V, CL, D = (np.array([polar[c][i] for i in k]) for c in ("V", "CL", "D"))
    np.testing.assert_allclose(CL * dynamic_pressure(V) * S, W, rtol=1e-6)
    np.testing.assert_allclose([polar["LD"][i] for i in k], W / D, rtol=1e-12)
    np.testing.assert_allclose([polar["sink"][i] for i in k], V * D / W, rtol=1e-12)
    # a fresh solver run at one polar point: the same drag, to the trim's tolerance (the
    # batch's secant steps go on until every point has converged)
    from wingopt.solver.polar import speed_polar

    s = load_preset("smoke-drag").solver
    geometry = np.array([[row[c] for c in ("c_r", "sweep", "b", "twist", "taper", "dihedral")]])
    again = speed_polar(geometry, W, [V[3]], s.n_chord, s.n_span)
    assert again["D"][0] == pytest.approx(D[3], rel=1e-6)
    summary = json.loads((drag_study / "artifacts/verify/metrics.json").read_text())["polar"]
    for r in summary:
        assert 25 <= r["best_LD"] <= 55 and 0.5 <= r["min_sink"] <= 1.5
        assert r["V_min_sink"] < r["V_best_LD"]  # minimum sink comes at a lower speed than best glide
    # the report's section
    res = invoke("report", "--workspace", drag_study)
    assert res.exit_code == 0, res.output
    md = (drag_study / "report" / "summary.md").read_text()
    assert "Speed polar of the named designs" in md and "Total drag and its parts at the mission speeds" in md
    assert "| Drag | the lattice's induced-like drag" in md  # the differences from the paper say so
    html = (drag_study / "report" / "index.html").read_text()
    assert 'data-figure="speed_polar"' in html


def test_a_faithful_study_runs_on_the_induced_part_of_a_total_drag_database(drag_study, smoke, tmp_path):
    """``ingest.drag = "induced"``: the smoke study on the smoke-drag study's solver tables
    gets the database of the faithful smoke study, bit for bit (the lattice's induced drag
    does not depend on the drag model), so one generate serves both; without a total-drag
    table the setting is refused in one line."""
    ws = tmp_path / "faithful"
    res = invoke("run", "all", "--workspace", ws, "--preset", "smoke", "--until", "ingest",
                 "--set", f"ingest.source={drag_study / 'artifacts' / 'generate'}", "--set", "ingest.drag=induced")
    assert res.exit_code == 0, res.output
    got, want = _art(ws, "ingest.database"), _art(smoke, "ingest.database")
    assert got.equals(want)
    m = json.loads((ws / "artifacts/ingest/metrics.json").read_text())
    assert m["drag"].startswith("the induced part")
    res = invoke("run", "ingest", "--workspace", tmp_path / "refused", "--preset", "smoke",
                 "--set", f"ingest.source={smoke / 'artifacts' / 'generate'}", "--set", "ingest.drag=induced")
    assert res.exit_code != 0 and "ingest.drag = 'induced' needs a total-drag aero table" in res.output
