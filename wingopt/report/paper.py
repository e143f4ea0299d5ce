"""The paper's published numbers, transcribed from its LaTeX source
(``shared/seed/000_387cd23dcf9c983c.txt``) for the report's side-by-side tables.

Nothing here is computed; each constant names the table or section it comes from.
The paper's study: 150,000 Tornado cases on a 20 x 40 lattice, 16,384 Sobol geometries.
"""

from __future__ import annotations

from wingopt.conventions import PAPER_CASES, PAPER_PARTITIONS

N_CASES = PAPER_CASES
PARTITIONS = PAPER_PARTITIONS  # Table 4 (tab:frozen_splits): rows per partition

LATTICE = (20, 40)
N_GEOMETRIES = 16_384
N_DESIGNS = 20
N_RUNS = 60

#: Table 5 (tab:model_benchmark): validation NRMSE, boundary sign accuracy, rank statistic,
#: selection score, ID-test and structured-OOD NRMSE.
BENCHMARK = {
    "physics_ensemble": (0.02181, 0.93250, 0.99976, 0.03197, 0.02234, 0.05951),
    "physics_single": (0.02651, 0.92377, 0.99962, 0.03801, 0.02692, 0.06555),
    "lightgbm": (0.03323, 0.91098, 0.99978, 0.04661, 0.03326, 0.08651),
    "compact_mlp": (0.03644, 0.89812, 0.99903, 0.05187, 0.03690, 0.07670),
    "ridge": (0.24585, 0.80464, 0.99656, 0.27567, 0.24662, 0.35830),
}

#: Fig. 8 (fig:training_history) caption: last scaled validation RMSE.
FINAL_VALIDATION_RMSE = {"physics_ensemble": 0.02230, "compact_mlp": 0.03700}

#: Table 6 (tab:conformal_coverage), 95%: ID / OOD joint coverage, ID / OOD mean normalised width.
COVERAGE = {
    "raw": (0.1751, 0.1168, 0.0625, 0.0967),
    "marginal": (0.5829, 0.2781, 0.0817, 0.1093),
    "global_joint": (0.9471, 0.7381, 0.1733, 0.2316),
    "support_mondrian": (0.9497, 0.9108, 0.1763, 0.3599),
}

#: Table 7 (tab:constraint_screening): geometries passing each screen at all three speeds.
SCREENING = {"lift": 4_747, "signs": 16_384, "support": 13_418, "shear": 11_519, "twist": 13_365,
             "all": 2_998, "nondominated": 198, "frozen": 20}

#: Table 8 (tab:representative_wings): id, c_r [m], 2b [m], taper, sweep [deg],
#: J_D [N], J_B [kN m], J_dir (conservative 95%).
REPRESENTATIVES = {
    "min_drag": (3055, 0.702, 19.863, 0.400, 2.194, 29.81, 14.03, 1.561),
    "min_bending": (12349, 1.092, 10.255, 0.528, 0.639, 105.19, 7.20, 0.456),
    "min_directional": (16074, 1.151, 10.415, 0.385, 2.842, 101.32, 7.66, 0.357),
    "knee": (6996, 0.900, 15.210, 0.318, 2.898, 48.45, 10.01, 0.768),
}

#: §4.5.1 and App. F, Table F1 (tab:external_target_metrics_appendix): NRMSE and R^2 per target on the 60 runs.
TARGETS = {
    "CL": (0.0235, 0.99945), "CD": (0.0357, 0.99873), "Cm": (0.0166, 0.99973), "Cm_alpha": (0.0158, 0.99975),
    "Cl_p": (0.0257, 0.99934), "Cm_q": (0.0147, 0.99978), "F_YV": (0.0243, 0.99941), "F_ZW": (0.0241, 0.99942),
    "M_alpha": (0.0188, 0.99964), "L_beta": (0.0135, 0.99982), "N_beta": (0.0261, 0.99932),
    "L_p": (0.0156, 0.99976), "N_r": (0.0310, 0.99904), "C_shear": (0.0339, 0.99885),
    "C_bend": (0.0284, 0.99920), "C_twist": (0.0175, 0.99970),
}
TARGETS_SUMMARY = {"nrmse_mean": 0.0228, "nrmse_median": 0.0238, "r2_min": 0.9987, "r2_mean": 0.9994}

