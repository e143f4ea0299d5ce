"""Closed-form physics priors: residual baselines that extrapolate with the physics.

Beyond the paper. With ``train.priors`` naming one or more groups, every surrogate learns the
*correction* to a closed-form baseline instead of the whole output::

    y_j(x) = prior_j(x) + f_j(x),      prior_j(x) = B_j(x) @ c_j,

where ``B_j(x)`` are the closed-form basis functions of target ``j`` (below) and ``c_j``
their coefficients, fitted by least squares on the training partition only (the closed
forms fix the *shape* of the trend in aspect ratio, sweep, taper, angle and speed; the
few coefficients absorb the reference points and sign conventions this project's VLM uses,
which the textbook formulas state only approximately). Outside the training box the
baseline carries the trend; the network only has to stay small.

Lifting-surface quantities (angles in radians; ``AR`` aspect ratio, ``L`` quarter-chord
sweep taken as the table's sweep, ``lam`` taper, ``th`` twist, ``G`` dihedral)::

    a      = 2 pi AR / (2 + sqrt(4 + AR^2 (1 + tan^2 L)))         Helmbold / DATCOM lift slope
    eta    = (1 + 2 lam) / (3 (1 + lam))                           spanwise centroid / semi-span
    arm    = AR (1 + lam)(1 + 2 lam) / (8 (1 + lam + lam^2)) tan L  lever of the lift about the
                                                                    root quarter chord / mac
    m_lam  = (1 - lam)(1 + 2 lam) / (8 (1 + lam + lam^2))          quarter-chord offset of the
                                                                    centroid chord / mac
    cl_a, cl_t = a alpha, a th                                     the two lift shapes

The lever ``arm`` is ``ybar tan L / mac`` with ``ybar = (b/3)(1 + 2 lam)/(1 + lam)`` the
spanwise centre of a trapezoidal loading (``b`` the semi-span, ``b / c_r = AR (1 + lam)/4``)
and ``mac = 2/3 c_r (1 + lam + lam^2)/(1 + lam)``. The groups and their bases:

``lift_slope``    CL:        cl_a, cl_t, a, 1
``induced_drag``  CD:        (cl_a^2, cl_a cl_t, cl_t^2) / (pi AR), 1     elliptic-plus-twist
``lever_arm``     Cm, C_twist: (cl_a, cl_t) x (arm, m_lam, 1), 1
                  Cm_alpha:  a arm, a m_lam, a, 1
                  Cm_q:      a arm^2, a arm, a, 1
``root_loads``    C_shear:   cl_a, cl_t, 1                    strip theory, half-wing lift
                  C_bend:    eta cl_a, eta cl_t, 1              its moment arm
                  Cl_p:      a (1 + 3 lam)/(1 + lam), a, 1      strip-theory roll damping
``dimensional``   F_ZW:      q S a / V, 1                      the q, S, b, mac and V scalings
                  M_alpha:   q S mac a (arm, m_lam, 1), 1       of the dimensional derivatives
                  L_p:       q S (2b)^2 / V  a ((1 + 3 lam)/(1 + lam), 1), 1
                  L_beta:    q S 2b (a G, cl_a tan L, cl_a, cl_t), 1
                  N_beta:    q S 2b (cl_a^2, cl_a cl_t, cl_t^2, 1), 1
                  N_r:       q S (2b)^2 / V (cl_a^2, cl_a cl_t, cl_t^2, 1), 1
                  F_YV:      q S / V (a G^2, cl_a^2, 1), 1

Two groups add columns to the bases above (``EXTRA_BASES``; alone, with a constant):

``tail``          the fixed fin of the aircraft derivatives (``docs/solver.md``: the whole
                  aircraft about the wing root quarter chord, so the fin's lever arm is
                  ``l = x_fin - c_r / 4``), and the wing's sidewash at it:
                  N_beta:    q (c_r, G, cl_a, cl_t),              the fin's weathercock moment
                             q S 2b (cl_a, cl_t) G,               q S_f a_f l (1 + ds/db): the
                             q S 2b tan L (cl_a^2, cl_a cl_t, cl_t^2)   sidewash of dihedral and
                                                                  lift; the swept wing's own
                  F_YV:      q / V (G, cl_a, cl_t, c_r)           the fin's side force
                  L_p:       q / V (1, c_r)                       the tails' roll damping
``camber``        the cambered section's zero-lift lift ``a alpha_0`` (a column ``a`` wherever
                  the lift enters) with its induced drag and moment about the root quarter
                  chord, and the dihedral's couplings:
                  CD:        a (cl_a, cl_t, a) / (pi AR)
                  Cm, C_twist: a (arm, m_lam, 1), G (cl_a, cl_t, a, cl_a arm)
                  C_shear:   a, G^2 (cl_a, a)

How these were chosen (``docs/surrogate.md``, "Physics priors"): on the paper study's
development holdout (``bench/dev_holdout.py --prior-only``; no sealed label), the
least-squares baseline alone (no network) falls from 0.61 to 0.045 training sd on dev-OOD
for N_beta, 0.10 to 0.034 for F_YV, 0.22 to 0.047 for CD and 0.30 to 0.098 for Cm. Fin
columns for M_alpha, F_ZW, N_r and L_beta, and alpha-dependent columns for Cm_alpha and
Cm_q, also lowered their baselines' errors, but in a first try (label-sd scaling) the
trained ensemble's dev-OOD error rose (M_alpha 0.019 -> 0.028, N_r 0.026 -> 0.032), so the
groups leave them out.

Linear aerodynamics makes the lift-like outputs linear and the drag-like ones quadratic in
``(alpha, twist)``, so these forms are exact in the angles and approximate only in the
planform dependence. The coefficients are stored with the model; a bundle without priors
predicts exactly as before.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wingopt.conventions import FEATURE_COLUMNS, TARGET_COLUMNS

#: The groups of ``train.priors`` and the targets each one gives a baseline.
GROUPS: dict[str, tuple[str, ...]] = {
    "lift_slope": ("CL",),
    "induced_drag": ("CD",),
    "lever_arm": ("Cm", "C_twist", "Cm_alpha", "Cm_q"),
    "root_loads": ("C_shear", "C_bend", "Cl_p"),
    "dimensional": ("F_ZW", "M_alpha", "L_p", "L_beta", "N_beta", "N_r", "F_YV"),
    "tail": ("L_p", "N_beta", "F_YV"),
    "camber": ("CD", "Cm", "C_twist", "C_shear"),
}
#: Ridge penalty of the coefficient fit, relative to the mean diagonal of ``B^T B``: keeps
#: nearly collinear bases (a and a*arm at small sweep) well conditioned; negligible otherwise.
RIDGE = 1e-10

_COL = {c: i for i, c in enumerate(FEATURE_COLUMNS)}
#: Smallest correction sd (in label sd) that ``scale_residuals`` scales to unit: below it
#: the prior is exact to rounding, and dividing would make the networks learn its noise.
SCALE_FLOOR = 1e-6


def quantities(x: np.ndarray) -> dict[str, np.ndarray]:
    """The closed-form building blocks of ``x[n, 12]`` (``FEATURE_COLUMNS``, table units)."""
    f = {c: x[:, i] for c, i in _COL.items()}
    ar, lam = f["AR"], f["taper"]
    tan_l = np.tan(np.radians(f["sweep"]))
    alpha, twist, dihedral = (np.radians(f[c]) for c in ("alpha", "twist", "dihedral"))
    a = 2.0 * np.pi * ar / (2.0 + np.sqrt(4.0 + ar**2 * (1.0 + tan_l**2)))
    poly = 1.0 + lam + lam**2
    q_s = f["q"] * f["S"]
    span = 2.0 * f["b"]
    return {
        "a": a, "tan": tan_l, "G": dihedral, "cl_a": a * alpha, "cl_t": a * twist,
        "eta": (1.0 + 2.0 * lam) / (3.0 * (1.0 + lam)),
        "arm": ar * (1.0 + lam) * (1.0 + 2.0 * lam) / (8.0 * poly) * tan_l,
        "m_lam": (1.0 - lam) * (1.0 + 2.0 * lam) / (8.0 * poly),
        "roll": (1.0 + 3.0 * lam) / (1.0 + lam),
        "pi_ar": np.pi * ar, "qS": q_s, "qSB": q_s * span, "qSc": q_s * f["mac"],
        "qSBB_V": q_s * span**2 / f["V"], "qS_V": q_s / f["V"],
        "q": f["q"], "q_V": f["q"] / f["V"], "one": np.ones(len(x)),
        "c_r": f["c_r"],
    }


def _quadratic(k: dict, scale: np.ndarray) -> list[np.ndarray]:
    return [scale * k["cl_a"] ** 2, scale * k["cl_a"] * k["cl_t"], scale * k["cl_t"] ** 2]


def _lift_moment(k: dict) -> list[np.ndarray]:
    return [k[s] * k[m] for s in ("cl_a", "cl_t") for m in ("arm", "m_lam", "one")] + [k["one"]]


#: target -> its basis ``B_j(x)`` as a list of [n] columns.
BASES: dict[str, Callable[[dict], list[np.ndarray]]] = {
    "CL": lambda k: [k["cl_a"], k["cl_t"], k["a"], k["one"]],
    "CD": lambda k: [*_quadratic(k, 1.0 / k["pi_ar"]), k["one"]],
    "Cm": _lift_moment,
    "C_twist": _lift_moment,
    "Cm_alpha": lambda k: [k["a"] * k["arm"], k["a"] * k["m_lam"], k["a"], k["one"]],
    "Cm_q": lambda k: [k["a"] * k["arm"] ** 2, k["a"] * k["arm"], k["a"], k["one"]],
    "C_shear": lambda k: [k["cl_a"], k["cl_t"], k["one"]],
    "C_bend": lambda k: [k["eta"] * k["cl_a"], k["eta"] * k["cl_t"], k["one"]],
    "Cl_p": lambda k: [k["a"] * k["roll"], k["a"], k["one"]],
    "F_ZW": lambda k: [k["qS_V"] * k["a"], k["one"]],
    "M_alpha": lambda k: [k["qSc"] * k["a"] * k["arm"], k["qSc"] * k["a"] * k["m_lam"], k["qSc"] * k["a"],
                          k["one"]],
    "L_p": lambda k: [k["qSBB_V"] * k["a"] * k["roll"], k["qSBB_V"] * k["a"], k["one"]],
    "L_beta": lambda k: [k["qSB"] * k["a"] * k["G"], k["qSB"] * k["cl_a"] * k["tan"], k["qSB"] * k["cl_a"],
                         k["qSB"] * k["cl_t"], k["one"]],
    "N_beta": lambda k: [*_quadratic(k, k["qSB"]), k["qSB"], k["q"], k["one"]],
    "N_r": lambda k: [*_quadratic(k, k["qSBB_V"]), k["qSBB_V"], k["q_V"], k["one"]],
    "F_YV": lambda k: [k["qS_V"] * k["a"] * k["G"] ** 2, k["qS_V"] * k["cl_a"] ** 2, k["qS_V"], k["q_V"],
                       k["one"]],
}


#: target -> the ``tail`` group's columns (no constant: ``target_basis`` adds one when
#: no other group gives the target a basis).
TAIL_BASES: dict[str, Callable[[dict], list[np.ndarray]]] = {
    "N_beta": lambda k: [k["q"] * k["c_r"], k["q"] * k["G"], k["q"] * k["cl_a"], k["q"] * k["cl_t"],
                         k["qSB"] * k["cl_a"] * k["G"], k["qSB"] * k["cl_t"] * k["G"],
                         *_quadratic(k, k["qSB"] * k["tan"])],
    "F_YV": lambda k: [k["q_V"] * k["G"], k["q_V"] * k["cl_a"], k["q_V"] * k["cl_t"], k["q_V"] * k["c_r"]],
    "L_p": lambda k: [k["q_V"], k["q_V"] * k["c_r"]],
}


#: target -> the ``camber`` group's columns (no constant).
CAMBER_BASES: dict[str, Callable[[dict], list[np.ndarray]]] = {
    "CD": lambda k: [k["a"] * k["cl_a"] / k["pi_ar"], k["a"] * k["cl_t"] / k["pi_ar"], k["a"] ** 2 / k["pi_ar"]],
    "Cm": lambda k: _camber_moment(k),
    "C_twist": lambda k: _camber_moment(k),
    "C_shear": lambda k: [k["a"], k["cl_a"] * k["G"] ** 2, k["a"] * k["G"] ** 2],
}


def _camber_moment(k: dict) -> list[np.ndarray]:
    return [k["a"] * k["arm"], k["a"] * k["m_lam"], k["a"], k["cl_a"] * k["G"], k["cl_t"] * k["G"], k["a"] * k["G"],
            k["cl_a"] * k["arm"] * k["G"]]


#: group -> the columns it adds to a target another group already gives a basis.
EXTRA_BASES = {"tail": TAIL_BASES, "camber": CAMBER_BASES}


def target_basis(k: dict, target: str, groups) -> list[np.ndarray]:
    """The columns of ``target``'s basis from the ``quantities`` ``k`` under ``groups``:
    the base group's basis (``BASES``; a constant alone where no base group is on), then
    the columns of each extra group (``EXTRA_BASES``) that covers the target."""
    cols = list(BASES[target](k)) if any(target in GROUPS[g] for g in groups if g not in EXTRA_BASES) else []
    extra = [c for g in groups if g in EXTRA_BASES and target in EXTRA_BASES[g] for c in EXTRA_BASES[g][target](k)]
    if extra and not cols:
        cols = [k["one"]]
    return cols + extra


def check_groups(names) -> tuple[str, ...]:
    """``names`` as a tuple in ``GROUPS`` order; ``ValueError`` naming an unknown or repeated group."""
    names = list(names)
    unknown = [n for n in names if n not in GROUPS]
    if unknown:
        raise ValueError(f"unknown physics prior {', '.join(map(repr, unknown))} (priors: {', '.join(GROUPS)})")
    if len(set(names)) != len(names):
        raise ValueError(f"physics priors named twice: {names}")
    return tuple(g for g in GROUPS if g in names)


def basis(x: np.ndarray, target: str, groups=tuple(GROUPS)) -> np.ndarray:
    """``B_j(x)[n, k]`` of one target under ``groups`` (default: every group)."""
    return np.column_stack(target_basis(quantities(np.asarray(x, dtype=np.float64)), target, groups))


class PhysicsPrior:
    """Fitted baselines of the targets of some ``GROUPS``; zero for every other target.

    >>> prior = PhysicsPrior(("lever_arm", "lift_slope")).fit(x_train, y_train)
    >>> base = prior.predict(x)       # [n, 16], physical units; 0 where no prior
    """

    def __init__(self, groups, coefficients: dict[str, np.ndarray] | None = None, centre=None, scale=None):
        self.groups = check_groups(groups)
        if not self.groups:
            raise ValueError("a physics prior needs at least one group")
        self.targets = tuple(t for t in TARGET_COLUMNS if any(t in GROUPS[g] for g in self.groups))
        self.coefficients = {} if coefficients is None else {t: np.asarray(c, np.float64)
                                                             for t, c in coefficients.items()}
        #: the baselines' training mean [16]: ``offset`` is centred so the residual targets are too
        self.centre = None if centre is None else np.asarray(centre, np.float64)
        #: ``[16]``: what the learned correction is divided by, in standardised label units
        #: (``train.prior_scaling = "residual"``; None: 1, the labels' own sd)
        self.scale = None if scale is None else np.asarray(scale, np.float64)

    def fit(self, x: np.ndarray, y: np.ndarray) -> "PhysicsPrior":
        """Least-squares coefficients of each target's basis on ``x[n, 12]``, ``y[n, 16]``
        (columns scaled to unit RMS for the solve, a relative ridge ``RIDGE``)."""
        x = np.asarray(x, dtype=np.float64)
        k = quantities(x)
        self.coefficients = {}
        for t in self.targets:
            b = np.column_stack(target_basis(k, t, self.groups))
            rms = np.sqrt(np.mean(b**2, axis=0))
            rms[rms == 0] = 1.0
            bs = b / rms
            gram = bs.T @ bs
            gram[np.diag_indices_from(gram)] += RIDGE * np.trace(gram) / len(gram)
            self.coefficients[t] = np.linalg.solve(gram, bs.T @ y[:, TARGET_COLUMNS.index(t)]) / rms
        self.centre = self.predict(x).mean(axis=0)
        return self

    def offset(self, x: np.ndarray, std: np.ndarray) -> np.ndarray:
        """The centred baselines in standardised target units, ``(prior(x) - centre) / std``:
        what a network's standardised output is added to."""
        if self.centre is None:
            raise ValueError("the physics prior is not fitted")
        return (self.predict(x) - self.centre) / std

    def scale_residuals(self, z: np.ndarray, x: np.ndarray, std: np.ndarray) -> "PhysicsPrior":
        """Set ``scale``: the training sd of each prior target's correction
        ``z - offset(x, std)`` (standardised training labels ``z``), 1 for the others."""
        r = np.ones(len(TARGET_COLUMNS))
        sd = (z - self.offset(x, std)).std(axis=0)
        for t in self.targets:
            j = TARGET_COLUMNS.index(t)
            # a prior exact to rounding leaves no correction to learn: keep the labels' scale
            r[j] = sd[j] if sd[j] > SCALE_FLOOR else 1.0
        self.scale = r
        return self

    def learned(self, z: np.ndarray, x: np.ndarray, std: np.ndarray) -> np.ndarray:
        """What the models learn from standardised labels ``z[n, 16]``: the scaled correction."""
        c = z - self.offset(x, std)
        return c if self.scale is None else c / self.scale

    def restore(self, c: np.ndarray, x: np.ndarray, std: np.ndarray, index=slice(None)) -> np.ndarray:
        """Standardised outputs from the models' corrections ``c[..., n, k]`` (targets ``index``)."""
        s = 1.0 if self.scale is None else self.scale[index]
        return c * s + self.offset(x, std)[:, index]

    def predict(self, x: np.ndarray) -> np.ndarray:
        """The baselines ``[n, 16]`` in ``TARGET_COLUMNS`` order (physical units)."""
        x = np.asarray(x, dtype=np.float64)
        if set(self.coefficients) != set(self.targets):
            raise ValueError("the physics prior is not fitted (or its coefficients do not match its groups)")
        out = np.zeros((len(x), len(TARGET_COLUMNS)))
        k = quantities(x)
        for t in self.targets:
            out[:, TARGET_COLUMNS.index(t)] = np.column_stack(target_basis(k, t, self.groups)) @ self.coefficients[t]
        return out
