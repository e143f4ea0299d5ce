"""Shift-aware certificates of the joint max-score (beyond the paper, App. D).

The paper's global-joint certificate (``conformal.ConformalIntervals``) is valid when the
calibration rows and the query are exchangeable; its own future work (§6) names weighted
conformal prediction for the covariate shift that a designer at the edge of the design
box brings. Two interval methods, both over the max-score ``R = max_{j in J_opt} r_j``
of the 14 optimisation outputs (Eq. D2), with ``Cm`` and ``L_beta`` keeping their
marginal interval as in every other method:

``weighted_joint``      weighted split conformal (Tibshirani, Foygel Barber, Candès and
                        Ramdas 2019, "Conformal prediction under covariate shift"). For a
                        query ``x`` with density ratio ``w`` (target over calibration)::

                            p_i(x) = w(X_i) / (sum_j w(X_j) + w(x)),   p_x = w(x) / (...)
                            q(x)   = Quantile_{1-alpha}(sum_i p_i delta_{R_i} + p_x delta_inf)

                        i.e. the smallest calibration score whose cumulative weight reaches
                        ``1 - alpha``; ``q(x) = +inf`` (the point is *not certifiable*) where
                        the calibration mass cannot reach it. Valid (coverage >= 1 - alpha)
                        under covariate shift when ``w`` is the true ratio.
``support_normalised``  split conformal of ``R / g(d20)``, ``g(d) = 1 + b max(0, d - d_ref) /
                        d_ref``, with ``d_ref`` and ``b`` fitted on the validation partition
                        (not the calibration rows), so the intervals widen continuously with
                        the support score and exchangeable coverage is exact.

The density ratio comes from ``DensityRatio``: an L2-regularised logistic regression on
standardised features and their squares, calibration rows against the target rows,
features only (``docs/calibration.md``, "Shift-aware certificates").
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from wingopt.calibration.arrays import finite_matrix
from wingopt.calibration.conformal import (METHODS, OPT_INDEX, ConformalIntervals, _key, _rows, _scores,
                                           conformal_quantile, nonconformity)

SHIFT_METHODS = ("support_normalised", "weighted_joint")
#: Relative slack of the weighted quantile's threshold: the float guard that ``order_index``
#: gets by rounding (``100 * (1 - 0.45)`` must reach 55, not 55.00000000000001).
_SLACK = 1e-12
#: Bound of ``|log w|``: numerical safety only (``exp`` of it stays finite in sums); the
#: regulariser of the ratio is the L2 penalty.
LOG_RATIO_CLIP = 30.0
#: The slopes ``b`` tried by ``SupportNormaliser.fit`` (pinball loss, the smallest best).
SLOPE_GRID = np.round(np.linspace(0.0, 8.0, 161), 10)


def _weights(w, n: int | None, what: str) -> np.ndarray:
    w = np.asarray(w, dtype=np.float64)
    if w.ndim != 1 or (n is not None and len(w) != n):
        raise ValueError(f"{what} must be a 1-D array{'' if n is None else f' of {n} values'}, got shape {w.shape}")
    if not np.isfinite(w).all() or (w < 0).any():
        raise ValueError(f"{what} must be finite and non-negative")
    return w


def weighted_quantile(scores, w_calibration, w_target, alpha: float) -> np.ndarray:
    """``q[m]``: the weighted split-conformal quantile of each of ``m`` queries.

    ``q(x) = inf { R_(k) : sum_{i <= k} w_(i) >= (1 - alpha) (W + w(x)) }`` over the
    calibration scores sorted ascending (``w_(i)`` their weights, ``W`` their sum), and
    ``+inf`` where even ``W < (1 - alpha)(W + w(x))``: the query's own mass ``p_x``
    exceeds ``alpha`` and the calibration set cannot speak for it. Equal weights give the
    ordinary ``R_(k)``, ``k = ceil((n + 1)(1 - alpha))``, but ``+inf`` where that ``k``
    exceeds ``n`` (``conformal_quantile`` caps it at ``n`` instead).

    Parameters
    ----------
    scores : ndarray [n]
        Calibration scores (finite).
    w_calibration : ndarray [n]
        Their weights ``w(X_i) >= 0``, not all zero.
    w_target : ndarray [m]
        The queries' weights ``w(x) >= 0``.
    alpha : float
        Miscoverage in (0, 1).
    """
    r = np.asarray(scores, dtype=np.float64)
    if r.ndim != 1 or len(r) == 0 or not np.isfinite(r).all():
        raise ValueError("weighted conformal scores must be a non-empty 1-D array of finite values")
    w = _weights(w_calibration, len(r), "calibration weights")
    wt = _weights(w_target, None, "target weights")
    if not w.sum() > 0:
        raise ValueError("calibration weights must not all be zero")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    order = np.argsort(r, kind="stable")
    cum = np.cumsum(w[order])
    need = (1.0 - alpha) * (cum[-1] + wt) * (1.0 - _SLACK)
    k = np.searchsorted(cum, need, side="left")
    q = np.full(len(wt), np.inf)
    ok = k < len(r)
    q[ok] = r[order][k[ok]]
    return q


def _design(z: np.ndarray) -> list[np.ndarray]:
    """The classifier's columns: the standardised features and their squares."""
    return [z[:, j] for j in range(z.shape[1])] + [z[:, j] ** 2 for j in range(z.shape[1])]


