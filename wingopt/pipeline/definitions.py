"""Stage definitions (``wingopt/stagedefs/stages.toml``), validated with pydantic.

``stagedefs/stages.toml`` declares, per stage, its function, the parameter sections it
depends on, its inputs and outputs with their seals, and the label partitions it may
read. The settings a stage's parameters come from are declared by the packages they
configure and composed into a preset by :mod:`wingopt.pipeline.presets`; this module
loads no domain package. Both are data: the runner enforces them.

The TOML files ship inside the package (package data, read with importlib.resources), so
a wheel or a non-editable install has them; the repository's top-level ``stages/`` is a
symbolic link to ``wingopt/stagedefs/`` so a reader finds them where they always were.
"""

from __future__ import annotations

import importlib
import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationError, model_validator

from wingopt.errors import ConfigError, first_error
from wingopt.pipeline.policy import declare
from wingopt.pipeline.hashing import params_hash
from wingopt.pipeline.seals import OPEN
from wingopt.settingsbase import Strict


def stages_dir() -> Path:
    """``$WINGOPT_STAGES`` or the definitions shipped in the package (``wingopt/stagedefs``)."""
    env = os.environ.get("WINGOPT_STAGES")
    path = Path(env) if env else Path(str(resources.files("wingopt") / "stagedefs"))
    if not (path / "stages.toml").is_file():
        raise ConfigError(f"stage definitions not found: {path / 'stages.toml'} (set WINGOPT_STAGES)")
    return path


# ----------------------------------------------------------------------------- stages

class OutputDef(Strict):
    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    kind: Literal["table", "json"]
    seal: Literal["open", "sealed-labels", "frozen", "external-results"] = OPEN
    #: Partitions whose labels this output holds; None: the union of the inputs' labels.
    labels: list[str] | None = None
    unseal: str | None = None
    #: Written only under some settings (the stage returns None otherwise): an absent
    #: optional output is neither written nor recorded, and a stage that declares it as
    #: an input gets None (the Sobol front of an optimiser study only).
    optional: bool = False

    @model_validator(mode="after")
    def _unseal_only_when_sealed(self):
        declare.check_output_policy(self)
        return self


class StageDef(Strict):
    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    function: str = Field(pattern=r"^[\w.]+:\w+$")
    description: str = ""
    params: list[str] = []
    resources: list[str] = []
    inputs: list[str] = []
    #: ``section.key`` of a parameter which, when non-empty, names a folder whose files
    #: replace the declared inputs (ingest of an external solver's tables).
    external_source: str | None = None
    reads_labels: list[str] = []
    unseals: list[str] = []
    #: May declare output labels narrower than its inputs' (the partitioner, ``split``).
    declassifies: bool = False
    outputs: list[OutputDef]
    @model_validator(mode="after")
    def _checks(self):
        names = [o.name for o in self.outputs]
        if len(set(names)) != len(names):
            raise ValueError(f"stage '{self.name}': duplicate output names")
        declare.check_stage_access(self)
        return self

    def artifact(self, output: str) -> str:
        return f"{self.name}.{output}"

    def definition_hash(self) -> str:
        """Hash of the whole definition, as declared: a change of function, inputs, params
        sections, outputs, access or seals makes the stage stale (lock schema 2; schema 1's
        exceptions for additions are in ``wingopt.pipeline.schema1``, for migration only)."""
        return params_hash(self.model_dump(mode="json"))

    def output(self, name: str) -> OutputDef:
        return next(o for o in self.outputs if o.name == name)

    def load_function(self):
        module, attr = self.function.split(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"stage '{self.name}': function {self.function} cannot be loaded ({exc})") from None


class Definitions(Strict):
    stages: list[StageDef]

    @model_validator(mode="after")
    def _graph(self):
        """Stage names are unique and every input is an output of an earlier stage; the
        seal rules of the graph are the policy's (``declare.check_graph``)."""
        made: set[str] = set()
        names = set()
        for s in self.stages:
            if s.name in names:
                raise ValueError(f"duplicate stage '{s.name}'")
            names.add(s.name)
            for i in s.inputs:
                if i not in made:
                    raise ValueError(f"stage '{s.name}': input '{i}' is not an output of an earlier stage")
            made.update(s.artifact(o.name) for o in s.outputs)
        declare.check_graph(self)
        return self

    def get(self, name: str) -> StageDef:
        for s in self.stages:
            if s.name == name:
                return s
        raise ConfigError(f"unknown stage '{name}' (stages: {', '.join(s.name for s in self.stages)})")

    def producer(self, artifact: str) -> StageDef:
        return self.get(artifact.split(".", 1)[0])

    def ancestors(self, name: str) -> set[str]:
        """Stages whose outputs ``name`` reads, directly or through other stages."""
        out: set[str] = set()
        todo = [name]
        while todo:
            for i in self.get(todo.pop()).inputs:
                p = i.split(".", 1)[0]
                if p not in out:
                    out.add(p)
                    todo.append(p)
        return out


def load_definitions(path: Path | None = None) -> Definitions:
    path = path or stages_dir() / "stages.toml"
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        return Definitions.model_validate({"stages": raw.get("stage", [])})
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"stage definitions {path}: {exc}") from None
    except ValidationError as exc:
        raise ConfigError(f"stage definitions {path}: {first_error(exc)}") from None
