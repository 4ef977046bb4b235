"""cameta-des: a discrete-event simulator for fleets of warehouse robots (CAMETA)."""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("cameta-des")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

# the hot modules that setup.py compiles to C with mypyc where it can (the same list there)
COMPILED_MODULES = ("cameta_des.engine.robot", "cameta_des.engine.world",
                    "cameta_des.engine.localplanner", "cameta_des.engine.corridors",
                    "cameta_des.engine.jointplan",
                    "cameta_des.summary", "cameta_des.fleet",
                    "cameta_des.foxglove", "cameta_des.mcaplog",
                    "cameta_des.eta.queueing", "cameta_des.planner.statedb")


def compiled() -> bool:
    """Whether the hot modules run compiled (mypyc) rather than as Python source. A compiled
    module is imported in preference to its source: after editing one, install again."""
    return all(not str(importlib.import_module(m).__file__).endswith(".py")
               for m in COMPILED_MODULES)


__all__ = ["COMPILED_MODULES", "__version__", "compiled"]
