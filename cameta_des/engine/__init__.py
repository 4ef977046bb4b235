"""The simulation engine: tile resources, robot processes, the local planner.

Its hot modules are compiled to C by mypyc when the package is installed (see
:data:`cameta_des.COMPILED_MODULES`); without a compiler they run as the same Python.
"""

from __future__ import annotations

from .lifelong import Task
from .robot import ForcedWaits, Robot
from .world import World

__all__ = ["ForcedWaits", "Robot", "Task", "World"]
