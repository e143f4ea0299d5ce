"""Stage definitions and presets (the TOML files in ``wingopt/stagedefs/``), validated with pydantic.

``stagedefs/stages.toml`` declares, per stage, its function, the parameter sections it
depends on, its inputs and outputs with their seals, and the label partitions it may
read. ``stagedefs/presets/<name>.toml`` overrides the defaults of the settings models
below (every default is defined once, here); ``--set section.key=value`` overrides one
of them. Both are data: the runner enforces them.

The TOML files ship inside the package (package data, read with importlib.resources), so
a wheel or a non-editable install has them; the repository's top-level ``stages/`` is a
symbolic link to ``wingopt/stagedefs/`` so a reader finds them where they always were.
"""

from __future__ import annotations

import importlib
from importlib import resources
import json
import os
import re
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_serializer, model_validator

from wingopt.conventions import N_OOD_CATEGORIES, PAPER_CASES, PAPER_PARTITIONS
from wingopt.pipeline.errors import ConfigError, first_error, printable
from wingopt.pipeline.hashing import params_hash
from wingopt.pipeline import policy
from wingopt.pipeline.seals import OPEN


def stages_dir() -> Path:
    """``$WINGOPT_STAGES`` or the definitions shipped in the package (``wingopt/stagedefs``)."""
    env = os.environ.get("WINGOPT_STAGES")
    path = Path(env) if env else Path(str(resources.files("wingopt") / "stagedefs"))
    if not (path / "stages.toml").is_file():
        raise ConfigError(f"stage definitions not found: {path / 'stages.toml'} (set WINGOPT_STAGES)")
    return path


class _Strict(BaseModel):
    #: ``allow_inf_nan=False``: NaN and infinities (``--set train.ridge_alpha=Infinity``)
    #: are refused when the settings are read, before anything is recorded or hashed.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# ----------------------------------------------------------------------------- stages

class OutputDef(_Strict):
    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    kind: Literal["table", "json"]
    seal: Literal["open", "sealed-labels", "frozen", "external-results"] = OPEN
    #: Partitions whose labels this output holds; None: the union of the inputs' labels.
    labels: list[str] | None = None
    unseal: str | None = None
    #: Written only under some settings (the stage returns None otherwise): an absent
    #: optional output is neither written nor recorded, and a stage that declares it as
    #: an input gets None (issue 22: the Sobol front of an optimiser study only).
    optional: bool = False

    @model_validator(mode="after")
    def _unseal_only_when_sealed(self):
        policy.check_output_policy(self)
        return self


class StageDef(_Strict):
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
    #: Optional outputs (by name) and inputs (by artifact) added after studies were locked
    #: with this stage: a recorded hash of the definition without them still counts as
    #: current (``compatible_hashes``), so those studies stay fresh; they lack only what did
    #: not exist then (issue 22's challengers).
    added_later: list[str] = []

    @model_validator(mode="after")
    def _checks(self):
        names = [o.name for o in self.outputs]
        if len(set(names)) != len(names):
            raise ValueError(f"stage '{self.name}': duplicate output names")
        optional = {o.name for o in self.outputs if o.optional}
        stray = [u for u in self.added_later if u not in optional and u not in self.inputs]
        if stray:
            raise ValueError(f"stage '{self.name}': added_later names {stray[0]!r}, neither an optional output "
                             "nor an input")
        policy.check_stage_access(self)
        return self

    def artifact(self, output: str) -> str:
        return f"{self.name}.{output}"

    def definition_hash(self, without=()) -> str:
        """Hash of the whole definition: a change of function, inputs, access or seals
        makes the stage stale. ``optional`` enters only where it is set, so the stages
        without optional outputs keep the hashes they had before it existed, and
        ``added_later`` does not enter itself. ``without``: outputs and inputs left out."""
        d = self.model_dump(mode="json")
        d.pop("added_later")
        skip = set(without)
        d["outputs"] = [{k: v for k, v in o.items() if k != "optional" or v} for o in d["outputs"]
                        if o["name"] not in skip]
        d["inputs"] = [i for i in d["inputs"] if i not in skip]
        return params_hash(d)

    def compatible_hashes(self) -> set[str]:
        """The definition hashes a locked entry may hold and still be current: this
        definition's, and the one without the ``added_later`` outputs and inputs."""
        return {self.definition_hash(), self.definition_hash(self.added_later)}

    def output(self, name: str) -> OutputDef:
        return next(o for o in self.outputs if o.name == name)

    def load_function(self):
        module, attr = self.function.split(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"stage '{self.name}': function {self.function} cannot be loaded ({exc})") from None


