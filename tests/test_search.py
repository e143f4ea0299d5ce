"""The search's building blocks: trim bisection, decoded screens and objectives, the
Pareto mask and the choice of representatives (paper App. E)."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import brentq

from wingopt.conventions import BOUNDS, FEATURE_COLUMNS, TARGET_COLUMNS
from wingopt.conventions import GEOMETRY_COLUMNS
from wingopt.search.settings import SearchSettings
from wingopt.search.mission import Mission, features, sobol_geometries
from wingopt.search.pareto import nondominated, normalise, representatives, ties
from wingopt.search.robust import Directional, Limits, lift_error, magnitude_bound, objectives, screens
from wingopt.search.trim import bisect_trim

T = {t: j for j, t in enumerate(TARGET_COLUMNS)}


def brute_nondominated(J):
    n = len(J)
    keep = np.ones(n, bool)
    for i in range(n):
        for h in range(n):
            if h != i and np.all(J[h] <= J[i]) and np.any(J[h] < J[i]):
                keep[i] = False
                break
    return keep


# ------------------------------------------------------------------ Pareto mask

def test_pareto_mask_equals_the_definition_with_ties():
    rng = np.random.default_rng(0)
    J = rng.integers(0, 6, size=(300, 3)).astype(float)  # many exact ties and duplicates
    J[:40, 2] = 0.0  # J_dir = 0 for many designs
    mask = nondominated(J)
    assert np.array_equal(mask, brute_nondominated(J))
    front = J[mask]
    for i in range(len(J)):  # no kept point is dominated by any point
        if mask[i]:
            assert not np.any(np.all(J <= J[i], axis=1) & np.any(J < J[i], axis=1))
    assert len(front) > 1


def test_pareto_mask_is_invariant_to_row_order():
    rng = np.random.default_rng(1)
    J = np.vstack([rng.normal(size=(500, 3)), np.repeat(rng.normal(size=(5, 3)), 3, axis=0)])
    mask = nondominated(J)
    for seed in range(5):
        perm = np.random.default_rng(seed).permutation(len(J))
        assert np.array_equal(nondominated(J[perm]), mask[perm])
    assert np.array_equal(mask, brute_nondominated(J))


def test_pareto_mask_refuses_nan():
    with pytest.raises(ValueError, match="NaN"):
        nondominated(np.array([[1.0, np.nan, 0.0]]))


# ------------------------------------------------------------ representatives

def hand_front():
    """A hand-made front of eight designs: ids, (J_D, J_B, J_dir)."""
    ids = np.array([10, 11, 12, 13, 14, 15, 16, 17])
    J = np.array([
        [1.0, 9.0, 0.0],   # 10 min drag
        [9.0, 1.0, 0.0],   # 11 min bending (ties on J_dir = 0 with 10, 12, 13)
        [5.0, 5.0, 0.0],   # 12 knee
        [2.0, 6.0, 0.0],   # 13
        [6.0, 2.0, 0.5],   # 14
        [3.0, 3.0, 1.0],   # 15
        [8.0, 8.0, 0.2],   # 16 (12 dominates it: representatives take any set of designs)
        [4.0, 4.5, 0.8],   # 17
    ])
    return ids, J


def test_a_constant_objective_is_a_tie_with_no_minimum_design():
    ids, J = hand_front()
    J[:, 2] = 0.0  # J_dir constant on the front
    reps = dict(representatives(J, ids, k=6))
    assert not any("min_directional" in r for r in reps.values())  # nobody is named its minimum
    assert reps[10][0] == "min_drag" and reps[11][0] == "min_bending"
    t = ties(J)
    assert t[2] == {"at_minimum": 8, "tie": True, "constant": True}
    assert t[0] == {"at_minimum": 1, "tie": False, "constant": False}
    ids, J = hand_front()
    assert ties(J)[2] == {"at_minimum": 4, "tie": True, "constant": False}  # 10-13 share J_dir = 0: a partial tie


def test_normalisation_maps_each_objective_to_unit_range():
    ids, J = hand_front()
    Z = normalise(J)
    assert np.allclose(Z.min(axis=0), 0) and np.allclose(Z.max(axis=0), 1)
    assert np.array_equal(normalise(np.array([[1.0, 0.0], [2.0, 0.0]]))[:, 1], [0.0, 0.0])  # constant -> 0


def test_minima_knee_and_farthest_points_on_a_hand_made_front():
    ids, J = hand_front()
    reps = representatives(J, ids, k=6)
    got = [i for i, _ in reps]
    roles = dict(reps)
    assert roles[10] == ["min_drag"] and roles[11] == ["min_bending"]
    # J_dir = 0 for 10, 11, 12, 13: the tie goes to the smallest (J_D, J_B) distance to the ideal
    Z = normalise(J)
    tied = [0, 1, 2, 3]
    best = tied[int(np.argmin(np.linalg.norm(Z[tied, :2], axis=1)))]
    assert roles[int(ids[best])][0] == "min_directional"
    knee = int(ids[np.argmin(np.linalg.norm(Z, axis=1))])
    assert "knee" in roles[knee]
    # farthest-point sampling, recomputed by hand
    chosen = list(dict.fromkeys([10, 11, int(ids[best]), knee]))
    pos = {int(i): r for r, i in enumerate(ids)}
    while len(chosen) < 6:
        d = [min(np.linalg.norm(Z[pos[i]] - Z[pos[c]]) for c in chosen) if i not in chosen else -1 for i in ids]
        chosen.append(int(ids[int(np.argmax(d))]))
    assert got == chosen
    assert all(r == ["diverse"] for i, r in reps[len(dict.fromkeys([10, 11, int(ids[best]), knee])):])


def test_representatives_do_not_depend_on_row_order_and_break_ties_by_id():
    ids, J = hand_front()
    ref = representatives(J, ids, k=8)
    for seed in range(4):
        perm = np.random.default_rng(seed).permutation(len(ids))
        assert representatives(J[perm], ids[perm], k=8) == ref
    # two identical designs (ids 3 and 14): the smaller id is chosen first; its twin is
    # then at distance zero, so it comes last
    J2 = np.vstack([J, J[4]])
    ids2 = np.append(ids, 3)
    got = [i for i, _ in representatives(J2, ids2, k=9)]
    assert len(set(got)) == 9 and got.index(3) < got.index(14) and got[-1] == 14
    assert [i for i, _ in representatives(np.array([[1.0, 1, 0], [1.0, 1, 0]]), np.array([7, 5]), k=1)] == [5]


def test_a_small_front_is_frozen_whole_and_bad_ids_are_refused():
    ids, J = hand_front()
    assert sorted(i for i, _ in representatives(J[:3], ids[:3], k=20)) == [10, 11, 12]
    with pytest.raises(ValueError, match="distinct id"):
        representatives(J, np.zeros(len(J), int))


# ------------------------------------------------------------------------ trim

def test_trim_bisection_matches_brentq_on_the_same_function():
    rng = np.random.default_rng(3)
    n = 200
    a, b, c = rng.uniform(0.05, 0.12, n), rng.uniform(-0.1, 0.3, n), rng.uniform(-2e-3, 2e-3, n)
    qS = rng.uniform(5e3, 2e4, n)
    lift = lambda alpha, rows: (a[rows] * alpha + b[rows] + c[rows] * alpha**2) * qS[rows]  # noqa: E731
    W = 5886.0
    alpha, ok = bisect_trim(lift, n, -2.5, 7.5, W, steps=15)
    tol = 10.0 / 2**16
    for i in range(n):
        f = lambda x: lift(np.array([x]), np.array([i]))[0] - W  # noqa: E731
        if f(-2.5) * f(7.5) <= 0:
            assert ok[i]
            assert abs(alpha[i] - brentq(f, -2.5, 7.5, xtol=1e-12)) <= tol
        else:
            assert not ok[i] and np.isnan(alpha[i])
    assert ok.sum() > 20 and (~ok).sum() > 5


def test_trim_bisection_on_the_trained_surrogate_matches_brentq(smoke):
    """Against brentq on the same ensemble-mean lift of the smoke study's model."""
    import pyarrow.parquet as pq

    from wingopt.search.screening import Surrogate
    from wingopt.surrogate.bundle import Bundle

    bundle = Bundle.from_table(pq.read_table(smoke / "artifacts" / "train" / "model.parquet"))
    G = sobol_geometries(5, seed=1)
    sur = Surrogate(bundle, G, (38.0, 45.0, 52.0))
    n = len(sur.V)
    alpha, ok = bisect_trim(sur.mean_lift, n, -2.5, 7.5, 5886.0, 15)
    assert ok.sum() >= 10
    for i in np.flatnonzero(ok)[:12]:
        f = lambda x: sur.mean_lift(np.array([x]), np.array([i]))[0] - 5886.0  # noqa: E731
        assert abs(alpha[i] - brentq(f, -2.5, 7.5, xtol=1e-10)) <= 10.0 / 2**16 + 1e-9


