"""The search's numerics between the trim and the tables (paper §3.10, App. E, App. G Table G3).

* ``Surrogate`` -- the ensemble at the operating points ``(geometry, alpha, V)`` of the
  search, flattened geometry-major (point ``i * K + k`` is geometry ``i`` at speed ``k``);
* ``training_scales`` -- load limits and directional scales from the training labels;
* ``OperatingPoints`` -- the trimmed points with the ensemble mean, spread and support
  score: the bounds of any interval method, and ``screen``, the screens, objectives and
  nondominated front of one certificate;
* ``scenarios`` -- the sensitivity scenarios of paper Table G3;
* ``candidates_table``, ``points_table``, ``front_table``, ``search_metrics`` -- the
  search's artifacts.

Arrays are ``[n, K, 16]`` per geometry, speed and target (``TARGET_COLUMNS``) or flat
``[n * K]`` per operating point; ``qS`` [N] is dynamic pressure times wing area.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from wingopt.calibration.conformal import ConformalIntervals
from wingopt.conventions import AERO_TARGETS, FEATURE_COLUMNS, GEOMETRY_COLUMNS, TARGET_COLUMNS, decoding_factors, \
    level_key
from wingopt.search.mission import Mission, features
from wingopt.search.pareto import nondominated
from wingopt.search.robust import OBJECTIVES, SCREENS, Directional, Limits, lift_error, objectives, screens

#: The directional record of the certificate and the metrics (``robust.Directional``).
DIRECTIONAL_KEYS = ("s_n_beta", "s_n_r", "tau_beta", "tau_r")
#: Identifier column of every search and freeze table keyed by geometry.
CANDIDATE = "candidate_id"

_CL = AERO_TARGETS.index("CL")
_ALPHA = FEATURE_COLUMNS.index("alpha")
_N_TARGETS = len(TARGET_COLUMNS)
_NB, _NR = TARGET_COLUMNS.index("N_beta"), TARGET_COLUMNS.index("N_r")


def point_factors(x: np.ndarray) -> dict[str, np.ndarray]:
    """``decoding_factors`` (``qS`` [N], ``qSB``, ``qSc`` [N m]) of feature rows ``x[m, 12]``."""
    col = {c: x[:, FEATURE_COLUMNS.index(c)] for c in ("q", "S", "b", "mac")}
    return decoding_factors(col["q"], col["S"], col["b"], col["mac"])


class Surrogate:
    """The ensemble at operating points ``(geometry, alpha, V)``, flattened geometry-major.

    Parameters
    ----------
    bundle : Bundle
        The trained ensemble (``train.model``).
    geometry : ndarray [n, 6]
        Geometries in ``GEOMETRY_COLUMNS`` order.
    speeds : sequence of float [K]
        Flight speeds [m/s].
    """

    def __init__(self, bundle, geometry: np.ndarray, speeds):
        self.bundle = bundle
        self.K = len(speeds)
        self.g = np.repeat(geometry, self.K, axis=0)
        self.V = np.tile(np.asarray(speeds, float), len(geometry))
        self.x0 = features(self.g, np.zeros(len(self.g)), self.V)
        self.factors = point_factors(self.x0)  # S, AR, mac, q do not depend on alpha
        self.qS = self.factors["qS"]
        self.calls = 0

    def x(self, alpha: np.ndarray, rows=slice(None)) -> np.ndarray:
        """Features ``[m, 12]`` of the points ``rows`` at the angles ``alpha[m]`` [deg]."""
        x = self.x0[rows].copy()
        x[:, _ALPHA] = alpha
        return x

    def mean_lift(self, alpha: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Ensemble-mean lift ``C_L qS`` [N] of the points ``rows`` (the aero head only)."""
        self.calls += 1
        return self.bundle.aero_members(self.x(alpha, rows))[:, :, _CL].mean(axis=0) * self.qS[rows]