class Definitions(_Strict):
    stages: list[StageDef]

    @model_validator(mode="after")
    def _graph(self):
        """Stage names are unique and every input is an output of an earlier stage; the
        seal rules of the graph are the policy's (``policy.check_graph``)."""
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
        policy.check_graph(self)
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


# ---------------------------------------------------------------------------- presets

class StudySettings(_Strict):
    """The study's seed and size; the defaults are the paper's (150,000 cases)."""

    seed: int = Field(20260612, ge=0)
    n_cases: int = Field(150_000, ge=300, le=10_000_000, description="database size; partitions scale with it (paper Table 4)")
    #: Where the parent study (``study.json`` lineage) is now, if its folder moved; read by
    #: the lineage checks only (``wingopt.pipeline.rows``), so it is not hashed (``exclude``).
    parent: str = Field("", exclude=True, description="absolute path of the parent study, if it moved")

    @field_validator("parent")
    @classmethod
    def _absolute_parent(cls, v: str) -> str:
        if v and not Path(v).expanduser().is_absolute():
            raise ValueError(f"study.parent must be an absolute path, not {printable(v)!r}")
        return v


class SolverSettings(_Strict):
    """The vortex lattice; the defaults are the paper's 20 x 40 (Table 2)."""

    n_chord: int = Field(20, ge=2, le=40)
    n_span: int = Field(40, ge=4, le=80)
    #: numpy (compiled CPU kernels, LAPACK) or torch (float64 tensors, CPU or CUDA). The
    #: backends agree to round-off, not bit for bit, so the choice is a hashed parameter.
    backend: Literal["numpy", "torch"] = "numpy"
    device: Literal["cpu", "cuda"] = "cpu"

    @model_validator(mode="after")
    def _cuda_needs_torch(self):
        from wingopt.solver.devices import resolve_device

        resolve_device(self.backend, self.device, probe=False)  # the machine is asked before a stage runs
        return self


class GenerateSettings(_Strict):
    sampler: Literal["sobol", "lhs"] = "sobol"


#: ``[scheme://]host:port`` of a Dask scheduler: a host name, an IPv4 address or an IPv6
#: address in brackets, and a port (what ``distributed`` can connect to).
_DASK_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?"
                           r"|\[[0-9A-Fa-f:.]+\]):(\d{1,5})$")


class ExecutionSettings(_Strict):
    executor: Literal["local", "inline", "dask"] = "local"
    workers: int = Field(2, ge=1, le=256)
    batch_size: int = Field(16, ge=1, le=4096)
    chunk_size: int = Field(250, ge=1, le=100_000)
    #: empty: a local Dask cluster; else ``[tcp://]host:port`` of an existing scheduler
    dask_scheduler: str = ""

    @field_validator("dask_scheduler")
    @classmethod
    def _scheduler_address(cls, value: str) -> str:
        """A malformed address is refused when the settings are read, not when a stage runs."""
        if value == "":
            return value
        m = _DASK_ADDRESS.match(value)
        if m is None or not 0 < int(m.group(1)) < 65536:
            raise ValueError(f"not a Dask scheduler address: {printable(value)!r} (expected [tcp://]host:port, "
                             "e.g. tcp://10.0.0.5:8786, or empty for a local cluster)")
        return value


class IngestSettings(_Strict):
    source: str = ""
    format: Literal["wingopt", "tornado"] = "wingopt"
    rtol: float = Field(1e-9, gt=0, le=1e-3)


class SplitSettings(_Strict):
    strata_bins: int = Field(4, ge=1, le=10)


