"""The local planner: finds deadlocks when a request blocks, and breaks them.

A blocked robot waits for a node; that node's holders may wait in turn. Walking these
wait-for links from the robot that just blocked, a *deadlock* is a closed set of robots none of
which can move (every holder reached is waiting, or idle). It is broken, in this order, by
rotating a wait-for cycle (each robot moves into the next one's node at once; two robots
swap only where both nodes admit two robots), by rerouting the lowest-priority robot around
the deadlocked nodes, or by backing it off: out of the other robots' way if it can, else
into any free neighbouring node, else together with the line of robots queued behind it
(one node back each, the last into a free node). What cannot be broken now is retried each
step time; the world's watchdog reports a lasting gridlock.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .. import records as R
from ..routing import Avoid, Route
from .robot import GRANTED, IDLE, MOVING, WAITING, Robot

if TYPE_CHECKING:
    from .world import World


MAX_VICTIMS = 8  # robots of one deadlock tried as the one to adapt, lowest priority first
MAX_ADAPT_PER_INSTANT = 2  # route changes of one robot at one simulated time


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
    if not retry:
        world.count.deadlocks += 1
    _rotate(world, cycle, retry)
    return True


def on_stuck(world: World, robot: Robot, retry: bool = False) -> list[Robot] | None:
    """``robot`` waits and closes no cycle: if nobody it waits on can move, resolve the
    deadlock; returns it."""
    robots = world.robots
    for h in world.holders[robot.waiting_for]:
        if robots[h].state == MOVING:  # it will move on and free a slot
            return None
    knot = find_knot(world, robot)
    if knot is None:
        return None
    if not retry:
        world.count.deadlocks += 1
    resolve(world, robot, knot, retry)
    return knot


def find_knot(world: World, start: Robot) -> list[Robot] | None:
    """Robots reachable from ``start`` by wait-for links, if none of them can move."""
    robots = world.robots
    seen = {start.id}
    stack = [start]
    while stack:
        r = stack.pop()
        if r.state == IDLE:
            continue  # holds its node and waits for nothing: stuck until moved
        if r.state != WAITING:
            return None
        for h in world.holders[r.waiting_for]:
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
    # idle robots first, then the lowest priority (largest buffer) first; a robot that can
    # step out of everyone's way is preferred to one that only shuffles along their routes
    order = sorted(knot, key=lambda r: (r.state != IDLE, tuple(-x for x in r.key)))
    # bounded work per deadlock (a retry tries again), and no robot adapts over and over
    # within one instant: that would be a livelock that simulated time never sees
    now = world.env.now
    order = [r for r in order if r.adapted[0] != now or r.adapted[1] < MAX_ADAPT_PER_INSTANT]
    order = order[:MAX_VICTIMS]
    knot_nodes = set(nodes)
    for victim in order:
        # rerouting is a search of the map: tried when the deadlock is found, not on retries
        if not retry and victim.state != IDLE and _reroute(world, victim, knot, knot_nodes):
            _record(world, ids, nodes, "reroute", victim.id, retry)
            return True
        if _back_off(world, victim, knot, out_of_the_way=True):
            _record(world, ids, nodes, "backoff", victim.id, retry)
            return True
    for victim in order:
        if _back_off(world, victim, knot, out_of_the_way=False):
            _record(world, ids, nodes, "backoff", victim.id, retry)
            return True
    for victim in order:
        if victim.state != IDLE and _push(world, victim, knot, retry):
            return True
    world.stuck.add(start.id)
    world.ensure_retry()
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


def _cycle_from(world: World, start: Robot, max_len: int = 4,
                max_seen: int = 24) -> list[Robot] | None:
    """The shortest wait-for cycle through ``start`` whose robots can all move on at once:
    three or more robots, or two that swap nodes where both nodes admit two robots (so they
    can pass each other; never at cell level). Each holder followed must stand in the node.
    The search is bounded (``max_len`` robots, ``max_seen`` visited); what it misses is left
    to the deadlock (knot) resolution."""
    here = start.node
    if start.state != WAITING or not world.waiters[here]:
        return None  # a cycle ends with a robot queued for start's node
    robots, holders = world.robots, world.holders
    want = start.waiting_for
    cap = world.capacity
    swap = cap[here] >= 2 and cap[want] >= 2  # both nodes admit two: they may pass
    first: list[Robot] = []
    for h in holders[want]:
        q = robots[h]
        if q.state == WAITING and q.node == want:
            if swap and q.waiting_for == here:  # the common case: a swap (what BFS finds)
                return [start, q]
            first.append(q)
    if not first:  # nobody standing in the wanted node waits: no cycle through here
        return None
    # a longer cycle ends with robots r, q: q waits for start's node and r for q's node
    waiters = world.waiters
    if not any(waiters[robots[rid].node] for _, rid in waiters[here]):
        return None
    parent: dict[int, Robot] = {q.id: start for q in first}
    parent[start.id] = start
    frontier = first
    for _ in range(max_len - 1):
        nxt: list[Robot] = []
        for r in frontier:
            want = r.waiting_for
            if want == here:  # r waits for start's node: a cycle
                cycle = [r]
                while (p := parent[cycle[-1].id]) is not start:
                    cycle.append(p)
                cycle.append(start)
                cycle.reverse()
                if len(cycle) > 2 or (cap[cycle[0].node] >= 2 and cap[cycle[1].node] >= 2):
                    return cycle
            for h in holders[want]:
                if h not in parent:
                    q = robots[h]
                    if q.state == WAITING and q.node == want:
                        parent[h] = r
                        nxt.append(q)
        if not nxt or len(parent) > max_seen:  # a search of bounded cost: long cycles are rare
            break
        frontier = nxt
    return None


def _rotate(world: World, cycle: list[Robot], retry: bool) -> None:
    """Everyone in the cycle moves into the next one's node at once (occupancy unchanged).

    The record lists the robots and the nodes they stand in in cycle order: robot ``j``
    moves into node ``j + 1``. A robot with no event is the one whose request has just
    closed the cycle: it is not queued, and goes on without waiting.
    """
    _record(world, tuple(r.id for r in cycle), tuple(r.node for r in cycle),
            "rotate" if len(cycle) > 2 else "swap", -1, retry)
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


def _reroute(world: World, victim: Robot, knot: list[Robot], avoid: set[int]) -> bool:
    """A detour to the goal around the deadlocked nodes, if its next node is free now."""
    here = victim.node
    forbidden: set[int] = set()
    for node in avoid:
        if node != here:
            forbidden.update(world.node_cells[node])
    forbidden.update(world.node_cells[victim.waiting_for])
    path = world.router.path_avoiding(victim.cell, victim.goal, forbidden)
    if path is None:
        return False
    route = world.router.route(path, world.tiles)
    if not _next_free(world, route):
        return False
    if world.planner is not None and world.scenario.planner.replan:
        # the planner agent chooses among this detour and others that avoid the same cells
        cells = np.zeros(len(world.tiles.cell_node), dtype=bool)
        cells[list(forbidden)] = True
        route = world.planner.route(world, victim, victim.cell, victim.goal, victim.deadline,
                                    victim.after_s, route,
                                    Avoid(cells, lambda r: _next_free(world, r)))
    _make_way(world, victim, knot)
    world.replace_route(victim, route, victim.goal, "deadlock")
    return True


def _next_free(world: World, route: Route) -> bool:
    """Whether a new route's next node has room now (or it has none)."""
    return len(route.nodes) < 2 or world.free[route.nodes[1]] != 0