#: Table 9 (tab:external_dimensional_accuracy): MAE, RMSE, relative MAE [%], coverage [%].
DIMENSIONAL = {
    "L": (35.336, 45.784, 0.60, 100.00), "D": (0.726, 1.215, 1.33, 96.67),
    "F_root": (28.705, 36.000, 0.98, 100.00), "M_bend": (81.75, 113.09, 0.82, 100.00),
    "M_twist": (0.0581, 0.0796, 0.67, 100.00),
}

#: Table 10 (tab:external_conformal_coverage): covered runs of 60.
EXTERNAL_COVERAGE = {"raw_95": 10, "global_joint_90": 57, "global_joint_95": 58, "support_mondrian_95": 58}
MARGINAL_COVERAGE_95 = 0.9979

#: Table 11 (tab:external_constraint_success): passing runs of 60.
CONSTRAINTS = {"lift": 60, "signs": 60, "support": 60, "shear": 60, "twist": 60, "all": 60}
LIFT_ERROR_MAX = 0.0240

#: Table 12 (tab:principal_external_objectives): (realised, bound) of drag [N],
#: bending [kN m] and directional deficit for the named four.
OBJECTIVES = {
    "min_drag": ((27.15, 29.81), (13.38, 14.03), (1.363, 1.561)),
    "min_bending": ((100.29, 105.19), (7.02, 7.20), (0.274, 0.456)),
    "min_directional": ((98.16, 101.32), (7.25, 7.66), (0.281, 0.357)),
    "knee": ((45.18, 48.45), (9.66, 10.01), (0.684, 0.768)),
}
#: §4.5.3–4.5.4: objective bounds met (of 20) and realised nondominated designs.
BOUNDS_OK = {"drag": 20, "bending": 20, "directional": 20}
NONDOMINATED = 19

#: Table G3 (tab:optimization_sensitivity_appendix): hard-feasible and nondominated geometries.
SENSITIVITY = {
    "mean_only": (9_409, 363), "global_joint_90": (5_736, 271), "global_joint_95": (2_998, 198),
    "no_support_limit": (3_077, 200), "lift_tolerance_3": (40, 24), "lift_tolerance_5": (2_998, 198),
    "lift_tolerance_7": (7_078, 294), "load_q90": (2_170, 166), "load_q95": (2_998, 198),
    "load_q99": (4_031, 201),
}

#: App. G text: the baseline is global joint 95%, lift tolerance 5%, Q95 load limits and
#: the calibration-p95 support limit. Each G3 row as (method, level, lift tolerance,
#: load percentile, support limit applied), for matching a study's scenario to it.
BASELINE = ("global_joint", 0.95, 0.05, 95.0, True)
SENSITIVITY_SETTINGS = {
    "mean_only": ("mean", None, 0.05, 95.0, True),
    "global_joint_90": ("global_joint", 0.90, 0.05, 95.0, True),
    "global_joint_95": BASELINE,
    "no_support_limit": ("global_joint", 0.95, 0.05, 95.0, False),
    **{f"lift_tolerance_{t}": ("global_joint", 0.95, t / 100, 95.0, True) for t in (3, 5, 7)},
    **{f"load_q{q}": ("global_joint", 0.95, 0.05, float(q), True) for q in (90, 95, 99)},
}
SUPPORT_PERCENTILE = 95.0

#: App. A (tab:solver_settings_appendix, tab:fixed_aircraft_appendix).
SOLVER = "Tornado vortex-lattice method (MATLAB), derivatives through MATLAB Aero.FixedWing"
ALTITUDE_M = 1200.0
RHO = 1.089960964052

