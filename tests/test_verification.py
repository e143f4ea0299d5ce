"""``wingopt.search.verification`` and ``wingopt.search.frozen`` on hand-made arrays (no
workspace): every expected value is computed by hand in the test (paper §4.5, Eq. F3)."""

import numpy as np
import pytest

from wingopt.conventions import TARGET_COLUMNS
from wingopt.search.frozen import bounds_table, design_point_rows
from wingopt.search.robust import Directional, Limits
from wingopt.search.pareto import dominated_by
from wingopt.search.verification import (CONSTRAINTS, ObjectiveCheck, VerifiedSet, coverage_by_method,
                                         dimensional_accuracy, error_table, frozen_bound_arrays,
                                         hard_constraints, input_mismatch, objective_check, minima,
                                         realised_comparison, target_coverage)

T = {t: j for j, t in enumerate(TARGET_COLUMNS)}
P = len(TARGET_COLUMNS)


def test_error_table_by_hand():
    y = np.array([[0.0], [1.0], [2.0], [3.0]])
    mu = y + np.array([[1.0], [-1.0], [1.0], [-1.0]])
    e = error_table(y, mu)
    # |e| = 1 everywhere; sd(y) (ddof 0) = sqrt(1.25); SS_res = 4, SS_tot = 5
    assert e["mae"][0] == pytest.approx(1.0) and e["rmse"][0] == pytest.approx(1.0)
    assert e["nrmse"][0] == pytest.approx(1.0 / np.sqrt(1.25))
    assert e["r2"][0] == pytest.approx(0.2) == pytest.approx(1.0 - e["nrmse"][0] ** 2)
    # a constant truth has no spread to normalise by
    assert np.isnan(error_table(np.ones((3, 1)), np.zeros((3, 1)))["nrmse"][0])


def test_coverage_counts_14_outputs_jointly_and_16_marginally():
    y = np.zeros((4, P))
    lo, hi = -np.ones((4, P)), np.ones((4, P))
    hi_a = hi.copy()
    hi_a[0, T["CD"]] = -0.5  # run 0 misses an optimisation output
    hi_a[1, T["Cm"]] = -0.5  # run 1 misses Cm, which is not one of the 14
    cov = coverage_by_method(y, {"b_method": (lo, hi, y), "a_method": (lo, hi_a, y)})
    assert cov["method"] == ["a_method", "b_method"]  # sorted
    assert cov["covered"] == [3, 4] and cov["n"] == [4, 4]
    assert cov["joint_coverage"] == [pytest.approx(0.75), 1.0]
    assert cov["marginal_coverage"] == [pytest.approx(62 / 64), 1.0]
    assert target_coverage(y, lo, hi_a)[T["CD"]] == pytest.approx(0.75)


def test_hard_constraints_on_a_hand_made_run():
    lim = Limits(weight=1000.0, lift_tolerance=0.05, shear=0.4, twist=0.1, support=1.5)
    y = np.zeros((1, 2, P))
    y[..., T["Cm_alpha"]], y[..., T["Cl_p"]], y[..., T["Cm_q"]] = -1.0, -0.4, -2.0
    y[0, :, T["CL"]] = [1.04, 1.06]  # qS = 1000 N: 4% and 6% off W
    y[0, :, T["C_shear"]] = [-0.39, 0.41]
    y[0, :, T["C_twist"]] = [0.05, -0.2]
    y[0, 1, T["Cl_p"]] = 0.1
    ok = hard_constraints(y, np.array([[1.0, 2.0]]), np.full((1, 2), 1000.0), lim)
    assert set(ok) == set(CONSTRAINTS)
    expect = {"lift": [True, False], "signs": [True, False], "support": [True, False], "shear": [True, False],
              "twist": [True, False], "all": [True, False]}
    for c in CONSTRAINTS:
        assert ok[c][0].tolist() == expect[c], c


