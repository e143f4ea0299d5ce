"""``wingopt.search.acquisition`` on hand-made arrays: the declared rule of a round, the
equal budget's dropped rows and the share of the front on the support limit."""

import numpy as np
import pytest

from wingopt.calibration.conformal import OPT_INDEX
from wingopt.conventions import TARGET_COLUMNS
from wingopt.search.acquisition import REASONS, choose, drop_rows, interval_width, on_support_limit


def _masks(n, *sets):
    out = []
    for s in sets:
        m = np.zeros(n, bool)
        m[list(s)] = True
        out.append(m)
    return out


def test_choose_takes_the_widest_front_then_beyond_the_support_limit():
    n = 20
    front, beyond, near, trimmed = _masks(n, {1, 3, 5, 7}, {2, 4, 6, 8, 9, 3}, {10, 11, 12}, range(20))
    width = np.zeros(n)
    width[[1, 3, 5, 7]] = [0.5, 0.9, 0.9, 0.1]          # 3 and 5 tie: the smaller id first
    ids, reason = choose(front, width, beyond, near, trimmed, 4, np.random.default_rng(0))
    assert len(ids) == 4
    picked = dict(zip(ids.tolist(), (REASONS[r] for r in reason)))
    assert {i for i, r in picked.items() if r == "widest_front"} == {3, 5}
    beyond_ids = {i for i, r in picked.items() if r == "beyond_support"}
    assert len(beyond_ids) == 2 and beyond_ids <= {2, 4, 6, 8, 9}   # 3 is on the front, not beyond
    # by hand: the uniform draw over the beyond pool in ascending order
    assert beyond_ids == set(np.random.default_rng(0).choice([2, 4, 6, 8, 9], size=2, replace=False).tolist())
    assert ids.tolist() == sorted(ids.tolist())


def test_choose_fills_a_short_round_and_never_repeats():
    n = 12
    front, beyond, near, trimmed = _masks(n, {0, 1}, set(), {4, 5}, range(10))
    width = np.arange(n, dtype=float)
    ids, reason = choose(front, width, beyond, near, trimmed, 6, np.random.default_rng(1), taken=[1])
    by = {REASONS[r]: set() for r in range(4)}
    for i, r in zip(ids.tolist(), reason):
        by[REASONS[r]].add(i)
    assert by["widest_front"] == {0} and by["beyond_support"] == set() and by["near_front"] == {4, 5}
    assert len(by["trimmed"]) == 3 and by["trimmed"] <= set(range(2, 10)) - {4, 5}
    assert 1 not in ids and len(ids) == 6 == len(set(ids.tolist()))
    # the whole sample spent: as many as there are
    ids, _ = choose(front, width, beyond, near, trimmed, 50, np.random.default_rng(1), taken=[1])
    assert sorted(ids.tolist()) == [0] + list(range(2, 10))


def test_drop_rows_is_seeded_and_refuses_too_large_a_budget():
    keep = drop_rows(100, 30, np.random.default_rng(5))
    assert keep.sum() == 70 and np.array_equal(keep, drop_rows(100, 30, np.random.default_rng(5)))
    with pytest.raises(ValueError, match="more than half the 100 training rows"):
        drop_rows(100, 50, np.random.default_rng(0))


def test_interval_width_and_support_limit_share_by_hand():
    P = len(TARGET_COLUMNS)
    lo, hi = np.zeros((2, 3, P)), np.ones((2, 3, P))
    hi[1] = 3.0
    s_y = np.full(P, 2.0)
    assert interval_width(lo, hi, s_y).tolist() == [0.5, 1.5]
    hi[0, :, [j for j in range(P) if j not in OPT_INDEX]] = 100.0   # diagnostic targets do not count
    assert interval_width(lo, hi, s_y).tolist() == [0.5, 1.5]
    d20 = np.array([1.0, 1.2, 1.3, 0.5, 0.6, 0.7, 1.295, 0.1, 0.1])   # 3 designs x 3 speeds
    front = np.array([True, True, True])
    assert on_support_limit(d20, front, 1.3, 3) == pytest.approx(2 / 3)   # 1.3 and 1.295 >= 0.99 x 1.3
    assert on_support_limit(d20, front, None, 3) == 0.0


def test_compare_verified_by_hand():
    from wingopt.search.comparison import Verified, compare_verified
    from wingopt.search.optimise import hypervolume

    one = Verified(np.array([1, 2]), np.array([[4.0, 4.0, 0.0], [2.0, 6.0, 0.0]]),
                   np.array([[3.0, 3.0, 0.0], [1.5, 5.0, 0.0]]), np.array([True, True]))
    acq = Verified(np.array([10, 11]), np.array([[3.0, 3.0, 0.0], [1.0, 5.0, 0.0]]),
                   np.array([[2.5, 2.9, 0.0], [0.9, 4.5, 0.0]]), np.array([True, False]))
    audit = Verified(np.array([12]), np.array([[1.8, 5.5, 0.0]]), np.array([[1.6, 5.4, 0.0]]), np.array([True]))
    lo, span = np.array([1.0, 3.0, 0.0]), np.array([3.0, 3.0, 1.0])
    c = compare_verified(one, acq, Verified.of(acq, audit), lo, span)
    hv_one, hv_acq = hypervolume(one.J_real, lo, span), hypervolume(acq.J_real[:1], lo, span)  # 11 is infeasible
    assert c["realised_hypervolume"] == {"one_shot": hv_one, "acquisition": hv_acq}
    assert c["realised_hypervolume_gain"] == pytest.approx(hv_acq / hv_one - 1)
    # design 1 [4, 4] bounds: dominated by 10 [3, 3] (margins 1/2.0, 1/2.5 over the claimants' span) and 11
    # [1, 5] (no: 5 > 4); its challenger 10 realises [2.5, 2.9] <= [3, 3]: holds. Design 2 [2, 6]: 10 no
    # (3 > 2), 11 [1, 5] margins (1/2, 1/2.5) = 0.4, 12 [1.8, 5.5] margins (0.1, 0.2) = 0.1: 11, infeasible
    assert c["challengers_realised_dominated"] == {"count": 1, "of": 2, "matched": 2, "ids": [1]}
    # slack medians: one-shot [(1 + 0.5)/2, (1 + 1)/2, 0], acquisition [(0.5 + 0.1)/2, (0.1 + 0.5)/2, 0]
    assert c["slack_ratio"]["drag"] == pytest.approx(0.3 / 0.75)
    assert c["slack_ratio"]["bending"] == pytest.approx(0.3 / 1.0) and c["slack_ratio"]["directional"] is None
