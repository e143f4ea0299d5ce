"""Stages ``search``, ``freeze`` and ``verify`` on the smoke study: the lock and metrics
they leave, recomputation from their artifacts, and every refusal after a freeze and
after verification."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import drop_lock_entries, invoke, stage_hashes
from wingopt.calibration.conformal import OPT_INDEX, ConformalIntervals
from wingopt.conventions import BOUNDS, INPUT_COLUMNS, TARGET_COLUMNS, level_key, method_key
from wingopt.pipeline import Definitions, load_definitions, load_preset
from wingopt.pipeline import policy, seals
from wingopt.conventions import GEOMETRY_COLUMNS
from wingopt.search.robust import OBJECTIVES, SCREENS
from wingopt.search.frozen import interval_methods

#: end to end (studies, subprocesses or external tools): not in `make test-fast`
pytestmark = pytest.mark.integration

T = {t: j for j, t in enumerate(TARGET_COLUMNS)}
P = len(TARGET_COLUMNS)


def art(ws, stage, name):
    p = ws / "artifacts" / stage / name
    return json.loads(p.read_text()) if name.endswith(".json") else pq.read_table(p).to_pandas()


def lock(ws):
    return json.loads((ws / "wingopt.lock").read_text())


# ------------------------------------------------------------- lock, metrics

def test_run_all_leaves_every_stage_done_with_the_declared_seals(smoke):
    status = json.loads(invoke("status", "--json", "--workspace", smoke).output)
    assert {r["stage"]: r["state"] for r in status["stages"]} == {s.name: "done" for s in load_definitions().stages}
    outs = {o["artifact"]: o["seal"] for e in lock(smoke)["stages"].values() for o in e["outs"]}
    for name in ("designs", "operating_points", "bounds", "certificate"):
        assert outs[f"freeze.{name}"] == seals.FROZEN
    assert outs["freeze.metrics"] == seals.OPEN
    assert all(outs[a] == seals.EXTERNAL_RESULTS for a in outs if a.startswith("verify."))
    assert len([a for a in outs if a.startswith("verify.")]) == 9  # 7 and the front audit's 2
    assert status["sealed_by"] == {"frozen": ["freeze"], "external_results": ["verify"]}
    assert status["lineage"]["id"] and status["lineage"]["parent"] is None
    # no test, OOD or hidden labels behind anything the search, freeze or verify wrote
    for stage in ("search", "freeze", "verify"):
        for o in lock(smoke)["stages"][stage]["outs"]:
            assert set(o["labels"]) <= {"train", "validation", "calibration"}, o["artifact"]


def test_search_metrics_hold_the_screening_table_and_sensitivity(smoke):
    m = json.loads(invoke("status", "--json", "--workspace", smoke).output)["metrics"]["search"]
    preset = load_preset("smoke")
    assert m["n_geometries"] == 2 ** preset.search.log2_geometries
    assert set(m["counts"]) == {*SCREENS, "all"}
    assert m["feasible"] == m["counts"]["all"] <= min(m["counts"][s] for s in SCREENS)
    assert 0 < m["nondominated"] <= m["feasible"]
    by_speed = m["untrimmable_by_speed"].values()
    assert max(by_speed) <= m["untrimmable"] <= sum(by_speed)
    s = m["sensitivity"]
    base = s[f"lift_tolerance_{level_key(preset.search.lift_tolerance)}"]
    assert base["feasible"] == m["feasible"] == s["global_joint_95"]["feasible"] == s["load_q95"]["feasible"]
    # nested bounds and thresholds give nested feasible sets
    assert s["mean_only"]["feasible"] >= s["global_joint_90"]["feasible"] >= s["global_joint_95"]["feasible"]
    tol = sorted(preset.search.sensitivity_lift_tolerances)
    assert [s[f"lift_tolerance_{level_key(t)}"]["feasible"] for t in tol] == \
        sorted(s[f"lift_tolerance_{level_key(t)}"]["feasible"] for t in tol)
    assert len(s) == 1 + 2 + 1 + len(tol) + len(preset.search.sensitivity_load_percentiles) + 1  # + tau = 0
    assert s["load_q90"]["feasible"] <= s["load_q95"]["feasible"] <= s["load_q99"]["feasible"]
    assert s["no_support_limit"]["feasible"] >= m["feasible"]
    for v in s.values():
        assert 0 <= v["nondominated"] <= v["feasible"]


def dominated_by_any(J):
    """Brute force: row i is dominated when some row is <= in every objective and < in one."""
    return np.array([np.any(np.all(J <= J[i], axis=1) & np.any(J < J[i], axis=1)) for i in range(len(J))], bool)


def closed_form_bounds(intervals: dict, mu, sigma, d20, method: str, level: float):
    """Paper App. D from the stored calibration, without ConformalIntervals: ``mu -+ h`` with
    ``h = z sigma`` (raw) or ``q_j (sigma + floor_j)``, ``q_j`` the marginal quantile except
    on the 14 optimisation outputs (global joint, or the support bin's Mondrian quantile;
    bin = number of thresholds strictly below d20)."""
    from statistics import NormalDist

    key = f"{level:g}"
    if method == "raw":
        h = NormalDist().inv_cdf(0.5 + level / 2) * sigma
        return mu - h, mu + h
    q = np.tile(np.asarray(intervals["marginal"][key]), (len(mu), 1))
    opt = [T[t] for t in intervals["opt_targets"]]
    if method == "global_joint":
        q[:, opt] = intervals["global_joint"][key]
    else:
        b = (np.asarray(d20)[:, None] > np.asarray(intervals["support_thresholds"])[None, :]).sum(axis=1)
        q[:, opt] = np.asarray(intervals["support_mondrian"][key])[b][:, None]
    h = q * (sigma + np.asarray(intervals["floors"]))
    return mu - h, mu + h


def test_search_tables_reproduce_the_metrics_and_the_front(smoke):
    c = art(smoke, "search", "candidates.parquet")
    m = art(smoke, "search", "metrics.json")
    for j, g in enumerate(GEOMETRY_COLUMNS):  # the geometries fill the design box of paper Table 1
        lo, hi = BOUNDS[g]
        assert c[g].between(lo, hi).all() and c[g].max() - c[g].min() > 0.9 * (hi - lo)
    assert np.array_equal(c.span, 2 * c.b)
    for s in SCREENS:
        assert int(c[f"pass_{s}"].sum()) == m["counts"][s]
    assert np.array_equal(c.feasible, np.logical_and.reduce([c[f"pass_{s}"] for s in SCREENS]))
    assert not c.feasible[~c.trimmed].any()
    feas = c[c.feasible]
    assert np.array_equal(feas.nondominated.to_numpy(), ~dominated_by_any(feas[list(OBJECTIVES)].to_numpy()))
    assert not c.nondominated[~c.feasible].any()
    pts = art(smoke, "search", "points.parquet")
    assert len(pts) == 3 * len(c)
    assert np.isnan(pts.alpha[~pts.trimmed]).all()
    ok = pts[pts.trimmed]
    assert ok.alpha.between(-2.5, 7.5).all()
    assert np.all(np.diff(pts.V.to_numpy().reshape(-1, 3), axis=1) > 0)


def test_front_screens_and_objectives_follow_from_the_stored_mean_and_spread(smoke):
    """Paper Eq. C6, E2-E9 recomputed in the test: the front's bounds from its stored mean
    and spread and the calibration; qS from the closed forms; limits and scales from the
    training labels."""
    preset = load_preset("smoke").search
    f = art(smoke, "search", "front.parquet").sort_values(["candidate_id", "point"])
    c = art(smoke, "search", "candidates.parquet").set_index("candidate_id")
    intervals = art(smoke, "calibrate", "intervals.json")
    y_train = art(smoke, "split", "train_labels.parquet")
    mu = f[[f"mu_{t}" for t in TARGET_COLUMNS]].to_numpy()
    sig = f[[f"sigma_{t}" for t in TARGET_COLUMNS]].to_numpy()
    lo, hi = closed_form_bounds(intervals, mu, sig, f.d20.to_numpy(), "global_joint", preset.level)
    g = c.loc[f.candidate_id]
    qS = 0.5 * 1.089960964052 * f.V.to_numpy() ** 2 * g.b.to_numpy() * g.c_r.to_numpy() * (1 + g.taper.to_numpy())
    W, tau = preset.weight, preset.lift_tolerance
    assert np.all(np.maximum(np.abs(lo[:, T["CL"]] * qS - W), np.abs(hi[:, T["CL"]] * qS - W)) <= tau * W)
    assert np.all(hi[:, [T["Cm_alpha"], T["Cl_p"], T["Cm_q"]]] < 0)
    assert np.all(f.d20 <= intervals["support_thresholds"][-1])  # the 95th calibration percentile
    for load in ("C_shear", "C_twist"):
        limit = np.percentile(np.abs(y_train[load]), preset.load_percentile)
        assert np.all(np.maximum(np.abs(lo[:, T[load]]), np.abs(hi[:, T[load]])) <= limit)
    n = len(f) // 3
    w = np.asarray(preset.speed_weights)
    J_D = (hi[:, T["CD"]] * qS).reshape(n, 3) @ w
    bend = qS * 2 * g.b.to_numpy() * np.maximum(np.abs(lo[:, T["C_bend"]]), np.abs(hi[:, T["C_bend"]]))
    s_nb, s_nr = np.median(np.abs(y_train.N_beta)), np.median(np.abs(y_train.N_r))
    # the declared margins: the N_beta that 24.63% of training rows reach, the N_r that 73.66% stay below
    tb = np.quantile(y_train.N_beta, 1 - preset.directional_share_beta) / s_nb
    tr = -np.quantile(y_train.N_r, preset.directional_share_r) / s_nr
    deficit = np.maximum(0, np.maximum(tb - lo[:, T["N_beta"]] / s_nb, tr + hi[:, T["N_r"]] / s_nr))
    ids = f.candidate_id.to_numpy()[::3]
    assert np.allclose(c.loc[ids, "J_D"], J_D, rtol=1e-9)
    assert np.allclose(c.loc[ids, "J_B"], bend.reshape(n, 3).max(axis=1), rtol=1e-9)
    assert np.allclose(c.loc[ids, "J_dir"], deficit.reshape(n, 3).max(axis=1), rtol=1e-9, atol=1e-12)


def test_table7_trimmed_counts_recomputed_from_the_candidates(smoke):
    c = art(smoke, "search", "candidates.parquet")
    m = art(smoke, "search", "metrics.json")
    ct = m["counts_trimmed"]
    trimmed = c[c.trimmed]
    assert ct["n_trimmed"] == len(trimmed) == m["n_geometries"] - m["untrimmable"]
    for s in ("lift", "signs", "support", "shear", "twist"):
        assert ct[s]["count"] == int(trimmed[f"pass_{s}"].sum())
        assert ct[s]["share"] == pytest.approx(trimmed[f"pass_{s}"].mean())
    assert ct["all"]["count"] == int(trimmed.feasible.sum()) == m["feasible"]
    # the front's structure: designs nondominated only because of J_dir
    from wingopt.search.pareto import nondominated

    feas = c[c.feasible]
    nd2 = nondominated(feas[["J_D", "J_B"]].to_numpy())
    only = feas.nondominated.to_numpy() & ~nd2
    assert m["front_structure"]["nondominated_only_by_J_dir"] == int(only.sum())
    assert m["sensitivity"]["directional_margin_0"]["tau"] == [0.0, 0.0]
    assert m["sensitivity"]["directional_margin_0"]["feasible"] == m["feasible"]  # J_dir is no constraint


def test_search_certificate_holds_what_freeze_decides_with(smoke):
    cert = art(smoke, "search", "certificate.json")
    m = art(smoke, "search", "metrics.json")
    y_train = art(smoke, "split", "train_labels.parquet")
    preset = load_preset("smoke").search
    assert (cert["method"], cert["level"]) == (preset.method, preset.level)
    assert cert["mission"] == {"weight": preset.weight, "speeds": preset.speeds, "speed_weights": preset.speed_weights,
                               "alpha_range": preset.alpha_range, "bisection_steps": preset.bisection_steps}
    assert cert["scales"]["s_n_r"] == pytest.approx(np.median(np.abs(y_train.N_r)))
    assert cert["limits"]["shear"] == pytest.approx(np.percentile(np.abs(y_train.C_shear), preset.load_percentile))
    assert cert["limits"] == m["limits"] and cert["scales"] == m["scales"]  # the metrics say the same, for people
    frozen = art(smoke, "freeze", "certificate.json")
    assert {k: frozen[k] for k in ("limits", "scales", "mission")} == {k: cert[k] for k in ("limits", "scales",
                                                                                           "mission")}


def test_freeze_picks_the_representatives_of_the_front(smoke):
    c = art(smoke, "search", "candidates.parquet")
    d = art(smoke, "freeze", "designs.parquet")
    fm = art(smoke, "freeze", "metrics.json")
    front = c[c.nondominated]
    assert fm["ids"] == d.candidate_id.tolist()
    assert len(d) == min(load_preset("smoke").freeze.designs, len(front)) and d.candidate_id.is_unique
    assert set(d.candidate_id) <= set(front.candidate_id)
    roles = dict(zip(d.candidate_id, d.roles.str.split("+")))
    for role, obj in (("min_drag", "J_D"), ("min_bending", "J_B")):
        assert front.loc[front[obj].idxmin(), "candidate_id"] == fm[f"{role}_id"]
        assert role in roles[fm[f"{role}_id"]]
    if fm["ties"]["J_dir"]["constant"]:  # a tie over the whole front names no design
        assert fm["min_directional_id"] is None and not any("min_directional" in r for r in roles.values())
    else:
        assert front.J_dir.min() == front.set_index("candidate_id").J_dir[fm["min_directional_id"]]
    for j, o in enumerate(OBJECTIVES):
        assert fm["ties"][o]["at_minimum"] == int((front[o] == front[o].min()).sum())
    # the frozen objectives are the search's
    merged = d.merge(c, on="candidate_id", suffixes=("", "_search"))
    for o in OBJECTIVES:
        assert np.allclose(merged[o], merged[f"{o}_search"], rtol=1e-12, atol=0)
    for g in GEOMETRY_COLUMNS:
        assert np.array_equal(merged[g], merged[f"{g}_search"])


def test_frozen_points_and_bounds_are_recomputed_from_the_search_and_the_intervals(smoke):
    pts = art(smoke, "freeze", "operating_points.parquet")
    b = art(smoke, "freeze", "bounds.parquet")
    front = art(smoke, "search", "front.parquet")
    cand = art(smoke, "search", "candidates.parquet").set_index("candidate_id")
    ci = ConformalIntervals.from_dict(art(smoke, "calibrate", "intervals.json"))
    f = pts.merge(front, on=["candidate_id", "point"], suffixes=("", "_front"))
    assert len(f) == len(pts) == 3 * len(art(smoke, "freeze", "designs.parquet"))
    assert np.array_equal(f.alpha, f.alpha_front) and np.array_equal(f.V, f.V_front)
    for g in GEOMETRY_COLUMNS:
        assert np.array_equal(pts[g].to_numpy(), cand.loc[pts.candidate_id, g].to_numpy())
    mu = f[[f"mu_{t}" for t in TARGET_COLUMNS]].to_numpy()
    sig = f[[f"sigma_{t}" for t in TARGET_COLUMNS]].to_numpy()
    assert set(map(tuple, b[["method", "level"]].drop_duplicates().to_numpy())) == \
        set(interval_methods(ci, 0.95))
    intervals = art(smoke, "calibrate", "intervals.json")
    for method, level in interval_methods(ci, 0.95):
        lo, hi = closed_form_bounds(intervals, mu, sig, f.d20.to_numpy(), method, level)
        sub = b[(b.method == method) & (b.level == level)]
        assert np.allclose(sub.lo.to_numpy().reshape(-1, P), lo, rtol=1e-12, atol=1e-15)
        assert np.allclose(sub.hi.to_numpy().reshape(-1, P), hi, rtol=1e-12, atol=1e-15)
    cert = art(smoke, "freeze", "certificate.json")
    assert cert["quantiles"]["global_joint_95"] == ci.quantile("global_joint", 0.95)
    assert cert["support_thresholds"] == ci.support_thresholds_.tolist()
    assert cert["limits"]["support"] == ci.support_thresholds_[-1]


def test_verify_tables_are_recomputed_from_the_solver_and_the_frozen_bounds(smoke):
    from wingopt.solver import LatticeSettings, SolverConfig, solve

    pts = art(smoke, "freeze", "operating_points.parquet")
    b = art(smoke, "freeze", "bounds.parquet")
    truth = art(smoke, "verify", "truth.parquet")
    preset = load_preset("smoke")
    fresh = solve({c: pts[c].to_numpy() for c in INPUT_COLUMNS},
                  config=SolverConfig(lattice=LatticeSettings(n_chord=preset.solver.n_chord,
                                                              n_span=preset.solver.n_span)))
    y = truth[list(TARGET_COLUMNS)].to_numpy()
    assert np.allclose(np.column_stack([np.asarray(fresh[t]) for t in TARGET_COLUMNS]), y, rtol=1e-10,
                       atol=1e-12)
    cert = b[(b.method == "global_joint") & (b.level == 0.95)]
    mu = cert.mu.to_numpy().reshape(-1, P)
    t = art(smoke, "verify", "targets.parquet")
    e = mu - y  # paper Eq. F3: the RMSE normalised by the sd of the new outputs (ddof 0)
    assert np.allclose(t.mae, np.abs(e).mean(axis=0), rtol=1e-12)
    assert np.allclose(t.rmse, np.sqrt((e**2).mean(axis=0)), rtol=1e-12)
    assert np.allclose(t.nrmse, np.sqrt((e**2).mean(axis=0)) / y.std(axis=0), rtol=1e-12)
    assert np.allclose(t.r2, 1 - (e**2).sum(axis=0) / ((y - y.mean(axis=0)) ** 2).sum(axis=0), rtol=1e-12)
    assert np.allclose(t.r2, 1 - t.nrmse**2, rtol=1e-9)
    vm = art(smoke, "verify", "metrics.json")
    assert vm["nrmse_mean"] == pytest.approx(t.nrmse.mean()) and vm["r2_min"] == pytest.approx(t.r2.min())
    cov = art(smoke, "verify", "coverage.parquet").set_index("method")
    for method, level in interval_methods(ConformalIntervals.from_dict(art(smoke, "calibrate", "intervals.json")),
                                          0.95):
        sub = b[(b.method == method) & (b.level == level)]
        lo, hi = sub.lo.to_numpy().reshape(-1, P), sub.hi.to_numpy().reshape(-1, P)
        joint = ((y >= lo) & (y <= hi))[:, OPT_INDEX].all(axis=1).mean()
        assert cov.loc[method_key(method, level), "joint_coverage"] == pytest.approx(joint)
        assert vm["joint_coverage"][method_key(method, level)] == pytest.approx(joint)
    # decoded lift and drag against the solver's own dimensional outputs
    dim = art(smoke, "verify", "dimensional.parquet").set_index("quantity")
    qS = pts.q.to_numpy() * pts.S.to_numpy()
    factor = {"L": qS, "D": qS, "F_root": qS, "M_bend": qS * 2 * pts.b.to_numpy(), "M_twist": qS * pts.mac.to_numpy()}
    lo_c, hi_c = cert.lo.to_numpy().reshape(-1, P), cert.hi.to_numpy().reshape(-1, P)
    for name, coef in (("L", "CL"), ("D", "CD"), ("F_root", "C_shear"), ("M_bend", "C_bend"), ("M_twist", "C_twist")):
        e = mu[:, T[coef]] * factor[name] - truth[name].to_numpy()
        assert dim.loc[name, "mae"] == pytest.approx(np.abs(e).mean(), rel=1e-12)
        assert dim.loc[name, "rmse"] == pytest.approx(np.sqrt((e**2).mean()), rel=1e-12)
        assert dim.loc[name, "relative_mae"] == pytest.approx(np.abs(e).mean() / np.abs(truth[name]).mean())
        inside = (truth[name] >= lo_c[:, T[coef]] * factor[name]) & (truth[name] <= hi_c[:, T[coef]] * factor[name])
        assert dim.loc[name, "coverage"] == pytest.approx(inside.mean())
    assert vm["input_mismatch_max"] < 1e-12


def test_verify_objectives_constraints_and_realised_front(smoke):
    o = art(smoke, "verify", "objectives.parquet")
    truth = art(smoke, "verify", "truth.parquet")
    cert = art(smoke, "freeze", "certificate.json")
    vm = art(smoke, "verify", "metrics.json")
    w = np.array(cert["mission"]["speed_weights"])
    D = truth.D.to_numpy().reshape(-1, 3)
    Mb = np.abs(truth.M_bend.to_numpy()).reshape(-1, 3)
    assert np.allclose(o.J_D_realised, D @ w, rtol=1e-12)
    assert np.allclose(o.J_B_realised, Mb.max(axis=1), rtol=1e-9)
    s = cert["scales"]
    deficit = np.maximum.reduce([np.zeros(len(truth)), s["tau_beta"] - truth.N_beta / s["s_n_beta"],
                                 s["tau_r"] + truth.N_r / s["s_n_r"]])
    assert np.allclose(o.J_dir_realised, np.asarray(deficit).reshape(-1, 3).max(axis=1))
    for j, key in enumerate(("drag", "bending", "directional")):
        obj = OBJECTIVES[j]
        assert vm["bounds_ok"][key] == int((o[f"{obj}_realised"] <= o[f"{obj}_bound"]).sum())
    lim = cert["limits"]
    lift_ok = (np.abs(truth.L - lim["weight"]) <= lim["lift_tolerance"] * lim["weight"]).to_numpy()
    signs_ok = ((truth.Cm_alpha < 0) & (truth.Cl_p < 0) & (truth.Cm_q < 0)).to_numpy()
    shear_ok = (np.abs(truth.C_shear) <= lim["shear"]).to_numpy()
    twist_ok = (np.abs(truth.C_twist) <= lim["twist"]).to_numpy()
    support_ok = (art(smoke, "freeze", "operating_points.parquet").d20 <= lim["support"]).to_numpy()
    c = art(smoke, "verify", "constraints.parquet").set_index("constraint")
    assert c.loc["lift", "passing"] == lift_ok.sum() and c.loc["signs", "passing"] == signs_ok.sum()
    assert c.loc["shear", "passing"] == shear_ok.sum() and c.loc["twist", "passing"] == twist_ok.sum()
    assert c.loc["support", "passing"] == support_ok.sum()
    every = lift_ok & signs_ok & shear_ok & twist_ok & support_ok
    assert c.loc["all", "passing"] == every.sum()
    assert np.array_equal(o.hard_feasible.to_numpy(), every.reshape(-1, 3).all(axis=1))
    assert c.loc["all", "passing"] <= min(c.loc[k, "passing"] for k in ("lift", "signs", "support", "shear", "twist"))
    assert vm["hard_feasible"] == int(o.hard_feasible.sum())
    real = o[[f"{x}_realised" for x in OBJECTIVES]].to_numpy()
    assert np.array_equal(o.nondominated.to_numpy(), ~dominated_by_any(real))
    assert vm["nondominated"] == int(o.nondominated.sum())


# ---------------------------------------------------------------- refusals

def test_every_stage_upstream_of_verify_is_refused_after_verification(copy):
    before = (copy / "wingopt.lock").read_bytes()
    for args in (("run", "train", "--force"), ("run", "calibrate", "--force"), ("run", "search", "--force"),
                 ("run", "freeze", "--force"), ("run", "verify", "--force"), ("run", "split", "--force"),
                 ("run", "generate", "--force"), ("run", "search", "--set", "search.lift_tolerance=0.2"),
                 ("run", "all", "--set", "freeze.designs=5")):
        res = invoke(*args, "--workspace", copy)
        assert res.exit_code == 2 and policy.RULE_AFTER_VERIFY in res.output, (args, res.output)
        assert "wingopt study new" in res.output
    assert (copy / "wingopt.lock").read_bytes() == before
    # neither deleting verify's lock entry nor its files lifts the freeze
    drop_lock_entries(copy, "verify")
    assert policy.RULE_AFTER_VERIFY in invoke("run", "freeze", "--force", "--workspace", copy).output
    # deleting both lifts it (the seals guard against mistakes, not deliberate edits);
    # upstream of freeze stays frozen by freeze's own artifacts
    shutil.rmtree(copy / "artifacts" / "verify")
    assert invoke("run", "freeze", "--force", "--workspace", copy).exit_code == 0
    assert policy.RULE_AFTER_FREEZE in invoke("run", "search", "--force", "--workspace", copy).output


def test_verify_lock_entry_alone_keeps_the_verification_freeze(copy):
    shutil.rmtree(copy / "artifacts" / "verify")
    res = invoke("run", "search", "--force", "--workspace", copy)
    assert res.exit_code == 2 and policy.RULE_AFTER_VERIFY in res.output
    status = invoke("status", "--workspace", copy)
    assert "external results" in status.output


def test_no_stage_may_take_verify_outputs_as_input():
    stages = [s.model_dump() for s in load_definitions().stages]
    stages.append({"name": "report_stage", "function": "wingopt.stages.verify:run", "inputs": ["verify.truth"],
                   "reads_labels": ["train", "validation", "calibration"],
                   "outputs": [{"name": "metrics", "kind": "json"}]})
    with pytest.raises(ValueError, match="external results"):
        Definitions.model_validate({"stages": stages})


def test_verify_outputs_handed_to_a_stage_are_refused(smoke, copy):
    """evaluate is not upstream of verify, so it may still run; handed verify's truth as
    its OOD labels, it is refused by the external-results rule before anything is read."""
    truth = copy / "artifacts" / "verify" / "truth.parquet"
    before = (copy / "wingopt.lock").read_bytes()
    res = invoke("run", "evaluate", "--workspace", copy, "--input", f"ood_labels={truth}")
    assert res.exit_code == 2 and policy.RULE_EXTERNAL in res.output, res.output
    res = invoke("run", "freeze", "--workspace", copy, "--force", "--input", f"candidates={truth}")
    assert res.exit_code == 2 and policy.RULE_AFTER_VERIFY in res.output
    assert (copy / "wingopt.lock").read_bytes() == before


def test_a_verify_killed_while_writing_may_finish_but_nothing_upstream_may_run(copy, smoke):
    """Files of verify without its lock entry: verify may run (its inputs are frozen and it
    writes the same results), freeze and everything upstream may not."""
    drop_lock_entries(copy, "verify")
    for name in ("targets", "coverage"):
        (copy / "artifacts" / "verify" / f"{name}.parquet").unlink()
    res = invoke("run", "freeze", "--force", "--workspace", copy)
    assert res.exit_code == 2 and policy.RULE_AFTER_VERIFY in res.output
    res = invoke("run", "verify", "--workspace", copy)
    assert res.exit_code == 0, res.output
    assert stage_hashes(copy, "verify") == stage_hashes(smoke, "verify")
    res = invoke("run", "verify", "--force", "--workspace", copy)
    assert res.exit_code == 2 and policy.RULE_AFTER_VERIFY in res.output


def test_nothing_upstream_of_freeze_reruns_after_a_freeze(frozen, smoke):
    before = (frozen / "wingopt.lock").read_bytes()
    for args in (("run", "search", "--force"), ("run", "calibrate", "--force"), ("run", "train", "--force"),
                 ("run", "split", "--force"), ("run", "search", "--set", "search.lift_tolerance=0.2")):
        res = invoke(*args, "--workspace", frozen)
        assert res.exit_code == 2 and policy.RULE_AFTER_FREEZE in res.output, (args, res.output)
    assert (frozen / "wingopt.lock").read_bytes() == before
    # the freeze holds on the files alone
    drop_lock_entries(frozen, "freeze")
    assert policy.RULE_AFTER_FREEZE in invoke("run", "search", "--force", "--workspace", frozen).output
    # freeze itself may re-run before verification, and gives the same artifacts
    res = invoke("run", "freeze", "--workspace", frozen)
    assert res.exit_code == 0, res.output
    assert stage_hashes(frozen, "freeze") == stage_hashes(smoke, "freeze")
    res = invoke("run", "verify", "--workspace", frozen)
    assert res.exit_code == 0, res.output
    assert stage_hashes(frozen, "verify") == stage_hashes(smoke, "verify")


def test_search_is_deterministic_and_independent_of_workers(searched, smoke):
    res = invoke("run", "search", "--force", "--set", "execution.workers=1", "--workspace", searched)
    assert res.exit_code == 0, res.output
    assert stage_hashes(searched, "search") == stage_hashes(smoke, "search")


def test_a_search_with_no_feasible_geometry_stops_freeze_with_one_line(searched):
    res = invoke("run", "search", "--set", "search.lift_tolerance=0.0001", "--workspace", searched)
    assert res.exit_code == 0, res.output
    assert art(searched, "search", "metrics.json")["feasible"] == 0
    res = invoke("run", "freeze", "--workspace", searched)
    assert res.exit_code != 0 and "nothing to freeze" in res.output
    assert "freeze" not in lock(searched)["stages"] and not (searched / "artifacts" / "freeze").exists()


@pytest.mark.parametrize("setting, message", [
    ("search.speed_weights=[0.5,0.5,0.5]", "sum to 1"),
    ("search.speeds=[30,45,52]", "trained range of V"),
    ("search.alpha_range=[5,-1]", "alpha range"),
    ("search.level=0.8", "was not calibrated"),
    ("search.support_percentile=90", "support percentiles"),
    ("freeze.designs=2", "greater than or equal to 4"),
])
def test_bad_search_settings_are_one_line_errors(searched, setting, message):
    stage = setting.split(".")[0]
    before = (searched / "wingopt.lock").read_bytes()
    res = invoke("run", stage, "--set", setting, "--workspace", searched)
    assert res.exit_code != 0 and message in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1
    assert (searched / "wingopt.lock").read_bytes() == before


# --------------------------------------------------------------- new study

def test_a_new_study_is_an_explicit_new_lineage(smoke, tmp_path):
    res = invoke("study", "new", tmp_path / "same", "--from", smoke)
    assert res.exit_code == 2 and policy.RULE_NEW_SEED in res.output, res.output
    assert not (tmp_path / "same").exists()
    res = invoke("study", "new", tmp_path / "next", "--from", smoke, "--set", "study.seed=7")
    assert res.exit_code == 0, res.output
    study = json.loads((tmp_path / "next" / "study.json").read_text())
    parent_lineage = json.loads((smoke / "study.json").read_text())["lineage"]
    assert study["preset"] == "smoke" and "study.seed=7" in study["overrides"]
    assert study["lineage"]["parent"]["lineage"] == parent_lineage["id"] != study["lineage"]["id"]
    assert study["lineage"]["parent"]["spent_by"] == ["evaluate", "freeze", "verify"]
    status = json.loads(invoke("status", "--json", "--workspace", tmp_path / "next").output)
    assert status["preset"] == "smoke" and status["lineage"] == study["lineage"]
    assert all(r["state"] == "missing" for r in status["stages"])
    res = invoke("study", "new", tmp_path / "next")
    assert res.exit_code == 2 and "not an empty folder" in res.output
    res = invoke("study", "new", tmp_path / "bad", "--set", "study.seed=-1")
    assert res.exit_code == 2 and not (tmp_path / "bad").exists()