class DensityRatio:
    """``w(x) = P(target | x) / P(calibration | x) * n_cal / n_target``, from an
    L2-regularised logistic regression on standardised features and their squares
    (a quadratic log-ratio: exact for Gaussian location-scale shift, smooth, and growing
    beyond the calibration data instead of saturating as a tree ensemble's would).

    Deterministic: the features are standardised by the pooled mean and population sd,
    the fit is L-BFGS-B from zero with an analytic gradient on one BLAS thread, and the
    log-odds of a row are summed column by column (never a BLAS product), so a row's
    weight does not depend on which other rows are scored with it.

    >>> ratio = DensityRatio(penalty=1.0).fit(x_calibration, x_target)
    >>> w = ratio.ratio(x)                     # [m]
    """

    def __init__(self, penalty: float = 1.0, log_clip: float = LOG_RATIO_CLIP):
        if not penalty > 0 or not log_clip > 0:
            raise ValueError(f"the density ratio needs a positive penalty and log clip, got {penalty} and {log_clip}")
        self.penalty = float(penalty)
        self.log_clip = float(log_clip)

    def fit(self, x_calibration, x_target) -> "DensityRatio":
        from scipy.optimize import minimize
        from threadpoolctl import threadpool_limits

        xc, xt = _features(x_calibration, "calibration features"), _features(x_target, "target features")
        if xc.shape[1] != xt.shape[1]:
            raise ValueError(f"calibration and target features have {xc.shape[1]} and {xt.shape[1]} columns")
        x = np.concatenate([xc, xt])
        self.mean_ = x.mean(axis=0)
        sd = x.std(axis=0)
        self.scale_ = np.where(sd > 0, sd, 1.0)
        phi = np.column_stack(_design((x - self.mean_) / self.scale_))
        label = np.concatenate([np.zeros(len(xc)), np.ones(len(xt))])
        lam = self.penalty

        def loss(theta):
            eta = theta[0] + phi @ theta[1:]
            # log(1 + e^eta) - label eta, stably; gradient (sigmoid(eta) - label)
            f = np.logaddexp(0.0, eta).sum() - label @ eta + 0.5 * lam * theta[1:] @ theta[1:]
            res = 0.5 * (1.0 + np.tanh(0.5 * eta)) - label
            return f, np.concatenate([[res.sum()], phi.T @ res + lam * theta[1:]])

        with threadpool_limits(1):
            out = minimize(loss, np.zeros(phi.shape[1] + 1), jac=True, method="L-BFGS-B",
                           options={"maxiter": 2000, "gtol": 1e-9, "ftol": 1e-14})
        self.intercept_ = float(out.x[0])
        self.coef_ = np.asarray(out.x[1:], dtype=np.float64)
        self.n_calibration_, self.n_target_ = len(xc), len(xt)
        self.converged_ = bool(out.success)
        return self

    def log_ratio(self, x) -> np.ndarray:
        """``log w[m]``, clipped to ``[-log_clip, log_clip]``."""
        if not hasattr(self, "coef_"):
            raise RuntimeError("DensityRatio used before fit")
        x = _features(x, "features", len(self.mean_))
        eta = np.full(len(x), self.intercept_)
        for c, col in zip(self.coef_, _design((x - self.mean_) / self.scale_)):
            eta = eta + c * col
        eta = eta + np.log(self.n_calibration_ / self.n_target_)
        return np.clip(eta, -self.log_clip, self.log_clip)

    def ratio(self, x) -> np.ndarray:
        return np.exp(self.log_ratio(x))

    def to_dict(self) -> dict:
        return {"penalty": self.penalty, "log_clip": self.log_clip, "mean": self.mean_.tolist(),
                "scale": self.scale_.tolist(), "intercept": self.intercept_, "coef": self.coef_.tolist(),
                "n_calibration": self.n_calibration_, "n_target": self.n_target_, "converged": self.converged_}

    @classmethod
    def from_dict(cls, d: dict) -> "DensityRatio":
        try:
            r = cls(d["penalty"], d["log_clip"])
            r.mean_, r.scale_ = np.asarray(d["mean"], float), np.asarray(d["scale"], float)
            r.intercept_, r.coef_ = float(d["intercept"]), np.asarray(d["coef"], float)
            r.n_calibration_, r.n_target_ = int(d["n_calibration"]), int(d["n_target"])
            r.converged_ = bool(d["converged"])
            if r.coef_.shape != (2 * len(r.mean_),) or r.scale_.shape != r.mean_.shape:
                raise ValueError("its coefficients do not match its features")
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a stored DensityRatio: {exc}") from None
        return r