class TrainSettings(_Strict):
    """Networks and ridge (SPEC §6, paper App. B); defaults are the paper's values."""

    members: int = Field(5, ge=2, le=64, description="ensemble members")
    epochs: int = Field(12, ge=1, le=10_000)
    batch_size_cpu: int = Field(4096, ge=8, le=1 << 20)
    batch_size_cuda: int = Field(8192, ge=8, le=1 << 20)
    lr: float = Field(2e-3, gt=0, le=1.0)
    weight_decay: float = Field(1e-5, ge=0, le=1.0)
    smooth_l1_delta: float = Field(0.5, gt=0, le=1e3)
    ridge_alpha: float = Field(1e-4, ge=0, le=1e6)
    #: cpu | cuda | auto (CUDA when present). Results differ between devices in the last
    #: bits, so the device is a parameter, and the one used is recorded in the metrics.
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    #: Beyond the paper (issue 21): closed-form baselines the surrogates learn the correction
    #: to (``wingopt.surrogate.priors.GROUPS``); empty is the paper's models.
    priors: list[Literal["lift_slope", "induced_drag", "lever_arm", "root_loads", "dimensional", "tail", "camber"]] = Field(
        [], description="physics priors (residual baselines) of the surrogates")
    #: With ``priors``: what the correction the models learn is scaled by. ``label``: the
    #: labels' training sd (the first extended runs); ``residual``: each target's own
    #: correction sd on the training rows, so every target's correction is learned at unit
    #: scale (``docs/surrogate.md``). Without priors it changes nothing.
    prior_scaling: Literal["label", "residual"] = Field(
        "label", description="scale of the learned correction with train.priors: label sd or residual sd")

    @model_validator(mode="after")
    def _distinct_priors(self):
        if len(set(self.priors)) != len(self.priors):
            raise ValueError(f"train.priors names a prior twice: {self.priors}")
        return self

    @model_serializer(mode="wrap")
    def _omit_default_scaling(self, handler):
        """``prior_scaling`` enters the dump (so the params hash) only away from its default:
        studies made before it existed, every faithful one included, keep their hashes."""
        d = handler(self)
        if d.get("prior_scaling") == "label":
            d.pop("prior_scaling")
        return d


class LightGBMSettings(_Strict):
    """The 16 LightGBM baseline regressors (paper App. B)."""

    n_trees: int = Field(150, ge=1, le=100_000)
    learning_rate: float = Field(0.05, gt=0, le=1.0)
    num_leaves: int = Field(31, ge=2, le=131_072)
    min_child_samples: int = Field(20, ge=1, le=1_000_000)
    feature_fraction: float = Field(0.9, gt=0, le=1.0)
    lambda_l2: float = Field(1e-4, ge=0, le=1e6)


class CalibrateSettings(_Strict):
    """Support score and conformal calibration (SPEC §7, paper App. D); paper values."""

    levels: list[float] = Field([0.90, 0.95], min_length=1, description="nominal coverages calibrated")
    certificate_level: float = Field(0.95, description="the level of the optimisation certificate")
    neighbours: int = Field(20, ge=1, le=1000, description="k of the support score d_k")
    floor_quantile: float = Field(0.10, ge=0, le=1, description="Q of the calibration sigma in the floor")
    floor_fraction: float = Field(0.01, gt=0, le=1, description="share of the training sd in the floor")
    support_percentiles: list[float] = Field([50.0, 80.0, 95.0], min_length=1)
    # beyond the paper (issue 21, wingopt.calibration.shift; docs/calibration.md): the
    # shift-aware interval methods also fitted; [] is the paper's calibration
    shift_methods: list[Literal["support_normalised", "weighted_joint"]] = Field(
        [], description="shift-aware methods fitted besides the paper's four")
    ratio_penalty: float = Field(1.0, gt=0, le=1e6, description="L2 penalty of weighted_joint's density-ratio classifier")

    @model_validator(mode="after")
    def _consistent(self):
        if len(set(self.shift_methods)) != len(self.shift_methods):
            raise ValueError(f"calibrate.shift_methods holds a method twice: {self.shift_methods}")
        if any(not 0 < v < 1 for v in self.levels) or len({round(100 * v, 6) for v in self.levels}) != len(self.levels):
            raise ValueError(f"calibrate.levels must be distinct values in (0, 1), got {self.levels}")
        if self.certificate_level not in self.levels:
            raise ValueError(f"calibrate.certificate_level {self.certificate_level} is not one of calibrate.levels "
                             f"{self.levels}")
        p = self.support_percentiles
        if any(b <= a for a, b in zip(p, p[1:])) or p[0] <= 0 or p[-1] >= 100:
            raise ValueError(f"calibrate.support_percentiles must increase strictly within (0, 100), got {p}")
        return self


