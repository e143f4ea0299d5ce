"""The study record (``study.json``): the preset, the ``--set`` overrides and the lineage
of the study in a workspace.

A lineage record is an id, the time of creation and, for a study started with
``wingopt study new --from OLD``, the parent study (its folder, lineage id, lockfile
sha256, seed, and the stages that spent its sealed labels or designs).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from wingopt.pipeline import lockfile as lf
from wingopt.pipeline import policy
from wingopt.pipeline import store
from wingopt.pipeline.definitions import Definitions, load_definitions
from wingopt.pipeline.presets import DEFAULT_PRESET, Preset, is_preset_file, load_preset, merge_overrides
from wingopt.errors import ConfigError, TamperError, command
from wingopt.pipeline.hashing import canonical_json, params_hash, sha256_file

STUDY_NAME = "study.json"


def read_study(workspace: Path) -> dict:
    """``study.json`` of a workspace (``{}`` when there is none); a damaged one is refused."""
    path = Path(workspace) / STUDY_NAME
    if Path(workspace).exists() and not Path(workspace).is_dir():
        raise ConfigError(f"workspace {workspace} is a file, not a folder")
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        data = None
    ok = isinstance(data, dict) and isinstance(data.get("preset", ""), str) and \
        isinstance(data.get("overrides", []), list) and all(isinstance(x, str) for x in data.get("overrides", [])) \
        and isinstance(data.get("lineage") or {}, dict)
    if not ok:
        raise ConfigError(f"{path} is not a valid study record; delete it or pass --preset")
    return data


def absolute_preset(preset: str | None) -> str | None:
    """A preset file given by path is recorded by its absolute path (the study does not
    depend on the directory it is run from); shipped presets by name."""
    if preset and is_preset_file(preset):
        return str(Path(preset).expanduser().resolve())
    return preset


def absolute_source(definitions: Definitions, item: str) -> str:
    """``--set`` of an external-source folder or of ``study.parent``, made absolute so the
    study does not depend on the directory it is run from; other overrides as given."""
    key, _, value = item.partition("=")
    sources = {s.external_source for s in definitions.stages if s.external_source} | {"study.parent"}
    if key.strip() in sources and value:
        return f"{key.strip()}={Path(value).expanduser().resolve()}"
    return item


def settings(workspace: Path, definitions: Definitions, preset: str | None,
             overrides: Iterable[str] | None) -> tuple[str, list[str]]:
    """The preset name and overrides a command runs with: None uses the recorded study's
    (the default preset for a new workspace); ``--preset`` starts again from that preset
    alone; new overrides are merged into the recorded ones, the later value of a key winning."""
    recorded = read_study(workspace)
    name = absolute_preset(preset) or recorded.get("preset", DEFAULT_PRESET)
    base = [] if preset is not None else list(recorded.get("overrides", []))
    return name, merge_overrides(base, [absolute_source(definitions, o) for o in overrides or []])


def new_lineage(preset: str, overrides: list[str], parent: dict | None, now: float) -> dict:
    """A lineage record: an id from the settings, the parent and the time of creation."""
    created = lf.utc(now)
    ident = params_hash({"preset": preset, "overrides": overrides, "parent": parent, "created": created})[:16]
    return {"id": ident, "created": created, "parent": parent}


def record_study(workspace: Path, preset: str, overrides: list[str], now: float) -> None:
    """Write the study's settings (only if they changed); its lineage is kept, or begun on
    a first record."""
    lineage = read_study(workspace).get("lineage") or new_lineage(preset, overrides, None, now)
    text = canonical_json({"preset": preset, "overrides": overrides, "lineage": lineage})
    path = Path(workspace) / STUDY_NAME
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        store.write_text_atomic(path, text, workspace=workspace)


def record_settings(workspace: Path, preset: str, overrides: list[str], now: float, explicit: bool,
                    starting: lf.Lock | None = None) -> None:
    """Record the settings a run uses in ``study.json``:

    * as a stage starts (``starting``: the lock then) in a study with no locked stage yet,
      whatever was given: a first run killed before any stage completed is resumed by a
      rerun without ``--preset``; a rerun with another preset is recorded (nothing is
      locked yet, so nothing contradicts it);
    * once a stage has completed, or everything is up to date, when the settings were
      given (``explicit``: ``--preset`` or ``--set``) or the workspace has no record yet.
      A run refused or failed in a study with locked stages records nothing.
    """
    if starting is not None:
        if starting.stages:
            return
    elif not explicit and (Path(workspace) / STUDY_NAME).is_file():
        return
    record_study(workspace, preset, overrides, now)


def _lock_disagreement(lock: lf.Lock, settings: Preset) -> str | None:
    """The first parameter that a locked stage recorded with another value than the
    settings give (``section.key``, both values and the stage), or None when every key of
    every entry's ``params`` agrees."""
    for name, e in sorted(lock.stages.items()):
        for sec, vals in sorted(e.params.items()):
            try:
                current = settings.section(sec)
            except AttributeError:
                return f"section [{sec}] of stage '{name}' is not a settings section"
            for key, value in sorted(vals.items()):
                if current.get(key, _ABSENT) != value:
                    mine = json.dumps(current[key]) if key in current else "absent"
                    return (f"{sec}.{key} is {mine} in {STUDY_NAME} but {json.dumps(value)} in {lf.LOCK_NAME} "
                            f"(stage '{name}')")
    return None