def _features(x, what: str, width: int | None = None) -> np.ndarray:
    return finite_matrix(x, what, width, non_empty=True)


@dataclass(frozen=True)
class TargetWeights:
    """Density-ratio weights of one target set: ``calibration[n_cal]`` (the calibration
    rows, in calibration order) and ``target[m]`` (the queries, in their order)."""

    calibration: np.ndarray
    target: np.ndarray

    def take(self, rows) -> "TargetWeights":
        return self if rows is None else TargetWeights(self.calibration, self.target[rows])

    @property
    def effective_size(self) -> float:
        """Kish's effective calibration size ``(sum w)^2 / sum w^2``."""
        w = self.calibration
        return float(w.sum() ** 2 / (w * w).sum())


class SupportNormaliser:
    """``g(d) = 1 + b max(0, d - d_ref) / d_ref``: continuous, non-decreasing in d20.

    ``fit`` takes ``d_ref`` as the median d20 of the rows it is given and ``b`` from
    ``SLOPE_GRID`` minimising the pinball loss of the ``level`` quantile model
    ``a g_b(d)`` of their max-scores (``a`` optimal for each ``b``: the ``g``-weighted
    ``level`` quantile of ``R / g``), the smallest ``b`` among equals.
    """

    def __init__(self, d_ref: float | None = None, slope: float | None = None):
        self.d_ref, self.slope = d_ref, slope

    def fit(self, scores, d, level: float) -> "SupportNormaliser":
        r = np.asarray(scores, dtype=np.float64)
        d = _scores(d, len(r), "support scores of the fitting rows")
        if r.ndim != 1 or len(r) < 2 or not np.isfinite(r).all():
            raise ValueError("the support normaliser needs at least 2 finite fitting scores")
        self.d_ref = float(np.median(d))
        if not self.d_ref > 0:
            raise ValueError(f"the median support score of the fitting rows must be positive, got {self.d_ref}")
        u = np.maximum(0.0, d - self.d_ref) / self.d_ref
        losses = []
        for b in SLOPE_GRID:
            g = 1.0 + b * u
            s = r / g
            o = np.argsort(s, kind="stable")
            cum = np.cumsum(g[o])
            a = s[o][min(np.searchsorted(cum, level * cum[-1], side="left"), len(s) - 1)]
            e = r - a * g
            losses.append(float(np.where(e >= 0, level * e, (level - 1.0) * e).sum()))
        self.slope = float(SLOPE_GRID[int(np.argmin(losses))])
        return self

    def g(self, d) -> np.ndarray:
        if self.slope is None:
            raise RuntimeError("SupportNormaliser used before fit")
        d = np.asarray(d, dtype=np.float64)
        return 1.0 + self.slope * np.maximum(0.0, d - self.d_ref) / self.d_ref