def training_scales(y_train: np.ndarray, percentiles) -> dict:
    """Load limits and directional scales of the training labels ``y_train[n, 16]``.

    Returns ``{"load_limits": {"q<p>": {"shear", "twist"}}, "s_n_beta", "s_n_r"}``: the
    percentiles ``p`` of ``|C_shear|`` and ``|C_twist|`` [-], and the medians of
    ``|N_beta|`` [N m/rad] and ``|N_r|`` [N m s/rad].
    """
    col = {t: np.abs(y_train[:, j]) for j, t in enumerate(TARGET_COLUMNS)}
    return {
        "load_limits": {f"q{q:g}": {"shear": float(np.percentile(col["C_shear"], q)),
                                    "twist": float(np.percentile(col["C_twist"], q))} for q in percentiles},
        "s_n_beta": float(np.median(col["N_beta"])), "s_n_r": float(np.median(col["N_r"])),
    }


def directional_coefficients(n_beta, n_r, q, S, b, V) -> tuple[np.ndarray, np.ndarray]:
    """``Cn_beta = N_beta / (q S B)`` and ``Cn_r = N_r 2V / (q S B^2)``, ``B = 2b`` the full
    span (paper Eq. A2 and A5; ``wingopt.solver.vlm``)."""
    B = 2.0 * np.asarray(b, float)
    qS = np.asarray(q, float) * np.asarray(S, float)
    return np.asarray(n_beta) / (qS * B), np.asarray(n_r) * 2.0 * np.asarray(V, float) / (qS * B * B)


def directional_margins(y_train: np.ndarray, x_train: np.ndarray, search, s_n_beta: float, s_n_r: float) -> dict:
    """The declared margins ``tau_beta``, ``tau_r`` [-] of ``J_dir`` and what they mean on the
    training labels ``y_train[n, 16]`` (features ``x_train[n, 12]``).

    ``search.directional_margin = "training_share"``: ``tau_beta s_Nbeta`` is the training
    ``1 - directional_share_beta`` quantile of ``N_beta`` and ``-tau_r s_Nr`` the
    ``directional_share_r`` quantile of ``N_r``; ``"fixed"``: ``directional_tau_*``. The
    record holds the required ``N_beta``, ``N_r`` and the training shares that meet them
    (alone and both), the shares with the bare signs (``tau = 0``), and the coefficient
    forms ``Cn_beta``, ``Cn_r`` of the training rows at the same shares."""
    nb, nr = y_train[:, _NB], y_train[:, _NR]
    if search.directional_margin == "training_share":
        nb_req = float(np.quantile(nb, 1.0 - search.directional_share_beta))
        nr_req = float(np.quantile(nr, search.directional_share_r))
    else:
        nb_req, nr_req = search.directional_tau_beta * s_n_beta, -search.directional_tau_r * s_n_r
    col = {c: x_train[:, FEATURE_COLUMNS.index(c)] for c in ("q", "S", "b", "V")}
    cnb, cnr = directional_coefficients(nb, nr, col["q"], col["S"], col["b"], col["V"])
    ok_b, ok_r = nb >= nb_req, nr <= nr_req
    return {
        "margin": search.directional_margin, "tau_beta": nb_req / s_n_beta, "tau_r": -nr_req / s_n_r,
        "n_beta_required": nb_req, "n_r_required": nr_req,
        "train_share_beta": float(ok_b.mean()), "train_share_r": float(ok_r.mean()),
        "train_share_both": float((ok_b & ok_r).mean()),
        "train_share_beta_sign": float((nb > 0).mean()), "train_share_r_sign": float((nr < 0).mean()),
        "train_share_both_sign": float(((nb > 0) & (nr < 0)).mean()),
        "train_cn_beta_at_share": float(np.quantile(cnb, 1.0 - float(ok_b.mean()))),
        "train_cn_r_at_share": float(np.quantile(cnr, float(ok_r.mean()))),
        "train_cn_beta_median": float(np.median(cnb)), "train_cn_r_median": float(np.median(cnr)),
    }


def load_percentiles(search) -> list[float]:
    """Every training load percentile a search needs (its own and the sensitivity ones)."""
    return sorted({search.load_percentile, *search.sensitivity_load_percentiles})