_ABSENT = object()


def _parent_record(parent: Path) -> tuple[dict, str, list[str]]:
    """What a new study records of its parent, and the parent's preset and overrides.

    The parent's lock is the authority: its entries record the parameters
    each stage ran with, bound to their files by the run digests that ``lock check``
    verifies. ``study.json`` only names those settings (a preset and overrides) and can be
    edited, so it must reproduce every parameter the lock records, or the parent is
    refused, naming the first disagreement. The parent's seed is then the one its lock
    records."""
    if not (Path(parent) / lf.LOCK_NAME).is_file():
        raise ConfigError(f"--from {parent}: no study there (no {lf.LOCK_NAME})")
    old = read_study(parent)
    preset, overrides = old.get("preset", DEFAULT_PRESET), list(old.get("overrides", []))
    from wingopt.pipeline.state import StageStates

    definitions, settings = load_definitions(), load_preset(preset, overrides)
    # what the new study records of its parent (seed, spent labels) is only as good as the lock
    problems = StageStates(Path(parent), definitions, settings).check()
    if problems:
        raise TamperError(f"--from {parent}: its lock does not match its artifacts ({problems[0]}); "
                          f"`{command('lock check', parent)}` lists every mismatch")
    lock = lf.read(Path(parent))  # any schema: the parent is only read
    disagreement = _lock_disagreement(lock, settings)
    if disagreement:
        raise ConfigError(f"--from {parent}: its {STUDY_NAME} disagrees with its lock: {disagreement}; the lock "
                          f"records what the study ran with, so restore {STUDY_NAME} (or bring the study up to "
                          "date) before starting a study from it")
    seeds = sorted({e.params["study"]["seed"] for e in lock.stages.values() if "seed" in e.params.get("study", {})})
    record = {"workspace": str(Path(parent).resolve()), "lineage": (old.get("lineage") or {}).get("id"),
              "lock_sha256": sha256_file(Path(parent) / lf.LOCK_NAME),
              "seed": seeds[0] if seeds else settings.study.seed,
              "spent_by": policy.spent_by(definitions, parent)}
    return record, preset, overrides


def start_study(workspace: Path, preset: str | None = None, overrides: Iterable[str] | None = None,
                parent: Path | None = None, clock: Callable[[], float] = time.time) -> dict:
    """Begin a new study (a new lineage) in an empty ``workspace``; returns its record.

    With ``parent``, the new study starts from the parent's preset and overrides (those
    given here win) and records where it came from. If the parent has spent its sealed
    test labels or frozen or verified designs, the new study must use another
    ``study.seed``: the same seed would reproduce the same, already-seen test labels.
    """
    ws = store.workspace_path(workspace)
    if ws.exists() and (not ws.is_dir() or any(ws.iterdir())):
        raise ConfigError(f"{ws} is not an empty folder: a new study needs a fresh workspace")
    parent_record, base = None, []
    if parent is not None:
        parent = store.workspace_path(parent)
        parent_record, old_preset, old_overrides = _parent_record(parent)
        preset = preset or old_preset
        # the parent's own pointer to its parent is not the new study's (it follows the parent)
        base = [o for o in old_overrides if o.split("=", 1)[0].strip() != "study.parent"] \
            if preset == old_preset else []
    preset = absolute_preset(preset) or DEFAULT_PRESET
    merged = merge_overrides(base, overrides or [])
    chosen = load_preset(preset, merged)  # refuses bad settings before anything is written
    if parent_record:
        policy.refuse_same_seed(parent, parent_record, chosen.study.seed)
    record = {"preset": preset, "overrides": merged, "lineage": new_lineage(preset, merged, parent_record, clock())}
    ws.mkdir(parents=True, exist_ok=True)
    store.write_text_atomic(ws / STUDY_NAME, canonical_json(record), workspace=ws)
    return record


def record_preset_place(workspace: Path, preset: str) -> dict:
    """``wingopt study preset``: record where the study's preset file is now (it was moved
    or renamed), keeping the recorded overrides and lineage. The file must load with those
    overrides; whether its settings still match what the lock records is then judged as
    for any run (``wingopt status``: changed settings make stages stale). Returns the new
    record."""
    ws = store.workspace_path(workspace)
    old = read_study(ws)
    if not old:
        raise ConfigError(f"{ws} holds no study record ({STUDY_NAME}); start one with `wingopt run` or "
                          "`wingopt study new`")
    if not is_preset_file(preset):
        raise ConfigError(f"{preset}: not a preset file (a shipped preset is chosen with --preset {preset})")
    place = absolute_preset(preset)
    overrides = list(old.get("overrides", []))
    load_preset(place, overrides)  # refuses a missing or bad file before anything is written
    record = {**old, "preset": place}
    store.write_text_atomic(ws / STUDY_NAME, canonical_json(record), workspace=ws)
    return record

