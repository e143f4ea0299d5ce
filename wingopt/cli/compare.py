"""``wingopt lock compare A B``: artifact by artifact, equal or how far apart.

Display only; :mod:`wingopt.pipeline.compare` does the work and is imported inside the
command, so ``wingopt --help`` stays light.
"""

from __future__ import annotations

import typer
from rich.console import Console

from wingopt.cli.render import error_line, shown

err = Console(stderr=True)
out = Console()


def register(lock_app: typer.Typer) -> None:
    """Add ``compare`` to the ``wingopt lock`` group."""
    lock_app.command("compare")(lock_compare_cmd)


def lock_compare_cmd(a: str = typer.Argument(..., metavar="A", help="A workspace folder or a lock file."),
                     b: str = typer.Argument(..., metavar="B", help="A workspace folder or a lock file.")):
    """Compare two studies artifact by artifact: equal, or their largest relative difference.

    Exit 0 when every artifact has equal content hashes, 1 when any differs or is missing
    on one side (the table is printed), 2 on bad input."""
    from rich.table import Table

    from wingopt.pipeline.compare import compare, open_side
    from wingopt.errors import PipelineError

    try:
        rows = compare(open_side(a, "A"), open_side(b, "B"))
    except PipelineError as exc:
        error_line(exc, err)
        raise typer.Exit(2) from None
    differing = [r for r in rows if not r.equal]
    if not differing:
        out.print(f"lock compare: all {len(rows)} artifact(s) have equal content hashes", highlight=False)
        return
    t = Table(title=shown(f"lock compare: A = {a}, B = {b}"), show_lines=False)
    for name, justify in (("artifact", "left"), ("result", "left"), ("max rel. diff", "right"), ("where", "left")):
        t.add_column(name, justify=justify)
    for r in rows:
        size = "" if r.max_rel is None else ("inf" if r.max_rel == float("inf") else f"{r.max_rel:.3g}")
        t.add_row(shown(r.artifact), r.status, size, shown(r.where))
    out.print(t)
    out.print(f"{len(differing)} of {len(rows)} artifact(s) differ", highlight=False)
    raise typer.Exit(1)
