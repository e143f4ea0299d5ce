"""The certified optimiser of the search (issue 22, ``wingopt.search.optimise``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wingopt.conventions import TARGET_COLUMNS
from wingopt.search.optimise import dominated_share, hypervolume, nsga2, to_geometry, to_unit, violations
from wingopt.search.robust import Limits
from wingopt.search.screening import OperatingPoints, Screening

T = {t: j for j, t in enumerate(TARGET_COLUMNS)}


# ------------------------------------------------------------ constraint handling

def _random_batch(rng, n=4000, K=3):
    """Random bounds around the thresholds of every screen, with ties, NaNs and untrimmed points."""
    from wingopt.search.robust import screens

    mu = rng.uniform(-1.02, 1.02, (n, K, 16))
    mu[..., T["CL"]] = rng.uniform(0.85, 1.15, (n, K))
    for t in ("Cm_alpha", "Cl_p", "Cm_q"):
        mu[..., T[t]] = rng.uniform(-1.0, 0.02, (n, K))
    half = rng.uniform(0.0, 0.02, (n, K, 16))
    lo, hi = mu - half, mu + half
    hi[rng.random((n, K)) < 0.02, T["Cm_q"]] = 0.0  # the strict sign test met with equality
    lo[rng.random((n, K)) < 0.01, T["C_shear"]] = np.nan
    d20 = rng.uniform(0.5, 1.05, (n, K))
    d20[rng.random((n, K)) < 0.05] = 1.0  # exactly at the support limit: passes
    reach = rng.random((n, K)) > 0.05
    qS = np.full((n, K), 1000.0)
    limits = Limits(1000.0, 0.1, 1.0, 1.0, 1.0)
    passed = screens(lo, hi, d20, qS, limits, reach.all(axis=1))
    G = np.tile([1.0, 2.0, 5.0, 1.0, 0.5, 3.0], (n, 1))
    ops = OperatingPoints(G, np.tile([38.0, 45.0, 52.0][:K], n), np.zeros(n * K), reach.ravel(),
                          mu.reshape(n * K, 16), np.zeros((n * K, 16)), d20.ravel(), qS.ravel(), 10 * qS.ravel())
    return ops, Screening(lo, hi, passed, np.zeros((n, 3)), np.zeros(n, bool)), limits


def test_a_design_is_feasible_to_the_optimiser_exactly_when_every_screen_passes():
    ops, scr, limits = _random_batch(np.random.default_rng(3))
    G = violations(ops, scr, limits)
    assert np.isfinite(G).all() and (G >= 0).all()
    feasible = (G <= 0).all(axis=1)
    assert 0 < feasible.sum() < len(feasible)  # the draw exercises both sides
    assert np.array_equal(feasible, scr.passed["all"])
    # an untrimmable geometry ranks below every trimmable one
    untrimmed = ~ops.reach.reshape(ops.n, ops.K).all(axis=1)
    cv = G.sum(axis=1)
    assert cv[untrimmed].min() > cv[~untrimmed].max()


# ------------------------------------------------- a constrained analytic problem

def czdt1(X):
    """ZDT1 (6 variables) with ``x1 >= 0.2`` and the band ``0.5 < f1 < 0.6`` cut out.

    Known front: ``f2 = 1 - sqrt(f1)`` for ``f1`` in [0.2, 0.5] and [0.6, 1] (``x2.. = 0``).
    """
    f1 = X[:, 0]
    g = 1.0 + 9.0 * X[:, 1:].mean(axis=1)
    f2 = g * (1.0 - np.sqrt(f1 / g))
    c = np.column_stack([0.2 - f1, (f1 - 0.5) * (0.6 - f1)])
    return np.column_stack([f1, f2]), c


def _solve(seed, budget=12000, pop=100):
    rng = np.random.default_rng(0)
    X0 = rng.random((pop, 6))
    F0, G0 = czdt1(X0)
    batches = []

    def evaluate(X):
        F, G = czdt1(X)
        batches.append((X.copy(), F, G))
        return F, G

    used = nsga2(evaluate, 6, X0, F0, G0, budget, pop, seed)
    X, F, G = (np.concatenate([b[i] for b in batches]) for i in range(3))
    return used, X, F, G, len(batches)


def test_nsga2_recovers_the_known_front_of_a_constrained_zdt1():
    """Tolerance: every returned design within 0.01 of the true front in f2, and the true
    front (sampled at 200 points) within 0.02 of the returned one (IGD < 0.01)."""
    from wingopt.search.pareto import nondominated

    used, X, F, G, calls = _solve(seed=1)
    assert used == 12000 and calls == 120  # the budget, one vectorised call per generation
    feasible = (G <= 0).all(axis=1)
    front = F[feasible][nondominated(F[feasible])]
    assert ((front[:, 0] >= 0.2) & ~((front[:, 0] > 0.5) & (front[:, 0] < 0.6))).all()
    assert np.abs(front[:, 1] - (1.0 - np.sqrt(front[:, 0]))).max() < 0.01
    f1 = np.concatenate([np.linspace(0.2, 0.5, 100), np.linspace(0.6, 1.0, 100)])
    true = np.column_stack([f1, 1.0 - np.sqrt(f1)])
    d = np.linalg.norm(true[:, None, :] - front[None, :, :], axis=2).min(axis=1)
    assert d.mean() < 0.01 and d.max() < 0.02


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    a, b, c = _solve(seed=5, budget=2000), _solve(seed=5, budget=2000), _solve(seed=6, budget=2000)
    assert all(np.array_equal(x, y) for x, y in zip(a[1:4], b[1:4]))
    assert not np.array_equal(a[1], c[1])


def test_hypervolume_and_dominated_share_by_hand():
    J = np.array([[0.0, 1.0], [1.0, 0.0]])
    # normalised box [0, 1.1]^2 less the part neither point dominates: 1.1^2 - 1 * 1
    assert hypervolume(J, np.zeros(2), np.ones(2)) == pytest.approx(1.1 ** 2 - 1.0)
    assert hypervolume(np.array([[2.0, 2.0]]), np.zeros(2), np.ones(2)) == 0.0  # beyond the reference
    assert dominated_share(J, np.array([[-0.1, 0.9]])) == 0.5
    assert dominated_share(J, J) == 0.0  # equal points do not dominate


def test_unit_coordinates_span_the_design_box():
    from wingopt.conventions import BOUNDS, GEOMETRY_COLUMNS

    G = to_geometry(np.array([[0.0] * 6, [1.0] * 6, [2.0] * 6]))
    assert G[0].tolist() == [BOUNDS[c][0] for c in GEOMETRY_COLUMNS] and np.array_equal(G[1], G[2])
    assert np.allclose(to_unit(G[:2]), [[0.0] * 6, [1.0] * 6])


# ---------------------------------------------------- the stage on the smoke surrogate

class Ctx:
    from wingopt.pipeline.settings import ExecutionSettings

    execution = ExecutionSettings(workers=1)
    progress = staticmethod(lambda *a: None)
    log = staticmethod(lambda m: None)


def _search(ws, **kw):
    import pyarrow.parquet as pq

    from wingopt.pipeline.presets import load_preset
    from wingopt.pipeline.settings import StudySettings
    from wingopt.search.settings import SearchSettings
    from wingopt.stages import search

    art = lambda s, o: pq.read_table(ws / "artifacts" / s / f"{o}.parquet")  # noqa: E731
    inputs = search.SearchInputs(train_features=art("split", "train_features"),
                                 train_labels=art("split", "train_labels"), model=art("train", "model"),
                                 intervals=json.loads((ws / "artifacts/calibrate/intervals.json").read_text()),
                                 **{f"{p}_{k}": art("split", f"{p}_{k}") for p in ("validation", "calibration")
                                    for k in ("features", "labels")})
    s = SearchSettings(log2_geometries=7, lift_tolerance=0.15, sensitivity_lift_tolerances=[0.12, 0.15, 0.2], **kw)
    params = search.SearchParams(study=StudySettings(seed=20260612), search=s, solver=load_preset("smoke").solver,
                                 train=load_preset("smoke").train)
    return inputs, search.run(inputs, params, Ctx())


def _same(a, b) -> bool:
    """Two tables hold the same columns and values (NaN equal to NaN, unlike ``Table.equals``)."""
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x, y = (t.column(name).to_numpy(zero_copy_only=False) for t in (a, b))
        if not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    return True


def test_the_optimised_search_writes_the_sobol_tables_and_freeze_takes_its_front(smoke):
    from wingopt.search.settings import FreezeSettings
    from wingopt.stages import freeze

    _, sobol = _search(smoke)
    inputs, opt = _search(smoke, optimizer="nsga2", optimizer_population=16, optimizer_budget=2)
    for name in ("candidates", "points", "front"):
        assert getattr(opt, name).schema == getattr(sobol, name).schema, name
    assert "comparison" not in sobol.metrics and opt.certificate == sobol.certificate
    c = opt.metrics["comparison"]
    assert c["evaluations"] == {"sobol": 128, "optimised": 128, "optimised_4x": 256}
    assert set(c["hypervolume"]) == {"sobol", "optimised", "optimised_4x"} and 0 <= c["dominated_share"] <= 1
    cand = opt.candidates.to_pydict()
    assert opt.candidates.num_rows == 256 and cand["candidate_id"] == list(range(256))
    # the Sobol sample comes first, unchanged; the front is feasible and inside the data
    head = opt.candidates.slice(0, 128)
    for name in sobol.candidates.column_names:
        if name != "nondominated":  # the Sobol front is re-sorted with the offspring
            a, b = (t.column(name).to_numpy(zero_copy_only=False) for t in (head, sobol.candidates))
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    front = np.array(cand["nondominated"])
    assert np.array(cand["feasible"])[front].all()
    assert c["front_d20_max"] is None or c["front_d20_max"] <= c["support_limit"]
    # the Sobol search's own tables travel beside the archive (issue 22), only here
    assert sobol.sobol_candidates is None and sobol.sobol_front is None
    assert _same(opt.sobol_candidates, sobol.candidates) and _same(opt.sobol_front, sobol.front)
    # both fronts must hold designs, or the freeze half below would test nothing
    assert front.any(), "the optimised search found no feasible front on the smoke study"
    assert sobol.candidates.column("nondominated").to_numpy().any(), "the Sobol search found no front"
    fp = freeze.FreezeParams(freeze=FreezeSettings(designs=4))
    out = freeze.run(freeze.FreezeInputs(candidates=opt.candidates, front=opt.front, certificate=opt.certificate,
                                         intervals=inputs.intervals, sobol_candidates=opt.sobol_candidates,
                                         sobol_front=opt.sobol_front), fp, Ctx())
    assert out.designs.num_rows == min(4, int(front.sum()))
    # the Sobol designs are the ones a faithful study's freeze takes, by the same rule
    alone = freeze.run(freeze.FreezeInputs(candidates=sobol.candidates, front=sobol.front,
                                           certificate=sobol.certificate, intervals=inputs.intervals), fp, Ctx())
    assert alone.sobol_designs is None and "sobol" not in alone.metrics
    assert _same(out.sobol_designs, alone.designs) and _same(out.sobol_bounds, alone.bounds)
    assert _same(out.sobol_operating_points, alone.operating_points)
    assert out.metrics["sobol"] == {k: v for k, v in alone.metrics.items() if k != "audit"}  # the audit is the study's
    # same seed, same search
    _, again = _search(smoke, optimizer="nsga2", optimizer_population=16, optimizer_budget=2)
    assert again.metrics["comparison"] == c
    for name in opt.candidates.column_names:
        a, b = (t.column(name).to_numpy(zero_copy_only=False) for t in (again.candidates, opt.candidates))
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name


# ------------------------------------------- the realised comparison, end to end (issue 22)

def _art(ws, artifact):
    import pyarrow.parquet as pq

    stage, name = artifact.split(".")
    return pq.read_table(ws / "artifacts" / stage / f"{name}.parquet")


def test_smoke_opt_verifies_both_fronts_and_compares_them(smoke_opt, smoke):
    lock = json.loads((smoke_opt / "wingopt.lock").read_text())
    outs = {o["artifact"] for e in lock["stages"].values() for o in e["outs"]}
    new = {"search.sobol_candidates", "search.sobol_front", "freeze.sobol_designs", "freeze.sobol_operating_points",
           "freeze.sobol_bounds", "verify.sobol_truth", "verify.sobol_objectives"}
    assert new <= outs
    faithful = {o["artifact"] for e in json.loads((smoke / "wingopt.lock").read_text())["stages"].values()
                for o in e["outs"]}
    assert not new & faithful  # the faithful study writes none of them
    seals = {o["artifact"]: o["seal"] for e in lock["stages"].values() for o in e["outs"]}
    assert {seals[a] for a in new if a.startswith("freeze.")} == {"frozen"}
    assert {seals[a] for a in new if a.startswith("verify.")} == {"external-results"}
    # same settings but the optimiser: the Sobol side is exactly the faithful smoke study's
    for mine, theirs in (("search.sobol_candidates", "search.candidates"), ("search.sobol_front", "search.front"),
                         ("freeze.sobol_designs", "freeze.designs"), ("freeze.sobol_bounds", "freeze.bounds"),
                         ("verify.sobol_truth", "verify.truth"), ("verify.sobol_objectives", "verify.objectives")):
        assert _same(_art(smoke_opt, mine), _art(smoke, theirs)), mine
    m = json.loads((smoke_opt / "artifacts/verify/metrics.json").read_text())
    c = m["comparison"]
    sobol_obj = _art(smoke_opt, "verify.sobol_objectives").to_pydict()
    opt_obj = _art(smoke_opt, "verify.objectives").to_pydict()
    assert c["sobol"]["candidate_id"] == sobol_obj["candidate_id"]
    assert c["optimised"]["candidate_id"] == opt_obj["candidate_id"]
    # the dominance count recomputed from the two objectives tables
    J = lambda t: np.column_stack([t[f"{o}_realised"] for o in ("J_D", "J_B", "J_dir")])  # noqa: E731
    Jo, Js = J(opt_obj)[np.array(opt_obj["hard_feasible"])], J(sobol_obj)
    hit = [any((a <= b).all() and (a < b).any() for a in Jo) for b in Js]
    assert c["sobol_dominated"]["count"] == sum(hit) and c["sobol_dominated"]["of"] == 20
    assert c["sobol_dominated"]["share"] == pytest.approx(sum(hit) / 20)
    assert c["acceptance"]["sobol_dominated_half"] == (sum(hit) >= 10)
    # the optimised side's figures are verify's own metrics; the Sobol side's the faithful study's
    assert c["optimised"]["hard_feasible_runs"] == m["hard_feasible_runs"]
    assert c["optimised"]["bounds_ok"] == m["bounds_ok"]
    mf = json.loads((smoke / "artifacts/verify/metrics.json").read_text())
    assert c["sobol"]["hard_feasible_runs"] == mf["hard_feasible_runs"] and c["sobol"]["bounds_ok"] == mf["bounds_ok"]
    assert c["acceptance"]["optimised_covered"] == all(all(opt_obj[f"{o}_ok"]) for o in ("J_D", "J_B", "J_dir"))
    assert "comparison" not in mf


def test_challengers_take_the_widest_dominating_margin():
    from wingopt.search.pareto import challengers

    front = np.array([[1.0, 8.0], [4.0, 4.0], [8.0, 1.0], [3.0, 5.0]])
    ids = np.array([40, 10, 30, 20])
    ref = np.array([[5.0, 6.0],   # dominated by 10 (margins 1/7, 2/7) and 20 (2/7, 1/7): a tie, the smaller id
                    [9.0, 2.0],   # by 30 only
                    [0.5, 9.0],   # by none (no front J_1 <= 0.5)
                    [4.0, 4.0],   # equal to 10: not dominated by it, by nothing else
                    [4.0, 9.0]])  # by 40 (3/7, 1/7 -> 1/7), 10 (0, 5/7 -> 0) and 20 (1/7, 4/7 -> 1/7): 20 < 40
    assert challengers(ref, front, ids).tolist() == [10, 30, -1, -1, 20]
    assert challengers(ref, front[:0], ids[:0]).tolist() == [-1] * 5
    with pytest.raises(ValueError, match="do not match"):
        challengers(ref, front, ids[:2])


def test_smoke_opt_freezes_and_verifies_the_challengers(smoke_opt):
    """The challengers (issue 22): frozen and sealed like the representatives, each one an
    optimised front design that dominates the frozen bounds of the Sobol designs it
    challenges; verify's matched count recomputed from the two objectives tables."""
    lock = json.loads((smoke_opt / "wingopt.lock").read_text())
    seals = {o["artifact"]: o["seal"] for e in lock["stages"].values() for o in e["outs"]}
    for name in ("challenger_designs", "challenger_operating_points", "challenger_bounds"):
        assert seals[f"freeze.{name}"] == "frozen"
    for name in ("challenger_truth", "challenger_objectives"):
        assert seals[f"verify.{name}"] == "external-results"
    cand = _art(smoke_opt, "search.candidates").to_pydict()
    front = {i: (a, b, c) for i, a, b, c, nd in zip(cand["candidate_id"], cand["J_D"], cand["J_B"], cand["J_dir"],
                                                     cand["nondominated"]) if nd}
    ch = _art(smoke_opt, "freeze.challenger_designs").to_pydict()
    sobol = _art(smoke_opt, "freeze.sobol_designs").to_pydict()
    J_s = {i: (a, b, c) for i, a, b, c in zip(sobol["candidate_id"], sobol["J_D"], sobol["J_B"], sobol["J_dir"])}
    dom = lambda a, b: all(x <= y for x, y in zip(a, b)) and any(x < y for x, y in zip(a, b))  # noqa: E731
    assert ch["roles"] == ["challenger"] * len(ch["candidate_id"]) and len(set(ch["candidate_id"])) == len(ch["roles"])
    for cid, claimed in zip(ch["candidate_id"], ch["challenges"]):
        assert cid in front and claimed
        assert all(dom(front[cid], J_s[s]) for s in claimed)
    m = json.loads((smoke_opt / "artifacts/verify/metrics.json").read_text())["comparison"]["challengers"]
    so = _art(smoke_opt, "verify.sobol_objectives").to_pydict()
    co = _art(smoke_opt, "verify.challenger_objectives").to_pydict()
    real = lambda t, k: tuple(t[f"{o}_realised"][k] for o in ("J_D", "J_B", "J_dir"))  # noqa: E731
    row = {i: k for k, i in enumerate(co["candidate_id"])}
    hit = []
    for k, sid in enumerate(so["candidate_id"]):
        cid = m["pairs"][str(sid)]
        if cid is not None and co["hard_feasible"][row[cid]] and dom(real(co, row[cid]), real(so, k)):
            hit.append(sid)
    assert m["sobol_dominated"]["ids"] == hit and m["designs"] == len(ch["candidate_id"])
