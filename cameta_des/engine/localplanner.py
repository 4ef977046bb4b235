"""The local planner: finds deadlocks when a request blocks, and breaks them.

A blocked robot waits for a node; that node's holders (and, where a corridor rule keeps it
out, the robots coming the other way) may wait in turn. Walking these wait-for links from the
robot that just blocked, a *deadlock* is a closed set of robots none of which can move (every
robot reached is waiting, or idle; the search gives up past ``MAX_KNOT`` robots). It is
broken, in this order, by rotating a wait-for cycle found over floor nodes (each robot moves
into the next one's node at once; two robots swap only where both nodes admit two robots), by
planning the robots jointly if they have deadlocked again and again (:mod:`.jointplan`), by
rerouting a robot around the deadlocked nodes, or by backing it off: out of the other robots'
way if it can, else into any free neighbouring node, else together with the line of robots
queued behind it (one node back each, the last into a free node). Robots that can move go
first: idle ones, then those outside corridors, then the lowest priority. What cannot be
broken now is tried again when a slot frees in or next to its nodes, and every few step
times; the world's watchdog reports a lasting gridlock or livelock.
"""

from __future__ import annotations

from functools import partial
from itertools import pairwise
from typing import TYPE_CHECKING

import numpy as np

from .. import records as R
from ..corridors import NONE
from ..route import Route
from ..routing import Avoid
from ..types import IDLE, MOVING, WAITING
from . import backoff, jointplan, legs, rules
from .robot import GRANTED, Robot

if TYPE_CHECKING:
    from .world import World


MAX_VICTIMS = 8  # robots of one deadlock tried as the one to adapt, lowest priority first
MAX_KNOT = 256  # robots a deadlock search visits
MAX_ADAPT_PER_INSTANT = 2  # route changes of one robot at one simulated time
MAX_PUSHERS = 2  # robots of one deadlock tried as the head of a line pushed back
PLAN_CYCLE = 1024  # robots in a rotation a joint plan may ask for


def on_block(world: World, robot: Robot, retry: bool = False) -> list[Robot] | None:
    """Called when ``robot`` waits for a full node; returns the deadlock it found (None if
    there was none, or a cycle that has moved on)."""
    if break_cycle(world, robot, retry):
        return None
    return on_stuck(world, robot, retry)


def break_cycle(world: World, robot: Robot, retry: bool = False) -> bool:
    """If ``robot``'s wait closes a wait-for cycle, everyone in it moves on at once."""
    cycle = _cycle_from(world, robot)
    if cycle is None:
        return False
    if _rotate(world, cycle, retry) != "planned" and not retry:
        world.count.deadlocks += 1
    return True


def _planned(world: World, cycle: list[Robot]) -> bool:
    """Whether a joint plan asks for this rotation (every robot in it enters its next node
    on the plan, in the plan's order): a planned move, not a deadlock."""
    planned = world.planned
    return all(r.id in planned for r in cycle)


def on_stuck(world: World, robot: Robot, retry: bool = False) -> list[Robot] | None:
    """``robot`` waits and closes no cycle: if nobody it waits on can move, resolve the
    deadlock; returns it."""
    robots = world.robots
    for h in blockers(world, robot):
        if robots[h].state == MOVING:  # it will move on and free a slot
            return None
    knot = find_knot(world, robot)
    if knot is None:
        return None
    if not retry:
        world.count.deadlocks += 1
    resolve(world, robot, knot, retry)
    return knot


def blockers(world: World, robot: Robot) -> set[int]:
    """Whom a waiting robot waits for: the holders of the node it asked for and, where the
    corridor rules keep it out, the robots coming the other way through the corridor."""
    node = robot.waiting_for
    held = world.holders[node]
    if not world.special[node]:
        return held
    out = held | world.corridors.blockers(robot.node, node)
    order = world.order.get(node)
    if order and order[0] != robot.id:  # a joint plan lets another robot in first
        out.add(order[0])
    return out


def find_knot(world: World, start: Robot) -> list[Robot] | None:
    """Robots reachable from ``start`` by wait-for links, if none of them can move; None too
    past ``MAX_KNOT`` robots (a jam that large is not broken from one robot: its edges are,
    from the robots there, and the watchdog ends one that lasts)."""
    robots = world.robots
    seen = {start.id}
    stack = [start]
    while stack:
        if len(seen) > MAX_KNOT:
            return None
        r = stack.pop()
        if r.state == IDLE:
            continue  # holds its node and waits for nothing: stuck until moved
        if r.state != WAITING:
            return None
        for h in blockers(world, r):
            if h not in seen:
                seen.add(h)
                stack.append(robots[h])
    return [robots[i] for i in sorted(seen)]


