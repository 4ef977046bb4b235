"""cameta-des: a discrete-event simulator for fleets of warehouse robots (CAMETA)."""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("cameta-des")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

from .buildinfo import COMPILED_MODULES, guard

STALE = guard()  # builds older than their sources are not run (they warn, once)


def compiled() -> bool:
    """Whether the hot modules run compiled (mypyc) rather than as Python source (not where
    a source changed since it was compiled: install again)."""
    return all(not str(importlib.import_module(m).__file__).endswith(".py")
               for m in COMPILED_MODULES)


__all__ = ["COMPILED_MODULES", "STALE", "__version__", "compiled"]
