"""Presets: the composition of every section's settings, read from a TOML file
(``stagedefs/presets/<name>.toml`` or a user's file) with ``--set section.key=value``
overrides. Each section's model is declared by the package it configures; this module only
composes them.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Iterable
from pathlib import Path

from pydantic import ValidationError

from wingopt.calibration.settings import CalibrateSettings
from wingopt.errors import ConfigError, first_error, printable
from wingopt.pipeline.definitions import stages_dir
from wingopt.pipeline.settings import (ExecutionSettings, GenerateSettings, IngestSettings, SplitSettings,
                                       StudySettings)
from wingopt.search.settings import FreezeSettings, SearchSettings
from wingopt.settingsbase import Strict
from wingopt.solver.settings import SolverSettings
from wingopt.surrogate.settings import LightGBMSettings, TrainSettings


class Preset(Strict):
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


#: Longest chain of ``base`` presets (a preset that names itself, directly or not, is refused).
_MAX_BASES = 8


def _read(path: Path, chain: tuple[Path, ...] = ()) -> dict:
    """The preset file's settings, on top of its ``base`` preset's (``base = "quick"``, or a
    .toml path relative to this file): a section's keys override the base's one by one."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"preset {path}: {exc}") from None
    if "name" in raw:
        raise ConfigError(f"preset {path}: 'name' is not a setting (the preset's name is its file)")
    base = raw.pop("base", None)
    if base is None:
        return raw
    if not isinstance(base, str) or not base:
        raise ConfigError(f"preset {path}: 'base' must name a preset (e.g. base = \"quick\"), "
                          f"not {printable(base)!r:.40}")
    base_path = preset_path(str(path.parent / base) if is_preset_file(base) else base)
    if base_path.resolve() in {p.resolve() for p in (*chain, path)} or len(chain) >= _MAX_BASES:
        raise ConfigError(f"preset {path}: its bases form a cycle or a chain longer than {_MAX_BASES} "
                          f"({' -> '.join(p.name for p in (*chain, path, base_path))})")
    merged = _read(base_path, (*chain, path))
    for key, value in raw.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def load_preset(name: str, overrides: Iterable[str] = ()) -> Preset:
    """The settings of preset ``name`` (a shipped name or a .toml path) with ``overrides``."""
    path = preset_path(name)
    raw = _read(path)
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