#: §4.3 and Fig. 18 (fig:directional_sign_coexistence): training shares with N_beta > 0, N_r < 0 and
#: both (the signs the paper desires, in its stated convention), and hidden candidates certified
#: for each at 95%.
DIRECTIONAL = {"train_n_beta": 0.2463, "train_n_r": 0.7366, "train_both": 0.006356,
               "hidden_n_beta": 0.1465, "hidden_n_r": 0.6861, "hidden_both": 0.0}
#: App. E, the text of Eq. E9: training medians of |N_beta| [N m/rad] and |N_r| [N m s/rad].
DIRECTIONAL_SCALES = {"s_n_beta": 331.510327996717, "s_n_r": 44.1025032240466}
#: §4.3 text and Table 8: the range of J_dir over the named representatives.
J_DIR_NAMED = (0.357, 1.561)

#: §4.1: the weak correlation of the ensemble spread with the absolute ID error (range over targets).
SPREAD_ERROR = (0.067, 0.304)

#: §4.3 text (under Table 7): the front's range of the conservative weighted drag J_D [N]
#: and of the worst conservative root-bending proxy J_B [kN m].
FRONT_RANGES = {"J_D": (29.81, 105.19), "J_B": (7.20, 15.44)}

#: App. D, the text after Eq. D7: the global max-score conformal quantiles at 90% and 95%
#: (the 95% one also in §3.8 after Eq. 14), and the 95% support-Mondrian quantiles of the
#: four support bins, best-supported to most distant.
QUANTILES = {"global_90": 2.71379, "global_95": 3.33918}
SUPPORT_QUANTILES_95 = (2.85234, 3.34180, 3.92571, 5.96246)
#: App. D, the text before Eq. D7 (§3.9 gives them to five decimals): the calibration
#: d20 percentiles that bound the support bins; p95 is the support limit (Eq. 15, Eq. E4).
SUPPORT_THRESHOLDS = {"p50": 1.195406, "p80": 1.283027, "p95": 1.381042}
#: §4.2, the text of Fig. 13 (fig:support_ecdf): OOD rows, those in the most distant
#: support bin, and the largest d20 of the OOD and of the calibration rows.
OOD_ROWS = 12_000
OOD_FAR_BIN = 7_163
SUPPORT_MAX = {"ood": 2.683, "calibration": 1.687}

#: App. G, the text under Table G3: the root-shear and root-twist coefficient limits
#: (training percentiles) at Q90, Q95 (the baseline; §3.10 and Eqs. E5–E6) and Q99.
LOAD_LIMITS = {"q90": (0.438288, 0.0020535), "q95": (0.465921, 0.0022071), "q99": (0.502253, 0.0025068)}

#: §4.4, the text of Fig. 20 (fig:representative_trim_angles): trim angles [deg] of the
#: named four at 38 m/s (minimum drag 5.14 to minimum bending 7.31) and their range at
#: 52 m/s, and the largest worst-case relative lift error of their 95% lift intervals.
TRIM_38 = {"min_drag": 5.14, "min_bending": 7.31}
TRIM_RANGE_52 = (1.73, 2.81)
NAMED_LIFT_ERROR_MAX = 0.0470

#: §4.5, first paragraph: the largest absolute difference between the 60 operating points
#: and the frozen simulator inputs.
INPUT_MISMATCH_MAX = 5.0e-10
#: §4.5.2 text: the smallest per-target coverage of the global 95% interval over the 60 runs.
TARGET_COVERAGE_MIN = 0.9667
#: §4.5.2 text (under Table 10): the two joint misses of the global 95% interval, each
#: (design, V [m/s], target, solver value, upper bound); both lie above the upper bound.
GLOBAL_95_MISSES = ((12349, 38.0, "CD", 0.0199305, 0.0196182), (16074, 38.0, "CD", 0.0196731, 0.0196406))
#: §4.5.3 text: the smallest realised directional deficit, and its design.
REALISED_J_DIR_MIN = (12349, 0.274)
#: §4.5.4 and Fig. 26 (fig:external_realized_pareto): the one frozen design dominated after
#: the solver runs, and the design that dominates it.
REALISED_DOMINATED = (13595, 8371)