def _back_off(world: World, victim: Robot, knot: list[Robot], out_of_the_way: bool) -> bool:
    """Move aside: to the nearest cell off the other robots' routes (``out_of_the_way``),
    through nodes with a free slot, or else into any free neighbouring node; then head for
    the goal again."""
    here = victim.node
    if out_of_the_way:
        entry = _refuge(world, victim, knot)
    else:
        wanted = {r.waiting_for for r in knot}
        idle = victim.state == IDLE
        dist = None if idle else world.router.distances(victim.goal)
        best: tuple[tuple[bool, float, int], list[int]] | None = None
        for m in world.tiles.neighbours[here]:
            if world.free[m] <= 0:
                continue
            into = _into(world, victim.cell, here, m)
            if into is None:
                continue
            score = (m in wanted, float(dist[into[-1]]) if dist is not None else 0.0, m)
            if best is None or score < best[0]:
                best = (score, into)
        entry = best[1] if best is not None else None
    if entry is None:
        return False
    idle = victim.state == IDLE
    route = world.router.route(entry, world.tiles) if idle else _onward(world, entry, victim)
    if route is None or len(route.nodes) < 2 or world.free[route.nodes[1]] <= 0:
        return False
    if idle:
        victim.leg = "aside"
    _make_way(world, victim, knot)
    world.replace_route(victim, route, entry[-1] if idle else victim.goal, "backoff")
    return True


