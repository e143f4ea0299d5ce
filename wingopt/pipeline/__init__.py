"""Pipeline layer: artifact store, lockfile, seals, process lock, runner.

Everything that touches the workspace lives here; stage functions in
``wingopt.stages`` are pure ``run(inputs, params, ctx) -> outputs``.

The names below are imported on first use (PEP 562 ``__getattr__``): importing
``wingopt.pipeline`` or one light submodule (``errors``, ``seals``) does not load the
runner, pyarrow or the settings models.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wingopt.lazy import lazy_exports

#: public name -> the submodule that defines it
_EXPORTS = {
    "Definitions": "definitions", "Preset": "definitions", "load_definitions": "definitions",
    "load_preset": "definitions", "partition_sizes": "definitions",
    "ConfigError": "errors", "LockfileError": "errors", "PipelineError": "errors", "SealError": "errors",
    "StageFailed": "errors", "StaleError": "errors", "TamperError": "errors", "WorkspaceBusy": "errors",
    "WorkspacePathError": "errors",
    "Context": "contract",
    "RunResult": "runner", "Runner": "runner", "StageState": "runner",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from wingopt.pipeline.contract import Context
    from wingopt.pipeline.definitions import Definitions, Preset, load_definitions, load_preset, partition_sizes
    from wingopt.pipeline.errors import (ConfigError, LockfileError, PipelineError, SealError, StageFailed,
                                         StaleError, TamperError, WorkspaceBusy, WorkspacePathError)
    from wingopt.pipeline.runner import RunResult, Runner, StageState

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
