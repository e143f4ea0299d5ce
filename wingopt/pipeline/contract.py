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

import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ConfigDict, ValidationError

from wingopt.pipeline import store
from wingopt.pipeline.definitions import ExecutionSettings, Preset, StageDef
from wingopt.pipeline.errors import PipelineError, first_error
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
    (``store.safe_path``), and so is the folder when the cache is made."""

    def __init__(self, folder: Path, workspace: Path | None = None):
        self.workspace = workspace
        self.folder = folder if workspace is None else store.safe_path(workspace, folder)

    def get(self, key: str) -> pa.Table | None:
        path = self.folder / f"{key}.parquet"
        if not path.is_file():
            return None
        try:
            return pq.read_table(path)
        except (pa.ArrowInvalid, OSError):
            return None  # unreadable scratch is recomputed, never trusted

    def put(self, key: str, table: pa.Table) -> None:
        def write(tmp: Path):
            pq.write_table(table, tmp, **store.PARQUET_OPTIONS)

        store.atomic_write(self.folder / f"{key}.parquet", write, workspace=self.workspace or self.folder)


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

