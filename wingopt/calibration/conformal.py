"""Split-conformal intervals for the 16 targets (paper §3.8, App. D, Eq. D1–D5, D7).

Normalised nonconformity score of calibration row ``i`` and target ``j``::

    r_ij = |y_ij - mu_j(x_i)| / (sigma_j(x_i) + eps_j),
    eps_j = max(Q_0.10(sigma_j over the calibration rows), 0.01 s_j,train)     (Eq. D7)

Four interval methods, each ``mu_j -+ h_j``:

``raw``               ``h_j = z_{1-alpha/2} sigma_j``: the uncalibrated Gaussian reading
                      of the member spread (no floor);
``marginal``          ``h_j = q_j (sigma_j + eps_j)``, ``q_j`` the conformal quantile of
                      target ``j``'s own scores: target-wise coverage only;
``global_joint``      ``h_j = q (sigma_j + eps_j)``, ``q`` the conformal quantile of the
                      max-score ``R_i = max_{j in J_opt} r_ij`` over the 14 optimisation
                      outputs (Eq. D2): simultaneous coverage of all 14, the certificate;
``support_mondrian``  as ``global_joint`` with ``q_b`` calibrated separately in each of the
                      four support bins (Mondrian; paper §3.9): a diagnostic.

``Cm`` and ``L_beta`` are not optimisation outputs. They are calibrated too, but every
conformal method gives them their ``marginal`` interval; coverage statements about the
joint region concern the 14 outputs of ``OPT_TARGETS``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

from wingopt.calibration.arrays import finite_matrix
from wingopt.calibration.support import support_bin, support_thresholds
from wingopt.conventions import TARGET_COLUMNS
from wingopt.calibration.settings import CalibrateSettings

DIAGNOSTIC_TARGETS = ("Cm", "L_beta")
OPT_TARGETS = tuple(t for t in TARGET_COLUMNS if t not in DIAGNOSTIC_TARGETS)
OPT_INDEX = np.array([TARGET_COLUMNS.index(t) for t in OPT_TARGETS])
METHODS = ("raw", "marginal", "global_joint", "support_mondrian")
LEVELS = (0.90, 0.95)
N_TARGETS = len(TARGET_COLUMNS)


class NotConformalizedError(RuntimeError):
    """``predict_interval`` (or a fitted attribute) was used before ``conformalize``."""


def conformal_quantile(scores, alpha: float) -> float:
    """The finite-sample split-conformal quantile (paper Eq. D3).

    ``q = R_(k)``, the ``k``-th smallest of the ``n`` scores, with
    ``k = ceil((n + 1)(1 - alpha))`` capped at ``n``. For exchangeable continuous scores
    a new score is ``<= q`` with probability ``k / (n + 1)``, which lies in
    ``[1 - alpha, 1 - alpha + 1/(n + 1))`` unless the cap binds (``n < 1/alpha - 1``),
    when coverage is only ``n / (n + 1)``.

    ``(n + 1)(1 - alpha)`` is rounded to 9 decimals before the ceiling: in floating point
    ``100 * (1 - 0.45)`` is 55.00000000000001, whose ceiling would be 56, not 55.
    """
    r = np.asarray(scores, dtype=np.float64).ravel()
    if len(r) == 0:
        raise ValueError("a conformal quantile needs at least one calibration score")
    if not np.isfinite(r).all():
        raise ValueError("conformal scores must be finite")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    k = min(order_index(len(r), alpha), len(r))
    return float(np.partition(r, k - 1)[k - 1])


def order_index(n: int, alpha: float) -> int:
    """``ceil((n + 1)(1 - alpha))`` before the cap; above ``n`` the cap binds."""
    return math.ceil(round((n + 1) * (1.0 - alpha), 9))


def cap_binds(n: int, alpha: float) -> bool:
    """True when ``n`` scores are too few for level ``1 - alpha``: the quantile is then the
    largest score and the coverage only ``n / (n + 1)``."""
    return order_index(n, alpha) > n


def floors(sigma_calibration, s_train, quantile: float = 0.10, fraction: float = 0.01) -> np.ndarray:
    """``eps_j = max(Q_quantile(sigma_j), fraction * s_j,train)`` (paper Eq. D7)."""
    sigma = _rows(sigma_calibration, "calibration sigma")
    s = np.asarray(s_train, dtype=np.float64)
    if s.shape != (N_TARGETS,) or not (s > 0).all():
        raise ValueError(f"training target standard deviations must be {N_TARGETS} positive values")
    return np.maximum(np.quantile(sigma, quantile, axis=0), fraction * s)


def nonconformity(y, mu, sigma, eps) -> np.ndarray:
    """``r[n, 16] = |y - mu| / (sigma + eps)`` (paper Eq. D1)."""
    return np.abs(y - mu) / (sigma + eps)


def _rows(a, what: str, n: int | None = None) -> np.ndarray:
    return finite_matrix(a, what, N_TARGETS, n, note=" (targets in TARGET_COLUMNS order)")


def _scores(d, n: int, what: str) -> np.ndarray:
    d = np.asarray(d, dtype=np.float64)
    if d.shape != (n,) or not np.isfinite(d).all():
        raise ValueError(f"{what} must be {n} finite values")
    return d


def _key(level: float) -> str:
    """The exact text of a level (``repr`` round-trips a float), so no two levels share one."""
    return repr(float(level))


class ConformalIntervals:
    """Calibrated intervals of the ensemble's 16 outputs, in four methods and several levels.

    Lifecycle, as in scikit-learn / MAPIE::

        ci = ConformalIntervals(levels=(0.90, 0.95))
        ci.conformalize(y_cal, mu_cal, sigma_cal, s_train, support=d20_cal)
        lo, hi = ci.predict_interval(mu, sigma, method="global_joint", level=0.95)

    Arrays are ``[n, 16]`` in ``TARGET_COLUMNS`` order, physical units. ``support`` (the
    d20 of each row) is needed by ``conformalize`` for the Mondrian bins and by
    ``predict_interval`` for ``support_mondrian`` only. Fitted attributes end in ``_``;
    ``to_dict`` / ``from_dict`` store and restore a calibrated object exactly.
    """

    def __init__(self, levels=LEVELS, floor_quantile: float = 0.10, floor_fraction: float = 0.01,
                 support_percentiles=(50.0, 80.0, 95.0)):
        levels = tuple(float(v) for v in levels)
        if not levels or any(not 0.0 < v < 1.0 for v in levels) or len(set(levels)) != len(levels):
            raise ValueError(f"levels must be distinct values in (0, 1), got {list(levels)}")
        self.levels = tuple(sorted(levels))
        if not 0.0 <= floor_quantile <= 1.0 or not floor_fraction > 0.0:
            raise ValueError(f"the floor needs a quantile in [0, 1] and a positive fraction of the training sd, got "
                             f"{floor_quantile} and {floor_fraction}")
        self.floor_quantile = float(floor_quantile)
        self.floor_fraction = float(floor_fraction)
        self.support_percentiles = tuple(float(p) for p in support_percentiles)

    @classmethod
    def from_settings(cls, settings: CalibrateSettings) -> "ConformalIntervals":
        """An uncalibrated object with the ``[calibrate]`` section's levels, floor and support bins."""
        return cls(settings.levels, settings.floor_quantile, settings.floor_fraction, settings.support_percentiles)

    # ------------------------------------------------------------ calibration

    def conformalize(self, y, mu, sigma, s_train, support) -> "ConformalIntervals":
        """Calibrate every method at every level on the calibration rows only."""
        y = _rows(y, "calibration labels")
        mu = _rows(mu, "calibration predictions", len(y))
        sigma = _rows(sigma, "calibration sigma", len(y))
        if (sigma < 0).any():
            raise ValueError("calibration sigma holds negative values")
        d = _scores(support, len(y), "calibration support scores")
        self.floors_ = floors(sigma, s_train, self.floor_quantile, self.floor_fraction)
        r = nonconformity(y, mu, sigma, self.floors_)
        joint = r[:, OPT_INDEX].max(axis=1)
        self.support_thresholds_ = support_thresholds(d, self.support_percentiles)
        bins = support_bin(d, self.support_thresholds_)
        n_bins = len(self.support_thresholds_) + 1
        self.bin_counts_ = np.bincount(bins, minlength=n_bins)
        if (self.bin_counts_ == 0).any():
            raise ValueError(f"a support bin holds no calibration rows (counts {self.bin_counts_.tolist()}); "
                             "the calibration partition is too small")
        self.n_calibration_ = len(y)
        self.marginal_, self.global_, self.mondrian_ = {}, {}, {}
        for level in self.levels:
            a = 1.0 - level
            self.marginal_[_key(level)] = np.array([conformal_quantile(r[:, j], a) for j in range(N_TARGETS)])
            self.global_[_key(level)] = conformal_quantile(joint, a)
            self.mondrian_[_key(level)] = np.array([conformal_quantile(joint[bins == b], a) for b in range(n_bins)])
        return self

    # -------------------------------------------------------------- prediction

    def half_width(self, sigma, method: str = "global_joint", level: float = 0.95, support=None) -> np.ndarray:
        """``h[n, 16]``: the interval is ``mu -+ h``."""
        self._check_fitted()
        if method not in METHODS:
            raise ValueError(f"unknown interval method '{method}' (methods: {', '.join(METHODS)})")
        key = self._level(level)
        sigma = _rows(sigma, "sigma")
        if (sigma < 0).any():
            raise ValueError("sigma holds negative values")
        if method == "raw":
            return norm.ppf(0.5 + level / 2.0) * sigma
        q = np.broadcast_to(self.marginal_[key], sigma.shape).copy()
        if method == "global_joint":
            q[:, OPT_INDEX] = self.global_[key]
        elif method == "support_mondrian":
            if support is None:
                raise ValueError("support_mondrian intervals need the support score of every row")
            d = _scores(support, len(sigma), "support scores")
            q[:, OPT_INDEX] = self.mondrian_[key][support_bin(d, self.support_thresholds_)][:, None]
        return q * (sigma + self.floors_)

    def predict_interval(self, mu, sigma, method: str = "global_joint", level: float = 0.95,
                         support=None) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds ``[n, 16]`` of ``method`` at ``level``."""
        mu = _rows(mu, "mu")
        h = self.half_width(_rows(sigma, "sigma", len(mu)), method, level, support)
        return mu - h, mu + h

    def quantile(self, method: str, level: float = 0.95):
        """The calibrated multiplier: per target (marginal), one value (global joint) or
        per support bin (support-Mondrian)."""
        self._check_fitted()
        table = {"marginal": self.marginal_, "global_joint": self.global_, "support_mondrian": self.mondrian_}
        if method not in table:
            raise ValueError(f"method '{method}' has no calibrated quantile (methods: {', '.join(table)})")
        return table[method][self._level(level)]

    def capped(self, method: str, level: float = 0.95):
        """Where the order-statistic cap binds (too few calibration rows for ``level``): one
        flag for ``global_joint``, one per target for ``marginal``, one per support bin for
        ``support_mondrian``."""
        self._check_fitted()
        self._level(level)
        a = 1.0 - float(level)
        if method == "global_joint":
            return cap_binds(self.n_calibration_, a)
        if method == "marginal":
            return [cap_binds(self.n_calibration_, a)] * N_TARGETS
        if method == "support_mondrian":
            return [cap_binds(int(c), a) for c in self.bin_counts_]
        raise ValueError(f"method '{method}' has no calibrated quantile")

    def _level(self, level: float) -> str:
        key = _key(level)
        if key not in self.global_:
            raise ValueError(f"level {level} was not calibrated (levels: {', '.join(map(_key, self.levels))})")
        return key

    def _check_fitted(self):
        if not hasattr(self, "floors_"):
            raise NotConformalizedError("ConformalIntervals must be conformalized (call conformalize on the "
                                        "calibration partition) before predicting intervals")

    # ------------------------------------------------------------- persistence

    def to_dict(self) -> dict:
        self._check_fitted()
        return {
            "targets": list(TARGET_COLUMNS), "opt_targets": list(OPT_TARGETS),
            "levels": list(self.levels), "floor_quantile": self.floor_quantile,
            "floor_fraction": self.floor_fraction, "support_percentiles": list(self.support_percentiles),
            "floors": self.floors_.tolist(), "support_thresholds": self.support_thresholds_.tolist(),
            "bin_counts": self.bin_counts_.tolist(), "n_calibration": int(self.n_calibration_),
            "marginal": {k: v.tolist() for k, v in self.marginal_.items()},
            "global_joint": dict(self.global_),
            "support_mondrian": {k: v.tolist() for k, v in self.mondrian_.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ConformalIntervals":
        """The object ``to_dict`` stored; ``ValueError`` (one line) if it is not one."""
        try:
            if list(d["targets"]) != list(TARGET_COLUMNS) or list(d["opt_targets"]) != list(OPT_TARGETS):
                raise ValueError("its targets differ from this version's")
            ci = cls(d["levels"], d["floor_quantile"], d["floor_fraction"], d["support_percentiles"])
            ci.floors_ = np.asarray(d["floors"], dtype=np.float64)
            ci.support_thresholds_ = np.asarray(d["support_thresholds"], dtype=np.float64)
            ci.bin_counts_ = np.asarray(d["bin_counts"], dtype=np.int64)
            ci.n_calibration_ = int(d["n_calibration"])
            ci.marginal_ = {k: np.asarray(v, dtype=np.float64) for k, v in d["marginal"].items()}
            ci.global_ = {k: float(v) for k, v in d["global_joint"].items()}
            ci.mondrian_ = {k: np.asarray(v, dtype=np.float64) for k, v in d["support_mondrian"].items()}
            keys = {_key(v) for v in ci.levels}
            if not (set(ci.marginal_) == set(ci.global_) == set(ci.mondrian_) == keys):
                raise ValueError("its quantiles do not match its levels")
            if ci.floors_.shape != (N_TARGETS,) or any(v.shape != (N_TARGETS,) for v in ci.marginal_.values()):
                raise ValueError("its floors or marginal quantiles are not one value per target")
            if any(v.shape != (len(ci.support_thresholds_) + 1,) for v in ci.mondrian_.values()):
                raise ValueError("its support-Mondrian quantiles are not one value per support bin")
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a stored ConformalIntervals: {exc}") from None
        return ci