def test_trim_refuses_non_finite_lift():
    with pytest.raises(ValueError, match="non-finite"):
        bisect_trim(lambda a, r: np.full(len(r), np.nan), 3, -2.5, 7.5, 1.0)


# --------------------------------------------------------- mission, features

def test_sobol_geometries_are_seeded_and_in_the_frozen_box():
    G = sobol_geometries(10, seed=5)
    assert G.shape == (1024, 6)
    for j, c in enumerate(GEOMETRY_COLUMNS):
        lo, hi = BOUNDS[c]
        assert G[:, j].min() >= lo and G[:, j].max() <= hi
        assert G[:, j].max() - G[:, j].min() > 0.99 * (hi - lo)
    assert np.array_equal(G, sobol_geometries(10, seed=5))
    assert not np.array_equal(G, sobol_geometries(10, seed=6))


def test_features_by_hand():
    """c_r = 1 m, b = 5 m, taper 0.5: S = b c_r (1 + taper) = 7.5 m^2, AR = (2b)^2 / S = 13.33,
    mac = 2/3 (1 + 0.5 + 0.25) / 1.5 = 0.7778 m; q = rho V^2 / 2 at 45 m/s, rho(1200 m) = 1.08996."""
    G = np.array([[1.0, 2.0, 5.0, 1.5, 0.5, 3.0]])
    x = features(G, np.array([3.0]), np.array([45.0]))[0]
    col = dict(zip(FEATURE_COLUMNS, x))
    assert col["S"] == pytest.approx(7.5) and col["AR"] == pytest.approx(100 / 7.5)
    assert col["mac"] == pytest.approx(7 / 9) and col["q"] == pytest.approx(0.5 * 1.089960964052 * 45**2)
    assert (col["c_r"], col["sweep"], col["b"], col["twist"], col["taper"], col["dihedral"]) == tuple(G[0])
    assert (col["alpha"], col["V"]) == (3.0, 45.0)


