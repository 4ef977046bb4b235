"""The simulation engine: tile resources, robot processes, the local planner.

Its hot modules (:data:`COMPILED_MODULES`) are compiled to C by mypyc when the package is
installed (``setup.py``; about 1.3x the transitions per CPU second); without a compiler they
run as the same Python. After editing one of them, ``pip install -e .`` again: a compiled
module is imported in preference to its source.
"""

from __future__ import annotations

import sys

from .lifelong import Task
from .robot import ARRIVED, IDLE, MOVING, STATE_NAMES, WAITING, ForcedWaits, Robot
from .world import World

COMPILED_MODULES = ("robot", "world", "localplanner")


def compiled() -> bool:
    """Whether the engine runs compiled (mypyc) rather than as Python source."""
    return all(not str(getattr(sys.modules[f"{__name__}.{m}"], "__file__", "")).endswith(".py")
               for m in COMPILED_MODULES)


__all__ = ["ARRIVED", "COMPILED_MODULES", "IDLE", "MOVING", "STATE_NAMES", "WAITING",
           "ForcedWaits", "Robot", "Task", "World", "compiled"]