def base_limits(search, ci: ConformalIntervals, scales: dict) -> Limits:
    """The certificate's hard-constraint thresholds: ``search``'s weight and lift tolerance,
    the training load limits at ``search.load_percentile`` and the calibrated support
    limit at ``search.support_percentile`` (``ValueError`` if that one was not calibrated)."""
    if search.support_percentile not in ci.support_percentiles:
        raise ValueError(f"search.support_percentile {search.support_percentile} is not one of the calibrated "
                         f"support percentiles {list(ci.support_percentiles)}")
    lim = scales["load_limits"][f"q{search.load_percentile:g}"]
    support = float(ci.support_thresholds_[list(ci.support_percentiles).index(search.support_percentile)])
    return Limits(float(search.weight), search.lift_tolerance, lim["shear"], lim["twist"], support)


@dataclass(frozen=True)
class Screening:
    """One certificate's decisions: bounds ``lo, hi[n, K, 16]``, pass masks ``passed[s][n]``
    (``SCREENS`` and ``all``), objectives ``J[n, 3]`` (NaN where untrimmed) and the
    nondominated front of the feasible geometries ``front[n]``."""

    lo: np.ndarray
    hi: np.ndarray
    passed: dict
    J: np.ndarray
    front: np.ndarray


@dataclass(frozen=True)
class OperatingPoints:
    """The search's points after trim: geometries ``G[n, 6]``, speeds ``V[n K]`` [m/s],
    trim angles ``alpha[n K]`` [deg] (NaN where unreachable), ``reach[n K]``, ensemble
    mean and spread ``mu, sigma[n K, 16]``, support score ``d20[n K]``, and the decoding
    factors ``qS[n K]`` [N] and ``qSB[n K]`` (``qS 2b``) [N m]."""

    G: np.ndarray
    V: np.ndarray
    alpha: np.ndarray
    reach: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray
    d20: np.ndarray
    qS: np.ndarray
    qSB: np.ndarray

    @classmethod
    def evaluate(cls, sur: Surrogate, alpha, reach, alpha_floor: float, support, workers: int = 1) -> "OperatingPoints":
        """Mean, spread and support score (a fitted ``SupportScore``) at the trim angles; an
        untrimmed point is evaluated at ``alpha_floor`` [deg] only to keep the arrays whole."""
        x = sur.x(np.where(reach, alpha, alpha_floor))
        mu, sigma = sur.bundle.ensemble_mean_sigma(x)
        return cls(sur.g[::sur.K], sur.V, alpha, reach, mu, sigma, support.score(x, workers=workers), sur.qS,
                   sur.factors["qSB"])

    @property
    def n(self) -> int:
        return len(self.G)

    @property
    def K(self) -> int:
        return len(self.V) // len(self.G)

    @property
    def trimmed(self) -> np.ndarray:
        """Geometries trimmed at every speed ``[n]``."""
        return self.reach.reshape(self.n, self.K).all(axis=1)

    @property
    def span(self) -> np.ndarray:
        """Full span ``2b`` [m] per geometry ``[n]``."""
        return 2.0 * self.G[:, GEOMETRY_COLUMNS.index("b")]

    def bounds(self, ci: ConformalIntervals, method: str, level: float | None) -> tuple[np.ndarray, np.ndarray]:
        """``lo, hi[n, K, 16]`` of an interval method (``mean``: the mean itself)."""
        shape = (self.n, self.K, _N_TARGETS)
        if method == "mean":
            return self.mu.reshape(shape), self.mu.reshape(shape)
        lo, hi = ci.predict_interval(self.mu, self.sigma, method, level, support=self.d20)
        return lo.reshape(shape), hi.reshape(shape)

    def screen(self, ci: ConformalIntervals, method: str, level, limits: Limits, mission: Mission,
               scales: dict) -> Screening:
        """Screens, objectives and front of one certificate (paper Eq. E2-E9)."""
        lo, hi = self.bounds(ci, method, level)
        qS, trimmed = self.qS.reshape(self.n, self.K), self.trimmed
        passed = screens(lo, hi, self.d20.reshape(self.n, self.K), qS, limits, trimmed)
        # a geometry the certificate cannot certify (an infinite bound; the shift-aware methods'
        # weighted_joint) fails it, whatever the screens made of the infinite bound
        passed["all"] = passed["all"] & np.isfinite(lo).all(axis=(1, 2)) & np.isfinite(hi).all(axis=(1, 2))
        J = objectives(lo, hi, qS, self.qSB.reshape(self.n, self.K), mission.speed_weights, Directional.of(scales))
        J[~trimmed] = np.nan
        front = np.zeros(self.n, bool)
        front[passed["all"]] = nondominated(J[passed["all"]])
        return Screening(lo, hi, passed, J, front)

    def lift_error(self, scr: Screening, weight: float) -> np.ndarray:
        """Worst relative lift mismatch ``[n, K]`` of the certificate; NaN where untrimmed."""
        err = lift_error(scr.lo, scr.hi, self.qS.reshape(self.n, self.K), weight)
        err[~self.reach.reshape(self.n, self.K)] = np.nan
        return err


