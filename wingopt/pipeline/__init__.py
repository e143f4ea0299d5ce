"""Pipeline layer: artifact store, lockfile, seals, process lock, runner.

Everything that touches the workspace lives here; stage functions in
``wingopt.stages`` are pure ``run(inputs, params, ctx) -> outputs``.

The names below are imported on first use (PEP 562 ``__getattr__``): importing
``wingopt.pipeline`` or one light submodule (``seals``, ``definitions``) does not load the
runner, pyarrow or the settings models.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wingopt.lazy import lazy_exports

#: public name -> the submodule that defines it
_EXPORTS = {
    "Definitions": "definitions", "load_definitions": "definitions",
    "Preset": "presets", "load_preset": "presets", "partition_sizes": "settings",
    **{name: "wingopt.errors" for name in ("ConfigError", "LockfileError", "PipelineError", "SealError",
                                            "StageFailed", "StaleError", "TamperError", "WorkspaceBusy",
                                            "WorkspacePathError")},
    "Context": "contract",
    "RunResult": "runner", "Runner": "runner", "StageState": "runner",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from wingopt.pipeline.contract import Context
    from wingopt.errors import (ConfigError, LockfileError, PipelineError, SealError, StageFailed,
                                         StaleError, TamperError, WorkspaceBusy, WorkspacePathError)
    from wingopt.pipeline.definitions import Definitions, load_definitions
    from wingopt.pipeline.presets import Preset, load_preset
    from wingopt.pipeline.runner import RunResult, Runner, StageState
    from wingopt.pipeline.settings import partition_sizes

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