class SearchSettings(_Strict):
    """Robust three-speed search (SPEC §8, paper App. E); defaults are the paper's values."""

    log2_geometries: int = Field(14, ge=4, le=20, description="2**k scrambled-Sobol geometries")
    weight: float = Field(5886.0, gt=0, description="W [N]")
    speeds: list[float] = Field([38.0, 45.0, 52.0], min_length=1, max_length=8)
    speed_weights: list[float] = Field([0.25, 0.50, 0.25], min_length=1, max_length=8)
    alpha_range: list[float] = Field([-2.5, 7.5], min_length=2, max_length=2, description="trim range [deg]")
    bisection_steps: int = Field(15, ge=1, le=60)
    # the certificate's interval method; support_normalised and weighted_joint (issue 21,
    # beyond the paper) need calibrate.shift_methods to hold them
    method: Literal["global_joint", "support_mondrian", "support_normalised", "weighted_joint"] = "global_joint"
    level: float = Field(0.95, gt=0, lt=1, description="level of the certificate bounds")
    lift_tolerance: float = Field(0.05, gt=0, lt=1, description="tau_L of paper Eq. E2")
    load_percentile: float = Field(95.0, gt=0, lt=100, description="training percentile of |C_shear|, |C_twist|")
    support_percentile: float = Field(95.0, gt=0, lt=100, description="calibration percentile of d20")
    sensitivity_lift_tolerances: list[float] = Field([0.03, 0.05, 0.07], max_length=16)
    sensitivity_load_percentiles: list[float] = Field([90.0, 95.0, 99.0], max_length=16)
    # the directional deficit's required margins (docs/search.md, "Directional objective"):
    # "training_share" sets tau_beta s_Nbeta to the N_beta that directional_share_beta of the
    # training rows reach and -tau_r s_Nr to the N_r that directional_share_r of them stay
    # below (the paper's satisfied shares, 24.63% and 73.66%, at which its tau is 0);
    # "fixed" uses directional_tau_beta and directional_tau_r (0, 0: the paper's Eq. E9)
    directional_margin: Literal["training_share", "fixed"] = "training_share"
    directional_share_beta: float = Field(0.2463, gt=0, lt=1, description="training share with N_beta >= margin")
    directional_share_r: float = Field(0.7366, gt=0, lt=1, description="training share with N_r <= -margin")
    directional_tau_beta: float = Field(0.0, description="tau_beta [-] when directional_margin = fixed")
    directional_tau_r: float = Field(0.0, description="tau_r [-] when directional_margin = fixed")
    # beyond the paper (issue 22, wingopt.search.optimise): "sobol" is the paper's search
    optimizer: Literal["sobol", "nsga2"] = Field("sobol", description="sobol: the paper's sample; nsga2: NSGA-II")
    optimizer_population: int = Field(256, ge=8, le=100_000, description="NSGA-II population size")
    optimizer_budget: int = Field(4, ge=2, le=64, description="final run's budget, in Sobol budgets")

    @model_validator(mode="after")
    def _consistent(self):
        from wingopt.search.mission import Mission

        try:
            Mission(self.weight, tuple(self.speeds), tuple(self.speed_weights), tuple(self.alpha_range))
        except ValueError as exc:
            raise ValueError(f"search: {exc}") from None
        if any(not 0 < t < 1 for t in self.sensitivity_lift_tolerances) or \
                any(not 0 < q < 100 for q in self.sensitivity_load_percentiles):
            raise ValueError("search: sensitivity lift tolerances must lie in (0, 1) and load percentiles in (0, 100)")
        for name, values in (("sensitivity_lift_tolerances", [100 * t for t in self.sensitivity_lift_tolerances]),
                             ("sensitivity_load_percentiles", self.sensitivity_load_percentiles)):
            if len({round(v, 6) for v in values}) != len(values):
                raise ValueError(f"search.{name} holds the same value twice: {getattr(self, name)}")
        if self.method == "weighted_joint" and self.optimizer != "sobol":
            raise ValueError("search.method = weighted_joint needs search.optimizer = sobol (its density ratio is "
                             "fitted to the Sobol sample's operating points)")
        return self


class FreezeSettings(_Strict):
    """The frozen representatives (paper App. E, Eq. E11–E13)."""

    designs: int = Field(20, ge=4, le=1000, description="representatives frozen (minima, knee, farthest points)")


