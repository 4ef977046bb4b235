"""A jam too large for the local planner, and what the engine does about it.

The local planner breaks deadlocks where they form; a jam of hundreds of robots (two-way
traffic through a bottleneck, a block of streets gridlocked, a floor at one robot a tile)
holds more than one deadlock search reaches, and its robots keep trading places without
getting nearer their goals. :meth:`World._unjam` looks every tenth of ``run.stall_s``.

One-shot runs (:func:`plan_fleet`): when robots wait and the fleet has made no progress
since the last look (the watchdog's measure, :meth:`World.left`), or, no fleet plan running,
it got on less than ``JAM_FLOW`` of what as many free-flowing robots would, the robots on
the floor are planned at once by PIBT on the floor nodes (:mod:`.pibt`; by LaCAM,
:mod:`.lacam`, where MAPF's rules hold: robots staying on their goals at one robot a cell,
4-connected, where PIBT can push them off their goals for ever): each takes the
plan's moves, every node entered in the plan's order (the traffic rules and the local
planner leave these robots alone: the plan cannot deadlock), then goes on to its goal by a
shortest path where the plan stops short of it. A robot that holds a node ahead, or has just
been granted one, goes on as it was; the plan keeps out of the nodes it holds.

Lifelong runs (:func:`replan_jam`): when the fleet has made no progress, every waiting robot
is routed again over a congestion field: entering a cell of a node costs ``JAM_COST`` times
the move's length for every robot that waits for the node, per robot the node admits, on top
of the move. A robot whose cheapest route now leaves by another node takes it (it asks for
its new next node as for any); the others keep theirs.

The run's watchdog still ends a jam that lasts ``run.stall_s``. Neither runs under the MAPF
planners' plans (their plan orders every robot, as for the traffic rules).
"""

from __future__ import annotations

from itertools import pairwise
from typing import TYPE_CHECKING

import numpy as np

from ..errors import UserError
from ..types import ARRIVED, MOVING, WAITING
from . import legs, pibt
from .backoff import cells_into
from .lacam import lacam

if TYPE_CHECKING:
    from .robot import Robot
    from .world import World

JAM_FLOW = 0.05  # a jam: the fleet gets on less than this share of what free-flowing robots do
JAM_COST = 4.0  # extra cost of a node's cells per waiting robot per robot it admits
MAX_REPLANS = 1000  # robots routed again at one time, those at the longest queues first
JAM_PLAN_S = 10.0  # LaCAM's time for a plan of the fleet (then PIBT's)


def plan_fleet(world: World) -> int:
    """Plan every robot on the floor jointly (PIBT, or LaCAM) and send it along its plan;
    returns how many robots move in the plan."""
    before = world.remaining()
    for rid in list(world.planned):  # what is left of earlier plans gives way to this one
        world.unplan(rid)
    tiles, router = world.tiles, world.router
    cell_node = tiles.cell_node
    # a robot that holds a node ahead (or has just been granted one) goes on as it is: the
    # plan keeps out of the nodes it holds
    robots, room = [], list(world.capacity)
    stay = world.stay
    for r in world.robots:
        if r.state == ARRIVED:
            continue
        if r.route is None:  # idle: parked on its goal, or aside to let others by
            if stay:
                robots.append(r)  # planned too: it may have to make way, and comes back
            else:
                room[r.node] -= 1
            continue
        if r.ahead > r.i or (r.state == MOVING and granted(r)):
            for v in _held(world, r):
                room[v] -= 1
        else:
            robots.append(r)
    if not robots:
        return 0
    robots.sort(key=lambda r: r.key)  # most urgent first
    goals = [world.goals[r.id] if stay else r.goal for r in robots]
    plan = None
    if stay and tiles.size == 1 and max(world.capacity) == 1 and tiles.connectivity == 4:
        plan = _lacam_plan(world, robots, goals, room)
    if plan is None:
        plan = pibt.plan([r.node for r in robots], [int(cell_node[g]) for g in goals],
                         world.open_neighbours, room, seed=world.scenario.seed, stay=stay)
    sent: set[int] = set()
    for j, (r, path) in enumerate(zip(robots, plan.paths, strict=True)):
        cells = [r.cell]
        for a, b in pairwise(path):
            if a != b:
                hop = cells_into(world, cells[-1], a, b)
                assert hop is not None, "neighbouring nodes share an edge of cells"
                cells += hop[1:]
        if len(cells) == 1:
            continue  # it waits where it is in the plan: its route stays
        goal = goals[j]
        rest = router.path(cells[-1], goal)
        assert rest is not None, "a plan stays in the robot's part of the floor"
        if r.route is None:
            r.leg = "goal"  # (an idle robot: back on its way to its goal)
        legs.replace_route(world, r, router.route(cells + rest[1:], tiles), goal, "jam", ask=True)
        world.fleet_plan.add(r.id)
        sent.add(j)
    world.plan([(robots[j].id, v) for _, j, v in plan.moves if j in sent])
    world.plan_credit += world.remaining() - before
    world.fleet_plans += 1
    return len(sent)


