"""Typed stage contracts: what a stage function receives and returns.

Every stage module defines three models and one function::

    class TrainInputs(StageInputs):     # one field per declared input (its output name)
        train_features: pa.Table
        ...
    class TrainParams(StageParams):     # one field per hashed parameter section
        study: StudySettings
        train: TrainSettings
        lightgbm: LightGBMSettings
    class TrainOutputs(StageOutputs):   # one field per declared output
        model: pa.Table
        ...
        metrics: dict

    def run(inputs: TrainInputs, params: TrainParams, ctx: Context) -> TrainOutputs: ...

The settings models are the ones the presets are validated with, so every default lives
in one place (``wingopt.pipeline.definitions``). The runner builds the inputs and the
parameters from the lock and the preset, calls the function, and checks the result
against the stage's declaration in ``stages.toml`` (``check_contract`` does the same for
every stage in the tests).
"""

from __future__ import annotations

import functools
import json
import re
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ConfigDict, ValidationError

from wingopt.pipeline import store
from wingopt.pipeline.definitions import StageDef
from wingopt.pipeline.presets import Preset
from wingopt.pipeline.settings import ExecutionSettings
from wingopt.errors import PipelineError, first_error
from wingopt.pipeline.hashing import canonical_json, sha256_file, table_content_hash
from wingopt.pipeline.executor import Executor

Progress = Callable[[str, int, int], None]


class StageInputs(BaseModel):
    """The loaded inputs of a stage: Parquet tables as ``pa.Table``, JSON as ``dict``."""

    model_config = ConfigDict(arbitrary_types_allowed=True, frozen=True, extra="forbid")


