"""The surrogate models, their loss, bootstrap, selection rule and storage (paper App. B)."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest
import torch
import torch.nn.functional as F

from wingopt.conventions import AERO_TARGETS, DYNAMICS_TARGETS, FEATURE_COLUMNS, SIMILARITY_COLUMNS, TARGET_COLUMNS
from wingopt.surrogate.settings import LightGBMSettings, TrainSettings
from wingopt.pipeline.hashing import table_content_hash
from wingopt.surrogate import selection
from wingopt.surrogate.baselines import Ridge, fit_lightgbm, predict_lightgbm
from wingopt.surrogate.bundle import MODELS, Bundle
from wingopt.surrogate.fit import (DivergedError, FitConfig, fit_networks, member_losses, poisson_weights, predict_std,
                                   row_loss, smooth_l1)
from wingopt.surrogate.nets import DualHeadEnsemble, compact_mlp
from wingopt.surrogate.suite import fit_suite

LGB = LightGBMSettings(n_trees=20)


def synthetic(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Smooth targets of 12 standardised features, with the aero targets depending only on
    the similarity features (the structure the dual head assumes)."""
    x = np.random.default_rng(seed).normal(size=(n, len(FEATURE_COLUMNS)))
    rng = np.random.default_rng(99)  # the function itself is the same for every draw
    sim = x[:, [FEATURE_COLUMNS.index(c) for c in SIMILARITY_COLUMNS]]
    y = np.empty((n, len(TARGET_COLUMNS)))
    for k, t in enumerate(AERO_TARGETS):
        y[:, TARGET_COLUMNS.index(t)] = np.sin(sim @ rng.normal(size=6) / 3) + 0.1 * k
    for k, t in enumerate(DYNAMICS_TARGETS):
        y[:, TARGET_COLUMNS.index(t)] = np.tanh(x @ rng.normal(size=12) / 4) * (1 + k)
    return x, y


def test_parameter_counts_match_the_paper():
    g = torch.Generator().manual_seed(0)
    ens = DualHeadEnsemble(5, g)
    assert ens.params_per_member() == 54_160
    assert ens.aero.params_per_member() == 26_761 and ens.dynamics.params_per_member() == 27_399
    assert sum(p.numel() for p in ens.parameters()) == 270_800
    assert compact_mlp(g).params_per_member() == 27_984
    # widths 6-128-128-64-9 and 12-128-128-64-7, two LayerNorms per head
    assert [tuple(w.shape[1:]) for w in ens.aero.weights] == [(6, 128), (128, 128), (128, 64), (64, 9)]
    assert [tuple(w.shape[1:]) for w in ens.dynamics.weights] == [(12, 128), (128, 128), (128, 64), (64, 7)]
    assert len(ens.aero.gains) == len(ens.dynamics.gains) == 2


def test_stacked_member_equals_the_plain_network_it_stands_for():
    """Member m of the stack is Linear-SiLU-LN-Linear-SiLU-LN-Linear-SiLU-Linear on the
    similarity features (aero) and the full features (dynamics)."""
    g = torch.Generator().manual_seed(1)
    ens = DualHeadEnsemble(3, g).double()
    x = torch.randn(17, 12, dtype=torch.float64, generator=g)
    out = ens(x)

    def plain(head, m, xin):
        h = xin
        for k, (w, b) in enumerate(zip(head.weights, head.biases)):
            h = h @ w[m] + b[m, 0]
            if k == 3:
                return h
            h = h * torch.sigmoid(h)  # SiLU(u) = u / (1 + exp(-u))
            if k < 2:
                h = F.layer_norm(h, (h.shape[-1],), head.gains[k][m, 0], head.shifts[k][m, 0])

    sim = x[:, [FEATURE_COLUMNS.index(c) for c in SIMILARITY_COLUMNS]]
    for m in range(3):
        a = plain(ens.aero, m, sim)
        d = plain(ens.dynamics, m, x)
        assert torch.allclose(out[m][:, [TARGET_COLUMNS.index(t) for t in AERO_TARGETS]], a, atol=1e-12)
        assert torch.allclose(out[m][:, [TARGET_COLUMNS.index(t) for t in DYNAMICS_TARGETS]], d, atol=1e-12)
    # the aero head does not see the scale features
    x2 = x.clone()
    x2[:, [FEATURE_COLUMNS.index(c) for c in ("c_r", "b", "V", "S", "mac", "q")]] += 5.0
    aero = [TARGET_COLUMNS.index(t) for t in AERO_TARGETS]
    assert torch.equal(ens(x2)[..., aero], out[..., aero])
    assert not torch.allclose(ens(x2), out)


