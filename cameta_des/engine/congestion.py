"""Re-planning around a jam: when the fleet has stopped making progress, the waiting robots
take routes that keep off the crowded nodes.

The local planner breaks deadlocks where they form; a jam of hundreds of robots (two-way
traffic through a bottleneck, a block of streets gridlocked) holds more than one deadlock
search reaches, and its robots keep trading places without getting nearer their goals. When
the fleet has made no progress (the watchdog's measure, :meth:`World.left`) for a tenth of
``run.stall_s``, every waiting robot is routed again over a congestion field: entering a
cell of a node costs ``JAM_COST`` times the move's length for every robot that waits for the
node, per robot the node admits, on top of the move. A robot whose cheapest route now leaves
by another node takes it (it asks for its new next node as for any); the others keep theirs.
The run's watchdog still ends a jam that lasts ``run.stall_s``. Not for the pibt and cbs
plans (their plan orders every robot, as for the traffic rules).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .robot import WAITING

if TYPE_CHECKING:
    from .world import World

JAM_COST = 4.0  # extra cost of a node's cells per waiting robot per robot it admits
MAX_REPLANS = 1000  # robots routed again at one time, those at the longest queues first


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
        world.replace_route(r, route, r.goal, "jam", ask=True)
        moved += 1
    return moved