def test_features_match_what_the_solver_reports_for_the_same_wings():
    """The search's derived features S, AR, mac, q are the solver's own outputs for the same
    cases (an independent path: the lattice's reference geometry, not ``derived_features``)."""
    import pyarrow as pa

    from wingopt.conventions import INPUT_COLUMNS
    from wingopt.search.mission import solver_inputs
    from wingopt.solver import LatticeSettings, SolverConfig, solve

    G = sobol_geometries(4, seed=0)[:6]
    alpha, V = np.linspace(-1.0, 6.0, 6), np.linspace(38.0, 52.0, 6)
    x = features(G, alpha, V)
    raw = solver_inputs(G, alpha, V)
    solved = solve(pa.table({c: raw[:, j] for j, c in enumerate(INPUT_COLUMNS)}),
                   config=SolverConfig(lattice=LatticeSettings(n_chord=2, n_span=4)))
    for c in ("S", "AR", "mac", "q"):
        assert np.allclose(x[:, FEATURE_COLUMNS.index(c)], solved.column(c).to_numpy(), rtol=1e-12, atol=0), c
    for j, c in enumerate(INPUT_COLUMNS):
        assert np.array_equal(x[:, FEATURE_COLUMNS.index(c)], raw[:, j]), c


@pytest.mark.parametrize("kw, msg", [({"speeds": (38.0, 45.0), "speed_weights": (1.0,)}, "one weight"),
                                     ({"speed_weights": (0.5, 0.5, 0.5)}, "sum to 1"),
                                     ({"speeds": (30.0, 45.0, 52.0)}, "trained range of V"),
                                     ({"alpha_range": (5.0, -1.0)}, "alpha range")])
