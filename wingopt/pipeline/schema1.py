"""Lock schema 1's hashing rules, frozen as data: what ``wingopt lock migrate`` needs to
rewrite a schema-1 lock and what the lock needs to check a migrated entry
(``wingopt.pipeline.migrate``). Nothing else uses them: schema 2 hashes every definition
and setting as it is. A leaf module (hashing only)."""

from __future__ import annotations

from wingopt.pipeline.hashing import params_hash

#: Schema 1's ``added_later`` of each stage (stages.toml before schema 2), in the order
#: they were added.
V1_ADDED_LATER: dict[str, tuple[str, ...]] = {
    "search": ("solver", "target_calibration", "train", "split.validation_features", "split.validation_labels",
               "split.calibration_features", "split.calibration_labels", "acquired", "acquisition_model",
               "acquisition_intervals", "rounds"),
    "freeze": ("challenger_designs", "challenger_operating_points", "challenger_bounds", "audit_designs",
               "audit_operating_points", "audit_bounds", "search.acquisition_intervals"),
    "verify": ("freeze.challenger_designs", "freeze.challenger_operating_points", "freeze.challenger_bounds",
               "challenger_truth", "challenger_objectives", "freeze.audit_designs", "freeze.audit_operating_points",
               "freeze.audit_bounds", "audit_truth", "audit_objectives", "polar"),
}

#: Schema 1's settings added later, by params section, with the default at which they
#: were left out of the dump (so of the params hash).
V1_LATER_SETTINGS: dict[str, dict[str, object]] = {
    "ingest": {"drag": "as_given"},
    "search": {"target_calibration": 0, "acquisition_rounds": 0, "acquisition_batch": 64,
               "acquisition_calibration_share": 0.25, "acquisition_epochs": 15, "acquisition_budget": "equal"},
    "freeze": {"audit": 200, "audit_seed": 0},
    "solver": {"drag": "induced", "section_model": "xlarge"},
    "train": {"prior_scaling": "label", "aero_inputs": "similarity"},
}


def v1_params(params: dict, added_sections=()) -> dict:
    """Schema 1's dump of schema-2 ``params``: the sections it lacked left out, each later
    setting at its default left out."""
    out = {}
    for sec, vals in params.items():
        if sec in added_sections:
            continue
        later = V1_LATER_SETTINGS.get(sec, {})
        out[sec] = {k: v for k, v in vals.items() if not (k in later and v == later[k])}
    return out


def v2_section(section: str, recorded: dict) -> dict:
    """A params section as schema 1 recorded it, at schema 2: each later setting it left
    out at its default filled in (the inverse of :func:`v1_params` for one section)."""
    return {**V1_LATER_SETTINGS.get(section, {}), **recorded}


def v1_definition_hash(stage, skip=()) -> str:
    """Schema 1's definition hash of ``stage`` (a ``StageDef``) without the outputs, inputs
    and params sections ``skip``; ``optional`` hashed only where set."""
    d = stage.model_dump(mode="json")
    d["outputs"] = [{k: v for k, v in o.items() if k != "optional" or v} for o in d["outputs"]
                    if o["name"] not in skip]
    d["inputs"] = [i for i in d["inputs"] if i not in skip]
    d["params"] = [p for p in d["params"] if p not in skip]
    return params_hash(d)


def v1_definition_hashes(stage) -> set[str]:
    """The definition hashes schema 1 accepted as current for ``stage``: its own, and each
    earlier one, without the ``added_later`` names from some point of that list on."""
    later = V1_ADDED_LATER.get(stage.name, ())
    return {v1_definition_hash(stage, set(later[k:])) for k in range(len(later) + 1)}
