"""The seal policy: every rule of the information-access protocol (docs/pipeline.md,
"Seals and the information-access rules"), by concern:

* **Definitions** (:func:`check_output_policy`, :func:`check_stage_access`,
  :func:`check_graph`): what ``stages.toml`` may declare; the definition models call them.
* **Reads** (:func:`check_read`, :func:`check_inputs`, :func:`refuse_unrecorded`,
  :func:`source_seals`, :func:`check_source_cases`): whether a stage may read an input,
  however it arrived.
* **Outputs** (:func:`output_seals`, :func:`check_partition_cases`): the labels and
  ancestry an output inherits; sealed cases keep their role in a new partition.
* **Re-runs** (:func:`refuse_rerun`, :func:`redo_hint`, :func:`record_unseal`,
  :func:`spent_by`, :func:`refuse_same_seed`): what may run again once test labels were
  read, designs frozen or results verified; test labels are handed over once.

Each refusal is a ``SealError`` whose message starts with its rule's name.
"""

from __future__ import annotations

from wingopt.lazy import lazy_exports

#: public name -> the submodule that defines it (imported on first use, so that the
#: definition models can import ``declare`` without loading the rest)
_EXPORTS = {
    "NEVER_READ": "rules",
    "RULE_AFTER_FREEZE": "rules",
    "RULE_AFTER_TEST": "rules",
    "RULE_AFTER_VERIFY": "rules",
    "RULE_EXTERNAL": "rules",
    "RULE_HIDDEN": "rules",
    "RULE_LABEL_ACCESS": "rules",
    "RULE_NEW_SEED": "rules",
    "RULE_READ_ONCE": "rules",
    "RULE_SEALED_CASES": "rules",
    "RULE_UNDECLARED": "rules",
    "RULE_UNRECORDED": "rules",
    "RULE_UNSEAL": "rules",
    "Reader": "reads",
    "check_graph": "declare",
    "check_inputs": "reads",
    "check_output_policy": "declare",
    "check_partition_cases": "outputs",
    "check_read": "reads",
    "check_source_cases": "reads",
    "check_stage_access": "declare",
    "column_fingerprints": "reads",
    "output_seals": "outputs",
    "record_unseal": "reruns",
    "redo_hint": "reruns",
    "refuse_rerun": "reruns",
    "refuse_same_seed": "reruns",
    "refuse_unrecorded": "reads",
    "sealed_fingerprints": "reads",
    "sealed_writers": "reruns",
    "source_seals": "reads",
    "spent_by": "reruns",
    "test_label_readers": "reruns",
    "unsealed_after": "declare",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