def test_bad_missions_are_refused(kw, msg):
    good = Mission.from_settings(SearchSettings())
    with pytest.raises(ValueError, match=msg):
        dataclasses.replace(good, **kw)


def test_the_mission_is_the_settings_and_has_no_defaults_of_its_own():
    s = SearchSettings(weight=6000.0, speeds=[40.0, 50.0], speed_weights=[0.4, 0.6], alpha_range=[-1.0, 6.0])
    assert Mission.from_settings(s) == Mission(6000.0, (40.0, 50.0), (0.4, 0.6), (-1.0, 6.0))
    with pytest.raises(TypeError):
        Mission()  # every default lives in SearchSettings


def test_importing_the_mission_does_not_import_scipy_stats():
    import subprocess
    import sys

    code = "import sys, wingopt.search.mission; print('scipy.stats' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


# ------------------------------------------------- screens and objectives

def one_point(**vals):
    y = np.zeros((1, 1, 16))
    for k, v in vals.items():
        y[0, 0, T[k]] = v
    return y


def test_screens_follow_the_stated_formulas():
    qS = np.array([[1000.0]])
    lim = Limits(weight=5886.0, lift_tolerance=0.05, shear=0.4, twist=0.1, support=1.5)
    base = dict(Cm_alpha=-1.0, Cl_p=-0.5, Cm_q=-3.0, C_shear=0.2, C_twist=0.05)
    lo = one_point(CL=5.7, **base)
    hi = one_point(CL=6.1, **base)
    s = screens(lo, hi, np.array([[1.0]]), qS, lim, [True])
    assert all(bool(s[k][0]) for k in ("lift", "signs", "support", "shear", "twist", "all"))
    assert lift_error(lo, hi, qS, 5886.0)[0, 0] == pytest.approx(max(abs(5700 - 5886), abs(6100 - 5886)) / 5886)
    hi2 = one_point(CL=6.2, **{**base, "Cm_q": 0.0})  # 6200 N is 5.3% high; Cm_q upper bound not negative
    s = screens(lo, hi2, np.array([[1.6]]), qS, lim, [True])
    assert not s["lift"][0] and not s["signs"][0] and not s["support"][0] and not s["all"][0]
    # a sign-changing load: the magnitude bound is the larger end (paper Eq. C6)
    lo3, hi3 = one_point(CL=5.9, **{**base, "C_shear": -0.45}), one_point(CL=5.9, **base)
    assert magnitude_bound(-0.45, 0.2) == 0.45
    assert not screens(lo3, hi3, np.array([[1.0]]), qS, lim, [True])["shear"][0]
    # untrimmable geometries pass nothing; no support limit passes any d20
    assert not screens(lo, hi, np.array([[1.0]]), qS, lim, [False])["lift"][0]
    free = Limits(5886.0, 0.05, 0.4, 0.1, None)
    assert screens(lo, hi, np.array([[99.0]]), qS, free, [True])["support"][0]