def test_smooth_l1_is_the_papers_piecewise_loss():
    e = torch.tensor([-2.0, -0.5, -0.3, 0.0, 0.2, 0.4999, 0.5, 1.7], dtype=torch.float64)
    d = 0.5
    expected = [abs(v) - d / 2 if abs(v) >= d else v * v / (2 * d) for v in e.tolist()]
    assert torch.allclose(smooth_l1(e, d), torch.tensor(expected, dtype=torch.float64), atol=0, rtol=1e-15)
    assert torch.allclose(smooth_l1(e, d), F.smooth_l1_loss(e, torch.zeros_like(e), reduction="none", beta=d))
    # continuous with a continuous slope at |e| = delta
    assert smooth_l1(torch.tensor(0.5 - 1e-9), d).item() == pytest.approx(0.25, abs=1e-8)


def test_member_loss_averages_heads_then_weights_rows():
    res = torch.zeros(2, 3, 16, dtype=torch.float64)
    aero = [TARGET_COLUMNS.index(t) for t in AERO_TARGETS]
    dyn = [TARGET_COLUMNS.index(t) for t in DYNAMICS_TARGETS]
    res[:, 0, aero[0]] = 0.2   # rho = 0.04: aero mean 0.04/9
    res[:, 1, dyn[0]] = 2.0    # rho = 1.75: dynamics mean 1.75/7
    res[:, 2, :] = 1.0         # rho = 0.75 everywhere: 0.75 + 0.75
    rows = torch.tensor([0.04 / 9, 1.75 / 7, 1.5], dtype=torch.float64)
    assert torch.allclose(row_loss(res, 0.5)[0], rows)
    w = torch.tensor([[1.0, 0.0, 3.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    loss = member_losses(res, w, 0.5)
    assert loss[0].item() == pytest.approx((rows[0] + 3 * rows[2]).item() / (4 + 1e-8), rel=1e-14)
    assert loss[1].item() == 0.0  # all-zero weights: the 1e-8 keeps it finite
    # an integer weight counts a row that many times
    dup = torch.cat([res[:1, :1], res[:1, 2:], res[:1, 2:], res[:1, 2:]], dim=1)
    assert loss[0].item() == pytest.approx(member_losses(dup, torch.ones(1, 4, dtype=torch.float64), 0.5).item(),
                                           rel=1e-7)


def test_poisson_weights_are_poisson_one_per_member_and_reproducible():
    g = torch.Generator().manual_seed(7)
    w = poisson_weights(5, 200_000, g).double()
    assert w.shape == (5, 200_000)
    assert torch.equal(w, w.round()) and w.min() >= 0
    # mean and variance 1, P(0) = e^-1; 5 sd of the estimates over 1e6 draws
    assert abs(w.mean().item() - 1) < 5e-3
    assert abs(w.var().item() - 1) < 1e-2
    assert abs((w == 0).double().mean().item() - math.exp(-1)) < 3e-3
    assert not torch.equal(w[0], w[1])  # each member draws its own
    assert torch.equal(w, poisson_weights(5, 200_000, torch.Generator().manual_seed(7)).double())


def test_the_two_nrmses_by_hand():
    y = np.array([[1.0, 5.0, 2.0], [3.0, 5.0, 4.0]])
    pred = np.array([[2.0, 4.0, 2.0], [2.0, 6.0, 4.0]])
    # RMSE per column: sqrt((1 + 1)/2) = 1, sqrt((1 + 1)/2) = 1, sqrt((0 + 0)/2) = 0
    assert selection.rmse(y, pred).tolist() == [1.0, 1.0, 0.0]
    # by the training sd (selection, evaluate): RMSE / s_train
    assert selection.nrmse_train_sd(y, pred, np.array([2.0, 4.0, 1.0])).tolist() == [0.5, 0.25, 0.0]
    # by the truth's own sd, ddof 0 (verify, paper Eq. F3): columns 0 and 2 have sd 1;
    # column 1 is constant, so it has no NRMSE
    out = selection.nrmse_truth_sd(y, pred)
    assert out[0] == 1.0 and np.isnan(out[1]) and out[2] == 0.0
    assert not hasattr(selection, "nrmse")  # one name per quantity, no ambiguous third


def test_selection_decision_from_validation_predictions():
    rng = np.random.default_rng(2)
    y_train, y_val = rng.normal(size=(300, 16)), rng.normal(size=(200, 16))
    s = y_train.std(axis=0)
    preds = {"physics_ensemble": y_val + 0.10 * rng.normal(size=y_val.shape),
             "ridge": y_val + 0.50 * rng.normal(size=y_val.shape)}
    thresholds, evals = selection.evaluate_models(y_val, preds, y_train, s)
    assert thresholds == {t: float(np.quantile(np.abs(y_train[:, TARGET_COLUMNS.index(t)]), 0.10))
                          for t in selection.SIGN_TARGETS}
    assert set(evals) == set(preds) and evals["physics_ensemble"]["score"] < evals["ridge"]["score"]
    assert selection.choose(evals) == selection.Selection(selected="physics_ensemble")
    # much worse than ridge: the ensemble is not retained
    preds["physics_ensemble"] = y_val + 2.0 * rng.normal(size=y_val.shape)
    assert selection.choose(selection.evaluate_models(y_val, preds, y_train, s)[1]).selected == "ridge"


def test_fit_config_from_the_train_settings():
    t = TrainSettings(members=3, epochs=7, batch_size_cpu=64, batch_size_cuda=128, lr=1e-3, smooth_l1_delta=0.25)
    cpu = FitConfig.from_settings(t, seed=9, device="cpu")
    assert cpu == FitConfig(members=3, epochs=7, batch_size=64, lr=1e-3, weight_decay=1e-5, delta=0.25, seed=9)
    assert FitConfig.from_settings(t, seed=9, device="cuda").batch_size == 128


def test_selection_metrics_and_composite_score():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(400, 16))
    s = np.full(16, 2.0)
    assert selection.nrmse_train_sd(y, y + 0.1, s) == pytest.approx(np.full(16, 0.05))
    assert selection.rank_quality(y, y) == pytest.approx(1.0)
    d, b = TARGET_COLUMNS.index("CD"), TARGET_COLUMNS.index("C_bend")
    rev = y.copy()
    rev[:, d] = -y[:, d]
    rev[:, b] = 1.0 / (1e-3 + np.abs(y[:, b]))  # reverses the |C_bend| order
    assert selection.rank_quality(y, rev) == pytest.approx(-1.0)
    # boundary accuracy: only the near-zero rows of the nine sign targets count
    th = selection.boundary_thresholds(y)
    assert set(th) == set(selection.SIGN_TARGETS) and len(th) == 9
    pred = y.copy()
    j = TARGET_COLUMNS.index("N_r")
    near = np.abs(y[:, j]) <= th["N_r"]
    pred[near, j] *= -1  # every near-zero N_r sign wrong
    pred[~near, TARGET_COLUMNS.index("CL")] *= -1  # CL is not a sign target
    acc, per = selection.boundary_accuracy(y, pred, th)
    assert per["N_r"] == 0.0 and all(v == 1.0 for k, v in per.items() if k != "N_r")
    assert acc == pytest.approx(8 / 9)
    assert selection.composite_score(0.02, 0.9, 0.99) == pytest.approx(0.02 + 0.15 * 0.1 + 0.15 * 0.01)
    # paper Table 5 ensemble row: 0.02181 + 0.15(1 - 0.93250) + 0.15(1 - 0.99976) = 0.03197
    assert selection.composite_score(0.02181, 0.93250, 0.99976) == pytest.approx(0.03197, abs=5e-6)


def test_retention_rule_keeps_the_ensemble_within_five_percent():
    assert selection.select({"physics_ensemble": 0.0320, "lightgbm": 0.0466}) == "physics_ensemble"
    assert selection.select({"physics_ensemble": 0.0104, "lightgbm": 0.0100}) == "physics_ensemble"  # 4% worse
    assert selection.select({"physics_ensemble": 0.0105, "lightgbm": 0.0100}) == "physics_ensemble"  # exactly 5%
    assert selection.select({"physics_ensemble": 0.0106, "lightgbm": 0.0100}) == "lightgbm"  # 6% worse
    # ties among the others go to the name that sorts first
    assert selection.select({"physics_ensemble": 1.0, "ridge": 0.5, "compact_mlp": 0.5}) == "compact_mlp"
    with pytest.raises(ValueError):
        selection.select({})
    # a non-finite score (e.g. a constant prediction has no Spearman rank) never wins
    assert selection.select({"compact_mlp": float("nan"), "physics_ensemble": 0.03, "ridge": 0.2}) == \
        "physics_ensemble"
    assert selection.select({"physics_ensemble": float("nan"), "ridge": 0.2, "lightgbm": 0.1}) == "lightgbm"
    with pytest.raises(ValueError, match="finite"):
        selection.select({"ridge": float("inf")})


def test_ridge_solves_the_penalised_normal_equations():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(300, 12))
    y = x @ rng.normal(size=(12, 16)) + 0.5 + 0.01 * rng.normal(size=(300, 16))
    r = Ridge.fit(x, y, 1e-4)
    xc, yc = x - x.mean(0), y - y.mean(0)
    grad = xc.T @ (xc @ r.coef - yc) + 1e-4 * r.coef  # stationarity of ||Xc W - Yc||^2/2 + alpha ||W||^2/2
    assert np.abs(grad).max() < 1e-9
    assert np.abs(r.predict(x) - y).max() < 0.05


def _fit(seed: int, epochs: int = 3):
    x, y = synthetic(600, 0)
    xv, yv = synthetic(200, 1)
    cfg = FitConfig(members=3, epochs=epochs, batch_size=64, seed=seed)
    suite = fit_suite(x, y, xv, yv, cfg, 1e-4, LGB)
    return suite.networks, suite.bundle, xv, yv


@pytest.mark.integration
def test_same_seed_same_weights_hash_on_cpu_and_another_seed_differs():
    _, a, _, _ = _fit(11)
    _, b, _, _ = _fit(11)
    _, c, _, _ = _fit(12)
    assert table_content_hash(a.to_table()) == table_content_hash(b.to_table())
    assert table_content_hash(a.to_table()) != table_content_hash(c.to_table())


@pytest.mark.integration
def test_training_learns_and_keeps_the_best_validation_epoch():
    fit, bundle, xv, yv = _fit(5, epochs=12)
    hist = fit.history
    assert [h["epoch"] for h in hist] == list(range(1, 13))
    for name in ("physics_ensemble", "compact_mlp"):
        curve = [h[f"val_rmse_{name}"] for h in hist]
        assert fit.best_epoch[name] == int(np.argmin(curve)) + 1
        assert min(curve) < 0.5 * curve[0]
    # the restored checkpoint is the best epoch's: its validation RMSE is recomputed exactly
    z = predict_std(fit.ensemble, bundle.x_scaler.transform(xv)).mean(0)
    best = hist[fit.best_epoch["physics_ensemble"] - 1]["val_rmse_physics_ensemble"]
    assert np.sqrt(np.mean((z - bundle.y_scaler.transform(yv)) ** 2)) == pytest.approx(best, rel=1e-12)


def test_bundle_table_round_trip_predicts_bit_for_bit():
    _, bundle, xv, _ = _fit(2)
    table = bundle.to_table()
    back = Bundle.from_table(table)
    for m in MODELS:
        assert np.array_equal(back.predict(xv, m), bundle.predict(xv, m)), m
    assert table_content_hash(back.to_table()) == table_content_hash(table)
    mean, sigma = bundle.ensemble_mean_sigma(xv)
    members = bundle.members(xv)
    assert np.allclose(sigma, np.sqrt(((members - mean) ** 2).sum(0) / (members.shape[0] - 1)))
    assert np.array_equal(bundle.predict(xv, "physics_single"), members[0])
    with pytest.raises(ValueError, match="unknown model"):
        bundle.predict(xv, "gpr")
    with pytest.raises(ValueError, match="not a wingopt model table"):
        Bundle.from_table(table.drop_columns(["text"]))


def test_lightgbm_is_deterministic_across_thread_counts():
    x, y = synthetic(500, 4)
    one = fit_lightgbm(x, y[:, :2], LGB, seed=3, threads=1)
    two = fit_lightgbm(x, y[:, :2], LGB, seed=3, threads=2)
    assert np.array_equal(predict_lightgbm(one, x), predict_lightgbm(two, x))
    assert np.array_equal(predict_lightgbm(one, x, threads=2), predict_lightgbm(one, x, threads=1))
    assert one == two  # the stored texts too: they omit the thread count
    assert not any("num_threads" in t for t in one)


@pytest.mark.slow  # 18 s; `make test-slow` (the suite keeps to 10 minutes on 2 cores)
def test_torch_thread_count_does_not_change_the_weights():
    """The same fit on one and on two torch threads gives the same weights, bit for bit.
    Each thread count runs in a process of its own: changing torch's thread count back and
    forth in one process corrupts later multi-threaded torch solves (wingopt.search.optimise)."""
    import hashlib
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys, hashlib, torch\n"
            "torch.set_num_threads(int(sys.argv[1]))\n"
            f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
            "from test_surrogate import _fit\n"
            "fit, _, _, _ = _fit(4, epochs=2)\n"
            "h = hashlib.sha256(b''.join(p.detach().numpy().tobytes() for p in fit.ensemble.parameters()))\n"
            "print(torch.get_num_threads(), h.hexdigest())\n")
    runs = [subprocess.run([sys.executable, "-c", code, str(n)], capture_output=True, text=True, timeout=600)
            for n in (1, 2)]
    assert all(r.returncode == 0 for r in runs), [r.stderr[-2000:] for r in runs]
    (n1, h1), (n2, h2) = (r.stdout.split()[-2:] for r in runs)
    assert (n1, n2) == ("1", "2")  # the thread counts really differed
    assert h1 == h2 and len(h1) == len(hashlib.sha256().hexdigest())


def test_divergence_is_a_clear_error_not_a_traceback():
    x, y = synthetic(200, 0)
    y[3, 2] = np.nan
    with pytest.raises(DivergedError, match="diverged at epoch 1"):
        fit_networks(x, y, x, y, FitConfig(members=2, epochs=2, batch_size=64))


def test_damaged_model_table_is_refused_in_one_line():
    _, bundle, _, _ = _fit(2, epochs=1)
    table = bundle.to_table()
    model = np.array(table.column("model").to_pylist())
    tensor = np.array(table.column("tensor").to_pylist())
    for drop in (model == "lightgbm", (model == "physics_ensemble") & (tensor == "aero.weights.1"),
                 model == "scaler"):
        with pytest.raises(ValueError, match="incomplete or damaged") as info:
            Bundle.from_table(table.filter(pa.array(~drop)))
        assert "\n" not in str(info.value)
