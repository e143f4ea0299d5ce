"""Pipeline layer: artifact store, lockfile, seals, process lock, runner.

Everything that touches the workspace lives here; stage functions in
``wingopt.stages`` are pure ``run(inputs, params, ctx) -> outputs``.
"""

from wingopt.pipeline.definitions import Definitions, Preset, load_definitions, load_preset, partition_sizes
from wingopt.pipeline.errors import (ConfigError, LockfileError, PipelineError, SealError, StageFailed, StaleError,
                                     TamperError, WorkspaceBusy)
from wingopt.pipeline.contract import Context
from wingopt.pipeline.runner import RunResult, Runner, StageState

__all__ = [
    "ConfigError", "Context", "Definitions", "LockfileError", "PipelineError", "Preset", "RunResult", "Runner",
    "SealError", "StageFailed", "StageState", "StaleError", "TamperError", "WorkspaceBusy", "load_definitions",
    "load_preset", "partition_sizes",
]
