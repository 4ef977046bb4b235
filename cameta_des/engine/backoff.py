"""Backing a deadlocked robot off: to the nearest cell off the other robots' routes, into
any free neighbouring node, or together with the line of robots queued behind it (one node
back each, the last into a free node); then on to its goal. The node it leaves goes to the
robot it made way for.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from ..gridmap import SQRT2
from ..route import Route
from ..types import IDLE, WAITING
from . import legs, rules
from .robot import Robot

if TYPE_CHECKING:
    from .world import World

REPEATED = 3  # deadlocks a robot has been in before its next one is planned jointly
NEAR_STEPS = 4  # nodes ahead of robots nearby that a repeatedly deadlocked robot keeps off


def next_free(world: World, route: Route, rid: int = -1) -> bool:
    """Whether a new route's next node has room now (or it has none), and the traffic rules
    let robot ``rid`` in."""
    if len(route.nodes) < 2:
        return True
    node = route.nodes[1]
    if world.free[node] <= 0:
        return False
    then = route.nodes[2] if len(route.nodes) > 2 else -1
    return not world.special[node] or rules.admits(world, rid, route.nodes[0], node, then)


def back_off(world: World, victim: Robot, knot: list[Robot], out_of_the_way: bool) -> bool:
    """Move aside: to the nearest cell off the other robots' routes (``out_of_the_way``),
    through nodes with a free slot, or else into any free neighbouring node; then head for
    the goal again."""
    here = victim.node
    if out_of_the_way:
        entry = refuge(world, victim, knot)
    else:
        wanted = {r.waiting_for for r in knot}
        idle = victim.state == IDLE
        best: tuple[tuple[bool, float, int], list[int]] | None = None
        for m in world.tiles.neighbours[here]:
            if world.free[m] <= 0:
                continue
            into = cells_into(world, victim.cell, here, m)
            if into is None:
                continue
            score = (m in wanted, 0.0 if idle else far(world, into[-1], victim.goal), m)
            if best is None or score < best[0]:
                best = (score, into)
        entry = best[1] if best is not None else None
    if entry is None:
        return False
    idle = victim.state == IDLE
    route = world.router.route(entry, world.tiles) if idle else onward(world, entry, victim)
    if route is None or len(route.nodes) < 2 or not next_free(world, route, victim.id):
        return False
    if idle:
        victim.leg = "aside"
    make_way(world, victim, knot)
    legs.replace_route(world, victim, route, entry[-1] if idle else victim.goal, "backoff")
    return True


def far(world: World, cell: int, goal: int) -> float:
    """The distance from ``cell`` to ``goal`` on an empty floor (no field per goal)."""
    (x, y), (gx, gy) = world.xy[cell], world.xy[goal]
    dx, dy = abs(x - gx), abs(y - gy)
    if world.tiles.connectivity == 4:
        return float(dx + dy)
    return max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)


def onward(world: World, entry: list[int], robot: Robot) -> Route | None:
    """The route along ``entry`` (a cell path from where the robot stands), then on to its
    goal by a shortest path."""
    rest = world.router.path(entry[-1], robot.goal)
    return None if rest is None else world.router.route(entry + rest[1:], world.tiles)


def make_way(world: World, victim: Robot, knot: list[Robot]) -> None:
    """The node a yielding robot leaves goes to the knot robot it made way for (the
    highest-priority one waiting for it), not to whoever else queues there."""
    here = victim.node
    waiting = [r for r in knot if r.waiting_for == here and r is not victim]
    if waiting:
        world.promised[here] = min(waiting, key=lambda r: r.key).id


def push(world: World, victim: Robot, knot: list[Robot],
         found: Callable[[tuple[int, ...], tuple[int, ...]], None]) -> bool:
    """Back off along a line of waiting robots: the victim and the robots queued behind it
    (each alone in its node) all step one node back at once, the last into a free node.

    This clears a head-on jam in a one-robot-wide corridor, where no single robot has a free
    neighbour. The record lists the robots in order and the nodes they stand in, plus the
    free node: robot j moves into node j + 1 (``found`` records it, before anyone moves).
    """
    tiles, free, holders, robots = world.tiles, world.free, world.holders, world.robots
    cell_node = tiles.cell_node
    in_knot = {r.node for r in knot}

    def standing(node: int) -> Robot | None:
        """The one waiting robot that stands alone in a full single-slot ``node``."""
        if tiles.capacity[node] != 1 or len(holders[node]) != 1:
            return None
        (h,) = holders[node]
        r = robots[h]
        return r if r.state == WAITING and r.node == node and r is not victim \
            and h not in world.fleet_plan else None

    here = victim.node
    order = world.order  # (a joint plan's nodes are entered in its order only)
    path = world.router.nearest(
        victim.cell,
        enter=lambda c: (int(cell_node[c]) == here or (int(cell_node[c]) not in in_knot
                                                        and int(cell_node[c]) not in order))
        and (free[cell_node[c]] > 0 or standing(int(cell_node[c])) is not None),
        done=lambda c: int(cell_node[c]) != here and free[cell_node[c]] > 0,
        max_cells=256)
    if path is None:
        return False
    steps = [path[0]]  # one cell per node change: where each robot of the line goes
    for c in path[1:]:
        if cell_node[c] != cell_node[steps[-1]]:
            steps.append(c)
    line = [victim] + [standing(int(cell_node[c])) for c in steps[1:-1]]
    if any(r is None for r in line):
        return False
    chain: list[Robot] = [r for r in line if r is not None]
    routes = []
    for j, r in enumerate(chain):
        into = cells_into(world, r.cell, int(cell_node[steps[j]]), int(cell_node[steps[j + 1]]))
        route = onward(world, into, r) if into is not None else None
        if route is None:
            return False
        routes.append(route)
    nodes = tuple(int(cell_node[c]) for c in steps)
    found(tuple(r.id for r in chain), nodes)
    make_way(world, victim, knot)
    for j in range(len(chain) - 1, -1, -1):  # the last robot takes the free slot first
        r = chain[j]
        if j < len(chain) - 1:
            chain[j + 1].handed = nodes[j + 1]
        legs.replace_route(world, r, routes[j], r.goal, "backoff", handed_over=j < len(chain) - 1)
    return True


def refuge(world: World, victim: Robot, knot: list[Robot]) -> list[int] | None:
    """Cell path to the nearest cell whose node is on no other knot robot's remaining route,
    through cells of nodes that have a free slot now (breadth-first, bounded)."""
    here = victim.node
    in_way: set[int] = {here}
    for r in knot:
        if r is not victim and r.route is not None:
            in_way.update(r.route.nodes[r.i:])
    if max(r.troubles for r in knot) >= REPEATED:
        # deadlocked again and again: also keep off where the robots around are about to go
        # (a robot moving now is in no knot, and a refuge in its way makes the next one)
        robots, neighbours = world.robots, world.tiles.neighbours
        near = {here, *neighbours[here]}
        for v in list(near):
            near.update(neighbours[v])
        for v in near:
            for h in world.holders[v]:
                r = robots[h]
                if r is not victim and r.route is not None:
                    in_way.update(r.route.nodes[r.i:r.i + NEAR_STEPS])
    cell_node = world.tiles.cell_node
    free = world.free
    return world.router.nearest(
        victim.cell,
        enter=lambda c: cell_node[c] == here or free[cell_node[c]] > 0,
        done=lambda c: int(cell_node[c]) not in in_way)


def cells_into(world: World, start: int, here: int, target: int) -> list[int] | None:
    """Shortest cell path from ``start`` (in node ``here``) to the nearest cell of ``target``,
    through cells of those two nodes only."""
    cell_node = world.tiles.cell_node
    return world.router.nearest(start, enter=lambda c: cell_node[c] in (here, target),
                                done=lambda c: cell_node[c] == target)


__all__ = ["REPEATED", "back_off", "cells_into", "make_way", "next_free", "onward", "push"]