def test_objective_check_and_realised_front_by_hand():
    qS = np.array([[100.0, 200.0], [100.0, 200.0], [100.0, 200.0]])
    y = np.zeros((3, 2, P))
    y[:, :, T["CD"]] = [[0.02, 0.01], [0.03, 0.01], [0.01, 0.02]]
    y[:, :, T["C_bend"]] = [[0.1, -0.05], [0.1, 0.06], [0.02, 0.03]]
    y[:, :, T["N_beta"]] = 5.0  # positive N_beta and negative N_r: no directional deficit
    y[:, :, T["N_r"]] = -1.0
    y[2, 0, T["N_r"]] = 2.0  # design 2: N_r / s_Nr = 0.2
    J_D = np.array([0.5 * 2 + 0.5 * 2, 0.5 * 3 + 0.5 * 2, 0.5 * 1 + 0.5 * 4])
    J_B = np.array([max(100, 200 * 10 * 0.05), max(100, 200 * 10 * 0.06), max(20, 200 * 10 * 0.03)])
    bound = np.column_stack([J_D + 0.1, J_B + np.array([-1.0, -1.0, 1.0]), [0.0, 0.0, 0.3]])
    check = objective_check(y, qS, qS * 10.0, bound, (0.5, 0.5), Directional(50.0, 10.0, 0.0, 0.0))
    assert np.allclose(check.J_real, np.column_stack([J_D, J_B, [0.0, 0.0, 0.2]]))
    assert check.ok.tolist() == [[True, False, True], [True, False, True], [True, True, True]]
    # design 1 (2.5 N, 120 N m) is dominated by design 0 (2.0 N, 100 N m); 2 trades drag for bending
    assert check.front.tolist() == [True, False, True]
    got = minima(np.array([7, 3, 5]), np.array([[1.0, 2.0, 0.0], [1.0, 3.0, 0.0], [2.0, 1.0, 0.0]]))
    assert got["J_D"] == {"ids": [3, 7], "value": 1.0, "tie": True, "constant": False}  # a tie, not "3"
    assert got["J_B"] == {"ids": [5], "value": 1.0, "tie": False, "constant": False}
    assert got["J_dir"]["constant"] and got["J_dir"]["ids"] == [3, 5, 7]


def test_joint_misses_name_the_target_and_speed():
    from wingopt.search.verification import joint_misses

    y, lo, hi = np.zeros((4, P)), -np.ones((4, P)), np.ones((4, P))
    y[1, T["CD"]], y[3, T["N_r"]] = 2.0, -3.0
    got = joint_misses(y, lo, hi, np.array([5, 5, 9, 9]), np.array([38.0, 45.0, 38.0, 45.0]), ["CD", "N_r"])
    assert [(m["candidate_id"], m["V"], m["target"]) for m in got] == [(5, 45.0, "CD"), (9, 45.0, "N_r")]


def test_dimensional_accuracy_by_hand():
    mu, lo, hi = np.zeros((2, P)), np.zeros((2, P)), np.zeros((2, P))
    mu[:, T["CL"]], lo[:, T["CL"]], hi[:, T["CL"]] = [1.0, 0.5], [0.9, 0.4], [1.1, 0.45]
    factor = {"qS": np.array([100.0, 200.0]), "qSB": np.array([1.0, 1.0]), "qSc": np.array([1.0, 1.0])}
    solved = {"L": np.array([110.0, 95.0]), **{k: np.ones(2) for k in ("D", "F_root", "M_bend", "M_twist")}}
    dim = dimensional_accuracy(solved, mu, lo, hi, factor)
    i = dim["quantity"].index("L")
    # predictions 100 and 100 N against 110 and 95 N; the second truth is above its 90 N bound
    assert dim["mae"][i] == pytest.approx(7.5) and dim["rmse"][i] == pytest.approx(np.sqrt((100 + 25) / 2))
    assert dim["relative_mae"][i] == pytest.approx(7.5 / 102.5) and dim["coverage"][i] == pytest.approx(0.5)
    assert dim["unit"][i] == "N"


def test_frozen_bounds_are_found_in_any_row_order_and_a_gap_is_refused():
    ids, point = np.array([4, 4, 9, 9]), np.array([0, 1, 0, 1])
    mu = np.arange(4 * P, dtype=float).reshape(4, P)
    table = bounds_table(ids, point, mu, mu, {("raw", 0.95): (mu - 1, mu + 1), ("global_joint", 0.9): (mu - 2, mu + 2)})
    assert table.num_rows == 2 * 4 * P
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}
    perm = np.random.default_rng(0).permutation(table.num_rows)
    out = frozen_bound_arrays({c: v[perm] for c, v in cols.items()}, ids, point)
    assert set(out) == {"raw_95", "global_joint_90"}
    lo, hi, m = out["global_joint_90"]
    assert np.array_equal(m, mu) and np.array_equal(lo, mu - 2) and np.array_equal(hi, mu + 2)
    keep = cols["target"] != "N_r"
    with pytest.raises(ValueError, match="lacks some bounds"):
        frozen_bound_arrays({c: v[keep] for c, v in cols.items()}, ids, point)