def _lacam_plan(world: World, robots: list[Robot], goals: list[int],
                room: list[int]) -> pibt.Plan | None:
    """The fleet's plan by LaCAM where MAPF's rules hold (robots staying on their goals, one a
    cell, 4-connected): complete, where PIBT can push robots off their goals for ever in
    aisles one cell wide. The nodes held by robots left as they are are walls to it. None if
    it finds no plan within ``JAM_PLAN_S``."""
    if len(set(goals)) < len(goals):
        return None  # (two robots for one goal: no configuration has both on theirs)
    tiles = world.tiles
    node, cells = tiles.cell_node, tiles.cells_of
    blocked = [cells[v][0] for v, r in enumerate(room) if r <= 0]
    try:
        paths = lacam(world.router, [r.cell for r in robots], goals, world.scenario.seed,
                      JAM_PLAN_S, blocked)
    except UserError:
        return None
    nodes = [[int(node[c]) for c in p] for p in paths]
    moves = [(t, j, p[t]) for t in range(1, max(map(len, nodes), default=0))
             for j, p in enumerate(nodes) if t < len(p) and p[t] != p[t - 1]]
    return pibt.Plan(nodes, moves)


def granted(robot: Robot) -> bool:
    """Whether a robot has been woken (granted its next node, or rerouted) and has not
    moved on yet: it goes on as it was told."""
    ev = robot.event
    return ev is not None and ev.callbacks is not None and ev.triggered


def _held(world: World, robot: Robot) -> list[int]:
    """The nodes a robot holds: where it stands, those ahead, and one just granted to it."""
    route = robot.route
    assert route is not None
    held = set(route.nodes[robot.i:robot.ahead + 1])
    if robot.state == MOVING and robot.i + 1 < len(route.nodes) and robot.id in \
            world.holders[route.nodes[robot.i + 1]]:
        held.add(route.nodes[robot.i + 1])
    return sorted(held)


def replan_jam(world: World) -> int:
    """Route the waiting robots again around the crowded nodes; returns how many took a new
    route."""
    robots, capacity = world.robots, world.capacity
    queued = np.zeros(len(capacity), dtype=np.float64)
    waiting = [r for r in robots if r.state == WAITING and r.waiting_for >= 0
               and r.route is not None and r.id not in world.planned]
    for r in waiting:
        queued[r.waiting_for] += 1.0
    if not waiting:
        return 0
    extra = (JAM_COST * queued / np.asarray(capacity, dtype=np.float64))[world.tiles.cell_node]
    waiting.sort(key=lambda r: (-queued[r.waiting_for], r.id))
    router, tiles = world.router, world.tiles
    field = router.priced(extra)
    moved = 0
    for r in waiting[:MAX_REPLANS]:
        if r.state != WAITING:  # a route change earlier in this pass let it move
            continue
        path = router.path_priced(r.cell, r.goal, field)
        if path is None:
            continue
        route = router.route(path, tiles)
        if len(route.nodes) < 2 or route.nodes[1] == r.waiting_for:
            continue
        legs.replace_route(world, r, route, r.goal, "jam", ask=True)
        moved += 1
    return moved
