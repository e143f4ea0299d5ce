"""What ``stages.toml`` may declare: the seal rules of one output, one stage and the whole
graph. The definition models (``wingopt.pipeline.definitions``) call these; they raise
``ValueError`` (a definition error) and take the models duck-typed, so this module does
not import the definitions."""

from __future__ import annotations

from typing import Any

from wingopt.pipeline.policy.rules import NEVER_READ
from wingopt.pipeline.seals import ALL_LABELS, EXTERNAL_RESULTS, SEALED_LABELS


def check_output_policy(output: Any) -> None:
    """Sealed labels carry an unseal policy (``never`` or ``after:<stage>.<output>``);
    nothing else does. Raises ``ValueError`` (a definition error)."""
    if output.seal == SEALED_LABELS:
        if output.unseal is None or not (output.unseal == "never" or output.unseal.startswith("after:")):
            raise ValueError(f"output '{output.name}': sealed labels need unseal = 'never' or 'after:<stage>.<output>'")
    elif output.unseal is not None:
        raise ValueError(f"output '{output.name}': only sealed-labels outputs take an unseal policy")


def check_stage_access(stage: Any) -> None:
    """A stage never declares hidden labels, and unseals only artifacts it takes as inputs."""
    bad = sorted(set(stage.reads_labels) & set(NEVER_READ))
    if bad:
        raise ValueError(f"stage '{stage.name}': labels of {', '.join(bad)} are never read by any stage")
    for u in stage.unseals:
        if u not in stage.inputs:
            raise ValueError(f"stage '{stage.name}': unseals '{u}', which is not one of its inputs")


def check_graph(defs: Any) -> None:
    """The seal rules of the whole graph (inputs already refer to earlier outputs):
    external results are never inputs; one declassifying stage (the partitioner), after
    which nobody reads unpartitioned labels; outputs keep their inputs' label tags; an
    unseal condition names a later artifact, which the unsealing stage takes as input."""
    seen: dict[str, Any] = {}
    labels: dict[str, set[str]] = {}
    declassifier = None
    for s in defs.stages:
        for i in s.inputs:
            if seen[i].seal == EXTERNAL_RESULTS:
                raise ValueError(f"stage '{s.name}': input '{i}' is external results, which no stage reads")
        if s.declassifies and declassifier:
            raise ValueError(f"stage '{s.name}': only one stage may declassify ('{declassifier}' does)")
        if ALL_LABELS in s.reads_labels and declassifier:
            raise ValueError(f"stage '{s.name}': only stages up to the partitioner '{declassifier}' may read "
                             "unpartitioned labels ('all')")
        inherited = set().union(*(labels[i] for i in s.inputs)) if s.inputs else set()
        for o in s.outputs:
            declared = set(o.labels) if o.labels is not None else inherited
            if not s.declassifies and not declared >= inherited:
                raise ValueError(f"stage '{s.name}': output '{o.name}' drops the labels "
                                 f"{', '.join(sorted(inherited - declared))} of its inputs; only a "
                                 "declassifying stage (split) may")
            seen[s.artifact(o.name)] = o
            labels[s.artifact(o.name)] = declared
        if s.declassifies:
            declassifier = s.name
    # an unseal condition must name an artifact made after the sealed one (one that the
    # stage defining it later adds is fine: until it exists, the labels stay sealed)
    order = {st.name: k for k, st in enumerate(defs.stages)}
    for k, st in enumerate(defs.stages):
        for o in st.outputs:
            if o.unseal and o.unseal.startswith("after:"):
                target = o.unseal.removeprefix("after:")
                if order.get(target.split(".", 1)[0], k + 1) <= k:
                    raise ValueError(f"stage '{st.name}': output '{o.name}' unseals after {target}, which is "
                                     "not made after it")
    # the model that makes labels readable must be fixed before they are read, so the
    # stage that makes it (train) can never unseal them for itself
    for st in defs.stages:
        for target in unsealed_after(defs, st):
            if target not in st.inputs:
                raise ValueError(f"stage '{st.name}': unseals labels after {target} but does not take "
                                 f"{target}, which unseals them, as an input")


def unsealed_after(defs: Any, stage: Any) -> list[str]:
    """The artifacts after whose locking ``stage`` unseals labels (``after:<artifact>``)."""
    out = set()
    for u in stage.unseals:
        policy = defs.producer(u).output(u.split(".", 1)[1]).unseal or ""
        if policy.startswith("after:"):
            out.add(policy.removeprefix("after:"))
    return sorted(out)
