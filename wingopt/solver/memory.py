"""How much memory a batch of the solver needs, and how much this machine has: a lattice
that cannot fit is refused with one line before anything is allocated.

The estimate is the dense part, which dominates from a few hundred panels on: the two
normal-wash matrices ``An_s, An_d [B, P, P]`` and the copy a dense solve makes of the
block it factorises, ``3 x 8 B P^2`` bytes (``P``: the stored panels, the wing's right half
and, with the reference aircraft, the tails'). Measured peaks at the paper lattice are
16.5 MB per case against the estimate's 20.7 MB (docs/solver.md, "Representable cases").
"""

from __future__ import annotations

import os
from pathlib import Path

#: float64 matrices of ``P x P`` held at the peak of a batch's solve, per case
MATRICES_AT_PEAK = 3
#: what is left for everything else (the interpreter, the lattice, the outputs)
_HEADROOM = 0.8


class MemoryLimitError(ValueError):
    """A batch needs more memory than the machine has (one line, says how much)."""


def stored_panels(lattice, aircraft) -> int:
    """Panels ``P`` whose influence the solver stores: the wing's right half and the tails'."""
    p = lattice.n_chord * lattice.n_span
    if aircraft is not None:
        p += sum(t.n_chord * t.n_span for t in (aircraft.htail, aircraft.vtail))
    return p


def batch_bytes(cases: int, lattice, aircraft) -> int:
    """Estimated peak bytes of solving ``cases`` wings together on ``lattice`` (Python ints: no overflow)."""
    return MATRICES_AT_PEAK * 8 * cases * stored_panels(lattice, aircraft) ** 2


def available_bytes() -> int | None:
    """Memory this process may still use: the smaller of the system's available memory
    and the room left under a cgroup (container) limit; None where neither is known."""
    known = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                known.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit.isdigit():
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            known.append(max(0, int(limit) - used))
    except (OSError, ValueError):
        pass
    if not known:
        try:
            known.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (OSError, ValueError, AttributeError):
            return None
    return min(known)


def size(n: float) -> str:
    """``n`` bytes for a reader: ``512 B``, ``1.2 GB``, ``12.8 PB``."""
    if n < 1000:
        return f"{int(n)} B"
    for unit in ("kB", "MB", "GB", "TB"):
        n /= 1000
        if n < 1000:
            return f"{n:.3g} {unit}"
    return f"{n / 1000:.3g} PB"


def check_fits(cases: int, lattice, aircraft, *, copies: int = 1, what: str = "",
               available: int | None = None) -> int:
    """Refuse (:class:`MemoryLimitError`) a batch of ``cases`` wings, solved ``copies``
    times at once (one per worker), that would not fit in the memory available; returns
    the estimate in bytes. ``what`` names the settings in the message."""
    need = batch_bytes(cases, lattice, aircraft) * copies
    have = available_bytes() if available is None else available
    if have is not None and need > _HEADROOM * have:
        each = f" ({copies} at once: {size(need)})" if copies > 1 else ""
        raise MemoryLimitError(
            f"{what or 'the lattice'} {lattice.n_chord} x {lattice.n_span} needs about "
            f"{size(need // copies)} for a batch of {cases} case(s){each}, more than the {size(have)} of memory "
            "available: use fewer panels or a smaller batch")
    return need
