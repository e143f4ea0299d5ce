"""Test-only stages for the pipeline core: tiny, pure and bit-for-bit deterministic, each
with its typed contract (``wingopt.pipeline.contract``)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.pipeline import Definitions
from wingopt.pipeline.contract import Context, StageInputs, StageOutputs, StageParams
from wingopt.pipeline.settings import SplitSettings, StudySettings


class NoInputs(StageInputs):
    pass


class NoParams(StageParams):
    pass


class NumbersParams(StageParams):
    study: StudySettings


class NumbersOutputs(StageOutputs):
    numbers: pa.Table
    metrics: dict


def make_numbers(inputs: NoInputs, params: NumbersParams, ctx: Context) -> NumbersOutputs:
    n = 5
    x = np.arange(n, dtype=float) * 0.5 + params.study.seed
    table = pa.table({"case_id": np.arange(n, dtype=np.int64), "x": x, "y": x**2})
    return NumbersOutputs(numbers=table, metrics={"rows": n, "timing": {"note": "volatile"}})


def interrupted(inputs: NoInputs, params: NumbersParams, ctx: Context) -> NumbersOutputs:
    """Stands for a run killed in the middle of a stage (Ctrl-C; SIGKILL leaves the same state)."""
    raise KeyboardInterrupt


class PartitionInputs(StageInputs):
    numbers: pa.Table


class PartitionParams(StageParams):
    split: SplitSettings


class PartitionOutputs(StageOutputs):
    train_labels: pa.Table
    secret: pa.Table
    hidden_labels: pa.Table
    metrics: dict


def partition(inputs: PartitionInputs, params: PartitionParams, ctx: Context) -> PartitionOutputs:
    t = inputs.numbers
    train = t.slice(0, 3)
    return PartitionOutputs(train_labels=train, secret=t.slice(3), hidden_labels=t.slice(4),
                            metrics={"bins": params.split.strata_bins, "train": train.num_rows})


class FitInputs(StageInputs):
    train_labels: pa.Table


class FitOutputs(StageOutputs):
    model: dict


def fit(inputs: FitInputs, params: NoParams, ctx: Context) -> FitOutputs:
    return FitOutputs(model={"weights": [float(v) for v in inputs.train_labels.column("y").to_numpy()]})


class PeekInputs(StageInputs):
    model: dict
    secret: pa.Table


class PeekOutputs(StageOutputs):
    out: dict


def peek(inputs: PeekInputs, params: NoParams, ctx: Context) -> PeekOutputs:
    """The one reader that runs (model locked, test labels unsealed). The tests also name
    it in definitions whose inputs it does not match: those are refused before it is called."""
    return PeekOutputs(out={"seen": sorted(PeekInputs.model_fields)})


class VerifyInputs(StageInputs):
    model: dict


class VerifyOutputs(StageOutputs):
    results: pa.Table


def verify(inputs: VerifyInputs, params: NoParams, ctx: Context) -> VerifyOutputs:
    return VerifyOutputs(results=pa.table({"case_id": [0], "err": [0.0]}))


class MaybeOutputs(StageOutputs):
    main: dict
    extra: dict | None = None


def maybe(inputs: NoInputs, params: NumbersParams, ctx: Context) -> MaybeOutputs:
    """An optional output (``OutputDef.optional``), written only for an odd seed."""
    odd = params.study.seed % 2 == 1
    return MaybeOutputs(main={"seed": params.study.seed}, extra={"odd": True} if odd else None)


class ReaderInputs(StageInputs):
    main: dict
    extra: dict | None = None


class ReaderOutputs(StageOutputs):
    seen: dict


def reader(inputs: ReaderInputs, params: NoParams, ctx: Context) -> ReaderOutputs:
    return ReaderOutputs(seen={"extra": inputs.extra})


#: a producer with an optional output and its consumer
OPTIONAL = [
    {"name": "maybe", "function": "pipeline_stages:maybe", "params": ["study"], "inputs": [],
     "outputs": [{"name": "main", "kind": "json"}, {"name": "extra", "kind": "json", "optional": True}]},
    {"name": "reader", "function": "pipeline_stages:reader", "inputs": ["maybe.main", "maybe.extra"],
     "outputs": [{"name": "seen", "kind": "json"}]},
]


def stage(name, function, inputs=(), outputs=(), **kw):
    return {"name": name, "function": f"pipeline_stages:{function}", "inputs": list(inputs),
            "outputs": list(outputs), **kw}


BASE = [
    stage("alpha", "make_numbers", params=["study"], outputs=[
        {"name": "numbers", "kind": "table", "labels": ["all"]},
        {"name": "metrics", "kind": "json", "labels": []}]),
    stage("beta", "partition", inputs=["alpha.numbers"], params=["split"], reads_labels=["all"], declassifies=True,
          outputs=[
        {"name": "train_labels", "kind": "table", "labels": ["train"]},
        {"name": "secret", "kind": "table", "labels": ["id_test"], "seal": "sealed-labels",
         "unseal": "after:gamma.model"},
        {"name": "hidden_labels", "kind": "table", "labels": ["hidden"], "seal": "sealed-labels", "unseal": "never"},
        {"name": "metrics", "kind": "json", "labels": []}]),
    stage("gamma", "fit", inputs=["beta.train_labels"], reads_labels=["train"], outputs=[
        {"name": "model", "kind": "json"}]),
]


def definitions(*extra) -> Definitions:
    return Definitions.model_validate({"stages": BASE + list(extra)})