def test_design_point_rows_follow_the_design_order_and_the_speeds():
    ids = np.array([5, 2, 5, 2, 5, 2])
    pt = np.array([2, 1, 0, 0, 1, 2])
    assert design_point_rows(ids, pt, [2, 5], 3).tolist() == [3, 1, 5, 2, 4, 0]
    with pytest.raises(ValueError, match="3 operating points of candidate 7"):
        design_point_rows(ids, pt, [7], 3)


def test_input_mismatch_is_the_largest_relative_difference():
    assert input_mismatch({"S": np.array([2.0, 4.1]), "q": np.array([1.0, 1.0])},
                          {"S": np.array([2.0, 4.0]), "q": np.array([1.0, 1.0])}) == pytest.approx(0.025)


# ------------------------------------------------ the realised comparison (issue 22)

def _verified(ids, J_real, ok, run_ok) -> VerifiedSet:
    J_real = np.array(J_real, float)
    return VerifiedSet(np.array(ids), J_real + 1.0, ObjectiveCheck(J_real, np.array(ok, bool), np.ones(len(ids), bool)),
                       np.array(run_ok, bool))


def test_dominated_by_needs_better_in_one_and_no_worse_in_all():
    J_ref = np.array([[2.0, 6.0, 0.0], [3.0, 3.0, 0.0], [0.5, 9.0, 0.0]])
    J_new = np.array([[1.0, 5.0, 0.0], [3.0, 3.0, 0.0]])
    # row 0: [1, 5, 0] is better in J_D and J_B; row 1: equal to [3, 3, 0], which does not
    # dominate it (a design in both sets does not dominate itself); row 2: nobody has J_D <= 0.5
    assert dominated_by(J_ref, J_new).tolist() == [True, False, False]
    assert dominated_by(J_ref, J_new[:0]).tolist() == [False, False, False]
    assert dominated_by(J_ref[:0], J_new).tolist() == []


def test_realised_comparison_counts_by_hand():
    # optimised designs 101-103 (two speeds each); 103 fails a constraint at one speed, so
    # it may not dominate (it would dominate every Sobol design)
    opt = _verified([101, 102, 103], [[1, 5, 0], [3, 3, 0], [0, 0, 0]],
                    [[1, 1, 1], [1, 1, 1], [1, 0, 1]], [[1, 1], [1, 1], [1, 0]])
    # Sobol designs 1-5 (102 is the same geometry as no Sobol design here: ids differ)
    sob = _verified([1, 2, 3, 4, 5], [[2, 6, 0], [3, 3, 0], [4, 4, 1], [0.5, 9, 0], [0.5, 4, 0]],
                    np.ones((5, 3)), [[1, 1], [1, 1], [1, 1], [1, 1], [0, 1]])
    c = realised_comparison(opt, sob)
    # by hand: 1 [2, 6, 0] <- 101 [1, 5, 0]; 2 = 102, not dominated; 3 [4, 4, 1] <- 102 [3, 3, 0];
    # 4 [0.5, 9, 0] and 5 [0.5, 4, 0]: no feasible optimised J_D <= 0.5 (103 is infeasible)
    assert c["sobol_dominated"] == {"count": 2, "of": 5, "share": 0.4, "ids": [1, 3]}
    # the other way: 5 [0.5, 4, 0] would dominate 101 [1, 5, 0] but is infeasible; 4 dominates none
    assert c["optimised_dominated"] == {"count": 0, "of": 3, "share": 0.0, "ids": []}
    assert c["acceptance"] == {"sobol_dominated_half": False, "optimised_hard_feasible": False,
                               "optimised_covered": False}
    assert c["optimised"]["hard_feasible"] == 2 and c["optimised"]["hard_feasible_runs"] == 5
    assert c["optimised"]["runs"] == 6 and c["optimised"]["designs"] == 3
    assert c["optimised"]["bounds_ok"] == {"drag": 3, "bending": 2, "directional": 3}
    assert c["sobol"]["hard_feasible"] == 4 and c["sobol"]["bounds_ok"] == {"drag": 5, "bending": 5, "directional": 5}
    assert c["sobol"]["covered"] and not c["optimised"]["covered"]
    assert c["optimised"]["realised"]["J_B"] == [5.0, 3.0, 0.0] and c["optimised"]["bound"]["J_D"] == [2.0, 4.0, 1.0]
    assert c["optimised"]["realised_hard_feasible"] == [True, True, False] and c["shared_designs"] == []
    # one more feasible optimised design [0.4, 3.5, 0] dominates 4 and 5 as well: 4 of 5
    opt2 = _verified([101, 102, 104], [[1, 5, 0], [3, 3, 0], [0.4, 3.5, 0]], np.ones((3, 3)), np.ones((3, 2)))
    c2 = realised_comparison(opt2, sob)
    assert c2["sobol_dominated"]["ids"] == [1, 3, 4, 5] and c2["sobol_dominated"]["share"] == 0.8
    assert c2["acceptance"] == {"sobol_dominated_half": True, "optimised_hard_feasible": True,
                                "optimised_covered": True}
    # a design frozen from both fronts is listed as shared and does not dominate itself
    c3 = realised_comparison(_verified([2], [[3, 3, 0]], np.ones((1, 3)), np.ones((1, 2))), sob)
    assert c3["shared_designs"] == [2] and c3["sobol_dominated"]["ids"] == [3]


