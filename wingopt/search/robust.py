"""Decoded conformal bounds, the five hard screens and the three objectives (paper App. E).

Arrays are per geometry and speed: ``lo, hi[n, K, 16]`` are the interval bounds of the
16 targets (``TARGET_COLUMNS``) at the trimmed operating points, ``qS[n, K]`` is dynamic
pressure times wing area, ``d20[n, K]`` the support score of each point.

Decoding (paper App. C): lift ``L = C_L qS``, drag ``D = C_D qS``; a load that can change
sign has the conservative magnitude ``|Q|^U = K max(|C^L|, |C^U|)`` (paper Eq. C6), with
``K = qS`` (shear), ``qS 2b`` (bending) and ``qS mac`` (twist).

Screens, each required at every speed (paper Eq. E2-E6):

``lift``     ``max(|L^L - W|, |L^U - W|) <= tau W``
``signs``    upper bounds of ``Cm_alpha``, ``Cl_p`` and ``Cm_q`` below zero
``support``  ``d20 <= `` the calibration support limit (``None``: no limit)
``shear``    ``max(|C_shear^L|, |C_shear^U|) <=`` the training limit
``twist``    ``max(|C_twist^L|, |C_twist^U|) <=`` the training limit

Objectives (paper Eq. E7-E9): ``J_D = sum_k w_k D_k^U``, ``J_B = max_k |M_bend,k|^U`` and the
directional deficit with declared margins ``tau_beta``, ``tau_r`` [-] (standard body axes:
``N_beta > 0`` and ``N_r < 0`` are the desired signs)

``J_dir = max_k max(0, tau_beta - N_beta,k^L / s_Nbeta, tau_r + N_r,k^U / s_Nr)``;

``tau = 0`` is the paper's Eq. E9 as written: it penalises ``N_beta^L < 0`` and ``N_r^U > 0``,
the same desired signs as here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wingopt.conventions import TARGET_COLUMNS

SCREENS: tuple[str, ...] = ("lift", "signs", "support", "shear", "twist")
OBJECTIVES: tuple[str, ...] = ("J_D", "J_B", "J_dir")
SIGN_TARGETS: tuple[str, ...] = ("Cm_alpha", "Cl_p", "Cm_q")

_T = {t: j for j, t in enumerate(TARGET_COLUMNS)}


@dataclass(frozen=True)
class Limits:
    """The hard-constraint thresholds of one screening scenario."""

    weight: float
    lift_tolerance: float
    shear: float
    twist: float
    support: float | None

    def as_dict(self) -> dict:
        return {"weight": self.weight, "lift_tolerance": self.lift_tolerance, "shear": self.shear,
                "twist": self.twist, "support": self.support}


def magnitude_bound(lo, hi) -> np.ndarray:
    """``max(|lo|, |hi|)``: the largest magnitude inside ``[lo, hi]`` (paper Eq. C6)."""
    return np.maximum(np.abs(lo), np.abs(hi))


def lift_error(lo, hi, qS, weight: float) -> np.ndarray:
    """Worst relative lift mismatch ``max(|L^L - W|, |L^U - W|) / W`` per point."""
    L_lo, L_hi = lo[..., _T["CL"]] * qS, hi[..., _T["CL"]] * qS
    return np.maximum(np.abs(L_lo - weight), np.abs(L_hi - weight)) / weight


def point_screens(lo, hi, d20, qS, limits: Limits) -> dict[str, np.ndarray]:
    """Each screen's pass mask per point ``[n, K]``."""
    out = {
        "lift": lift_error(lo, hi, qS, limits.weight) <= limits.lift_tolerance,
        "signs": np.all(hi[..., [_T[t] for t in SIGN_TARGETS]] < 0.0, axis=-1),
        "support": np.ones(d20.shape, bool) if limits.support is None else d20 <= limits.support,
        "shear": magnitude_bound(lo[..., _T["C_shear"]], hi[..., _T["C_shear"]]) <= limits.shear,
        "twist": magnitude_bound(lo[..., _T["C_twist"]], hi[..., _T["C_twist"]]) <= limits.twist,
    }
    return out


def screens(lo, hi, d20, qS, limits: Limits, trimmed) -> dict[str, np.ndarray]:
    """Each screen's pass mask per geometry ``[n]`` (at every speed; an untrimmable
    geometry passes none), and ``all``, their intersection."""
    trimmed = np.asarray(trimmed, bool)
    out = {k: v.all(axis=1) & trimmed for k, v in point_screens(lo, hi, d20, qS, limits).items()}
    out["all"] = np.logical_and.reduce([out[k] for k in SCREENS])
    return out


@dataclass(frozen=True)
class Directional:
    """The directional deficit's scales ``s_n_beta`` [N m/rad], ``s_n_r`` [N m s/rad] and
    required margins ``tau_beta``, ``tau_r`` [-] (in units of the scales; 0: paper Eq. E9)."""

    s_n_beta: float
    s_n_r: float
    tau_beta: float
    tau_r: float

    @classmethod
    def of(cls, record: dict) -> "Directional":
        """From a scales record (``search.certificate``'s ``scales``, ``training_scales``)."""
        return cls(*(float(record[k]) for k in ("s_n_beta", "s_n_r", "tau_beta", "tau_r")))

    def deficit(self, n_beta_lo, n_r_hi) -> np.ndarray:
        """``max(0, tau_beta - N_beta^L / s_Nbeta, tau_r + N_r^U / s_Nr)`` per point."""
        return np.maximum.reduce([np.zeros(np.shape(n_beta_lo)), self.tau_beta - n_beta_lo / self.s_n_beta,
                                  self.tau_r + n_r_hi / self.s_n_r])


def objectives(lo, hi, qS, qSB, weights, d: Directional) -> np.ndarray:
    """``J[n, 3]`` = (J_D [N], J_B [N m], J_dir [-]); ``qS, qSB[n, K]`` are the decoding
    factors ``qS`` [N] and ``qS 2b`` [N m] (``wingopt.conventions.decoding_factors``), ``d``
    the directional scales and margins."""
    w = np.asarray(weights, float)
    J_D = (hi[..., _T["CD"]] * qS) @ w
    bend = qSB * magnitude_bound(lo[..., _T["C_bend"]], hi[..., _T["C_bend"]])
    J_B = bend.max(axis=1)
    deficit = d.deficit(lo[..., _T["N_beta"]], hi[..., _T["N_r"]])
    return np.column_stack([J_D, J_B, deficit.max(axis=1)])


def realised_objectives(y, qS, qSB, weights, d: Directional) -> np.ndarray:
    """The objectives of solver outputs ``y[n, K, 16]`` (an interval of zero width)."""
    return objectives(y, y, qS, qSB, weights, d)