def resolve(world: World, start: Robot, knot: list[Robot], retry: bool) -> bool:
    """Break a deadlock ``knot`` found from ``start``; False if it must wait for a retry."""
    nodes = tuple(sorted({r.node for r in knot}))
    ids = tuple(r.id for r in knot)
    for first in knot[:16]:
        if first is start:  # on_block has just searched from it
            continue
        cycle = _cycle_from(world, first)
        if cycle is not None:
            _rotate(world, cycle, retry)
            return True
    # idle robots first, then robots outside one-robot corridors (one inside could only back
    # out the way it came), then the lowest priority (largest buffer) first; a robot that
    # can step out of everyone's way is preferred to one that only shuffles along their routes.
    # Robots deadlocked again and again go by priority alone: the corridor preference mixed
    # with priorities can make three robots give way to each other in turn for ever
    of = world.corridors.of
    mixed = max(r.troubles for r in knot) < backoff.REPEATED
    order = sorted(knot, key=lambda r: (r.state != IDLE, mixed and of[r.node] >= 0,
                                        tuple(-x for x in r.key)))
    # bounded work per deadlock (a retry tries again), and no robot adapts over and over
    # within one instant: that would be a livelock that simulated time never sees
    now = world.env.now
    # robots on a fleet plan keep to it (it is what moves the others on)
    fleet = world.fleet_plan
    order = [r for r in order if (r.adapted[0] != now or r.adapted[1] < MAX_ADAPT_PER_INSTANT)
             and r.id not in fleet]
    knot_nodes = set(nodes)
    if not retry:
        for r in knot:
            r.troubles += 1
    # the same robots deadlocked again and again: back-offs undo each other; plan jointly
    # (a search of the joint moves: when the deadlock is found, not on retries)
    small = not retry and len(knot) <= jointplan.MAX_ROBOTS and not any(
        r.id in fleet for r in knot)
    if small and max(r.troubles - r.tried_joint for r in knot) >= backoff.REPEATED:
        if _joint(world, knot, retry):
            return True
        small = False  # (not again below)
    free, neighbours = world.free, world.tiles.neighbours
    # a robot can reroute or back off only into a free neighbouring node: none, no search
    movable = [r for r in order if any(free[m] > 0 for m in neighbours[r.node])][:MAX_VICTIMS]
    for victim in movable:
        # rerouting is a search of the map: tried when the deadlock is found, not on retries
        if not retry and victim.state != IDLE and _reroute(world, victim, knot, knot_nodes):
            _record(world, ids, nodes, "reroute", victim.id, retry)
            return True
        if backoff.back_off(world, victim, knot, out_of_the_way=True):
            _record(world, ids, nodes, "backoff", victim.id, retry)
            return True
    for victim in movable:
        if backoff.back_off(world, victim, knot, out_of_the_way=False):
            _record(world, ids, nodes, "backoff", victim.id, retry)
            return True
    for victim in order[:MAX_PUSHERS]:
        found = partial(_record, world, action="push", by=victim.id, retry=retry)
        if victim.state != IDLE and backoff.push(world, victim, knot, found):
            return True
    if small and _joint(world, knot, retry):
        return True
    world.watch_knot(start, knot)
    if not retry:
        _record(world, ids, nodes, "unresolved", -1, retry)
    return False


def _record(world: World, ids: tuple[int, ...], nodes: tuple[int, ...], action: str,
            by: int, retry: bool) -> None:
    trouble, involved = world.trouble, world.involved  # for the watchdog's report
    for node in nodes:
        trouble[node] = trouble.get(node, 0) + 1
        involved.setdefault(node, set()).update(ids)
    if world.on_deadlock is not None:
        world.on_deadlock(R.Deadlock(world.env.now, ids, nodes, action, by, not retry))


