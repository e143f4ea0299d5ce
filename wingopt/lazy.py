"""Lazy re-exports for package ``__init__`` modules (PEP 562).

A package lists ``public name -> submodule`` and gets ``__getattr__``/``__dir__`` that
import the submodule on first use, so importing the package (or the CLI) stays light.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_exports(package: str, exports: dict[str, str], namespace: dict) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package`` whose names ``exports`` live in submodules
    (relative names) or in other wingopt modules (``wingopt.``-prefixed names);
    a loaded name is stored in the package's ``namespace`` so later look-ups are direct."""
    public = sorted(exports)

    def __getattr__(name: str):
        module = exports.get(name)
        if module is None:  # also the path by which `from package import submodule` finds one
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        target = module if module.startswith("wingopt.") else f"{package}.{module}"
        value = getattr(importlib.import_module(target), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(public))

    return __getattr__, __dir__
