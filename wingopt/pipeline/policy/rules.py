"""The names of the seal rules (docs/pipeline.md, "Seals and the information-access rules");
every refusal's message starts with its rule's name."""

from __future__ import annotations

#: Rule names, as documented in docs/pipeline.md.
RULE_EXTERNAL = "external-results-are-not-inputs"
RULE_AFTER_VERIFY = "no-upstream-rerun-after-verify"
RULE_AFTER_FREEZE = "no-upstream-rerun-after-freeze"
RULE_NEW_SEED = "new-study-needs-new-seed"
RULE_AFTER_TEST = "no-upstream-rerun-after-test-evaluation"
RULE_LABEL_ACCESS = "label-access"
RULE_HIDDEN = "hidden-labels-never-read"
RULE_UNSEAL = "unseal-after-model-lock"
RULE_UNDECLARED = "sealed-input-undeclared"
RULE_UNRECORDED = "unrecorded-input"
RULE_SEALED_CASES = "sealed-cases-keep-their-role"
RULE_READ_ONCE = "test-labels-read-once"

#: Sealed partitions whose labels no stage may ever declare it reads.
NEVER_READ = ("hidden",)
