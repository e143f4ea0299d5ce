"""Errors of wingopt, every refusal one of these with a one-line message, and the helpers
that make messages safe to print and hints safe to paste.

A leaf module (it imports nothing of wingopt): the domain packages (solver, surrogate,
calibration, search) raise ``ConfigError``/``PipelineError`` from here without importing
the pipeline layer, and the runner (``call_stage``) prefixes the stage's name once."""

from __future__ import annotations

from pathlib import Path

#: The workspace the CLI uses when ``--workspace``/``-w`` is not given.
DEFAULT_WORKSPACE = "workspace"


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
    """An information-access rule (paper §3.1, §3.5) forbids this read or run.

    ``rule`` is the rule's name as written in ``docs/pipeline.md``.
    """

    def __init__(self, rule: str, message: str):
        super().__init__(f"[{rule}] {message}")
        self.rule = rule


class WorkspaceBusy(PipelineError):
    """Another wingopt process holds the workspace."""


class WorkspacePathError(PipelineError):
    """A write or removal would follow a symbolic link inside the workspace, or leave it."""


class StageFailed(PipelineError):
    """A stage function refused its inputs; ``report`` lists every reason (one per line)."""

    def __init__(self, message: str, report: list[str] | None = None):
        super().__init__(message)
        self.report = list(report or [])


def os_error_message(exc: OSError) -> str:
    """``PATH: reason`` (``PATH -> PATH2: reason`` for a rename) of an ``OSError``, with a
    word on what to do for a full disk or a name too long."""
    import errno

    paths = [printable(p) for p in (exc.filename, exc.filename2) if p is not None]
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno == errno.ENAMETOOLONG:
        reason += " (a file name may have at most 255 bytes)"
    elif exc.errno in (errno.ENOSPC, errno.EDQUOT):
        reason += " (free some space, then rerun: finished chunks are kept and the run resumes)"
    return (" -> ".join(paths) + ": " if paths else "") + reason


def first_of(problems) -> str:
    """The first of several problems, for a one-line message: ``"x (and 2 more)"``."""
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return f"{problems[0]}{more}"


def first_error(exc) -> str:
    """A pydantic ValidationError as one line: ``'where.it.is': what is wrong``."""
    e = exc.errors()[0]
    where = ".".join(str(p) for p in e["loc"])
    return f"'{where}': {e['msg']}" if where else e["msg"]


#: Unicode categories shown escaped: controls (C0, C1, DEL), format characters (bidi
#: overrides, zero-width joiners), surrogates, private-use and unassigned code points,
#: line and paragraph separators.
_HIDDEN_CATEGORIES = frozenset({"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"})
_NAMED_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def printable(text: object) -> str:
    """``text`` with every character that could move the cursor, recolour the terminal or
    hide text shown as an escape (``\\x1b``, ``\\n``, ``\\u202e``), everything else as
    is. Any text from a user's file or argument that appears in a message goes through it,
    so a message is one line and shows what the file holds."""
    import unicodedata

    text = str(text)
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if ch in _NAMED_ESCAPES:
            out.append(_NAMED_ESCAPES[ch])
        elif unicodedata.category(ch) in _HIDDEN_CATEGORIES:
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
        else:
            out.append(ch)
    return "".join(out)


def shell_quote(text: object) -> str:
    """``text`` as one shell word that names exactly it when pasted: ``shlex.quote`` for
    printable text; bash's ``$'...'`` with escapes where the text holds a newline or another
    character :func:`printable` would show escaped (so the hint, shown as printed, still
    names the same folder)."""
    import shlex

    text = str(text)
    if text.isprintable():
        return shlex.quote(text)
    out = []
    for ch in text:
        if ch in ("\\", "'"):
            out.append("\\" + ch)
        elif ch.isprintable():
            out.append(ch)
        else:
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x80 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
    return "$'" + "".join(out) + "'"


def command(args: str, workspace: Path | str | None = None) -> str:
    """A wingopt command line for a hint, as the user can type it: ``wingopt <args>``, with
    ``-w <workspace>`` when the workspace is not the default one (quoted for the shell)."""
    line = f"wingopt {args}"
    if workspace is not None and Path(workspace).absolute() != Path(DEFAULT_WORKSPACE).absolute():
        line += f" -w {shell_quote(workspace)}"
    return line


def new_study_command(parent: Path | str) -> str:
    """The command that starts a new study after the one in ``parent`` (a fresh folder,
    the parent's settings, a new seed: ``new-study-needs-new-seed``)."""
    return f"wingopt study new NEW_FOLDER --from {shell_quote(parent)} --set study.seed=<new>"