def _cycle_from(world: World, start: Robot) -> list[Robot] | None:
    """The shortest wait-for cycle through ``start`` whose robots can all move on at once,
    searched over floor nodes: node X leads to node Y when a robot standing in X waits for Y.
    Three or more robots rotate; two swap only where both nodes admit two robots (they pass
    each other; never at cell level). Bounded (robots, nodes seen); what it misses is left to
    the deadlock (knot) resolution. A joint plan's robot searches far: a plan may rotate
    robots round a whole block (22 on a room map), all at once."""
    max_len, max_seen = (PLAN_CYCLE, 4 * PLAN_CYCLE) if start.id in world.planned else (8, 32)
    here = start.node
    if start.state != WAITING or not world.waiters[here]:
        return None  # a cycle ends with a robot queued for start's node
    robots, holders = world.robots, world.holders
    want = start.waiting_for
    cap = world.capacity
    swap = cap[here] >= 2 and cap[want] >= 2  # both nodes admit two: they may pass
    if not rules.may_rotate(world, start, want):
        return None
    for h in holders[want]:
        q = robots[h]
        if swap and q.state == WAITING and q.node == want and q.waiting_for == here \
                and rules.may_rotate(world, q, here):
            return [start, q]  # the common case
    # a longer cycle ends with a robot queued for start's node standing in a node that
    # somebody waits for
    waiters = world.waiters
    if not any(waiters[robots[rid].node] for _, rid in waiters[here]):
        return None
    parent: dict[int, tuple[int, Robot]] = {want: (here, start)}  # Y -> (X, robot in X for Y)
    frontier = [want]
    for depth in range(1, max_len):
        nxt: list[int] = []
        for x in frontier:
            for h in holders[x]:
                q = robots[h]
                if (q.state != WAITING or q.node != x
                        or not rules.may_rotate(world, q, q.waiting_for)):
                    continue
                y = q.waiting_for
                if y == here:
                    if depth >= 2:  # (depth 1: the two-robot swap, refused above)
                        cycle = [q]
                        node = x
                        while node != here:
                            node, r = parent[node]
                            cycle.append(r)
                        cycle.reverse()
                        return cycle
                elif y not in parent:
                    parent[y] = (x, q)
                    nxt.append(y)
        if not nxt or len(parent) > max_seen:  # a search of bounded cost
            break
        frontier = nxt
    return None


def _rotate(world: World, cycle: list[Robot], retry: bool) -> str:
    """Everyone in the cycle moves into the next one's node at once (occupancy unchanged).

    The record lists the robots and the nodes they stand in in cycle order: robot ``j``
    moves into node ``j + 1``. A robot with no event is the one whose request has just
    closed the cycle: it is not queued, and goes on without waiting. Returns the action
    recorded (``planned``: a joint plan's rotation, no deadlock).
    """
    action = "planned" if _planned(world, cycle) else "rotate" if len(cycle) > 2 else "swap"
    _record(world, tuple(r.id for r in cycle), tuple(r.node for r in cycle), action, -1, retry)
    k = len(cycle)
    for j, r in enumerate(cycle):
        nxt = cycle[(j + 1) % k]
        node = r.waiting_for
        if r.event is None:
            r.waiting_for = -1
        else:
            world.cancel_wait(r)
        world.holders[node].add(r.id)
        nxt.handed = node
    for r in cycle:
        r.state = MOVING
        if r.event is not None:
            world.trigger(r.event, GRANTED)
    return action


def _reroute(world: World, victim: Robot, knot: list[Robot], avoid: set[int]) -> bool:
    """A detour to the goal around the deadlocked nodes, if its next node is free now."""
    here = victim.node
    free = world.free
    if not any(free[m] > 0 and m not in avoid and m != victim.waiting_for
               for m in world.tiles.neighbours[here]):
        return False  # its next node must be free now, and off the deadlocked nodes
    forbidden: set[int] = set()
    for node in avoid:
        if node != here:
            forbidden.update(world.node_cells[node])
    forbidden.update(world.node_cells[victim.waiting_for])
    path = world.router.path_avoiding(victim.cell, victim.goal, forbidden)
    if path is None:
        return False
    route = world.router.route(path, world.tiles)
    if not backoff.next_free(world, route, victim.id):
        return False
    if world.planner is not None and world.scenario.planner.replans:
        # the planner agent chooses among this detour and others that avoid the same cells
        cells = np.zeros(len(world.tiles.cell_node), dtype=bool)
        cells[list(forbidden)] = True
        route = world.planner.route(world, victim, victim.cell, victim.goal, victim.deadline,
                                    victim.after_s, route,
                                    Avoid(cells, lambda r: backoff.next_free(world, r, victim.id)))
    backoff.make_way(world, victim, knot)
    legs.replace_route(world, victim, route, victim.goal, "deadlock")
    return True


