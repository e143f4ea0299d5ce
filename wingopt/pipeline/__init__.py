"""Pipeline layer: artifact store, lockfile, seals, process lock, runner.

Everything that touches the workspace lives here; stage functions in
``wingopt.stages`` are pure ``run(inputs, params, ctx) -> outputs``.

The names below are imported on first use (PEP 562 ``__getattr__``): importing
``wingopt.pipeline`` or one light submodule (``errors``, ``seals``) does not load the
runner, pyarrow or the settings models.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: public name -> the submodule that defines it
_EXPORTS = {
    "Definitions": "definitions", "Preset": "definitions", "load_definitions": "definitions",
    "load_preset": "definitions", "partition_sizes": "definitions",
    "ConfigError": "errors", "LockfileError": "errors", "PipelineError": "errors", "SealError": "errors",
    "StageFailed": "errors", "StaleError": "errors", "TamperError": "errors", "WorkspaceBusy": "errors",
    "Context": "contract",
    "RunResult": "runner", "Runner": "runner", "StageState": "runner",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from wingopt.pipeline.contract import Context
    from wingopt.pipeline.definitions import Definitions, Preset, load_definitions, load_preset, partition_sizes
    from wingopt.pipeline.errors import (ConfigError, LockfileError, PipelineError, SealError, StageFailed,
                                         StaleError, TamperError, WorkspaceBusy)
    from wingopt.pipeline.runner import RunResult, Runner, StageState


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:  # also the path by which `from wingopt.pipeline import store` finds a submodule
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