Scenario = tuple[str, str, float | None, Limits]
#: The sensitivity scenario of the paper's literal Eq. E9 (no directional margin).
NO_MARGIN = "directional_margin_0"


def scenarios(ci: ConformalIntervals, search, base: Limits, scales: dict) -> list[Scenario]:
    """``(name, method, level, limits)`` of every sensitivity scenario of paper Table G3:
    mean-only bounds, global joint at every calibrated level, no support limit, each
    sensitivity lift tolerance and each sensitivity load percentile; and ``NO_MARGIN``, the
    certificate with ``tau = 0`` (paper Eq. E9; ``sensitivity`` zeroes the margins)."""
    m, v = search.method, search.level
    out = [("mean_only", "mean", None, base), (NO_MARGIN, m, v, base)]
    out += [(f"global_joint_{level_key(lv)}", "global_joint", lv, base) for lv in ci.levels]
    out.append(("no_support_limit", m, v, Limits(base.weight, base.lift_tolerance, base.shear, base.twist, None)))
    out += [(f"lift_tolerance_{level_key(t)}", m, v, Limits(base.weight, t, base.shear, base.twist, base.support))
            for t in search.sensitivity_lift_tolerances]
    for q in search.sensitivity_load_percentiles:
        lim = scales["load_limits"][f"q{q:g}"]
        out.append((f"load_q{q:g}", m, v, Limits(base.weight, base.lift_tolerance, lim["shear"], lim["twist"],
                                                 base.support)))
    return out


def sensitivity(ops: OperatingPoints, ci: ConformalIntervals, cases, mission: Mission, scales: dict) -> dict:
    """Feasible and nondominated counts of every scenario of ``scenarios``."""
    out = {}
    for name, method, level, limits in cases:
        sc = {**scales, "tau_beta": 0.0, "tau_r": 0.0} if name == NO_MARGIN else scales
        scr = ops.screen(ci, method, level, limits, mission, sc)
        Jf = scr.J[scr.front]
        out[name] = {"method": method, "level": level, "limits": limits.as_dict(),
                     "tau": [sc["tau_beta"], sc["tau_r"]], "feasible": int(scr.passed["all"].sum()),
                     "nondominated": int(scr.front.sum()),
                     "J_dir_range": [float(Jf[:, 2].min()), float(Jf[:, 2].max())] if len(Jf) else None}
    return out


def candidates_table(ops: OperatingPoints, scr: Screening, err: np.ndarray) -> pa.Table:
    """One row per geometry: variables, span, trim, screens, objectives, front, worst
    lift error ``err[n, K]`` and worst d20 (NaN where untrimmed)."""
    trimmed, d = ops.trimmed, ops.d20.reshape(ops.n, ops.K)
    return pa.table({
        CANDIDATE: np.arange(ops.n, dtype=np.int64),
        **{c: ops.G[:, j] for j, c in enumerate(GEOMETRY_COLUMNS)},
        "span": ops.span, "trimmed": trimmed,
        **{f"pass_{s}": scr.passed[s] for s in SCREENS}, "feasible": scr.passed["all"],
        **{o: scr.J[:, j] for j, o in enumerate(OBJECTIVES)},
        "nondominated": scr.front,
        **directional_columns(ops, scr),
        "lift_error_max": np.where(trimmed, np.nan_to_num(err).max(axis=1), np.nan),  # NaN only where untrimmed
        "d20_max": np.where(trimmed, d.max(axis=1), np.nan),
    })