class Preset(_Strict):
    name: str
    description: str = ""
    study: StudySettings = StudySettings()
    solver: SolverSettings = SolverSettings()
    generate: GenerateSettings = GenerateSettings()
    execution: ExecutionSettings = ExecutionSettings()
    ingest: IngestSettings = IngestSettings()
    split: SplitSettings = SplitSettings()
    train: TrainSettings = TrainSettings()
    lightgbm: LightGBMSettings = LightGBMSettings()
    calibrate: CalibrateSettings = CalibrateSettings()
    search: SearchSettings = SearchSettings()
    freeze: FreezeSettings = FreezeSettings()

    def section(self, name: str) -> dict:
        return getattr(self, name).model_dump(mode="json")


DEFAULT_PRESET = "quick"


def parse_override(item: str) -> tuple[str, str, object]:
    """``section.key=value`` -> (section, key, value); the value is read as JSON if it parses."""
    if "=" not in item:
        raise ConfigError(f"--set {item}: expected section.key=value")
    key, text = item.split("=", 1)
    if key.count(".") != 1:
        raise ConfigError(f"--set {item}: the key must be section.key (e.g. study.n_cases)")
    section, name = key.strip().split(".")
    try:
        value = json.loads(text)
    except ValueError:
        value = text
    return section, name, value


def merge_overrides(base: Iterable[str], new: Iterable[str]) -> list[str]:
    """``base`` overrides updated by ``new`` ones (a later value of the same key wins)."""
    merged: dict[str, str] = {}
    for item in [*base, *new]:
        merged[item.split("=", 1)[0].strip()] = item
    return list(merged.values())


def is_preset_file(name: str) -> bool:
    """A preset given as a path (``--preset path/to/my.toml``) rather than a shipped name."""
    return name.endswith(".toml") or "/" in name or os.sep in name


def preset_path(name: str) -> Path:
    """The TOML file of a shipped preset (``smoke``, ``quick``, ``paper``) or of a
    user-supplied preset file."""
    if is_preset_file(name):
        path = Path(name).expanduser()
        if not path.is_file():
            raise ConfigError(f"preset file {path} not found")
        return path
    path = stages_dir() / "presets" / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in (stages_dir() / "presets").glob("*.toml"))
        raise ConfigError(f"unknown preset '{name}' (presets: {', '.join(known)}; or a path to a .toml file)")
    return path


def load_preset(name: str, overrides: Iterable[str] = ()) -> Preset:
    """The settings of preset ``name`` (a shipped name or a .toml path) with ``overrides``."""
    path = preset_path(name)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"preset {path}: {exc}") from None
    if "name" in raw:
        raise ConfigError(f"preset {path}: 'name' is not a setting (the preset's name is its file)")
    raw["name"] = name
    for item in overrides:
        section, key, value = parse_override(item)
        if section not in Preset.model_fields or section in ("name", "description"):
            raise ConfigError(f"--set {item}: unknown section '{section}'")
        fields = Preset.model_fields[section].annotation.model_fields
        if key not in fields:
            raise ConfigError(f"--set {item}: unknown parameter '{key}' (section {section} has {', '.join(fields)})")
        if fields[key].annotation is str:  # text parameters take the text as given
            value = item.split("=", 1)[1]
        if not isinstance(raw.setdefault(section, {}), dict):
            raise ConfigError(f"preset {path}: '{section}' must be a table of settings ([{section}]), "
                              f"not {type(raw[section]).__name__} {printable(raw[section])!r:.40}")
        raw[section][key] = value
    try:
        return Preset.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(f"preset '{name}': {first_error(exc)}") from None


# ---------------------------------------------------------------------- partitions

def partition_sizes(n_cases: int) -> dict[str, int]:
    """Partition sizes in the proportions of paper Table 4; training takes the remainder.

    The OOD size is a multiple of six (equal categories). 150,000 cases give exactly the
    paper's 73,000 / 15,000 / 15,000 / 15,000 / 20,000 / 12,000.
    """
    f = {k: v / PAPER_CASES for k, v in PAPER_PARTITIONS.items()}
    per_cat = max(1, round(n_cases * f["ood"] / N_OOD_CATEGORIES))
    sizes = {"ood": per_cat * N_OOD_CATEGORIES}
    for k in ("validation", "calibration", "id_test", "hidden"):
        sizes[k] = max(1, round(n_cases * f[k]))
    sizes["train"] = n_cases - sum(sizes.values())
    if sizes["train"] < 1:
        raise ConfigError(f"study.n_cases = {n_cases} is too small to partition")
    return {k: sizes[k] for k in PAPER_PARTITIONS}
