"""Seals and taint: the paper's information-access protocol (§3.4, §3.11) as rules.

Every artifact carries

* a seal class: ``open``, ``sealed-labels``, ``frozen`` or ``external-results``;
* ``labels``: the partitions whose label values it holds or was derived from
  (``all`` for unpartitioned solver outputs, before ``split``);
* ``unseal``: for sealed labels, ``never`` or ``after:<stage>.<output>`` (the artifact
  whose hash must be in the lock, and read by the same stage, before these labels may
  be read);
* ``ancestry``: every artifact it was derived from.

A stage declares which partitions' labels it may read (``reads_labels``) and which
sealed artifacts it unseals. :func:`check_read` enforces the rules below on every input,
whatever path it was loaded from; each refusal names its rule.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from wingopt.pipeline.errors import SealError

OPEN = "open"
SEALED_LABELS = "sealed-labels"
EXTERNAL_RESULTS = "external-results"
#: Frozen decisions (the designs, bounds and certificate handed to verification): anyone
#: may read them, but once written nothing they derive from may run again.
FROZEN = "frozen"
SEAL_CLASSES = (OPEN, SEALED_LABELS, EXTERNAL_RESULTS, FROZEN)

#: Label tag of unpartitioned solver outputs (raw tables, database).
ALL_LABELS = "all"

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


@dataclass(frozen=True)
class Seal:
    """What the reader needs to know about an artifact to decide who may read it."""

    artifact: str
    seal: str = OPEN
    labels: tuple[str, ...] = ()
    unseal: str | None = None
    ancestry: tuple[str, ...] = ()

    def as_meta(self) -> dict:
        return {"artifact": self.artifact, "seal": self.seal, "labels": list(self.labels),
                "unseal": self.unseal, "ancestry": list(self.ancestry)}


@dataclass(frozen=True)
class Reader:
    """The reading stage: its name, label access and unseal declarations."""

    stage: str
    reads_labels: tuple[str, ...]
    unseals: tuple[str, ...]
    input_artifacts: tuple[str, ...]


def check_read(reader: Reader, seal: Seal, recorded: Iterable[str], external: Iterable[str]) -> None:
    """Refuse (``SealError``) if ``reader`` may not read the artifact described by ``seal``.

    ``recorded``: artifact ids whose hashes are in the lock and verified.
    ``external``: artifact ids of class external-results anywhere in the lock.
    """
    recorded, external = set(recorded), set(external)
    who = f"stage '{reader.stage}'"
    if seal.seal == EXTERNAL_RESULTS or external & set(seal.ancestry):
        raise SealError(RULE_EXTERNAL, f"{who} may not read {seal.artifact}: it is (or derives from) external "
                                       "verification results, which only the report reads")
    if seal.seal == SEALED_LABELS:
        if seal.unseal == "never":
            raise SealError(RULE_HIDDEN, f"{who} may not read {seal.artifact}: hidden-pool labels are never "
                                         "read by any stage")
        if seal.artifact not in reader.unseals:
            raise SealError(RULE_UNDECLARED, f"{who} may not read {seal.artifact}: sealed labels may be read only "
                                             "by a stage that declares it unseals them")
        if seal.unseal and seal.unseal.startswith("after:"):
            needed = seal.unseal.removeprefix("after:")
            if needed not in recorded or needed not in reader.input_artifacts:
                raise SealError(RULE_UNSEAL, f"{who} may not read {seal.artifact} yet: it is unsealed only after "
                                             f"{needed} is recorded in the lock and read by the same stage")
    allowed = set(reader.reads_labels)
    if ALL_LABELS in allowed:
        return
    extra = sorted(set(seal.labels) - allowed)
    if extra:
        may = ", ".join(sorted(allowed)) or "no"
        raise SealError(RULE_LABEL_ACCESS, f"{who} may read labels of {may} partitions only; {seal.artifact} "
                                           f"carries labels of {', '.join(extra)}")
