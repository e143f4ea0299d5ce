"""``wingopt.calibration.target``: the certificate calibrated on solver runs drawn from the
certified population. Under a synthetic feedback loop whose truth is known (the model
chooses where to sample, then the designs it certifies), it covers at 1 - alpha over
many seeds, while the certificates calibrated on the design box, with or without the
acquired rows, fail there."""

import numpy as np
import pytest

from wingopt.calibration.conformal import OPT_INDEX, conformal_quantile
from wingopt.calibration.target import design_quantile, draw, joint_scores, quantiles
from wingopt.conventions import TARGET_COLUMNS


def test_draw_is_seeded_uniform_and_leaves_designs_to_certify():
    ids = np.array([40, 10, 30, 20, 50, 60])
    cal, rest = draw(ids, 2, 7)
    pick = np.random.default_rng(7).choice(6, size=2, replace=False)   # by hand, over the ascending ids
    assert cal.tolist() == sorted(np.array([10, 20, 30, 40, 50, 60])[pick].tolist())
    assert sorted(cal.tolist() + rest.tolist()) == [10, 20, 30, 40, 50, 60] and not set(cal) & set(rest)
    assert len({tuple(draw(ids, 2, s)[0]) for s in range(30)}) > 5
    with pytest.raises(ValueError, match="would leave none to certify"):
        draw(ids, 6, 0)
    with pytest.raises(ValueError, match="at least one design"):
        draw(ids, 0, 0)


def test_joint_scores_quantiles_by_hand():
    P = len(TARGET_COLUMNS)
    mu, sigma, eps = np.zeros((6, P)), np.ones((6, P)), np.zeros(P)
    y = np.zeros((6, P))
    y[:, OPT_INDEX[0]] = [1, 2, 3, 4, 5, 6]           # 3 designs x 2 speeds
    diag = [j for j in range(P) if j not in OPT_INDEX]
    y[:, diag[0]] = 100.0                               # a diagnostic target does not enter the joint score
    s = joint_scores(y, mu, sigma, eps, 2)
    assert s.tolist() == [[1, 2], [3, 4], [5, 6]]
    assert quantiles(s, 0.5).tolist() == [conformal_quantile([1, 3, 5], 0.5), conformal_quantile([2, 4, 6], 0.5)]
    assert quantiles(s, 0.5).tolist() == [3.0, 4.0]    # k = ceil(4 * 0.5) = 2nd smallest
    assert design_quantile(s, 0.5) == 4.0               # worst over speeds: 2, 4, 6
    with pytest.raises(ValueError, match="not 4 speeds per design"):
        joint_scores(y, mu, sigma, eps, 4)


# --- a synthetic feedback loop ------------------------------------------------------
# Truth: a smooth function with a narrow dip outside the unit box. The model: a bootstrap
# ensemble of cubic ridge fits (mean and spread, like the dual-head ensemble). Initial
# data: uniform in the unit box. The designer's pool reaches beyond it ([-0.5, 1.5]^2),
# as the search reaches the support limit. In each of three rounds the model acquires
# its own 30 predicted minima from the pool (feedback), and is refitted. The certified
# population is the final model's 300 best pool points.

def _truth(x):
    return (np.sin(3 * x[:, 0]) + (x[:, 1] - 0.3) ** 2
            - np.exp(-((x[:, 0] - 1.25) ** 2 + (x[:, 1] - 0.2) ** 2) / 0.02))


def _features(x):
    a, b = x[:, 0], x[:, 1]
    return np.column_stack([np.ones_like(a), a, b, a * a, a * b, b * b, a ** 3, b ** 3])


def _fit(x, y, rng, members=5):
    F, W = _features(x), []
    for _ in range(members):
        i = rng.integers(0, len(x), len(x))
        W.append(np.linalg.solve(F[i].T @ F[i] + 1e-3 * np.eye(F.shape[1]), F[i].T @ y[i]))
    return np.array(W)


def _loop(seed, n_cal=99, alpha=0.05):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1, (200, 2))
    y = _truth(x)
    box_cal = rng.uniform(0, 1, (n_cal, 2))
    pool = rng.uniform(-0.5, 1.5, (4000, 2))
    W, acquired = _fit(x, y, rng), []
    for _ in range(3):
        pick = np.argsort((_features(pool) @ W.T).mean(axis=1))[:30]
        acquired.append(pool[pick])
        x, y = np.vstack([x, pool[pick]]), np.concatenate([y, _truth(pool[pick])])
        pool = np.delete(pool, pick, axis=0)
        W = _fit(x, y, rng)
    ids = np.argsort((_features(pool) @ W.T).mean(axis=1))[:300]     # the certified population

    def score(z):
        p = _features(z) @ W.T
        return np.abs(_truth(z) - p.mean(axis=1)) / (p.std(axis=1, ddof=1) + 0.01)

    cal, rest = draw(ids, n_cal, seed)
    s = score(pool[rest])
    acq = np.vstack(acquired)
    half = rng.random(len(acq)) < 0.5            # a naive rule: half the acquired rows to calibration
    q = {"target": quantiles(score(pool[cal])[:, None], 1 - alpha)[0],
         "box": conformal_quantile(score(box_cal), alpha),
         "box_and_acquired": conformal_quantile(np.concatenate([score(box_cal), score(acq[half])]), alpha)}
    return {k: float(np.mean(s <= v)) for k, v in q.items()}


def test_target_calibration_holds_under_a_feedback_loop_and_the_box_certificates_fail():
    seeds = 200
    runs = [_loop(s) for s in range(seeds)]
    cov = {k: np.array([r[k] for r in runs]) for k in runs[0]}
    se = {k: v.std(ddof=1) / np.sqrt(seeds) for k, v in cov.items()}
    # exchangeable by design: expected coverage k / (n + 1) = 95 / 100 at n = 99
    assert abs(cov["target"].mean() - 0.95) <= 3 * se["target"] + 0.002, cov["target"].mean()
    # the per-seed coverages scatter as the Beta(95, 5) law of a split-conformal
    # coverage (sd 0.0217) plus the finite test set; no wider
    assert cov["target"].std() < 0.035
    # the uncorrected certificates, calibrated on the box (with or without the rows the
    # model acquired), fail on the points the model chose (measured: 0.72 and 0.69)
    for k in ("box", "box_and_acquired"):
        assert cov[k].mean() + 3 * se[k] < 0.85, (k, cov[k].mean())