def test_predicted_and_matched_dominance_by_hand():
    # bounds are J_real + 1 (``_verified``): predicted and realised dominance agree here, so
    # shift one challenger's realised objectives to break its claim
    sob = _verified([1, 2, 3], [[2, 6, 0], [3, 3, 0], [0.5, 9, 0]], np.ones((3, 3)), np.ones((3, 2)))
    opt = _verified([101], [[1, 5, 0]], np.ones((1, 3)), np.ones((1, 2)))
    ch = _verified([201, 202], [[1.5, 2.5, -1], [0.4, 8, 0]], np.ones((2, 3)), [[1, 1], [1, 0]])
    ch = VerifiedSet(ch.ids, np.array([[2.5, 3.5, 0], [1.4, 9, 1]]), ch.check, ch.run_ok)
    c = realised_comparison(opt, sob, ch, {201: [1, 2], 202: [3]})
    # predicted on the bounds [3, 7, 1], [4, 4, 1], [1.5, 10, 1]: 101's bound [2, 6, 1] dominates Sobol 1 only
    assert c["predicted"]["sobol_dominated"]["ids"] == [1]
    assert c["predicted"]["optimised_dominated"]["ids"] == []
    m = c["challengers"]
    assert m["pairs"] == {"1": 201, "2": 201, "3": 202}
    # 201's bound [2.5, 3.5, 0] dominates 1's [3, 7, 1] and 2's [4, 4, 1]; 202's [1.4, 9, 1] dominates 3's [1.5, 10, 1]
    assert m["sobol_dominated_predicted"]["ids"] == [1, 2, 3]
    # realised: 201 [1.5, 2.5, -1] dominates 1 [2, 6, 0] and 2 [3, 3, 0]; 202 [0.4, 8, 0] would
    # dominate 3 [0.5, 9, 0] but fails a constraint at its second speed, so it may not
    assert m["sobol_dominated"] == {"count": 2, "of": 3, "share": 2 / 3, "ids": [1, 2]}
    assert m["designs"] == 2 and m["hard_feasible"] == 1
    # a Sobol design without a challenger is not dominated by the matching
    c2 = realised_comparison(opt, sob, ch, {201: [1]})
    assert c2["challengers"]["pairs"] == {"1": 201, "2": None, "3": None}
    assert c2["challengers"]["sobol_dominated"]["ids"] == [1]
    assert "challengers" not in realised_comparison(opt, sob)


def test_matched_comparison_refuses_inconsistent_pairs():
    sob = _verified([1, 2], [[2, 6, 0], [3, 3, 0]], np.ones((2, 3)), np.ones((2, 2)))
    opt = _verified([101], [[1, 5, 0]], np.ones((1, 3)), np.ones((1, 2)))
    ch = _verified([201, 202], [[1, 2, 0], [1, 1, 0]], np.ones((2, 3)), np.ones((2, 2)))
    with pytest.raises(ValueError, match="not challengers: \\[203\\]"):
        realised_comparison(opt, sob, ch, {203: [1]})
    with pytest.raises(ValueError, match="Sobol design 1 has two challengers, 201 and 202"):
        realised_comparison(opt, sob, ch, {201: [1], 202: [1]})
    with pytest.raises(ValueError, match="need their pairs"):
        realised_comparison(opt, sob, ch)
