"""Writing a stage's outputs: one file per declared output under ``artifacts/<stage>/``,
each with its seal embedded, described for the lock.

The seals themselves (which labels and ancestry an output inherits) are decided by
:func:`wingopt.pipeline.policy.output_seals`; this module only writes.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import store
from wingopt.pipeline.seals import Seal

EXTENSION = {"table": ".parquet", "json": ".json"}


def artifact_path(workspace: Path, stage: str, output) -> Path:
    """Where ``output`` (an ``OutputDef``) of ``stage`` lives in ``workspace``."""
    return Path(workspace) / "artifacts" / stage / f"{output.name}{EXTENSION[output.kind]}"


def on_disk(workspace: Path, stage) -> list[Path]:
    """The files of ``stage``'s declared outputs that exist in ``workspace``."""
    return [p for p in (artifact_path(workspace, stage.name, o) for o in stage.outputs) if p.exists()]


def write_outputs(workspace: Path, stage, outputs: Mapping[str, object], seals: Mapping[str, Seal],
                  started: float, seconds: float, run: str | None = None) -> list[lf.Out]:
    """Write every declared output of ``stage`` (a ``StageDef``) with its seal and ``run``
    digest (``lockfile.run_digest``) and return the lock records. A ``metrics`` JSON gets
    the run's start time and wall time in its ``timing`` block (excluded from the content
    hash). An optional output the stage did not return is not written, and a file an
    earlier run left for it is removed (it belongs to no lock entry)."""
    outs = []
    for o in stage.outputs:
        seal = seals[o.name]
        path = artifact_path(workspace, stage.name, o)
        obj = outputs[o.name]
        if obj is None and o.optional:
            store.remove_tree(Path(workspace), path)
            continue
        if o.kind == "table":
            content = store.write_table(obj, path, seal, run, workspace=workspace)
        else:
            if o.name == "metrics":
                obj = dict(obj)
                obj["timing"] = {**obj.get("timing", {}), "started": lf.utc(started), "seconds": round(seconds, 3)}
            content = store.write_json(obj, path, seal, run, workspace=workspace)
        w = store.describe(path, content, Path(workspace))
        outs.append(lf.Out(path=w.path, sha256=w.sha256, size=w.size, content_hash=w.content_hash,
                           artifact=seal.artifact, kind=o.kind, seal=seal.seal, labels=list(seal.labels),
                           unseal=seal.unseal, ancestry=list(seal.ancestry)))
    return outs