def test_objectives_follow_the_stated_formulas():
    qS = np.array([[1000.0, 1200.0, 1500.0]])
    lo, hi = np.zeros((1, 3, 16)), np.zeros((1, 3, 16))
    hi[0, :, T["CD"]] = [0.02, 0.018, 0.017]
    lo[0, :, T["C_bend"]], hi[0, :, T["C_bend"]] = [-0.09, 0.01, 0.02], [0.05, 0.06, 0.05]
    lo[0, :, T["N_beta"]], hi[0, :, T["N_r"]] = [-10.0, 5.0, 1.0], [-1.0, 3.0, -2.0]
    paper = Directional(100.0, 20.0, 0.0, 0.0)  # tau = 0: paper Eq. E9, max(0, -N_beta^L/s, N_r^U/s)
    J = objectives(lo, hi, qS, qS * 16.0, (0.25, 0.5, 0.25), paper)  # 2b = 16 m
    assert J[0, 0] == pytest.approx(0.25 * 20 + 0.5 * 21.6 + 0.25 * 25.5)
    assert J[0, 1] == pytest.approx(max(1000 * 16 * 0.09, 1200 * 16 * 0.06, 1500 * 16 * 0.05))
    assert J[0, 2] == pytest.approx(max(10.0 / 100.0, 3.0 / 20.0))  # speed 1: N_beta^L = -10; speed 2: N_r^U = 3
    # margins tau_beta = 0.2, tau_r = 0.5: per speed max(0, 0.2 - N_beta^L/100, 0.5 + N_r^U/20)
    margin = Directional(100.0, 20.0, 0.2, 0.5)
    by_speed = [max(0.0, 0.2 + 0.1, 0.5 - 0.05), max(0.0, 0.2 - 0.05, 0.5 + 0.15), max(0.0, 0.2 - 0.01, 0.5 - 0.1)]
    assert objectives(lo, hi, qS, qS * 16.0, (0.25, 0.5, 0.25), margin)[0, 2] == pytest.approx(max(by_speed))
    lo[0, :, T["N_beta"]], hi[0, :, T["N_r"]] = 1.0, -1.0  # every sign certified: no deficit at tau = 0
    assert objectives(lo, hi, qS, qS * 16.0, (0.25, 0.5, 0.25), paper)[0, 2] == 0.0
    # ... but short of the margins: max(0.2 - 0.01, 0.5 - 0.05) = 0.45
    assert objectives(lo, hi, qS, qS * 16.0, (0.25, 0.5, 0.25), margin)[0, 2] == pytest.approx(0.45)
    lo[0, :, T["N_beta"]], hi[0, :, T["N_r"]] = 20.0, -10.0  # both margins met with room: 0
    assert objectives(lo, hi, qS, qS * 16.0, (0.25, 0.5, 0.25), margin)[0, 2] == 0.0


def test_directional_margins_at_training_shares():
    from wingopt.search.screening import directional_margins

    rng = np.random.default_rng(3)
    n = 4000
    y = np.zeros((n, 16))
    y[:, T["N_beta"]], y[:, T["N_r"]] = rng.uniform(100, 500, n), rng.uniform(-90, -10, n)
    x = np.ones((n, len(FEATURE_COLUMNS)))
    x[:, FEATURE_COLUMNS.index("b")] = 5.0
    d = directional_margins(y, x, SearchSettings(), 300.0, 50.0)
    # 24.63% of the rows reach the required N_beta, 73.66% stay below the required N_r
    assert d["train_share_beta"] == pytest.approx(0.2463, abs=1e-3)
    assert d["train_share_r"] == pytest.approx(0.7366, abs=1e-3)
    assert d["tau_beta"] * 300.0 == pytest.approx(np.quantile(y[:, T["N_beta"]], 1 - 0.2463))
    assert -d["tau_r"] * 50.0 == pytest.approx(np.quantile(y[:, T["N_r"]], 0.7366))
    assert d["train_share_beta_sign"] == 1.0 and d["train_share_both_sign"] == 1.0
    # coefficient forms: q = S = V = 1, B = 10 m: Cn_beta = N_beta / 10, Cn_r = N_r 2 / 100
    assert d["train_cn_beta_median"] == pytest.approx(np.median(y[:, T["N_beta"]]) / 10.0)
    assert d["train_cn_r_median"] == pytest.approx(np.median(y[:, T["N_r"]]) * 2.0 / 100.0)
    fixed = directional_margins(y, x, SearchSettings(directional_margin="fixed"), 300.0, 50.0)
    assert (fixed["tau_beta"], fixed["tau_r"]) == (0.0, 0.0) and fixed["train_share_both"] == 1.0


# ------------------------------------------- screening (no workspace, fake surrogate)

