"""What the CLI prints of text it did not write itself, and the one error boundary of every command.

Every path, value and message that reaches the terminal through rich goes through
:func:`shown`: control characters are escaped (``wingopt.errors.printable``, so a
file's bytes cannot move the cursor or recolour the terminal) and rich markup is escaped
(a folder named ``a[/]b`` or ``[bold red]`` is printed as it is, never parsed).

:class:`Boundary` is the root command group: an ``OSError`` (a path too long, a read-only
or pseudo file system, a permission refused, a full disk) or a ``MemoryError`` that escapes
a command becomes one line, ``error: PATH: reason``, and exit code 2. Every file wingopt
writes goes through a temporary file and a rename (``pipeline.store.atomic_write``), so a
write that fails leaves the previous file, or none, never half of one.
"""

from __future__ import annotations

import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from wingopt.errors import os_error_message, printable


def shown(text: object) -> str:
    """``text`` safe to print through rich: control characters and markup escaped."""
    return escape(printable(text))


def error_line(message: object, console: Console | None = None) -> None:
    """Print ``error: message`` (user text escaped) on stderr as one line."""
    (console or Console(stderr=True)).print(f"[bold red]error:[/] {shown(message)}", highlight=False, soft_wrap=True)




class Boundary(TyperGroup):
    """The root group: operating-system and memory failures of any command as one line, exit 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            raise  # click handles a closed pipe (``wingopt status | head``)
        except OSError as exc:
            message = os_error_message(exc)
        except MemoryError:
            message = "out of memory (use a smaller batch, lattice or study)"
        error_line(message)
        raise typer.Exit(2)
