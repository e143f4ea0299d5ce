"""Physics priors (issue 21): closed forms, the coefficient fit, and the bundle's use of them."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from conftest import random_cases
from wingopt.conventions import FEATURE_COLUMNS, TARGET_COLUMNS, derived_features
from wingopt.surrogate.settings import TrainSettings
from wingopt.surrogate.bundle import Bundle
from wingopt.surrogate.fit import FitConfig, fit_networks
from wingopt.surrogate.priors import BASES, GROUPS, PhysicsPrior, basis, check_groups, quantities
from wingopt.surrogate.scaling import Standardizer
from wingopt.surrogate.suite import learned_targets


def features(n: int, seed: int) -> np.ndarray:
    """``x[n, 12]`` of random wings of the design box, derived features from their definition."""
    c = random_cases(n, seed)
    c.update(derived_features(c["c_r"], c["b"], c["taper"], c["V"]))
    return np.column_stack([c[k] for k in FEATURE_COLUMNS])


def one_wing(**kw) -> np.ndarray:
    c = {"c_r": 1.0, "alpha": 4.0, "sweep": 3.0, "b": 8.0, "twist": 2.0, "taper": 0.4, "dihedral": 3.0, "V": 45.0}
    c.update(kw)
    c = {k: np.array([float(v)]) for k, v in c.items()}
    c.update(derived_features(c["c_r"], c["b"], c["taper"], c["V"]))
    return np.column_stack([c[k] for k in FEATURE_COLUMNS])


def test_helmbold_lift_slope_limits_and_a_worked_value():
    # AR 6, unswept: 2 pi 6 / (2 + sqrt(40)) = 4.5286 /rad (worked by hand)
    c_r, lam = 1.0, 0.5
    b = 6.0 * c_r * (1 + lam) / 4.0  # AR = 4 b / (c_r (1 + lam))
    k = quantities(one_wing(c_r=c_r, b=b, taper=lam, sweep=0.0))
    assert k["a"][0] == pytest.approx(12 * np.pi / (2 + np.sqrt(40.0)), rel=1e-12)
    assert k["a"][0] == pytest.approx(4.5286, abs=1e-4)
    # slender wing: a -> 2 pi as AR -> infinity; low AR: a -> pi AR / 2 (slender-body theory)
    big = quantities(one_wing(c_r=0.01, b=1000.0, sweep=0.0))["a"][0]
    assert big == pytest.approx(2 * np.pi, rel=1e-3)
    x = one_wing(c_r=10.0, b=0.05, sweep=0.0)
    small = quantities(x)
    assert small["a"][0] == pytest.approx(np.pi * small["pi_ar"][0] / np.pi / 2, rel=1e-3)
    # sweep lowers the slope
    assert quantities(one_wing(sweep=5.0))["a"][0] < quantities(one_wing(sweep=0.0))["a"][0]


def test_lever_arm_is_the_centroid_of_a_trapezoidal_loading_over_the_mac():
    """``arm = ybar tan L / mac`` with ybar and mac integrated numerically over the semi-span."""
    c_r, b, lam, sweep = 0.9, 7.5, 0.35, 4.0
    k = quantities(one_wing(c_r=c_r, b=b, taper=lam, sweep=sweep))
    y = np.linspace(0.0, b, 200_001)
    c = c_r * (1 - (1 - lam) * y / b)
    area = np.trapezoid(c, y)
    ybar = np.trapezoid(c * y, y) / area
    mac = np.trapezoid(c * c, y) / area
    assert k["arm"][0] == pytest.approx(ybar * np.tan(np.radians(sweep)) / mac, rel=1e-8)
    assert k["eta"][0] == pytest.approx(ybar / b, rel=1e-8)
    # the quarter-chord offset of the centroid chord: (c_r - c(ybar)) / (4 mac)
    c_bar = c_r * (1 - (1 - lam) * ybar / b)
    assert k["m_lam"][0] == pytest.approx((c_r - c_bar) / (4 * mac), rel=1e-8)


def test_fit_recovers_coefficients_of_data_made_from_the_bases():
    x = features(3000, 1)
    rng = np.random.default_rng(2)
    y = rng.normal(size=(len(x), 16))
    truth = {}
    for t in BASES:
        b = basis(x, t)
        truth[t] = rng.normal(size=b.shape[1]) / np.sqrt(np.mean(b**2, axis=0))
        y[:, TARGET_COLUMNS.index(t)] = b @ truth[t]
    prior = PhysicsPrior(list(GROUPS)).fit(x, y)
    assert set(prior.targets) == set(BASES)
    for t in BASES:
        np.testing.assert_allclose(prior.coefficients[t], truth[t], rtol=1e-5, atol=1e-9 * np.abs(truth[t]).max())
    base = prior.predict(x)
    for j, t in enumerate(TARGET_COLUMNS):
        if t in BASES:
            np.testing.assert_allclose(base[:, j], y[:, j], rtol=1e-6, atol=1e-6 * np.abs(y[:, j]).max())
    # the offset is centred on the training rows, in units of the given sd
    s = y.std(axis=0) + 1.0
    np.testing.assert_allclose(prior.offset(x, s).mean(axis=0), 0.0, atol=1e-9)


def test_targets_without_a_prior_get_zero_and_groups_are_checked():
    x = features(200, 3)
    y = np.random.default_rng(4).normal(size=(200, 16))
    prior = PhysicsPrior(["lever_arm"]).fit(x, y)
    assert prior.targets == ("Cm", "Cm_alpha", "Cm_q", "C_twist")
    base = prior.predict(x)
    others = [j for j, t in enumerate(TARGET_COLUMNS) if t not in prior.targets]
    assert (base[:, others] == 0).all()
    with pytest.raises(ValueError, match="unknown physics prior 'lever'"):
        check_groups(["lever"])
    with pytest.raises(ValueError, match="named twice"):
        check_groups(["lever_arm", "lever_arm"])
    with pytest.raises(ValueError, match="not fitted"):
        PhysicsPrior(["lift_slope"]).predict(x)
    with pytest.raises(ValidationError, match="priors"):
        TrainSettings(priors=["lever"])
    with pytest.raises(ValidationError, match="twice"):
        TrainSettings(priors=["lever_arm", "lever_arm"])
    assert TrainSettings().priors == []


@pytest.mark.integration
def test_bundle_adds_the_prior_to_every_model_and_round_trips(tmp_path):
    """The ensemble learns the correction; its predictions are prior + correction, its
    spread is the correction's, and the stored table reloads bit for bit."""
    from wingopt.surrogate.settings import LightGBMSettings
    from wingopt.surrogate.suite import fit_suite

    x, xv = features(400, 5), features(100, 6)
    rng = np.random.default_rng(7)
    y, yv = rng.normal(size=(400, 16)), rng.normal(size=(100, 16))
    cl = TARGET_COLUMNS.index("CL")
    y[:, cl], yv[:, cl] = basis(x, "CL") @ [1.0, -0.5, 0.01, 0.0], basis(xv, "CL") @ [1.0, -0.5, 0.01, 0.0]
    cfg = FitConfig(members=2, epochs=2, batch_size=128, seed=0)
    suite = fit_suite(x, y, xv, yv, cfg, 1e-4, LightGBMSettings(n_trees=3), priors=("lift_slope",))
    bundle = suite.bundle
    assert bundle.prior is not None and bundle.prior.targets == ("CL",)
    # the learned targets are the standardised labels less the centred prior
    z = learned_targets(y, x, bundle.y_scaler, bundle.prior)
    np.testing.assert_allclose(z[:, cl], (y[:, cl] - bundle.prior.predict(x)[:, cl]) / bundle.y_scaler.std[cl]
                               - (bundle.y_scaler.mean[cl] - bundle.prior.centre[cl]) / bundle.y_scaler.std[cl],
                               atol=1e-12)
    # the y scaler stays the labels' own (s_train of the NRMSE and the floors)
    np.testing.assert_allclose(bundle.y_scaler.std, y.std(axis=0), rtol=1e-12)
    again = Bundle.from_table(bundle.to_table())
    for model in ("physics_ensemble", "compact_mlp", "ridge", "lightgbm"):
        np.testing.assert_array_equal(again.predict(xv, model), bundle.predict(xv, model))
    members = bundle.members(xv)
    np.testing.assert_array_equal(bundle.aero_members(xv)[:, :, 0], members[:, :, cl])
    no_prior = Bundle(bundle.x_scaler, bundle.y_scaler, bundle.ensemble, bundle.compact, bundle.ridge,
                      bundle.lightgbm)
    shift = bundle.prior.predict(xv)[:, cl] - bundle.prior.centre[cl]
    np.testing.assert_allclose(members[:, :, cl] - no_prior.members(xv)[:, :, cl], np.broadcast_to(shift, (2, 100)),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(members.std(axis=0), no_prior.members(xv).std(axis=0), rtol=1e-9, atol=1e-12)
    assert "prior" not in set(no_prior.to_table().column("model").to_pylist())


@pytest.mark.integration
def test_the_prior_carries_a_linear_trend_beyond_the_training_box():
    """Trained on short spans only, the CL prior + network extrapolates to long spans far
    better than the network alone: the lift slope's aspect-ratio trend is in the prior."""
    x = features(4000, 8)
    ar = x[:, FEATURE_COLUMNS.index("AR")]
    y = np.zeros((len(x), 16))
    cl = TARGET_COLUMNS.index("CL")
    y[:, cl] = basis(x, "CL") @ [0.95, -0.4, 0.0, 0.0]
    y[:, [j for j in range(16) if j != cl]] = np.random.default_rng(9).normal(size=(len(x), 15)) * 0.01
    inside, outside = ar < np.quantile(ar, 0.6), ar > np.quantile(ar, 0.9)
    train, val = np.flatnonzero(inside)[::2], np.flatnonzero(inside)[1::2]
    errors = {}
    for groups in ((), ("lift_slope",)):
        sx, sy = Standardizer.fit(x[train]), Standardizer.fit(y[train])
        prior = PhysicsPrior(groups).fit(x[train], y[train]) if groups else None
        fit = fit_networks(sx.transform(x[train]), learned_targets(y[train], x[train], sy, prior),
                           sx.transform(x[val]), learned_targets(y[val], x[val], sy, prior),
                           FitConfig(members=2, epochs=8, batch_size=256, seed=0))
        b = Bundle(sx, sy, fit.ensemble, fit.compact, None, [], prior=prior)
        pred = b.members(x[outside]).mean(axis=0)[:, cl]
        errors[groups] = np.sqrt(np.mean((pred - y[outside, cl]) ** 2)) / sy.std[cl]
    assert errors[("lift_slope",)] < 0.25 * errors[()], errors


def test_the_extra_groups_add_columns_to_a_base_basis_or_stand_alone_with_a_constant():
    from wingopt.surrogate.priors import CAMBER_BASES, EXTRA_BASES, TAIL_BASES, target_basis

    x = features(50, 11)
    k = quantities(x)
    f = dict(zip(FEATURE_COLUMNS, x.T))
    # the fin's lever arm about the root quarter chord enters as q c_r; its side force as q/V
    tail = TAIL_BASES["N_beta"](k)
    np.testing.assert_allclose(tail[0], f["q"] * f["c_r"], rtol=1e-14)
    np.testing.assert_allclose(TAIL_BASES["F_YV"](k)[0], f["q"] / f["V"] * np.radians(f["dihedral"]), rtol=1e-14)
    # the camber lift a alpha_0 in the induced drag: (a alpha + a alpha_0)^2 / (pi AR) expands
    # into the a cl_a / (pi AR) and a^2 / (pi AR) columns
    a = k["a"]
    np.testing.assert_allclose(CAMBER_BASES["CD"](k)[2], a**2 / (np.pi * f["AR"]), rtol=1e-14)
    np.testing.assert_allclose(CAMBER_BASES["CD"](k)[0], a * a * np.radians(f["alpha"]) / (np.pi * f["AR"]),
                               rtol=1e-12)
    # composition: base basis, then each extra group's columns in GROUPS order; alone: a constant first
    both = target_basis(k, "N_beta", ("dimensional", "tail"))
    assert len(both) == len(BASES["N_beta"](k)) + len(tail)
    np.testing.assert_array_equal(both[-len(tail)], tail[0])
    alone = target_basis(k, "N_beta", ("tail",))
    assert len(alone) == 1 + len(tail) and (alone[0] == 1).all()
    assert target_basis(k, "N_r", ("tail",)) == []  # not a tail target
    cm = target_basis(k, "Cm", ("lever_arm", "camber"))
    assert len(cm) == len(BASES["Cm"](k)) + len(CAMBER_BASES["Cm"](k))
    for g, bases in EXTRA_BASES.items():
        assert set(bases) == set(GROUPS[g]), g
    # a prior with only extra groups fits and predicts those targets only
    y = np.random.default_rng(12).normal(size=(len(x), 16))
    prior = PhysicsPrior(["tail"]).fit(x, y)
    assert set(prior.targets) == {"F_YV", "L_p", "N_beta"}
    assert prior.coefficients["N_beta"].shape == (1 + len(tail),)


@pytest.mark.integration
def test_residual_scaling_learns_each_correction_at_unit_scale_and_round_trips():
    """``train.prior_scaling = residual``: the prior targets' learned corrections have unit
    training sd, the others are the standardised labels unchanged; restoring a learned
    target gives the labels back; the bundle stores the scale and reloads bit for bit, and
    the member spread is the scaled correction's."""
    from wingopt.surrogate.settings import LightGBMSettings
    from wingopt.surrogate.suite import fit_suite

    x, xv = features(400, 13), features(100, 14)
    rng = np.random.default_rng(15)
    y, yv = rng.normal(size=(400, 16)), rng.normal(size=(100, 16))
    cl = TARGET_COLUMNS.index("CL")
    make = lambda xx, n: basis(xx, "CL", ("lift_slope",)) @ [1.0, -0.5, 0.01, 0.0] + 1e-3 * rng.normal(size=n)  # noqa: E731
    y[:, cl], yv[:, cl] = make(x, 400), make(xv, 100)
    cfg = FitConfig(members=2, epochs=2, batch_size=128, seed=0)
    suite = fit_suite(x, y, xv, yv, cfg, 1e-4, LightGBMSettings(n_trees=3), priors=("lift_slope",),
                      prior_scaling="residual")
    b = suite.bundle
    sy, prior = b.y_scaler, b.prior
    z = learned_targets(y, x, sy, prior)
    assert z[:, cl].std() == pytest.approx(1.0, rel=1e-9)
    others = [j for j in range(16) if j != cl]
    np.testing.assert_array_equal(prior.scale[others], 1.0)
    np.testing.assert_allclose(z[:, others], sy.transform(y)[:, others], rtol=0, atol=1e-12)
    # the CL correction is the noise: its sd is far below the labels' (1e-3 of a unit-order CL)
    assert prior.scale[cl] < 0.01
    np.testing.assert_allclose(prior.restore(z, x, sy.std), sy.transform(y), rtol=0, atol=1e-12)
    again = Bundle.from_table(b.to_table())
    np.testing.assert_array_equal(again.prior.scale, prior.scale)
    for model in ("physics_ensemble", "compact_mlp", "ridge", "lightgbm"):
        np.testing.assert_array_equal(again.predict(xv, model), b.predict(xv, model))
    label = Bundle(b.x_scaler, sy, b.ensemble, b.compact, b.ridge, b.lightgbm,
                   prior=PhysicsPrior(prior.groups, prior.coefficients, prior.centre))
    np.testing.assert_allclose(b.members(xv).std(axis=0)[:, cl], label.members(xv).std(axis=0)[:, cl] * prior.scale[cl],
                               rtol=1e-9)
    # without the setting the table holds no scale row (the first extended runs' tables)
    plain = fit_suite(x, y, xv, yv, cfg, 1e-4, LightGBMSettings(n_trees=3), priors=("lift_slope",)).bundle
    assert plain.prior.scale is None
    assert "scale" not in set(plain.to_table().column("tensor").to_pylist())


def test_a_damaged_prior_scale_row_is_refused(tmp_path):
    import pyarrow as pa

    from wingopt.surrogate.settings import LightGBMSettings
    from wingopt.surrogate.suite import fit_suite

    x, xv = features(200, 16), features(50, 17)
    rng = np.random.default_rng(18)
    y, yv = rng.normal(size=(200, 16)), rng.normal(size=(50, 16))
    b = fit_suite(x, y, xv, yv, FitConfig(members=2, epochs=1, batch_size=64, seed=0), 1e-4,
                  LightGBMSettings(n_trees=2), priors=("lift_slope",), prior_scaling="residual").bundle
    d = b.to_table().to_pydict()
    k = next(i for i, (m, n) in enumerate(zip(d["model"], d["tensor"])) if m == "prior" and n == "scale")
    d["shape"][k], d["values"][k] = [1], [0.5]
    with pytest.raises(ValueError, match="prior scale must be 16 positive finite values"):
        Bundle.from_table(pa.table(d, schema=b.to_table().schema))
