"""Which array backend runs on which device: the one home of the backend/device rules.

Every setting that picks where numbers are computed goes through :func:`resolve_device`:
the solver's ``solver.backend``/``solver.device`` (validated with the preset, checked
against the machine before a stage starts, and again when a backend is built) and the
surrogate's ``train.device``. This module imports nothing heavy (torch only when a
device must be probed), so the preset validation can call it at start-up.
"""

from __future__ import annotations

BACKENDS = ("numpy", "torch")
DEVICES = ("cpu", "cuda", "auto")


def resolve_device(backend: str, device: str, *, setting: str = "solver", probe: bool = True) -> str:
    """The device ``backend`` runs on for the requested ``device``, or a one-line ``ValueError``.

    The rules: the backend is ``numpy`` (compiled CPU kernels and LAPACK) or ``torch``;
    ``numpy`` runs on the CPU only; ``cuda`` needs ``torch`` and a CUDA device torch sees;
    ``auto`` is ``cuda`` where torch sees one, else ``cpu``.

    Parameters
    ----------
    backend : {"numpy", "torch"}
    device : {"cpu", "cuda", "auto"}
    setting : str
        Preset section the values come from (``solver``, ``train``), named in the errors.
    probe : bool
        Ask torch whether a CUDA device is present. ``False`` checks the combination only
        (no torch import) and returns ``device`` as given.

    Returns
    -------
    str
        ``"cpu"`` or ``"cuda"`` (``device`` unchanged when ``probe`` is false).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown {setting} backend '{backend}' ({', '.join(BACKENDS)})")
    if device not in DEVICES:
        raise ValueError(f"unknown {setting} device '{device}' ({', '.join(DEVICES)})")
    if backend == "numpy" and device == "cuda":
        raise ValueError(f"{setting}.device = 'cuda' needs {setting}.backend = 'torch'")
    if not probe or device == "cpu":
        return device
    if backend == "numpy":
        return "cpu"
    import torch

    available = torch.cuda.is_available()
    if device == "auto":
        return "cuda" if available else "cpu"
    if not available:
        raise ValueError(f"{setting}.device = 'cuda' but torch finds no CUDA device (use {setting}.device = 'cpu')")
    return device