def around(world: World, robot: Robot, node: int) -> bool:
    """``robot`` must wait before ``node``: a traffic rule keeps it out (robots come through
    ``node``'s corridor the other way, or the gate ``node`` has no room for one more robot
    headed into a one-robot node), or ``node`` admits one robot and its holder waits too. It
    takes a detour that avoids the corridor (or the one-robot node) instead, if one is no
    longer than its route plus about what the wait would cost: a cell a robot ahead of it."""
    corr = world.corridors
    route = robot.route
    t, n = robot.adapted
    if route is None or (t == world.env.now and n >= MAX_ADAPT_PER_INSTANT):
        return False  # (no robot goes round and round within one instant)
    c = corr.of[node]
    if world.capacity[node] == 1 and world.free[node] <= 0:
        avoid, wait = [node], 1 + len(world.waiters[node])
    elif c != NONE and corr.of[robot.node] != c:
        avoid, wait = corr.chains[c], len(corr.chains[c])
    else:
        k = robot.i + 2
        if k >= len(route.nodes):
            return False
        avoid, wait = [route.nodes[k]], int(world.capacity[node])
    forbidden: set[int] = set()
    for v in avoid:
        forbidden.update(world.node_cells[v])
    if robot.goal in forbidden:
        return False
    path = world.router.path_avoiding(robot.cell, robot.goal, forbidden)
    if path is None:
        return False
    detour = world.router.route(path, world.tiles)
    left = route.length - route.done[robot.i]
    if detour.cost > left + wait * world.tiles.size or len(detour.nodes) < 2:
        return False
    # its next node free: it goes on at once; else it asks for it as for any node (it waits
    # there instead of behind the narrow spot)
    legs.replace_route(world, robot, detour, robot.goal, "detour",
                        ask=not backoff.next_free(world, detour, robot.id))
    return True


def _joint(world: World, knot: list[Robot], retry: bool) -> bool:
    """Plan the knot's robots (and the waiting or idle robots standing around them) jointly
    on the floor nodes nearby (:mod:`.jointplan`), and send them along the plan: each enters
    the plan's nodes in the plan's order."""
    robots, holders, neighbours = world.robots, world.holders, world.open_neighbours
    nodes = jointplan.region([r.node for r in knot], neighbours)
    inside = set(nodes)
    agents = [r for r in knot if r.state in (WAITING, IDLE)]
    if len(agents) < len(knot):
        return False
    ids = {r.id for r in agents}
    for v in nodes:
        for h in sorted(holders[v]):
            r = robots[h]
            if len(agents) < jointplan.MAX_ROBOTS and h not in ids and r.node == v \
                    and r.state in (WAITING, IDLE) and h not in world.fleet_plan:
                agents.append(r)
                ids.add(h)
    room = {v: int(world.capacity[v]) - sum(1 for h in holders[v] if h not in ids)
            for v in nodes}
    targets = [_target(r, inside) for r in agents]
    moves = jointplan.solve([r.node for r in agents], targets, nodes, room, neighbours)
    if not moves:
        for r in knot:  # not again for them before they have deadlocked REPEATED times more
            r.tried_joint = r.troubles
        return False
    paths = {r.id: [r.node] for r in agents}
    for j, v in moves:
        paths[agents[j].id].append(v)
    routes: list[tuple[Robot, Route, int]] = []
    for r in agents:
        steps = paths[r.id]
        if len(steps) < 2:
            continue
        cells = [r.cell]
        for a, b in pairwise(steps):
            into = backoff.cells_into(world, cells[-1], a, b)
            if into is None:
                return False
            cells += into[1:]
        if r.state == IDLE:
            routes.append((r, world.router.route(cells, world.tiles), cells[-1]))
            continue
        route = backoff.onward(world, cells, r)
        if route is None:
            return False
        routes.append((r, route, r.goal))
    for r in knot:  # the next joint plan for them after REPEATED more deadlocks
        r.tried_joint = r.troubles
    _record(world, tuple(r.id for r in agents), tuple(sorted({r.node for r in agents})),
            "plan", -1, retry)
    for r, route, goal in routes:
        if r.state == IDLE:
            r.leg = "aside"
        legs.replace_route(world, r, route, goal, "plan", ask=True)
    world.plan([(agents[j].id, v) for j, v in moves])
    return True


def _target(robot: Robot, inside: set[int]) -> int:
    """Where a robot of a joint plan must get to: its goal if its route stays in the region,
    else the last node of its route before the route leaves the region (idle: anywhere)."""
    route = robot.route
    if robot.state == IDLE or route is None:
        return jointplan.ANYWHERE
    target = robot.node
    for v in route.nodes[robot.i:]:
        if v not in inside:
            break
        target = v
    return target


__all__ = ["break_cycle", "find_knot", "on_block", "on_stuck", "resolve"]
