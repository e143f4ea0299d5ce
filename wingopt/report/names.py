"""What the report calls things: the display names of the models, interval methods,
partitions, screens, constraints and roles, and the paper's orders of the external
methods (Table 10) and of the sensitivity scenarios (Table G3). Shared by the sections'
tables and figures and by the page's summary."""

from __future__ import annotations

MODEL_NAMES = {"physics_ensemble": "Physics ensemble", "physics_single": "Physics single", "lightgbm": "LightGBM",
               "compact_mlp": "Compact MLP", "ridge": "Ridge"}
METHOD_NAMES = {"raw": "Raw ensemble", "marginal": "Marginal normalised", "global_joint": "Global joint",
                "support_mondrian": "Support-Mondrian"}
#: The shift-aware certificates of ``calibrate.shift_methods`` (wingopt.calibration.shift).
SHIFT_METHOD_NAMES = {"support_normalised": "Support-normalised", "weighted_joint": "Weighted joint"}
EXTERNAL_METHOD_NAMES = {"raw_95": "Raw ensemble 95%", "global_joint_90": "Global joint 90%",
                         "global_joint_95": "Global joint 95%", "support_mondrian_95": "Support-Mondrian 95%"}
PARTITION_NAMES = {"train": "Training", "validation": "Validation", "calibration": "Calibration",
                   "id_test": "ID test", "hidden": "Hidden candidate pool", "ood": "Structured OOD"}
SCREEN_NAMES = {"lift": "Robust lift at all speeds", "signs": "Derivative signs at all speeds",
                "support": "Support at all speeds", "shear": "Root-shear limit at all speeds",
                "twist": "Root-twist limit at all speeds", "all": "All hard constraints",
                "nondominated": "Nondominated geometries", "frozen": "Frozen representatives"}
CONSTRAINT_NAMES = {"lift": "Lift within the tolerance of W", "signs": "Cm_alpha < 0, Cl_p < 0 and Cm_q < 0",
                    "support": "Input-state support below the frozen limit",
                    "shear": "Root-shear coefficient below its frozen limit",
                    "twist": "Root-twist coefficient below its frozen limit",
                    "all": "All hard constraints simultaneously"}
ROLE_NAMES = {"min_drag": "Minimum drag", "min_bending": "Minimum bending",
              "min_directional": "Best directional compromise", "knee": "Balanced knee", "diverse": "Diverse Pareto"}
NAMED_ROLES = ("min_drag", "min_bending", "min_directional", "knee")
#: Role names short enough for a planform's title.
SHORT_ROLES = {"min_drag": "min drag", "min_bending": "min bending", "min_directional": "best directional",
               "knee": "knee", "diverse": "diverse"}
#: The objective of each minimum role.
ROLE_OBJECTIVES = {"min_drag": "J_D", "min_bending": "J_B", "min_directional": "J_dir"}
DECODED_NAMES = {"L": "Lift", "D": "Drag", "F_root": "Root shear", "M_bend": "Root bending", "M_twist": "Root twist"}


def method_name(key: str) -> str:
    """The display name of an interval method: one of the paper's or a shift-aware one."""
    return SHIFT_METHOD_NAMES.get(key, METHOD_NAMES.get(key, key))


def method_order(key: str) -> tuple[int, str]:
    """The paper's order of the frozen interval methods (Table 10)."""
    names = list(EXTERNAL_METHOD_NAMES)
    return (names.index(key) if key in names else len(names), key)


def scenario_order(key: str, v: dict) -> tuple:
    """Paper G3's order: mean-only, global levels, without support, lift tolerances, loads."""
    lim = v.get("limits", {})
    for i, prefix in enumerate(("mean_only", "global_joint_", "no_support_limit", "lift_tolerance_", "load_q",
                                "directional_margin_")):
        if key.startswith(prefix):
            return (i, v.get("level") or 0.0, lim.get("lift_tolerance", 0.0), lim.get("shear", 0.0), key)
    return (9, key)


def scenario_name(key: str, v: dict) -> str:
    """The row name of a sensitivity scenario (Table G3)."""
    lim = v.get("limits", {})
    if key == "mean_only":
        return "Mean-only bounds"
    if key == "no_support_limit":
        return f"{v['level']:.0%} without support limit"
    if key.startswith("global_joint_"):
        return f"Global joint {v['level']:.0%}"
    if key.startswith("lift_tolerance_"):
        return f"Lift tolerance {lim.get('lift_tolerance', 0):.0%}"
    if key.startswith("load_q"):
        return f"Load limits Q{key[len('load_q'):]}"
    if key == "directional_margin_0":
        return "Directional margin τ = 0 (paper Eq. E9)"
    return key


def role_label(roles: list[str]) -> str:
    """A design's role names, joined by " + "."""
    return " + ".join(ROLE_NAMES[r] for r in roles)
