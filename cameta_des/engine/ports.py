"""The ports the engine owns: the protocol of the planner it calls at every dispatch (a
planner package implements it; the engine never imports one)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING, Protocol

from ..routing import Avoid, Route
from ..types import CellIndex

if TYPE_CHECKING:
    from ..scenario import Scenario
    from ..sinks import Stream
    from .robot import Robot
    from .world import World

Trip = tuple[CellIndex, CellIndex]  # (start, goal)
# a new World on the run's floor (its grid, tiles, router): the scenario, the robots' starts
# and the stream its records go to; what a planner that simulates ahead is handed
TwinFactory = Callable[["Scenario", list[CellIndex], "Stream"], "World"]


class Planner(Protocol):
    kind: str

    def route(self, world: World, robot: Robot, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Avoid | None = None) -> Route:
        """The route to dispatch ``robot`` on (``shortest``: the shortest path, if known).
        With ``avoid`` (a reroute around a deadlock), ``shortest`` is the local planner's
        detour and every route considered keeps to what ``avoid`` allows."""
        ...

    def ahead(self, world: World, trips: Sequence[Trip]) -> AbstractContextManager[object]:
        """While it lasts, the engine dispatches ``trips`` (start, goal), in that order (a
        one-shot fleet): what a planner may prepare for."""
        ...


__all__ = ["Planner", "Trip", "TwinFactory"]