class StageParams(BaseModel):
    """The hashed parameter sections of a stage, as their settings models."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class StageOutputs(BaseModel):
    """What a stage returns: one field per declared output (``pa.Table`` or ``dict``)."""

    model_config = ConfigDict(arbitrary_types_allowed=True, frozen=True, extra="forbid")


class ChunkCache:
    """Resumable scratch space of one stage run: finished chunks survive an interruption.

    ``workspace``: the workspace the folder lies in; its writes are path-checked
    (``store.safe_path``), and so is the folder when the cache is made.

    Each chunk ``<key>.parquet`` is written with a record ``<key>.record.json``:
    the sha256 of the file's bytes, its content hash, its column names and types. A chunk
    is reused only if its record is there and its bytes, content and schema match it, its
    schema is the one the caller expects and its float columns are finite; anything else
    is discarded (both files removed) and named in :attr:`discarded`, so the stage solves
    it again. A chunk with non-finite values is never written.
    """

    RECORD = ".record.json"
    #: the folders of a stage's caches: ``cache/<stage>/<16 hex digits>`` (the runner's names)
    FOLDER_NAME = re.compile(r"[0-9a-f]{16}")

    def __init__(self, folder: Path, workspace: Path | None = None):
        self.workspace = workspace
        self.folder = folder if workspace is None else store.safe_path(workspace, folder)
        #: ``(key, why)`` of every chunk found unfit for reuse and removed by :meth:`get`
        self.discarded: list[tuple[str, str]] = []

    def _paths(self, key: str) -> tuple[Path, Path]:
        return self.folder / f"{key}.parquet", self.folder / f"{key}{self.RECORD}"

    def get(self, key: str, schema: pa.Schema | None = None) -> pa.Table | None:
        """The chunk ``key`` if it may be reused (see the class), else None; ``schema``:
        the column names and types the caller expects."""
        path, record = self._paths(key)
        if not path.is_file() and not record.is_file():
            return None
        why = self._unfit(path, record, schema)
        if why is None:
            return self._table
        self.discarded.append((key, why))
        self._remove(key)
        return None

    def _unfit(self, path: Path, record: Path, schema: pa.Schema | None) -> str | None:
        """Why the chunk at ``path`` may not be reused, or None (the table is left in ``_table``)."""
        if not path.is_file():
            return "its table is missing"
        if not record.is_file():
            return "it has no record of its hash"
        try:
            rec = json.loads(record.read_text())
            if sha256_file(path) != rec["sha256"]:
                return "its bytes do not match the hash recorded when it was written"
            table = pq.read_table(path)
        except (pa.ArrowInvalid, OSError, ValueError, KeyError, TypeError):
            return "it or its record is unreadable"
        if table_content_hash(table) != rec.get("content_hash"):
            return "its content does not match the hash recorded when it was written"
        have = [[f.name, str(f.type)] for f in table.schema]
        if have != rec.get("columns"):
            return "its columns do not match its record"
        if schema is not None and have != [[f.name, str(f.type)] for f in schema]:
            return "its columns are not the ones this run writes"
        bad = _non_finite(table)
        if bad is not None:
            return f"column '{bad}' holds a value that is not finite"
        self._table = table
        return None

    def put(self, key: str, table: pa.Table) -> None:
        bad = _non_finite(table)
        if bad is not None:
            raise PipelineError(f"refusing to cache chunk {key}: column '{bad}' holds a value that is not finite")
        path, record = self._paths(key)
        ws = self.workspace or self.folder
        store.atomic_write(path, lambda tmp: pq.write_table(table, tmp, **store.PARQUET_OPTIONS), workspace=ws)
        # the record goes last: a kill between the two leaves a chunk without one, discarded on reuse
        rec = {"sha256": sha256_file(path), "content_hash": table_content_hash(table),
               "columns": [[f.name, str(f.type)] for f in table.schema]}
        store.atomic_write(record, lambda tmp: tmp.write_text(canonical_json(rec)), workspace=ws)

    def _remove(self, key: str) -> None:
        for p in self._paths(key):
            if self.workspace is None:
                p.unlink(missing_ok=True)
            else:
                store.remove_tree(self.workspace, p)

    @classmethod
    def remove_stage(cls, workspace: Path, stage: str) -> None:
        """Remove what the chunk caches of ``stage`` wrote under ``cache/<stage>/``:
        the chunks, their records and interrupted writes in each ``<16 hex digits>`` folder,
        then each such folder and ``cache/<stage>`` if they are empty. Anything else there
        (a user's file or folder) is left, with the folders that hold it."""
        top = store.safe_path(workspace, Path("cache") / stage, "remove")
        if not top.is_dir() or top.is_symlink():
            return
        for folder in sorted(top.iterdir()):
            if folder.is_symlink() or not folder.is_dir() or not cls.FOLDER_NAME.fullmatch(folder.name):
                continue
            for f in sorted(folder.iterdir()):
                if f.is_symlink() or not f.is_file():
                    continue
                ours = (f.name.endswith(cls.RECORD) or f.name.endswith(".parquet")
                        or (f.name.startswith(".") and f.name.endswith(".tmp")))
                if ours:
                    store.remove_tree(workspace, f)
            _rmdir_if_empty(workspace, folder)
        _rmdir_if_empty(workspace, top)


def reuse_chunks(cache: ChunkCache, tasks, key: Callable, id_column: str, log: Callable) -> dict:
    """``{task.index: table}`` of the tasks whose chunk an interrupted run cached and that
    can be reused: the chunk matches its recorded hash, has the task's columns (``id_column``
    int64, then ``task.columns`` float64), is finite (``ChunkCache.get``) and holds exactly
    the task's ``case_id``. Every chunk set aside is logged with its reason."""
    done = {}
    for t in tasks:
        schema = pa.schema([(id_column, pa.int64())] + [(c, pa.float64()) for c in t.columns])
        cached = cache.get(key(t), schema)
        if cached is None:
            continue
        if cached.num_rows == len(t.case_id) and np.array_equal(cached.column(id_column).to_numpy(), t.case_id):
            done[t.index] = cached
        else:
            log(f"discarded cached chunk {key(t)} (it holds other cases); solving it again")
    for k, why in getattr(cache, "discarded", []):
        log(f"discarded cached chunk {k} ({why}); solving it again")
    return done


def _rmdir_if_empty(workspace: Path, folder: Path) -> None:
    path = store.safe_path(workspace, folder, "remove")
    try:
        path.rmdir()
    except OSError:
        pass  # not empty (or gone): what is left there is not ours


def _non_finite(table: pa.Table) -> str | None:
    """The first float column of ``table`` with a NaN or infinite value, or None."""
    for name, col in zip(table.column_names, table.columns):
        if pa.types.is_floating(col.type):
            v = col.to_numpy(zero_copy_only=False)
            if not np.all(np.isfinite(v)):
                return name
    return None


@dataclass
class Context:
    """What a stage function may use besides its inputs and parameters: the execution
    settings (recorded in the lock, never hashed: they do not change results), its
    resumable chunk cache, the executor, progress and log callbacks."""

    stage: str
    execution: ExecutionSettings
    cache: ChunkCache
    executor: Executor
    progress: Progress = lambda task, done, total: None
    log: Callable[[str], None] = lambda message: None


@dataclass(frozen=True)
class Contract:
    inputs: type[StageInputs]
    params: type[StageParams]
    outputs: type[StageOutputs]


def contract_of(fn: Callable) -> Contract:
    """The three models a stage function is annotated with."""
    try:
        hints = typing.get_type_hints(fn)
        contract = Contract(hints["inputs"], hints["params"], hints["return"])
    except (KeyError, NameError, TypeError) as exc:
        raise PipelineError(f"stage function {fn.__module__}.{fn.__name__} is not annotated with its "
                            f"contract ({exc})") from None
    for kind, base in (("inputs", StageInputs), ("params", StageParams), ("outputs", StageOutputs)):
        cls = getattr(contract, kind)
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise PipelineError(f"stage function {fn.__module__}.{fn.__name__}: its {kind} annotation is not a "
                                f"{base.__name__}")
    return contract


def check_contract(stage: StageDef, contract: Contract) -> None:
    """The contract's fields are exactly the stage's declared inputs, parameter sections and
    outputs (stages.toml); a mismatch is a definition error, named."""
    declared = {"inputs": [i.split(".", 1)[1] for i in stage.inputs], "params": list(stage.params),
                "outputs": [o.name for o in stage.outputs]}
    for kind, want in declared.items():
        have = list(getattr(contract, kind).model_fields)
        if sorted(have) != sorted(want):
            raise PipelineError(f"stage '{stage.name}': its {kind} contract has {sorted(have)}, stages.toml declares "
                                f"{sorted(want)}")


def call_stage(stage: StageDef, inputs: dict, preset: Preset, ctx: Context) -> dict:
    """Build the typed inputs and parameters, run the stage function, and return its
    outputs by name (checked against the declaration)."""
    fn = stage.load_function()
    contract = contract_of(fn)
    check_contract(stage, contract)
    try:
        typed_inputs = contract.inputs(**inputs)
    except ValidationError as exc:
        raise PipelineError(f"stage '{stage.name}': input {first_error(exc)}") from None
    params = contract.params(**{s: getattr(preset, s) for s in stage.params})
    result = fn(typed_inputs, params, ctx)
    if not isinstance(result, contract.outputs):
        raise PipelineError(f"stage '{stage.name}' returned {type(result).__name__}, not {contract.outputs.__name__}")
    out = {name: getattr(result, name) for name in contract.outputs.model_fields}
    for o in stage.outputs:
        expected = pa.Table if o.kind == "table" else dict
        if o.optional and out[o.name] is None:
            continue
        if not isinstance(out[o.name], expected):
            raise PipelineError(f"stage '{stage.name}' output '{o.name}' is {type(out[o.name]).__name__}, "
                                f"declared {o.kind}")
    return out



@functools.cache
def _shipped_definitions():
    """The package's own ``stagedefs/stages.toml``, which the stage modules implement
    (``$WINGOPT_STAGES`` may point the runner at other definitions: ``check_contract``
    then names any stage whose declaration differs from its module's contract)."""
    from importlib import resources

    from wingopt.pipeline.definitions import load_definitions

    return load_definitions(Path(str(resources.files("wingopt") / "stagedefs" / "stages.toml")))


def _field_type(kind: str):
    return pa.Table if kind == "table" else dict


def stage_contract(name: str, definitions=None) -> tuple[type, type, type]:
    """The typed contract of stage ``name``, derived from its declaration in ``stages.toml``
    (so a stage's inputs, parameter sections and outputs are declared once, there):

    * ``<Stage>Inputs``: one field per input, by its output name, ``pa.Table`` or ``dict``
      by the producer's declared kind; an input that is an optional output is ``None``
      where it was not written;
    * ``<Stage>Params``: one field per parameter section, typed by the preset's settings model;
    * ``<Stage>Outputs``: one field per output; an optional one defaults to ``None``.

    A stage module says ``FreezeInputs, FreezeParams, FreezeOutputs = stage_contract("freeze")``
    and annotates its ``run`` with them, as with hand-written models."""
    from pydantic import create_model

    defs = definitions or _shipped_definitions()
    stage = defs.get(name)
    title = "".join(part.capitalize() for part in name.split("_"))

    def field(kind: str, optional: bool):
        return (_field_type(kind) | None, None) if optional else (_field_type(kind), ...)

    inputs = {}
    for artifact in stage.inputs:
        out = defs.producer(artifact).output(artifact.split(".", 1)[1])
        inputs[out.name] = field(out.kind, out.optional)
    params = {s: (Preset.model_fields[s].annotation, ...) for s in stage.params}
    outputs = {o.name: field(o.kind, o.optional) for o in stage.outputs}
    module = f"wingopt.stages.{name}"
    return (create_model(f"{title}Inputs", __base__=StageInputs, __module__=module, **inputs),
            create_model(f"{title}Params", __base__=StageParams, __module__=module, **params),
            create_model(f"{title}Outputs", __base__=StageOutputs, __module__=module, **outputs))