class LinearLift:
    """A stand-in ensemble: every member's C_L = 0.1 alpha + 0.2 (+ 0.01 per member)."""

    def aero_members(self, x):
        alpha = x[:, FEATURE_COLUMNS.index("alpha")]
        y = np.zeros((3, len(x), 9))
        y[:, :, 0] = 0.1 * alpha + 0.2 + 0.01 * np.arange(3)[:, None]
        return y


def test_surrogate_points_and_mean_lift_by_hand():
    from wingopt.search.screening import Surrogate

    G = np.array([[1.0, 2.0, 5.0, 1.0, 0.5, 3.0]])  # c_r, sweep, b, twist, taper, dihedral
    sur = Surrogate(LinearLift(), G, (40.0, 50.0))
    q = 0.5 * 1.089960964052 * np.array([40.0, 50.0]) ** 2  # rho at 1200 m
    assert np.allclose(sur.qS, q * 5.0 * 1.0 * 1.5)  # S = b c_r (1 + taper) = 7.5 m^2
    x = sur.x(np.array([3.0, 4.0]))
    assert x[:, FEATURE_COLUMNS.index("alpha")].tolist() == [3.0, 4.0]
    assert x[:, FEATURE_COLUMNS.index("V")].tolist() == [40.0, 50.0]
    assert np.allclose(sur.mean_lift(np.array([4.0]), np.array([1])), (0.4 + 0.2 + 0.01) * sur.qS[1])
    assert sur.calls == 1


def _points(mu, reach, d20, qS, b=5.0):
    from wingopt.search.screening import OperatingPoints

    n, K = mu.shape[:2]
    G = np.tile([1.0, 2.0, b, 1.0, 0.5, 3.0], (n, 1))
    return OperatingPoints(G, np.tile([38.0, 52.0][:K], n), np.zeros(n * K), np.asarray(reach).ravel(),
                           mu.reshape(n * K, -1), np.zeros_like(mu.reshape(n * K, -1)), np.asarray(d20).ravel(),
                           np.asarray(qS, float).ravel(), 2 * b * np.asarray(qS, float).ravel())


def test_one_certificate_screens_objectives_and_front_by_hand():
    """Mean-only bounds (zero width) on three geometries at two speeds, qS = 1000 N."""
    mission = Mission(1000.0, (38.0, 52.0), (0.5, 0.5), (-2.5, 7.5))
    mu = np.zeros((3, 2, 16))
    mu[..., T["CL"]] = 1.0  # L = W at every point
    mu[..., T["Cm_alpha"]] = mu[..., T["Cl_p"]] = mu[..., T["Cm_q"]] = -1.0
    mu[..., T["CD"]] = [[0.02, 0.02], [0.01, 0.03], [0.03, 0.03]]
    mu[..., T["C_bend"]] = [[0.01, -0.02], [0.01, 0.01], [0.01, 0.01]]
    mu[..., T["N_beta"]] = 1.0
    mu[..., T["N_r"]] = -1.0
    ops = _points(mu, [True] * 6, [1.0] * 6, [1000.0] * 6)
    lim = Limits(1000.0, 0.05, 0.4, 0.1, 1.5)
    scr = ops.screen(None, "mean", None, lim, mission, {"s_n_beta": 1.0, "s_n_r": 1.0, "tau_beta": 0.0, "tau_r": 0.0})
    assert scr.passed["all"].all()
    # J_D = 0.5 (20 + 20), 0.5 (10 + 30), 0.5 (30 + 30) N; J_B = max_k qS 2b |C_bend| with 2b = 10 m
    assert np.allclose(scr.J, [[20.0, 200.0, 0.0], [20.0, 100.0, 0.0], [30.0, 100.0, 0.0]])
    assert scr.front.tolist() == [False, True, False]  # geometry 1 dominates both others
    # an untrimmed geometry passes nothing and has no objectives
    ops = _points(mu, [True, True, True, False, True, True], [1.0] * 6, [1000.0] * 6)
    scr = ops.screen(None, "mean", None, lim, mission, {"s_n_beta": 1.0, "s_n_r": 1.0, "tau_beta": 0.0, "tau_r": 0.0})
    assert scr.passed["all"].tolist() == [True, False, True] and np.isnan(scr.J[1]).all()
    assert scr.front.tolist() == [True, False, True]  # (20 N, 200 N m) and (30 N, 100 N m) trade
    err = ops.lift_error(scr, 1000.0)
    assert np.isnan(err[1, 1]) and np.allclose(err[0], 0.0)


