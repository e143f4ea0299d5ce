"""Workspace process lock: one wingopt run per workspace at a time.

An exclusive ``flock`` on ``.wingopt-process`` in the workspace, held for the whole run.
The kernel drops it when the holder dies, so a lock left by a killed process is stale by
construction; the file's pid record is only informative (it names the holder in the
refusal, and a stale record is reported as such and replaced).

The file is opened without following a link (``O_NOFOLLOW``, after ``store.safe_path``)
and must be a plain file of its own (one hard link): the record is truncated and
rewritten, which must never reach a file outside the workspace.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import stat
import time
from pathlib import Path

from wingopt.errors import WorkspaceBusy, WorkspacePathError
from wingopt.pipeline.store import safe_path

PROCESS_LOCK_NAME = ".wingopt-process"


class WorkspaceLock:
    """Context manager: ``with WorkspaceLock(ws): ...``; refuses if another process holds it."""

    def __init__(self, workspace: Path):
        self.path = Path(workspace) / PROCESS_LOCK_NAME
        self._fh = None
        self.stale_record: dict | None = None

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = _open_plain(safe_path(self.path.parent, self.path.name), shown=self.path)
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = _parse(fh.read())
            fh.close()
            who = f"pid {holder.get('pid', '?')} on {holder.get('host', '?')} since {holder.get('since', '?')}"
            raise WorkspaceBusy(f"workspace {self.path.parent} is in use by another wingopt run ({who})") from None
        fh.seek(0)
        previous = _parse(fh.read())
        if previous:
            self.stale_record = previous  # its holder died without releasing: the lock was stale
        fh.seek(0)
        fh.truncate()
        fh.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                             "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}))
        fh.flush()
        self._fh = fh
        return self

    def __exit__(self, *exc):
        fh, self._fh = self._fh, None
        if fh is not None:
            fh.seek(0)
            fh.truncate()
            fh.flush()
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            fh.close()
        return False


def _open_plain(path: Path, shown: Path | None = None):
    """``path`` opened for reading and appending, created if needed, refused if it is a
    link, not a plain file, or a hard link shared with another name; errors name it as
    ``shown`` (the path as the user gave the workspace)."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        raise WorkspacePathError(f"refusing to open the process lock {shown or path}: {exc.strerror}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        os.close(fd)
        what = "not a plain file" if not stat.S_ISREG(st.st_mode) else f"a hard link ({st.st_nlink} names)"
        raise WorkspacePathError(f"refusing to write the process lock {path}: it is {what}; remove it")
    return os.fdopen(fd, "a+", encoding="utf-8")


def _parse(text: str) -> dict:
    try:
        data = json.loads(text) if text.strip() else {}
    except ValueError:
        return {"pid": "?"}
    return data if isinstance(data, dict) else {}
