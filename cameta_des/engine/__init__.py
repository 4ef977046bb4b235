"""The simulation engine: tile resources, robot processes, the local planner."""

from __future__ import annotations

from .lifelong import Task
from .robot import ARRIVED, IDLE, MOVING, STATE_NAMES, WAITING, ForcedWaits, Robot
from .world import World

__all__ = ["ARRIVED", "IDLE", "MOVING", "STATE_NAMES", "WAITING", "ForcedWaits", "Robot",
           "Task", "World"]
