"""What a section module declares: its page section (anchor and heading) and its items,
the tables and figures in reading order. The renderer builds and shows every section's
items in the order the section declares them.

An item names its builder (a function of the :class:`~wingopt.report.study.Study`;
the builder's name is the item's key on the page), whether it is a table or a figure,
the stages it needs, and, for an item that only some studies have, which studies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from wingopt.report.study import Study

#: The studies that have an ``only`` item, known from their settings even before the
#: stage runs: an optimiser study (``search.optimizer`` other than "sobol") and a study
#: that fits the shift-aware certificates (``calibrate.shift_methods``) and an
#: acquisition study (``search.acquisition_rounds``) and a total-drag study (``solver.drag``).
ONLY = {"optimiser": lambda s: s.optimizer != "sobol", "shift": lambda s: bool(s.shift_methods),
        "acquisition": lambda s: s.acquisition_rounds > 0, "drag": lambda s: s.drag == "total"}


@dataclass(frozen=True)
class Item:
    """A table or a figure of a section."""

    builder: Callable  # study -> Table or Plot; None for an item that does not apply to the study
    kind: str  # "table" or "figure"
    needs: tuple[str, ...]  # the stages it needs, each with a locked result
    only: str = ""  # a key of ONLY: the item of some studies only

    @property
    def key(self) -> str:
        return self.builder.__name__

    def applies(self, study: Study) -> bool:
        """Whether the study has this item at all: one it has not is left out of the page,
        not listed as missing."""
        return not self.only or ONLY[self.only](study)


#: The attribute under which a builder carries its item (set by :func:`table` / :func:`figure`).
ITEM_ATTRIBUTE = "report_item"


def _declare(kind: str, needs: tuple[str, ...], only: str) -> Callable[[Callable], Callable]:
    def declare(builder: Callable) -> Callable:
        setattr(builder, ITEM_ATTRIBUTE, Item(builder, kind, needs, only))
        return builder
    return declare


def table(*needs: str, only: str = "") -> Callable[[Callable], Callable]:
    """Declares a table builder (``@R.table("stage", ...)`` above it): ``builder(study)``
    returns a :class:`~wingopt.report.table.Table`; ``needs``: the stages it reads."""
    return _declare("table", needs, only)


def figure(*needs: str, only: str = "") -> Callable[[Callable], Callable]:
    """Declares a figure builder (``@R.figure("stage", ...)``): ``builder(study)`` returns a
    :class:`~wingopt.report.plot.Plot`."""
    return _declare("figure", needs, only)


def item(builder: Callable) -> Item:
    """The item a declared builder carries (``TypeError`` for an undeclared one)."""
    found = getattr(builder, ITEM_ATTRIBUTE, None)
    if not isinstance(found, Item):
        raise TypeError(f"{builder.__name__} is not declared as a report table or figure (@R.table / @R.figure)")
    return found


def section(anchor: str, title: str, *builders: Callable) -> "Section":
    """A section of the declared builders, in reading order."""
    return Section(anchor, title, tuple(item(b) for b in builders))


@dataclass(frozen=True)
class Section:
    """A page section: its anchor, its heading and its items in reading order."""

    anchor: str
    title: str
    items: tuple[Item, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(i.key for i in self.items)
