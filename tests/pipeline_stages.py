"""Test-only stages for the pipeline core: tiny, pure and bit-for-bit deterministic."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from wingopt.pipeline import Definitions


def make_numbers(inputs, params, ctx):
    n = 5
    seed = params["study"]["seed"]
    x = np.arange(n, dtype=float) * 0.5 + seed
    table = pa.table({"case_id": np.arange(n, dtype=np.int64), "x": x, "y": x**2})
    return {"numbers": table, "metrics": {"rows": n, "timing": {"note": "volatile"}}}


def partition(inputs, params, ctx):
    t = inputs["numbers"]
    train = t.slice(0, 3)
    secret = t.slice(3)
    return {"train_labels": train, "secret": secret, "hidden_labels": t.slice(4),
            "metrics": {"bins": params["split"]["strata_bins"], "train": train.num_rows}}


def fit(inputs, params, ctx):
    return {"model": {"weights": [float(v) for v in inputs["train_labels"].column("y").to_numpy()]}}


def peek(inputs, params, ctx):
    return {"out": {"seen": sorted(inputs)}}


def verify(inputs, params, ctx):
    return {"results": pa.table({"case_id": [0], "err": [0.0]})}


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