def test_training_scales_and_base_limits_by_hand():
    from types import SimpleNamespace

    from wingopt.search.screening import base_limits, training_scales

    y = np.zeros((101, 16))
    y[:, T["C_shear"]] = -np.arange(101.0)  # |C_shear| = 0..100: the p-th percentile is p
    y[:, T["C_twist"]] = np.arange(101.0) / 100
    y[:, T["N_beta"]], y[:, T["N_r"]] = -3.0, np.r_[np.ones(50), 2 * np.ones(51)]
    s = training_scales(y, [90.0, 95.0])
    assert s["load_limits"] == {"q90": {"shear": 90.0, "twist": 0.9}, "q95": {"shear": 95.0, "twist": 0.95}}
    assert s["s_n_beta"] == 3.0 and s["s_n_r"] == 2.0
    ci = SimpleNamespace(support_percentiles=(50.0, 95.0), support_thresholds_=np.array([1.0, 1.7]))
    lim = base_limits(SearchSettings(), ci, s)
    assert lim == Limits(5886.0, 0.05, 95.0, 0.95, 1.7)
    with pytest.raises(ValueError, match="support percentiles"):
        base_limits(SearchSettings(support_percentile=80.0), ci, s)


def test_the_sensitivity_scenarios_of_table_f3():
    from types import SimpleNamespace

    from wingopt.search.screening import scenarios

    base = Limits(5886.0, 0.05, 0.4, 0.1, 1.5)
    scales = {"load_limits": {"q90": {"shear": 0.3, "twist": 0.08}, "q95": {"shear": 0.4, "twist": 0.1},
                              "q99": {"shear": 0.5, "twist": 0.2}}}
    cases = {c[0]: c[1:] for c in scenarios(SimpleNamespace(levels=(0.9, 0.95)), SearchSettings(), base, scales)}
    assert list(cases) == ["mean_only", "directional_margin_0", "global_joint_90", "global_joint_95",
                           "no_support_limit", "lift_tolerance_3",
                           "lift_tolerance_5", "lift_tolerance_7", "load_q90", "load_q95", "load_q99"]
    assert cases["mean_only"] == ("mean", None, base) and cases["global_joint_90"] == ("global_joint", 0.9, base)
    assert cases["no_support_limit"][2].support is None
    assert cases["lift_tolerance_3"][2].lift_tolerance == 0.03
    assert (cases["load_q99"][2].shear, cases["load_q99"][2].twist) == (0.5, 0.2)


def test_the_search_certificate_is_validated_on_read():
    from wingopt.search.certificate import SearchCertificate

    good = {"method": "global_joint", "level": 0.95,
            "limits": {"weight": 5886.0, "lift_tolerance": 0.05, "shear": 0.4, "twist": 0.1, "support": None},
            "scales": {"s_n_beta": 10.0, "s_n_r": 2.0, "tau_beta": 0.5, "tau_r": 0.25},
            "mission": {"weight": 5886.0, "speeds": [38.0, 45.0], "speed_weights": [0.5, 0.5],
                        "alpha_range": [-2.5, 7.5], "bisection_steps": 15}}
    cert = SearchCertificate.read(good)
    assert cert.n_speeds == 2 and cert.limits.limits() == Limits(5886.0, 0.05, 0.4, 0.1, None)
    assert cert.record() == good  # round trip (the stored form: no density_ratio without weighted_joint)
    for bad, msg in (({**good, "method": "raw"}, "method"),
                     ({k: v for k, v in good.items() if k != "scales"}, "scales"),
                     ({**good, "mission": {**good["mission"], "speed_weights": [0.6, 0.6]}}, "sum to 1")):
        with pytest.raises(ValueError, match=msg):
            SearchCertificate.read(bad)
