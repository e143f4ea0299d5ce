"""The number formats and the markdown table of the generated docs tables
(``bench/paper_scale_doc.py``, ``bench/fresh_seed_tables.py``)."""

from __future__ import annotations

DASH = "—"


def f(x: float, d: int) -> str:
    """``x`` to ``d`` decimals, as Python formats the float (so 0.91775 gives 0.9177)."""
    return f"{x:.{d}f}"


def sec(x: float) -> str:
    return f"{x:,.1f}"


def n(x: float) -> str:
    return f"{int(round(x)):,}"


def pct(x: float, d: int = 1) -> str:
    return f"{100 * x:.{d}f}%"


def runs(share: float, total: int) -> str:
    return f"{int(round(share * total))}/{total}"


def hms(seconds: float) -> str:
    h, rest = divmod(int(round(seconds)), 3600)
    return f"{h} h {rest // 60:02d} min" if h else f"{rest // 60} min {rest % 60:02d} s"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out
