"""Seals: what every artifact carries so a reader can be judged (the paper's
information-access protocol, §3.1, §3.5). The rules themselves live in
:mod:`wingopt.pipeline.policy`.

Every artifact carries

* a seal class: ``open``, ``sealed-labels``, ``frozen`` or ``external-results``;
* ``labels``: the partitions whose label values it holds or was derived from
  (``all`` for unpartitioned solver outputs, before ``split``);
* ``unseal``: for sealed labels, ``never`` or ``after:<stage>.<output>`` (the artifact
  whose hash must be in the lock, and read by the same stage, before these labels may
  be read);
* ``ancestry``: every artifact it was derived from.

This module is light (no pyarrow): the store, the lockfile and the CLI import it.
"""

from __future__ import annotations

from dataclasses import dataclass

OPEN = "open"
SEALED_LABELS = "sealed-labels"
EXTERNAL_RESULTS = "external-results"
#: Frozen decisions (the designs, bounds and certificate handed to verification): anyone
#: may read them, but once written nothing they derive from may run again.
FROZEN = "frozen"
SEAL_CLASSES = (OPEN, SEALED_LABELS, EXTERNAL_RESULTS, FROZEN)

#: Label tag of unpartitioned solver outputs (raw tables, database).
ALL_LABELS = "all"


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