def directional_columns(ops: OperatingPoints, scr: Screening) -> dict[str, np.ndarray]:
    """Per geometry (NaN where untrimmed), the worst certified ``N_beta^L`` (min over speeds)
    and ``N_r^U`` (max), and their coefficient forms ``Cn_beta^L``, ``Cn_r^U``."""
    n, K = ops.n, ops.K
    b = np.repeat(ops.G[:, GEOMETRY_COLUMNS.index("b")], K).reshape(n, K)
    nb, nr = scr.lo[..., _NB], scr.hi[..., _NR]
    cnb, cnr = directional_coefficients(nb, nr, ops.qS.reshape(n, K), 1.0, b, ops.V.reshape(n, K))
    cols = {"N_beta_lo": nb.min(axis=1), "N_r_hi": nr.max(axis=1), "Cn_beta_lo": cnb.min(axis=1),
            "Cn_r_hi": cnr.max(axis=1)}
    return {k: np.where(ops.trimmed, v, np.nan) for k, v in cols.items()}


def points_table(ops: OperatingPoints, err: np.ndarray) -> pa.Table:
    """One row per geometry and speed: V, alpha, trim, d20 (NaN where untrimmed), qS, lift error."""
    return pa.table({
        CANDIDATE: np.repeat(np.arange(ops.n, dtype=np.int64), ops.K),
        "point": np.tile(np.arange(ops.K, dtype=np.int64), ops.n),
        "V": ops.V, "alpha": ops.alpha, "trimmed": ops.reach, "d20": np.where(ops.reach, ops.d20, np.nan),
        "qS": ops.qS, "lift_error": err.ravel(),
    })


def front_table(ops: OperatingPoints, front: np.ndarray) -> pa.Table:
    """The front's operating points with the mean and spread of every target."""
    rows = np.flatnonzero(np.repeat(front, ops.K))
    return pa.table({
        CANDIDATE: rows // ops.K, "point": rows % ops.K, "V": ops.V[rows], "alpha": ops.alpha[rows],
        "d20": ops.d20[rows],
        **{f"mu_{t}": ops.mu[rows, j] for j, t in enumerate(TARGET_COLUMNS)},
        **{f"sigma_{t}": ops.sigma[rows, j] for j, t in enumerate(TARGET_COLUMNS)},
    })


def mission_record(mission: Mission, bisection_steps: int) -> dict:
    """The mission as the metrics and the certificate record it."""
    return {"weight": mission.weight, "speeds": list(mission.speeds), "speed_weights": list(mission.speed_weights),
            "alpha_range": list(mission.alpha_range), "bisection_steps": bisection_steps}


def counts_trimmed(trimmed: np.ndarray, passed: dict) -> dict:
    """Paper Table 7 among the geometries trimmed at every speed: their number and, per
    screen (and ``all``), the passing count and its share of them."""
    n = int(trimmed.sum())
    return {"n_trimmed": n, **{k: {"count": int((v & trimmed).sum()), "share": float((v & trimmed).sum() / n) if n
                                   else None} for k, v in passed.items()}}


def front_structure(J: np.ndarray, feasible: np.ndarray, front: np.ndarray) -> dict:
    """How three-dimensional the front is: the front designs that are nondominated only
    because of ``J_dir`` (dominated among the feasible in ``(J_D, J_B)``), and per objective
    the number of front designs at its minimum and whether it is constant on the front."""
    nd2 = np.zeros(len(J), bool)
    nd2[feasible] = nondominated(J[feasible][:, :2]) if feasible.any() else []
    Jf = J[front]
    return {"nondominated_only_by_J_dir": int((front & ~nd2).sum()), "nondominated_J_D_J_B": int(nd2.sum()),
            "ties": {o: {"at_minimum": int((Jf[:, j] == Jf[:, j].min()).sum()) if len(Jf) else 0,
                         "constant": bool(len(Jf) and np.ptp(Jf[:, j]) == 0)} for j, o in enumerate(OBJECTIVES)}}


