"""Support score, conformal quantile and the four interval methods (paper App. D)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from scipy.stats import norm

from wingopt.calibration import support as support_mod
from wingopt.calibration.conformal import (METHODS, OPT_INDEX, OPT_TARGETS, ConformalIntervals,
                                           NotConformalizedError, cap_binds, conformal_quantile, floors,
                                           nonconformity)
from wingopt.calibration.directional import directional_signs
from wingopt.calibration.evaluation import covered, interval_quality, joint_coverage, marginal_coverage
from wingopt.calibration.summary import floor_metrics, quantile_metrics, threshold_metrics
from wingopt.calibration.support import (SupportScore, score_partitions, support_bin, support_summary,
                                         support_thresholds)
from wingopt.conventions import TARGET_COLUMNS

J = len(TARGET_COLUMNS)


def synthetic(n: int, rng, shift: float = 0.0):
    """Heteroscedastic 16-output data whose ensemble spread is informative but not
    calibrated: y = mu + 1.7 sigma t_5 (correlated across targets), and a support score."""
    d = rng.gamma(9.0, 0.15, size=n) + shift
    sigma = rng.lognormal(-3.0, 0.4, size=(n, J)) * (1.0 + 0.3 * d[:, None])
    mu = rng.normal(size=(n, J))
    common = rng.standard_t(5, size=(n, 1))
    noise = 0.6 * common + 0.8 * rng.standard_t(5, size=(n, J))
    return mu + 1.7 * sigma * noise, mu, sigma, d


S_TRAIN = np.linspace(0.5, 2.0, J)


def fitted(n=600, seed=0, **kw):
    y, mu, sigma, d = synthetic(n, np.random.default_rng(seed))
    return ConformalIntervals(**kw).conformalize(y, mu, sigma, S_TRAIN, d)


# ----------------------------------------------------------- the order statistic

def brute_quantile(scores, alpha) -> float:
    """Split conformal from its definition: the smallest order statistic ``R_(k)`` for
    which a new exchangeable score falls at or below it with probability ``k / (n + 1)
    >= 1 - alpha``, found by trying every k in exact rational arithmetic (``alpha`` as its
    decimal text); with no such k <= n, the largest score."""
    r = sorted(float(v) for v in scores)
    n, target = len(r), 1 - Fraction(str(alpha))
    k = next((k for k in range(1, n + 1) if Fraction(k, n + 1) >= target), n)
    return r[k - 1]


def test_conformal_quantile_by_hand():
    # n = 3, alpha = 0.5: k/4 >= 1/2 first at k = 2, the second smallest score
    assert conformal_quantile([3.0, 1.0, 2.0], 0.5) == 2.0
    # n = 4, alpha = 0.2: k/5 >= 4/5 at k = 4, the largest
    assert conformal_quantile([0.4, 0.1, 0.3, 0.2], 0.2) == 0.4
    # n = 9, alpha = 0.2: k/10 >= 8/10 at k = 8
    assert conformal_quantile(np.arange(9.0, 0.0, -1.0), 0.2) == 8.0
    # n = 2, alpha = 0.1: no k <= 2 reaches 0.9 (2/3 < 0.9): the cap, the largest score
    assert conformal_quantile([5.0, 7.0], 0.1) == 7.0 and cap_binds(2, 0.1)


@pytest.mark.parametrize("n, alpha", [(99, 0.05), (100, 0.10), (19, 0.05), (10, 0.05), (1, 0.5), (2000, 0.05),
                                      (15000, 0.05), (99, 0.45),  # 100 x (1 - 0.45) = 55.00000000000001
                                      (18, 0.05), (57, 0.3)])
def test_conformal_quantile_is_the_kth_order_statistic_by_brute_force(n, alpha):
    r = np.random.default_rng(n).exponential(size=n)
    assert conformal_quantile(r, alpha) == brute_quantile(r, alpha)
    # the cap binds exactly when even R_(n) gives n/(n+1) < 1 - alpha
    assert cap_binds(n, alpha) == (Fraction(n, n + 1) < 1 - Fraction(str(alpha)))


def test_conformal_quantile_refuses_bad_input():
    with pytest.raises(ValueError, match="at least one"):
        conformal_quantile([], 0.1)
    with pytest.raises(ValueError, match="finite"):
        conformal_quantile([1.0, np.nan], 0.1)
    with pytest.raises(ValueError, match="alpha"):
        conformal_quantile([1.0, 2.0], 1.0)


def test_floors_follow_eq_d9_by_hand():
    """``eps_j = max(Q_0.10(sigma_j over the calibration rows), 0.01 s_j,train)`` (App. D,
    docs/calibration.md), with Q the linearly interpolated sample quantile: for n sorted
    values it sits at position 0.1 (n - 1), counted from 0."""
    sigma = np.ones((11, J))
    sigma[:, 0] = np.arange(11.0, 0.0, -1.0)  # 1..11: position 1.0 -> 2
    sigma[:, 1] = np.arange(1.0, 12.0) / 1000  # Q = 0.002, below 1% of s = 0.1
    sigma[:6, 2] = [6.0, 1.0, 5.0, 2.0, 4.0, 3.0]  # then five 1s: sorted 1,1,1,1,1,1,2,..: position 1 -> 1
    sigma[:, 3] = np.linspace(0.0, 10.0, 11) * 0.5  # 0, 0.5, ..., 5: position 1 -> 0.5, and 1% of 10 is 0.1
    s = np.full(J, 10.0)
    eps = floors(sigma, s)
    assert eps[0] == 2.0          # the 10th percentile of the spread wins
    assert eps[1] == 0.1          # 1% of the training sd wins over 0.002
    assert eps[2] == 1.0
    assert eps[3] == 0.5
    assert np.all(eps[4:] == 1.0)
    # between sample points: 1..6 puts Q_0.10 at position 0.5, halfway from 1 to 2
    six = np.tile(np.arange(1.0, 7.0)[:, None], (1, J))
    assert floors(six, np.full(J, 1.0))[0] == 1.5
    # other quantile and fraction: Q_0.5 of 1..11 is 6; 30% of 10 is 3
    assert floors(sigma, s, quantile=0.5, fraction=0.3)[0] == 6.0
    assert floors(sigma, s, quantile=0.5, fraction=0.3)[1] == 3.0
    with pytest.raises(ValueError, match="positive"):
        floors(sigma, np.zeros(J))


def test_nonconformity_follows_eq_d1_by_hand():
    y, mu, sigma, eps = (np.zeros((3, J)) for _ in range(4))
    y[:, 0], mu[:, 0], sigma[:, 0], eps[:, 0] = [3.0, -1.0, 2.0], [1.0, 1.0, 2.0], [0.5, 1.0, 0.1], [0.5, 1.0, 0.1]
    sigma[:, 1:], eps[:, 1:] = 1.0, 1.0
    y[:, 1] = [-4.0, 0.0, 4.0]
    r = nonconformity(y, mu, sigma, eps)
    assert r[:, 0].tolist() == [2.0, 1.0, 0.0]  # |3 - 1| / 1, |-1 - 1| / 2, an exact prediction
    assert r[:, 1].tolist() == [2.0, 0.0, 2.0]  # symmetric in the sign of the error
    assert (r[:, 2:] == 0.0).all()


# --------------------------------------------------------------- coverage tiers

def _joint_coverage_draws(reps: int, n: int, m: int, alpha: float, seed: int) -> np.ndarray:
    """Global-joint test coverage of ``reps`` independent calibrations."""
    rng = np.random.default_rng(seed)
    cov = np.empty(reps)
    for r in range(reps):
        y, mu, sigma, d = synthetic(n, rng)
        ci = ConformalIntervals(levels=(1 - alpha,)).conformalize(y, mu, sigma, S_TRAIN, d)
        y, mu, sigma, _ = synthetic(m, rng)
        lo, hi = ci.predict_interval(mu, sigma, "global_joint", 1 - alpha)
        cov[r] = interval_quality(y, lo, hi, S_TRAIN)["joint"]
    return cov


def _assert_in_bracket(cov: np.ndarray, n: int, alpha: float):
    """Mean coverage within [1-alpha, 1-alpha+1/(n+1)] up to 4 standard errors."""
    se = cov.std(ddof=1) / np.sqrt(len(cov))
    lo, hi = 1 - alpha, 1 - alpha + 1 / (n + 1)
    assert lo - 4 * se <= cov.mean() <= hi + 4 * se, (cov.mean(), se, lo, hi)
    # and the exact expectation k/(n+1) of continuous exchangeable scores: the rank of
    # brute_quantile among 1..n is k
    k = brute_quantile(np.arange(1.0, n + 1), alpha)
    assert cov.mean() == pytest.approx(k / (n + 1), abs=4 * se)


def test_global_joint_coverage_lies_in_the_finite_sample_bracket():
    """300 calibrations of n = 100 at 90%: k = 91, expected coverage 91/101 = 0.90099."""
    n, alpha = 100, 0.10
    _assert_in_bracket(_joint_coverage_draws(300, n, 400, alpha, seed=11), n, alpha)


@pytest.mark.slow
@pytest.mark.parametrize("n, alpha", [(199, 0.05), (50, 0.05), (400, 0.10), (19, 0.05)])
def test_global_joint_coverage_bracket_over_many_draws(n, alpha):
    _assert_in_bracket(_joint_coverage_draws(2000, n, 500, alpha, seed=n), n, alpha)


def test_marginal_calibration_is_not_simultaneous_but_global_joint_is():
    ci = fitted(n=4000, seed=3)
    y, mu, sigma, d = synthetic(20000, np.random.default_rng(4))
    res = {m: interval_quality(y, *ci.predict_interval(mu, sigma, m, 0.95, support=d), S_TRAIN) for m in METHODS}
    assert res["marginal"]["marginal"] == pytest.approx(0.95, abs=0.01)  # each target about 95%
    assert res["marginal"]["joint"] < 0.80                               # but 14 at once far fewer
    for m in ("global_joint", "support_mondrian"):
        assert res[m]["joint"] == pytest.approx(0.95, abs=0.01), m
    # the spread is 1.7 sigma t_5: the raw Gaussian reading undercovers
    assert res["raw"]["joint"] < 0.5


def test_support_mondrian_adapts_to_distant_rows():
    """Errors relative to sigma grow with the support bin here; the Mondrian quantiles
    follow, and their intervals cover each bin while the global one does not."""
    rng = np.random.default_rng(5)

    def draw(n):
        y, mu, sigma, d = synthetic(n, rng)
        b = np.searchsorted(np.percentile(d, [50, 80, 95]), d)
        return mu + (y - mu) * (1.0 + 0.5 * b)[:, None], mu, sigma, d, b

    y, mu, sigma, d, _ = draw(8000)
    ci = ConformalIntervals().conformalize(y, mu, sigma, S_TRAIN, d)
    q = ci.quantile("support_mondrian", 0.95)
    assert np.all(np.diff(q) > 0), q
    assert ci.bin_counts_.tolist() == [4000, 2400, 1200, 400]
    assert q[0] < ci.quantile("global_joint", 0.95) < q[-1]
    y, mu, sigma, d, b = draw(40000)
    for method in ("global_joint", "support_mondrian"):
        lo, hi = ci.predict_interval(mu, sigma, method, 0.95, support=d)
        far = interval_quality(y[b == 3], lo[b == 3], hi[b == 3], S_TRAIN)["joint"]
        if method == "support_mondrian":
            assert far == pytest.approx(0.95, abs=0.02)
        else:
            assert far < 0.90


def test_a_binding_cap_is_reported():
    y, mu, sigma, d = synthetic(60, np.random.default_rng(6))
    ci = ConformalIntervals().conformalize(y, mu, sigma, S_TRAIN, d)  # bins of 30, 18, 9, 3 rows
    assert ci.bin_counts_.tolist() == [30, 18, 9, 3]
    # 95%: k = ceil(31 x .95) = 30 <= 30, but ceil(19 x .95) = 19 > 18
    assert ci.capped("support_mondrian", 0.95) == [False, True, True, True]
    # 90%: ceil(10 x .9) = 9 <= 9, but ceil(4 x .9) = 4 > 3
    assert ci.capped("support_mondrian", 0.90) == [False, False, False, True]
    assert ci.capped("global_joint", 0.95) is False
    r = np.abs(y - mu) / (sigma + ci.floors_)
    far = r[:, OPT_INDEX].max(axis=1)[support_bin(d, ci.support_thresholds_) == 3]
    assert ci.quantile("support_mondrian", 0.95)[3] == far.max()
    assert cap_binds(18, 0.05) and not cap_binds(19, 0.05)


def test_levels_are_looked_up_exactly():
    ci = fitted(levels=(0.95, 0.95001))
    assert ci.quantile("global_joint", 0.95001) >= ci.quantile("global_joint", 0.95)
    with pytest.raises(ValueError, match="level 0.95004 was not calibrated"):
        ci.quantile("global_joint", 0.95004)
    assert ConformalIntervals.from_dict(ci.to_dict()).to_dict() == ci.to_dict()
    with pytest.raises(ValueError, match="positive fraction"):
        ConformalIntervals(floor_fraction=0.0)


# ------------------------------------------------------------ interval properties

@pytest.mark.parametrize("method", METHODS)
def test_intervals_are_symmetric_contain_the_mean_and_widen_with_the_level(method):
    ci = fitted()
    _, mu, sigma, d = synthetic(300, np.random.default_rng(9))
    lo90, hi90 = ci.predict_interval(mu, sigma, method, 0.90, support=d)
    lo95, hi95 = ci.predict_interval(mu, sigma, method, 0.95, support=d)
    assert np.allclose(mu - lo95, hi95 - mu, rtol=1e-12, atol=0)
    assert (lo95 <= mu).all() and (mu <= hi95).all()
    assert (lo95 <= lo90).all() and (hi90 <= hi95).all()
    assert ((hi95 - lo95) > (hi90 - lo90)).all()


def test_interval_half_widths_are_the_stated_formulas():
    ci = fitted()
    _, mu, sigma, d = synthetic(200, np.random.default_rng(10))
    eps = ci.floors_
    def h(m):
        return ci.half_width(sigma, m, 0.95, support=d)

    assert np.allclose(h("raw"), norm.ppf(0.975) * sigma, rtol=1e-15)
    assert np.allclose(h("marginal"), ci.quantile("marginal") * (sigma + eps), rtol=1e-15)
    g = h("global_joint")
    assert np.allclose(g[:, OPT_INDEX], ci.quantile("global_joint") * (sigma + eps)[:, OPT_INDEX], rtol=1e-15)
    diag = [TARGET_COLUMNS.index(t) for t in ("Cm", "L_beta")]
    assert np.array_equal(g[:, diag], h("marginal")[:, diag])  # diagnostics keep their marginal interval
    b = support_bin(d, ci.support_thresholds_)
    s = h("support_mondrian")
    assert np.allclose(s[:, OPT_INDEX], (ci.quantile("support_mondrian")[b][:, None] * (sigma + eps))[:, OPT_INDEX],
                       rtol=1e-15)
    assert len(OPT_TARGETS) == 14 and "Cm" not in OPT_TARGETS and "L_beta" not in OPT_TARGETS


def test_quantiles_are_recomputed_from_the_calibration_scores():
    y, mu, sigma, d = synthetic(777, np.random.default_rng(12))
    ci = ConformalIntervals().conformalize(y, mu, sigma, S_TRAIN, d)
    eps = np.maximum(np.quantile(sigma, 0.10, axis=0), 0.01 * S_TRAIN)  # Eq. D7
    r = np.abs(y - mu) / (sigma + eps)  # Eq. D1
    opt = [j for j, t in enumerate(TARGET_COLUMNS) if t not in ("Cm", "L_beta")]
    joint = r[:, opt].max(axis=1)  # Eq. D2
    assert ci.quantile("global_joint", 0.95) == brute_quantile(joint, 0.05)
    assert ci.quantile("global_joint", 0.95) == np.sort(joint)[740 - 1]  # ceil(778 x 0.95) = ceil(739.1)
    assert ci.quantile("marginal", 0.90)[3] == brute_quantile(r[:, 3], 0.10) == np.sort(r[:, 3])[701 - 1]
    t = np.percentile(d, [50, 80, 95])
    assert np.array_equal(ci.support_thresholds_, t)
    for b, rows in enumerate((d <= t[0], (d > t[0]) & (d <= t[1]), (d > t[1]) & (d <= t[2]), d > t[2])):
        assert ci.quantile("support_mondrian", 0.95)[b] == brute_quantile(joint[rows], 0.05), b


# ------------------------------------------------------------------- lifecycle

def test_lifecycle_errors_are_clear():
    _, mu, sigma, d = synthetic(10, np.random.default_rng(0))
    ci = ConformalIntervals()
    with pytest.raises(NotConformalizedError, match="conformalize"):
        ci.predict_interval(mu, sigma)
    with pytest.raises(NotConformalizedError):
        ci.to_dict()
    ci = fitted()
    with pytest.raises(ValueError, match="unknown interval method 'bayes'"):
        ci.predict_interval(mu, sigma, "bayes")
    with pytest.raises(ValueError, match="level 0.8 was not calibrated"):
        ci.predict_interval(mu, sigma, level=0.8)
    with pytest.raises(ValueError, match="need the support score"):
        ci.predict_interval(mu, sigma, "support_mondrian")
    with pytest.raises(ValueError, match=r"\[n, 16\]"):
        ci.predict_interval(mu[:, :15], sigma)
    with pytest.raises(ValueError, match="NaN"):
        ci.predict_interval(np.where(mu > 0, np.nan, mu), sigma)
    with pytest.raises(ValueError, match="rows"):
        ci.predict_interval(mu, sigma[:5])
    with pytest.raises(ValueError, match="negative"):
        ci.predict_interval(mu, -sigma)
    with pytest.raises(ValueError, match="levels"):
        ConformalIntervals(levels=(0.9, 1.0))
    y, mu2, s2, d2 = synthetic(12, np.random.default_rng(1))
    with pytest.raises(ValueError, match="support bin holds no calibration rows"):
        ConformalIntervals(support_percentiles=(50, 80, 99.9)).conformalize(y, mu2, s2, S_TRAIN, np.ones(12))


def test_stored_intervals_reload_exactly_and_damage_is_refused():
    import json
    ci = fitted()
    d = json.loads(json.dumps(ci.to_dict()))
    back = ConformalIntervals.from_dict(d)
    _, mu, sigma, s = synthetic(50, np.random.default_rng(2))
    for m in METHODS:
        for level in (0.90, 0.95):
            a, b = ci.predict_interval(mu, sigma, m, level, support=s), back.predict_interval(mu, sigma, m, level,
                                                                                               support=s)
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert back.to_dict() == ci.to_dict()
    broken = dict(d, support_mondrian={k: v[:3] for k, v in d["support_mondrian"].items()})
    with pytest.raises(ValueError, match="one value per support bin"):
        ConformalIntervals.from_dict(broken)
    with pytest.raises(ValueError, match="not a stored ConformalIntervals"):
        ConformalIntervals.from_dict({"targets": list(TARGET_COLUMNS)})


# --------------------------------------------------------------- support score

def _brute_d(train, query, k, exclude_self=False):
    mean, std = train.mean(axis=0), train.std(axis=0)
    a, b = (train - mean) / std, (query - mean) / std
    dist = np.sqrt(((b[:, None, :] - a[None, :, :]) ** 2).sum(axis=2))
    dist.sort(axis=1)
    return dist[:, 1:k + 1].mean(axis=1) if exclude_self else dist[:, :k].mean(axis=1)


def test_support_score_equals_brute_force_and_leaves_a_training_point_out():
    rng = np.random.default_rng(0)
    train = rng.normal(size=(400, 12)) * np.arange(1, 13)
    query = rng.normal(size=(150, 12)) * np.arange(1, 13) * 1.5
    s = SupportScore(20).fit(train)
    assert np.allclose(s.score(query), _brute_d(train, query, 20), rtol=1e-13, atol=0)
    assert np.allclose(s.score(train, exclude_self=True), _brute_d(train, train, 20, True), rtol=1e-13, atol=0)
    assert (s.score(train, exclude_self=True) > s.score(train)).all()


def test_support_score_is_bitwise_independent_of_workers_and_chunking(monkeypatch):
    rng = np.random.default_rng(1)
    train, query = rng.uniform(size=(3000, 12)), rng.uniform(size=(2000, 12))
    s = SupportScore().fit(train)
    one = s.score(query, workers=1)
    assert np.array_equal(one, s.score(query, workers=2))
    monkeypatch.setattr(support_mod, "_CHUNK", 333)
    assert np.array_equal(one, s.score(query, workers=2))


def test_support_score_errors_and_bins():
    with pytest.raises(RuntimeError, match="before fit"):
        SupportScore().score(np.zeros((2, 12)))
    with pytest.raises(ValueError, match="more than k = 20"):
        SupportScore().fit(np.zeros((20, 12)))
    s = SupportScore().fit(np.random.default_rng(0).normal(size=(50, 12)))
    with pytest.raises(ValueError, match=r"\[n, 12\]"):
        s.score(np.zeros((3, 11)))
    with pytest.raises(ValueError, match="NaN"):
        s.score(np.full((3, 12), np.nan))
    t = np.array([1.0, 2.0, 3.0])
    assert support_bin([0.5, 1.0, 1.5, 2.0, 3.0, 3.01], t).tolist() == [0, 0, 1, 1, 2, 3]
    assert np.array_equal(support_thresholds(np.arange(101.0)), [50.0, 80.0, 95.0])
    with pytest.raises(ValueError, match="increase strictly"):
        support_thresholds(np.arange(10.0), (80, 50))


# ------------------------------------------------- coverage, summaries, signs

def test_marginal_and_joint_coverage_name_their_targets():
    inside = np.ones((4, J), dtype=bool)
    cm, lb = TARGET_COLUMNS.index("Cm"), TARGET_COLUMNS.index("L_beta")
    inside[0, cm] = False          # a diagnostic target: outside the 14
    inside[1, lb] = False
    inside[2, TARGET_COLUMNS.index("CL")] = False
    # over the 14 optimisation outputs (evaluate): 1 miss of 56 pairs; 3 of 4 rows whole
    assert marginal_coverage(inside) == 55 / 56
    assert joint_coverage(inside) == 0.75
    # over all 16 (verify): 3 misses of 64 pairs; 1 of 4 rows whole
    assert marginal_coverage(inside, TARGET_COLUMNS) == 61 / 64
    assert joint_coverage(inside, TARGET_COLUMNS) == 0.25
    assert marginal_coverage(inside, ("Cm",)) == 0.75
    assert np.isnan(marginal_coverage(inside[:0]))
    with pytest.raises(ValueError, match="TARGET_COLUMNS"):
        marginal_coverage(inside, ("lift",))
    # covered() is inclusive at both bounds
    assert covered(np.array([1.0, 2.0, 3.0]), 1.0, 2.0).tolist() == [True, True, False]


def test_interval_quality_by_hand():
    y = np.zeros((2, J))
    lo, hi = y - 1.0, y + 1.0
    s = np.full(J, 4.0)
    y[1, TARGET_COLUMNS.index("CD")] = 2.0  # one miss of 28 optimisation pairs
    q = interval_quality(y, lo, hi, s)
    assert q["joint"] == 0.5 and q["marginal"] == 27 / 28
    assert q["width"] == 0.5 and (q["per_target_width"] == 0.5).all()  # (1 - (-1)) / 4
    assert q["per_target_coverage"][TARGET_COLUMNS.index("CD")] == 0.5


def test_support_summary_and_partition_scores():
    d = {"train": np.array([1.0, 2.0, 3.0, 4.0]), "ood": np.array([5.0, 0.5])}
    out = support_summary(d, [1.5, 2.5, 3.5])
    p95 = out["train"].pop("p95")
    assert p95 == pytest.approx(3.85, rel=1e-15)  # position 0.95 x 3 = 2.85: 3 + 0.85
    assert out["train"] == {"n": 4, "min": 1.0, "p50": 2.5, "max": 4.0, "bin_shares": [0.25, 0.25, 0.25, 0.25]}
    assert out["ood"]["bin_shares"] == [0.5, 0.0, 0.0, 0.5]
    rng = np.random.default_rng(3)
    x = {"train": rng.normal(size=(60, 12)), "id_test": rng.normal(size=(7, 12))}
    seen = []
    support, scores = score_partitions(x, k=5, progress=lambda done, total: seen.append((done, total)))
    assert support.k == 5 and seen == [(0, 2), (1, 2), (2, 2)]
    assert np.allclose(scores["train"], _brute_d(x["train"], x["train"], 5, exclude_self=True), rtol=1e-13)
    assert np.allclose(scores["id_test"], _brute_d(x["train"], x["id_test"], 5), rtol=1e-13)


def test_directional_signs_by_hand():
    nb, nr = TARGET_COLUMNS.index("N_beta"), TARGET_COLUMNS.index("N_r")
    y = np.zeros((4, J))
    y[:, nb] = [1.0, 1.0, -1.0, 0.0]   # 2 of 4 stable (0 is not > 0)
    y[:, nr] = [-1.0, 1.0, -1.0, -1.0]  # 3 of 4 damped
    lo, hi = np.zeros((5, J)), np.zeros((5, J))
    lo[:, nb] = [0.1, 0.1, -0.1, 0.2, 0.3]   # 4 of 5 certified stable
    hi[:, nr] = [-0.1, 0.1, -0.1, 0.0, -0.2]  # 3 of 5 certified damped
    assert directional_signs(y, lo, hi) == {
        "train_n_beta_positive": 0.5, "train_n_r_negative": 0.75, "train_both": 0.25,
        "hidden_n_beta_certified": 0.8, "hidden_n_r_certified": 0.6, "hidden_both_certified": 0.4}


def test_calibration_summaries_and_settings():
    from wingopt.calibration.settings import CalibrateSettings

    settings = CalibrateSettings(levels=[0.8, 0.9], certificate_level=0.9, floor_fraction=0.02,
                                 support_percentiles=[25.0, 75.0])
    y, mu, sigma, d = synthetic(400, np.random.default_rng(8))
    ci = ConformalIntervals.from_settings(settings).conformalize(y, mu, sigma, S_TRAIN, d)
    assert ci.levels == (0.8, 0.9) and ci.floor_fraction == 0.02 and ci.support_percentiles == (25.0, 75.0)
    assert threshold_metrics(ci) == {"p25": float(np.percentile(d, 25)), "p75": float(np.percentile(d, 75))}
    q = quantile_metrics(ci)
    assert set(q) == {"global_80", "global_90", "support_80", "support_90", "capped"}
    assert len(q["support_90"]) == 3 and q["capped"]["support_90"] == [False, False, False]
    assert list(floor_metrics(ci)) == list(TARGET_COLUMNS)


def test_spread_error_correlation_by_hand():
    from wingopt.calibration.evaluation import spread_error_correlation

    y = np.zeros((4, 2))
    mu = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])  # |error| = 1..4 in column 0, 0 in column 1
    sigma = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [5.0, 4.0]])
    c = spread_error_correlation(y, mu, sigma)
    assert c["pearson"][0] == pytest.approx(np.corrcoef(sigma[:, 0], [1, 2, 3, 4])[0, 1])
    assert c["spearman"][0] == pytest.approx(1.0)  # the same order
    assert np.isnan(c["pearson"][1])  # a constant error has no correlation