def _onward(world: World, entry: list[int], robot: Robot) -> Route | None:
    """The route along ``entry`` (a cell path from where the robot stands), then on to its
    goal by a shortest path."""
    rest = world.router.path(entry[-1], robot.goal)
    return None if rest is None else world.router.route(entry + rest[1:], world.tiles)


def _make_way(world: World, victim: Robot, knot: list[Robot]) -> None:
    """The node a yielding robot leaves goes to the knot robot it made way for (the
    highest-priority one waiting for it), not to whoever else queues there."""
    here = victim.node
    waiting = [r for r in knot if r.waiting_for == here and r is not victim]
    if waiting:
        world.promised[here] = min(waiting, key=lambda r: r.key).id


def _push(world: World, victim: Robot, knot: list[Robot], retry: bool) -> bool:
    """Back off along a line of waiting robots: the victim and the robots queued behind it
    (each alone in its node) all step one node back at once, the last into a free node.

    This clears a head-on jam in a one-robot-wide corridor, where no single robot has a free
    neighbour. The record lists the robots in order and the nodes they stand in, plus the
    free node: robot j moves into node j + 1.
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
        return r if r.state == WAITING and r.node == node and r is not victim else None

    here = victim.node
    path = world.router.nearest(
        victim.cell,
        enter=lambda c: (int(cell_node[c]) == here or int(cell_node[c]) not in in_knot)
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
        into = _into(world, r.cell, int(cell_node[steps[j]]), int(cell_node[steps[j + 1]]))
        route = _onward(world, into, r) if into is not None else None
        if route is None:
            return False
        routes.append(route)
    nodes = tuple(int(cell_node[c]) for c in steps)
    _record(world, tuple(r.id for r in chain), nodes, "push", victim.id, retry)
    _make_way(world, victim, knot)
    for j in range(len(chain) - 1, -1, -1):  # the last robot takes the free slot first
        r = chain[j]
        if j < len(chain) - 1:
            chain[j + 1].handed = nodes[j + 1]
        world.replace_route(r, routes[j], r.goal, "backoff", handed_over=j < len(chain) - 1)
    return True


def _refuge(world: World, victim: Robot, knot: list[Robot]) -> list[int] | None:
    """Cell path to the nearest cell whose node is on no other knot robot's remaining route,
    through cells of nodes that have a free slot now (breadth-first, bounded)."""
    here = victim.node
    in_way: set[int] = {here}
    for r in knot:
        if r is not victim and r.route is not None:
            in_way.update(r.route.nodes[r.i:])
    cell_node = world.tiles.cell_node
    free = world.free
    return world.router.nearest(
        victim.cell,
        enter=lambda c: cell_node[c] == here or free[cell_node[c]] > 0,
        done=lambda c: int(cell_node[c]) not in in_way)


def _into(world: World, start: int, here: int, target: int) -> list[int] | None:
    """Shortest cell path from ``start`` (in node ``here``) to the nearest cell of ``target``,
    through cells of those two nodes only."""
    cell_node = world.tiles.cell_node
    return world.router.nearest(start, enter=lambda c: cell_node[c] in (here, target),
                                done=lambda c: cell_node[c] == target)


__all__ = ["break_cycle", "find_knot", "on_block", "on_stuck", "resolve"]