def directional_shares(scr: Screening, mask: np.ndarray, d: Directional) -> dict:
    """Shares of the geometries ``mask`` whose certified ``N_beta^L >= tau_beta s_Nbeta`` and
    ``N_r^U <= -tau_r s_Nr`` hold at every speed, alone and both (and with ``tau = 0``)."""
    nb, nr = scr.lo[mask][..., _NB], scr.hi[mask][..., _NR]
    n = max(int(mask.sum()), 1)
    out = {}
    for key, tb, tr in (("margin", d.tau_beta, d.tau_r), ("sign", 0.0, 0.0)):
        ok_b, ok_r = (nb >= tb * d.s_n_beta).all(axis=1), (nr <= -tr * d.s_n_r).all(axis=1)
        out[key] = {"n_beta": float(ok_b.sum() / n), "n_r": float(ok_r.sum() / n),
                    "both": float((ok_b & ok_r).sum() / n)}
    return out


def search_metrics(ops: OperatingPoints, scr: Screening, search, scales: dict, base: Limits, mission: Mission) -> dict:
    """The search's metrics (for people and the report), less ``sensitivity``,
    ``surrogate_calls`` and ``timing``."""
    unreached = ~ops.reach.reshape(ops.n, ops.K)
    Jf = scr.J[scr.front]
    d = Directional.of(scales)
    return {
        "n_geometries": ops.n,
        "untrimmable": int((~ops.trimmed).sum()),
        "untrimmable_by_speed": {f"{v:g}": int(unreached[:, k].sum()) for k, v in enumerate(mission.speeds)},
        "counts": {**{s: int(scr.passed[s].sum()) for s in SCREENS}, "all": int(scr.passed["all"].sum())},
        "counts_trimmed": counts_trimmed(ops.trimmed, scr.passed),
        "feasible": int(scr.passed["all"].sum()),
        "nondominated": int(scr.front.sum()),
        "front_ranges": {o: [float(Jf[:, j].min()), float(Jf[:, j].max())] if len(Jf) else None
                         for j, o in enumerate(OBJECTIVES)},
        "certificate": {"method": search.method, "level": search.level},
        "limits": base.as_dict(),
        "load_limits": scales["load_limits"],
        "scales": {k: scales[k] for k in DIRECTIONAL_KEYS},
        "front_structure": front_structure(scr.J, scr.passed["all"], scr.front),
        "directional": {**scales["directional"],
                        "certified_feasible": directional_shares(scr, scr.passed["all"], d),
                        "certified_front": directional_shares(scr, scr.front, d)},
        "mission": mission_record(mission, search.bisection_steps),
    }


#: float64 values held per operating point and ensemble member at the peak of the search
#: (the members' predictions of 16 targets, and their concatenation), and per point besides
#: (features, means, spreads, bounds and screens of 16 targets)
_VALUES_PER_MEMBER, _VALUES_PER_POINT = 2 * 16, 20 * 16


def check_memory(log2_geometries: int, n_speeds: int, members: int) -> None:
    """Refuse, before any work, a search whose operating points (``2**log2_geometries`` x
    speeds) would not fit in this machine's memory: ``ValueError``, one line that says how
    much it needs."""
    from wingopt.solver.memory import available_bytes, size

    points = 2**log2_geometries * n_speeds
    need = 8 * points * (members * _VALUES_PER_MEMBER + _VALUES_PER_POINT)
    have = available_bytes()
    if have is not None and need > 0.8 * have:
        raise ValueError(f"{points:,} operating points (2**search.log2_geometries = 2**{log2_geometries} "
                         f"geometries x {n_speeds} speeds) with {members} ensemble members need about "
                         f"{size(need)}, more than the {size(have)} of memory available: lower "
                         "search.log2_geometries")
