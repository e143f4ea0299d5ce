"""Errors of the pipeline layer. Every refusal is one of these, with a one-line message."""

from __future__ import annotations


class PipelineError(Exception):
    """A refusal or failure the CLI reports as a one-line error (exit code 2)."""

    exit_code = 2


class ConfigError(PipelineError):
    """A stage definition, preset or ``--set`` override is invalid."""


class LockfileError(PipelineError):
    """The lockfile is unreadable or does not validate."""


class TamperError(PipelineError):
    """An artifact on disk does not match the hash recorded in the lockfile."""


class StaleError(PipelineError):
    """A stage's inputs are missing, stale or tampered, so it may not run."""


class SealError(PipelineError):
    """An information-access rule (paper §3.4, §3.11) forbids this read or run.

    ``rule`` is the rule's name as written in ``docs/pipeline.md``.
    """

    def __init__(self, rule: str, message: str):
        super().__init__(f"[{rule}] {message}")
        self.rule = rule


class WorkspaceBusy(PipelineError):
    """Another wingopt process holds the workspace."""


class StageFailed(PipelineError):
    """A stage function refused its inputs; ``report`` lists every reason (one per line)."""

    def __init__(self, message: str, report: list[str] | None = None):
        super().__init__(message)
        self.report = list(report or [])


def first_error(exc) -> str:
    """A pydantic ValidationError as one line: ``'where.it.is': what is wrong``."""
    e = exc.errors()[0]
    where = ".".join(str(p) for p in e["loc"])
    return f"'{where}': {e['msg']}" if where else e["msg"]
