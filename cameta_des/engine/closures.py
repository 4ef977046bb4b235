"""Floor nodes closing during a run (the scenario's ``changes``, :mod:`.changes`).

From the instant a node closes no robot enters it: its free slots stay below one and no route
enters its cells (:meth:`.World.close`). The robots inside leave as they would. A robot whose
route crosses it is sent round at once (by the planner, as at a dispatch) where it can take a
new route now, or else when it reaches the node (:func:`go_round`). A closure that cuts a
robot off its goal, or the stations off each other, ends the run with an error that says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .. import records as R
from ..errors import KeyedTaskError, UserError
from ..types import ARRIVED, Cell
from . import legs
from .congestion import granted

if TYPE_CHECKING:
    from .robot import Robot
    from .world import World


def close(world: World, cells: Sequence[Cell], where: str) -> None:
    """Close the floor nodes holding ``cells`` (checked by :func:`check` before the run):
    the record, then the routes through them changed."""
    grid, cell_node = world.grid, world.tiles.cell_node
    nodes = world.close([int(cell_node[grid.index_of(c)]) for c in cells])
    if not nodes:
        return
    if world.wants(R.Closure):
        world.emit(R.Closure(world.now(), tuple(nodes), tuple(cells)))
    _check_reach(world, cells, where)
    closed = world.closed
    for robot in world.robots:
        route = robot.route
        if route is None or robot.state == ARRIVED or robot.ahead != robot.i \
                or robot.handed >= 0 or granted(robot):
            continue  # (holding nodes ahead, it goes round when it reaches the closed one)
        if any(closed[v] and robot.id not in world.holders[v]
               for v in route.nodes[robot.i + 1:]):
            reroute(world, robot)


def go_round(world: World, robot: Robot, node: int) -> Any:
    """``robot`` asks for closed ``node``: it takes a route round it at once (the event it
    waits on is triggered as rerouted)."""
    ev = robot.event = robot.wait_event
    world.clock.rearm(ev)
    robot.waiting_for = -1
    robot.wait_node, robot.wait_since = node, world.now()
    reroute(world, robot)
    return ev


def reroute(world: World, robot: Robot) -> None:
    """A route to the robot's goal that keeps off the closed nodes: the planner's, where the
    run has one (it weighs it as at a dispatch), else the shortest."""
    path = world.router.path(robot.cell, robot.goal)
    if path is None and robot.leg == "aside":  # (a step aside cut off: it stays where it is)
        path = [robot.cell]
    assert path is not None, "a closure that cuts a robot off its goal is refused"
    route = world.router.route(path, world.tiles)
    if world.planner is not None and robot.leg != "aside":
        route = world.planner.route(world, robot, robot.cell, robot.goal, robot.deadline,
                                    robot.after_s, route)
    legs.replace_route(world, robot, route, robot.goal, "closed", ask=True)


def _check_reach(world: World, cells: Sequence[Cell], where: str) -> None:
    """Every robot on its way still reaches its goal, every station the others."""
    router, xy = world.router, world.xy
    t = world.now()
    for robot in world.robots:  # (a robot stepping aside: any cell will do; not checked)
        if robot.route is not None and robot.state != ARRIVED and robot.leg != "aside" \
                and not router.reachable(robot.cell, robot.goal):
            raise UserError(
                f"{where}.close: closing {[list(c) for c in cells]} at t={t:g} s cuts robot "
                f"{robot.id} (at {list(xy[robot.cell])}) off its goal "
                f"{list(xy[robot.goal])}: close fewer cells, or close them later")
    stations = world.stations
    if stations:  # (reachability is symmetric off the closed cells)
        for s in stations[1:]:
            if not router.reachable(s, stations[0]):
                raise UserError(
                    f"{where}.close: closing {[list(c) for c in cells]} cuts station "
                    f"{list(xy[s])} off station {list(xy[stations[0]])}")
        for robot in world.robots:
            if robot.route is None and not router.reachable(robot.cell, stations[0]):
                raise UserError(
                    f"{where}.close: closing {[list(c) for c in cells]} at t={t:g} s cuts "
                    f"idle robot {robot.id} (at {list(xy[robot.cell])}) off the stations")


def node_at(grid: Any, tiles: Any, cell: Cell, at: str) -> int:
    """The floor node holding ``cell`` (``at`` names it if it is no free cell of the map)."""
    if not grid.in_bounds(cell):
        raise KeyedTaskError(f"{at}: expected a cell of the {grid.width}x{grid.height} map, "
                             f"got {list(cell)}")
    if not grid.is_free(cell):
        raise KeyedTaskError(f"{at}: expected a free cell, got {list(cell)}, an obstacle")
    return int(tiles.cell_node[grid.index_of(cell)])


def check(changes: Sequence[Any], grid: Any, tiles: Any, goals: Sequence[int] | None,
          stations: Sequence[int], random_stations: bool) -> None:
    """The scenario's closures before the run: cells of the map, free, holding no goal and
    no station (``changes[i].close[j]`` named)."""
    goal_nodes = {int(tiles.cell_node[g]): r for r, g in enumerate(goals or ())}
    station_nodes = {int(tiles.cell_node[s]) for s in stations}
    for i, change in enumerate(changes):
        for j, cell in enumerate(change.close):
            at = f"changes[{i}].close[{j}]"
            node = node_at(grid, tiles, cell, at)
            if node in goal_nodes:
                raise KeyedTaskError(f"{at}: {list(cell)} is in the floor node of robot "
                                     f"{goal_nodes[node]}'s goal; a closed node holds no goal")
            if random_stations:
                raise KeyedTaskError(f"{at}: with tasks.stations random every free cell is a "
                                     "station; name the stations (tasks.stations: map, or a "
                                     "list of cells) to close floor nodes")
            if node in station_nodes:
                raise KeyedTaskError(f"{at}: {list(cell)} is in the floor node of a station; "
                                     "a closed node holds no station")


__all__ = ["check", "close", "go_round", "node_at", "reroute"]
