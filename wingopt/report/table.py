"""A report table and the formatting of its cells: every cell is a string, numbers in
the digits the paper prints them in, a dash where a value is absent or not finite."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


DASH = "—"


@dataclass
class Table:
    """A rendered table: cells are already formatted strings."""

    key: str
    title: str
    source: str  # the paper's table it mirrors
    columns: list[str]
    rows: list[list[str]]
    note: str = ""
    paper_columns: set[int] = field(default_factory=set)  # indices of columns holding the paper's values
    paper_rows: set[int] = field(default_factory=set)  # indices of rows holding the paper's values


def num(x, fmt: str = ".4f") -> str:
    """``x`` formatted, or a dash when it is absent or not finite."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return DASH
    return format(x, fmt)


def pct(x, digits: int = 2) -> str:
    """A fraction as a percentage, or a dash when it is absent."""
    return DASH if x is None else f"{100 * x:.{digits}f}%"


def count(x) -> str:
    """A count with thousands separators, or a dash when it is absent."""
    return DASH if x is None else f"{int(x):,}"


def num_range(lo_hi, fmt: str = ".2f", scale: float = 1.0) -> str:
    """``"lo – hi"`` of a (min, max) pair, or a dash when it is absent."""
    if not lo_hi or any(v is None for v in lo_hi):
        return DASH
    return f"{format(lo_hi[0] * scale, fmt)} – {format(lo_hi[1] * scale, fmt)}"


def paper_columns(columns: list[str]) -> set[int]:
    """The indices of the columns that hold the paper's values (their headings start "paper")."""
    return {i for i, c in enumerate(columns) if c.startswith("paper")}


def make_table(key, title, source, columns, rows, note="") -> Table:
    """A :class:`Table`, its paper columns found from their headings."""
    return Table(key, title, source, columns, rows, note, paper_columns(columns))


def quantity_table(key, title, source, rows, note="") -> Table:
    """A table of single quantities: what, this study's value, the paper's."""
    return make_table(key, title, source, ["Quantity", "This study", "paper"], rows, note)