class ShiftIntervals(ConformalIntervals):
    """``ConformalIntervals`` with the two shift-aware methods (``SHIFT_METHODS``).

    Without ``conformalize_shift`` it is exactly ``ConformalIntervals`` (same methods,
    same ``to_dict``). After it::

        ci.conformalize_shift(("weighted_joint", "support_normalised"), x_cal=..., validation=...)
        w = ci.target_weights(x_target)                  # fits the density ratio
        lo, hi = ci.predict_interval(mu, sigma, "weighted_joint", 0.95, weights=w)
        lo, hi = ci.predict_interval(mu, sigma, "support_normalised", 0.95, support=d20)

    ``conformalize_shift`` needs the calibration rows' labels again (their max-scores
    are stored for the weighted quantile, and their features for the density ratio).
    """

    @property
    def methods(self) -> tuple[str, ...]:
        """Every method this object predicts: the four of ``METHODS``, then the fitted shift ones."""
        return METHODS + tuple(m for m in SHIFT_METHODS if m in getattr(self, "shift_methods_", ()))

    def conformalize_shift(self, methods, y, mu, sigma, support, x, validation=None, penalty: float = 1.0,
                           fit_level: float = 0.95) -> "ShiftIntervals":
        """Fit the shift methods ``methods`` (after ``conformalize``, on the same calibration rows).

        ``x[n, p]``: the calibration features (weighted_joint); ``validation``: ``(y, mu,
        sigma, d20)`` of the fitting partition (support_normalised), whose max-scores fit
        ``g`` at ``fit_level``; ``penalty``: the density ratio's L2 penalty.
        """
        self._check_fitted()
        methods = tuple(methods)
        unknown = [m for m in methods if m not in SHIFT_METHODS]
        if unknown or len(set(methods)) != len(methods):
            raise ValueError(f"shift methods must be distinct names of {', '.join(SHIFT_METHODS)}, got {list(methods)}")
        y = _rows(y, "calibration labels")
        if len(y) != self.n_calibration_:
            raise ValueError(f"calibration labels have {len(y)} rows, the intervals were calibrated on "
                             f"{self.n_calibration_}")
        joint = self._joint(y, _rows(mu, "calibration predictions", len(y)), _rows(sigma, "calibration sigma", len(y)))
        d = _scores(support, len(y), "calibration support scores")
        self.shift_methods_ = tuple(m for m in SHIFT_METHODS if m in methods)
        if "support_normalised" in methods:
            if validation is None:
                raise ValueError("support_normalised needs the validation partition's (y, mu, sigma, d20)")
            yv, mv, sv, dv = validation
            yv = _rows(yv, "validation labels")
            jv = self._joint(yv, _rows(mv, "validation predictions", len(yv)), _rows(sv, "validation sigma", len(yv)))
            self.normaliser_ = SupportNormaliser().fit(jv, _scores(dv, len(yv), "validation support scores"),
                                                       fit_level)
            self.normaliser_fit_ = {"level": float(fit_level), "n": len(yv)}
            s = joint / self.normaliser_.g(d)
            self.normalised_ = {_key(v): conformal_quantile(s, 1.0 - v) for v in self.levels}
        if "weighted_joint" in methods:
            x = _features(x, "calibration features")
            if len(x) != len(y):
                raise ValueError(f"calibration features have {len(x)} rows, expected {len(y)}")
            DensityRatio(penalty)  # validates the penalty
            self.ratio_penalty_ = float(penalty)
            self.calibration_scores_ = joint
            self.calibration_features_ = x
        return self

    def _joint(self, y, mu, sigma) -> np.ndarray:
        return nonconformity(y, mu, sigma, self.floors_)[:, OPT_INDEX].max(axis=1)

    # ----------------------------------------------------------- weights

    def fit_ratio(self, x_target) -> DensityRatio:
        """The density ratio of the target features ``x_target[m, p]`` to the calibration ones."""
        self._check_shift("weighted_joint")
        return DensityRatio(self.ratio_penalty_).fit(self.calibration_features_, x_target)

    def weights(self, ratio: DensityRatio, x) -> TargetWeights:
        """``TargetWeights`` of the queries ``x[m, p]`` under a fitted ``ratio``."""
        self._check_shift("weighted_joint")
        return TargetWeights(ratio.ratio(self.calibration_features_), ratio.ratio(x))

    def target_weights(self, x_target) -> TargetWeights:
        """Fit the ratio on ``x_target`` and weigh those same rows (``evaluate``, ``search``)."""
        return self.weights(self.fit_ratio(x_target), x_target)

    def for_target(self, weights: TargetWeights) -> "ShiftIntervals":
        """A copy whose ``weighted_joint`` intervals use ``weights`` where none are passed:
        the search's screens and sensitivity scenarios all predict at the same points."""
        out = copy.copy(self)
        out.bound_weights_ = weights
        return out

    # -------------------------------------------------------- prediction

    def half_width(self, sigma, method: str = "global_joint", level: float = 0.95, support=None,
                   weights: TargetWeights | None = None) -> np.ndarray:
        """``h[n, 16]`` (``+inf`` on the 14 optimisation outputs of a non-certifiable row)."""
        if method not in SHIFT_METHODS:
            return super().half_width(sigma, method, level, support)
        self._check_shift(method)
        key = self._level(level)
        sigma = _rows(sigma, "sigma")
        if (sigma < 0).any():
            raise ValueError("sigma holds negative values")
        q = np.broadcast_to(self.marginal_[key], sigma.shape).copy()
        if method == "support_normalised":
            if support is None:
                raise ValueError("support_normalised intervals need the support score of every row")
            d = _scores(support, len(sigma), "support scores")
            q[:, OPT_INDEX] = (self.normalised_[key] * self.normaliser_.g(d))[:, None]
        else:
            weights = weights if weights is not None else getattr(self, "bound_weights_", None)
            if not isinstance(weights, TargetWeights):
                raise ValueError("weighted_joint intervals need the TargetWeights of the rows (target_weights)")
            if len(weights.target) != len(sigma) or len(weights.calibration) != len(self.calibration_scores_):
                raise ValueError(f"the weights hold {len(weights.target)} target and {len(weights.calibration)} "
                                 f"calibration values, expected {len(sigma)} and {len(self.calibration_scores_)}")
            q[:, OPT_INDEX] = weighted_quantile(self.calibration_scores_, weights.calibration, weights.target,
                                                1.0 - float(level))[:, None]
        with np.errstate(invalid="ignore"):  # inf * 0 cannot occur: sigma + eps > 0
            return q * (sigma + self.floors_)

    def predict_interval(self, mu, sigma, method: str = "global_joint", level: float = 0.95, support=None,
                         weights: TargetWeights | None = None) -> tuple[np.ndarray, np.ndarray]:
        mu = _rows(mu, "mu")
        h = self.half_width(_rows(sigma, "sigma", len(mu)), method, level, support, weights)
        return mu - h, mu + h

    def quantile(self, method: str, level: float = 0.95):
        """As ``ConformalIntervals.quantile``; ``support_normalised``: the multiplier of ``g(d)``."""
        if method == "support_normalised":
            self._check_shift(method)
            return self.normalised_[self._level(level)]
        return super().quantile(method, level)

    def _check_shift(self, method: str):
        self._check_fitted()
        if method not in getattr(self, "shift_methods_", ()):
            raise ValueError(f"interval method '{method}' was not calibrated (set calibrate.shift_methods)")

    # ------------------------------------------------------- persistence

    def to_dict(self) -> dict:
        out = super().to_dict()
        if getattr(self, "shift_methods_", ()):
            out["shift"] = self.shift_record()
        return out

    def shift_record(self) -> dict:
        rec: dict = {"methods": list(self.shift_methods_)}
        if "support_normalised" in self.shift_methods_:
            rec["support_normalised"] = {"d_ref": self.normaliser_.d_ref, "slope": self.normaliser_.slope,
                                         "fit": dict(self.normaliser_fit_), "quantiles": dict(self.normalised_)}
        if "weighted_joint" in self.shift_methods_:
            rec["weighted_joint"] = {"penalty": self.ratio_penalty_, "scores": self.calibration_scores_.tolist(),
                                     "features": self.calibration_features_.tolist()}
        return rec

    @classmethod
    def from_dict(cls, d: dict) -> "ShiftIntervals":
        ci = super().from_dict(d)
        rec = d.get("shift")
        if rec is None:
            return ci
        try:
            methods = tuple(rec["methods"])
            if any(m not in SHIFT_METHODS for m in methods):
                raise ValueError(f"unknown shift methods {list(methods)}")
            ci.shift_methods_ = methods
            if "support_normalised" in methods:
                s = rec["support_normalised"]
                ci.normaliser_ = SupportNormaliser(float(s["d_ref"]), float(s["slope"]))
                ci.normaliser_fit_ = dict(s["fit"])
                ci.normalised_ = {k: float(v) for k, v in s["quantiles"].items()}
                if set(ci.normalised_) != set(ci.global_):
                    raise ValueError("its support-normalised quantiles do not match its levels")
            if "weighted_joint" in methods:
                w = rec["weighted_joint"]
                ci.ratio_penalty_ = float(w["penalty"])
                ci.calibration_scores_ = np.asarray(w["scores"], dtype=np.float64)
                ci.calibration_features_ = np.asarray(w["features"], dtype=np.float64)
                if ci.calibration_scores_.shape != (ci.n_calibration_,) or len(ci.calibration_features_) != \
                        ci.n_calibration_:
                    raise ValueError("its calibration scores or features are not one per calibration row")
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a stored ShiftIntervals: {exc}") from None
        return ci


__all__ = ["SHIFT_METHODS", "DensityRatio", "ShiftIntervals", "SupportNormaliser", "TargetWeights",
           "weighted_quantile"]
