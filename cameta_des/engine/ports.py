"""The ports the engine owns: the protocol of the planner it calls at every dispatch, and the
view of the fleet it hands a planner (a planner package implements the one and reads the
other; the engine never imports a planner, and a planner never names the World)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING, Protocol

from .. import records as R
from ..route import Route
from ..routing import Avoid, Router
from ..types import CellIndex

if TYPE_CHECKING:
    from ..gridmap import GridMap
    from ..scenario import Scenario
    from ..sinks import Stream
    from ..tiles import TileGraph
    from .robot import ForcedWaits
    from .world import World

Trip = tuple[CellIndex, CellIndex]  # (start, goal)
# a new World on the run's floor (its grid, tiles, router): the scenario, the robots' starts
# and the stream its records go to; what a planner that simulates ahead is handed
TwinFactory = Callable[["Scenario", list[CellIndex], "Stream"], "World"]


class RobotView(Protocol):
    """A robot as a planner sees it: where it is on which route, its task and deadline."""

    @property
    def id(self) -> int: ...
    @property
    def start(self) -> CellIndex: ...
    @property
    def goal(self) -> CellIndex: ...
    @property
    def cell(self) -> CellIndex: ...
    @property
    def route(self) -> Route | None:
        """The route it was last dispatched or rerouted on (None: idle)."""
    @property
    def i(self) -> int:
        """The node of ``route`` it stands in."""
    @property
    def entered(self) -> float:
        """When it entered that node."""
    @property
    def state(self) -> int: ...
    @property
    def task(self) -> int: ...
    @property
    def leg(self) -> str: ...
    @property
    def deadline(self) -> float:
        """When its current task must be done (absolute)."""
    @property
    def after_s(self) -> float:
        """The naive time its task needs after this leg."""
    @property
    def forced(self) -> ForcedWaits:
        """Its stream of forced waits (a planner that simulates ahead copies it)."""


class FleetView(Protocol):
    """The fleet as a planner sees it at a dispatch: the robots, the one-shot robots still
    waiting to set off (``pending``: robot -> (its shortest route, its deadline)), the floor
    and its router, the time; a planner emits its records through it, and a joint plan's
    order of robots through the nodes (MAPF) is the one thing it may hand the engine."""

    @property
    def robots(self) -> Sequence[RobotView]: ...
    @property
    def pending(self) -> Mapping[int, tuple[Route, float]]: ...
    @property
    def goals(self) -> Sequence[CellIndex]: ...
    @property
    def router(self) -> Router: ...
    @property
    def tiles(self) -> TileGraph: ...
    @property
    def grid(self) -> GridMap: ...
    @property
    def scenario(self) -> Scenario: ...
    @property
    def inv_speed(self) -> float:
        """Seconds a cell length takes."""
    @property
    def closed(self) -> Sequence[bool]:
        """Per floor node: closed (no robot enters it again)."""

    def now(self) -> float: ...
    def wants(self, cls: type[R.Record]) -> bool: ...
    def emit(self, record: R.Record) -> None: ...
    def plan_fleet(self, moves: Sequence[tuple[int, int]]) -> None:
        """A joint plan's moves (robot, node), in order: each node is entered in that order,
        and the robots keep out of the local planner's moves until through it."""


class Planner(Protocol):
    kind: str

    def route(self, world: FleetView, robot: RobotView, start: CellIndex, goal: CellIndex,
              deadline: float, after_s: float, shortest: Route | None = None,
              avoid: Avoid | None = None) -> Route:
        """The route to dispatch ``robot`` on (``shortest``: the shortest path, if known).
        With ``avoid`` (a reroute around a deadlock), ``shortest`` is the local planner's
        detour and every route considered keeps to what ``avoid`` allows."""
        ...

    def ahead(self, world: FleetView, trips: Sequence[Trip]
              ) -> AbstractContextManager[object]:
        """While it lasts, the engine dispatches ``trips`` (start, goal), in that order (a
        one-shot fleet): what a planner may prepare for."""
        ...


__all__ = ["FleetView", "Planner", "RobotView", "Trip", "TwinFactory"]
